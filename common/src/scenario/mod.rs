//! Scenarios: the network, the demand and the parameters of a run.
//!
//! A scenario is a TOML file (the shipped ones live in `scenarios/`):
//!
//! ```toml
//! name = "cross-paper"   # [a-z0-9-], 1 to 64 characters; names the run directory
//! duration_s = 300.0     # simulated seconds of arrivals; (0, 86400]
//! seed = 1               # default seed (u64); `--seed` overrides it
//! drain_s = 120.0        # optional, default 120: simulated time after
//!                        # `duration_s` for the last vehicles to clear; [0, 3600]
//!
//! [network]              # a template and its parameters (see `templates`:
//! template = "cross"     # cross, t-junction, four-way, roundabout,
//! arm_m = 20.0           # lane-drop, on-ramp) or "explicit" nodes, edges
//!                        # and routes (see `network`)
//!
//! [[flows]]              # one or more, each on a different route
//! route = "southbound"   # a route of the network, by name
//! rate_veh_h = 450.0     # Poisson arrival rate (veh/h); [0, 20000]
//! speed_mean_mps = 3.0   # initial speed ~ N(mean, sd) truncated to [min, max]
//! speed_sd_mps = 1.0     # (m/s); >= 0
//! speed_min_mps = 0.0    # (m/s); [0, params.v_max_mps]
//! speed_max_mps = 4.0    # (m/s); [speed_min_mps, params.v_max_mps]
//!
//! [sensing]              # optional; the defaults are shown
//! cell_m = 20.0          # spatial cell size (m); [5, 1000]
//! radius_m = 40.0        # sensing-disc radius around the vehicle (m); [0, 5000]
//! horizon_m = 60.0       # radius around each conflict point an agent watches (m); [0, 5000]
//!
//! [params]               # optional overrides of `Params` fields, by name
//! headway_s = 1.5
//!
//! [drivers]              # optional; see `Drivers` (the paper by default)
//! xi_sd = 0.5            # private ξ ~ N(params.xi, xi_sd); [0, 100]
//! impatience_per_s = 0.0 # slack grows with time in the network; [0, 10]
//! # or, instead of xi_sd, named classes whose shares sum to 1:
//! # [[drivers.classes]]
//! # name = "aggressive"
//! # share = 0.2
//! # xi = 1.0
//! ```
//!
//! `speed_mean_mps` must lie in `[speed_min_mps, speed_max_mps]`. Every table
//! rejects unknown fields, every number must be finite, and every error names
//! the file, the field (`flows[1].rate_veh_h`) and the allowed range.
//!
//! [`Scenario::parse_toml`] is the two-stage configuration of the style
//! guide: the raw text is deserialized and then validated once, so a
//! [`Scenario`] in hand is known to be good. It also serializes (to the run
//! manifest, or to a child process as JSON); whoever deserializes one from
//! anywhere but [`Scenario::parse_toml`] should call [`Scenario::validate`].
//!
//! [`Scenario::load`] is the one function here that touches the file
//! system, a thin convenience over [`Scenario::parse_toml`] that every
//! binary would otherwise repeat; the rest of the module is pure.
//!
//! The demand ([`Scenario::draw_demand`]) is a pure function of the
//! scenario and a seed. [`Scenario::road_layout`] builds the network and
//! relates its routes (conflicts, entry lanes, splits), from the geometry
//! alone.

use serde::{Deserialize, Serialize};

pub use crate::network::{NetworkSpec, ARM_MAX_M};
use crate::{Params, VehicleId};

mod demand;
mod drivers;
mod error;
mod validate;

pub use demand::flow_seed;
pub use drivers::{Driver, DriverClass, Drivers, DriversError};
pub use error::ScenarioError;

/// Longest allowed scenario name (characters).
pub const NAME_MAX_LEN: usize = 64;
/// Longest allowed arrival window `duration_s` (s): one simulated day.
pub const DURATION_MAX_S: f64 = 86_400.0;
/// Longest allowed `drain_s` (s): one simulated hour.
pub const DRAIN_MAX_S: f64 = 3_600.0;
/// Default `drain_s` (s): two minutes is ample for the last vehicle of an
/// uncongested run to cross 40 m of road at walking pace.
pub const DRAIN_DEFAULT_S: f64 = 120.0;
/// Highest allowed flow rate (veh/h): far beyond any lane's capacity, so the
/// bound only catches typing errors.
pub const RATE_MAX_VEH_H: f64 = 20_000.0;
/// Rejections of the truncated normal before the speed draw falls back to
/// clamping the last sample into `[speed_min_mps, speed_max_mps]`.
pub const SPEED_MAX_REJECTIONS: usize = 1_000;

/// A parsed and validated scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name: `[a-z0-9-]`, 1 to 64 characters. Runs are recorded under
    /// `runs/<name>-<seed>/`.
    pub name: String,
    /// Length of the arrival window (s of simulated time); in `(0, 86400]`.
    pub duration_s: f64,
    /// Default seed of the demand draw; a `--seed` option overrides it.
    pub seed: u64,
    /// Simulated time (s) after `duration_s` that the run goes on for the
    /// last vehicles to clear; in `[0, 3600]`, default 120.
    #[serde(default = "default_drain_s")]
    pub drain_s: f64,
    /// The road network.
    pub network: NetworkSpec,
    /// The arrival flows, at most one per route.
    pub flows: Vec<FlowSpec>,
    /// What an agent sees and watches.
    #[serde(default)]
    pub sensing: Sensing,
    /// The model's parameters: defaults overridden by name.
    #[serde(default)]
    pub params: Params,
    /// Faults injected into the run (none by default).
    #[serde(default)]
    pub faults: crate::faults::Faults,
    /// Who drives: private slack ξ and impatience (all alike and patient,
    /// the paper, by default).
    #[serde(default, skip_serializing_if = "Drivers::is_paper")]
    pub drivers: Drivers,
}

fn default_drain_s() -> f64 {
    DRAIN_DEFAULT_S
}

impl Scenario {
    /// Simulated time (s) at which the run ends: `duration_s + drain_s`.
    pub fn end_s(&self) -> f64 {
        self.duration_s + self.drain_s
    }
}

/// One Poisson stream of vehicles entering at the start of a route.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowSpec {
    /// The route's name; one of the network's routes.
    pub route: String,
    /// Mean arrival rate (veh/h); in `[0, 20000]`. Inter-arrival times are
    /// exponential with rate `rate_veh_h / 3600` per second.
    pub rate_veh_h: f64,
    /// Mean of the initial speed's normal distribution before truncation
    /// (m/s); in `[speed_min_mps, speed_max_mps]`.
    pub speed_mean_mps: f64,
    /// Standard deviation of the initial speed before truncation (m/s);
    /// `>= 0`. Zero gives every vehicle exactly the mean.
    pub speed_sd_mps: f64,
    /// Lowest initial speed (m/s); in `[0, params.v_max_mps]`.
    pub speed_min_mps: f64,
    /// Highest initial speed (m/s); in `[speed_min_mps, params.v_max_mps]`.
    pub speed_max_mps: f64,
}

/// What an agent sees of the others and how far it looks ahead.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sensing {
    /// Side of the square spatial cells beacons are published to (m); in
    /// `[5, 1000]`. 20 m: an arm of the paper's cross is one cell, so an
    /// agent holds a handful of subscriptions.
    pub cell_m: f64,
    /// Radius of the disc about the vehicle whose cells an agent subscribes
    /// to (m); in `[0, 5000]`. 40 m: twice the arm, so a vehicle sees the
    /// whole paper intersection from its entrance.
    pub radius_m: f64,
    /// Radius about each upcoming conflict point whose cells an agent also
    /// subscribes to (m); in `[0, 5000]`. 60 m: what a vehicle at the
    /// speed limit covers in the ~7.5 s before it would need to commit.
    pub horizon_m: f64,
}

impl Default for Sensing {
    fn default() -> Self {
        Self {
            cell_m: 20.0,
            radius_m: 40.0,
            horizon_m: 60.0,
        }
    }
}

/// One vehicle of the demand: when and how it enters its route.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Arrival {
    /// Its id, `v0001`, `v0002`, … in order of arrival.
    pub id: VehicleId,
    /// The route's name.
    pub route: String,
    /// The route's index in the network's route list.
    pub route_index: usize,
    /// Arrival time at the route's start (s of simulated time), in
    /// `[0, duration_s)`.
    pub time_s: f64,
    /// Initial speed (m/s), in `[speed_min_mps, speed_max_mps]`.
    pub speed_mps: f64,
}

#[cfg(test)]
// A failed unwrap is a failed test; the workspace lint is for library code.
#[allow(clippy::unwrap_used)]
mod tests;
