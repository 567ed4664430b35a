//! Etiquette's pure core: the least-action consensus model.
//!
//! Nothing here does I/O, reads a clock or draws an unseeded random number;
//! every function is a plain function of its inputs, so the same model runs
//! inside an agent process, the world, the `solve` command and the tests.
//!
//! Modules:
//! - [`id`]: newtype identifiers ([`VehicleId`]).
//! - [`params`]: [`Params`], the model's parameters with their units.
//! - [`road`]: the road network (a directed graph of polyline edges), routes,
//!   and the conflicts (crossings and merges) between routes.
//! - [`separation`]: vehicle footprints and the ε-separation check.
//! - [`dynamics`]: the double integrator and its exact per-tick step.
//! - [`trajectory`]: piecewise-cubic motion plans.
//! - [`planner`]: the traversal policy: one vehicle's plan for a required
//!   entry time.
//! - [`solver`]: the least-action cost `J(R)` and the exact solvers (dynamic
//!   program and brute force).
//! - [`snapshot`]: the `etiquette solve` input format and its validation.

pub mod dynamics;
pub mod id;
pub mod params;
pub mod planner;
pub mod road;
pub mod separation;
pub mod snapshot;
pub mod solver;
pub mod trajectory;

pub use id::VehicleId;
pub use params::Params;
