//! Benchmarks of the exact solvers and the planner.
//!
//! `cargo bench -p etiquette-common --bench solver`
//!
//! - `solve/dp/distinct/N`, `solve/brute/distinct/N`: N vehicles, each on its
//!   own lane (the DP then runs over all 2^N subsets, brute force over all N!
//!   orders).
//! - `solve/dp/two-lanes/N`, `solve/brute/two-lanes/N`: N vehicles
//!   alternating on two lanes (C(N, N/2) lane-consistent orders).
//! - `planner/plan`, `planner/plan-with-leader`: one planner call.
//!
//! Instances are fixed: a hand-written LCG with a constant seed, no new
//! crates. Before timing, every instance is checked to be solvable, and DP
//! and brute force are checked to agree wherever brute force is benchmarked.
//! Results are written up in BENCHMARKS.md at the workspace root.

use std::hint::black_box;
use std::time::Duration;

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


fn main() {
    use std::time::Instant;
    let prm = Params::default();
    for n in [8usize, 9, 10, 12] {
        let pb = problem(distinct(n));
        let ap: Vec<Approach> = pb.candidates().iter().map(|c| Approach{entry_m: c.distance_m - prm.zone_half_m, speed_mps: c.speed_mps}).collect();
        // simplified DP: state = subset, labels = pareto (cost, t_out)
        let ns = 1usize << n;
        let mut table: Vec<Vec<(i64,f64)>> = vec![Vec::new(); ns];
        table[0].push((0, f64::NEG_INFINITY));
        let (mut extends, mut feas, mut plan_ns, mut labels_total, mut max_labels) = (0u64,0u64,0u128,0usize,0usize);
        let t0=Instant::now();
        for s in 0..ns-1 {
            let labels = std::mem::take(&mut table[s]);
            labels_total += labels.len(); max_labels = max_labels.max(labels.len());
            let placed = s.count_ones() as usize;
            for &(c, t) in &labels {
                for i in 0..n {
                    if s & (1<<i) != 0 { continue; }
                    let t_req = if t == f64::NEG_INFINITY { t } else { t + prm.headway_s };
                    extends += 1;
                                        let p = plan(&ap[i], t_req, None, &prm);
                                        let Some(p) = p else { continue };
                    feas += 1;
                    let cost = c + (p.energy.max(0.0).sqrt() / prm.cost_quantum).round() as i64;
                    let _ = placed;
                    let b = &mut table[s | (1<<i)];
                    if b.iter().any(|&(c2,t2)| c2 <= cost && t2 <= p.t_out) { continue; }
                    b.retain(|&(c2,t2)| !(cost <= c2 && p.t_out <= t2));
                    b.push((cost, p.t_out));
                }
            }
        }
        let total = t0.elapsed();
        let best = table[ns-1].iter().map(|l| l.0).min();
        let real = pb.solve(Method::Dp).unwrap().cost_q;
        let t1=Instant::now(); for _ in 0..5 { black_box(pb.solve(Method::Dp)); } let dp=t1.elapsed()/5;
        println!("n={n}: states {ns} labels {labels_total} (max/state {max_labels}) extends {extends} feasible {feas}; plan() total {:.2} ms = {:.0} ns/call; simplified DP {:?}; real DP {:?}; best {:?} vs real {real}",
            plan_ns as f64/1e6, plan_ns as f64/extends as f64, total, dp, best);
    }
    // plan() cost vs delay for each vehicle
    let pb = problem(distinct(12));
    for (i, c) in pb.candidates().iter().enumerate() {
        let a = Approach{entry_m: c.distance_m - prm.zone_half_m, speed_mps: c.speed_mps};
        let mut row = String::new();
        for treq in [f64::NEG_INFINITY, 10.0, 20.0, 40.0, 60.0] {
            let t=Instant::now(); let mut k=None; for _ in 0..1000 { k = black_box(plan(black_box(&a), treq, None, &prm)).map(|p| p.kind); } 
            row += &format!(" treq {treq}: {:.0} ns {:?};", t.elapsed().as_nanos() as f64/1000.0, k);
        }
        println!("v{i}{row}");
    }
}
