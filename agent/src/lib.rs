//! The agent process: one vehicle's driver.
//!
//! [`run`] declares, in this order: one beacon subscriber per visible cell
//! (the disc around the vehicle and the neighbourhood of every conflict
//! point on its route, plus a margin of one cell), its odometry subscriber,
//! and then its liveliness token — so that by the time the world sees the
//! token and inserts the vehicle, the agent already hears its neighbours.
//! As it moves, the disc moves with it; a point's neighbourhood is
//! watched from `horizon_m + radius_m` before the point (a radius of
//! hearing before it may decide there) and dropped once its rear has left
//! that point's zone (DESIGN: "each upcoming conflict zone"); what it last
//! heard in a cell it no longer watches is forgotten, not left to age.
//!
//! On each odometry message for tick `k` it:
//! 1. takes the snapshot of beacons stamped `k − 1` (its own included: it
//!    decides from the state it *published*, the same one the others see);
//! 2. decides the order at the next conflict zone on its route that it has
//!    not yet left, and at every zone chained to it — zones it cannot wait
//!    between ([`etiquette_common::run::PARK_ROOM_M`])
//!    ([`etiquette_common::consensus::decide_at`]) — never sending any of it
//!    anywhere, and writes each zone's decision to `agents/<id>.jsonl` when
//!    it changes. Its plan is the next zone's, entering late enough for
//!    every chained zone's order too (a later zone's required entry, less
//!    the distance between the entries at `v_max`); it waits, if it must,
//!    before the chain's first zone;
//! 3. tracks its plan with its fresh odometry, bounded by a car-following
//!    guard on the vehicle ahead on its path (the world's range sensor, which
//!    sees across routes that share the road ahead), by a stop-before-the-zone
//!    fallback when no feasible order exists, and by the shield at *every*
//!    zone still ahead ([`etiquette_common::shield`]); once past a zone and
//!    not delayed by the next one's order, it regains its own pace;
//! 4. publishes its beacon for `k` on its cell's key, *then* its command.
//!
//! Deciding one zone (one chain) at a time does not make the orders of
//! different zones jointly acyclic: three vehicles at three crossings of a
//! junction can each be first at one and second at another, and then each
//! waits for the next. Safety never depends on it (the shield holds every
//! vehicle stoppable at every zone another may occupy), only progress. What
//! breaks such a cycle is that no order is remembered: every tick each zone
//! is solved afresh from the vehicles' states, and committed vehicles (which
//! can no longer stop comfortably) are a fixed prefix, so the first one to
//! reach its line gets through; and, as a last resort, the max-wait rule,
//! which orders overdue vehicles at every zone by the same key (the time
//! they entered the network) and so cannot be cyclic among them. The world
//! reports a standstill of every vehicle for
//! `etiquette_world::DEADLOCK_S` as a `deadlock` event.
//!
//! Why the snapshot of `k − 1` is complete in lockstep: every agent
//! publishes its beacon before its command; the world starts tick `k` (sends
//! odometry `k`) only after it has every command of `k − 1`; with one
//! router, Zenoh's per-link FIFO and a single priority for all messages, a
//! beacon of `k − 1` therefore reaches every subscriber before the odometry
//! of `k` does. This holds only for subscriptions that existed when the
//! beacon was sent, which is why cells are subscribed with a margin and
//! before the token.
//!
//! Modules: the loop itself is [`run`] (in `drive`, with the chain of zones
//! decided together in `chain`, its bus in `bus` and its files in
//! `record`); [`sense`] is what it hears of the beacons, [`announcements`]
//! and [`reserve`] its side of `--policy announce` and `--policy
//! reservation`, [`guard`] the shield and car-following on its command,
//! and [`usage`] its memory and processor time.

use std::path::PathBuf;

use etiquette_common::run::Manifest;
use etiquette_common::VehicleId;

pub mod announcements;
mod bus;
mod chain;
mod drive;
pub mod guard;
mod record;
pub mod reserve;
pub mod sense;
pub mod usage;

pub use drive::run;

/// The agent's configuration.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// The run's inputs.
    pub manifest: Manifest,
    /// Which vehicle this agent drives.
    pub id: VehicleId,
    /// The run directory (the audit goes to `agents/<id>.jsonl`).
    pub run_dir: PathBuf,
    /// Its driver's private slack ξ, which no other agent knows: for every
    /// other vehicle it assumes the population's mean
    /// ([`etiquette_common::scenario::Drivers::mean_xi`]).
    pub xi: f64,
}

/// Why an agent stopped early.
#[derive(Debug)]
pub enum AgentError {
    /// The vehicle is not in the manifest's demand.
    UnknownVehicle(String),
    /// The road could not be built.
    Road(String),
    /// A zenoh operation failed.
    Bus(String),
    /// The audit file could not be written.
    Io(std::io::Error),
}

impl std::fmt::Display for AgentError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownVehicle(id) => write!(f, "vehicle {id} is not in the run's demand"),
            Self::Road(e) => write!(f, "road: {e}"),
            Self::Bus(e) => write!(f, "zenoh: {e}"),
            Self::Io(e) => write!(f, "writing the audit file: {e}"),
        }
    }
}

impl std::error::Error for AgentError {}

impl From<std::io::Error> for AgentError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// A lockstep run of the scenario `text` (named `name`), seed 1, for the
/// unit tests, and its road.
#[cfg(test)]
pub(crate) fn test_run(text: &str, name: &str) -> (Manifest, etiquette_common::run::RunRoad) {
    let scenario =
        etiquette_common::scenario::Scenario::parse_toml(text, name).expect("the scenario parses");
    let road = etiquette_common::run::RunRoad::new(&scenario).expect("its road builds");
    let m = Manifest {
        demand: scenario.draw_demand(1),
        scenario,
        seed: 1,
        policy: etiquette_common::consensus::Policy::LeastAction,
        mode: etiquette_common::run::ClockMode::Lockstep,
        prefix: "agent-test".into(),
        version: "test".into(),
        bus: etiquette_common::run::BusSecurity::Secured,
    };
    (m, road)
}
