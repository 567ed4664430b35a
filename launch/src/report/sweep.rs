//! `sweep.html`: a fault sweep's grid as heat maps.
//!
//! `sweep.csv` has one row per cell and seed, with at least the columns
//! `drop`, `delay`, `seed`, `violations`, `order_agreement`,
//! `throughput_veh_h`, `mean_delay_s` and `min_separation_m` (found by name;
//! others are ignored). Each `(drop, delay)` cell aggregates its seeds:
//! violations are summed, the minimum separation is the least, the rest are
//! means. An empty, `null`, `NaN` or `n/a` metric is a missing value (say a
//! run without decisions has no agreement) and is left out of the cell.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::svg::{esc, tick_label};
use super::{write_atomically, ReportError};

/// One row of `sweep.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    /// Beacon drop probability.
    pub drop: f64,
    /// Beacon delay (ticks in lockstep, ms in realtime).
    pub delay: f64,
    /// The run's seed.
    pub seed: u64,
    /// The metrics, in [`METRICS`] order; `None` where missing.
    pub metrics: [Option<f64>; 5],
    /// The run failed: the optional `error` column is not empty.
    pub failed: bool,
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
}

/// The heat maps: column, title, how seeds combine, decimals shown.
const METRICS: [(&str, &str, Combine, usize); 5] = [
    (
        "violations",
        "separation violations (pair-ticks, summed over seeds)",
        Combine::Sum,
        0,
    ),
    (
        "order_agreement",
        "order agreement (mean over seeds)",
        Combine::Mean,
        3,
    ),
    (
        "throughput_veh_h",
        "throughput (veh/h, mean over seeds)",
        Combine::Mean,
        0,
    ),
    (
        "mean_delay_s",
        "mean delay (s, mean over seeds)",
        Combine::Mean,
        1,
    ),
    (
        "min_separation_m",
        "minimum separation (m, least over seeds)",
        Combine::Min,
        2,
    ),
];

fn malformed(path: &Path, line: usize, message: String) -> ReportError {
    ReportError::Malformed {
        path: path.to_owned(),
        line: Some(line),
        message,
    }
}

/// Parses `sweep.csv` text; `path` names it in errors.
pub fn parse_sweep(text: &str, path: &Path) -> Result<Vec<SweepRow>, ReportError> {
    let mut lines = text.lines().enumerate();
    let header: Vec<String> = match lines.next() {
        Some((_, h)) => csv_fields(h).map_err(|e| malformed(path, 1, e.into()))?,
        None => return Err(malformed(path, 1, "empty file: no header".into())),
    };
    let find = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            malformed(
                path,
                1,
                format!("header lacks column `{name}` (has {})", header.join(",")),
            )
        })
    };
    let (c_drop, c_delay, c_seed) = (find("drop")?, find("delay")?, find("seed")?);
    let c_error = header.iter().position(|h| h == "error");
    let mut c_metrics = [0usize; METRICS.len()];
    for (c, (name, ..)) in c_metrics.iter_mut().zip(METRICS) {
        *c = find(name)?;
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
        for (m, &c) in metrics.iter_mut().zip(&c_metrics) {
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
            drop: number(c_drop)?,
            delay: number(c_delay)?,
            seed,
            metrics,
            failed: c_error.is_some_and(|c| !cells[c].is_empty()),
        });
    }
    Ok(rows)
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
}

fn aggregate(rows: &[SweepRow]) -> BTreeMap<(u64, u64), Cell> {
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
                values: [None; METRICS.len()],
            };
            for (m, (_, _, how, _)) in METRICS.iter().enumerate() {
                let xs: Vec<f64> = rs.iter().filter_map(|r| r.metrics[m]).collect();
                if xs.is_empty() {
                    continue;
                }
                cell.values[m] = Some(match how {
                    Combine::Sum => xs.iter().sum(),
                    Combine::Mean => xs.iter().sum::<f64>() / xs.len() as f64,
                    Combine::Min => xs.iter().copied().fold(f64::INFINITY, f64::min),
                });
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
fn colours(metric: &str, v: f64, lo: f64, hi: f64) -> (String, &'static str) {
    if metric == "violations" {
        // Zero is the claim: pale green; any violation is red.
        return if v == 0.0 {
            ("#d9f0d3".into(), "#222")
        } else {
            ("#c00000".into(), "#fff")
        };
    }
    let u = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
    let (r, g, b) = ramp(u);
    let light = 0.299 * r as f64 + 0.587 * g as f64 + 0.114 * b as f64 > 140.0;
    (
        format!("#{r:02x}{g:02x}{b:02x}"),
        if light { "#222" } else { "#fff" },
    )
}

fn heat_map(m: usize, cells: &BTreeMap<(u64, u64), Cell>, drops: &[f64], delays: &[f64]) -> String {
    let (metric, title, _, decimals) = METRICS[m];
    let (cw, ch, left, top) = (74.0, 34.0, 92.0, 48.0);
    let w = (left + cw * delays.len() as f64 + 20.0).max(330.0);
    let h = top + ch * drops.len() as f64 + 62.0;
    let vals: Vec<f64> = cells.values().filter_map(|c| c.values[m]).collect();
    let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut s = format!(
        r#"<svg id="heat-{metric}" class="chart heatmap" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img"><text x="8" y="18" class="label">{}</text>"#,
        esc(title)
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
            let (fill, ink, text, tip) = match cell.and_then(|c| c.values[m].map(|v| (c, v))) {
                Some((c, v)) => {
                    let (fill, ink) = colours(metric, v, lo, hi);
                    (
                        fill,
                        ink,
                        format!("{v:.decimals$}"),
                        format!(
                            "drop {drop}, delay {delay}: {v:.decimals$} over {} seeds{}",
                            c.seeds,
                            failed_note(c)
                        ),
                    )
                }
                None => (
                    "#eeeeee".into(),
                    "#777",
                    "–".into(),
                    format!("drop {drop}, delay {delay}: no value"),
                ),
            };
            let _ = write!(
                s,
                r##"<rect x="{x:.1}" y="{y:.1}" width="{cw}" height="{ch}" fill="{fill}" stroke="#fff"><title>{}</title></rect><text x="{:.1}" y="{:.1}" text-anchor="middle" class="tick" style="fill:{ink}">{}</text>"##,
                esc(&tip),
                x + cw / 2.0,
                y + ch / 2.0 + 4.0,
                esc(&text)
            );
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
    if metric == "violations" {
        let _ = write!(
            s,
            r##"<rect x="{left}" y="{:.1}" width="14" height="10" fill="#d9f0d3"/><text x="{:.1}" y="{:.1}" class="tick">0</text><rect x="{:.1}" y="{:.1}" width="14" height="10" fill="#c00000"/><text x="{:.1}" y="{:.1}" class="tick">any violation</text>"##,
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

/// The page for the rows of `sweep.csv` in `dir`.
pub fn render_sweep(rows: &[SweepRow], dir: &Path) -> String {
    let cells = aggregate(rows);
    let drops = distinct(rows.iter().map(|r| r.drop));
    let delays = distinct(rows.iter().map(|r| r.delay));
    let seeds = distinct(rows.iter().map(|r| r.seed as f64));
    let mut h = format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>etiquette sweep: {d}</title>
{trap}<style>{style}</style></head><body><div id="report-error" hidden></div><main>
<h1>Fault sweep</h1><p class="caption">{d}: {n} runs, {c} cells ({nd} drop × {nl} delay), {ns} seeds. Each cell combines its seeds; hover a cell for the count.</p>
<section id="heatmaps"><h2>Heat maps</h2><div class="heatmaps">"#,
        d = esc(&dir.display().to_string()),
        trap = super::ERROR_TRAP,
        style = super::STYLE,
        n = rows.len(),
        c = cells.len(),
        nd = drops.len(),
        nl = delays.len(),
        ns = seeds.len(),
    );
    for m in 0..METRICS.len() {
        h.push_str(&heat_map(m, &cells, &drops, &delays));
    }
    h.push_str(r#"</div></section><section id="cells"><h2>Cells</h2><table id="sweep-table"><thead><tr><th>drop</th><th>delay</th><th>seeds</th><th>failed runs</th>"#);
    for (name, ..) in METRICS {
        let _ = write!(h, "<th>{}</th>", esc(name));
    }
    h.push_str("</tr></thead><tbody>");
    for &drop in &drops {
        for &delay in &delays {
            let Some(cell) = cells.get(&(drop.to_bits(), delay.to_bits())) else {
                continue;
            };
            let _ = write!(
                h,
                r#"<tr><td class="num">{drop}</td><td class="num">{delay}</td><td class="num">{}</td><td class="num">{}</td>"#,
                cell.seeds, cell.failed
            );
            for (m, (.., decimals)) in METRICS.iter().enumerate() {
                let text = cell.values[m].map_or("n/a".into(), |v| format!("{v:.decimals$}"));
                let _ = write!(h, r#"<td class="num">{text}</td>"#);
            }
            h.push_str("</tr>");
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
    let rows = parse_sweep(&text, &csv)?;
    let path = dir.join("sweep.html");
    write_atomically(&path, render_sweep(&rows, dir).as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str = "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m,extra\n\
        0,0,1,0,1.0,540,10.0,2.0,x\n\
        0,0,2,0,0.5,560,12.0,1.5,x\n\
        0.3,5,1,2,,500,20.0,0.5,x\n";

    #[test]
    fn cells_combine_their_seeds() {
        let rows = parse_sweep(CSV, Path::new("sweep.csv")).unwrap();
        assert_eq!(rows.len(), 3);
        let cells = aggregate(&rows);
        let a = &cells[&(0f64.to_bits(), 0f64.to_bits())];
        assert_eq!(a.seeds, 2);
        assert_eq!(a.values[0], Some(0.0));
        assert_eq!(a.values[1], Some(0.75));
        assert_eq!(a.values[2], Some(550.0));
        assert_eq!(a.values[4], Some(1.5));
        let b = &cells[&(0.3f64.to_bits(), 5f64.to_bits())];
        assert_eq!(b.values[1], None, "an empty agreement is missing, not zero");
        assert_eq!(b.values[0], Some(2.0));
    }

    #[test]
    fn the_page_has_a_heat_map_per_metric_and_no_external_reference() {
        let rows = parse_sweep(CSV, Path::new("sweep.csv")).unwrap();
        let page = render_sweep(&rows, Path::new("sweeps/x"));
        for (name, ..) in METRICS {
            assert!(page.contains(&format!(r#"id="heat-{name}""#)), "{name}");
        }
        assert!(!page.contains("http://") && !page.contains("https://"));
    }

    #[test]
    fn quoted_fields_and_failed_runs_read() {
        let text = "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m,error,run_dir\n\
            0,0,1,0,1,540,10,2,,runs/a\n\
            0,0,2,,,,,,\"world exited, code 2: \"\"x\"\"\",runs/b\n";
        let rows = parse_sweep(text, Path::new("sweep.csv")).unwrap();
        assert_eq!(rows.len(), 2);
        assert!(!rows[0].failed && rows[1].failed);
        assert_eq!(rows[1].metrics, [None; 5]);
        let cells = aggregate(&rows);
        let c = &cells[&(0f64.to_bits(), 0f64.to_bits())];
        assert_eq!((c.seeds, c.failed), (2, 1));
        assert_eq!(c.values[2], Some(540.0));
        assert_eq!(
            csv_fields(r#"a, "b,c" ,"d""e""#).unwrap(),
            vec!["a", "b,c", r#"d"e"#]
        );
        assert!(csv_fields(r#"a,"b"#).is_err());
    }

    #[test]
    fn bad_sweeps_name_the_file_line_and_column() {
        for (text, needle) in [
            ("", "no header"),
            ("drop,delay,seed\n", "lacks column `violations`"),
            (
                "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m\n0,0,1,0,1,5\n",
                "sweep.csv:2: 6 fields",
            ),
            (
                "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m\n0,0,x,0,1,5,1,1\n",
                "column `seed`",
            ),
            (
                "drop,delay,seed,violations,order_agreement,throughput_veh_h,mean_delay_s,min_separation_m\nlots,0,1,0,1,5,1,1\n",
                "column `drop`",
            ),
        ] {
            let e = parse_sweep(text, Path::new("d/sweep.csv")).unwrap_err().to_string();
            assert!(e.contains("d/sweep.csv") && e.contains(needle), "{text:?}: {e}");
        }
    }
}
