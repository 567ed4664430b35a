//! Faults on the beacon channel and crashed agents, in real multi-process
//! runs: whatever happens to agreement, separation holds and every vehicle
//! that is not lost (or stuck behind a lost one) completes; an agent that
//! dies on its own is lost like a crashed one, and the run's record is
//! still written.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::path::PathBuf;

use serde_json::Value;
use support::{etiquette, leftovers, scratch, smoke_run, summary, RUN_DEADLINE};

/// Runs the smoke scenario (seed 11) with `flags`; checks the verdict is a
/// verdict — ok, disagreed or lost, its exit code the summary's outcome's,
/// never unsafe, stuck, saturated or a failure — zero violations, every
/// surviving vehicle completed, nothing left running; returns the summary.
fn faulty_run(name: &str, flags: &[&str]) -> Value {
    let (out, s, _) = smoke_run(name, flags);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let code = match s["outcome"].as_str() {
        Some("ok") => 0,
        Some("lost") => 5,
        Some("disagreed") => 6,
        other => panic!("{flags:?}: outcome {other:?}: {s}"),
    };
    assert_eq!(
        out.status.code(),
        Some(code),
        "{flags:?}: {:?}\n{stderr}",
        out.status
    );
    assert_eq!(s["violations"], 0, "{flags:?}: {s}");
    assert!(s["min_separation_m"].as_f64().unwrap() >= 1.0, "{s}");
    let n = |k: &str| s[k].as_array().map_or(0, Vec::len) as u64;
    assert_eq!(
        s["completed"].as_u64().unwrap() + n("lost") + n("blocked"),
        s["vehicles"].as_u64().unwrap(),
        "{flags:?}: every surviving vehicle completes: {s}"
    );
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
    assert_eq!(s["outcome"], "lost", "{s}");
    let cause = s["lost_causes"]["v0004"].as_str().unwrap_or("");
    assert!(cause.contains("injected crash"), "{s}");
    assert_eq!(faults_recorded(&s, "crash", "crash"), 1);
}

#[test]
fn a_crash_before_its_vehicle_arrives_waits_for_it_and_one_after_the_run_is_said() {
    // v0008 is asked to crash at 0 s, before its vehicle arrives: it is
    // killed once it has (not dropped, not before the world knows it);
    // v0002's crash comes after the run has ended: said, not injected
    let s = faulty_run(
        "crash-early",
        &["--crash", "v0008@0", "--crash", "v0002@5000"],
    );
    assert_eq!(s["lost"], serde_json::json!(["v0008"]), "{s}");
    assert!(
        s["lost_causes"]["v0008"]
            .as_str()
            .unwrap_or("")
            .contains("injected crash"),
        "{s}"
    );
    assert_eq!(faults_recorded(&s, "crash-early", "crash"), 1);
    let dir =
        std::env::temp_dir().join(format!("etiquette-test-crash-early-{}", std::process::id()));
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let arrival = manifest["demand"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["id"] == "v0008")
        .and_then(|a| a["time_s"].as_f64())
        .expect("v0008 in the demand");
    assert!(arrival > 0.0, "the test needs a vehicle arriving after 0 s");
    let events: Vec<Value> = std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let crash = events
        .iter()
        .find(|e| e["event"] == "fault" && e["vehicle"] == "v0008")
        .expect("v0008's crash event");
    assert!(
        crash["t"].as_f64().unwrap() >= arrival - 1e-9,
        "{crash} before {arrival}"
    );
    assert_eq!(crash["asked_at_s"], 0.0, "{crash}");
    let skipped = events
        .iter()
        .find(|e| e["event"] == "fault_skipped" && e["vehicle"] == "v0002")
        .expect("v0002's crash said to be skipped");
    assert_eq!(skipped["asked_at_s"], 5000.0, "{skipped}");
}

/// The agent processes of a run that `launcher` started: (pid, vehicle
/// id), from `/proc` (the parent's pid, and `agent … --id <id>` on a
/// command line naming `run_dir`).
fn agents_of(launcher: u32, run_dir: &str) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in rd.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        let (Ok(cmd), Ok(stat)) = (
            std::fs::read(e.path().join("cmdline")),
            std::fs::read_to_string(e.path().join("stat")),
        ) else {
            continue;
        };
        // stat: pid (comm) state ppid ...; comm may hold spaces, not ')'
        let fields: Vec<&str> = stat
            .rsplit_once(')')
            .map_or(Vec::new(), |(_, rest)| rest.split_whitespace().collect());
        if fields.first() == Some(&"Z") {
            continue; // exited already, not yet reaped
        }
        let ppid = fields.get(1).and_then(|p| p.parse::<u32>().ok());
        let args: Vec<String> = String::from_utf8_lossy(&cmd)
            .split('\0')
            .map(str::to_owned)
            .collect();
        let is_agent = args.get(1).is_some_and(|a| a == "agent");
        let names_dir = args.iter().any(|a| a == run_dir);
        let id = args
            .iter()
            .position(|a| a == "--id")
            .and_then(|i| args.get(i + 1));
        if let (true, true, Some(launcher_pid), Some(id)) = (is_agent, names_dir, ppid, id) {
            if launcher_pid == launcher {
                out.push((pid, id.clone()));
            }
        }
    }
    out
}

/// Whether `trajectories.csv` of `run_dir` has a row of vehicle `id` (the
/// world inserted it: it is driving in the network).
fn on_the_road(run_dir: &std::path::Path, id: &str) -> bool {
    let needle = format!(",{id},");
    std::fs::read_to_string(run_dir.join("trajectories.csv")).is_ok_and(|t| t.contains(&needle))
}

/// Starts `etiquette run scenarios/cross-smoke.toml --seed 11 --out DIR`
/// with `flags` in the background: the launcher's PID, and the channel on
/// which its output arrives when it exits.
fn smoke_run_in_background(
    d: &str,
    flags: &[&str],
) -> (
    u32,
    std::sync::mpsc::Receiver<std::io::Result<std::process::Output>>,
) {
    use std::process::{Command, Stdio};
    let child = Command::new(support::BIN)
        .args([
            "run",
            "scenarios/cross-smoke.toml",
            "--seed",
            "11",
            "--out",
            d,
        ])
        .args(flags)
        .current_dir(support::repo())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let launcher = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    (launcher, rx)
}

#[test]
fn an_agent_killed_from_outside_is_lost_and_the_record_is_written() {
    use std::process::Command;
    use std::time::{Duration, Instant};
    let dir = scratch("sigkill");
    let d = dir.to_str().unwrap().to_owned();
    let (launcher, rx) = smoke_run_in_background(&d, &[]);
    // wait (bounded) for an agent of this run whose vehicle is on the road
    // — the latest to enter, the likeliest to be driving still — and kill
    // it; the file and the process list are polled, there being no event
    // to await across processes
    let deadline = Instant::now() + Duration::from_secs(120);
    let id = loop {
        let found = agents_of(launcher, &d)
            .into_iter()
            .filter(|(_, id)| on_the_road(&dir, id))
            .max_by(|a, b| a.1.cmp(&b.1));
        if let Some((pid, id)) = found {
            let killed = Command::new("kill")
                .args(["-9", &pid.to_string()])
                .status()
                .unwrap();
            if killed.success() {
                break id;
            }
        }
        assert!(
            Instant::now() < deadline,
            "no agent of the run was seen driving within 120 s"
        );
        assert!(
            rx.try_recv().is_err(),
            "the run ended before an agent could be killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = match rx.recv_timeout(RUN_DEADLINE) {
        Ok(out) => out.unwrap(),
        Err(_) => {
            let _ = Command::new("kill")
                .args(["-9", &launcher.to_string()])
                .status();
            panic!("the run did not finish within {RUN_DEADLINE:?}");
        }
    };
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    // the process failure decides the exit code, after the verdict
    assert_eq!(out.status.code(), Some(2), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("LOST"), "{stdout}");
    assert!(
        stderr.contains("process failure") && stderr.contains(&id),
        "{stderr}"
    );
    assert!(dir.join("report.html").is_file(), "no report.html");
    let s = summary(&dir);
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(s["outcome"], "lost", "{s}");
    assert!(
        s["lost"]
            .as_array()
            .unwrap()
            .iter()
            .any(|x| x == id.as_str()),
        "{id} not lost: {s}"
    );
    let cause = s["lost_causes"][id.as_str()].as_str().unwrap_or("");
    assert!(cause.contains("SIGKILL"), "cause of {id}: {cause:?}");
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    assert!(
        events
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .any(|e| e["event"] == "agent_died" && e["id"] == id.as_str()),
        "no agent_died event for {id}"
    );
    assert!(leftovers(&d).is_empty(), "processes outlived the run");
}

/// An agent that dies before it ever declares its liveliness token: the
/// world waits for it the agent timeout, its vehicle enters lost, and the
/// run's record is written. The death is made certain, not raced: the last
/// vehicle's audit path is taken by a directory before its agent starts, so
/// the agent cannot create its audit and exits (it keeps its audit before
/// it takes the road).
#[test]
fn an_agent_that_dies_before_it_comes_up_is_lost_and_the_record_is_written() {
    use std::time::{Duration, Instant};
    let dir = scratch("never-up");
    let d = dir.to_str().unwrap().to_owned();
    let (_, rx) = smoke_run_in_background(&d, &["--agent-timeout-s", "3"]);
    // the launcher has written the manifest and spawned the first agent
    // (so it has cleared `agents/`): the last vehicle's agent is still
    // seconds of simulated time away
    let deadline = Instant::now() + Duration::from_secs(120);
    let (first, last) = loop {
        let ids = std::fs::read(dir.join("manifest.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
            .and_then(|m| {
                let mut demand: Vec<(f64, String)> = m["demand"]
                    .as_array()?
                    .iter()
                    .map(|a| {
                        (
                            a["time_s"].as_f64().unwrap(),
                            a["id"].as_str().unwrap().to_owned(),
                        )
                    })
                    .collect();
                demand.sort_by(|a, b| a.0.total_cmp(&b.0));
                Some((demand.first()?.1.clone(), demand.last()?.1.clone()))
            });
        if let Some((first, last)) = ids {
            if dir.join("logs").join(format!("{first}.log")).is_file() {
                break (first, last);
            }
        }
        assert!(
            Instant::now() < deadline,
            "the run did not start within 120 s"
        );
        assert!(rx.try_recv().is_err(), "the run ended before it started");
        std::thread::sleep(Duration::from_millis(5));
    };
    std::fs::create_dir_all(dir.join("agents").join(format!("{last}.jsonl"))).unwrap();
    assert!(
        !dir.join("logs").join(format!("{last}.log")).exists(),
        "{last}'s agent started before its audit path was taken (first {first})"
    );
    let out = match rx.recv_timeout(RUN_DEADLINE) {
        Ok(out) => out.unwrap(),
        Err(_) => panic!("the run did not finish within {RUN_DEADLINE:?}"),
    };
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(2), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("LOST"), "{stdout}");
    assert!(dir.join("report.html").is_file(), "no report.html");
    let s = summary(&dir);
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(s["outcome"], "lost", "{s}");
    let named = |field: &str| {
        s[field]
            .as_array()
            .is_some_and(|a| a.iter().any(|x| x == last.as_str()))
    };
    assert!(named("lost") && named("never_up"), "{last}: {s}");
    let cause = s["lost_causes"][last.as_str()].as_str().unwrap_or("");
    assert!(
        cause.starts_with("exited with"),
        "cause of {last}: {cause:?}"
    );
    let log = std::fs::read_to_string(dir.join("logs").join(format!("{last}.log"))).unwrap();
    assert!(
        log.contains("writing the audit file"),
        "{last}'s log: {log}"
    );
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    let has = |what: &str| {
        events
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .any(|e| e["event"] == what && e["id"] == last.as_str())
    };
    assert!(
        has("agent_missing") && has("agent_died"),
        "{last}: {events}"
    );
    // every other vehicle still completed
    assert_eq!(
        s["completed"].as_u64().unwrap() + 1,
        s["vehicles"].as_u64().unwrap(),
        "{s}"
    );
    assert!(leftovers(&d).is_empty(), "processes outlived the run");
}

#[test]
fn a_faulty_lockstep_run_replays_exactly() {
    let flags = ["--drop", "0.3", "--jitter", "3", "--reorder", "0.2"];
    faulty_run("replay-a", &flags);
    faulty_run("replay-b", &flags);
    let read = |n: &str, file: &str| {
        let d = std::env::temp_dir().join(format!("etiquette-test-{n}-{}", std::process::id()));
        std::fs::read(d.join(file)).unwrap()
    };
    assert!(
        read("replay-a", "trajectories.csv") == read("replay-b", "trajectories.csv"),
        "same seed and faults, different runs"
    );
    // and the same record: every event, every fault record to its tick
    let events = read("replay-a", "events.jsonl");
    assert!(
        String::from_utf8_lossy(&events).contains("\"event\":\"fault\""),
        "the run recorded its faults"
    );
    assert!(
        events == read("replay-b", "events.jsonl"),
        "same seed and faults, different events"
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

/// Runs cross-paper with `flags` and checks it safe, never stuck, and
/// every vehicle out; its summary.
fn paper_run_completes(name: &str, flags: &[&str]) -> Value {
    run_completes("scenarios/cross-paper.toml", name, flags).0
}

/// Runs `scenario` with `flags` and checks it safe, never stuck, and every
/// vehicle out; its summary and its run directory.
fn run_completes(scenario: &str, name: &str, flags: &[&str]) -> (Value, PathBuf) {
    let dir = scratch(name);
    let d = dir.to_str().unwrap().to_owned();
    let mut args = vec!["run", scenario, "--out", &d];
    args.extend_from_slice(flags);
    let out = etiquette(&args, RUN_DEADLINE);
    let s = summary(&dir);
    assert!(leftovers(&d).is_empty(), "processes outlived the run");
    let code = match s["outcome"].as_str() {
        Some("ok") => 0,
        Some("disagreed") => 6,
        other => panic!("{flags:?}: outcome {other:?}: {s}"),
    };
    assert_eq!(out.status.code(), Some(code), "{flags:?}: {s}");
    assert_eq!(s["violations"], 0, "{flags:?}: {s}");
    assert_eq!(
        s["completed"], s["vehicles"],
        "{flags:?}: every vehicle leaves: {s}"
    );
    assert_eq!(s["deadlocks"], 0, "{flags:?}: {s}");
    (s, dir)
}

#[test]
fn the_issues_stale_setting_lets_every_vehicle_of_the_paper_scenario_out() {
    // Issue 11's own setting: half the beacons lost, the rest 10 ticks
    // late with up to 5 of jitter, a fifth reordered. With 4 s turns one
    // road kept the junction and 15 of 81 vehicles were still queued at
    // the end (saturated); with a cycle of 100 s every vehicle leaves.
    paper_run_completes(
        "stale-setting",
        &[
            "--seed",
            "3",
            "--drop",
            "0.5",
            "--delay",
            "10",
            "--jitter",
            "5",
            "--reorder",
            "0.2",
        ],
    );
}

#[test]
fn a_head_bound_at_an_empty_junction_goes_once_the_other_road_is_drained() {
    // At a delay of 5 ticks a head of seed 1 was bound at its line as the
    // other road's turn began; that road's last vehicle left at 320 s and
    // the head stood until its own turn, 30 s later: stuck (24.5 s still).
    // Released once the last vehicle of the other road is seen out, it
    // goes, and nothing stands still for 20 s.
    let s = paper_run_completes("drained", &["--seed", "1", "--delay", "5"]);
    assert!(s["longest_standstill_s"].as_f64().unwrap() < 20.0, "{s}");
}

#[test]
fn a_head_bound_at_a_junction_that_emptied_before_it_came_withdraws_and_goes() {
    // b3d/jnc02, seed 3, delay 5 with jitter 10, a long drain: the east
    // arm's head came 2.3 s after the north arm's last vehicle had left,
    // so it never saw that vehicle go, and the drain never released it;
    // bound, it stood alone at an empty junction for its turn, 32.5 s
    // (stuck, at 59466db). At a quiet junction it now withdraws its
    // binding (creeping on until no beacon anybody can still hold shows it
    // bound) and goes; every vehicle leaves, and the run records it.
    let (s, dir) = run_completes(
        "scenarios/b3d/jnc02.toml",
        "withdraw",
        &[
            "--seed",
            "3",
            "--delay",
            "5",
            "--jitter",
            "10",
            "--drain-s",
            "600",
        ],
    );
    assert!(s["longest_standstill_s"].as_f64().unwrap() < 20.0, "{s}");
    let events = std::fs::read_to_string(dir.join("events.jsonl")).expect("the run's events");
    let released = events
        .lines()
        .filter(|l| l.contains(r#""event":"withdrawal""#) && l.contains(r#""action":"released""#))
        .count();
    assert!(
        released >= 1,
        "a head was released by withdrawing its binding"
    );
}
