//! `etiquette sweep`: a grid of fault settings × seeds, every cell a real
//! multi-process run.
//!
//! Cells run `jobs` at a time, each with its own embedded router on its own
//! free port and its own key prefix, into `<out>/drop<P>-delay<D>-seed<S>/`.
//! `sweep.csv` has one row per cell and seed; `sweep.md` aggregates over
//! seeds per `(drop, delay)` — the table a person reads. Progress goes to
//! stderr: one line per finished cell (rewritten in place on a terminal).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use etiquette_common::consensus::Policy;
use etiquette_common::run::ClockMode;
use tokio::sync::watch;

use crate::run::{run, FaultOverrides, RunOptions};
use crate::summary::Summary;

/// What to sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Drop probabilities.
    pub drops: Vec<f64>,
    /// Delays (ticks in lockstep).
    pub delays: Vec<f64>,
    /// Seeds, inclusive range.
    pub seeds: (u64, u64),
    /// Cells run at once.
    pub jobs: usize,
    /// Output directory.
    pub out: PathBuf,
    /// Ordering policy.
    pub policy: Policy,
    /// Other faults, applied to every cell.
    pub faults: FaultOverrides,
    /// Per-agent timeout of each run.
    pub agent_timeout: std::time::Duration,
}

/// One finished cell.
#[derive(Debug, Clone)]
pub struct Cell {
    /// Drop probability.
    pub drop: f64,
    /// Delay.
    pub delay: f64,
    /// Seed.
    pub seed: u64,
    /// The run's summary, or why it failed.
    pub result: Result<Summary, String>,
    /// Where its record is.
    pub run_dir: PathBuf,
}

/// How a sweep ended.
#[derive(Debug)]
pub struct SweepOutcome {
    /// Every cell, sorted by drop, delay and seed.
    pub cells: Vec<Cell>,
    /// `sweep.csv`.
    pub csv: PathBuf,
    /// `sweep.md`.
    pub md: PathBuf,
}

/// A number as it appears in a directory name: `0.3` → `0.3`, `5` → `5`.
fn tag(x: f64) -> String {
    format!("{x}")
}

/// Runs the sweep.
pub async fn sweep(
    opts: SweepOptions,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<SweepOutcome, String> {
    let (lo, hi) = opts.seeds;
    let mut todo: Vec<(f64, f64, u64)> = Vec::new();
    for &d in &opts.drops {
        for &l in &opts.delays {
            for s in lo..=hi {
                todo.push((d, l, s));
            }
        }
    }
    let total = todo.len();
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| format!("cannot create {}: {e}", opts.out.display()))?;
    let queue = Arc::new(Mutex::new(todo.into_iter().rev().collect::<Vec<_>>()));
    let done: Arc<Mutex<Vec<Cell>>> = Arc::new(Mutex::new(Vec::new()));
    let (stop_tx, stop_rx) = watch::channel(false);
    let started = Instant::now();
    let tty = std::io::stderr().is_terminal();
    let mut workers = tokio::task::JoinSet::new();
    for _ in 0..opts.jobs.max(1) {
        let (queue, done, opts) = (Arc::clone(&queue), Arc::clone(&done), opts.clone());
        let stop_rx = stop_rx.clone();
        workers.spawn(async move {
            loop {
                let next = queue.lock().ok().and_then(|mut q| q.pop());
                let Some((drop, delay, seed)) = next else { break };
                if *stop_rx.borrow() {
                    break;
                }
                let run_dir = opts
                    .out
                    .join(format!("drop{}-delay{}-seed{seed}", tag(drop), tag(delay)));
                let mut faults = opts.faults.clone();
                faults.drop = Some(drop);
                faults.delay = Some(delay);
                let ropts = RunOptions {
                    scenario: opts.scenario.clone(),
                    seed: Some(seed),
                    mode: ClockMode::Lockstep,
                    policy: opts.policy,
                    listen: None,
                    connect: Vec::new(),
                    out: Some(run_dir.clone()),
                    faults,
                    agent_timeout: opts.agent_timeout,
                    progress: false,
                };
                let mut rx = stop_rx.clone();
                let stopped = async move {
                    let _ = rx.wait_for(|s| *s).await;
                };
                let result = run(ropts, stopped).await.map(|o| o.summary);
                let Ok(mut d) = done.lock() else { break };
                let line = match &result {
                    Ok(s) => format!(
                        "drop {drop} delay {delay} seed {seed}: {} violations, agreement {}, {:.0} veh/h",
                        s.violations,
                        s.commit_agreement.map_or("n/a".into(), |a| format!("{a:.3}")),
                        s.throughput_veh_h
                    ),
                    Err(e) => format!("drop {drop} delay {delay} seed {seed}: FAILED: {e}"),
                };
                d.push(Cell {
                    drop,
                    delay,
                    seed,
                    result,
                    run_dir,
                });
                let n = d.len();
                let el = started.elapsed().as_secs_f64();
                let eta = el / n as f64 * (total - n) as f64;
                if tty {
                    eprint!("\r\x1b[2K[{n}/{total}] {line} ({el:.0} s, ~{eta:.0} s left)");
                } else {
                    eprintln!("[{n}/{total}] {line} ({el:.0} s, ~{eta:.0} s left)");
                }
            }
        });
    }
    let mut shutdown = std::pin::pin!(shutdown);
    let mut interrupted = false;
    loop {
        tokio::select! {
            r = workers.join_next() => match r {
                Some(_) => {}
                None => break,
            },
            _ = &mut shutdown, if !interrupted => {
                interrupted = true;
                let _ = stop_tx.send(true);
            }
        }
    }
    if tty {
        eprintln!();
    }
    let mut cells = done.lock().map(|d| d.clone()).unwrap_or_default();
    cells.sort_by(|a, b| {
        (a.drop, a.delay, a.seed)
            .partial_cmp(&(b.drop, b.delay, b.seed))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let csv = opts.out.join("sweep.csv");
    let md = opts.out.join("sweep.md");
    write(&csv, &to_csv(&cells))?;
    write(&md, &to_markdown(&opts, &cells))?;
    if let Err(e) = crate::report::write_sweep_html(&opts.out) {
        eprintln!("error: cannot write sweep.html: {e}");
    }
    if interrupted {
        return Err(format!(
            "interrupted after {} of {total} cells (written to {})",
            cells.len(),
            csv.display()
        ));
    }
    Ok(SweepOutcome { cells, csv, md })
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The CSV header; the row writer below follows it.
pub const CSV_HEADER: &str = "drop,delay,seed,vehicles,completed,lost,blocked,violations,order_agreement,decisions,throughput_veh_h,mean_delay_s,p95_delay_s,min_separation_m,mean_batch_length,faults_injected,shield_ticks,wall_s,error,run_dir";

fn to_csv(cells: &[Cell]) -> String {
    let mut out = format!("{CSV_HEADER}\n");
    for c in cells {
        let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
        let row = match &c.result {
            Ok(s) => {
                let extra = |k: &str| s.extra.get(k).map_or(String::new(), |v| v.to_string());
                format!(
                    "{},{},{},{},{},{},{},{},{},{},{:.1},{:.3},{:.3},{},{:.3},{},{},{:.2},,{}",
                    c.drop,
                    c.delay,
                    c.seed,
                    s.vehicles,
                    s.completed,
                    s.lost.len(),
                    s.blocked.len(),
                    s.violations,
                    opt(s.commit_agreement),
                    s.decisions,
                    s.throughput_veh_h,
                    s.mean_delay_s,
                    s.p95_delay_s,
                    opt(s.min_separation_m),
                    s.mean_batch_length,
                    extra("faults_injected"),
                    extra("shield_ticks"),
                    s.wall_s,
                    c.run_dir.display()
                )
            }
            Err(e) => format!(
                "{},{},{},,,,,,,,,,,,,,,,\"{}\",{}",
                c.drop,
                c.delay,
                c.seed,
                e.replace('"', "'"),
                c.run_dir.display()
            ),
        };
        out.push_str(&row);
        out.push('\n');
    }
    out
}

fn to_markdown(opts: &SweepOptions, cells: &[Cell]) -> String {
    let mut groups: BTreeMap<(u64, u64), Vec<&Cell>> = BTreeMap::new();
    for c in cells {
        groups
            .entry((c.drop.to_bits(), c.delay.to_bits()))
            .or_default()
            .push(c);
    }
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Sweep of {}\n\nSeeds {}..{}, policy {:?}, lockstep; every cell a real multi-process run. \
         Per (drop, delay): violations summed over seeds, the other columns the mean over seeds \
         (agreement also its minimum), min separation the minimum.\n",
        opts.scenario.display(),
        opts.seeds.0,
        opts.seeds.1,
        opts.policy
    );
    out.push_str("| drop | delay (ticks) | runs | failed | violations | min separation (m) | order agreement (mean / min) | completed | throughput (veh/h) | mean delay (s) | shield ticks |\n");
    out.push_str(
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for list in groups.values() {
        let ok: Vec<&Summary> = list.iter().filter_map(|c| c.result.as_ref().ok()).collect();
        let failed = list.len() - ok.len();
        let mean = |f: &dyn Fn(&Summary) -> f64| {
            if ok.is_empty() {
                f64::NAN
            } else {
                ok.iter().map(|s| f(s)).sum::<f64>() / ok.len() as f64
            }
        };
        let agree: Vec<f64> = ok.iter().filter_map(|s| s.commit_agreement).collect();
        let agree_mean = if agree.is_empty() {
            "n/a".to_owned()
        } else {
            format!(
                "{:.3} / {:.3}",
                agree.iter().sum::<f64>() / agree.len() as f64,
                agree.iter().copied().fold(f64::INFINITY, f64::min)
            )
        };
        let min_sep = ok
            .iter()
            .filter_map(|s| s.min_separation_m)
            .fold(f64::INFINITY, f64::min);
        let completed: usize = ok.iter().map(|s| s.completed).sum();
        let vehicles: usize = ok.iter().map(|s| s.vehicles).sum();
        let shield = mean(&|s| {
            s.extra
                .get("shield_ticks")
                .and_then(serde_json::Value::as_f64)
                .unwrap_or(0.0)
        });
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {:.2} | {} | {}/{} | {:.0} | {:.1} | {:.0} |",
            list[0].drop,
            list[0].delay,
            list.len(),
            failed,
            ok.iter().map(|s| s.violations).sum::<u64>(),
            min_sep,
            agree_mean,
            completed,
            vehicles,
            mean(&|s| s.throughput_veh_h),
            mean(&|s| s.mean_delay_s),
            shield
        );
    }
    out
}

/// Parses `A..B` (inclusive).
pub fn parse_seeds(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("{s:?}: expected A..B, for example 1..5"))?;
    let a: u64 = a
        .parse()
        .map_err(|_| format!("{s:?}: {a:?} is not a seed"))?;
    let b: u64 = b
        .parse()
        .map_err(|_| format!("{s:?}: {b:?} is not a seed"))?;
    if b < a || b - a >= 10_000 {
        return Err(format!("{s:?}: expected A <= B and at most 10000 seeds"));
    }
    Ok((a, b))
}
