//! `etiquette report` end to end: a real smoke run (which writes its report
//! and, with `--mcap`, its MCAP file), the page's content, the page in
//! headless Chromium, and the MCAP file read back.
//!
//! Every child process runs in its own process group with a deadline; one
//! that overruns is killed with its whole group and reaped.

use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::{mpsc, OnceLock};
use std::time::Duration;

use serde_json::Value;

mod support;
use support::{leftovers, repo, scratch, BIN, RUN_DEADLINE};

const BROWSER_DEADLINE: Duration = Duration::from_secs(90);

/// Runs `cmd` in its own process group; past `deadline` the whole group
/// is killed and the child reaped, and the test fails naming `what`.
fn run_bounded(mut cmd: Command, what: &str, deadline: Duration) -> Output {
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {what}: {e}"));
    let pid = child.id();
    let (tx, rx) = mpsc::channel();
    let waiter = std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(deadline) {
        Ok(out) => {
            let _ = waiter.join();
            out.unwrap_or_else(|e| panic!("waiting for {what}: {e}"))
        }
        Err(_) => {
            let _ = Command::new("kill")
                .args(["-9", "--", &format!("-{pid}")])
                .status();
            let _ = waiter.join();
            panic!("{what} did not finish within {deadline:?}; killed its process group");
        }
    }
}

fn etiquette(args: &[&str], deadline: Duration) -> Output {
    let mut cmd = Command::new(BIN);
    cmd.args(args).current_dir(repo());
    run_bounded(cmd, &format!("etiquette {args:?}"), deadline)
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// One smoke run for every test here, with its MCAP file.
fn smoke_run() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("report-smoke");
        let mcap = dir.join("run.mcap");
        let out = etiquette(
            &[
                "run",
                "scenarios/cross-smoke.toml",
                "--out",
                dir.to_str().expect("a UTF-8 temp dir"),
                "--mcap",
                mcap.to_str().expect("a UTF-8 temp dir"),
            ],
            RUN_DEADLINE,
        );
        assert_eq!(
            out.status.code(),
            Some(0),
            "stdout: {}\nstderr: {}",
            text(&out.stdout),
            text(&out.stderr)
        );
        assert!(
            !text(&out.stderr).contains("cannot write"),
            "{}",
            text(&out.stderr)
        );
        assert!(leftovers(dir.to_str().expect("a UTF-8 temp dir")).is_empty());
        dir
    })
}

/// A copy of the smoke run's record in a fresh directory, so that a test
/// rewriting its report races no other test.
fn copy_run(name: &str) -> PathBuf {
    let src = smoke_run();
    let dir = scratch(&format!("report-{name}"));
    for f in [
        "manifest.json",
        "summary.json",
        "events.jsonl",
        "trajectories.csv",
        "world.json",
    ] {
        std::fs::copy(src.join(f), dir.join(f)).expect("copy the record");
    }
    std::fs::create_dir_all(dir.join("agents")).expect("agents dir");
    for e in std::fs::read_dir(src.join("agents")).expect("the run's agents/") {
        let e = e.expect("a directory entry");
        std::fs::copy(e.path(), dir.join("agents").join(e.file_name())).expect("copy an audit");
    }
    dir
}

fn vehicle_ids(dir: &Path) -> Vec<String> {
    let m: Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).expect("manifest.json"))
            .expect("the manifest is JSON");
    m["demand"]
        .as_array()
        .expect("a demand list")
        .iter()
        .map(|a| a["id"].as_str().expect("an id").to_owned())
        .collect()
}

/// The element `<svg id="ID" …>…</svg>` of `page`.
fn svg_element<'a>(page: &'a str, id: &str) -> &'a str {
    let start = page
        .find(&format!(r#"<svg id="{id}""#))
        .unwrap_or_else(|| panic!("no chart with id {id}"));
    let end = page[start..].find("</svg>").expect("closed svg") + start;
    &page[start..end]
}

/// What a self-contained page must not hold.
fn assert_self_contained(page: &str) {
    for needle in [
        "http://",
        "https://",
        r#"src="//"#,
        " src=",
        "<link",
        "@import",
    ] {
        assert!(!page.contains(needle), "the page contains {needle:?}");
    }
    // `url(` only for in-page references such as clip paths.
    for (i, _) in page.match_indices("url(") {
        assert!(
            page[i..].starts_with("url(#"),
            "external url(): {}",
            &page[i..(i + 40).min(page.len())]
        );
    }
}

#[test]
fn report_has_every_chart_every_vehicle_and_no_external_reference() {
    // `etiquette run` wrote it; `etiquette report` writes it again.
    assert!(
        smoke_run().join("report.html").is_file(),
        "the run wrote no report"
    );
    let dir = &copy_run("content");
    let out = etiquette(&["report", dir.to_str().unwrap()], Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("report.html"));
    let page = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(page.starts_with("<!DOCTYPE html>"));
    for id in [
        r#"<svg id="timeline""#,
        r#"<svg id="time-space-0""#,
        r#"<svg id="time-space-1""#,
        r#"<svg id="separation""#,
        r#"<svg id="speed-0""#,
        r#"<svg id="speed-1""#,
        r#"<svg id="delay""#,
        r#"<canvas id="replay""#,
        r#"id="replay-play""#,
        r#"id="replay-scrub""#,
        r#"id="replay-speed""#,
        r#"<table id="summary""#,
        r#"<table id="params""#,
        r#"<table id="run""#,
    ] {
        assert!(page.contains(id), "the report lacks {id}");
    }
    // Axes with units and a legend on every chart.
    for id in ["timeline", "time-space-0", "separation", "speed-1", "delay"] {
        let svg = svg_element(&page, id);
        assert!(svg.contains(r#"class="legend""#), "{id} has no legend");
        assert!(
            svg.contains("(s)")
                && (id == "timeline" || svg.contains("(m") || svg.contains("vehicles")),
            "{id} lacks an axis unit"
        );
    }
    assert!(svg_element(&page, "separation").contains("ε = 1 m"));
    // Every vehicle of the demand has a mark on the timeline, and every
    // vehicle that crossed has one on each track.
    let timeline = svg_element(&page, "timeline");
    let ids = vehicle_ids(dir);
    assert!(ids.len() >= 5, "the smoke run is too small: {ids:?}");
    for id in &ids {
        let marks = timeline.matches(&format!(r#"data-id="{id}""#)).count();
        assert!(marks >= 2, "{id} has {marks} marks on the timeline");
    }
    // The seed and the summary's figures are on the page.
    let summary: Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert!(page.contains(&format!(
        "<td>seed</td><td class=\"num\">{}</td>",
        summary["seed"]
    )));
    assert!(page.contains("SAFE and AGREED"));
    // The per-tick agreement is among the key figures; a clean run has no
    // disagreement episode to draw.
    let figures = page
        .split(r#"<p class="figures" id="figures">"#)
        .nth(1)
        .and_then(|r| r.split("</p>").next())
        .expect("the key figures");
    for needle in [
        r#"pairwise agreement <span id="pairwise-agreement">1.0000</span>"#,
        r#"group agreement <span id="group-agreement">"#,
        r#"<span id="episodes">0</span> disagreement episodes"#,
        "commit agreement 1.000",
    ] {
        assert!(figures.contains(needle), "{needle}: {figures}");
    }
    assert!(!timeline.contains(r#"class="episode""#));
    // The replay carries every vehicle that was on the road.
    for id in &ids {
        assert!(
            page.contains(&format!(r#"{{"id":"{id}","#)),
            "{id} missing from the replay"
        );
    }
    assert_self_contained(&page);
}

/// Rewrites the `summary.json` of the record in `dir` with `edit`.
fn edit_summary(dir: &Path, edit: impl FnOnce(&mut serde_json::Map<String, Value>)) {
    let path = dir.join("summary.json");
    let mut s: Value =
        serde_json::from_slice(&std::fs::read(&path).expect("summary.json")).expect("JSON");
    edit(s.as_object_mut().expect("summary.json is an object"));
    std::fs::write(&path, serde_json::to_vec_pretty(&s).expect("JSON")).expect("write summary");
}

#[test]
fn disagreement_episodes_are_marks_on_the_timeline_with_both_beliefs() {
    let dir = &copy_run("episodes");
    let ids = vehicle_ids(dir);
    let (a, b) = (ids[0].as_str(), ids[1].as_str());
    edit_summary(dir, |s| {
        s.insert("pairwise_agreement".into(), 0.99.into());
        // the launcher judges such a run disagreed; the report shows it
        s.insert("outcome".into(), "disagreed".into());
        s.insert(
            "disagreement_episodes".into(),
            serde_json::json!([
                {"point": 0, "a": a, "b": b, "first_k": 40, "last_k": 52,
                 "first_t": 4.0, "last_t": 5.2, "a_order": [a, b], "b_order": [b, a]},
                {"point": 0, "a": a, "b": b, "first_k": 90, "last_k": 90,
                 "first_t": 9.0, "last_t": 9.0, "a_order": [b, a], "b_order": [a, b]},
            ]),
        );
    });
    let out = etiquette(&["report", dir.to_str().unwrap()], Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let page = std::fs::read_to_string(dir.join("report.html")).unwrap();
    let timeline = svg_element(&page, "timeline");
    assert_eq!(timeline.matches(r#"<rect class="episode""#).count(), 2);
    assert!(
        timeline.contains(&format!(
            "{a} and {b} disagreed at point 0 from 4.0 s to 5.2 s: {a} believed {a} → {b}; {b} believed {b} → {a}"
        )),
        "the hover names the pair and both beliefs"
    );
    assert!(
        timeline.contains("disagreement episode (2)"),
        "in the legend"
    );
    assert!(page.contains("SAFE, but agents DISAGREED"));
    assert!(page.contains(r#"<span id="episodes">2</span> disagreement episodes"#));
    assert!(page.contains(r#"<span id="pairwise-agreement">0.9900</span>"#));
}

#[test]
fn a_record_from_before_the_per_tick_agreement_still_reads() {
    // `order_agreement` was `commit_agreement`'s name; the per-tick
    // figures did not exist.
    let dir = &copy_run("old-summary");
    edit_summary(dir, |s| {
        let commit = s.remove("commit_agreement").unwrap();
        s.insert("order_agreement".into(), commit);
        for k in [
            "pairwise_agreement",
            "pair_ticks",
            "group_agreement",
            "disagreement_episodes",
        ] {
            s.remove(k);
        }
    });
    let out = etiquette(&["report", dir.to_str().unwrap()], Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let page = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(page.contains("commit agreement 1.000"));
    assert!(!page.contains(r#"id="pairwise-agreement""#));
    assert!(page.contains("SAFE and AGREED"));
}

#[test]
fn report_rejects_a_broken_record_naming_the_file_and_line() {
    let dir = copy_run("broken");
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let mut lines: Vec<&str> = traj.lines().collect();
    lines[3] = "12,1.2,v0001,0,not-a-number,3,0,0,0,0";
    std::fs::write(dir.join("trajectories.csv"), lines.join("\n")).unwrap();
    let out = etiquette(&["report", dir.to_str().unwrap()], Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("trajectories.csv:4") && err.contains("column `s`"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // a missing file
    std::fs::remove_file(dir.join("events.jsonl")).unwrap();
    std::fs::write(dir.join("trajectories.csv"), traj).unwrap();
    let out = etiquette(&["report", dir.to_str().unwrap()], Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("events.jsonl"),
        "{}",
        text(&out.stderr)
    );
    // not a run at all
    let empty = scratch("report-empty");
    let out = etiquette(
        &["report", empty.to_str().unwrap()],
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("manifest.json"));
}

#[test]
fn sweep_directory_gets_heat_maps() {
    // A sweep from before the per-tick agreement (`order_agreement`, no
    // `pairwise_agreement`), then one with it.
    let old = "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m\n";
    let new = "drop,delay,seed,violations,commit_agreement,pairwise_agreement,group_agreement,disagreement_episodes,throughput_veh_h,mean_delay_s,min_separation_m\n";
    for (header, per_tick) in [(old, false), (new, true)] {
        let dir = scratch(if per_tick {
            "report-sweep-new"
        } else {
            "report-sweep-old"
        });
        let mut csv = String::from(header);
        for drop in ["0", "0.1", "0.3"] {
            for delay in ["0", "2", "5"] {
                for seed in 1..=2 {
                    let agreement = if per_tick {
                        format!("1.0,0.99{seed},0.98{seed},{seed}")
                    } else {
                        "1.0".to_owned()
                    };
                    csv.push_str(&format!(
                        "{drop},{delay},{seed},0,{agreement},540,{seed}.5,2.1\n"
                    ));
                }
            }
        }
        std::fs::write(dir.join("sweep.csv"), csv).unwrap();
        let out = etiquette(&["report", dir.to_str().unwrap()], Duration::from_secs(60));
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
        let page = std::fs::read_to_string(dir.join("sweep.html")).unwrap();
        for metric in [
            "violations",
            "commit_agreement",
            "throughput_veh_h",
            "mean_delay_s",
            "min_separation_m",
        ] {
            assert!(
                page.contains(&format!(r#"<svg id="heat-{metric}""#)),
                "{metric}"
            );
        }
        for metric in ["pairwise_agreement", "group_agreement"] {
            assert_eq!(
                page.contains(&format!(r#"<svg id="heat-{metric}""#)),
                per_tick,
                "{metric}"
            );
        }
        if per_tick {
            // the mean over the two seeds, and the least of them
            let map = svg_element(&page, "heat-pairwise_agreement");
            assert!(
                map.contains(">0.9915<") && map.contains(">min 0.9910<"),
                "{map}"
            );
        }
        assert!(page.contains("over 2 seeds"));
        assert_self_contained(&page);
        let out = etiquette(
            &["report", dir.to_str().unwrap(), "--mcap", "x.mcap"],
            Duration::from_secs(60),
        );
        assert_eq!(out.status.code(), Some(2));
    }
}

/// Debian's `chromium`; the test fails, never skips, without it.
fn chromium() -> PathBuf {
    for dir in std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .unwrap_or_default()
    {
        let c = dir.join("chromium");
        if c.is_file() {
            return c;
        }
    }
    panic!(
        "chromium is not installed: this test renders the report in headless Chromium \
         (`tests/run`, the README's test command, installs it first)"
    );
}

/// Headless Chromium on a local page with the flags this machine needs,
/// a fresh profile, and `extra` flags.
fn browse(page: &Path, extra: &[&str], profile: &Path) -> Output {
    let mut cmd = Command::new(chromium());
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--enable-logging=stderr",
        "--v=0",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .args(extra)
    .arg(format!("file://{}", page.display()));
    run_bounded(cmd, "chromium", BROWSER_DEADLINE)
}

/// Problems the page reported in the DOM Chromium dumped, or in its
/// console log.
fn page_errors(dump: &Output) -> Vec<String> {
    let dom = text(&dump.stdout);
    let mut errors = Vec::new();
    // The page's error trap (its first script) puts any uncaught error
    // into an attribute of <html> and into the title.
    for marker in [r#"data-error=""#, "<title>REPORT ERROR"] {
        if let Some(i) = dom.find(marker) {
            let end = dom[i..].find('>').map_or(dom.len(), |e| i + e + 1);
            errors.push(format!("REPORT ERROR: {}", &dom[i..end.min(i + 300)]));
        }
    }
    if !dom.contains(r#"data-replay="ready""#) {
        errors.push("the replay script never finished starting".into());
    }
    for line in text(&dump.stderr).lines() {
        if line.contains("CONSOLE") && (line.contains("Uncaught") || line.contains("Error")) {
            errors.push(line.to_owned());
        }
    }
    errors
}

/// Appended to the page: plays for two seconds (at the default 5×),
/// pauses, scrubs to the start, and writes the clock's readings and the
/// button's label into `data-check` on `<html>`.
const DRIVE_CONTROLS: &str = r#"<script>
window.addEventListener("load", function () {
  var clock = function () { return document.getElementById("replay-time").textContent; };
  var play = document.getElementById("replay-play");
  var before = clock();
  play.click();
  setTimeout(function () {
    var played = clock();
    play.click();
    var scrub = document.getElementById("replay-scrub");
    scrub.value = scrub.min;
    scrub.dispatchEvent(new Event("input"));
    document.documentElement.setAttribute("data-check", [before, played, clock(), play.textContent].join("|"));
  }, 2000);
});
</script></body>"#;

#[test]
fn report_renders_in_headless_chromium_without_errors() {
    let dir = smoke_run();
    let work = scratch("report-chromium");
    let page = dir.join("report.html");
    // A copy on disk so that another test rewriting the report cannot race.
    let copy = work.join("report.html");
    std::fs::copy(&page, &copy).unwrap();

    let dump = browse(&copy, &["--dump-dom"], &work.join("profile-dom"));
    assert!(
        dump.status.success(),
        "chromium --dump-dom failed: {}",
        text(&dump.stderr)
    );
    let errors = page_errors(&dump);
    assert!(errors.is_empty(), "the page logged errors: {errors:#?}");

    // The check must catch a script that throws: break a copy and see.
    let html = std::fs::read_to_string(&copy).unwrap();
    let broken = work.join("broken.html");
    std::fs::write(
        &broken,
        html.replace(
            "document.documentElement.setAttribute(\"data-replay\", \"ready\");",
            "notAFunction();",
        ),
    )
    .unwrap();
    let dump = browse(&broken, &["--dump-dom"], &work.join("profile-broken"));
    let errors = page_errors(&dump);
    assert!(
        errors.iter().any(|e| e.contains("REPORT ERROR")),
        "a throwing script went unnoticed: {errors:#?}"
    );

    // Play advances the replay, pause stops it, the scrubber moves it: a
    // copy with a script that drives the controls, in virtual time.
    let driven = work.join("driven.html");
    std::fs::write(&driven, html.replace("</body>", DRIVE_CONTROLS)).unwrap();
    let dump = browse(
        &driven,
        &["--dump-dom", "--virtual-time-budget=5000"],
        &work.join("profile-driven"),
    );
    let dom = text(&dump.stdout);
    let check = dom
        .split(r#"data-check=""#)
        .nth(1)
        .and_then(|r| r.split('"').next())
        .unwrap_or_else(|| {
            panic!(
                "the controls script did not finish: {}",
                page_errors(&dump).join("; ")
            )
        });
    let times: Vec<f64> = check
        .split('|')
        .take(3)
        .map(|t| {
            t.trim_start_matches("t = ")
                .trim_end_matches(" s")
                .parse()
                .unwrap()
        })
        .collect();
    assert!(times[1] >= times[0] + 5.0, "play did not advance: {check}");
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let first_t: f64 = traj
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        (times[2] - first_t).abs() < 0.051,
        "the scrubber did not move to the first tick ({first_t} s): {check}"
    );
    assert!(check.ends_with("|Play"), "pause did not stop: {check}");

    // The screenshot is not blank: many colours, much ink.
    let png = work.join("report.png");
    let shot = browse(
        &copy,
        &[
            &format!("--screenshot={}", png.display()),
            "--window-size=1280,2000",
        ],
        &work.join("profile-shot"),
    );
    assert!(
        shot.status.success() && png.is_file(),
        "no screenshot: {}",
        text(&shot.stderr)
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size().expect("buffer size")];
    let info = reader.next_frame(&mut buf).expect("a frame");
    assert_eq!((info.width, info.height), (1280, 2000));
    let channels = info.color_type.samples();
    let pixels = &buf[..info.buffer_size()];
    let mut colours = BTreeSet::new();
    let mut ink = 0usize;
    for px in pixels.chunks_exact(channels) {
        let rgb = (px[0], px[1], px[2.min(channels - 1)]);
        colours.insert(rgb);
        if rgb.0 < 235 || rgb.1 < 235 || rgb.2 < 235 {
            ink += 1;
        }
    }
    let total = (info.width * info.height) as usize;
    assert!(
        colours.len() >= 64,
        "only {} colours: blank?",
        colours.len()
    );
    assert!(
        ink * 20 > total,
        "only {ink} of {total} pixels are not background"
    );
}

#[test]
fn mcap_holds_every_vehicles_states_and_the_events() {
    let dir = smoke_run();
    let bytes = std::fs::read(dir.join("run.mcap")).expect("the run wrote its MCAP file");
    let mut per_topic: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for msg in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let msg = msg.expect("a readable message");
        assert_eq!(msg.channel.message_encoding, "json");
        let schema = msg.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        serde_json::from_slice::<Value>(&schema.data).expect("the schema is JSON");
        let body: Value = serde_json::from_slice(&msg.data).expect("a JSON message");
        per_topic
            .entry(msg.channel.topic.clone())
            .or_default()
            .push((msg.log_time, body));
    }
    // Every vehicle on the road has its states, one per trajectory row,
    // stamped with the simulated time.
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let mut rows: BTreeMap<String, usize> = BTreeMap::new();
    for line in traj.lines().skip(1) {
        *rows
            .entry(line.split(',').nth(2).unwrap().to_owned())
            .or_default() += 1;
    }
    let ids = vehicle_ids(dir);
    assert_eq!(
        rows.keys().cloned().collect::<BTreeSet<_>>(),
        ids.iter().cloned().collect::<BTreeSet<_>>(),
        "the smoke run should put every vehicle on the road"
    );
    for (id, n) in &rows {
        let states = per_topic
            .get(&format!("/vehicles/{id}/state"))
            .unwrap_or_else(|| panic!("no states for {id}"));
        assert_eq!(states.len(), *n, "{id}");
        for (log_time, s) in states {
            assert_eq!(s["id"], id.as_str());
            let t = s["t"].as_f64().unwrap();
            assert_eq!(*log_time, (t * 1e9).round() as u64);
            for field in ["s", "v", "a", "x", "y", "heading"] {
                assert!(s[field].is_f64(), "{id}: {field}");
            }
        }
    }
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    assert_eq!(per_topic["/events"].len(), events.lines().count());
    assert!(!per_topic["/scene"].is_empty());
    assert_eq!(per_topic["/road"].len(), 1);
    assert!(per_topic.keys().any(|t| t.ends_with("/decisions")));
    // `etiquette report --mcap` writes the same file.
    let copy = copy_run("mcap");
    let again = copy.join("again.mcap");
    let out = etiquette(
        &[
            "report",
            copy.to_str().unwrap(),
            "--mcap",
            again.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert_eq!(std::fs::read(&again).unwrap(), bytes);
}
