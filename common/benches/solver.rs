//! Benchmarks of the exact solvers and the planner.
//!
//! `cargo bench -p etiquette-common --bench solver`
//!
//! - `solve/dp/distinct/N`, `solve/brute/distinct/N`: N vehicles, each on its
//!   own lane (the DP then runs over all 2^N subsets, brute force over all N!
//!   orders).
//! - `solve/dp/two-lanes/N`, `solve/brute/two-lanes/N`: N vehicles
//!   alternating on two lanes (C(N, N/2) lane-consistent orders).
//! - `solve/ratio/distinct-9/{dp,brute}`: the N = 9 distinct-lane instance
//!   again, both solvers back to back, for the speed ratio.
//! - `planner/plan`, `planner/plan-with-leader`: one planner call.
//!
//! Instances are fixed: a hand-written LCG with a constant seed, no new
//! crates. Before timing, every instance is checked to be solvable, and DP
//! and brute force are checked to agree on every distinct-lane instance up
//! to N = 9 and every two-lane instance.
//! Results are written up in BENCHMARKS.md at the workspace root.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode};
use etiquette_common::planner::{plan, Approach, Leader};
use etiquette_common::solver::{Candidate, Method, Problem};
use etiquette_common::{Params, VehicleId};

/// Largest N of the DP benchmarks.
const DP_MAX: usize = 12;
/// Largest N of brute force on distinct lanes (9! = 362 880 orders).
const BRUTE_DISTINCT_MAX: usize = 9;
/// Largest N of brute force on two lanes (C(10, 5) = 252 orders).
const BRUTE_TWO_LANES_MAX: usize = 10;

/// A 64-bit linear congruential generator (Knuth's MMIX constants).
struct Lcg(u64);

impl Lcg {
    fn next_u32(&mut self) -> u32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 33) as u32
    }

    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * f64::from(self.next_u32()) / f64::from(1u32 << 31)
    }
}

fn id(i: usize) -> String {
    format!("v{i:02}")
}

/// N vehicles, vehicle `i` alone on lane `i`, 8..60 m from the conflict
/// point at 0..8 m/s. The N-vehicle instance is the first N of a fixed list
/// of 12, so each N adds one vehicle to the previous instance. Every vehicle
/// but one in six moves at 1.5..8 m/s; the others are nearly stopped
/// (0..0.5 m/s): free arrival times spread over roughly 1..40 s, so a late
/// vehicle can often go after an early one for free while the reverse costs,
/// and orders matter.
fn distinct(n: usize) -> Vec<Candidate> {
    let mut rng = Lcg(0x5eed_e71c_0e77_e000);
    (0..DP_MAX)
        .map(|i| {
            let distance_m = rng.uniform(8.0, 60.0);
            let speed_mps = if i % 6 == 5 {
                rng.uniform(0.0, 0.5)
            } else {
                rng.uniform(1.5, 8.0)
            };
            Candidate {
                id: VehicleId::new(id(i)),
                lane: i,
                distance_m,
                speed_mps,
                xi: 0.0,
            }
        })
        .take(n)
        .collect()
}

/// N vehicles alternating on lanes 0 and 1 (vehicle `i` on lane `i % 2`),
/// the first of each lane 15..30 m from the point, then every 8..16 m
/// behind its leader (more than `Params::length_m`), at 1.5..8 m/s. The
/// N-vehicle instance is the first N of a fixed list of 12.
fn two_lanes(n: usize) -> Vec<Candidate> {
    let mut rng = Lcg(0x0007_10a0_e5e0_0001);
    let mut back = [0.0f64; 2];
    (0..DP_MAX)
        .map(|i| {
            let lane = i % 2;
            let distance_m = if back[lane] == 0.0 {
                rng.uniform(15.0, 30.0)
            } else {
                back[lane] + rng.uniform(8.0, 16.0)
            };
            back[lane] = distance_m;
            Candidate {
                id: VehicleId::new(id(i)),
                lane,
                distance_m,
                speed_mps: rng.uniform(1.5, 8.0),
                xi: 0.0,
            }
        })
        .take(n)
        .collect()
}

fn problem(cands: Vec<Candidate>) -> Problem {
    Problem::new(cands, Params::default()).expect("benchmark instances are valid")
}

/// Checks, outside any timing, that the instance is solvable and, when brute
/// force is benchmarked on it too, that both solvers agree.
fn check(name: &str, pb: &Problem, with_brute: bool) {
    let dp = pb
        .solve(Method::Dp)
        .unwrap_or_else(|| panic!("{name}: no feasible order"));
    if with_brute {
        let bf = pb.solve(Method::Brute).expect("brute force finds one too");
        assert_eq!(
            (&dp.order, dp.cost_q),
            (&bf.order, bf.cost_q),
            "{name}: DP and brute force disagree"
        );
    }
}

fn solve_benches(c: &mut Criterion) {
    // DP, distinct lanes.
    {
        let mut g = c.benchmark_group("solve/dp/distinct");
        g.warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(3))
            .sample_size(40);
        for n in 2..=DP_MAX {
            let pb = problem(distinct(n));
            check(&format!("distinct/{n}"), &pb, n <= BRUTE_DISTINCT_MAX);
            g.bench_with_input(BenchmarkId::from_parameter(n), &pb, |b, pb| {
                b.iter(|| black_box(pb).solve(Method::Dp));
            });
        }
        g.finish();
    }
    // Brute force, distinct lanes.
    {
        let mut g = c.benchmark_group("solve/brute/distinct");
        g.sampling_mode(SamplingMode::Flat);
        for n in 2..=BRUTE_DISTINCT_MAX {
            // N = 8 and 9 take ~40 ms and ~0.4 s per call here: ten flat
            // samples of a few iterations each.
            if n >= 8 {
                g.warm_up_time(Duration::from_millis(1))
                    .measurement_time(Duration::from_secs(if n == 9 { 5 } else { 2 }))
                    .sample_size(10);
            } else {
                g.warm_up_time(Duration::from_millis(300))
                    .measurement_time(Duration::from_millis(1500))
                    .sample_size(20);
            }
            let pb = problem(distinct(n));
            g.bench_with_input(BenchmarkId::from_parameter(n), &pb, |b, pb| {
                b.iter(|| black_box(pb).solve(Method::Brute));
            });
        }
        g.finish();
    }
    // DP and brute force at N = 9 on distinct lanes, back to back with the
    // same settings, for the speed ratio: the machine is shared, so both
    // sides of the ratio should see the same load.
    {
        let mut g = c.benchmark_group("solve/ratio/distinct-9");
        g.sampling_mode(SamplingMode::Flat)
            .warm_up_time(Duration::from_millis(1))
            .measurement_time(Duration::from_secs(5))
            .sample_size(10);
        let pb = problem(distinct(9));
        for (name, method) in [("dp", Method::Dp), ("brute", Method::Brute)] {
            g.bench_with_input(BenchmarkId::from_parameter(name), &pb, |b, pb| {
                b.iter(|| black_box(pb).solve(method));
            });
        }
        g.finish();
    }
    // DP, two lanes.
    {
        let mut g = c.benchmark_group("solve/dp/two-lanes");
        g.warm_up_time(Duration::from_millis(300))
            .measurement_time(Duration::from_secs(2))
            .sample_size(30);
        for n in 2..=DP_MAX {
            let pb = problem(two_lanes(n));
            // At most C(12, 6) = 924 orders: brute force checks every N.
            check(&format!("two-lanes/{n}"), &pb, true);
            g.bench_with_input(BenchmarkId::from_parameter(n), &pb, |b, pb| {
                b.iter(|| black_box(pb).solve(Method::Dp));
            });
        }
        g.finish();
    }
    // Brute force, two lanes.
    {
        let mut g = c.benchmark_group("solve/brute/two-lanes");
        g.warm_up_time(Duration::from_millis(300))
            .measurement_time(Duration::from_secs(2))
            .sample_size(30);
        for n in 2..=BRUTE_TWO_LANES_MAX {
            let pb = problem(two_lanes(n));
            g.bench_with_input(BenchmarkId::from_parameter(n), &pb, |b, pb| {
                b.iter(|| black_box(pb).solve(Method::Brute));
            });
        }
        g.finish();
    }
}

fn planner_benches(c: &mut Criterion) {
    let p = Params::default();
    let mut g = c.benchmark_group("planner");
    g.warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .sample_size(50);
    // A vehicle 25 m from the zone entry at 6 m/s (T_free ≈ 4.2 s), made to
    // enter no earlier than 9 s by an order: neither free nor trivially
    // stop-and-go.
    let me = Approach {
        entry_m: 25.0,
        speed_mps: 6.0,
    };
    let t_req = 9.0;
    assert!(plan(&me, t_req, None, &p).is_some());
    g.bench_function("plan", |b| {
        b.iter(|| plan(black_box(&me), black_box(t_req), None, black_box(&p)));
    });
    // The same vehicle 10 m behind a leader on its lane that is itself
    // delayed (15 m from the entry at 5 m/s, entering no earlier than 6 s).
    let lead_approach = Approach {
        entry_m: 15.0,
        speed_mps: 5.0,
    };
    let lead = plan(&lead_approach, 6.0, None, &p).expect("the leader has a plan");
    let leader = Leader {
        plan: &lead,
        offset_m: 10.0,
    };
    assert!(plan(&me, t_req, Some(leader), &p).is_some());
    g.bench_function("plan-with-leader", |b| {
        b.iter(|| {
            plan(
                black_box(&me),
                black_box(t_req),
                Some(black_box(leader)),
                black_box(&p),
            )
        });
    });
    g.finish();
}

criterion_group!(benches, solve_benches, planner_benches);
criterion_main!(benches);
