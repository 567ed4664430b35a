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

/// The smoke scenario's flows with a mixed population and impatience.
fn mixed_smoke(dir: &Path) -> std::path::PathBuf {
    let smoke = std::fs::read_to_string(repo().join("scenarios/cross-smoke.toml")).unwrap();
    let text = smoke.replace("name = \"cross-smoke\"", "name = \"cross-smoke-mixed\"")
        + "\n[drivers]\nimpatience_per_s = 0.05\n\n\
           [[drivers.classes]]\nname = \"defensive\"\nshare = 0.4\nxi = -0.4\n\n\
           [[drivers.classes]]\nname = \"aggressive\"\nshare = 0.6\nxi = 0.4\n";
    let path = dir.join("mixed.toml");
    std::fs::write(&path, text).unwrap();
    path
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
