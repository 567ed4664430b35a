//! The options of a run, and how it ended.

use std::path::PathBuf;
use std::time::Duration;

use etiquette_common::consensus::Policy;
use etiquette_common::faults::{Burst, Crash, Faults, Partition};
use etiquette_common::run::ClockMode;
use etiquette_common::scenario::Drivers;

use super::Shard;
use crate::outcome::Outcome;
use crate::security::Credential;
use crate::summary::Summary;

/// Options of `etiquette run`, validated.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Overrides the scenario's seed.
    pub seed: Option<u64>,
    /// Clock mode.
    pub mode: ClockMode,
    /// Ordering policy.
    pub policy: Policy,
    /// Router listen endpoint (default: a free loopback port).
    pub listen: Option<String>,
    /// External routers; no embedded router when given.
    pub connect: Vec<String>,
    /// Run directory (default `runs/<scenario>-<seed>[-fcfs]`).
    pub out: Option<PathBuf>,
    /// Faults that override or add to the scenario's `[faults]`.
    pub faults: FaultOverrides,
    /// Wall-clock timeout for an agent's command or start.
    pub agent_timeout: Duration,
    /// Show the run's progress on stderr (off inside a sweep).
    pub progress: bool,
    /// Drivers that override the scenario's `[drivers]`.
    pub drivers: DriverOverrides,
    /// Overrides the scenario's `drain_s`.
    pub drain_s: Option<f64>,
    /// Who may speak on the bus.
    pub security: Security,
    /// This launcher's part of a run over several hosts (needs `run_id`
    /// and `connect`).
    pub shard: Option<Shard>,
    /// The run's key prefix, the same on every shard (default: drawn from
    /// the scenario, the seed, the process and the clock).
    pub run_id: Option<String>,
}

/// How `run` ended: the whole run judged, or one shard's part sent.
#[derive(Debug)]
pub enum Finished {
    /// A run on one host, or shard 0 of several: the record merged and
    /// judged.
    Run(Box<RunOutcome>),
    /// Shard `I > 0`: its agents ran and its record went to shard 0.
    Part(PartOutcome),
}

impl Finished {
    /// The judged run; an error for a shard's part (only `--shard I/N` with
    /// `I > 0` ends so).
    pub fn judged(self) -> Result<RunOutcome, RunError> {
        match self {
            Finished::Run(o) => Ok(*o),
            Finished::Part(p) => Err(format!(
                "shard {}/{} is judged by shard 0",
                p.shard.index, p.shard.count
            )),
        }
    }
}

/// One shard's part of a run over several hosts.
#[derive(Debug)]
pub struct PartOutcome {
    /// Which.
    pub shard: Shard,
    /// Its run directory (its agents' record is there too).
    pub run_dir: PathBuf,
    /// Agents it ran.
    pub agents: usize,
    /// Record files it sent to shard 0.
    pub files: usize,
    /// Process failures (as in [`RunOutcome::failures`]).
    pub failures: Vec<String>,
}

/// Who may speak on a run's bus (`--insecure`, `--observer`).
#[derive(Debug, Clone)]
pub enum Security {
    /// Per-run credentials and an access-control list on the embedded
    /// router (the default); an outside tool attaches as the observer,
    /// given or generated.
    Secured {
        /// The observer's credential (`--observer USER:PASSWORD`).
        observer: Option<Credential>,
    },
    /// The credentials and access list drawn for a run over several hosts
    /// (`etiquette credentials`), in this directory; every host's router
    /// was opened with them (`etiquette router --credentials`), and this
    /// launcher is a client of its host's (`--connect`).
    Given(PathBuf),
    /// Open, as with external routers.
    Insecure,
}

/// `[drivers]` fields given on the command line: each one set replaces the
/// scenario's value.
#[derive(Debug, Clone, Copy, Default)]
pub struct DriverOverrides {
    /// `drivers.xi_sd`.
    pub xi_sd: Option<f64>,
    /// `drivers.impatience_per_s`.
    pub impatience_per_s: Option<f64>,
}

impl DriverOverrides {
    /// The scenario's drivers with these overrides.
    pub fn apply(&self, d: &Drivers) -> Drivers {
        Drivers {
            xi_sd: self.xi_sd.unwrap_or(d.xi_sd),
            impatience_per_s: self.impatience_per_s.unwrap_or(d.impatience_per_s),
            classes: d.classes.clone(),
        }
    }
}

/// Faults given on the command line: each one set replaces the scenario's
/// value; partitions and crashes are added to the scenario's.
#[derive(Debug, Clone, Default)]
pub struct FaultOverrides {
    /// `faults.drop`.
    pub drop: Option<f64>,
    /// `faults.delay`.
    pub delay: Option<f64>,
    /// `faults.jitter`.
    pub jitter: Option<f64>,
    /// `faults.duplicate`.
    pub duplicate: Option<f64>,
    /// `faults.reorder`.
    pub reorder: Option<f64>,
    /// `faults.burst`.
    pub burst: Option<Burst>,
    /// Added to `faults.partition`.
    pub partition: Vec<Partition>,
    /// Added to `faults.crash`.
    pub crash: Vec<Crash>,
}

impl FaultOverrides {
    /// The scenario's faults with these applied.
    pub fn apply(&self, base: &Faults) -> Faults {
        let mut f = base.clone();
        f.drop = self.drop.unwrap_or(f.drop);
        f.delay = self.delay.unwrap_or(f.delay);
        f.jitter = self.jitter.unwrap_or(f.jitter);
        f.duplicate = self.duplicate.unwrap_or(f.duplicate);
        f.reorder = self.reorder.unwrap_or(f.reorder);
        f.burst = self.burst.or(f.burst);
        f.partition.extend(self.partition.iter().cloned());
        f.crash.extend(self.crash.iter().cloned());
        f
    }
}

/// How a run ended.
#[derive(Debug)]
pub struct RunOutcome {
    /// The merged summary; its `outcome` is the verdict.
    pub summary: Summary,
    /// Where the record is.
    pub run_dir: PathBuf,
    /// Process failures that did not stop the record (an agent that died
    /// on its own, one that did not exit when released): the run's record
    /// and verdict stand, and the command exits 2 after printing them.
    pub failures: Vec<String>,
}

impl RunOutcome {
    /// The outcome.
    pub fn outcome(&self) -> Outcome {
        self.summary.outcome
    }
}

/// A failure: bad input or a process failure (exit 2).
pub type RunError = String;
