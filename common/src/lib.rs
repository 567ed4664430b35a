//! Etiquette's pure core: the least-action consensus model.
//!
//! Nothing here reads a clock or draws an unseeded random number, and the
//! only I/O is `scenario::Scenario::load` reading a scenario file;
//! every function is a plain function of its inputs, so the same model runs
//! inside an agent process, the world, the `solve` command and the tests.
//!
//! Modules:
//! - [`id`]: newtype identifiers ([`VehicleId`]).
//! - [`params`]: [`Params`], the model's parameters with their units.
//! - [`road`]: the road network (a directed graph of polyline edges), routes,
//!   the conflicts (crossings and merges) between routes, and their entry
//!   lanes ([`road::RoadLayout`]).
//! - [`templates`]: parametrised road networks (T-junction, four-way,
//!   roundabout, lane drop, on-ramp).
//! - [`network`]: the scenario's `[network]` table: a template or an
//!   explicit network of nodes, edges and routes.
//! - [`run`]: the run manifest and the road every process derives from it.
//! - [`shield`]: the safety shield: when a vehicle may become unable to
//!   stop before a conflict zone.
//! - [`turns`]: turns by the clock, for vehicles that have waited at their
//!   stop line: what resolves a standoff the shield cannot prove.
//! - [`separation`]: vehicle footprints and the ε-separation check.
//! - [`faults`]: the fault model of the beacon channel, seeded per link.
//! - [`channel`]: one receiving end of that model: a message's fate and
//!   its delivery when due.
//! - [`dynamics`]: the double integrator and its exact per-tick step.
//! - [`trajectory`]: piecewise-cubic motion plans.
//! - [`planner`]: the traversal policy: one vehicle's plan for a required
//!   entry time.
//! - [`solver`]: the least-action cost `J(R)` and the exact solvers (dynamic
//!   program and brute force).
//! - [`wire`]: the messages of a run and their codec.
//! - [`keys`]: key expressions under a versioned root, and spatial cells.
//! - [`consensus`]: one agent's decision at a conflict point from a shared
//!   snapshot (coupled group, committed prefix, order).
//! - [`announce`]: the control group's rule, when decisions are said out
//!   loud (`--policy announce`).
//! - [`reservation`]: the control group with an intersection manager per
//!   junction, after AIM (`--policy reservation`).
//! - [`snapshot`]: the `etiquette solve` input format and its validation.
//! - [`scenario`]: the scenario format (network, flows, sensing, params),
//!   its validation, and the seeded demand draw.

pub mod announce;
pub mod channel;
pub mod consensus;
pub mod dynamics;
pub mod faults;
pub mod id;
pub mod keys;
pub mod network;
pub mod params;
pub mod planner;
pub mod reservation;
pub mod road;
pub mod run;
pub mod scenario;
pub mod separation;
pub mod shield;
pub mod snapshot;
pub mod solver;
pub mod templates;
pub mod trajectory;
pub mod turns;
pub mod wire;

pub use id::VehicleId;
pub use params::Params;
