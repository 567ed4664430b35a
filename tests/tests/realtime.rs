//! `--mode realtime`: the world ticks at wall-clock rate and uses each
//! vehicle's latest command; the run still ends with a verdict, safely —
//! also with beacons dropped and delayed (ms in realtime), where the
//! shield's allowance for a beacon's age is what keeps it safe.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};

use serde_json::Value;
use support::{etiquette, leftovers, repo, scratch, summary, RUN_DEADLINE};

/// The smoke scenario cut to `duration_s` of arrivals and `drain_s` to
/// drain (the wall time of a realtime run), written into `dir`.
fn short_smoke(dir: &Path, duration_s: f64, drain_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("scenarios/cross-smoke.toml")).unwrap();
    let short: String = text
        .lines()
        .map(|l| {
            if l.starts_with("duration_s") {
                format!("duration_s = {duration_s:.1}")
            } else if l.starts_with("drain_s") {
                format!("drain_s = {drain_s:.1}")
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        short.contains(&format!("drain_s = {drain_s:.1}")),
        "the smoke scenario sets drain_s"
    );
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, short).unwrap();
    scenario
}

/// Runs `scenario` in realtime with `flags` into `dir/run`; checks the
/// exit code is the summary's outcome's, and realtime pacing; returns the
/// summary.
fn realtime_run(dir: &Path, scenario: &Path, flags: &[&str]) -> Value {
    let out_dir = dir.join("run");
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--mode",
        "realtime",
        "--seed",
        "4",
        "--out",
        out_dir.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    let out = etiquette(&args, RUN_DEADLINE);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let s = summary(&out_dir);
    let code = match s["outcome"].as_str() {
        Some("ok") => 0,
        Some("unsafe") => 1,
        Some("stuck") => 3,
        Some("saturated") => 4,
        Some("lost") => 5,
        Some("disagreed") => 6,
        other => panic!("outcome {other:?}: {s}"),
    };
    assert_eq!(out.status.code(), Some(code), "{stderr}");
    assert_eq!(s["mode"], "realtime");
    // simulated time went at about wall-clock rate
    let (sim, wall) = (s["sim_s"].as_f64().unwrap(), s["wall_s"].as_f64().unwrap());
    assert!(
        wall >= 0.9 * sim,
        "realtime ran faster than the clock: {sim} s in {wall} s"
    );
    assert!(leftovers(out_dir.to_str().unwrap()).is_empty());
    s
}

#[test]
fn a_realtime_run_ends_with_a_safe_verdict() {
    let dir = scratch("realtime");
    // the smoke scenario, cut to 8 s of arrivals and 20 s to drain: 28 s of
    // wall time
    let scenario = short_smoke(&dir, 8.0, 20.0);
    let s = realtime_run(&dir, &scenario, &[]);
    assert_eq!(s["violations"], 0, "{s}");
    assert!(s["vehicles"].as_u64().unwrap() > 0);
}

#[test]
fn a_realtime_run_with_dropped_and_delayed_beacons_is_safe_and_complete() {
    let dir = scratch("realtime-faults");
    // a third of the beacons lost, the rest 500–800 ms late (5–8 ticks):
    // the shield proves others stoppable from stamps that much older, plus
    // its allowance for a realtime command applied late (3 ticks). The run
    // ends when the last vehicle is out (about 35 s here); the 40 s of
    // drain are a margin, not wall time
    let scenario = short_smoke(&dir, 10.0, 40.0);
    let s = realtime_run(
        &dir,
        &scenario,
        &["--drop", "0.3", "--delay", "500", "--jitter", "300"],
    );
    assert_eq!(s["violations"], 0, "{s}");
    assert!(s["min_separation_m"].as_f64().unwrap() >= 1.0, "{s}");
    assert!(s["vehicles"].as_u64().unwrap() >= 2, "{s}");
    assert_eq!(s["completed"], s["vehicles"], "every vehicle leaves: {s}");
    assert!(s["faults_injected"].as_u64().unwrap() > 50, "{s}");
    assert_eq!(s["lost"], serde_json::json!([]), "{s}");
}
