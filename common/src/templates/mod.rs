//! Road templates: parametrised networks, selected by `network.template`.
//!
//! Every template has right-hand traffic, x east and y north, and lanes
//! [`LANE_WIDTH_M`] wide; on a two-way road the two lanes' centre lines run
//! [`LANE_OFFSET_M`] either side of the road's axis. Curves (turns,
//! roundabout rings, lane changes, ramp bends) are circular arcs, sampled
//! finely enough that no chord strays more than [`ARC_SAGITTA_M`] from its
//! arc. The conflicts between the routes are then found from those
//! polylines ([`crate::road::find_conflicts`]), never typed in.
//!
//! | template | parameters | routes, in index order |
//! | --- | --- | --- |
//! | `t-junction` | [`TJunction`] | `east-through`, `east-left`, `west-through`, `west-right`, `stem-left`, `stem-right` |
//! | `four-way` | [`FourWay`] | `<arm>-left`, `<arm>-through`, `<arm>-right` for the arms `north`, `east`, `south`, `west` |
//! | `grid` | [`Grid`] | `<side><i>-left`, `<side><i>-through`, `<side><i>-right` for the sides `north`, `east`, `south`, `west` and each street `i` entering there |
//! | `roundabout` | [`Roundabout`] | `arm<i>-to-arm<j>`: for each arm `i`, every other arm `j` in the order of the exits |
//! | `lane-drop` | [`LaneDrop`] | `lane-1` … `lane-<lanes>` |
//! | `on-ramp` | [`OnRamp`] | `main-1` … `main-<main_lanes>`, then `ramp-1` … `ramp-<ramp_lanes>` |
//!
//! A route at a junction is named after the arm it comes *from* and its
//! movement (`south-left` comes from the south arm and turns left). Lanes
//! are numbered from the left (the median) of their direction of travel.
//!
//! Every parameter has a default, so `template = "four-way"` alone is a
//! network. [`NetworkSpec`](crate::network::NetworkSpec) validates the
//! parameters (each error names the field and its allowed range) before it
//! builds anything.

use std::f64::consts::PI;

use nalgebra::Vector2;

use crate::road::LANE_OFFSET_M;

mod builder;
mod geometry;
mod grid;
mod junction;
mod lane_drop;
mod on_ramp;
mod roundabout;
mod taper;
mod validate;

pub use grid::Grid;
pub use junction::{FourWay, TJunction};
pub use lane_drop::LaneDrop;
pub use on_ramp::OnRamp;
pub use roundabout::{ArmCurves, Roundabout};

/// Width of every lane (m): 3.5 m, a common urban and highway lane.
pub const LANE_WIDTH_M: f64 = 2.0 * LANE_OFFSET_M;

/// Largest distance (m) between a sampled curve's chord and its arc: 2 mm,
/// far below anything the model resolves (its distance quantum is 0.1 m).
pub const ARC_SAGITTA_M: f64 = 0.002;

/// Largest angle (rad) one chord of a sampled arc spans: 2°, so that tight
/// turns are still drawn as curves.
pub const ARC_MAX_STEP_RAD: f64 = PI / 90.0;

/// Shortest approach (m) from an arm's entrance to its stop line (or to
/// where a roundabout's entry curve begins): 10 m, two car lengths, so a
/// vehicle enters the network before the junction.
pub const MIN_APPROACH_M: f64 = 10.0;

/// Shortest stretch (m) of a roundabout's ring between one arm's entry and
/// the next arm's exit: 5 m, a car length.
pub const MIN_RING_GAP_M: f64 = 5.0;

/// Shortest stretch (m) a lane runs between receiving a lane change and
/// making its own ([`LaneDrop::spacing_m`] − [`LaneDrop::taper_m`]): 10 m.
pub const MIN_WEAVE_M: f64 = 10.0;

/// The longest road or arm any template accepts (m).
pub const LENGTH_MAX_M: f64 = 5_000.0;

type Vector = Vector2<f64>;

#[cfg(test)]
// A failed unwrap is a failed test; the workspace lint is for library code.
#[allow(clippy::unwrap_used)]
mod tests;
