//! What every process of a run shares: the manifest and the derived road.
//!
//! The launcher writes `manifest.json` into the run directory; the world and
//! every agent read it, so all of them build the same network, the same
//! routes and the same conflict zones from the same scenario.
//!
//!
//! The road every process derives from it is in [`road`] ([`RunRoad`]).

use serde::{Deserialize, Serialize};

use crate::consensus::Policy;
use crate::scenario::{Arrival, Scenario};

mod road;
#[cfg(test)]
mod tests;

pub use road::{
    footprint_bulge_m, RouteZone, RunRoad, Stretch, CLEARANCE_MARGIN_M, PARK_ROOM_M, SAME_POINT_M,
};

/// How the world's clock advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Wait for every active agent's command before each step: bit-exact
    /// reproducible.
    Lockstep,
    /// Tick at wall-clock rate with each vehicle's latest command.
    Realtime,
}

/// Who may speak on a run's bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BusSecurity {
    /// Per-run credentials for every process and an access-control list,
    /// default deny: each vehicle speaks only as itself (the default).
    Secured,
    /// Open: anyone who reaches the router may publish anything (for
    /// external routers and tools that bring their own). Runs recorded
    /// before bus security existed were open, so a manifest without the
    /// field reads as this.
    #[default]
    Insecure,
}

impl BusSecurity {
    /// `secured` or `insecure`, as the manifest and the verdict say it.
    pub fn as_str(self) -> &'static str {
        match self {
            BusSecurity::Secured => "secured",
            BusSecurity::Insecure => "insecure",
        }
    }
}

/// `manifest.json`: the run's inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The validated scenario.
    pub scenario: Scenario,
    /// The seed the demand was drawn from.
    pub seed: u64,
    /// The drawn demand, sorted by time.
    pub demand: Vec<Arrival>,
    /// The agents' ordering policy.
    pub policy: Policy,
    /// The clock mode.
    pub mode: ClockMode,
    /// The run's key prefix.
    pub prefix: String,
    /// Version of the software that ran it.
    pub version: String,
    /// Whether the bus was secured (credentials and an access-control
    /// list) or open. The credentials themselves are never in the manifest.
    #[serde(default)]
    pub bus: BusSecurity,
}

/// How long (s of simulated time) before its arrival an agent must be up —
/// its beacon subscriptions declared — before the world lets the clock pass
/// that point. A beacon can only be heard by subscriptions that existed
/// when it was sent, and an agent's first decision uses beacons up to the
/// largest injected delay old; so in lockstep the agent's first snapshot is
/// complete, and a faulty run replays exactly. At least 2 s.
pub fn agent_ready_lead_s(m: &Manifest) -> f64 {
    let f = &m.scenario.faults;
    let ticks = match m.mode {
        ClockMode::Lockstep => f.delay + f.jitter + 3.0 + 2.0,
        ClockMode::Realtime => 0.0,
    };
    (ticks * m.scenario.params.tick_s).max(2.0)
}

/// How many vehicles of one entry lane's queue outside the network have
/// their agent's process up at once: the queue's head and the two behind
/// it. A vehicle further back is an entry of the demand, not a process,
/// until the queue moves up; so a run holds at most this many processes
/// per entry lane beyond the vehicles in the network, however long the
/// queue grows when demand exceeds what the junction serves (issue 13).
/// Three, so that an agent is up for at least two insertions of its lane
/// before its own (each needs the entrance clear); the world still inserts
/// a vehicle only once its agent has been wanted for the ready lead
/// ([`agent_ready_lead_s`]).
pub const AGENTS_QUEUED_PER_LANE: usize = 3;

/// Whether the agent of an arrival at `arrival_s` is wanted up at time
/// `t_s`, with `ahead` vehicles of its entry lane ahead of it still outside
/// the network: it is among the first [`AGENTS_QUEUED_PER_LANE`] of its
/// lane's queue, and it arrives within `lead_s`. The world waits for the
/// agents it wants (`lead_s` the ready lead); the launcher spawns them a
/// margin earlier (the same rule, a longer lead).
pub fn agent_wanted(arrival_s: f64, ahead: usize, t_s: f64, lead_s: f64) -> bool {
    ahead < AGENTS_QUEUED_PER_LANE && arrival_s <= t_s + lead_s
}
