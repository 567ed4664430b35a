//! What building a run's road costs ([`RunRoad::new`]): every process of a
//! run (the world, the launcher, each vehicle's agent) builds it once, as
//! it starts, so on a network of many routes it is paid once per vehicle.
//!
//! `cargo bench -p etiquette-common --bench road` prints a markdown table:
//! per scenario, its routes and zones and the median and max of
//! `--repeat` (default 5) builds. `-- SCENARIO.toml…` times those
//! scenarios instead of the shipped ones; `-- --smoke` builds each shipped
//! one once, for CI (it prints the times and asserts nothing about them).

use std::time::{Duration, Instant};

use etiquette_common::run::RunRoad;
use etiquette_common::scenario::Scenario;

/// The shipped scenarios it times by default, from the workspace root.
const SHIPPED: [&str; 8] = [
    "scenarios/cross-paper.toml",
    "scenarios/b3d/jnc02.toml",
    "scenarios/b3d/jnc06.toml",
    "scenarios/grid-small.toml",
    "scenarios/load/grid-4x4.toml",
    "scenarios/load/grid-5x5.toml",
    "scenarios/grid.toml",
    "scenarios/b3d/hwy10.toml",
];

fn main() {
    let mut repeat = 5_usize;
    let mut paths: Vec<String> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--smoke" => repeat = 1,
            "--repeat" => {
                repeat = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .filter(|&n| n > 0)
                    .unwrap_or_else(|| fail("--repeat takes a positive count"))
            }
            "--bench" => {} // what `cargo bench` passes
            _ if a.starts_with("--") => fail(&format!("unknown option {a}")),
            _ => paths.push(a),
        }
    }
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    if paths.is_empty() {
        paths = SHIPPED.iter().map(|p| format!("{root}/{p}")).collect();
    }
    println!("| scenario | routes | zones | builds | median (ms) | max (ms) |");
    println!("| --- | ---: | ---: | ---: | ---: | ---: |");
    for path in &paths {
        let text = std::fs::read_to_string(path)
            .unwrap_or_else(|e| fail(&format!("cannot read {path}: {e}")));
        let scenario =
            Scenario::parse_toml(&text, path).unwrap_or_else(|e| fail(&format!("{path}: {e}")));
        let mut times: Vec<Duration> = Vec::with_capacity(repeat);
        let mut road = None;
        for _ in 0..repeat {
            let t = Instant::now();
            road = Some(RunRoad::new(&scenario).unwrap_or_else(|e| fail(&format!("{path}: {e}"))));
            times.push(t.elapsed());
        }
        times.sort();
        let road = road.expect("built at least once");
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let name = path.strip_prefix(&format!("{root}/")).unwrap_or(path);
        println!(
            "| `{name}` | {} | {} | {repeat} | {:.1} | {:.1} |",
            road.routes.len(),
            road.points.len(),
            ms(times[times.len() / 2]),
            ms(times[times.len() - 1]),
        );
    }
}

fn fail(why: &str) -> ! {
    eprintln!("error: {why}");
    std::process::exit(2);
}
