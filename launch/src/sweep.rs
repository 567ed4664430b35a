//! `etiquette sweep`: a grid of fault settings × seeds, every cell a real
//! multi-process run.
//!
//! Cells run `jobs` at a time, each with its own embedded router on its own
//! free port and its own key prefix, into `<out>/drop<P>-delay<D>-seed<S>/`
//! (`…-seed<S>-<policy>/` for a policy other than least action). With
//! several policies (`--policy least-action,fcfs,announce`) every cell and
//! seed runs under each, and the table puts them side by side.
//! The other faults of [`SweepOptions::faults`] (`--jitter`, `--reorder`,
//! `--duplicate`) apply to every cell. `sweep.csv` has one row per cell and
//! seed, with the run's [`Outcome`]; `sweep.md` aggregates over seeds per
//! `(drop, delay)` — the table a person reads, where a stuck run counts as
//! failed. Progress goes to stderr: one line per finished cell (rewritten
//! in place on a terminal). [`Tally::exit_code`] is the command's exit
//! code.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use etiquette_common::consensus::Policy;
use etiquette_common::run::ClockMode;
use tokio::sync::watch;

use etiquette_common::scenario::Scenario;

use crate::outcome::Outcome;
use crate::run::{run, DriverOverrides, FaultOverrides, Finished, RunOptions, Security};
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
    /// Ordering policies, side by side in every cell.
    pub policies: Vec<Policy>,
    /// Other faults, applied to every cell.
    pub faults: FaultOverrides,
    /// Per-agent timeout of each run.
    pub agent_timeout: std::time::Duration,
    /// Drivers, in every cell.
    pub drivers: DriverOverrides,
    /// Overrides the scenario's `drain_s` in every cell.
    pub drain_s: Option<f64>,
    /// Every run on an open bus (`--insecure`) instead of a secured one.
    pub insecure: bool,
}

/// One finished cell.
#[derive(Debug, Clone)]
pub struct Cell {
    /// The policy it ran.
    pub policy: Policy,
    /// Drop probability.
    pub drop: f64,
    /// Delay.
    pub delay: f64,
    /// Seed.
    pub seed: u64,
    /// The run's summary, or why it failed with no record.
    pub result: Result<Summary, String>,
    /// A process failure that left the record standing (an agent that
    /// died on its own): the run has a summary and still failed.
    pub process_failure: Option<String>,
    /// Where its record is.
    pub run_dir: PathBuf,
}

impl Cell {
    /// The run failed as a process: no record, or an agent died on its own.
    pub fn process_failed(&self) -> bool {
        self.result.is_err() || self.process_failure.is_some()
    }

    /// The run's outcome, if it has a summary.
    pub fn outcome(&self) -> Option<Outcome> {
        self.result.as_ref().ok().map(|s| s.outcome)
    }

    /// Failed in the table's sense: as a process, or stuck.
    pub fn failed(&self) -> bool {
        self.process_failed() || self.outcome() == Some(Outcome::Stuck)
    }
}

/// The counts a sweep's exit code is decided from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    /// Runs that failed as processes.
    pub process_failures: usize,
    /// Runs with a separation violation.
    pub unsafe_runs: usize,
    /// Runs that were stuck.
    pub stuck: usize,
}

impl Tally {
    /// Counts `cells`.
    pub fn of(cells: &[Cell]) -> Self {
        let mut t = Self::default();
        for c in cells {
            if c.process_failed() {
                t.process_failures += 1;
            }
            if c.result.as_ref().is_ok_and(|s| s.violations > 0) {
                t.unsafe_runs += 1;
            }
            if c.outcome() == Some(Outcome::Stuck) {
                t.stuck += 1;
            }
        }
        t
    }

    /// `etiquette sweep`'s exit code: 2 when a run failed as a process
    /// (bad input exits 2 before any run), else 1 when a run was unsafe,
    /// else 3 when a run was stuck, else 0. Saturated, lost and disagreed
    /// runs are what the table measures, not failures.
    pub fn exit_code(&self) -> u8 {
        if self.process_failures > 0 {
            2
        } else if self.unsafe_runs > 0 {
            1
        } else if self.stuck > 0 {
            3
        } else {
            0
        }
    }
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

impl SweepOutcome {
    /// The counts of its cells.
    pub fn tally(&self) -> Tally {
        Tally::of(&self.cells)
    }
}

/// Every cell's faults, validated before any run: a bad value is bad input
/// (exit 2) once, not a failed run per cell.
fn validate_cells(opts: &SweepOptions) -> Result<(), String> {
    let scenario = Scenario::load(&opts.scenario).map_err(|e| e.to_string())?;
    let origin = opts.scenario.display();
    for &drop in &opts.drops {
        for &delay in &opts.delays {
            let mut f = opts.faults.clone();
            f.drop = Some(drop);
            f.delay = Some(delay);
            let faults = f.apply(&scenario.faults);
            faults
                .validate()
                .and_then(|()| faults.validate_lockstep())
                .map_err(|e| format!("{origin}: {e}"))?;
        }
    }
    Ok(())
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
    if opts.policies.is_empty() {
        return Err("--policy: no policy given".into());
    }
    let mut todo: Vec<(Policy, f64, f64, u64)> = Vec::new();
    for &d in &opts.drops {
        for &l in &opts.delays {
            for s in lo..=hi {
                for &policy in &opts.policies {
                    todo.push((policy, d, l, s));
                }
            }
        }
    }
    let total = todo.len();
    validate_cells(&opts)?;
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
                let Some((policy, drop, delay, seed)) = next else { break };
                if *stop_rx.borrow() {
                    break;
                }
                let suffix = match policy {
                    Policy::LeastAction => String::new(),
                    other => format!("-{}", other.name()),
                };
                let run_dir = opts.out.join(format!(
                    "drop{}-delay{}-seed{seed}{suffix}",
                    tag(drop),
                    tag(delay)
                ));
                let mut faults = opts.faults.clone();
                faults.drop = Some(drop);
                faults.delay = Some(delay);
                let ropts = RunOptions {
                    scenario: opts.scenario.clone(),
                    seed: Some(seed),
                    mode: ClockMode::Lockstep,
                    policy,
                    listen: None,
                    connect: Vec::new(),
                    out: Some(run_dir.clone()),
                    faults,
                    agent_timeout: opts.agent_timeout,
                    progress: false,
                    drivers: opts.drivers,
                    drain_s: opts.drain_s,
                    security: if opts.insecure {
                        Security::Insecure
                    } else {
                        Security::Secured { observer: None }
                    },
                    shard: None,
                    run_id: None,
                };
                let mut rx = stop_rx.clone();
                let stopped = async move {
                    let _ = rx.wait_for(|s| *s).await;
                };
                let (result, process_failure) = match run(ropts, stopped).await.and_then(Finished::judged) {
                    Ok(o) => {
                        let failure = (!o.failures.is_empty())
                            .then(|| format!("process failure: {}", o.failures.join("; ")));
                        (Ok(o.summary), failure)
                    }
                    Err(e) => (Err(e), None),
                };
                let Ok(mut d) = done.lock() else { break };
                let line = match &result {
                    Ok(s) => format!(
                        "{} drop {drop} delay {delay} seed {seed}: {}{}, {} violations, {} agreement {}, {}/{} completed, {:.0} veh/h",
                        policy.name(),
                        s.outcome.name(),
                        process_failure.as_deref().map_or(String::new(), |f| format!(" ({f})")),
                        s.violations,
                        if s.grant_agreement.is_some() { "grant" } else { "pairwise" },
                        s.pairwise_agreement
                            .or(s.grant_agreement)
                            .map_or("n/a".into(), |a| format!("{a:.4}")),
                        s.completed,
                        s.vehicles,
                        s.throughput_veh_h
                    ),
                    Err(e) => format!("{} drop {drop} delay {delay} seed {seed}: FAILED: {e}", policy.name()),
                };
                d.push(Cell {
                    policy,
                    drop,
                    delay,
                    seed,
                    result,
                    process_failure,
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
    let rank = |p: Policy| opts.policies.iter().position(|&x| x == p);
    cells.sort_by(|a, b| {
        a.drop
            .total_cmp(&b.drop)
            .then(a.delay.total_cmp(&b.delay))
            .then(rank(a.policy).cmp(&rank(b.policy)))
            .then(a.seed.cmp(&b.seed))
    });
    let csv = opts.out.join("sweep.csv");
    let md = opts.out.join("sweep.md");
    write(&csv, &to_csv(&opts, &cells))?;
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
pub const CSV_HEADER: &str = "policy,drop,delay,seed,outcome,vehicles,completed,queued_outside_at_end,in_network_at_end,lost,blocked,violations,pairwise_agreement,pair_ticks,group_agreement,disagreement_episodes,commit_agreement,decisions,grant_agreement,grant_ticks,deadlocks,longest_standstill_s,longest_no_progress_s,throughput_veh_h,mean_delay_s,p95_delay_s,min_separation_m,mean_batch_length,faults_injected,shield_ticks,decision_msgs_per_veh_s,decision_bytes_per_veh_s,beacon_msgs_per_veh_s,beacon_bytes_per_veh_s,jitter,reorder,duplicate,wall_s,error,run_dir";

/// A CSV field that may hold commas or quotes: quoted, `"` doubled.
fn quoted(text: &str) -> String {
    format!("\"{}\"", text.replace('"', "\"\""))
}

fn to_csv(opts: &SweepOptions, cells: &[Cell]) -> String {
    let width = CSV_HEADER.split(',').count();
    let mut out = format!("{CSV_HEADER}\n");
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    let f = &opts.faults;
    for c in cells {
        let mut row: Vec<String> = vec![
            c.policy.name().to_owned(),
            c.drop.to_string(),
            c.delay.to_string(),
            c.seed.to_string(),
        ];
        match &c.result {
            Ok(s) => {
                let extra = |k: &str| s.extra.get(k).map_or(String::new(), |v| v.to_string());
                row.extend([
                    s.outcome.name().to_owned(),
                    s.vehicles.to_string(),
                    s.completed.to_string(),
                    s.queued_outside_at_end.to_string(),
                    s.in_network_at_end.to_string(),
                    s.lost.len().to_string(),
                    s.blocked.len().to_string(),
                    s.violations.to_string(),
                    opt(s.pairwise_agreement),
                    s.pair_ticks.to_string(),
                    opt(s.group_agreement),
                    s.disagreement_episodes.len().to_string(),
                    opt(s.commit_agreement),
                    s.decisions.to_string(),
                    opt(s.grant_agreement),
                    s.grant_ticks.to_string(),
                    s.deadlocks.to_string(),
                    format!("{:.1}", s.longest_standstill_s),
                    format!("{:.1}", s.longest_no_progress_s),
                    format!("{:.1}", s.throughput_veh_h),
                    format!("{:.3}", s.mean_delay_s),
                    format!("{:.3}", s.p95_delay_s),
                    opt(s.min_separation_m),
                    format!("{:.3}", s.mean_batch_length),
                    extra("faults_injected"),
                    extra("shield_ticks"),
                    format!("{:.3}", s.decision_traffic().messages),
                    format!("{:.1}", s.decision_traffic().bytes),
                    format!("{:.3}", beacons(s).messages),
                    format!("{:.1}", beacons(s).bytes),
                    opt(f.jitter),
                    opt(f.reorder),
                    opt(f.duplicate),
                    format!("{:.2}", s.wall_s),
                    c.process_failure.as_deref().map_or(String::new(), quoted),
                ]);
            }
            Err(e) => {
                // the metrics are missing; the faults and the error are not
                row.resize(width - 6, String::new());
                row.extend([
                    opt(f.jitter),
                    opt(f.reorder),
                    opt(f.duplicate),
                    String::new(),
                    quoted(e),
                ]);
            }
        }
        row.push(c.run_dir.display().to_string());
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// The beacon family's traffic per vehicle per second (zero if none).
fn beacons(s: &Summary) -> crate::summary::WireRate {
    s.wire_per_vehicle_s
        .get("cell")
        .copied()
        .unwrap_or(crate::summary::WireRate {
            messages: 0.0,
            bytes: 0.0,
        })
}

/// `mean / min` of some values, `n/a` if none.
fn mean_min(xs: &[f64], decimals: usize) -> String {
    if xs.is_empty() {
        return "n/a".to_owned();
    }
    format!(
        "{:.decimals$} / {:.decimals$}",
        xs.iter().sum::<f64>() / xs.len() as f64,
        xs.iter().copied().fold(f64::INFINITY, f64::min)
    )
}

/// The outcomes of a cell's runs, counted: `3 ok, 2 saturated`.
fn outcomes(list: &[&Cell]) -> String {
    let mut n: BTreeMap<&str, usize> = BTreeMap::new();
    for c in list {
        let name = c.outcome().map_or("no record", Outcome::name);
        *n.entry(name).or_default() += 1;
    }
    n.iter()
        .map(|(name, k)| format!("{k} {name}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn to_markdown(opts: &SweepOptions, cells: &[Cell]) -> String {
    // cells arrive sorted by drop, delay, policy and seed: groups keep it
    let mut groups: Vec<Vec<&Cell>> = Vec::new();
    for c in cells {
        match groups.last_mut() {
            Some(g)
                if g[0].drop.to_bits() == c.drop.to_bits()
                    && g[0].delay.to_bits() == c.delay.to_bits()
                    && g[0].policy == c.policy =>
            {
                g.push(c);
            }
            _ => groups.push(vec![c]),
        }
    }
    let policies: Vec<&str> = opts.policies.iter().map(|p| p.name()).collect();
    let f = &opts.faults;
    let fixed: Vec<String> = [
        ("jitter", f.jitter, " ticks"),
        ("reorder", f.reorder, ""),
        ("duplicate", f.duplicate, ""),
    ]
    .iter()
    .filter_map(|(name, x, unit)| x.map(|x| format!("{name} {x}{unit}")))
    .chain(
        opts.drain_s
            .map(|d| format!("a drain of {d} s after the last arrival")),
    )
    .collect();
    let fixed = if fixed.is_empty() {
        String::new()
    } else {
        format!(" In every cell: {}.", fixed.join(", "))
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Sweep of {}\n\nSeeds {}..{}, {} {}, lockstep; every cell a real multi-process run.{fixed} \
         Per (drop, delay): violations and episodes summed over seeds, the agreements their mean and \
         minimum, min separation the minimum, the other columns the mean over seeds. *Failed* counts \
         the runs that failed as processes and the *stuck* ones (traffic stood still, or no vehicle \
         left for a long time). *Decision msgs* are the messages per vehicle per second on the \
         families that carry decisions (none under least action or FCFS), with their payload bytes; \
         *beacons* the same for the state beacons. Under reservation no agent orders anything: its \
         agreement, marked *(grants)*, is the share of vehicle-ticks on which a vehicle and its \
         manager held the same grant.\n",
        opts.scenario.display(),
        opts.seeds.0,
        opts.seeds.1,
        if policies.len() > 1 { "policies side by side:" } else { "policy" },
        policies.join(", ")
    );
    out.push_str("| drop | delay (ticks) | policy | runs | failed | stuck | outcomes | violations | min separation (m) | pairwise agreement (mean / min) | episodes | commit agreement (mean / min) | completed | throughput (veh/h) | mean delay (s) | p95 delay (s) | shield ticks | decision msgs (bytes) /veh·s | beacons (bytes) /veh·s |\n");
    out.push_str(
        "| ---: | ---: | --- | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for list in &groups {
        let ok: Vec<&Summary> = list.iter().filter_map(|c| c.result.as_ref().ok()).collect();
        let failed = list.iter().filter(|c| c.failed()).count();
        let stuck = list
            .iter()
            .filter(|c| c.outcome() == Some(Outcome::Stuck))
            .count();
        let mean = |f: &dyn Fn(&Summary) -> f64| {
            if ok.is_empty() {
                f64::NAN
            } else {
                ok.iter().map(|s| f(s)).sum::<f64>() / ok.len() as f64
            }
        };
        // under reservation: the agreement with the managers' grants
        let pairwise: Vec<f64> = ok
            .iter()
            .filter_map(|s| s.pairwise_agreement.or(s.grant_agreement))
            .collect();
        let of_grants = ok.iter().any(|s| s.grant_agreement.is_some());
        let commit: Vec<f64> = ok.iter().filter_map(|s| s.commit_agreement).collect();
        let episodes: usize = ok.iter().map(|s| s.disagreement_episodes.len()).sum();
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
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.2} | {}{} | {} | {} | {}/{} | {:.0} | {:.1} | {:.1} | {:.0} | {:.2} ({:.0}) | {:.2} ({:.0}) |",
            list[0].drop,
            list[0].delay,
            list[0].policy.name(),
            list.len(),
            failed,
            stuck,
            outcomes(list),
            ok.iter().map(|s| s.violations).sum::<u64>(),
            min_sep,
            mean_min(&pairwise, 4),
            if of_grants { " (grants)" } else { "" },
            episodes,
            mean_min(&commit, 3),
            completed,
            vehicles,
            mean(&|s| s.throughput_veh_h),
            mean(&|s| s.mean_delay_s),
            mean(&|s| s.p95_delay_s),
            shield,
            mean(&|s| s.decision_traffic().messages),
            mean(&|s| s.decision_traffic().bytes),
            mean(&|s| beacons(s).messages),
            mean(&|s| beacons(s).bytes),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> SweepOptions {
        SweepOptions {
            scenario: PathBuf::from("scenarios/cross-paper.toml"),
            drops: vec![0.3],
            delays: vec![5.0],
            seeds: (1, 1),
            jobs: 1,
            out: PathBuf::from("/tmp/unused"),
            policies: vec![Policy::LeastAction],
            faults: FaultOverrides {
                jitter: Some(5.0),
                reorder: Some(0.2),
                ..FaultOverrides::default()
            },
            agent_timeout: std::time::Duration::from_secs(10),
            drivers: DriverOverrides::default(),
            drain_s: None,
            insecure: false,
        }
    }

    fn failed_cell(error: &str) -> Cell {
        Cell {
            policy: Policy::LeastAction,
            drop: 0.3,
            delay: 5.0,
            seed: 1,
            result: Err(error.to_owned()),
            process_failure: None,
            run_dir: PathBuf::from("sweeps/x/drop0.3-delay5-seed1"),
        }
    }

    #[test]
    fn a_failed_row_has_every_column_and_sweep_html_reads_the_header() {
        let csv = to_csv(&opts(), &[failed_cell("world exited, \"badly\", twice")]);
        let rows = crate::report::sweep::parse_sweep(&csv, Path::new("sweep.csv"));
        let rows = match rows {
            Ok(r) => r.rows,
            Err(e) => panic!("{e}\n{csv}"),
        };
        assert_eq!(rows.len(), 1);
        assert!(rows[0].failed);
        assert_eq!((rows[0].drop, rows[0].delay, rows[0].seed), (0.3, 5.0, 1));
        for column in [
            "outcome",
            "pairwise_agreement",
            "group_agreement",
            "disagreement_episodes",
            "commit_agreement",
            "jitter",
        ] {
            assert!(CSV_HEADER.split(',').any(|c| c == column), "{column}");
        }
    }

    #[test]
    fn the_exit_code_puts_process_failures_then_violations_then_stuck_runs() {
        let t = |process_failures, unsafe_runs, stuck| {
            Tally {
                process_failures,
                unsafe_runs,
                stuck,
            }
            .exit_code()
        };
        assert_eq!(t(0, 0, 0), 0);
        assert_eq!(t(0, 0, 2), 3);
        assert_eq!(t(0, 1, 2), 1);
        assert_eq!(t(1, 1, 2), 2);
        let cells = [failed_cell("x")];
        assert_eq!(Tally::of(&cells).exit_code(), 2);
        assert!(cells[0].failed());
    }

    #[test]
    fn the_table_names_the_faults_of_every_cell_and_counts_failures() {
        let md = to_markdown(&opts(), &[failed_cell("x")]);
        assert!(
            md.contains("In every cell: jitter 5 ticks, reorder 0.2."),
            "{md}"
        );
        let drained = SweepOptions {
            drain_s: Some(600.0),
            ..opts()
        };
        let md_drained = to_markdown(&drained, &[failed_cell("x")]);
        assert!(
            md_drained.contains("reorder 0.2, a drain of 600 s after the last arrival."),
            "{md_drained}"
        );
        assert!(
            md.contains("| stuck |") && md.contains("pairwise agreement"),
            "{md}"
        );
        // drop, delay, policy, runs, failed, stuck, outcomes
        assert!(
            md.contains("| 0.3 | 5 | least-action | 1 | 1 | 0 | 1 no record |"),
            "{md}"
        );
    }
}
