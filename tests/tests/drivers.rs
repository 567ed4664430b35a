//! Drivers who are not alike, as real runs: a mixed population is safe and
//! leaves, every agent gives every other vehicle the same slack (private ξ
//! never enters another agent's computation; impatience enters everyone's
//! alike), and impatience bounds the delay of an approach that pure least
//! action starves.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;
use support::{etiquette, repo, scratch, summary, RUN_DEADLINE};

/// The smoke scenario as `name`, with the `[drivers]` section `drivers`,
/// written into `dir`.
fn smoke_with_drivers(dir: &Path, name: &str, drivers: &str) -> std::path::PathBuf {
    let smoke = std::fs::read_to_string(repo().join("scenarios/cross-smoke.toml")).unwrap();
    let text = smoke.replace("name = \"cross-smoke\"", &format!("name = \"{name}\""))
        + "\n[drivers]\n"
        + drivers;
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The smoke scenario's flows with a mixed population and impatience.
fn mixed_smoke(dir: &Path) -> std::path::PathBuf {
    smoke_with_drivers(
        dir,
        "cross-smoke-mixed",
        "impatience_per_s = 0.05\n\n\
         [[drivers.classes]]\nname = \"defensive\"\nshare = 0.4\nxi = -0.4\n\n\
         [[drivers.classes]]\nname = \"aggressive\"\nshare = 0.6\nxi = 0.4\n",
    )
}

fn read_jsonl(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn a_mixed_population_is_safe_leaves_and_each_agent_gives_the_others_the_same_slack() {
    let dir = scratch("drivers-mixed");
    let scenario = mixed_smoke(&dir);
    let out_dir = dir.join("run");
    let out = etiquette(
        &[
            "run",
            scenario.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    // safe and every vehicle out; agents may disagree (exit 6): that is
    // what heterogeneity can cost, and the verdict says so
    assert!(
        matches!(out.status.code(), Some(0 | 6)),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&out_dir);
    assert_eq!(s["violations"], 0, "{stdout}");
    assert_eq!(s["completed"], s["vehicles"], "{stdout}");

    // the truth is in the record, and nowhere an agent reads it from
    let record: Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("drivers.json")).unwrap()).unwrap();
    let xi: BTreeMap<String, f64> = record["drivers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| {
            (
                d["id"].as_str().unwrap().to_owned(),
                d["xi"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(xi.len() as u64, s["vehicles"].as_u64().unwrap());
    assert!(
        xi.values().any(|&x| x < 0.0) && xi.values().any(|&x| x > 0.0),
        "{xi:?}"
    );
    let manifest = std::fs::read_to_string(out_dir.join("manifest.json")).unwrap();
    assert!(
        !manifest.contains("\"class\""),
        "per-vehicle drivers in the manifest"
    );
    // per-class delays in the summary
    let classes: Vec<&str> = s["delay_groups"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["by"] == "drivers")
        .map(|g| g["name"].as_str().unwrap())
        .collect();
    assert!(!classes.is_empty(), "{}", s["delay_groups"]);
    // and in the report, a table of their own
    let report = std::fs::read_to_string(out_dir.join("report.html")).unwrap();
    assert!(report.contains(r#"<table id="delay-groups">"#));
    for c in &classes {
        assert!(
            report.contains(&format!("<td>drivers</td><td>{c}</td>")),
            "{c}"
        );
    }
    // on the crossing timeline, a badge over each crossing of a driver
    // unlike the others' assumption (the mean ξ, 0.08, fits nobody here):
    // filled for the aggressive (0.4), a ring for the defensive (−0.4)
    let drivers: Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("drivers.json")).unwrap()).unwrap();
    let events = read_jsonl(&out_dir.join("events.jsonl"));
    let mut badges = 0;
    for d in drivers["drivers"].as_array().unwrap() {
        let id = d["id"].as_str().unwrap();
        let crossings = events
            .iter()
            .filter(|e| e["event"] == "enter_zone" && e["id"] == id)
            .count();
        let class = match d["class"].as_str().unwrap() {
            "aggressive" => "driver bolder",
            "defensive" => "driver milder",
            other => panic!("{id}: class {other}"),
        };
        let badge = format!(r#"<circle class="{class}" data-id="{id}""#);
        assert_eq!(report.matches(&badge).count(), crossings, "{id} ({class})");
        badges += crossings;
    }
    assert!(badges > 0, "no crossing to mark");
    // and every disagreement episode is one of drivers unlike the assumption
    let episodes = s["disagreement_episodes"].as_array().unwrap().len();
    assert_eq!(
        report.matches(r#"class="episode heterogeneity""#).count(),
        episodes
    );
    assert_eq!(report.matches(r#"class="episode""#).count(), 0);

    // Every audit line lists the slack its agent gave each coupled
    // vehicle. At one tick, two agents give a third vehicle the same slack
    // (the population's mean plus its impatience, from its static
    // `entered_at` and the clock); an agent gives itself what the others
    // give it plus the difference of its private ξ from that mean (or the
    // same, once it has waited at rest long enough to drop it).
    let mut given: BTreeMap<(u64, String), BTreeMap<String, f64>> = BTreeMap::new();
    for id in xi.keys() {
        for line in read_jsonl(&out_dir.join("agents").join(format!("{id}.jsonl"))) {
            let k = line["k"].as_u64().unwrap();
            for (who, slack) in line["coupled"]
                .as_array()
                .unwrap()
                .iter()
                .zip(line["slack"].as_array().unwrap())
            {
                given
                    .entry((k, who.as_str().unwrap().to_owned()))
                    .or_default()
                    .insert(id.clone(), slack.as_f64().unwrap());
            }
        }
    }
    let mean = record["mean_xi"].as_f64().unwrap();
    assert!(
        (mean - 0.08).abs() < 1e-12,
        "the classes' weighted mean: {mean}"
    );
    let (mut third, mut own) = (0, 0);
    for ((k, who), by) in &given {
        let others: Vec<f64> = by
            .iter()
            .filter(|(a, _)| *a != who)
            .map(|(_, &x)| x)
            .collect();
        for w in others.windows(2) {
            assert!((w[0] - w[1]).abs() < 1e-12, "tick {k}, {who}: {by:?}");
            third += 1;
        }
        if let (Some(&mine), Some(&theirs)) = (by.get(who), others.first()) {
            let private = mine - theirs;
            assert!(
                private.abs() < 1e-12 || (private - (xi[who] - mean)).abs() < 1e-12,
                "tick {k}, {who} (ξ {}): {by:?}",
                xi[who]
            );
            own += 1;
        }
    }
    assert!(
        third > 0 && own > 0,
        "the run coupled vehicles: {third} {own}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The southbound p95 delay of `cross-starve` (seed 1) with `impatience`.
fn starved_p95(dir: &Path, impatience: &str) -> f64 {
    let out_dir = dir.join(format!("imp-{impatience}"));
    let out = etiquette(
        &[
            "run",
            "scenarios/cross-starve.toml",
            "--impatience",
            impatience,
            "--out",
            out_dir.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    let s = summary(&out_dir);
    assert_eq!(
        s["violations"],
        0,
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(
        s["completed"],
        s["vehicles"],
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    s["delay_groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["by"] == "route" && g["name"] == "southbound")
        .and_then(|g| g["p95_delay_s"].as_f64())
        .expect("southbound delays")
}

#[test]
fn impatience_bounds_the_delay_of_an_approach_least_action_starves() {
    let dir = scratch("drivers-starve");
    let patient = starved_p95(&dir, "0");
    let impatient = starved_p95(&dir, "0.05");
    // measured at ef7de1e: 92.3 s against 43.5 s
    assert!(
        patient > 60.0,
        "the scenario starves the side road: {patient}"
    );
    assert!(
        impatient < 0.7 * patient,
        "impatience bounds it: {impatient} against {patient}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The smoke scenario with half its drivers aggressive (ξ 1) and half
/// defensive (ξ −1): each agent assumes the mean, 0, for the others.
fn unlike_smoke(dir: &Path) -> std::path::PathBuf {
    smoke_with_drivers(
        dir,
        "cross-smoke-unlike",
        "\n[[drivers.classes]]\nname = \"defensive\"\nshare = 0.5\nxi = -1.0\n\n\
         [[drivers.classes]]\nname = \"aggressive\"\nshare = 0.5\nxi = 1.0\n",
    )
}

#[test]
fn the_report_marks_the_disagreements_of_drivers_unlike_the_assumption() {
    let dir = scratch("drivers-unlike");
    let scenario = unlike_smoke(&dir);
    let out_dir = dir.join("run");
    let out = etiquette(
        &[
            "run",
            scenario.to_str().unwrap(),
            "--seed",
            "12",
            "--out",
            out_dir.to_str().unwrap(),
        ],
        RUN_DEADLINE,
    );
    let s = summary(&out_dir);
    assert_eq!(s["violations"], 0, "{s}");
    // private ξ far from the mean: the agents disagree (seed 12: 30
    // episodes, pairwise agreement 0.76)
    let episodes = s["disagreement_episodes"].as_array().unwrap();
    assert!(!episodes.is_empty(), "{:?}: {s}", out.status);
    let report = std::fs::read_to_string(out_dir.join("report.html")).unwrap();
    // every one of them is drawn as heterogeneity's, none as a plain one,
    // and each tooltip says whose private ξ it was
    assert_eq!(
        report.matches(r#"class="episode heterogeneity""#).count(),
        episodes.len()
    );
    assert_eq!(report.matches(r#"class="episode""#).count(), 0);
    assert!(report.contains("heterogeneity: v"));
    assert!(report.contains("drove as aggressive (private ξ +1.00; the others assumed +0.00)"));
}
