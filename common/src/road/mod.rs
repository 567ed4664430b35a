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

use std::collections::HashMap;
use std::fmt;

use nalgebra::Vector2;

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

/// A position and a direction of travel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Heading (rad, `atan2(dy, dx)`, in `(-π, π]`).
    pub heading: f64,
}

/// A piecewise-linear path with its cumulative arc length.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    points: Vec<Point>,
    /// `cumulative[i]` is the arc length (m) from the first point to point `i`.
    cumulative: Vec<f64>,
}

/// One segment of a polyline, with its place along it.
#[derive(Clone, Copy, Debug)]
struct Segment {
    start: Point,
    /// Unit tangent.
    dir: Vector2<f64>,
    /// Arc length (m) at `start`.
    s0: f64,
    /// Length (m).
    len: f64,
}

impl Polyline {
    /// A polyline through `points`: at least two, all finite, and no
    /// segment shorter than [`TOLERANCE_M`].
    pub fn new(points: Vec<Point>) -> Result<Self, RoadError> {
        if points.len() < 2 {
            return Err(RoadError::TooFewPoints {
                count: points.len(),
            });
        }
        if let Some(index) = points
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(RoadError::NonFinitePoint { index });
        }
        let mut cumulative = Vec::with_capacity(points.len());
        let mut s = 0.0;
        cumulative.push(s);
        for (index, w) in points.windows(2).enumerate() {
            let len = (w[1] - w[0]).norm();
            if len < TOLERANCE_M {
                return Err(RoadError::ZeroLengthSegment { index });
            }
            s += len;
            cumulative.push(s);
        }
        Ok(Self { points, cumulative })
    }

    /// Joins polylines end to start. Each part must start within
    /// [`TOLERANCE_M`] of where the previous one ends; the duplicate joint
    /// point is dropped (the previous part's end is kept).
    pub fn concat<'a>(parts: impl IntoIterator<Item = &'a Polyline>) -> Result<Self, RoadError> {
        let mut points: Vec<Point> = Vec::new();
        for (part, line) in parts.into_iter().enumerate() {
            match points.last() {
                None => points.extend_from_slice(&line.points),
                Some(end) => {
                    let gap_m = (line.start() - end).norm();
                    if gap_m > TOLERANCE_M {
                        return Err(RoadError::Disjoint { part, gap_m });
                    }
                    points.extend_from_slice(&line.points[1..]);
                }
            }
        }
        Self::new(points)
    }

    /// Total arc length (m).
    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// The vertices (m).
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// The first vertex (m).
    pub fn start(&self) -> Point {
        self.points[0]
    }

    /// The last vertex (m).
    pub fn end(&self) -> Point {
        self.points[self.points.len() - 1]
    }

    /// The pose at arc length `s` (m). Before the start (`s < 0`) and past
    /// the end (`s > length`) the path is extended along its first and last
    /// segments' tangents: vehicles appear before a route's start and leave
    /// past its end.
    pub fn pose_at(&self, s: f64) -> Pose {
        // The last vertex at or before `s`, but never the final one, so
        // that `s` past the end falls on the last segment.
        let i = self
            .cumulative
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .min(self.points.len() - 2);
        let seg = self.segment(i);
        Pose {
            position: seg.start + seg.dir * (s - seg.s0),
            heading: seg.dir.y.atan2(seg.dir.x),
        }
    }

    /// Segment `i`; `i` must be below `points.len() - 1`.
    fn segment(&self, i: usize) -> Segment {
        let start = self.points[i];
        let len = self.cumulative[i + 1] - self.cumulative[i];
        Segment {
            start,
            dir: (self.points[i + 1] - start) / len,
            s0: self.cumulative[i],
            len,
        }
    }

    fn segments(&self) -> impl Iterator<Item = Segment> + '_ {
        (0..self.points.len() - 1).map(|i| self.segment(i))
    }

    /// Distance (m) from `p` to the part of the path between arc lengths
    /// `window[0]` and `window[1]` (m), clamped to the path.
    pub fn distance_within(&self, p: Point, window: [f64; 2]) -> f64 {
        let [lo, hi] = [window[0].max(0.0), window[1].min(self.length())];
        self.segments()
            .filter(|seg| seg.s0 + seg.len >= lo && seg.s0 <= hi)
            .map(|seg| {
                let t = (p - seg.start).dot(&seg.dir);
                let t = t.clamp((lo - seg.s0).max(0.0), (hi - seg.s0).min(seg.len));
                (seg.start + seg.dir * t - p).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

impl Segment {
    /// The segment's axis-aligned bounding box: lowest and highest corner.
    fn bounds(&self) -> [Point; 2] {
        let end = self.start + self.dir * self.len;
        [
            Point::new(self.start.x.min(end.x), self.start.y.min(end.y)),
            Point::new(self.start.x.max(end.x), self.start.y.max(end.y)),
        ]
    }
}

/// Identifies a node of a [`RoadNetwork`] (its index).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(pub u32);

/// Identifies an edge of a [`RoadNetwork`] (its index).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct EdgeId(pub u32);

/// A named point of the network.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// Unique name.
    pub name: String,
    /// Position (m).
    pub position: Point,
}

/// A named, directed lane from one node to another.
#[derive(Clone, Debug, PartialEq)]
pub struct Edge {
    /// Unique name.
    pub name: String,
    /// Where it starts.
    pub from: NodeId,
    /// Where it ends.
    pub to: NodeId,
    /// Its centre line (m), from `from`'s position exactly to `to`'s.
    pub path: Polyline,
}

/// A directed graph of lanes.
#[derive(Clone, Debug, Default)]
pub struct RoadNetwork {
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    node_names: HashMap<String, NodeId>,
    edge_names: HashMap<String, EdgeId>,
}

/// A vehicle's way through the network: connected edges and their joined
/// path, along which route distance `s` (m) is measured from the first
/// edge's start.
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    /// Name, as scenarios and beacons refer to it.
    pub name: String,
    /// The edges in travel order.
    pub edges: Vec<EdgeId>,
    /// The edges' polylines joined (m).
    pub path: Polyline,
}

impl RoadNetwork {
    /// An empty network.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a node at `position` (m); its name must be unused.
    pub fn add_node(
        &mut self,
        name: impl Into<String>,
        position: Point,
    ) -> Result<NodeId, RoadError> {
        let name = name.into();
        if self.node_names.contains_key(&name) {
            return Err(RoadError::DuplicateNode { name });
        }
        let id = NodeId(u32::try_from(self.nodes.len()).map_err(|_| RoadError::Capacity)?);
        self.node_names.insert(name.clone(), id);
        self.nodes.push(Node { name, position });
        Ok(id)
    }

    /// Adds an edge from `from` to `to` along `path`, which must start and
    /// end within [`TOLERANCE_M`] of the two nodes; its ends are then moved
    /// onto the nodes exactly, so that routes join without gaps. The name
    /// must be unused.
    pub fn add_edge(
        &mut self,
        name: impl Into<String>,
        from: NodeId,
        to: NodeId,
        path: Polyline,
    ) -> Result<EdgeId, RoadError> {
        let name = name.into();
        if self.edge_names.contains_key(&name) {
            return Err(RoadError::DuplicateEdge { name });
        }
        let mut points = path.points;
        let last = points.len() - 1;
        for (id, index) in [(from, 0), (to, last)] {
            let Some(node) = self.node(id) else {
                return Err(RoadError::UnknownNode {
                    edge: name,
                    node: id,
                });
            };
            let gap_m = (points[index] - node.position).norm();
            if !gap_m.is_finite() || gap_m > TOLERANCE_M {
                return Err(RoadError::EndpointMismatch {
                    edge: name,
                    node: node.name.clone(),
                    gap_m,
                });
            }
            points[index] = node.position;
        }
        let path = Polyline::new(points)?;
        let id = EdgeId(u32::try_from(self.edges.len()).map_err(|_| RoadError::Capacity)?);
        self.edge_names.insert(name.clone(), id);
        self.edges.push(Edge {
            name,
            from,
            to,
            path,
        });
        Ok(id)
    }

    /// The node called `name`.
    pub fn node_id(&self, name: &str) -> Option<NodeId> {
        self.node_names.get(name).copied()
    }

    /// The edge called `name`.
    pub fn edge_id(&self, name: &str) -> Option<EdgeId> {
        self.edge_names.get(name).copied()
    }

    /// The node `id`.
    pub fn node(&self, id: NodeId) -> Option<&Node> {
        self.nodes.get(usize::try_from(id.0).ok()?)
    }

    /// The edge `id`.
    pub fn edge(&self, id: EdgeId) -> Option<&Edge> {
        self.edges.get(usize::try_from(id.0).ok()?)
    }

    /// All nodes, indexed by [`NodeId`].
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// All edges, indexed by [`EdgeId`].
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// The route `name` through the edges named `edge_names`, in order:
    /// every edge must exist and start at the node where the previous one
    /// ends.
    pub fn route(&self, name: &str, edge_names: &[&str]) -> Result<Route, RoadError> {
        let mut edges: Vec<(EdgeId, &Edge)> = Vec::with_capacity(edge_names.len());
        for &edge_name in edge_names {
            let found = self
                .edge_id(edge_name)
                .and_then(|id| Some((id, self.edge(id)?)));
            let Some((id, edge)) = found else {
                return Err(RoadError::UnknownEdge {
                    route: name.to_owned(),
                    edge: edge_name.to_owned(),
                });
            };
            if let Some((_, previous)) = edges.last() {
                if previous.to != edge.from {
                    return Err(RoadError::Disconnected {
                        route: name.to_owned(),
                        edge: edge.name.clone(),
                        previous: previous.name.clone(),
                    });
                }
            }
            edges.push((id, edge));
        }
        if edges.is_empty() {
            return Err(RoadError::EmptyRoute {
                route: name.to_owned(),
            });
        }
        // Connected edges share their node's position exactly (add_edge
        // snaps them), so this cannot fail with `Disjoint`.
        let path = Polyline::concat(edges.iter().map(|(_, e)| &e.path))?;
        Ok(Route {
            name: name.to_owned(),
            edges: edges.into_iter().map(|(id, _)| id).collect(),
            path,
        })
    }
}

/// How two routes meet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConflictKind {
    /// The paths cross at a point.
    Crossing,
    /// The paths join and then share a sub-path.
    Merge,
}

/// A place where two routes meet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conflict {
    /// Crossing or merge.
    pub kind: ConflictKind,
    /// Indices of the two routes in the slice given to [`find_conflicts`],
    /// lower first.
    pub routes: [usize; 2],
    /// Route distance (m) along each route of the conflict point: for a
    /// crossing the intersection point; for a merge the point where the two
    /// paths join.
    pub at: [f64; 2],
    /// For a merge, the length (m) of the shared sub-path; 0 for a crossing.
    /// Along route `routes[i]` the shared sub-path is
    /// `[at[i], at[i] + shared_m]`.
    pub shared_m: f64,
    /// The conflict point (m).
    pub point: Point,
}

impl Conflict {
    /// The conflict point's route distance (m) on `route`, if the conflict
    /// involves it.
    pub fn at_on(&self, route: usize) -> Option<f64> {
        self.routes
            .iter()
            .position(|&r| r == route)
            .map(|i| self.at[i])
    }

    /// The route this conflict pits `route` against, if it involves
    /// `route`.
    pub fn other(&self, route: usize) -> Option<usize> {
        match self.routes {
            [a, b] if a == route => Some(b),
            [a, b] if b == route => Some(a),
            _ => None,
        }
    }
}

/// Two routes that start at the same point (one [`EntryLane`]) and where
/// they part.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Split {
    /// Indices of the two routes, lower first.
    pub routes: [usize; 2],
    /// Length (m) of the sub-path they share from their common start: 0 if
    /// they only share the start point. Up to this route distance (the same
    /// on both) they are one lane, and a vehicle on one cannot overtake a
    /// vehicle on the other.
    pub shared_m: f64,
    /// Where they part (m).
    pub point: Point,
}

/// Routes that start at the same point: vehicles enter them through one
/// queue, in one file, and keep that file until their paths split (see
/// [`Split`]).
#[derive(Clone, Debug, PartialEq)]
pub struct EntryLane {
    /// The common start point (m).
    pub start: Point,
    /// The routes' indices, ascending.
    pub routes: Vec<usize>,
}

/// One conflict as seen from one of its routes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RouteConflict {
    /// Index of the conflict in [`RoadLayout::conflicts`].
    pub conflict: usize,
    /// Crossing or merge.
    pub kind: ConflictKind,
    /// The conflict point's route distance (m) on this route.
    pub at_m: f64,
    /// The other route.
    pub other: usize,
    /// The conflict point's route distance (m) on the other route.
    pub other_at_m: f64,
    /// For a merge, the length (m) of the shared sub-path that follows the
    /// conflict point on both routes; 0 for a crossing.
    pub shared_m: f64,
}

/// How a scenario's routes relate, derived from their geometry once: the
/// conflicts between them, which routes share an entry lane, and where
/// routes of one entry lane part.
///
/// This is what a consumer of the road needs besides the routes' paths:
///
/// - [`RoadLayout::conflicts_on`]: a route's conflict points, in order
///   along it, each with the other route and its distance there. A merge
///   also gives the length of the sub-path shared after the join: the
///   merge's order holds on all of it (car-following).
/// - [`RoadLayout::lane_of`] and [`RoadLayout::lanes`]: routes that start at
///   the same point are one [`EntryLane`]. They are not in conflict with
///   each other: they form one queue at the entrance and one file until
///   their paths part, which [`RoadLayout::split`] says.
#[derive(Clone, Debug)]
pub struct RoadLayout {
    /// The routes, by index.
    pub routes: Vec<Route>,
    /// Every conflict, as [`find_conflicts`] returns them.
    pub conflicts: Vec<Conflict>,
    /// Every pair of routes with a common start, sorted by route indices.
    pub splits: Vec<Split>,
    /// The entry lanes, ordered by their lowest route index.
    pub lanes: Vec<EntryLane>,
    /// Per route, its index in `lanes`.
    lane_of: Vec<usize>,
}

impl RoadLayout {
    /// Relates every pair of `routes` from their paths alone.
    pub fn new(routes: Vec<Route>) -> Self {
        let (conflicts, splits) = relate(&routes);
        let mut lanes: Vec<EntryLane> = Vec::new();
        let mut lane_of = Vec::with_capacity(routes.len());
        for (i, r) in routes.iter().enumerate() {
            let start = r.path.start();
            match lanes
                .iter()
                .position(|l| (l.start - start).norm() <= TOLERANCE_M)
            {
                Some(k) => {
                    lanes[k].routes.push(i);
                    lane_of.push(k);
                }
                None => {
                    lane_of.push(lanes.len());
                    lanes.push(EntryLane {
                        start,
                        routes: vec![i],
                    });
                }
            }
        }
        Self {
            routes,
            conflicts,
            splits,
            lanes,
            lane_of,
        }
    }

    /// The entry lane (an index in [`RoadLayout::lanes`]) of `route`, or
    /// `None` for a route index out of range.
    pub fn lane_of(&self, route: usize) -> Option<usize> {
        self.lane_of.get(route).copied()
    }

    /// Where routes `a` and `b` part, if they start at the same point.
    pub fn split(&self, a: usize, b: usize) -> Option<&Split> {
        let key = [a.min(b), a.max(b)];
        self.splits.iter().find(|s| s.routes == key)
    }

    /// The conflicts on `route`, in order along it (ties by conflict index).
    pub fn conflicts_on(&self, route: usize) -> Vec<RouteConflict> {
        let mut v: Vec<RouteConflict> = self
            .conflicts
            .iter()
            .enumerate()
            .filter_map(|(conflict, c)| {
                let side = c.routes.iter().position(|&r| r == route)?;
                Some(RouteConflict {
                    conflict,
                    kind: c.kind,
                    at_m: c.at[side],
                    other: c.routes[1 - side],
                    other_at_m: c.at[1 - side],
                    shared_m: c.shared_m,
                })
            })
            .collect();
        v.sort_by(|x, y| x.at_m.total_cmp(&y.at_m).then(x.conflict.cmp(&y.conflict)));
        v
    }
}

/// How far (m) [`RoadLayout::extent`] looks from a conflict point, each way.
pub const EXTENT_MAX_M: f64 = 200.0;

impl RoadLayout {
    /// The stretch of each of conflict `conflict`'s routes, about its
    /// conflict point, along which the other route's centre line is nearer
    /// than `clearance_m`: `[[from, to]; 2]` in route distance (m), in the
    /// order of [`Conflict::routes`]. `None` for an unknown conflict or a
    /// clearance that is not positive and finite.
    ///
    /// Two vehicles whose centre lines are nearer than their width plus
    /// the separation margin cannot be beside each other, so a consumer
    /// sizing a conflict zone should cover at least this stretch, which the
    /// conflict point alone does not show: a crossing at a shallow angle is
    /// near for longer than a right-angled one (`clearance_m / sin θ` each
    /// side), and on a merge the paths converge well before they join (a
    /// lane change is within 2.8 m of its target lane for the last ~40 m of
    /// a 60 m taper). For a merge the stretch ends at the join point; after
    /// it the routes share their path for [`Conflict::shared_m`].
    ///
    /// Found by marching 0.25 m steps from the point, then bisecting to
    /// 1 mm; it looks at most [`EXTENT_MAX_M`] each way, and only at the
    /// other route's path within that distance of its own conflict point.
    pub fn extent(&self, conflict: usize, clearance_m: f64) -> Option<[[f64; 2]; 2]> {
        let c = self.conflicts.get(conflict)?;
        if !(clearance_m.is_finite() && clearance_m > 0.0) {
            return None;
        }
        let mut out = [[0.0; 2]; 2];
        for (k, stretch) in out.iter_mut().enumerate() {
            let path = &self.routes.get(c.routes[k])?.path;
            let other = &self.routes.get(c.routes[1 - k])?.path;
            let at = c.at[k];
            let window = [
                c.at[1 - k] - EXTENT_MAX_M - clearance_m,
                c.at[1 - k] + EXTENT_MAX_M,
            ];
            let near =
                |s: f64| other.distance_within(path.pose_at(s).position, window) < clearance_m;
            let edge = |towards: f64| {
                let limit = (at + towards * EXTENT_MAX_M).clamp(0.0, path.length());
                let step = 0.25 * towards;
                let (mut inside, mut s) = (at, at + step);
                while (s - limit) * towards < 0.0 && near(s) {
                    inside = s;
                    s += step;
                }
                if (s - limit) * towards >= 0.0 {
                    if near(limit) {
                        return limit;
                    }
                    s = limit;
                }
                // `inside` is near, `s` is not: bisect.
                while (s - inside).abs() > 1e-3 {
                    let mid = 0.5 * (s + inside);
                    if near(mid) {
                        inside = mid;
                    } else {
                        s = mid;
                    }
                }
                inside
            };
            let to = match c.kind {
                ConflictKind::Crossing => edge(1.0),
                ConflictKind::Merge => at,
            };
            *stretch = [edge(-1.0), to];
        }
        Some(out)
    }
}

/// A shared sub-path: route-distance intervals (m) along the two paths.
#[derive(Clone, Copy, Debug)]
struct Shared {
    a: [f64; 2],
    b: [f64; 2],
}

impl Shared {
    /// Whether the point at route distances `(sa, sb)` lies on this
    /// sub-path, its ends included.
    fn contains(&self, sa: f64, sb: f64) -> bool {
        let within = |s: f64, [lo, hi]: [f64; 2]| s >= lo - TOLERANCE_M && s <= hi + TOLERANCE_M;
        within(sa, self.a) && within(sb, self.b)
    }

    /// Whether it starts at both paths' starts.
    fn starts_at_both_starts(&self) -> bool {
        self.a[0] <= TOLERANCE_M && self.b[0] <= TOLERANCE_M
    }
}

/// Every conflict between every pair of `routes`, from their paths alone,
/// sorted by route indices, then by route distance along the first route,
/// then along the second.
///
/// - A **crossing** is a point where the two paths meet that is not on a
///   shared sub-path. Besides proper crossings this conservatively includes
///   touches (a route ending on another's path); points met at two
///   segments' common vertex are reported once.
/// - A **merge** is a maximal shared sub-path (collinear overlapping
///   segments travelled in the same direction, such as common edges),
///   reported once, at its start; the points where the paths join and
///   split are not crossings.
///
/// Not conflicts: a diverge (the paths share a sub-path from both their
/// starts, or only their common start point, then split; see [`Split`]),
/// and collinear overlaps travelled in opposite directions (lanes are
/// directed; a network should not contain them). Centre lines that pass
/// close to each other without meeting are not conflicts either: a network
/// must keep such lanes far enough apart for the vehicles' width.
/// Routes are compared pairwise, segment by segment, skipping segments
/// whose bounding boxes are apart: fine for the tens of routes and
/// hundreds of segments of a scenario.
pub fn find_conflicts(routes: &[Route]) -> Vec<Conflict> {
    relate(routes).0
}

/// The conflicts ([`find_conflicts`]) and the splits of routes with a
/// common start, in one pass over the pairs.
fn relate(routes: &[Route]) -> (Vec<Conflict>, Vec<Split>) {
    let mut conflicts = Vec::new();
    let mut splits = Vec::new();
    for (i, a) in routes.iter().enumerate() {
        for (j, b) in routes.iter().enumerate().skip(i + 1) {
            if let Some(split) = path_conflicts(&a.path, &b.path, [i, j], &mut conflicts) {
                splits.push(split);
            }
        }
    }
    conflicts.sort_by(|x, y| {
        x.routes
            .cmp(&y.routes)
            .then(x.at[0].total_cmp(&y.at[0]))
            .then(x.at[1].total_cmp(&y.at[1]))
    });
    (conflicts, splits)
}

/// Appends the conflicts between paths `a` and `b` to `out`; returns where
/// they part if they start at the same point.
fn path_conflicts(
    a: &Polyline,
    b: &Polyline,
    routes: [usize; 2],
    out: &mut Vec<Conflict>,
) -> Option<Split> {
    let mut pieces = Vec::new();
    let mut points = Vec::new();
    let b_segments: Vec<(Segment, [Point; 2])> = b.segments().map(|s| (s, s.bounds())).collect();
    for sa in a.segments() {
        let [lo, hi] = sa.bounds();
        for (sb, [blo, bhi]) in &b_segments {
            let apart = blo.x > hi.x + TOLERANCE_M
                || bhi.x < lo.x - TOLERANCE_M
                || blo.y > hi.y + TOLERANCE_M
                || bhi.y < lo.y - TOLERANCE_M;
            if apart {
                continue;
            }
            if let Some(piece) = collinear_overlap(&sa, sb) {
                pieces.push(piece);
            } else if let Some(p) = intersection(&sa, sb) {
                points.push(p);
            }
        }
    }

    // Join the pieces into maximal shared sub-paths.
    pieces.sort_by(|x, y| x.a[0].total_cmp(&y.a[0]));
    let mut shared: Vec<Shared> = Vec::new();
    for p in pieces {
        match shared.last_mut() {
            Some(last)
                if (p.a[0] - last.a[1]).abs() <= TOLERANCE_M
                    && (p.b[0] - last.b[1]).abs() <= TOLERANCE_M =>
            {
                last.a[1] = p.a[1];
                last.b[1] = p.b[1];
            }
            _ => shared.push(p),
        }
    }
    for s in &shared {
        if !s.starts_at_both_starts() {
            out.push(Conflict {
                kind: ConflictKind::Merge,
                routes,
                at: [s.a[0], s.b[0]],
                shared_m: s.a[1] - s.a[0],
                point: a.pose_at(s.a[0]).position,
            });
        }
    }

    let at_start = |sa: f64, sb: f64| sa <= TOLERANCE_M && sb <= TOLERANCE_M;
    let mut crossings: Vec<(f64, f64, Point)> = Vec::new();
    for (sa, sb, point) in points {
        let near = |&(xa, xb, _): &(f64, f64, Point)| {
            (xa - sa).abs() <= TOLERANCE_M && (xb - sb).abs() <= TOLERANCE_M
        };
        if at_start(sa, sb)
            || shared.iter().any(|s| s.contains(sa, sb))
            || crossings.iter().any(near)
        {
            continue;
        }
        crossings.push((sa, sb, point));
    }
    out.extend(crossings.into_iter().map(|(sa, sb, point)| Conflict {
        kind: ConflictKind::Crossing,
        routes,
        at: [sa, sb],
        shared_m: 0.0,
        point,
    }));

    if (a.start() - b.start()).norm() > TOLERANCE_M {
        return None;
    }
    let shared_m = shared
        .iter()
        .find(|s| s.starts_at_both_starts())
        .map_or(0.0, |s| s.a[1] - s.a[0]);
    Some(Split {
        routes,
        shared_m,
        point: a.pose_at(shared_m).position,
    })
}

/// 2-D cross product.
fn cross(u: Vector2<f64>, v: Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

/// The stretch two segments share, if they lie on one line, point the same
/// way and overlap by more than [`TOLERANCE_M`].
fn collinear_overlap(a: &Segment, b: &Segment) -> Option<Shared> {
    let off_line = |p: Point| cross(a.dir, p - a.start).abs() > TOLERANCE_M;
    if a.dir.dot(&b.dir) <= 0.0 || off_line(b.start) || off_line(b.start + b.dir * b.len) {
        return None;
    }
    // b's start, in metres along a from a's start.
    let t0 = (b.start - a.start).dot(&a.dir);
    let lo = t0.max(0.0);
    let hi = (t0 + b.len).min(a.len);
    (hi - lo > TOLERANCE_M).then_some(Shared {
        a: [a.s0 + lo, a.s0 + hi],
        b: [b.s0 + lo - t0, b.s0 + hi - t0],
    })
}

/// Where two non-parallel segments meet: route distances (m) along each
/// path and the point.
fn intersection(a: &Segment, b: &Segment) -> Option<(f64, f64, Point)> {
    let sin = cross(a.dir, b.dir);
    if sin.abs() < 1e-12 {
        return None; // parallel: collinear overlaps are merges
    }
    let qp = b.start - a.start;
    let t = cross(qp, b.dir) / sin; // metres along a
    let u = cross(qp, a.dir) / sin; // metres along b
    let inside = |x: f64, len: f64| x >= -TOLERANCE_M && x <= len + TOLERANCE_M;
    if !(inside(t, a.len) && inside(u, b.len)) {
        return None;
    }
    let t = t.clamp(0.0, a.len);
    Some((a.s0 + t, b.s0 + u.clamp(0.0, b.len), a.start + a.dir * t))
}

/// The paper's network: a four-arm cross centred at the origin (x east,
/// y north), each arm `arm_m` (m) long from the centre, one lane per
/// direction offset [`LANE_OFFSET_M`] to the right of the road's centre line
/// (right-hand traffic).
///
/// Per arm (`north`, `east`, `south`, `west`), nodes `<arm>_in_end` (the
/// arm's far end) and `<arm>_in_stop` (the edge of the central box, at
/// [`BOX_HALF_M`]) bound the inbound edge `<arm>_in`; `<arm>_out_start` and
/// `<arm>_out_end` bound the outbound edge `<arm>_out`; and a straight edge
/// `<arm>_to_<opposite>` crosses the box. Routes: `"southbound"` (north arm
/// in, south arm out) and `"westbound"` (east arm in, west arm out), each
/// `2 * arm_m` long. They cross once, at (−1.75, 1.75): `arm_m − 1.75` along
/// the southbound route and `arm_m + 1.75` along the westbound one.
pub fn cross_intersection(arm_m: f64) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
    if !(arm_m.is_finite() && arm_m > BOX_HALF_M + TOLERANCE_M) {
        return Err(RoadError::ArmTooShort { arm_m });
    }
    // Each arm's outward direction, in order round the compass so that
    // arm `k`'s opposite is arm `k + 2`.
    let arms: [(&str, Vector2<f64>); 4] = [
        ("north", Vector2::new(0.0, 1.0)),
        ("east", Vector2::new(1.0, 0.0)),
        ("south", Vector2::new(0.0, -1.0)),
        ("west", Vector2::new(-1.0, 0.0)),
    ];
    // The lane offset to the right of travel direction `d`.
    let right = |d: Vector2<f64>| Vector2::new(d.y, -d.x) * LANE_OFFSET_M;
    let mut net = RoadNetwork::new();
    let origin = Point::origin();
    // Per arm, the inbound lane's stop node and the outbound lane's start.
    let mut box_ends: Vec<(Anchor, Anchor)> = Vec::with_capacity(arms.len());
    for &(arm, d) in &arms {
        let (inbound, outbound) = (right(-d), right(d));
        let far = origin + d * arm_m;
        let near = origin + d * BOX_HALF_M;
        let in_end = anchor(&mut net, format!("{arm}_in_end"), far + inbound)?;
        let in_stop = anchor(&mut net, format!("{arm}_in_stop"), near + inbound)?;
        let out_start = anchor(&mut net, format!("{arm}_out_start"), near + outbound)?;
        let out_end = anchor(&mut net, format!("{arm}_out_end"), far + outbound)?;
        straight(&mut net, format!("{arm}_in"), in_end, in_stop)?;
        straight(&mut net, format!("{arm}_out"), out_start, out_end)?;
        box_ends.push((in_stop, out_start));
    }
    for (k, &(arm, _)) in arms.iter().enumerate() {
        let opposite = (k + 2) % arms.len();
        let name = format!("{arm}_to_{}", arms[opposite].0);
        straight(&mut net, name, box_ends[k].0, box_ends[opposite].1)?;
    }
    let routes = vec![
        net.route("southbound", &["north_in", "north_to_south", "south_out"])?,
        net.route("westbound", &["east_in", "east_to_west", "west_out"])?,
    ];
    Ok((net, routes))
}

/// A node and its position (m).
type Anchor = (NodeId, Point);

fn anchor(net: &mut RoadNetwork, name: String, position: Point) -> Result<Anchor, RoadError> {
    Ok((net.add_node(name, position)?, position))
}

/// Adds a straight edge.
fn straight(
    net: &mut RoadNetwork,
    name: String,
    from: Anchor,
    to: Anchor,
) -> Result<EdgeId, RoadError> {
    net.add_edge(name, from.0, to.0, Polyline::new(vec![from.1, to.1])?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(points: &[(f64, f64)]) -> Polyline {
        Polyline::new(points.iter().map(|&(x, y)| Point::new(x, y)).collect())
            .expect("valid polyline")
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    /// A network with one edge per polyline, nodes named after positions.
    fn network(edges: &[(&str, &[(f64, f64)])]) -> RoadNetwork {
        let mut net = RoadNetwork::new();
        let node = |net: &mut RoadNetwork, (x, y): (f64, f64)| {
            let name = format!("{x},{y}");
            net.node_id(&name)
                .unwrap_or_else(|| net.add_node(name, Point::new(x, y)).expect("node"))
        };
        for &(name, pts) in edges {
            let from = node(&mut net, pts[0]);
            let to = node(&mut net, pts[pts.len() - 1]);
            net.add_edge(name, from, to, line(pts)).expect("edge");
        }
        net
    }

    #[test]
    fn polyline_rejects_bad_input() {
        assert_eq!(
            Polyline::new(vec![Point::origin()]),
            Err(RoadError::TooFewPoints { count: 1 })
        );
        assert_eq!(
            Polyline::new(vec![Point::origin(), Point::new(f64::NAN, 0.0)]),
            Err(RoadError::NonFinitePoint { index: 1 })
        );
        assert_eq!(
            Polyline::new(vec![
                Point::origin(),
                Point::new(1.0, 0.0),
                Point::new(1.0, 0.0)
            ]),
            Err(RoadError::ZeroLengthSegment { index: 1 })
        );
    }

    #[test]
    fn pose_follows_and_extrapolates() {
        let l = line(&[(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)]);
        assert!(close(l.length(), 20.0));
        let cases = [
            (-2.0, (-2.0, 0.0), 0.0),
            (5.0, (5.0, 0.0), 0.0),
            (10.0, (10.0, 0.0), std::f64::consts::FRAC_PI_2),
            (15.0, (10.0, 5.0), std::f64::consts::FRAC_PI_2),
            (23.0, (10.0, 13.0), std::f64::consts::FRAC_PI_2),
        ];
        for (s, (x, y), heading) in cases {
            let p = l.pose_at(s);
            assert!(
                close(p.position.x, x) && close(p.position.y, y),
                "s={s}: {p:?}"
            );
            assert!(close(p.heading, heading), "s={s}: {p:?}");
        }
    }

    #[test]
    fn concat_drops_the_joint_and_rejects_gaps() {
        let a = line(&[(0.0, 0.0), (1.0, 0.0)]);
        let b = line(&[(1.0, 0.0), (1.0, 2.0)]);
        let c = line(&[(5.0, 5.0), (6.0, 5.0)]);
        let ab = Polyline::concat([&a, &b]).expect("connected");
        assert_eq!(ab.points().len(), 3);
        assert!(close(ab.length(), 3.0));
        assert!(matches!(
            Polyline::concat([&a, &b, &c]),
            Err(RoadError::Disjoint { part: 2, .. })
        ));
    }

    #[test]
    fn network_rejects_bad_edges() {
        let mut net = RoadNetwork::new();
        let a = net.add_node("a", Point::origin()).expect("a");
        let b = net.add_node("b", Point::new(1.0, 0.0)).expect("b");
        assert!(matches!(
            net.add_node("a", Point::origin()),
            Err(RoadError::DuplicateNode { .. })
        ));
        let ab = line(&[(0.0, 0.0), (1.0, 0.0)]);
        assert!(matches!(
            net.add_edge("ba", b, a, ab.clone()),
            Err(RoadError::EndpointMismatch { ref node, .. }) if node == "b"
        ));
        assert!(matches!(
            net.add_edge("ax", a, NodeId(7), ab.clone()),
            Err(RoadError::UnknownNode {
                node: NodeId(7),
                ..
            })
        ));
        let near = line(&[(0.0, 5e-7), (1.0, 0.0)]);
        let id = net.add_edge("ab", a, b, near).expect("within tolerance");
        assert_eq!(net.edge(id).map(|e| e.path.start()), Some(Point::origin()));
        assert_eq!(net.edge_id("ab"), Some(id));
        assert_eq!(net.node(a).map(|n| n.name.as_str()), Some("a"));
        assert!(matches!(
            net.add_edge("ab", a, b, ab),
            Err(RoadError::DuplicateEdge { .. })
        ));
    }

    #[test]
    fn route_errors_name_the_route_and_edge() {
        let net = network(&[
            ("e1", &[(0.0, 0.0), (1.0, 0.0)]),
            ("e2", &[(1.0, 0.0), (2.0, 0.0)]),
            ("e3", &[(5.0, 0.0), (6.0, 0.0)]),
        ]);
        let r = net.route("r", &["e1", "e2"]).expect("connected");
        assert_eq!(r.edges.len(), 2);
        assert!(close(r.path.length(), 2.0));
        assert_eq!(
            net.route("r", &["e1", "nope"]),
            Err(RoadError::UnknownEdge {
                route: "r".into(),
                edge: "nope".into()
            })
        );
        assert_eq!(
            net.route("r", &["e1", "e3"]),
            Err(RoadError::Disconnected {
                route: "r".into(),
                edge: "e3".into(),
                previous: "e1".into()
            })
        );
        assert_eq!(
            net.route("r", &[]),
            Err(RoadError::EmptyRoute { route: "r".into() })
        );
    }

    #[test]
    fn cross_intersection_routes_cross_once_where_computed() {
        let arm = 20.0;
        let (net, routes) = cross_intersection(arm).expect("valid arm");
        assert_eq!(net.edges().len(), 12);
        assert_eq!(routes[0].name, "southbound");
        assert_eq!(routes[1].name, "westbound");
        for r in &routes {
            assert!(close(r.path.length(), 2.0 * arm), "{}", r.name);
        }
        // Southbound runs down x = -1.75 from y = 20; westbound along
        // y = 1.75 from x = 20. They meet at (-1.75, 1.75): 20 - 1.75 m and
        // 20 + 1.75 m from their starts.
        let conflicts = find_conflicts(&routes);
        assert_eq!(conflicts.len(), 1, "{conflicts:?}");
        let c = conflicts[0];
        assert_eq!(c.kind, ConflictKind::Crossing);
        assert_eq!(c.routes, [0, 1]);
        assert!(close(c.at[0], 18.25) && close(c.at[1], 21.75), "{c:?}");
        assert!(close(c.point.x, -1.75) && close(c.point.y, 1.75), "{c:?}");
        assert_eq!(c.shared_m, 0.0);
        assert!(matches!(
            cross_intersection(3.0),
            Err(RoadError::ArmTooShort { .. })
        ));
        assert!(cross_intersection(f64::NAN).is_err());
    }

    #[test]
    fn shared_final_edge_is_one_merge() {
        // Two approaches join at the origin, then share a two-segment edge.
        let net = network(&[
            ("a_in", &[(-10.0, 0.0), (0.0, 0.0)]),
            ("b_in", &[(-3.0, -6.0), (0.0, -6.0), (0.0, 0.0)]),
            ("shared", &[(0.0, 0.0), (4.0, 0.0), (10.0, 3.0)]),
        ]);
        let routes = [
            net.route("a", &["a_in", "shared"]).expect("a"),
            net.route("b", &["b_in", "shared"]).expect("b"),
        ];
        let conflicts = find_conflicts(&routes);
        assert_eq!(conflicts.len(), 1, "{conflicts:?}");
        let c = conflicts[0];
        assert_eq!(c.kind, ConflictKind::Merge);
        assert!(close(c.at[0], 10.0) && close(c.at[1], 9.0), "{c:?}");
        assert!(close(c.shared_m, 4.0 + 45f64.sqrt()), "{c:?}");
        assert!(close(c.point.x, 0.0) && close(c.point.y, 0.0));
    }

    #[test]
    fn diverge_is_not_a_conflict() {
        let net = network(&[
            ("common", &[(0.0, 0.0), (5.0, 0.0)]),
            ("left", &[(5.0, 0.0), (5.0, 5.0)]),
            ("right", &[(5.0, 0.0), (5.0, -5.0)]),
        ]);
        let split = [
            net.route("l", &["common", "left"]).expect("l"),
            net.route("r", &["common", "right"]).expect("r"),
        ];
        assert_eq!(find_conflicts(&split), []);
        // Only a common start point.
        let fork = [
            net.route("l2", &["left"]).expect("l2"),
            net.route("r2", &["right"]).expect("r2"),
        ];
        assert_eq!(find_conflicts(&fork), []);
    }

    #[test]
    fn route_crossing_two_others_gives_two_conflicts() {
        // The crossing with `s1` falls on a vertex of `w` and of `s1`.
        let net = network(&[
            ("w", &[(10.0, 0.0), (-5.0, 0.0), (-10.0, 0.0)]),
            ("s1", &[(-5.0, 10.0), (-5.0, 0.0), (-5.0, -10.0)]),
            ("s2", &[(5.0, 10.0), (5.0, -10.0)]),
        ]);
        let routes = [
            net.route("w", &["w"]).expect("w"),
            net.route("s1", &["s1"]).expect("s1"),
            net.route("s2", &["s2"]).expect("s2"),
        ];
        let conflicts = find_conflicts(&routes);
        let got: Vec<_> = conflicts.iter().map(|c| (c.routes, c.at)).collect();
        assert_eq!(got.len(), 2, "{conflicts:?}");
        assert_eq!(got[0].0, [0, 1]);
        assert!(close(got[0].1[0], 15.0) && close(got[0].1[1], 10.0));
        assert_eq!(got[1].0, [0, 2]);
        assert!(close(got[1].1[0], 5.0) && close(got[1].1[1], 10.0));
    }

    #[test]
    fn layout_relates_lanes_and_extents() {
        // Two roads crossing at 30° at the origin, and a third route that
        // shares the first one's start and then turns off.
        let (c30, s30) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let net = network(&[
            ("a", &[(-20.0, 0.0), (0.0, 0.0), (20.0, 0.0)]),
            ("b", &[(-20.0 * c30, -20.0 * s30), (20.0 * c30, 20.0 * s30)]),
            ("c", &[(0.0, 0.0), (0.0, -20.0)]),
        ]);
        let routes = vec![
            net.route("a", &["a"]).expect("a"),
            net.route("b", &["b"]).expect("b"),
        ];
        let layout = RoadLayout::new(routes);
        assert_eq!(layout.conflicts.len(), 1);
        assert_eq!(layout.lanes.len(), 2);
        let [ea, eb] = layout.extent(0, 2.8).expect("a conflict");
        let half = 2.8 / s30;
        for e in [ea, eb] {
            assert!((e[0] - (20.0 - half)).abs() < 2e-3 && (e[1] - (20.0 + half)).abs() < 2e-3);
        }
        assert_eq!(layout.extent(1, 2.8), None);
        assert_eq!(layout.extent(0, 0.0), None);
        assert_eq!(layout.extent(0, f64::NAN), None);

        // Same start: one entry lane, split where `c` turns off.
        let mut net = net;
        let o = net.node_id("0,0").expect("node");
        let w = net.node_id("-20,0").expect("node");
        let line2 = line(&[(-20.0, 0.0), (0.0, 0.0)]);
        net.add_edge("a1", w, o, line2).expect("a1");
        let routes = vec![
            net.route("a", &["a"]).expect("a"),
            net.route("turn", &["a1", "c"]).expect("turn"),
        ];
        let layout = RoadLayout::new(routes);
        assert!(layout.conflicts.is_empty(), "{:?}", layout.conflicts);
        assert_eq!(layout.lanes.len(), 1);
        assert_eq!(layout.lane_of(1), Some(0));
        assert_eq!(layout.lane_of(2), None);
        let split = layout.split(1, 0).expect("split");
        assert!(close(split.shared_m, 20.0) && close(split.point.x, 0.0));
        let c = Conflict {
            kind: ConflictKind::Merge,
            routes: [2, 5],
            at: [1.0, 2.0],
            shared_m: 3.0,
            point: Point::origin(),
        };
        assert_eq!(
            (c.at_on(5), c.at_on(3), c.other(2), c.other(4)),
            (Some(2.0), None, Some(5), None)
        );
    }

    #[test]
    fn several_crossings_of_one_pair_are_ordered() {
        let net = network(&[
            ("straight", &[(0.0, 0.0), (30.0, 0.0)]),
            ("zigzag", &[(0.0, 5.0), (10.0, -5.0), (20.0, 5.0)]),
        ]);
        let routes = [
            net.route("s", &["straight"]).expect("s"),
            net.route("z", &["zigzag"]).expect("z"),
        ];
        let at: Vec<_> = find_conflicts(&routes).iter().map(|c| c.at).collect();
        let leg = 50f64.sqrt();
        assert_eq!(at.len(), 2, "{at:?}");
        assert!(close(at[0][0], 5.0) && close(at[0][1], leg));
        assert!(close(at[1][0], 15.0) && close(at[1][1], 3.0 * leg));
    }
}
