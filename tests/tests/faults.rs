//! Faults on the beacon channel and crashed agents, in real multi-process
//! runs: whatever happens to agreement, separation holds and every vehicle
//! that is not lost (or stuck behind a lost one) completes.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use serde_json::Value;
use support::{etiquette, leftovers, scratch, summary, RUN_DEADLINE};

/// Runs the smoke scenario (seed 11) with `flags`; checks the verdict is a
/// verdict (exit 0 or 1, never a failure), zero violations, every surviving
/// vehicle completed, nothing left running; returns the summary.
fn faulty_run(name: &str, flags: &[&str]) -> Value {
    let dir = scratch(name);
    let d = dir.to_str().unwrap();
    let mut args = vec![
        "run",
        "scenarios/cross-smoke.toml",
        "--seed",
        "11",
        "--out",
        d,
    ];
    args.extend_from_slice(flags);
    let out = etiquette(&args, RUN_DEADLINE);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{flags:?}: {:?}\n{stderr}",
        out.status
    );
    let s = summary(&dir);
    assert_eq!(s["violations"], 0, "{flags:?}: {s}");
    assert!(s["min_separation_m"].as_f64().unwrap() >= 1.0, "{s}");
    let n = |k: &str| s[k].as_array().map_or(0, Vec::len) as u64;
    assert_eq!(
        s["completed"].as_u64().unwrap() + n("lost") + n("blocked"),
        s["vehicles"].as_u64().unwrap(),
        "{flags:?}: every surviving vehicle completes: {s}"
    );
    assert!(leftovers(d).is_empty(), "processes outlived the run");
    s
}

/// Fault events of kinds other than `fault`.
fn other_faults(events: &str, fault: &str) -> u64 {
    events
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|e| e["event"] == "fault" && e["fault"] != fault)
        .count() as u64
}

fn faults_recorded(s: &Value, dir_name: &str, fault: &str) -> usize {
    let dir =
        std::env::temp_dir().join(format!("etiquette-test-{dir_name}-{}", std::process::id()));
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    let n = events
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|e| e["event"] == "fault" && e["fault"] == fault)
        .count();
    assert_eq!(
        s["faults_injected"].as_u64(),
        Some(n as u64 + other_faults(&events, fault)),
        "the summary counts every injected fault"
    );
    n
}

#[test]
fn drop_0_3_is_safe() {
    let s = faulty_run("drop", &["--drop", "0.3"]);
    assert!(faults_recorded(&s, "drop", "drop") > 100, "{s}");
}

#[test]
fn a_five_tick_delay_is_safe() {
    let s = faulty_run("delay", &["--delay", "5"]);
    assert!(faults_recorded(&s, "delay", "delay") > 100, "{s}");
}

#[test]
fn duplicates_and_reordering_are_safe_and_duplicates_are_rejected() {
    let s = faulty_run("dup", &["--duplicate", "0.3", "--reorder", "0.3"]);
    assert!(faults_recorded(&s, "dup", "reorder") > 10, "{s}");
    assert!(
        s["rejected_messages"]["duplicate"].as_u64().unwrap() > 10,
        "{s}"
    );
}

#[test]
fn burst_loss_is_safe() {
    let s = faulty_run("burst", &["--burst", "0.05,0.2,1"]);
    assert!(faults_recorded(&s, "burst", "burst") > 100, "{s}");
}

#[test]
fn a_partitioned_vehicle_is_safe_and_the_shield_acts() {
    // v0003 is partitioned from its spawn until after it reaches the zone
    let s = faulty_run("partition", &["--partition", "v0003@15..30"]);
    assert!(faults_recorded(&s, "partition", "partition") > 10, "{s}");
    assert!(s["shield_ticks"].as_u64().unwrap() > 0, "{s}");
    // the record shows what the shield did: the partitioned vehicle, blind,
    // was held back, and let go again
    let dir = std::env::temp_dir().join(format!("etiquette-test-partition-{}", std::process::id()));
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    let shield: Vec<Value> = events
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|e| e["event"] == "shield" && e["id"] == "v0003")
        .collect();
    assert!(
        shield
            .iter()
            .any(|e| e["action"] == "hold" && e["blind"] == true),
        "{shield:?}"
    );
    assert!(
        shield.iter().any(|e| e["action"] == "release"),
        "{shield:?}"
    );
}

#[test]
fn a_crashed_agent_leaves_every_other_vehicle_safe() {
    // v0004 is killed before its zone: the world brakes it to a stop, it
    // stays an obstacle, and its followers are blocked; the other road flows
    let s = faulty_run("crash", &["--crash", "v0004@20"]);
    assert_eq!(s["lost"], serde_json::json!(["v0004"]), "{s}");
    assert_eq!(faults_recorded(&s, "crash", "crash"), 1);
}

#[test]
fn a_faulty_lockstep_run_replays_exactly() {
    let flags = ["--drop", "0.3", "--jitter", "3", "--reorder", "0.2"];
    faulty_run("replay-a", &flags);
    faulty_run("replay-b", &flags);
    let read = |n: &str| {
        let d = std::env::temp_dir().join(format!("etiquette-test-{n}-{}", std::process::id()));
        std::fs::read(d.join("trajectories.csv")).unwrap()
    };
    assert!(
        read("replay-a") == read("replay-b"),
        "same seed and faults, different runs"
    );
}

#[test]
fn bad_fault_flags_exit_2_naming_the_flag() {
    for (flags, needle) in [
        (vec!["--drop", "1.5"], "--drop"),
        (vec!["--delay", "2.5"], "faults.delay"),
        (vec!["--burst", "0.1,0.2"], "ENTER,LEAVE,LOSS"),
        (vec!["--partition", "v0001@9..3"], "FROM <= UNTIL"),
        (vec!["--crash", "v9999@3"], "faults.crash[0].vehicle"),
    ] {
        let dir = scratch("badfault");
        let mut args = vec![
            "run",
            "scenarios/cross-smoke.toml",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(&flags);
        let out = etiquette(&args, RUN_DEADLINE);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {stderr}");
        assert!(stderr.contains(needle), "{flags:?}: {stderr}");
    }
}
