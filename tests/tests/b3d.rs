//! The B3D road scenarios as real processes: every file under
//! `scenarios/b3d/`, and the explicit network under `scenarios/explicit/`,
//! runs on two seeds, each a world and one agent process per vehicle over
//! a real zenoh session on loopback.
//!
//! A CI run is the shipped file with a shorter arrival window
//! ([`CI_DURATION_S`] instead of its 120–180 s), written to the test's
//! scratch directory under the same file name; everything else — network,
//! flows, sensing, parameters, drain — is the shipped file's. The full
//! scenarios are the README's table (`scenarios/b3d/table.sh`).
//!
//! Every run must be safe (zero separation violations), agreed
//! (`commit_agreement` 1.0 wherever a commit was made, so the exit code is
//! 0, and `pairwise_agreement` 1.0 at every tick), complete (every vehicle leaves the network) and free of standstills
//! (no `deadlock` event), with no process outliving it.

#![allow(clippy::unwrap_used)] // in tests a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};

use support::{etiquette, leftovers, repo, scratch, summary, RUN_DEADLINE};

/// Seconds of arrivals in a CI run.
const CI_DURATION_S: f64 = 60.0;

/// The seeds every scenario runs on.
const SEEDS: [u64; 2] = [1, 2];

/// The shipped scenario `name`, its arrival window cut to
/// [`CI_DURATION_S`], written into `dir` as `<name>.toml`.
fn shortened(set: &str, name: &str, dir: &Path) -> PathBuf {
    let shipped = repo()
        .join("scenarios")
        .join(set)
        .join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&shipped).unwrap();
    let mut found = 0;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if l.trim_start().starts_with("duration_s") {
                found += 1;
                format!("duration_s = {CI_DURATION_S:.1}")
            } else {
                l.to_owned()
            }
        })
        .collect();
    assert_eq!(found, 1, "{name}: one duration_s line");
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, out.join("\n") + "\n").unwrap();
    path
}

/// Runs `scenarios/<set>/<name>.toml` shortened on every seed and checks
/// the verdict.
fn runs_safe_agreed_and_complete(set: &str, name: &str) {
    let base = scratch(&format!("{set}-{name}"));
    let file = shortened(set, name, &base);
    for seed in SEEDS {
        let dir = base.join(format!("seed{seed}"));
        let d = dir.to_str().unwrap();
        let seed_s = seed.to_string();
        let args = [
            "run",
            file.to_str().unwrap(),
            "--seed",
            seed_s.as_str(),
            "--out",
            d,
        ];
        let out = etiquette(&args, RUN_DEADLINE);
        let stdout = String::from_utf8_lossy(&out.stdout);
        let s = summary(&dir);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{name} seed {seed}: {stdout}\n{}\n{s}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            stdout.contains("SAFE and AGREED"),
            "{name} seed {seed}: {stdout}"
        );
        assert_eq!(s["violations"], 0, "{name} seed {seed}: {s}");
        // `null` when no two vehicles were ever near enough to measure
        if let Some(min) = s["min_separation_m"].as_f64() {
            assert!(min >= 1.0, "{name} seed {seed}: {s}");
        }
        assert!(s["vehicles"].as_u64().unwrap() > 0, "{name} seed {seed}");
        assert_eq!(
            s["completed"], s["vehicles"],
            "{name} seed {seed}: every vehicle leaves: {s}"
        );
        assert_eq!(s["deadlocks"], 0, "{name} seed {seed}: {s}");
        if s["decisions"].as_u64().unwrap() > 0 {
            assert_eq!(s["commit_agreement"], 1.0, "{name} seed {seed}: {s}");
        }
        // Per tick too: every pair of agents whose orders named each other
        // put each other the same way round (measured on every file and
        // both seeds; the group figure is not asserted: an agent newly
        // coupled with a set can order two others differently, and
        // `jnc00` and `jnc07` show it).
        if s["pair_ticks"].as_u64().unwrap() > 0 {
            assert_eq!(s["pairwise_agreement"], 1.0, "{name} seed {seed}: {s}");
        }
        assert_eq!(
            s["disagreement_episodes"].as_array().map(Vec::len),
            Some(0),
            "{name} seed {seed}: {s}"
        );
        // every zone that was crossed is in the per-point summary
        let points = s["points"].as_array().unwrap();
        assert!(!points.is_empty(), "{name}: {s}");
        let crossings: u64 = points
            .iter()
            .map(|p| p["crossings"].as_u64().unwrap())
            .sum();
        assert!(crossings > 0, "{name} seed {seed}: {s}");
        report_has_a_track_per_point(&dir, points.len(), &format!("{name} seed {seed}"));
        assert!(
            leftovers(d).is_empty(),
            "processes outlived {name} seed {seed}"
        );
    }
}

/// The run's report draws a timeline track per conflict point, and every
/// vehicle has a mark on it for its network entry and one per zone it
/// entered (`enter_zone` events).
fn report_has_a_track_per_point(dir: &Path, points: usize, what: &str) {
    let page = std::fs::read_to_string(dir.join("report.html")).unwrap();
    let start = page
        .find(r#"<svg id="timeline""#)
        .unwrap_or_else(|| panic!("{what}: no timeline"));
    let timeline = &page[start..start + page[start..].find("</svg>").unwrap()];
    for i in 0..points {
        assert!(
            timeline.contains(&format!(">point {i} (merge)<"))
                || timeline.contains(&format!(">point {i} (crossing)<"))
                || points == 1,
            "{what}: no timeline track for point {i}"
        );
    }
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    let mut marks: std::collections::BTreeMap<String, usize> = Default::default();
    for line in events.lines() {
        let e: serde_json::Value = serde_json::from_str(line).unwrap();
        if e["event"] == "spawn" || e["event"] == "enter_zone" {
            *marks
                .entry(e["id"].as_str().unwrap().to_owned())
                .or_default() += 1;
        }
    }
    assert!(!marks.is_empty(), "{what}: no vehicle entered");
    for (id, n) in marks {
        let drawn = timeline.matches(&format!(r#"data-id="{id}""#)).count();
        assert_eq!(
            drawn, n,
            "{what}: {id} has {drawn} timeline marks, {n} events"
        );
    }
}

macro_rules! b3d {
    ($($test:ident => $name:literal,)*) => {
        $(
            #[test]
            fn $test() {
                runs_safe_agreed_and_complete("b3d", $name);
            }
        )*

        /// Every file under `scenarios/b3d/` has its test above.
        #[test]
        fn every_b3d_scenario_is_tested() {
            let mut shipped: Vec<String> = std::fs::read_dir(repo().join("scenarios/b3d"))
                .unwrap()
                .filter_map(|e| {
                    let p = e.unwrap().path();
                    (p.extension()? == "toml").then(|| p.file_stem()?.to_str().map(str::to_owned))?
                })
                .collect();
            shipped.sort();
            let mut tested = vec![$($name.to_owned()),*];
            tested.sort();
            assert_eq!(shipped, tested);
        }
    };
}

b3d! {
    jnc00_t_junction => "jnc00",
    jnc01_skewed_t_junction => "jnc01",
    jnc02_four_way => "jnc02",
    jnc03_roundabout => "jnc03",
    jnc04_roundabout_busy_axis => "jnc04",
    jnc05_five_arm_roundabout => "jnc05",
    jnc06_five_arm_roundabout_busy_arm => "jnc06",
    jnc07_four_way_major_minor => "jnc07",
    hwy06_lane_drop => "hwy06",
    hwy07_lane_drop_heavier => "hwy07",
    hwy08_abrupt_closure => "hwy08",
    hwy09_on_ramp => "hwy09",
    hwy10_on_ramp_busier => "hwy10",
    hwy11_steep_on_ramp => "hwy11",
}

/// The explicit network that ships (`scenarios/explicit/staggered.toml`):
/// nodes, edges and routes typed in, its six zones found from the
/// geometry, run like the B3D files.
#[test]
fn explicit_staggered_junction() {
    runs_safe_agreed_and_complete("explicit", "staggered");
}
