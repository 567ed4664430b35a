//! `sweep.html`: a fault sweep's grid as heat maps.
//!
//! `sweep.csv` has one row per cell and seed, with at least the columns
//! `drop`, `delay`, `seed`, `violations`, `commit_agreement` (named
//! `order_agreement` in sweeps written before it was renamed),
//! `throughput_veh_h`, `mean_delay_s` and `min_separation_m`, and
//! optionally `pairwise_agreement`, `group_agreement`, `grant_agreement`
//! and `disagreement_episodes` (all found by name; others are ignored; a sweep
//! without an optional column has no map of it). Each `(drop, delay)` cell
//! aggregates its seeds: violations and episodes are summed, the minimum
//! separation is the least, the rest are means, and the per-tick agreements
//! also show their least seed. An empty, `null`, `NaN` or `n/a` metric is a
//! missing value (say a run without decisions has no agreement) and is left
//! out of the cell.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::svg::{esc, tick_label};
use super::{write_atomically, ReportError};

/// One row of `sweep.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    /// The policy (`least-action` where the file has no `policy` column).
    pub policy: String,
    /// Beacon drop probability.
    pub drop: f64,
    /// Beacon delay (ticks in lockstep, ms in realtime).
    pub delay: f64,
    /// The run's seed.
    pub seed: u64,
    /// The metrics, in [`METRICS`] order; `None` where missing (or where
    /// the file has no such column).
    pub metrics: [Option<f64>; METRICS.len()],
    /// The run failed: the optional `error` column is not empty.
    pub failed: bool,
}

/// A parsed `sweep.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// Its rows, in file order.
    pub rows: Vec<SweepRow>,
    /// Which of [`METRICS`] the file has a column for.
    pub columns: [bool; METRICS.len()],
}

/// The fields of one CSV line: commas separate, double quotes enclose a
/// field that may hold commas, and `""` inside quotes is a quote.
fn csv_fields(line: &str) -> Result<Vec<String>, &'static str> {
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') if field.trim().is_empty() => quoted = true,
            (false, ',') => fields.push(std::mem::take(&mut field).trim().to_owned()),
            (false, c) => field.push(c),
        }
    }
    if quoted {
        return Err("a quoted field is not closed");
    }
    fields.push(field.trim().to_owned());
    Ok(fields)
}

/// How a metric's seeds are combined into one cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Combine {
    Sum,
    Mean,
    Min,
    /// The mean, with the least seed shown beside it.
    MeanAndMin,
}

/// One metric of the sweep.
struct Metric {
    /// Its column; the first of these names the file has.
    columns: &'static [&'static str],
    /// Its heat map's title; `None`: no map, the table only.
    title: Option<&'static str>,
    combine: Combine,
    decimals: usize,
    /// A sweep without it is malformed.
    required: bool,
}

impl Metric {
    /// Its name: its column's current name, the heat map's id.
    fn name(&self) -> &'static str {
        self.columns[0]
    }
}

/// The metrics: the heat maps, and the columns of the cells' table.
const METRICS: [Metric; 11] = [
    Metric {
        columns: &["violations"],
        title: Some("separation violations (pair-ticks, summed over seeds)"),
        combine: Combine::Sum,
        decimals: 0,
        required: true,
    },
    Metric {
        columns: &["pairwise_agreement"],
        title: Some("pairwise agreement per tick (mean over seeds; least seed below)"),
        combine: Combine::MeanAndMin,
        decimals: 4,
        required: false,
    },
    Metric {
        columns: &["group_agreement"],
        title: Some("group agreement per tick (mean over seeds; least seed below)"),
        combine: Combine::MeanAndMin,
        decimals: 4,
        required: false,
    },
    Metric {
        columns: &["grant_agreement"],
        title: Some(
            "agreement with the managers' grants per tick (reservation; mean over seeds; least seed below)",
        ),
        combine: Combine::MeanAndMin,
        decimals: 4,
        required: false,
    },
    Metric {
        columns: &["disagreement_episodes"],
        title: None,
        combine: Combine::Sum,
        decimals: 0,
        required: false,
    },
    Metric {
        columns: &["commit_agreement", "order_agreement"],
        title: Some("commit agreement (mean over seeds)"),
        combine: Combine::Mean,
        decimals: 3,
        required: true,
    },
    Metric {
        columns: &["throughput_veh_h"],
        title: Some("throughput (veh/h, mean over seeds)"),
        combine: Combine::Mean,
        decimals: 0,
        required: true,
    },
    Metric {
        columns: &["mean_delay_s"],
        title: Some("mean delay (s, mean over seeds)"),
        combine: Combine::Mean,
        decimals: 1,
        required: true,
    },
    Metric {
        columns: &["min_separation_m"],
        title: Some("minimum separation (m, least over seeds)"),
        combine: Combine::Min,
        decimals: 2,
        required: true,
    },
    Metric {
        columns: &["p95_delay_s"],
        title: Some("p95 delay (s, mean over seeds)"),
        combine: Combine::Mean,
        decimals: 1,
        required: false,
    },
    Metric {
        columns: &["decision_msgs_per_veh_s"],
        title: Some("decision messages per vehicle per second (mean over seeds)"),
        combine: Combine::Mean,
        decimals: 2,
        required: false,
    },
];

fn malformed(path: &Path, line: usize, message: String) -> ReportError {
    ReportError::Malformed {
        path: path.to_owned(),
        line: Some(line),
        message,
    }
}

/// Parses `sweep.csv` text; `path` names it in errors.
pub fn parse_sweep(text: &str, path: &Path) -> Result<Sweep, ReportError> {
    let mut lines = text.lines().enumerate();
    let header: Vec<String> = match lines.next() {
        Some((_, h)) => csv_fields(h).map_err(|e| malformed(path, 1, e.into()))?,
        None => return Err(malformed(path, 1, "empty file: no header".into())),
    };
    let lacks = |name: &str| {
        malformed(
            path,
            1,
            format!("header lacks column `{name}` (has {})", header.join(",")),
        )
    };
    let column = |name: &str| header.iter().position(|h| h == name);
    let find = |name: &str| column(name).ok_or_else(|| lacks(name));
    let (c_drop, c_delay, c_seed) = (find("drop")?, find("delay")?, find("seed")?);
    let c_error = column("error");
    let c_policy = column("policy");
    let mut c_metrics = [None; METRICS.len()];
    for (c, m) in c_metrics.iter_mut().zip(&METRICS) {
        *c = m.columns.iter().find_map(|name| column(name));
        if c.is_none() && m.required {
            return Err(lacks(m.name()));
        }
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let cells = csv_fields(line).map_err(|e| malformed(path, i + 1, e.into()))?;
        if cells.len() != header.len() {
            return Err(malformed(
                path,
                i + 1,
                format!("{} fields, the header has {}", cells.len(), header.len()),
            ));
        }
        let number = |c: usize| -> Result<f64, ReportError> {
            match cells[c].parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                _ => Err(malformed(
                    path,
                    i + 1,
                    format!(
                        "column `{}`: {:?} is not a finite number",
                        header[c], cells[c]
                    ),
                )),
            }
        };
        let seed = cells[c_seed].parse::<u64>().map_err(|_| {
            malformed(
                path,
                i + 1,
                format!(
                    "column `seed`: {:?} is not a non-negative integer",
                    cells[c_seed]
                ),
            )
        })?;
        let mut metrics = [None; METRICS.len()];
        for (m, c) in metrics.iter_mut().zip(&c_metrics) {
            let Some(c) = *c else { continue };
            let v = cells[c].as_str();
            *m = if v.is_empty()
                || ["null", "nan", "n/a", "none"].contains(&v.to_ascii_lowercase().as_str())
            {
                None
            } else {
                Some(number(c)?)
            };
        }
        rows.push(SweepRow {
            policy: c_policy.map_or_else(|| "least-action".to_owned(), |c| cells[c].clone()),
            drop: number(c_drop)?,
            delay: number(c_delay)?,
            seed,
            metrics,
            failed: c_error.is_some_and(|c| !cells[c].is_empty()),
        });
    }
    Ok(Sweep {
        rows,
        columns: c_metrics.map(|c| c.is_some()),
    })
}

/// Sorted distinct values, compared exactly.
fn distinct(xs: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = xs.collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// One cell's seeds combined.
#[derive(Clone, Debug, Default)]
struct Cell {
    seeds: usize,
    failed: usize,
    values: [Option<f64>; METRICS.len()],
    /// The least seed's value, for [`Combine::MeanAndMin`] metrics.
    least: [Option<f64>; METRICS.len()],
}

/// A sweep's cells by `(drop, delay)`, as bits.
type Cells = BTreeMap<(u64, u64), Cell>;

fn aggregate(rows: &[SweepRow]) -> Cells {
    let key = |r: &SweepRow| (r.drop.to_bits(), r.delay.to_bits());
    let mut groups: BTreeMap<(u64, u64), Vec<&SweepRow>> = BTreeMap::new();
    for r in rows {
        groups.entry(key(r)).or_default().push(r);
    }
    groups
        .into_iter()
        .map(|(k, rs)| {
            let mut cell = Cell {
                seeds: rs.len(),
                failed: rs.iter().filter(|r| r.failed).count(),
                ..Cell::default()
            };
            for (m, metric) in METRICS.iter().enumerate() {
                let xs: Vec<f64> = rs.iter().filter_map(|r| r.metrics[m]).collect();
                if xs.is_empty() {
                    continue;
                }
                let mean = xs.iter().sum::<f64>() / xs.len() as f64;
                let least = xs.iter().copied().fold(f64::INFINITY, f64::min);
                cell.values[m] = Some(match metric.combine {
                    Combine::Sum => xs.iter().sum(),
                    Combine::Mean | Combine::MeanAndMin => mean,
                    Combine::Min => least,
                });
                if metric.combine == Combine::MeanAndMin {
                    cell.least[m] = Some(least);
                }
            }
            (k, cell)
        })
        .collect()
}

/// `" (N failed)"` when some of a cell's runs failed.
fn failed_note(c: &Cell) -> String {
    if c.failed > 0 {
        format!(" ({} failed)", c.failed)
    } else {
        String::new()
    }
}

/// Viridis-like ramp, `u` in [0, 1]: light yellow (low) to dark purple (high).
fn ramp(u: f64) -> (u8, u8, u8) {
    const STOPS: [(f64, f64, f64); 5] = [
        (253.0, 231.0, 37.0),
        (94.0, 201.0, 98.0),
        (33.0, 145.0, 140.0),
        (59.0, 82.0, 139.0),
        (68.0, 1.0, 84.0),
    ];
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = u * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    (mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The fill and text colour of a cell.
fn colours(metric: &Metric, v: f64, lo: f64, hi: f64) -> (String, &'static str) {
    if metric.name() == "violations" {
        // Zero is the claim: pale green; any violation is red.
        return if v == 0.0 {
            (CLAIM_HOLDS.into(), "#222")
        } else {
            ("#c00000".into(), "#fff")
        };
    }
    if metric.combine == Combine::MeanAndMin && v >= 1.0 {
        // Every seed agreed at every tick: the claim, pale green too.
        return (CLAIM_HOLDS.into(), "#222");
    }
    let u = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
    let (r, g, b) = ramp(u);
    let light = 0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64 > 140.0;
    (
        format!("#{r:02x}{g:02x}{b:02x}"),
        if light { "#222" } else { "#fff" },
    )
}

/// The pale green of a cell where the claim holds (no violation, full
/// agreement).
const CLAIM_HOLDS: &str = "#d9f0d3";

/// The index of the episodes' column in [`METRICS`].
const EPISODES: usize = {
    let mut i = 0;
    while !matches!(METRICS[i].columns[0].as_bytes(), b"disagreement_episodes") {
        i += 1;
    }
    i
};

/// The heat map of metric `m` (which has a title).
/// With several policies in the sweep, `policy` names the one mapped: in
/// the map's id (`heat-<metric>-<policy>`) and its title.
fn heat_map(
    m: usize,
    cells: &BTreeMap<(u64, u64), Cell>,
    drops: &[f64],
    delays: &[f64],
    policy: Option<&str>,
) -> String {
    let metric = &METRICS[m];
    let (name, decimals) = (metric.name(), metric.decimals);
    let title = match policy {
        Some(p) => format!("{}: {p}", metric.title.unwrap_or("")),
        None => metric.title.unwrap_or("").to_owned(),
    };
    let id = match policy {
        Some(p) => format!("{name}-{p}"),
        None => name.to_owned(),
    };
    let (cw, ch, left, top) = (74.0, 34.0, 92.0, 48.0);
    let w = (left + cw * delays.len() as f64 + 20.0).max(330.0);
    let h = top + ch * drops.len() as f64 + 62.0;
    let vals: Vec<f64> = cells.values().filter_map(|c| c.values[m]).collect();
    let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut s = format!(
        r#"<svg id="heat-{}" class="chart heatmap" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img"><text x="8" y="18" class="label">{}</text>"#,
        esc(&id),
        esc(&title)
    );
    for (j, &delay) in delays.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" class="tick">{}</text>"#,
            left + cw * (j as f64 + 0.5),
            top - 6.0,
            tick_label(delay, 0.001)
                .trim_end_matches('0')
                .trim_end_matches('.')
        );
    }
    for (i, &drop) in drops.iter().enumerate() {
        let y = top + ch * i as f64;
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end" class="tick">{}</text>"#,
            left - 8.0,
            y + ch / 2.0 + 4.0,
            tick_label(drop, 0.001)
                .trim_end_matches('0')
                .trim_end_matches('.')
        );
        for (j, &delay) in delays.iter().enumerate() {
            let x = left + cw * j as f64;
            let cell = cells.get(&(drop.to_bits(), delay.to_bits()));
            let (fill, ink, text, least, tip) = match cell.and_then(|c| c.values[m].map(|v| (c, v)))
            {
                Some((c, v)) => {
                    let (fill, ink) = colours(metric, v, lo, hi);
                    let least = c.least[m].map(|x| format!("min {x:.decimals$}"));
                    let episodes = match (metric.combine, c.values[EPISODES]) {
                        (Combine::MeanAndMin, Some(n)) => {
                            format!("; {n:.0} disagreement episodes")
                        }
                        _ => String::new(),
                    };
                    let mean = if least.is_some() { "mean " } else { "" };
                    (
                            fill,
                            ink,
                            format!("{v:.decimals$}"),
                            least.clone(),
                            format!(
                                "drop {drop}, delay {delay}: {mean}{v:.decimals$}{} over {} seeds{}{episodes}",
                                least.map_or(String::new(), |l| format!(", {l}")),
                                c.seeds,
                                failed_note(c)
                            ),
                        )
                }
                None => (
                    "#eeeeee".into(),
                    "#777",
                    "–".into(),
                    None,
                    format!("drop {drop}, delay {delay}: no value"),
                ),
            };
            // With a least seed to show: the mean above it, smaller.
            let text_y = y + ch / 2.0 + if least.is_some() { -1.0 } else { 4.0 };
            let _ = write!(
                s,
                r##"<rect x="{x:.1}" y="{y:.1}" width="{cw}" height="{ch}" fill="{fill}" stroke="#fff"><title>{}</title></rect><text x="{:.1}" y="{text_y:.1}" text-anchor="middle" class="tick" style="fill:{ink}">{}</text>"##,
                esc(&tip),
                x + cw / 2.0,
                esc(&text)
            );
            if let Some(l) = least {
                let _ = write!(
                    s,
                    r##"<text x="{:.1}" y="{:.1}" text-anchor="middle" class="tick least" style="fill:{ink};font-size:9px">{}</text>"##,
                    x + cw / 2.0,
                    y + ch / 2.0 + 11.0,
                    esc(&l)
                );
            }
        }
    }
    let gy = top + ch * drops.len() as f64;
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" class="label">beacon delay (ticks; ms in realtime)</text><text class="label" text-anchor="middle" transform="translate(14,{:.1}) rotate(-90)">drop probability</text>"#,
        left + cw * delays.len() as f64 / 2.0,
        gy + 20.0,
        top + ch * drops.len() as f64 / 2.0
    );
    // Legend: the colour scale's ends.
    if name == "violations" {
        let _ = write!(
            s,
            r##"<rect x="{left}" y="{:.1}" width="14" height="10" fill="{CLAIM_HOLDS}"/><text x="{:.1}" y="{:.1}" class="tick">0</text><rect x="{:.1}" y="{:.1}" width="14" height="10" fill="#c00000"/><text x="{:.1}" y="{:.1}" class="tick">any violation</text>"##,
            gy + 32.0,
            left + 18.0,
            gy + 41.0,
            left + 40.0,
            gy + 32.0,
            left + 58.0,
            gy + 41.0
        );
    } else if lo.is_finite() {
        for q in 0..10 {
            let (r, g, b) = ramp(q as f64 / 9.0);
            let _ = write!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="12" height="10" fill="rgb({r},{g},{b})"/>"#,
                left + 40.0 + 12.0 * q as f64,
                gy + 32.0
            );
        }
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end" class="tick">{lo:.decimals$}</text><text x="{:.1}" y="{:.1}" class="tick">{hi:.decimals$}</text>"#,
            left + 36.0,
            gy + 41.0,
            left + 40.0 + 124.0,
            gy + 41.0
        );
    }
    s.push_str("</svg>");
    s
}

/// The page for `sweep.csv` in `dir`: a heat map of every metric that has
/// one and a column, and the cells' table.
pub fn render_sweep(sweep: &Sweep, dir: &Path) -> String {
    let rows = &sweep.rows;
    let shown: Vec<usize> = (0..METRICS.len()).filter(|&m| sweep.columns[m]).collect();
    // the policies in the file's order, each with its own cells
    let mut policies: Vec<&str> = Vec::new();
    for r in rows {
        if !policies.contains(&r.policy.as_str()) {
            policies.push(&r.policy);
        }
    }
    let by_policy: Vec<(&str, Cells)> = policies
        .iter()
        .map(|&p| {
            let mine: Vec<SweepRow> = rows.iter().filter(|r| r.policy == p).cloned().collect();
            (p, aggregate(&mine))
        })
        .collect();
    let several = by_policy.len() > 1;
    let n_cells: usize = by_policy.iter().map(|(_, c)| c.len()).sum();
    let drops = distinct(rows.iter().map(|r| r.drop));
    let delays = distinct(rows.iter().map(|r| r.delay));
    let seeds = distinct(rows.iter().map(|r| r.seed as f64));
    let mut h = format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>etiquette sweep: {d}</title>
{trap}<style>{style}</style></head><body><div id="report-error" hidden></div><main>
<h1>Fault sweep</h1><p class="caption">{d}: {n} runs, {c} cells ({nd} drop × {nl} delay{pol}), {ns} seeds. Each cell combines its seeds; hover a cell for the count.</p>
<section id="heatmaps"><h2>Heat maps</h2><div class="heatmaps">"#,
        d = esc(&dir.display().to_string()),
        trap = super::ERROR_TRAP,
        style = super::STYLE,
        n = rows.len(),
        c = n_cells,
        pol = if several {
            format!(
                " × {} policies: {}",
                policies.len(),
                esc(&policies.join(", "))
            )
        } else {
            String::new()
        },
        nd = drops.len(),
        nl = delays.len(),
        ns = seeds.len(),
    );
    for &m in shown.iter().filter(|&&m| METRICS[m].title.is_some()) {
        // a policy without the metric in any cell has no map of it (no
        // grant agreement under least action, no pairwise one under
        // reservation)
        for (p, cells) in by_policy
            .iter()
            .filter(|(_, cells)| cells.values().any(|c| c.values[m].is_some()))
        {
            h.push_str(&heat_map(m, cells, &drops, &delays, several.then_some(*p)));
        }
    }
    h.push_str(r#"</div></section><section id="cells"><h2>Cells</h2><table id="sweep-table"><thead><tr><th>drop</th><th>delay</th><th>policy</th><th>seeds</th><th>failed runs</th>"#);
    for &m in &shown {
        let both = if METRICS[m].combine == Combine::MeanAndMin {
            " (mean / min)"
        } else {
            ""
        };
        let _ = write!(h, "<th>{}{both}</th>", esc(METRICS[m].name()));
    }
    h.push_str("</tr></thead><tbody>");
    for &drop in &drops {
        for &delay in &delays {
            for (p, cells) in &by_policy {
                let Some(cell) = cells.get(&(drop.to_bits(), delay.to_bits())) else {
                    continue;
                };
                let _ = write!(
                    h,
                    r#"<tr><td class="num">{drop}</td><td class="num">{delay}</td><td>{}</td><td class="num">{}</td><td class="num">{}</td>"#,
                    esc(p),
                    cell.seeds,
                    cell.failed
                );
                for &m in &shown {
                    let d = METRICS[m].decimals;
                    let mut text = cell.values[m].map_or("n/a".into(), |v| format!("{v:.d$}"));
                    if let Some(l) = cell.least[m] {
                        let _ = write!(text, " / {l:.d$}");
                    }
                    let _ = write!(h, r#"<td class="num">{text}</td>"#);
                }
                h.push_str("</tr>");
            }
        }
    }
    h.push_str("</tbody></table></section><footer>self-contained: this page loads nothing from anywhere.</footer></main></body></html>\n");
    h
}

/// Reads `dir/sweep.csv` and writes `dir/sweep.html`; its path.
pub fn write_sweep_html(dir: &Path) -> Result<PathBuf, ReportError> {
    let csv = dir.join("sweep.csv");
    let text = std::fs::read_to_string(&csv).map_err(|e| ReportError::Read {
        path: csv.clone(),
        message: e.to_string(),
    })?;
    let sweep = parse_sweep(&text, &csv)?;
    let path = dir.join("sweep.html");
    write_atomically(&path, render_sweep(&sweep, dir).as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests;
