//! `etiquette report`: a run, or a sweep, as one self-contained HTML page.
//!
//! [`write_report`] reads a run directory ([`record::RunRecord`]) and
//! writes `report.html` beside it: the verdict, the summary, the scenario
//! and parameters, a top-down replay, the paper's crossing timeline, a
//! time–space diagram and the speed profiles per approach, the closest
//! pair's distance over time against ε, and the delay distribution per
//! approach. [`write_sweep_html`] turns a sweep's `sweep.csv` into
//! `sweep.html`, heat maps over the fault grid. Scripts, styles and charts
//! (SVG generated here) are inline: the page fetches nothing.
//!
//! Modules:
//! - [`record`]: reading the run record back, with errors that name the
//!   file, line and field.
//! - [`svg`]: the chart builder (axes, ticks, legends, marks).
//! - [`charts`]: the run's charts.
//! - [`replay`]: the top-down replay's data and script.
//! - [`sweep`]: the sweep's heat maps.

pub mod charts;
pub mod record;
pub mod replay;
pub mod svg;
pub mod sweep;

use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};

use serde_json::Value;

pub use record::RunRecord;
use svg::esc;
pub use sweep::write_sweep_html;

/// The page's styles (inline).
const STYLE: &str = include_str!("style.css");

/// Runs first in the page: any uncaught script error becomes the page's
/// title, a `data-error` attribute on `<html>` and a red banner, so that a
/// headless browser's DOM dump shows it.
const ERROR_TRAP: &str = r#"<script>
(function () {
  function report(msg) {
    msg = "REPORT ERROR: " + msg;
    document.title = msg;
    document.documentElement.setAttribute("data-error", msg);
    var b = document.getElementById("report-error");
    if (b) { b.hidden = false; b.textContent = msg; }
  }
  window.addEventListener("error", function (e) { report((e && e.message) || String(e)); });
  window.addEventListener("unhandledrejection", function (e) { report(String(e.reason)); });
})();
</script>"#;

/// Why a report could not be made.
#[derive(Debug)]
pub enum ReportError {
    /// A file or directory could not be read.
    Read {
        /// It.
        path: PathBuf,
        /// The operating system's message.
        message: String,
    },
    /// A file's content is not what the run record holds.
    Malformed {
        /// The file.
        path: PathBuf,
        /// The line (1-based), where known.
        line: Option<usize>,
        /// What is wrong, naming the field or column.
        message: String,
    },
    /// The output could not be written.
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// The directory holds neither a run nor a sweep, or the request does
    /// not fit it.
    Usage(String),
}

impl fmt::Display for ReportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Read { path, message } => write!(f, "{}: cannot read: {message}", path.display()),
            Self::Malformed {
                path,
                line: Some(l),
                message,
            } => write!(f, "{}:{l}: {message}", path.display()),
            Self::Malformed {
                path,
                line: None,
                message,
            } => write!(f, "{}: {message}", path.display()),
            Self::Write { path, message } => {
                write!(f, "{}: cannot write: {message}", path.display())
            }
            Self::Usage(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for ReportError {}

/// Writes `contents` to `path` through a temporary file beside it, so a
/// reader never sees half a page.
pub(crate) fn write_atomically(path: &Path, contents: &[u8]) -> Result<(), ReportError> {
    let err = |e: std::io::Error| ReportError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, contents).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// Reads the run in `run_dir` and writes `run_dir/report.html`; its path.
pub fn write_report(run_dir: &Path) -> Result<PathBuf, ReportError> {
    write_page(&RunRecord::read(run_dir)?)
}

/// Writes `report.html` into the record's directory; its path.
fn write_page(rec: &RunRecord) -> Result<PathBuf, ReportError> {
    let path = rec.dir.join("report.html");
    write_atomically(&path, render(rec)?.as_bytes())?;
    Ok(path)
}

/// A JSON value for a table cell.
fn cell(v: &Value) -> (String, bool) {
    match v {
        Value::Number(n) => match (n.as_u64(), n.as_i64(), n.as_f64()) {
            (Some(u), _, _) => (u.to_string(), true),
            (_, Some(i), _) => (i.to_string(), true),
            (_, _, Some(x)) => (
                if x.abs() >= 100.0 {
                    format!("{x:.1}")
                } else {
                    format!("{x:.3}")
                },
                true,
            ),
            _ => (n.to_string(), true),
        },
        Value::String(s) => (s.clone(), false),
        Value::Null => ("n/a".into(), false),
        Value::Array(a) if a.is_empty() => ("none".into(), false),
        Value::Object(o) if o.is_empty() => ("none".into(), false),
        other => (other.to_string(), false),
    }
}

/// A two-column table of `(name, value)` rows.
fn kv_table(id: &str, caption: &str, rows: &[(String, Value)]) -> String {
    let mut s = format!(
        r#"<table id="{id}"><thead><tr><th colspan="2">{}</th></tr></thead><tbody>"#,
        esc(caption)
    );
    for (k, v) in rows {
        let (text, num) = cell(v);
        let _ = write!(
            s,
            r#"<tr><td>{}</td><td{}>{}</td></tr>"#,
            esc(k),
            if num { r#" class="num""# } else { "" },
            esc(&text)
        );
    }
    s.push_str("</tbody></table>");
    s
}

/// The delays per route and per driver class (`delay_groups` of the
/// summary; nothing for records written before it).
fn delay_groups(summary: &serde_json::Map<String, Value>) -> String {
    let Some(groups) = summary.get("delay_groups").and_then(Value::as_array) else {
        return String::new();
    };
    if groups.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        r#"<section id="groups-section"><h2>Delay per route and per driver</h2><p class="caption">The delays of the vehicles that left, per route and per driver class (drivers.json: each driver's private ξ, which only its own agent knew).</p><table id="delay-groups"><thead><tr><th>by</th><th>group</th><th>vehicles</th><th>mean delay (s)</th><th>p95 delay (s)</th><th>max delay (s)</th></tr></thead><tbody>"#,
    );
    for g in groups {
        let text = |k: &str| esc(g.get(k).and_then(Value::as_str).unwrap_or(""));
        let num = |k: &str| g.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
        let _ = write!(
            s,
            r#"<tr><td>{}</td><td>{}</td><td class="num">{}</td><td class="num">{:.1}</td><td class="num">{:.1}</td><td class="num">{:.1}</td></tr>"#,
            text("by"),
            text("name"),
            g.get("vehicles").and_then(Value::as_u64).unwrap_or(0),
            num("mean_delay_s"),
            num("p95_delay_s"),
            num("max_delay_s"),
        );
    }
    s.push_str("</tbody></table></section>");
    s
}

/// The commit agreement of a summary: `commit_agreement`, or in records
/// written before it was renamed, `order_agreement`.
pub(crate) fn commit_agreement(summary: &serde_json::Map<String, Value>) -> Option<f64> {
    summary
        .get("commit_agreement")
        .or_else(|| summary.get("order_agreement"))
        .and_then(Value::as_f64)
}

/// The verdict line, as `etiquette run` prints it, and whether it is good.
/// Agreement is the per-tick pairwise figure where the record has it (the
/// commit figure in records older than it).
fn verdict(summary: &serde_json::Map<String, Value>) -> (&'static str, bool) {
    // the run's own outcome, as the launcher judged it
    if let Some(o) = summary
        .get("outcome")
        .and_then(|o| serde_json::from_value::<crate::outcome::Outcome>(o.clone()).ok())
    {
        // the verdict's own words, where the record has the per-tick
        // figures they are chosen by (older records: the outcome's)
        let words = match summary.get("pairwise_agreement") {
            Some(pairwise) => {
                let policy = summary.get("policy").and_then(Value::as_str).unwrap_or("");
                let vehicles = summary.get("vehicles").and_then(Value::as_u64).unwrap_or(0);
                crate::outcome::headline(o, pairwise.as_f64(), vehicles as usize, policy)
            }
            None => o.headline(),
        };
        return (words, o == crate::outcome::Outcome::Ok);
    }
    // a record from before outcomes: safety and agreement only
    let violations = summary
        .get("violations")
        .and_then(Value::as_u64)
        .unwrap_or(0);
    let agreement = match summary.get("pairwise_agreement") {
        Some(v) => v.as_f64(),
        None => commit_agreement(summary),
    };
    let agreed = agreement.is_none_or(|a| a >= 1.0);
    match (violations == 0, agreed) {
        (true, true) => ("SAFE and AGREED", true),
        (true, false) => ("SAFE, but agents DISAGREED", false),
        (false, _) => ("UNSAFE: separation violated", false),
    }
}

/// One chart per approach, each under its approach's name, and the
/// section's end.
fn per_approach(h: &mut String, rec: &RunRecord, chart: fn(&RunRecord, usize) -> String) {
    for ap in rec.approaches_in_use() {
        let _ = write!(h, "<h3>{}</h3>{}", esc(&rec.approaches[ap]), chart(rec, ap));
    }
    h.push_str("</section>\n");
}

/// One line of the figures a reader looks for first, under the verdict.
fn key_figures(rec: &RunRecord) -> String {
    let get = |k: &str| rec.summary.get(k).cloned().unwrap_or(Value::Null);
    let fmt = |x: Option<f64>, unit: &str, decimals: usize| match x {
        Some(x) => format!("{x:.decimals$}{unit}"),
        None => "n/a".into(),
    };
    let num = |k: &str, unit: &str, decimals: usize| fmt(get(k).as_f64(), unit, decimals);
    // Records older than the per-tick figures have none of them.
    let per_tick = if rec.summary.contains_key("pairwise_agreement") {
        let episodes = get("disagreement_episodes").as_array().map_or(0, Vec::len);
        format!(
            r#" · pairwise agreement <span id="pairwise-agreement">{}</span> ({} pair-ticks) · group agreement <span id="group-agreement">{}</span> · <span id="episodes">{episodes}</span> disagreement episode{}"#,
            num("pairwise_agreement", "", 4),
            get("pair_ticks"),
            num("group_agreement", "", 4),
            if episodes == 1 { "" } else { "s" },
        )
    } else {
        String::new()
    };
    // under reservation: the agreement with the managers' grants
    let per_tick = match get("grant_agreement").as_f64() {
        Some(g) => format!(
            r#"{per_tick} · grant agreement <span id="grant-agreement">{g:.4}</span> ({} vehicle-ticks)"#,
            get("grant_ticks")
        ),
        None => per_tick,
    };
    format!(
        r#"<p class="figures" id="figures">{} vehicles, {} completed · {} violations · min separation {}{per_tick} · commit agreement {} · throughput {} · mean delay {} · seed {} · {} s simulated</p>
"#,
        get("vehicles"),
        get("completed"),
        get("violations"),
        num("min_separation_m", " m", 2),
        fmt(commit_agreement(&rec.summary), "", 3),
        num("throughput_veh_h", " veh/h", 0),
        num("mean_delay_s", " s", 1),
        rec.manifest.seed,
        num("sim_s", "", 1),
    )
}

/// The whole page for one run.
pub fn render(rec: &RunRecord) -> Result<String, ReportError> {
    let m = &rec.manifest;
    let sc = &m.scenario;
    let policy = serde_json::to_value(m.policy).unwrap_or(Value::Null);
    let mode = serde_json::to_value(m.mode).unwrap_or(Value::Null);
    let title = format!(
        "{} · seed {} · {}",
        sc.name,
        m.seed,
        policy.as_str().unwrap_or("?")
    );
    let (verdict, good) = verdict(&rec.summary);
    // (the delay groups have a table of their own)
    let summary_rows: Vec<(String, Value)> = rec
        .summary
        .iter()
        .filter(|(k, _)| k.as_str() != "delay_groups")
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let mut run_rows: Vec<(String, Value)> = vec![
        ("scenario".into(), Value::from(sc.name.clone())),
        ("seed".into(), Value::from(m.seed)),
        ("policy".into(), policy.clone()),
        ("clock mode".into(), mode),
        (
            "arrival window duration_s".into(),
            Value::from(sc.duration_s),
        ),
        ("drain_s".into(), Value::from(sc.drain_s)),
        (
            "network".into(),
            serde_json::to_value(&sc.network).unwrap_or(Value::Null),
        ),
        (
            "sensing".into(),
            serde_json::to_value(sc.sensing).unwrap_or(Value::Null),
        ),
        ("vehicles in the demand".into(), Value::from(m.demand.len())),
        ("software version".into(), Value::from(m.version.clone())),
    ];
    for (i, f) in sc.flows.iter().enumerate() {
        run_rows.push((
            format!("flows[{i}]"),
            Value::from(format!(
                "{}: {} veh/h, speed N({}, {}) in [{}, {}] m/s",
                f.route,
                f.rate_veh_h,
                f.speed_mean_mps,
                f.speed_sd_mps,
                f.speed_min_mps,
                f.speed_max_mps
            )),
        ));
    }
    let params_rows: Vec<(String, Value)> = match serde_json::to_value(sc.params) {
        Ok(Value::Object(o)) => o.into_iter().collect(),
        _ => Vec::new(),
    };
    let mut h = String::with_capacity(1 << 20);
    let _ = write!(
        h,
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>etiquette report: {t}</title>
{ERROR_TRAP}
<style>{STYLE}</style>
</head><body><div id="report-error" hidden></div><main>
<h1>{t}</h1>
<p class="verdict {cls}" id="verdict">{verdict}</p>
"#,
        t = esc(&title),
        cls = if good { "ok" } else { "bad" },
    );
    h.push_str(&key_figures(rec));
    let _ = writeln!(
        h,
        r#"<section id="replay-section"><h2>Replay</h2><p class="caption">The road network from its polylines, seen from above (north up), and every vehicle at the selected tick; the red cursor on the charts below follows the replay's time.</p>{}</section>"#,
        replay::html(rec)?
    );
    let _ = writeln!(
        h,
        r#"<section id="timeline-section"><h2>Crossing timeline</h2><p class="caption">Top: when each vehicle entered the network. Below: when it entered the conflict zone, one track per conflict point where the road has several. One mark per vehicle and crossing, coloured by approach; a faint line joins a vehicle's network entry to its first crossing, so overtaking in the order and the alternating batches show at a glance. A red bar on a point's track is a disagreement episode: two agents whose current orders there put each other the other way round, from its first to its last tick. Hover a mark for its vehicle, a bar for the pair and what each believed.</p>{}</section>"#,
        charts::timeline(rec)
    );
    h.push_str(r#"<section id="time-space-section"><h2>Time–space diagrams</h2><p class="caption">Per approach: each vehicle's front distance to its route's first conflict point against time (positive before it); the band is the conflict zone (the front between d − z and d + z + L). A flat line is a vehicle waiting.</p>"#);
    per_approach(&mut h, rec, charts::time_space);
    let _ = writeln!(
        h,
        r#"<section id="separation-section"><h2>Minimum separation</h2><p class="caption">At every tick with two or more vehicles on the road, the distance between the footprints (L × W rectangles) of the closest pair, computed from the trajectories as the world's check computes it; the dashed red line is ε, and red dots are recorded violations.</p>{}</section>"#,
        charts::separation(rec)
    );
    h.push_str(r#"<section id="speed-section"><h2>Speed profiles</h2><p class="caption">Each vehicle's speed against time, per approach, with the speed limit and the least crossing speed.</p>"#);
    per_approach(&mut h, rec, charts::speed);
    let _ = writeln!(
        h,
        r#"<section id="delay-section"><h2>Delay distribution</h2><p class="caption">Per approach, how many vehicles were delayed by how much (the delay of summary.json, per vehicle).</p>{}</section>"#,
        charts::delay(rec)
    );
    h.push_str(&delay_groups(&rec.summary));
    let _ = write!(
        h,
        r#"<section id="summary-section"><h2>Summary, run and parameters</h2><div class="tables">{}{}{}</div>
<p class="note">Delays are measured at the zone exit against the vehicle's own free pace from its arrival, queueing outside the arm included. Units are in the field names (m, s, m/s, m/s², veh/h).</p></section>
"#,
        kv_table("summary", "summary.json", &summary_rows),
        kv_table("run", "run (manifest.json)", &run_rows),
        kv_table("params", "model parameters", &params_rows),
    );
    let _ = write!(
        h,
        r#"<footer>etiquette {} · run directory {} · self-contained: this page loads nothing from anywhere.</footer>
</main></body></html>
"#,
        esc(&m.version),
        esc(&rec.dir.display().to_string())
    );
    Ok(h)
}

/// What `etiquette report DIR` wrote.
#[derive(Debug)]
pub struct Written {
    /// `report.html` or `sweep.html`.
    pub page: PathBuf,
    /// The MCAP file, when one was asked for.
    pub mcap: Option<PathBuf>,
}

/// `etiquette report DIR [--mcap FILE]`: `sweep.html` when `DIR` holds a
/// `sweep.csv`, else `report.html` (and the MCAP file) for the run in it.
pub fn report_dir(dir: &Path, mcap: Option<&Path>) -> Result<Written, ReportError> {
    if dir.join("sweep.csv").is_file() {
        if mcap.is_some() {
            return Err(ReportError::Usage(format!(
                "{}: --mcap needs a run directory, and this is a sweep (it has sweep.csv)",
                dir.display()
            )));
        }
        return Ok(Written {
            page: write_sweep_html(dir)?,
            mcap: None,
        });
    }
    if !dir.join("manifest.json").is_file() && dir.is_dir() {
        return Err(ReportError::Usage(format!(
            "{}: neither a run directory (no manifest.json) nor a sweep (no sweep.csv)",
            dir.display()
        )));
    }
    let rec = if mcap.is_some() {
        RunRecord::read_with_faults(dir)?
    } else {
        RunRecord::read(dir)?
    };
    let page = write_page(&rec)?;
    let mcap = match mcap {
        Some(path) => {
            crate::mcap_export::write_mcap(&rec, path)?;
            Some(path.to_owned())
        }
        None => None,
    };
    Ok(Written { page, mcap })
}
