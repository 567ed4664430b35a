//! The control groups, in real multi-process runs: the same runs with the
//! decisions said out loud (`--policy announce`) and with an intersection
//! manager per junction (`--policy reservation`); and the sweep that puts
//! the policies side by side.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use support::{etiquette, leftovers, scratch, smoke_run, summary, BIN, RUN_DEADLINE};

/// Runs the smoke scenario (seed 11) under `flags` into a fresh directory;
/// checks it is safe, that every vehicle left, and that nothing outlived
/// it; returns its summary and directory.
fn run(name: &str, flags: &[&str]) -> (Value, PathBuf) {
    let (out, s, dir) = smoke_run(name, flags);
    let stderr = String::from_utf8_lossy(&out.stderr);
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
            "least-action,announce,reservation,least-action",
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
    assert_eq!(rows.len(), 3, "each policy once: {csv}");
    let policy = |r: &Vec<&str>| r[col("policy")].to_owned();
    assert_eq!(
        rows.iter().map(policy).collect::<Vec<_>>(),
        ["least-action", "announce", "reservation"]
    );
    let decision_msgs = |r: &Vec<&str>| r[col("decision_msgs_per_veh_s")].parse::<f64>().unwrap();
    assert_eq!(decision_msgs(&rows[0]), 0.0, "least action is silent");
    assert!(decision_msgs(&rows[1]) > 0.0, "announce is not");
    assert!(decision_msgs(&rows[2]) > 0.0, "reservation is not");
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
        "heat-throughput_veh_h-reservation",
    ] {
        assert!(html.contains(&format!("id=\"{id}\"")), "{id}");
    }
}

/// The reservation counts of a run's summary.
fn reservations(s: &Value) -> (u64, u64, u64) {
    let n = |k: &str| s["reservations"][k].as_u64().unwrap();
    (n("requests"), n("grants"), n("rejections"))
}

#[test]
fn a_reserving_run_is_safe_complete_and_replays_exactly() {
    let (s, a) = run("reserve-clean-a", &["--policy", "reservation"]);
    assert_eq!(s["policy"], "reservation");
    let (requests, grants, rejections) = reservations(&s);
    assert!(grants > 0 && requests >= grants + rejections, "{s}");
    let wire = &s["wire_per_vehicle_s"];
    for family in ["request", "reply"] {
        assert!(
            wire[family]["messages"].as_f64().unwrap() > 0.0,
            "{family}: {wire}"
        );
    }
    // every grant the manager gave is in its audit, and nobody entered a
    // junction it was not granted: each vehicle's first zone entry comes
    // after a grant to it
    let book = std::fs::read_to_string(a.join("managers").join("0.jsonl")).unwrap();
    let granted: Vec<Value> = book
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|e| e["granted"] == true)
        .collect();
    assert_eq!(granted.len() as u64, grants);
    let events = std::fs::read_to_string(a.join("events.jsonl")).unwrap();
    for e in events
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
    {
        if e["event"] == "enter_zone" {
            let before = granted
                .iter()
                .any(|g| g["id"] == e["id"] && g["t"].as_f64() <= e["t"].as_f64());
            assert!(before, "entered without a grant: {e}");
        }
    }
    // vehicles and manager held the same grants at every tick
    assert_eq!(s["grant_agreement"], 1.0, "{s}");
    assert!(s["grant_ticks"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(s["outcome"], "ok", "{s}");
    let (_, b) = run("reserve-clean-b", &["--policy", "reservation"]);
    assert!(
        trajectories(&a) == trajectories(&b),
        "same seed, same policy, different runs"
    );
}

#[test]
fn a_faulty_reserving_run_is_safe_complete_and_replays_exactly() {
    let flags = [
        "--policy",
        "reservation",
        "--drop",
        "0.3",
        "--jitter",
        "3",
        "--reorder",
        "0.2",
    ];
    let (s, a) = run("reserve-faulty-a", &flags);
    let events = std::fs::read_to_string(a.join("events.jsonl")).unwrap();
    let kinds: Vec<String> = events
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|e| e["event"] == "fault")
        .filter_map(|e| e["message"].as_str().map(str::to_owned))
        .collect();
    for m in ["request", "reply"] {
        assert!(
            kinds.iter().any(|k| k == m),
            "no fault on a {m}: the fault model applies"
        );
    }
    assert!(reservations(&s).1 > 0);
    // a grant whose reply was dropped leaves the manager booking a slot its
    // vehicle does not know it holds: the grant agreement sees it
    let book: Vec<Value> = std::fs::read_to_string(a.join("managers").join("0.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .collect();
    let dropped_replies: Vec<Value> = events
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|e| e["event"] == "fault" && e["fault"] == "drop" && e["message"] == "reply")
        .collect();
    let lost: Vec<&Value> = book
        .iter()
        .filter(|b| b["granted"] == true)
        .filter(|b| {
            dropped_replies
                .iter()
                .any(|e| e["receiver"] == b["id"] && e["reply_k"] == b["k"])
        })
        .collect();
    let lost_grants = lost.len();
    assert!(
        lost_grants > 0,
        "no grant was lost: the check below proves nothing"
    );
    // a vehicle whose request timed out cancels it (AIM's cancel): some
    // booking its vehicle never heard of is freed by that vehicle's Done
    let cancelled = lost.iter().any(|g| {
        book.iter()
            .any(|b| b["done"] == true && b["id"] == g["id"] && b["request_k"] == g["request_k"])
    });
    assert!(cancelled, "no lost grant was cancelled: {lost:?}");
    let unknown = s["grant_disagreement"]["unknown_booking_ticks"]
        .as_u64()
        .unwrap();
    assert!(unknown > 0, "{lost_grants} grants lost, none seen: {s}");
    assert!(s["grant_agreement"].as_f64().unwrap() < 1.0, "{s}");
    assert_eq!(s["outcome"], "disagreed", "{s}");
    let (_, b) = run("reserve-faulty-b", &flags);
    assert!(
        trajectories(&a) == trajectories(&b),
        "same seed, policy and faults, different runs"
    );
}

/// PIDs of the processes whose command line names `dir` and `what`.
fn pids_of(dir: &str, what: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let args: Vec<String> = cmd
                .split(|&b| b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            if args.iter().any(|a| a == dir) && args.iter().any(|a| a == what) {
                out.push(pid);
            }
        }
    }
    out
}

#[test]
fn a_killed_manager_stops_its_vehicles_safely_and_the_run_says_why() {
    let dir = scratch("reserve-killed");
    let d = dir.to_str().unwrap().to_owned();
    let mut child = Command::new(BIN)
        .args([
            "run",
            "scenarios/cross-smoke.toml",
            "--seed",
            "11",
            "--policy",
            "reservation",
            "--out",
            &d,
        ])
        .current_dir(support::repo())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // wait for the manager's first grant, then kill it by its PID
    let book = dir.join("managers").join("0.jsonl");
    let deadline = Instant::now() + RUN_DEADLINE;
    let granted = || {
        std::fs::read_to_string(&book)
            .is_ok_and(|t| t.lines().any(|l| l.contains("\"granted\":true")))
    };
    while !granted() {
        assert!(Instant::now() < deadline, "no grant before the deadline");
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before a grant");
        }
        // (polling a file the manager writes: from outside the run there is
        // no event to wait on)
        std::thread::sleep(Duration::from_millis(20));
    }
    let managers = pids_of(&d, "manager");
    assert_eq!(managers.len(), 1, "one junction, one manager: {managers:?}");
    let status = Command::new("kill")
        .args(["-9", &managers[0].to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    let out = rx
        .recv_timeout(RUN_DEADLINE)
        .expect("the run ended")
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // a process failure, after the verdict and the record
    assert_eq!(out.status.code(), Some(2), "{stdout}\n{stderr}");
    assert!(stderr.contains("manager-0 exited with signal"), "{stderr}");
    let s = summary(&dir);
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(s["managers_lost"], serde_json::json!([0]), "{s}");
    assert!(
        stdout.contains("the reservation manager of junction 0 was lost"),
        "{stdout}"
    );
    assert_eq!(s["outcome"], "stuck", "vehicles without a grant wait: {s}");
    assert!(leftovers(&d).is_empty(), "processes outlived the run");
}
