//! The world process: the plant and the referee.
//!
//! [`run`] owns the clock. Each step, in order:
//! 1. insert the vehicles whose arrival time has come, one per entry lane
//!    at a time (routes that start at the same point share one queue), once
//!    the entrance is clear and their agent's liveliness token is up (a
//!    blocked entrance queues them outside the arm; a vehicle whose agent's
//!    token came up and vanished while it queued enters lost);
//! 2. publish every vehicle's odometry to its agent — with what its range
//!    sensor sees ahead on its path, across routes that share it ([`ahead`])
//!    — then the tick;
//! 3. lockstep: wait for every active agent's command for this tick (an
//!    agent whose token vanishes is *lost*: the world brakes its vehicle,
//!    which stays an obstacle; one that stays silent past the timeout is
//!    *unresponsive* for the tick and brakes); realtime: wait for the next
//!    wall-clock tick and use the latest commands;
//! 4. integrate every vehicle exactly ([`etiquette_common::dynamics::step`]);
//! 5. watch for a standstill (vehicles in the network, none moving, for
//!    [`DEADLOCK_S`]: a `deadlock` event, which says whether it is made only
//!    of lost vehicles and those stopped behind them), record zone entries
//!    and exits (each zone with the route's own entry and exit),
//!    completions, the time without any (while driven vehicles are in the
//!    network: [`WorldReport::longest_no_progress_s`]), and the
//!    ε-separation check over every pair (a spatial grid, not O(N²));
//! 6. write one trajectory row per vehicle.
//!
//! It writes `trajectories.csv`, `events.jsonl` and `world.json` into the
//! run directory.
//!
//! [`ahead`]: sensor::ahead

use std::path::PathBuf;
use std::time::Duration;

use etiquette_common::consensus::Member;
use etiquette_common::dynamics::VehicleState;
use etiquette_common::run::Manifest;
use etiquette_common::VehicleId;

mod inbound;
mod lost;
pub mod manager;
mod record;
mod report;
mod sensor;
mod tick;

pub use manager::{run_manager, ManagerConfig};
pub use report::WorldReport;
pub use tick::run;

/// The world's configuration.
#[derive(Debug, Clone)]
pub struct WorldConfig {
    /// The run's inputs.
    pub manifest: Manifest,
    /// Where to write the record.
    pub run_dir: PathBuf,
    /// How long (wall clock) to wait for an agent's command, or for its
    /// liveliness token when its vehicle is due.
    pub agent_timeout: Duration,
}

/// How long (s of simulated time) vehicles must all stand still, with at
/// least one of them driven by its agent, before the world calls it a
/// deadlock. 20 s: far longer than any wait the rules ask of a vehicle
/// whose way is clear, and shorter than the max-wait rule's 120 s
/// (`Params::max_wait_s`), which would resolve some such standstills (see
/// the agent's documentation).
pub const DEADLOCK_S: f64 = 20.0;

/// Below this speed (m/s) a vehicle stands still.
const STILL_MPS: f64 = 0.01;

/// Why the world stopped early.
#[derive(Debug)]
pub enum WorldError {
    /// A zenoh operation failed.
    Bus(String),
    /// The record could not be written.
    Io(std::io::Error),
    /// The road could not be built.
    Road(String),
    /// Shut down from outside.
    Interrupted,
}

impl std::fmt::Display for WorldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Bus(e) => write!(f, "zenoh: {e}"),
            Self::Io(e) => write!(f, "writing the run record: {e}"),
            Self::Road(e) => write!(f, "road: {e}"),
            Self::Interrupted => write!(f, "interrupted"),
        }
    }
}

impl std::error::Error for WorldError {}

impl From<std::io::Error> for WorldError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

fn bus<E: std::fmt::Display>(e: E) -> WorldError {
    WorldError::Bus(e.to_string())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Status {
    Active,
    Lost,
    Done,
}

#[derive(Debug)]
struct Vehicle {
    id: VehicleId,
    route: usize,
    state: VehicleState,
    status: Status,
    /// Command for the current tick (lockstep) or the latest (realtime).
    cmd: Option<(u64, f64)>,
    /// Per conflict zone on the route, in order of entry: (zone index, the
    /// route's member of it, entered, exited).
    zones: Vec<(usize, Member, bool, bool)>,
    done_sent: bool,
    /// When it entered the network (s), as its beacons say.
    arrival_s: f64,
}

/// Rounds for the record, so that files are byte-stable and readable.
fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}
