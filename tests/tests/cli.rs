//! End-to-end tests: the real `etiquette` binary, real processes, a real
//! zenoh session on loopback. Every run has its own output directory and
//! key prefix; every child is waited for with a deadline and killed by PID
//! if it overruns.

mod support;

use std::time::Duration;

use serde_json::Value;

use support::{etiquette, leftovers, repo, scratch, summary, RUN_DEADLINE};

/// Runs `etiquette args` within the deadline and checks that it exits
/// `code`; its stdout.
fn run_exits(args: &[&str], code: i32) -> String {
    let out = etiquette(args, RUN_DEADLINE);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(
        out.status.code(),
        Some(code),
        "{args:?}\nstdout: {stdout}\nstderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn smoke_run_is_safe_agreed_and_complete() {
    let dir = scratch("smoke");
    let stdout = run_exits(
        &[
            "run",
            "scenarios/cross-smoke.toml",
            "--out",
            dir.to_str().unwrap(),
        ],
        0,
    );
    assert!(stdout.contains("SAFE and AGREED"), "{stdout}");
    assert!(
        stdout.contains("pairwise agreement") && stdout.contains("commit agreement"),
        "{stdout}"
    );
    let s = summary(&dir);
    assert_eq!(s["outcome"], "ok");
    assert_eq!(s["violations"], 0);
    assert_eq!(s["commit_agreement"], 1.0);
    assert!(s["decisions"].as_u64().unwrap() > 0);
    assert_eq!(s["completed"], s["vehicles"]);
    for field in [
        "vehicles",
        "completed",
        "violations",
        "min_separation_m",
        "commit_agreement",
        "pairwise_agreement",
        "group_agreement",
        "disagreement_episodes",
        "outcome",
        "queued_outside_at_end",
        "in_network_at_end",
        "longest_no_progress_s",
        "lost_causes",
        "throughput_veh_h",
        "mean_delay_s",
        "p95_delay_s",
        "max_delay_s",
        "mean_batch_length",
        "wall_s",
        "sim_s",
        "seed",
        "policy",
        "mode",
    ] {
        assert!(s.get(field).is_some(), "summary lacks {field}");
    }
    assert!(s["min_separation_m"].as_f64().unwrap() >= 1.0);
    // every agent wrote its audit, and nothing of the run is left running
    let agents = std::fs::read_dir(dir.join("agents"))
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.ends_with(".jsonl") && name.matches('.').count() == 1
        })
        .count();
    assert_eq!(agents as u64, s["vehicles"].as_u64().unwrap());
    assert!(leftovers(dir.to_str().unwrap()).is_empty());
}

/// Lockstep determinism: the same seed twice gives byte-identical
/// trajectories (and a different seed a different run).
/// `etiquette run … | head -1`: the reader goes away after the verdict;
/// the run still exits 0 with its record on disk, and nothing panics on
/// the closed stdout.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::io::{BufRead, BufReader, Read};
    use std::process::{Command, Stdio};
    let dir = scratch("closed-stdout");
    let mut child = Command::new(support::BIN)
        .args([
            "run",
            "scenarios/cross-smoke.toml",
            "--out",
            dir.to_str().unwrap(),
        ])
        .current_dir(repo())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let (stdout, mut stderr) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut first = String::new();
        let _ = BufReader::new(stdout).read_line(&mut first);
        // the pipe's read end closes here, as `head -1`'s does
        let mut err = String::new();
        let _ = stderr.read_to_string(&mut err);
        let _ = tx.send((first, err, child.wait()));
    });
    let Ok((first, err, status)) = rx.recv_timeout(RUN_DEADLINE) else {
        let _ = Command::new("kill").arg("-9").arg(pid.to_string()).status();
        panic!("the run did not finish within {RUN_DEADLINE:?}");
    };
    assert!(first.contains("SAFE and AGREED"), "{first}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(status.unwrap().code(), Some(0), "{err}");
    assert!(dir.join("summary.json").is_file() && dir.join("report.html").is_file());
}

/// `kill -TERM` on the launcher mid-run (how a service manager or a CI
/// timeout stops it): it stops its world and agents before it exits, and
/// leaves no process of the run behind.
#[test]
fn a_terminated_run_leaves_no_process_behind() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let dir = scratch("terminated");
    let mut child = Command::new(support::BIN)
        .args([
            "run",
            "scenarios/cross-paper.toml",
            "--out",
            dir.to_str().unwrap(),
        ])
        .current_dir(repo())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id().to_string();
    let needle = dir.to_str().unwrap().to_owned();
    // wait for the run's agents to be up (a process of the run directory
    // besides the world), with a deadline
    let up_by = Instant::now() + RUN_DEADLINE;
    while leftovers(&needle).len() < 2 {
        if Instant::now() > up_by || child.try_wait().unwrap().is_some() {
            let _ = Command::new("kill").args(["-9", &pid]).status();
            panic!("no agents came up within {RUN_DEADLINE:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let gone_by = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if Instant::now() > gone_by {
            let _ = Command::new("kill").args(["-9", &pid]).status();
            panic!("the launcher did not exit within 30 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_ne!(status.code(), Some(0), "an interrupted run is no success");
    let left = leftovers(&needle);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn lockstep_runs_are_reproducible() {
    let (a, b) = (scratch("det-a"), scratch("det-b"));
    for d in [&a, &b] {
        let out = etiquette(
            &[
                "run",
                "scenarios/cross-smoke.toml",
                "--seed",
                "11",
                "--out",
                d.to_str().unwrap(),
            ],
            RUN_DEADLINE,
        );
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let ta = std::fs::read(a.join("trajectories.csv")).unwrap();
    let tb = std::fs::read(b.join("trajectories.csv")).unwrap();
    assert!(ta.len() > 1000);
    assert!(ta == tb, "same seed, different trajectories");
    // a different seed draws a different run
    let c = scratch("det-c");
    let out = etiquette(
        &[
            "run",
            "scenarios/cross-smoke.toml",
            "--seed",
            "12",
            "--out",
            c.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    assert_eq!(out.status.code(), Some(0));
    assert!(std::fs::read(c.join("trajectories.csv")).unwrap() != ta);
}

#[test]
fn killed_agent_is_noticed_through_liveliness() {
    let dir = scratch("crash");
    // lost: exit 5, in its own words
    let stdout = run_exits(
        &[
            "run",
            "scenarios/cross-smoke.toml",
            "--crash",
            "v0003@10",
            "--out",
            dir.to_str().unwrap(),
        ],
        5,
    );
    assert!(stdout.starts_with("LOST"), "{stdout}");
    let s = summary(&dir);
    assert_eq!(s["outcome"], "lost");
    assert_eq!(s["lost"], serde_json::json!(["v0003"]));
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    assert!(events
        .lines()
        .any(|l| l.contains("\"agent_lost\"") && l.contains("v0003")));
    // the world brought the lost vehicle to rest: its last recorded speed is 0
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let last = traj
        .lines()
        .rfind(|l| l.split(',').nth(2) == Some("v0003"))
        .expect("v0003 rows");
    let v: f64 = last.split(',').nth(5).unwrap().parse().unwrap();
    assert!(
        v == 0.0 || s["completed"].as_u64() == s["vehicles"].as_u64(),
        "lost vehicle still moving: {last}"
    );
    assert!(leftovers(dir.to_str().unwrap()).is_empty());
}

#[test]
fn bad_scenarios_and_flags_exit_2_with_a_clear_message() {
    let dir = scratch("bad");
    let missing = etiquette(&["run", "scenarios/nope.toml"], Duration::from_secs(60));
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.toml"));
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(repo().join("scenarios/cross-smoke.toml"))
        .unwrap()
        .replace("rate_veh_h = 450.0", "rate_veh_h = -3.0");
    assert!(text.contains("-3.0"), "the smoke scenario changed shape");
    std::fs::write(&bad, text).unwrap();
    let out = etiquette(&["run", bad.to_str().unwrap()], Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("rate_veh_h") && err.contains("bad.toml"),
        "{err}"
    );
    // a drain past the scenario's bound names the field and the flag
    let long = etiquette(
        &["run", "scenarios/cross-smoke.toml", "--drain-s", "99999"],
        Duration::from_secs(60),
    );
    assert_eq!(long.status.code(), Some(2));
    let err = String::from_utf8_lossy(&long.stderr);
    assert!(
        err.contains("drain_s") && err.contains("--drain-s"),
        "{err}"
    );
    for args in [
        &["run", "scenarios/cross-smoke.toml", "--mode", "fast"][..],
        &["run", "scenarios/cross-smoke.toml", "--crash", "v1"][..],
        &[
            "run",
            "scenarios/cross-smoke.toml",
            "--agent-timeout-s",
            "-1",
        ][..],
        &["frobnicate"][..],
    ] {
        let out = etiquette(args, Duration::from_secs(60));
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!out.stderr.is_empty());
    }
}

#[test]
fn solve_json_matches_brute_force_and_lists_orders() {
    let dp = etiquette(
        &[
            "solve",
            "examples/snapshots/yield.json",
            "--json",
            "--all-orders",
        ],
        Duration::from_secs(60),
    );
    assert_eq!(dp.status.code(), Some(0));
    let stdout = String::from_utf8(dp.stdout).unwrap();
    assert_eq!(stdout.trim().lines().count(), 1, "exactly one JSON object");
    let v: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["method"], "dp");
    let brute = etiquette(
        &[
            "solve",
            "examples/snapshots/yield.json",
            "--json",
            "--method",
            "brute",
        ],
        Duration::from_secs(60),
    );
    let b: Value = serde_json::from_slice(&brute.stdout).unwrap();
    assert_eq!(v["order"], b["order"]);
    assert_eq!(v["cost"], b["cost"]);
    assert!(
        b.get("alternatives").is_none(),
        "alternatives only with --all-orders"
    );
    let alts = v["alternatives"].as_array().unwrap();
    assert_eq!(alts.len(), 2);
    assert_eq!(alts[0]["order"], v["order"]);
    assert_eq!(alts[0]["cost"], v["cost"]);
    // the TOML snapshot solves too, and the human output names the runner-up
    let t = etiquette(
        &["solve", "examples/snapshots/queue.toml"],
        Duration::from_secs(60),
    );
    assert_eq!(t.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&t.stdout).contains("runner-up"));
}

#[test]
fn bad_snapshots_exit_2_naming_the_field() {
    let dir = scratch("snap");
    for (body, needle) in [
        (
            r#"{"vehicles":[{"id":"a","lane":"s","distance_m":-2,"speed_mps":1}]}"#,
            "vehicles[0].distance_m",
        ),
        (
            r#"{"vehicles":[{"id":"a","lane":"s","distance_m":2,"speed_mps":1e999}]}"#,
            "",
        ),
        (
            r#"{"vehicles":[{"id":"a","lane":"s","distance_m":2,"speed_mps":1},{"id":"a","lane":"w","distance_m":3,"speed_mps":1}]}"#,
            "vehicles[1].id",
        ),
        (
            r#"{"params":{"speed":1},"vehicles":[]}"#,
            "unknown field `speed`",
        ),
        (r#"not json"#, ""),
    ] {
        let f = dir.join("s.json");
        std::fs::write(&f, body).unwrap();
        let out = etiquette(
            &["solve", f.to_str().unwrap(), "--json"],
            Duration::from_secs(60),
        );
        assert_eq!(out.status.code(), Some(2), "{body}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(needle) && err.contains("s.json"),
            "{body}: {err}"
        );
    }
    let out = etiquette(
        &["solve", dir.join("missing.json").to_str().unwrap()],
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.json"));
}

/// The smoke scenario with `drain_s` replaced, written into `dir`.
fn smoke_with_drain(dir: &std::path::Path, drain_s: f64) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo().join("scenarios/cross-smoke.toml"))
        .expect("the smoke scenario is in the repository");
    let changed = text.replace("drain_s = 120.0", &format!("drain_s = {drain_s:.1}"));
    assert!(changed != text, "the smoke scenario changed shape");
    let path = dir.join("smoke-drain.toml");
    std::fs::write(&path, changed).expect("the test's scratch directory is writable");
    path
}

/// Runs `scenario` into `dir/run`, expecting exit 4 (saturated): the run
/// directory and stdout.
fn run_saturated(
    dir: &std::path::Path,
    scenario: &std::path::Path,
) -> (std::path::PathBuf, String) {
    let run_dir = dir.join("run");
    let stdout = run_exits(
        &[
            "run",
            scenario.to_str().expect("a UTF-8 path"),
            "--out",
            run_dir.to_str().expect("a UTF-8 path"),
        ],
        4,
    );
    (run_dir, stdout)
}

#[test]
fn a_drain_too_short_for_the_traffic_is_saturated_and_exits_4() {
    // 3 s of drain: the last arrivals are still on the road when it ends
    let dir = scratch("saturated");
    let scenario = smoke_with_drain(&dir, 3.0);
    let (run_dir, stdout) = run_saturated(&dir, &scenario);
    assert!(stdout.starts_with("SATURATED"), "{stdout}");
    assert!(!stdout.contains("SAFE and AGREED"), "{stdout}");
    let s = summary(&run_dir);
    assert_eq!(s["outcome"], "saturated");
    let n = |k: &str| s[k].as_u64().unwrap();
    assert!(n("in_network_at_end") > 0, "{s}");
    assert_eq!(
        n("in_network_at_end") + n("queued_outside_at_end"),
        n("vehicles") - n("completed"),
        "every vehicle that did not leave is queued or on the road: {s}"
    );
    assert!(s["last_done_s"].as_f64().unwrap() > 0.0, "{s}");
    assert!(leftovers(run_dir.to_str().unwrap()).is_empty());
}

/// Demand far above what the junction serves (1 800 veh/h on each road):
/// the queue outside the network grows, but only the first
/// `AGENTS_QUEUED_PER_LANE` (3) of each entry lane hold a process, so the
/// processes of the run stay bounded by what the network holds.
#[test]
fn a_queue_outside_the_network_holds_few_processes_however_long_it_grows() {
    let dir = scratch("queue-bound");
    let text = std::fs::read_to_string(repo().join("scenarios/cross-smoke.toml")).unwrap();
    let changed = text
        .replace("rate_veh_h = 450.0", "rate_veh_h = 1800.0")
        .replace("drain_s = 120.0", "drain_s = 10.0");
    assert!(
        changed.matches("1800.0").count() == 2,
        "the smoke scenario changed shape"
    );
    let scenario = dir.join("smoke-queue.toml");
    std::fs::write(&scenario, changed).unwrap();
    let (run_dir, stdout) = run_saturated(&dir, &scenario);
    assert!(stdout.starts_with("SATURATED"), "{stdout}");
    let s = summary(&run_dir);
    let n = |k: &str| s[k].as_u64().unwrap();
    assert_eq!(n("violations"), 0, "{s}");
    assert!(n("peak_queued_outside") >= 15, "no long queue formed: {s}");
    // two entry lanes, three agents each at most
    assert!(
        (1..=6).contains(&n("peak_agents_queued")),
        "agents of queued vehicles: {s}"
    );
    // every process: the launcher, the world, the agents of vehicles in
    // the network, of the queues' heads, and of a few just out, exiting
    let bound = n("peak_in_network") + 6 + 2 + 3;
    assert!(
        n("peak_processes") <= bound,
        "{} processes at once, more than {bound}: {s}",
        n("peak_processes")
    );
    assert!(leftovers(run_dir.to_str().unwrap()).is_empty());
}

/// A street grid (`scenarios/grid-small.toml` cut to 2 × 2 junctions and
/// 20 s of arrivals): routes that cross and turn at several junctions
/// run safe, agreed, and every vehicle leaves.
#[test]
fn a_street_grid_run_is_safe_and_every_vehicle_leaves() {
    let dir = scratch("grid");
    let text = std::fs::read_to_string(repo().join("scenarios/grid-small.toml")).unwrap();
    let changed = text
        .replace("rows = 3", "rows = 2")
        .replace("cols = 3", "cols = 2")
        .replace("duration_s = 60.0", "duration_s = 20.0");
    // the 2 x 2 grid has no third street: keep the flows of the first two
    let mut kept = String::new();
    for block in changed.split("\n\n") {
        if block.contains("3-") && block.starts_with("[[flows]]") {
            continue;
        }
        kept.push_str(block);
        kept.push_str("\n\n");
    }
    assert!(
        kept.matches("[[flows]]").count() == 24,
        "grid-small changed shape"
    );
    let scenario = dir.join("grid-2x2.toml");
    std::fs::write(&scenario, kept).unwrap();
    let run_dir = dir.join("run");
    let stdout = run_exits(
        &[
            "run",
            scenario.to_str().unwrap(),
            "--out",
            run_dir.to_str().unwrap(),
        ],
        0,
    );
    assert!(stdout.starts_with("SAFE and AGREED"), "{stdout}");
    let s = summary(&run_dir);
    assert_eq!(s["violations"], 0, "{s}");
    assert_eq!(s["completed"], s["vehicles"], "{s}");
    assert!(s["vehicles"].as_u64().unwrap() >= 5, "{s}");
    // what the agents listened to, and what the router cost, are recorded
    let n = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{k} in {s}"));
    assert!(n("subscriptions_per_agent_median") >= 1.0, "{s}");
    assert!(
        n("subscriptions_per_agent_max") >= n("subscriptions_per_agent_median"),
        "{s}"
    );
    assert!(n("declarations_per_agent_s") > 0.0, "{s}");
    // a block subscriber holds cells: never more blocks than cells watched
    assert!(
        n("cells_per_agent_max") >= n("subscriptions_per_agent_max")
            && n("cells_per_agent_median") >= n("subscriptions_per_agent_median"),
        "{s}"
    );
    assert!(
        n("beacons_outside_cells_per_agent_tick") <= n("beacons_per_agent_tick"),
        "{s}"
    );
    // moving vehicles re-declare: some agent declared more subscribers in
    // all than it ever held at once
    let redeclared = std::fs::read_dir(run_dir.join("agents"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".counts.json"))
        .any(|p| {
            let c: Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
            c["declarations"].as_u64().unwrap() > c["peak_subscriptions"].as_u64().unwrap()
        });
    assert!(redeclared, "no agent re-declared a subscription: {s}");
    assert!(n("launcher_cpu_s") > 0.0, "{s}");
    // some vehicle turned at its second junction (and left, as all did)
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run_dir.join("manifest.json")).unwrap()).unwrap();
    assert!(
        manifest["demand"].as_array().unwrap().iter().any(|a| {
            let r = a["route"].as_str().unwrap();
            r.ends_with("-left") || r.ends_with("-right")
        }),
        "no turning route in the demand"
    );
    assert!(leftovers(run_dir.to_str().unwrap()).is_empty());
}

#[test]
fn a_vehicle_that_hears_nobody_leaves_traffic_stuck_and_exits_3() {
    // v0003 is partitioned for the whole run: blind, it never commits, so
    // it and the vehicles behind it stand before the zone for good; no
    // agent was lost, so this is stuck, never "SAFE and AGREED"
    let dir = scratch("stuck");
    let stdout = run_exits(
        &[
            "run",
            "scenarios/cross-smoke.toml",
            "--partition",
            "v0003@0..1000",
            "--out",
            dir.to_str().unwrap(),
        ],
        3,
    );
    assert!(stdout.starts_with("STUCK"), "{stdout}");
    let s = summary(&dir);
    assert_eq!(s["outcome"], "stuck");
    assert_eq!(s["violations"], 0, "{s}");
    assert!(
        s["deadlocks"].as_u64().unwrap() > s["deadlocks_behind_lost"].as_u64().unwrap(),
        "{s}"
    );
    assert!(s["completed"].as_u64() < s["vehicles"].as_u64(), "{s}");
    assert!(leftovers(dir.to_str().unwrap()).is_empty());
}
