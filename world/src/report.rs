//! What the world reports: the run's findings (`world.json`) and where
//! its tick's wall time went.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::Serialize;

use crate::round6;

/// What the world found, also written to `world.json`.
#[derive(Debug, Clone, Serialize, Default)]
pub struct WorldReport {
    /// Ticks simulated.
    pub ticks: u64,
    /// Simulated seconds.
    pub sim_s: f64,
    /// Vehicles inserted into the network.
    pub inserted: usize,
    /// Vehicles that left the network.
    pub completed: usize,
    /// Vehicles whose agent was lost.
    pub lost: Vec<String>,
    /// Of the `lost`, those whose agent never declared its liveliness
    /// token within the agent timeout (they entered lost).
    pub never_up: Vec<String>,
    /// Ticks on which some agent was unresponsive.
    pub unresponsive: u64,
    /// Separation violations (pair-ticks below ε).
    pub violations: u64,
    /// Minimum footprint distance seen between any two vehicles (m).
    pub min_separation_m: Option<f64>,
    /// Messages on the command key that did not decode, by cause.
    pub rejected_messages: BTreeMap<String, u64>,
    /// Deadlocks: episodes in which vehicles were in the network and none
    /// of them moved for [`crate::DEADLOCK_S`] (each recorded as a `deadlock`
    /// event).
    pub deadlocks: u64,
    /// Longest time (s) during which vehicles were in the network and none
    /// moved.
    pub longest_standstill_s: f64,
    /// Of the `deadlocks`, those made only of lost vehicles and vehicles
    /// stopped behind one (each vehicle driven by its agent has, ahead on
    /// its path, a chain of vehicles ending at a lost one at rest): the
    /// loss, not the traffic, stopped them.
    pub deadlocks_behind_lost: u64,
    /// Longest time (s) during which vehicles driven by their agents — not
    /// lost, not stopped behind a lost one — were in the network and none
    /// left it. Unlike a standstill it also sees traffic that creeps but
    /// never gets out.
    pub longest_no_progress_s: f64,
    /// When the last vehicle left the network (s); `null` if none did.
    pub last_done_s: Option<f64>,
    /// Vehicles whose arrival time had come but that were still queued
    /// outside the network (their entrance never cleared) when the run
    /// ended.
    pub queued_outside_at_end: usize,
    /// Most vehicles queued outside the network at once (arrival time
    /// come, not yet inserted).
    pub peak_queued_outside: usize,
    /// Vehicles still in the network when the run ended (driven or lost).
    pub in_network_at_end: usize,
    /// Most vehicles in the network at once (inserted, not yet out).
    pub peak_in_network: usize,
    /// Where the world's wall time per tick went (ms per tick, the mean
    /// over the run), phase by phase: `ready` (waiting for agents due soon
    /// to come up), `prepare` (inbound messages, insertions, range
    /// sensors), `publish` (odometry, lost vehicles' beacons, the clock),
    /// `commands` (waiting for every command: the agents' decisions and
    /// the hops there and back; in realtime, the wait for the wall-clock
    /// tick), `integrate`, `check` (standstill, zone events, completions,
    /// separation) and `record` (trajectory rows); `total` is their sum.
    pub tick_ms: BTreeMap<String, f64>,
    /// Under `--policy reservation`: the junctions whose manager was lost
    /// during the run (its token vanished, or it never came up).
    pub managers_lost: Vec<usize>,
}

/// Wall time spent per phase of the world's tick (see
/// [`WorldReport::tick_ms`]), summed over the run.
#[derive(Debug, Default)]
pub(crate) struct PhaseClock {
    /// Per phase, its name and total time.
    totals: Vec<(&'static str, Duration)>,
    /// When the phase now running began.
    since: Option<std::time::Instant>,
}

impl PhaseClock {
    /// Ends the phase now running, charging it to `phase`, and starts the
    /// next.
    pub(crate) fn lap(&mut self, phase: &'static str) {
        let now = std::time::Instant::now();
        let took = self.since.map_or(Duration::ZERO, |s| now - s);
        self.since = Some(now);
        match self.totals.iter_mut().find(|(p, _)| *p == phase) {
            Some((_, d)) => *d += took,
            None => self.totals.push((phase, took)),
        }
    }

    /// Milliseconds per tick, per phase and in total, over `ticks` ticks.
    pub(crate) fn per_tick_ms(&self, ticks: u64) -> BTreeMap<String, f64> {
        let per = |d: Duration| round6(d.as_secs_f64() * 1e3 / ticks.max(1) as f64);
        let mut out: BTreeMap<String, f64> = self
            .totals
            .iter()
            .map(|(p, d)| (p.to_string(), per(*d)))
            .collect();
        out.insert(
            "total".into(),
            per(self.totals.iter().map(|(_, d)| *d).sum()),
        );
        out
    }
}
