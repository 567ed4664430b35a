//! The tail of the exact solver's time: best order plus runner-up, over
//! many random instances, not one fixed one.
//!
//! `cargo bench -p etiquette-common --bench tail` prints a markdown table:
//! for N = 6..=12, on distinct lanes (vehicle `i` alone on lane `i`) and on
//! two lanes (vehicle `i` on lane `i % 2`), p50 / p99 / max of
//! [`Problem::solve`] and of [`Problem::solve_with_runner_up`] with the DP,
//! each over `--instances` (default 200) seeded instances. The slowest
//! instance's seed is printed so that it can be looked at alone.
//!
//! `-- --one SEED N LANES` (the seed in hexadecimal, as printed) solves
//! that instance alone, 20 times.
//!
//! `-- --smoke` is the quick mode for CI: N = 8..=12, 20 instances each,
//! a few seconds in all. It prints the times and asserts nothing about
//! them; a 100× slowdown shows in the log.
//!
//! Instances: distances 5..45 m from the conflict point, speeds
//! 0.5..6 m/s, ξ = 0; on two lanes, same-lane fronts at least 5 m apart
//! (the vehicle length 4.5 m plus a margin). Instance `k` of size N and
//! layout `lanes` is drawn from `StdRng::seed_from_u64(seed)` with
//! `seed = base ^ (N << 32) ^ (lanes << 48) ^ k`; `--seed` sets `base`.

use std::time::{Duration, Instant};

use etiquette_common::solver::{Candidate, Method, Problem};
use etiquette_common::{Params, VehicleId};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The default base seed.
const SEED: u64 = 0x7a11_5eed;
/// Same-lane fronts are at least this far apart (m).
const SPACING_M: f64 = 5.0;

/// One random instance: `n` vehicles on `lanes` lanes (`lanes == n` puts
/// every vehicle on its own lane).
fn instance(n: usize, lanes: usize, seed: u64) -> Problem {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut cands = Vec::with_capacity(n);
    for lane in 0..lanes {
        let count = (lane..n).step_by(lanes).count();
        // Uniform over the configurations with the spacing kept: draw in
        // the range shrunk by the spacings, sort, spread out again.
        let room = 40.0 - SPACING_M * count.saturating_sub(1) as f64;
        let mut ds: Vec<f64> = (0..count).map(|_| rng.gen_range(0.0..room)).collect();
        ds.sort_by(f64::total_cmp);
        for (k, d) in ds.into_iter().enumerate() {
            cands.push(Candidate {
                id: VehicleId::new(format!("v{:02}", lane + k * lanes)),
                lane,
                distance_m: 5.0 + d + SPACING_M * k as f64,
                speed_mps: rng.gen_range(0.5..6.0),
                xi: 0.0,
            });
        }
    }
    Problem::new(cands, Params::default()).expect("tail instances are valid")
}

/// The `q`-quantile of sorted times, nearest rank.
fn quantile(sorted: &[Duration], q: f64) -> Duration {
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

fn ms(d: Duration) -> String {
    format!("{:.2}", d.as_secs_f64() * 1e3)
}

/// Times of one row, and the seed of the slowest instance.
struct Row {
    best: Vec<Duration>,
    both: Vec<Duration>,
    slowest_seed: u64,
    feasible: usize,
}

fn measure(n: usize, lanes: usize, instances: usize, base: u64) -> Row {
    let mut row = Row {
        best: Vec::with_capacity(instances),
        both: Vec::with_capacity(instances),
        slowest_seed: 0,
        feasible: 0,
    };
    let mut slowest = Duration::ZERO;
    for k in 0..instances as u64 {
        let seed = base ^ ((n as u64) << 32) ^ ((lanes as u64) << 48) ^ k;
        let pb = instance(n, lanes, seed);
        let t = Instant::now();
        let best = std::hint::black_box(pb.solve(Method::Dp));
        row.best.push(t.elapsed());
        let t = Instant::now();
        let (b, _second) = std::hint::black_box(pb.solve_with_runner_up(Method::Dp));
        let both = t.elapsed();
        assert_eq!(
            best.map(|s| s.cost_q),
            b.as_ref().map(|s| s.cost_q),
            "seed {seed:#x}: the best differs with the runner-up"
        );
        row.feasible += usize::from(b.is_some());
        if both > slowest {
            (slowest, row.slowest_seed) = (both, seed);
        }
        row.both.push(both);
    }
    row.best.sort();
    row.both.sort();
    row
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let smoke = args.iter().any(|a| a == "--smoke");
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|k| args.get(k + 1))
            .map(|v| {
                v.parse::<u64>()
                    .unwrap_or_else(|_| panic!("{name} takes a number"))
            })
    };
    if let Some(k) = args.iter().position(|a| a == "--one") {
        // `--one SEED N LANES`: that instance alone, solved 20 times.
        let arg = |j: usize| args.get(k + j).map_or("", String::as_str);
        let seed = u64::from_str_radix(arg(1).trim_start_matches("0x"), 16)
            .expect("--one SEED N LANES: SEED in hexadecimal");
        let n: usize = arg(2).parse().expect("--one SEED N LANES: N a number");
        let lanes: usize = arg(3).parse().expect("--one SEED N LANES: LANES a number");
        let pb = instance(n, lanes, seed);
        for _ in 0..20 {
            let t = Instant::now();
            let best = pb.solve(Method::Dp);
            let t_best = t.elapsed();
            let t = Instant::now();
            let (_, second) = pb.solve_with_runner_up(Method::Dp);
            println!(
                "best {} ms, best+runner-up {} ms: costs {:?}, {:?}",
                ms(t_best),
                ms(t.elapsed()),
                best.map(|s| s.cost_q),
                second.map(|s| s.cost_q)
            );
        }
        return;
    }
    let base = value("--seed").unwrap_or(SEED);
    let (sizes, instances) = if smoke {
        (8..=12, 20)
    } else {
        (6..=12, value("--instances").map_or(200, |v| v as usize))
    };
    println!(
        "solver tail{}: {instances} instances per row, base seed {base:#x}, DP (`solve` and `solve_with_runner_up`), times in ms",
        if smoke { " (smoke)" } else { "" }
    );
    println!();
    println!("| lanes | N | feasible | best p50 | best p99 | best max | best+runner-up p50 | p99 | max | slowest seed |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let start = Instant::now();
    for layout in ["distinct", "two"] {
        for n in sizes.clone() {
            let lanes = if layout == "distinct" { n } else { 2 };
            let row = measure(n, lanes, instances, base);
            println!(
                "| {layout} | {n} | {}/{instances} | {} | {} | {} | {} | {} | {} | {:#x} |",
                row.feasible,
                ms(quantile(&row.best, 0.5)),
                ms(quantile(&row.best, 0.99)),
                ms(quantile(&row.best, 1.0)),
                ms(quantile(&row.both, 0.5)),
                ms(quantile(&row.both, 0.99)),
                ms(quantile(&row.both, 1.0)),
                row.slowest_seed,
            );
        }
    }
    println!();
    println!("total {:.1} s", start.elapsed().as_secs_f64());
}
