//! The road network, routes, and the conflicts between routes.
//!
//! Geometry is planar, in metres, with x east and y north; headings are
//! radians from the x axis (`atan2`). A [`RoadNetwork`] is a directed graph
//! whose edges carry [`Polyline`]s; a [`Route`] is a connected sequence of
//! edges with its concatenated path, along which a vehicle's position is a
//! route distance `s` (m). [`find_conflicts`] finds, from the geometry
//! alone, where two routes cross (a point) or merge (a shared sub-path).
//! [`RoadLayout`] gathers what a consumer needs about the routes: each
//! route's conflicts in order along it, the entry lanes (routes that start
//! at the same point queue and follow as one lane until they [`Split`]),
//! and how far about each conflict point the two paths are too close to be
//! side by side ([`RoadLayout::extent`]). [`cross_intersection`] builds the
//! paper's four-arm cross; the other networks are in
//! [`crate::templates`] and [`crate::network`].
//!
//! Lengths and positions are compared with [`TOLERANCE_M`].

mod conflicts;
mod cross;
mod error;
mod layout;
mod network;
mod polyline;

pub use conflicts::{find_conflicts, Conflict, ConflictKind, Split};
pub use cross::cross_intersection;
pub use error::RoadError;
pub use layout::{EntryLane, RoadLayout, RouteConflict, EXTENT_MAX_M};
pub use network::{Edge, EdgeId, Node, NodeId, RoadNetwork, Route};
pub use polyline::{Polyline, Pose};

/// A point in the plane (m).
pub type Point = nalgebra::Point2<f64>;

/// Geometric tolerance (m): points closer than this are the same point, and
/// segments shorter than this are degenerate.
pub const TOLERANCE_M: f64 = 1e-6;

/// Lateral offset (m) of each lane's centre line from the road's centre
/// line in [`cross_intersection`]: half of a 3.5 m lane.
pub const LANE_OFFSET_M: f64 = 1.75;

/// Half the side (m) of the square box where the roads of
/// [`cross_intersection`] overlap: two 3.5 m lanes.
pub const BOX_HALF_M: f64 = 3.5;

#[cfg(test)]
mod tests;
