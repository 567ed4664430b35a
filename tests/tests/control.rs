//! The control group: the same runs with the decisions said out loud
//! (`--policy announce`), in real multi-process runs, and the sweep that
//! puts the policies side by side.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};

use serde_json::Value;
use support::{etiquette, leftovers, scratch, summary, RUN_DEADLINE};

/// Runs the smoke scenario (seed 11) under `flags` into a fresh directory;
/// checks it is safe, that every vehicle left, and that nothing outlived
/// it; returns its summary and directory.
fn run(name: &str, flags: &[&str]) -> (Value, PathBuf) {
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
    let s = summary(&dir);
    assert!(
        matches!(out.status.code(), Some(0 | 6)),
        "{flags:?}: {:?}\n{stderr}",
        out.status
    );
    assert_eq!(s["violations"], 0, "{flags:?}: {s}");
    assert_eq!(
        s["completed"], s["vehicles"],
        "{flags:?}: every vehicle left: {s}"
    );
    assert!(leftovers(d).is_empty(), "processes outlived the run");
    (s, dir)
}

fn trajectories(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("trajectories.csv")).unwrap()
}

/// Hold events of the shield that name vehicles whose announcements did
/// not agree.
fn holds_for_unsaid_orders(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|e| {
            e["event"] == "shield" && e["unagreed"].as_array().is_some_and(|a| !a.is_empty())
        })
        .count()
}

#[test]
fn an_announcing_run_is_safe_complete_and_replays_exactly() {
    let (s, a) = run("announce-clean-a", &["--policy", "announce"]);
    assert_eq!(s["policy"], "announce");
    let wire = &s["wire_per_vehicle_s"];
    assert!(
        wire["announce"]["messages"].as_f64().unwrap() > 0.0,
        "the decisions went on the wire: {wire}"
    );
    assert!(wire["cell"]["messages"].as_f64().unwrap() > 0.0, "{wire}");
    let (_, b) = run("announce-clean-b", &["--policy", "announce"]);
    assert!(
        trajectories(&a) == trajectories(&b),
        "same seed, same policy, different runs"
    );
    // the default policy of the same seed says nothing of its decisions
    let (quiet, _) = run("announce-clean-default", &[]);
    assert!(quiet["wire_per_vehicle_s"]["announce"].is_null(), "{quiet}");
}

#[test]
fn a_faulty_announcing_run_is_safe_complete_and_replays_exactly() {
    let flags = [
        "--policy",
        "announce",
        "--drop",
        "0.3",
        "--jitter",
        "3",
        "--reorder",
        "0.2",
    ];
    let (s, a) = run("announce-faulty-a", &flags);
    let events = std::fs::read_to_string(a.join("events.jsonl")).unwrap();
    let lost_words = events
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|e| e["event"] == "fault" && e["message"] == "announce")
        .count();
    assert!(
        lost_words > 0,
        "the fault model applies to announcements too"
    );
    assert!(s["faults_injected"].as_u64().unwrap() as usize > lost_words);
    let (_, b) = run("announce-faulty-b", &flags);
    assert!(
        trajectories(&a) == trajectories(&b),
        "same seed, policy and faults, different runs"
    );
    // Where the announcements disagree the rule holds a vehicle: with
    // every beacon 6 ticks late and a third of them lost, the agents
    // decide on different snapshots, and some announced order differs.
    let (_, late) = run(
        "announce-late",
        &["--policy", "announce", "--drop", "0.3", "--delay", "6"],
    );
    assert!(
        holds_for_unsaid_orders(&late) > 0,
        "no vehicle was ever held for want of agreement"
    );
}

#[test]
fn a_sweep_puts_the_policies_side_by_side() {
    let dir = scratch("sweep-policies");
    let out = etiquette(
        &[
            "sweep",
            "scenarios/cross-smoke.toml",
            "--drop",
            "0",
            "--delay",
            "0",
            "--seeds",
            "1..1",
            "--jobs",
            "1",
            "--policy",
            "least-action,announce,least-action",
            "--out",
            dir.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2, "each policy once: {csv}");
    let policy = |r: &Vec<&str>| r[col("policy")].to_owned();
    assert_eq!(
        rows.iter().map(policy).collect::<Vec<_>>(),
        ["least-action", "announce"]
    );
    let decision_msgs = |r: &Vec<&str>| r[col("decision_msgs_per_veh_s")].parse::<f64>().unwrap();
    assert_eq!(decision_msgs(&rows[0]), 0.0, "least action is silent");
    assert!(decision_msgs(&rows[1]) > 0.0, "announce is not");
    assert!(rows[1][col("run_dir")].ends_with("-announce"));
    let md = std::fs::read_to_string(dir.join("sweep.md")).unwrap();
    assert!(
        md.contains("| 0 | 0 | least-action |") && md.contains("| 0 | 0 | announce |"),
        "{md}"
    );
    let html = std::fs::read_to_string(dir.join("sweep.html")).unwrap();
    for id in [
        "heat-throughput_veh_h-least-action",
        "heat-throughput_veh_h-announce",
    ] {
        assert!(html.contains(&format!("id=\"{id}\"")), "{id}");
    }
}
