//! Why a polyline, network or route was rejected ([`RoadError`]).

use std::fmt;

use super::{NodeId, BOX_HALF_M, TOLERANCE_M};

/// Why a polyline, network or route was rejected.
#[derive(Clone, Debug, PartialEq)]
pub enum RoadError {
    /// A polyline needs at least two points.
    TooFewPoints {
        /// How many points were given.
        count: usize,
    },
    /// A polyline point has a NaN or infinite coordinate.
    NonFinitePoint {
        /// Its index in the polyline.
        index: usize,
    },
    /// A polyline segment is shorter than [`TOLERANCE_M`].
    ZeroLengthSegment {
        /// The segment's index (it joins points `index` and `index + 1`).
        index: usize,
    },
    /// A polyline to concatenate does not start where the previous one ends.
    Disjoint {
        /// The index of the part that does not connect.
        part: usize,
        /// The gap (m).
        gap_m: f64,
    },
    /// A node name is already taken.
    DuplicateNode {
        /// The name.
        name: String,
    },
    /// An edge name is already taken.
    DuplicateEdge {
        /// The name.
        name: String,
    },
    /// An edge refers to a node the network does not have.
    UnknownNode {
        /// The edge's name.
        edge: String,
        /// The missing node.
        node: NodeId,
    },
    /// An edge's polyline does not start (or end) at its `from` (or `to`)
    /// node.
    EndpointMismatch {
        /// The edge's name.
        edge: String,
        /// The node it should touch.
        node: String,
        /// The distance (m) between the polyline's end and the node.
        gap_m: f64,
    },
    /// The network already holds `u32::MAX` nodes or edges.
    Capacity,
    /// A route has no edges.
    EmptyRoute {
        /// The route's name.
        route: String,
    },
    /// A route names an edge the network does not have.
    UnknownEdge {
        /// The route's name.
        route: String,
        /// The missing edge's name.
        edge: String,
    },
    /// A route's edge does not start where the previous edge ends.
    Disconnected {
        /// The route's name.
        route: String,
        /// The edge that does not connect.
        edge: String,
        /// The edge before it.
        previous: String,
    },
    /// The arms of [`cross_intersection`] must be finite and longer than
    /// [`BOX_HALF_M`].
    ///
    /// [`cross_intersection`]: super::cross_intersection
    ArmTooShort {
        /// The requested arm length (m).
        arm_m: f64,
    },
    /// A template parameter or a field of an explicit network is out of
    /// its allowed range.
    Parameter {
        /// The field, relative to the `[network]` table: `arm_m`,
        /// `edges[2].from`.
        field: String,
        /// The value as given.
        value: String,
        /// The allowed range or values, in words.
        allowed: String,
    },
}

impl fmt::Display for RoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooFewPoints { count } => {
                write!(f, "a polyline needs at least 2 points, got {count}")
            }
            Self::NonFinitePoint { index } => {
                write!(f, "polyline point {index} is not finite")
            }
            Self::ZeroLengthSegment { index } => write!(
                f,
                "polyline segment {index} is shorter than {TOLERANCE_M} m"
            ),
            Self::Disjoint { part, gap_m } => write!(
                f,
                "polyline {part} starts {gap_m} m away from the end of the previous one"
            ),
            Self::DuplicateNode { name } => write!(f, "node `{name}` already exists"),
            Self::DuplicateEdge { name } => write!(f, "edge `{name}` already exists"),
            Self::UnknownNode { edge, node } => {
                write!(f, "edge `{edge}` refers to unknown node {}", node.0)
            }
            Self::EndpointMismatch { edge, node, gap_m } => write!(
                f,
                "edge `{edge}`'s polyline misses its node `{node}` by {gap_m} m"
            ),
            Self::Capacity => write!(f, "the network is full (u32::MAX nodes or edges)"),
            Self::EmptyRoute { route } => write!(f, "route `{route}` has no edges"),
            Self::UnknownEdge { route, edge } => {
                write!(f, "route `{route}`: unknown edge `{edge}`")
            }
            Self::Disconnected {
                route,
                edge,
                previous,
            } => write!(
                f,
                "route `{route}`: edge `{edge}` does not start where `{previous}` ends"
            ),
            Self::ArmTooShort { arm_m } => write!(
                f,
                "arm length {arm_m} m must be finite and greater than {BOX_HALF_M} m"
            ),
            Self::Parameter {
                field,
                value,
                allowed,
            } => write!(f, "{field} = {value} is out of range: allowed {allowed}"),
        }
    }
}

impl std::error::Error for RoadError {}
