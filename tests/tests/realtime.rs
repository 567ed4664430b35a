//! `--mode realtime`: the world ticks at wall-clock rate and uses each
//! vehicle's latest command; the run still ends with a verdict, safely.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use support::{etiquette, leftovers, repo, scratch, summary, RUN_DEADLINE};

#[test]
fn a_realtime_run_ends_with_a_safe_verdict() {
    let dir = scratch("realtime");
    // the smoke scenario, cut to 8 s of arrivals and 20 s to drain: 28 s of
    // wall time
    let text = std::fs::read_to_string(repo().join("scenarios/cross-smoke.toml")).unwrap();
    let short: String = text
        .lines()
        .map(|l| {
            if l.starts_with("duration_s") {
                "duration_s = 8.0".to_owned()
            } else if l.starts_with("drain_s") {
                "drain_s = 20.0".to_owned()
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        short.contains("drain_s = 20.0"),
        "the smoke scenario sets drain_s"
    );
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, short).unwrap();
    let out_dir = dir.join("run");
    let out = etiquette(
        &[
            "run",
            scenario.to_str().unwrap(),
            "--mode",
            "realtime",
            "--seed",
            "4",
            "--out",
            out_dir.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(matches!(out.status.code(), Some(0 | 1)), "{stderr}");
    let s = summary(&out_dir);
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["violations"], 0, "{s}");
    assert!(s["vehicles"].as_u64().unwrap() > 0);
    // simulated time went at about wall-clock rate
    let (sim, wall) = (s["sim_s"].as_f64().unwrap(), s["wall_s"].as_f64().unwrap());
    assert!(
        wall >= 0.9 * sim,
        "realtime ran faster than the clock: {sim} s in {wall} s"
    );
    assert!(leftovers(out_dir.to_str().unwrap()).is_empty());
}
