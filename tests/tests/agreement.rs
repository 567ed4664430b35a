//! Agreement per tick (`pairwise_agreement`, `group_agreement`,
//! `disagreement_episodes` in `summary.json`), in real multi-process runs:
//! the figure is 1 where the agents share what they sense, and it can fail
//! where they do not.
//!
//! Both runs are the paper's scenario cut to [`ARRIVALS_S`] of arrivals and
//! [`DRAIN_S`] to drain (about 17 vehicles; a few seconds of wall time
//! each), seed 3.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};

use serde_json::Value;
use support::{etiquette, leftovers, repo, scratch, summary, RUN_DEADLINE};

/// Seconds of arrivals.
const ARRIVALS_S: f64 = 90.0;

/// Seconds to drain.
const DRAIN_S: f64 = 60.0;

/// `scenarios/cross-paper.toml` with its windows cut, written into `dir`.
fn cut_scenario(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("scenarios/cross-paper.toml")).unwrap();
    let mut found = (0, 0);
    let short: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("duration_s") {
                found.0 += 1;
                format!("duration_s = {ARRIVALS_S:.1}")
            } else if l.starts_with("drain_s") {
                found.1 += 1;
                format!("drain_s = {DRAIN_S:.1}")
            } else {
                l.to_owned()
            }
        })
        .collect();
    assert_eq!(
        found,
        (1, 1),
        "cross-paper sets duration_s and drain_s once"
    );
    let path = dir.join("cross-paper-cut.toml");
    std::fs::write(&path, short.join("\n") + "\n").unwrap();
    path
}

/// Runs the cut scenario in lockstep, seed 3, with `flags`; checks it ended
/// with a verdict (not a bad-input or process failure), safely, leaving
/// nothing running; returns the summary and the run directory.
fn run(name: &str, flags: &[&str]) -> (Value, PathBuf) {
    let dir = scratch(name);
    let scenario = cut_scenario(&dir);
    let out_dir = dir.join("run");
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--seed",
        "3",
        "--out",
        out_dir.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    let out = etiquette(&args, RUN_DEADLINE);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // The exit code says how the run ended (a disagreement has its own);
    // 2 would be bad input or a process failure.
    assert!(
        out.status.code().is_some_and(|c| c != 2),
        "{flags:?}: {:?}\n{stderr}",
        out.status
    );
    let s = summary(&out_dir);
    assert_eq!(s["violations"], 0, "{flags:?}: {s}");
    assert!(leftovers(out_dir.to_str().unwrap()).is_empty());
    (s, out_dir)
}

/// The episodes of a summary.
fn episodes(s: &Value) -> &Vec<Value> {
    s["disagreement_episodes"]
        .as_array()
        .expect("disagreement_episodes is an array")
}

#[test]
fn a_clean_lockstep_run_agrees_at_every_tick() {
    let (s, dir) = run("agreement-clean", &[]);
    assert!(
        s["pair_ticks"].as_u64().unwrap() > 100,
        "the agents held orders naming each other: {s}"
    );
    assert_eq!(s["pairwise_agreement"], 1.0, "{s}");
    // This run's figure. Not a law: in longer clean runs an agent newly
    // coupled with a set solves a different problem and can order two
    // others the other way round than they do themselves (cross-paper,
    // seed 1, 300 s: 13 of 2 297 groups), which only the group figure sees.
    assert_eq!(s["group_agreement"], 1.0, "{s}");
    assert!(episodes(&s).is_empty(), "{s}");
    // The same run's decisions were timed, every tick of every agent.
    let ms = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{k} in {s}"));
    let (p50, p99, max) = (
        ms("decision_ms_p50"),
        ms("decision_ms_p99"),
        ms("decision_ms_max"),
    );
    assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{s}");
    // And their CPU time on the deciding thread: some work, never more
    // than the wall time of the same decision (its window lies inside;
    // 2 µs for the two clocks' truncation to whole µs).
    let (c50, c99, cmax) = (
        ms("decision_cpu_ms_p50"),
        ms("decision_cpu_ms_p99"),
        ms("decision_cpu_ms_max"),
    );
    assert!(0.0 < c50 && c50 <= c99 && c99 <= cmax, "{s}");
    assert!(
        c50 <= p50 + 0.002 && c99 <= p99 + 0.002 && cmax <= max + 0.002,
        "{s}"
    );
    let mut decisions = 0;
    for f in std::fs::read_dir(dir.join("agents")).unwrap() {
        let path = f.unwrap().path();
        if !path.to_string_lossy().ends_with(".counts.json") {
            continue;
        }
        let c: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        let (wall, cpu) = (
            c["decision_us"].as_array().unwrap(),
            c["decision_cpu_us"].as_array().unwrap(),
        );
        assert_eq!(wall.len(), cpu.len(), "{}", path.display());
        for (w, c) in wall.iter().zip(cpu) {
            assert!(
                c.as_u64().unwrap() <= w.as_u64().unwrap() + 2,
                "{}: {c} µs of CPU in {w} µs",
                path.display()
            );
        }
        decisions += wall.len();
    }
    assert!(decisions > 100, "{decisions} decisions timed");
    let slowest = s["slowest_decision"]["vehicle"]
        .as_str()
        .expect("slowest vehicle");
    assert!(slowest.starts_with('v'), "{s}");
    assert!(
        s["slowest_decision"]["k"].as_u64().is_some_and(|k| k > 0),
        "{s}"
    );
}

#[test]
fn heavy_delay_makes_agents_disagree() {
    // Half the beacons lost, the rest 5 ticks late plus up to 3 of jitter.
    // Measured: 1 286 pair-ticks, pairwise 0.979, group 0.951, 8 episodes;
    // every neighbouring setting (drop 0.4 or 0.6, delay 4 or 6, jitter 2
    // or 4) disagrees too, with 4 to 8 episodes, and so do seeds 1–5 at
    // this setting (2 to 12).
    let (s, dir) = run(
        "agreement-delay",
        &["--drop", "0.5", "--delay", "5", "--jitter", "3"],
    );
    let pairwise = s["pairwise_agreement"].as_f64().unwrap();
    assert!(pairwise < 1.0, "{s}");
    assert!(pairwise > 0.5, "the agents mostly agree: {s}");
    // (a disagreeing pair need not make its group disagree: a third order
    // at the zone that names neither leaves them out of the common set)
    assert!(s["group_agreement"].as_f64().is_some(), "{s}");
    let eps = episodes(&s);
    assert!(!eps.is_empty(), "{s}");
    // Each episode is well formed, and the disagreeing pair-ticks are
    // covered by the episodes (each at least one tick).
    let ticks = s["pair_ticks"].as_u64().unwrap() as f64;
    let disagreeing = ((1.0 - pairwise) * ticks).round() as u64;
    let mut covered = 0;
    for e in eps {
        let (a, b) = (e["a"].as_str().unwrap(), e["b"].as_str().unwrap());
        assert!(a < b, "{e}");
        let (first, last) = (
            e["first_k"].as_u64().unwrap(),
            e["last_k"].as_u64().unwrap(),
        );
        assert!(first <= last, "{e}");
        covered += last - first + 1;
        for (who, order) in [(a, "a_order"), (b, "b_order")] {
            let o: Vec<&str> = e[order]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_str().unwrap())
                .collect();
            assert!(
                o.contains(&a) && o.contains(&b),
                "{who}'s belief names both: {e}"
            );
        }
        let pos = |order: &str, x: &str| {
            e[order]
                .as_array()
                .unwrap()
                .iter()
                .position(|y| y == x)
                .unwrap()
        };
        assert_ne!(
            pos("a_order", a) < pos("a_order", b),
            pos("b_order", a) < pos("b_order", b),
            "the two beliefs put the pair the other way round: {e}"
        );
    }
    assert_eq!(covered, disagreeing, "{s}");
    // The report draws every episode on the crossing timeline.
    let page = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert_eq!(
        page.matches(r#"<rect class="episode""#).count(),
        eps.len(),
        "one mark per episode"
    );
    let first = &eps[0];
    assert!(
        page.contains(&format!(
            "{} and {} disagreed at point {}",
            first["a"].as_str().unwrap(),
            first["b"].as_str().unwrap(),
            first["point"]
        )),
        "the mark's hover names the pair"
    );
}
