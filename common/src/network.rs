//! The `[network]` table of a scenario: a template with its parameters
//! ([`crate::templates`]), or an explicit network of nodes, edges and
//! routes.
//!
//! An explicit network describes any junction, for example one read off an
//! aerial video:
//!
//! ```toml
//! [network]
//! template = "explicit"
//!
//! [[network.nodes]]          # at least two
//! id = "a"                   # 1 to 64 characters of [A-Za-z0-9_.-], unique
//! x = -30.0                  # position (m), x east
//! y = 0.0                    # and y north
//!
//! [[network.edges]]          # at least one; a directed lane
//! id = "a-b"                 # as node ids, unique among edges
//! from = "a"                 # a node id
//! to = "b"                   # a node id
//! points = [[-30.0, 0.0], [0.0, 2.0], [30.0, 0.0]]   # optional: the centre
//!                            # line (m), from `from`'s position to `to`'s,
//!                            # both included; default the straight segment
//!
//! [[network.routes]]         # at least one
//! name = "eastbound"         # as node ids, unique; flows refer to it
//! edges = ["a-b"]            # connected: each edge starts at the node
//!                            # where the previous one ends
//! ```
//!
//! Conflicts are never typed in: they are found from the routes' paths
//! ([`crate::road::find_conflicts`]), as for the templates.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::road::{
    cross_intersection, Point, Polyline, RoadError, RoadNetwork, Route, BOX_HALF_M, TOLERANCE_M,
};
use crate::templates::{FourWay, Grid, LaneDrop, OnRamp, Roundabout, TJunction};

/// Longest allowed arm of the cross (m).
pub const ARM_MAX_M: f64 = 1_000.0;
/// Most nodes an explicit network may have.
pub const MAX_NODES: usize = 10_000;
/// Most edges an explicit network may have.
pub const MAX_EDGES: usize = 10_000;
/// Most routes a network may have: conflicts are found pairwise.
pub const MAX_ROUTES: usize = 100;
/// Most polyline points an explicit network may have in all.
pub const MAX_POINTS: usize = 100_000;
/// Longest allowed node id, edge id or route name (characters).
pub const ID_MAX_LEN: usize = 64;

/// Which network a scenario runs on: a template and its parameters, or an
/// explicit network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "template", rename_all = "kebab-case", deny_unknown_fields)]
pub enum NetworkSpec {
    /// The paper's four-arm cross ([`cross_intersection`]): two routes,
    /// `southbound` and `westbound`.
    Cross {
        /// Arm length from the centre (m); in `(3.5, 1000]`.
        arm_m: f64,
    },
    /// A T-junction, right-angled or skewed ([`TJunction`]).
    TJunction(TJunction),
    /// A four-way junction with left, through and right movements
    /// ([`FourWay`]).
    FourWay(FourWay),
    /// A street grid of four-way junctions ([`Grid`]).
    Grid(Grid),
    /// A single-lane roundabout ([`Roundabout`]).
    Roundabout(Roundabout),
    /// Lanes ending one by one into their neighbours ([`LaneDrop`]).
    LaneDrop(LaneDrop),
    /// A multi-lane on-ramp joining a multi-lane road ([`OnRamp`]).
    OnRamp(OnRamp),
    /// Nodes, edges and routes given one by one ([`ExplicitNetwork`]).
    Explicit(ExplicitNetwork),
}

impl NetworkSpec {
    /// Checks every parameter. A [`RoadError::Parameter`] names the field
    /// relative to the `[network]` table.
    pub fn validate(&self) -> Result<(), RoadError> {
        match self {
            Self::Cross { arm_m } => {
                let arm_m = *arm_m;
                // The road module needs the arm to reach past the central
                // box by more than its tolerance.
                if arm_m.is_finite() && arm_m > BOX_HALF_M + TOLERANCE_M && arm_m <= ARM_MAX_M {
                    Ok(())
                } else {
                    Err(RoadError::Parameter {
                        field: "arm_m".into(),
                        value: arm_m.to_string(),
                        allowed: format!("({BOX_HALF_M}, {ARM_MAX_M}]"),
                    })
                }
            }
            Self::TJunction(t) => t.validate(),
            Self::FourWay(t) => t.validate(),
            Self::Grid(t) => t.validate(),
            Self::Roundabout(t) => t.validate(),
            Self::LaneDrop(t) => t.validate(),
            Self::OnRamp(t) => t.validate(),
            Self::Explicit(e) => e.validate(),
        }?;
        let routes = self.route_names().len();
        if routes > MAX_ROUTES {
            return Err(RoadError::Parameter {
                field: "routes".into(),
                value: routes.to_string(),
                allowed: format!("at most {MAX_ROUTES} routes"),
            });
        }
        Ok(())
    }

    /// Validates, then builds the network and its routes.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        self.validate()?;
        match self {
            Self::Cross { arm_m } => cross_intersection(*arm_m),
            Self::TJunction(t) => t.build(),
            Self::FourWay(t) => t.build(),
            Self::Grid(t) => t.build(),
            Self::Roundabout(t) => t.build(),
            Self::LaneDrop(t) => t.build(),
            Self::OnRamp(t) => t.build(),
            Self::Explicit(e) => e.build(),
        }
    }

    /// The names of the routes [`NetworkSpec::build`] returns, in its
    /// order: a route's position here is its route index. Known without
    /// building the network, so that drawing the demand cannot fail (a unit
    /// test checks the two agree for every template).
    pub fn route_names(&self) -> Vec<String> {
        match self {
            Self::Cross { .. } => vec!["southbound".into(), "westbound".into()],
            Self::TJunction(t) => t.route_names(),
            Self::FourWay(t) => t.route_names(),
            Self::Grid(t) => t.route_names(),
            Self::Roundabout(t) => t.route_names(),
            Self::LaneDrop(t) => t.route_names(),
            Self::OnRamp(t) => t.route_names(),
            Self::Explicit(e) => e.routes.iter().map(|r| r.name.clone()).collect(),
        }
    }

    /// The template's name, as written in `network.template`.
    pub fn template(&self) -> &'static str {
        match self {
            Self::Cross { .. } => "cross",
            Self::TJunction(_) => "t-junction",
            Self::FourWay(_) => "four-way",
            Self::Grid(_) => "grid",
            Self::Roundabout(_) => "roundabout",
            Self::LaneDrop(_) => "lane-drop",
            Self::OnRamp(_) => "on-ramp",
            Self::Explicit(_) => "explicit",
        }
    }
}

/// A network given node by node, edge by edge and route by route.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExplicitNetwork {
    /// The nodes; at least two.
    pub nodes: Vec<NodeSpec>,
    /// The edges (directed lanes); at least one.
    pub edges: Vec<EdgeSpec>,
    /// The routes; at least one.
    pub routes: Vec<RouteSpec>,
}

/// A named point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Unique id: 1 to 64 characters of `[A-Za-z0-9_.-]`.
    pub id: String,
    /// East coordinate (m).
    pub x: f64,
    /// North coordinate (m).
    pub y: f64,
}

/// A directed lane between two nodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeSpec {
    /// Unique id among the edges: 1 to 64 characters of `[A-Za-z0-9_.-]`.
    pub id: String,
    /// The node it starts at.
    pub from: String,
    /// The node it ends at.
    pub to: String,
    /// Its centre line `[x, y]` (m), from `from`'s position to `to`'s, both
    /// included, no two consecutive points the same. Absent: the straight
    /// segment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<Vec<[f64; 2]>>,
}

/// A named sequence of connected edges.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteSpec {
    /// Unique name: 1 to 64 characters of `[A-Za-z0-9_.-]`. Flows refer to
    /// it.
    pub name: String,
    /// Edge ids in travel order; at least one. Each starts at the node
    /// where the previous one ends.
    pub edges: Vec<String>,
}

impl ExplicitNetwork {
    /// Checks every node, edge and route. Errors name the field, such as
    /// `edges[2].from` or `routes[0].edges[1]`.
    pub fn validate(&self) -> Result<(), RoadError> {
        self.checked().map(|_| ())
    }

    /// Builds the network and its routes, in the order given.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        let lines = self.checked()?;
        let mut net = RoadNetwork::new();
        for n in &self.nodes {
            net.add_node(n.id.clone(), Point::new(n.x, n.y))?;
        }
        for (k, (e, line)) in self.edges.iter().zip(lines).enumerate() {
            // `checked` found both nodes; this only keeps the types honest.
            let (Some(from), Some(to)) = (net.node_id(&e.from), net.node_id(&e.to)) else {
                return Err(RoadError::Parameter {
                    field: format!("edges[{k}]"),
                    value: quoted(&e.id),
                    allowed: "an edge between two nodes of the network".into(),
                });
            };
            net.add_edge(e.id.clone(), from, to, line)?;
        }
        let mut routes = Vec::with_capacity(self.routes.len());
        for r in &self.routes {
            let edges: Vec<&str> = r.edges.iter().map(String::as_str).collect();
            routes.push(net.route(&r.name, &edges)?);
        }
        Ok((net, routes))
    }

    /// Validates everything and returns each edge's polyline.
    fn checked(&self) -> Result<Vec<Polyline>, RoadError> {
        let err = |field: String, value: String, allowed: String| RoadError::Parameter {
            field,
            value,
            allowed,
        };
        let sizes = [
            ("nodes", self.nodes.len(), 2, MAX_NODES),
            ("edges", self.edges.len(), 1, MAX_EDGES),
            ("routes", self.routes.len(), 1, MAX_ROUTES),
        ];
        for (field, n, lo, hi) in sizes {
            if !(lo..=hi).contains(&n) {
                let allowed = format!("{lo} to {hi} [[network.{field}]] tables");
                return Err(err(field.into(), format!("{n} tables"), allowed));
            }
        }

        let mut nodes: HashMap<&str, Point> = HashMap::with_capacity(self.nodes.len());
        for (k, n) in self.nodes.iter().enumerate() {
            let at = |f: &str| format!("nodes[{k}].{f}");
            check_id(&at("id"), &n.id)?;
            if nodes.contains_key(n.id.as_str()) {
                return Err(err(
                    at("id"),
                    quoted(&n.id),
                    "an id no other node has".into(),
                ));
            }
            for (f, v) in [("x", n.x), ("y", n.y)] {
                if !(v.is_finite() && v.abs() <= 1e6) {
                    return Err(err(at(f), v.to_string(), "[-1000000, 1000000] (m)".into()));
                }
            }
            nodes.insert(&n.id, Point::new(n.x, n.y));
        }

        let total: usize = self
            .edges
            .iter()
            .map(|e| e.points.as_ref().map_or(2, Vec::len))
            .sum();
        if total > MAX_POINTS {
            let allowed = format!("at most {MAX_POINTS} points in all");
            return Err(err("edges".into(), format!("{total} points"), allowed));
        }
        // Per edge id: its index, from and to.
        let mut edges: HashMap<&str, (usize, &str, &str)> = HashMap::new();
        let mut lines = Vec::with_capacity(self.edges.len());
        for (k, e) in self.edges.iter().enumerate() {
            let at = |f: &str| format!("edges[{k}].{f}");
            check_id(&at("id"), &e.id)?;
            if edges.contains_key(e.id.as_str()) {
                return Err(err(
                    at("id"),
                    quoted(&e.id),
                    "an id no other edge has".into(),
                ));
            }
            let mut ends = [Point::origin(); 2];
            for (end, f, id) in [(0, "from", &e.from), (1, "to", &e.to)] {
                ends[end] = *nodes
                    .get(id.as_str())
                    .ok_or_else(|| err(at(f), quoted(id), one_of("a node id", &self.nodes)))?;
            }
            let points: Vec<Point> = match &e.points {
                None => ends.to_vec(),
                Some(p) => p.iter().map(|&[x, y]| Point::new(x, y)).collect(),
            };
            lines.push(edge_line(&at("points"), e, points, ends)?);
            edges.insert(&e.id, (k, &e.from, &e.to));
        }

        let mut names: HashMap<&str, usize> = HashMap::new();
        for (k, r) in self.routes.iter().enumerate() {
            let at = |f: &str| format!("routes[{k}].{f}");
            check_id(&at("name"), &r.name)?;
            if let Some(j) = names.get(r.name.as_str()) {
                let allowed = format!("a name no other route has (routes[{j}] has it)");
                return Err(err(at("name"), quoted(&r.name), allowed));
            }
            names.insert(&r.name, k);
            if r.edges.is_empty() {
                return Err(err(at("edges"), "[]".into(), "at least one edge id".into()));
            }
            let mut previous: Option<(&str, &str)> = None;
            for (i, id) in r.edges.iter().enumerate() {
                let field = format!("routes[{k}].edges[{i}]");
                let &(_, from, to) = edges.get(id.as_str()).ok_or_else(|| {
                    let ids: Vec<&str> = self.edges.iter().map(|e| e.id.as_str()).collect();
                    err(field.clone(), quoted(id), list("an edge id", &ids))
                })?;
                if let Some((prev_id, prev_to)) = previous {
                    if from != prev_to {
                        let allowed = format!(
                            "an edge that starts at node {}, where {} ends (this one starts at {})",
                            quoted(prev_to),
                            quoted(prev_id),
                            quoted(from)
                        );
                        return Err(err(field, quoted(id), allowed));
                    }
                }
                previous = Some((id, to));
            }
        }
        Ok(lines)
    }
}

/// Checks an edge's points and makes its polyline; `field` is
/// `edges[k].points`.
fn edge_line(
    field: &str,
    e: &EdgeSpec,
    points: Vec<Point>,
    ends: [Point; 2],
) -> Result<Polyline, RoadError> {
    let err = |field: String, value: String, allowed: String| RoadError::Parameter {
        field,
        value,
        allowed,
    };
    let show = |p: &Point| format!("[{}, {}]", p.x, p.y);
    if points.len() < 2 {
        let allowed = "at least 2 points: from the `from` node to the `to` node".into();
        return Err(err(
            field.into(),
            format!("{} points", points.len()),
            allowed,
        ));
    }
    if let Some(i) = points
        .iter()
        .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.x.abs() <= 1e6 && p.y.abs() <= 1e6))
    {
        let value = show(&points[i]);
        return Err(err(
            format!("{field}[{i}]"),
            value,
            "finite, within 1000000 m".into(),
        ));
    }
    let last = points.len() - 1;
    for (i, end, id) in [(0, ends[0], &e.from), (last, ends[1], &e.to)] {
        if (points[i] - end).norm() > TOLERANCE_M {
            let allowed = format!("node {}'s position {}", quoted(id), show(&end));
            return Err(err(format!("{field}[{i}]"), show(&points[i]), allowed));
        }
    }
    if let Some(i) = points
        .windows(2)
        .position(|w| (w[1] - w[0]).norm() < TOLERANCE_M)
    {
        if e.points.is_none() {
            let allowed = format!(
                "a node other than {}: an edge without points is the straight segment between \
                 its nodes, and theirs coincide",
                quoted(&e.from)
            );
            return Err(err(field.replace("points", "to"), quoted(&e.to), allowed));
        }
        let allowed =
            format!("a point other than point {i}: segments must be longer than {TOLERANCE_M} m");
        return Err(err(
            format!("{field}[{}]", i + 1),
            show(&points[i + 1]),
            allowed,
        ));
    }
    Polyline::new(points)
}

/// Checks a node id, edge id or route name.
fn check_id(field: &str, id: &str) -> Result<(), RoadError> {
    let ok = !id.is_empty()
        && id.chars().count() <= ID_MAX_LEN
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'));
    if ok {
        Ok(())
    } else {
        Err(RoadError::Parameter {
            field: field.to_owned(),
            value: quoted(id),
            allowed: format!("1 to {ID_MAX_LEN} characters of [A-Za-z0-9_.-]"),
        })
    }
}

fn quoted(s: &str) -> String {
    format!("{s:?}")
}

/// "`what`: one of "a", "b", …" for the nodes' ids.
fn one_of(what: &str, nodes: &[NodeSpec]) -> String {
    let ids: Vec<&str> = nodes.iter().map(|n| n.id.as_str()).collect();
    list(what, &ids)
}

/// "`what`: one of "a", "b", …", naming at most the first ten.
fn list(what: &str, ids: &[&str]) -> String {
    let shown: Vec<String> = ids.iter().take(10).map(|s| quoted(s)).collect();
    let more = if ids.len() > 10 { ", …" } else { "" };
    format!("{what}: one of {}{more}", shown.join(", "))
}

#[cfg(test)]
// A failed unwrap is a failed test; the workspace lint is for library code.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::road::{find_conflicts, ConflictKind, RoadLayout};

    #[derive(Debug, Deserialize)]
    struct Table {
        network: NetworkSpec,
    }

    fn parse(text: &str) -> NetworkSpec {
        toml::from_str::<Table>(text).unwrap().network
    }

    /// Two roads crossing, one of them bending, and two approaches that
    /// merge onto a shared exit edge, with a diverge after it.
    const JUNCTION: &str = r#"
        [network]
        template = "explicit"

        [[network.nodes]]
        id = "n"
        x = -1.75
        y = 20.0
        [[network.nodes]]
        id = "s"
        x = -1.75
        y = -20.0
        [[network.nodes]]
        id = "e"
        x = 20.0
        y = 1.75
        [[network.nodes]]
        id = "w"
        x = -20.0
        y = 1.75
        [[network.nodes]]
        id = "join"
        x = -30.0
        y = 1.75
        [[network.nodes]]
        id = "ramp"
        x = -25.0
        y = -10.0
        [[network.nodes]]
        id = "fork"
        x = -40.0
        y = 1.75
        [[network.nodes]]
        id = "far-a"
        x = -50.0
        y = 1.75
        [[network.nodes]]
        id = "far-b"
        x = -50.0
        y = -5.0

        [[network.edges]]
        id = "southbound"
        from = "n"
        to = "s"
        [[network.edges]]
        id = "westbound"
        from = "e"
        to = "w"
        points = [[20.0, 1.75], [-5.0, 1.75], [-12.5, 5.0], [-20.0, 1.75]]
        [[network.edges]]
        id = "w-join"
        from = "w"
        to = "join"
        [[network.edges]]
        id = "ramp-join"
        from = "ramp"
        to = "join"
        [[network.edges]]
        id = "join-fork"
        from = "join"
        to = "fork"
        [[network.edges]]
        id = "fork-a"
        from = "fork"
        to = "far-a"
        [[network.edges]]
        id = "fork-b"
        from = "fork"
        to = "far-b"

        [[network.routes]]
        name = "southbound"
        edges = ["southbound"]
        [[network.routes]]
        name = "westbound"
        edges = ["westbound", "w-join", "join-fork", "fork-a"]
        [[network.routes]]
        name = "ramp"
        edges = ["ramp-join", "join-fork", "fork-b"]
        [[network.routes]]
        name = "ramp-a"
        edges = ["ramp-join", "join-fork", "fork-a"]
    "#;

    #[test]
    fn explicit_network_builds_and_its_conflicts_come_from_geometry() {
        let spec = parse(JUNCTION);
        assert_eq!(spec.template(), "explicit");
        let (net, routes) = spec.build().unwrap();
        assert_eq!(net.nodes().len(), 9);
        let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, spec.route_names());
        // The westbound edge's polyline is kept: 25 m, then a hump.
        let hump = 2.0 * (7.5f64.powi(2) + 3.25f64.powi(2)).sqrt();
        assert!((routes[1].path.length() - (25.0 + hump + 10.0 + 10.0 + 10.0)).abs() < 1e-9);

        let c = find_conflicts(&routes);
        let summary: Vec<_> = c.iter().map(|c| (c.kind, c.routes)).collect();
        assert_eq!(
            summary,
            [
                (ConflictKind::Crossing, [0, 1]),
                (ConflictKind::Merge, [1, 2]),
                (ConflictKind::Merge, [1, 3]),
            ]
        );
        // As in the cross: 18.25 m down the southbound, 21.75 m along the
        // westbound (the crossing is before its hump).
        assert!((c[0].at[0] - 18.25).abs() < 1e-9 && (c[0].at[1] - 21.75).abs() < 1e-9);
        // The ramp joins the westbound route at `join`.
        let to_join = 25.0 + hump + 10.0;
        let ramp_leg = (5f64.powi(2) + 11.75f64.powi(2)).sqrt();
        assert!((c[1].at[0] - to_join).abs() < 1e-9 && (c[1].at[1] - ramp_leg).abs() < 1e-9);
        assert!((c[1].shared_m - 10.0).abs() < 1e-9, "{:?}", c[1]);
        assert!((c[2].shared_m - 20.0).abs() < 1e-9, "{:?}", c[2]);

        // `ramp` and `ramp-a` are one entry lane that splits at `fork`.
        let layout = RoadLayout::new(routes);
        assert_eq!(layout.lane_of(2), layout.lane_of(3));
        assert_ne!(layout.lane_of(1), layout.lane_of(2));
        let split = layout.split(3, 2).unwrap();
        assert!(
            (split.shared_m - (ramp_leg + 10.0)).abs() < 1e-9,
            "{split:?}"
        );
        assert!((split.point - Point::new(-40.0, 1.75)).norm() < 1e-9);
    }

    /// The error `text` with `from` replaced by `to` gives: its field and
    /// allowed range.
    fn error(from: &str, to: &str) -> (String, String, String) {
        assert!(JUNCTION.contains(from), "{from}");
        let spec = parse(&JUNCTION.replacen(from, to, 1));
        match spec.validate() {
            Err(RoadError::Parameter {
                field,
                value,
                allowed,
            }) => {
                assert!(spec.build().is_err());
                (field, value, allowed)
            }
            other => panic!("expected a parameter error, got {other:?}"),
        }
    }

    #[test]
    fn unknown_names_are_named() {
        let (field, value, allowed) = error(r#"from = "e""#, r#"from = "east""#);
        assert_eq!(
            (field.as_str(), value.as_str()),
            ("edges[1].from", r#""east""#)
        );
        assert!(
            allowed.starts_with(r#"a node id: one of "n", "s", "e""#),
            "{allowed}"
        );
        let (field, _, _) = error(r#"to = "far-b""#, r#"to = "far-c""#);
        assert_eq!(field, "edges[6].to");
        let (field, value, allowed) = error(r#""fork-a"]"#, r#""fork-c"]"#);
        assert_eq!(
            (field.as_str(), value.as_str()),
            ("routes[1].edges[3]", r#""fork-c""#)
        );
        assert!(allowed.contains(r#""w-join""#), "{allowed}");
    }

    #[test]
    fn discontinuous_route_is_named() {
        let (field, value, allowed) = error(
            r#"edges = ["ramp-join", "join-fork", "fork-b"]"#,
            r#"edges = ["ramp-join", "fork-b"]"#,
        );
        assert_eq!(
            (field.as_str(), value.as_str()),
            ("routes[2].edges[1]", r#""fork-b""#)
        );
        assert_eq!(
            allowed,
            r#"an edge that starts at node "join", where "ramp-join" ends (this one starts at "fork")"#
        );
        let (field, _, _) = error(r#"edges = ["southbound"]"#, "edges = []");
        assert_eq!(field, "routes[0].edges");
    }

    #[test]
    fn degenerate_polylines_are_named() {
        let bent = "points = [[20.0, 1.75], [-5.0, 1.75], [-12.5, 5.0], [-20.0, 1.75]]";
        let cases = [
            (
                "points = [[20.0, 1.75]]",
                "edges[1].points",
                "at least 2 points",
            ),
            (
                "points = [[20.0, 1.75], [0.0, 1.75], [0.0, 1.75], [-20.0, 1.75]]",
                "edges[1].points[2]",
                "a point other than point 1",
            ),
            (
                "points = [[20.0, 1.0], [-20.0, 1.75]]",
                "edges[1].points[0]",
                r#"node "e"'s position [20, 1.75]"#,
            ),
            (
                "points = [[20.0, 1.75], [-19.0, 1.75]]",
                "edges[1].points[1]",
                r#"node "w"'s position [-20, 1.75]"#,
            ),
            (
                "points = [[20.0, 1.75], [nan, 1.75], [-20.0, 1.75]]",
                "edges[1].points[1]",
                "finite",
            ),
        ];
        for (to, field, allowed) in cases {
            let (f, _, a) = error(bent, to);
            assert_eq!(f, field, "{to}");
            assert!(a.starts_with(allowed), "{to}: {a}");
        }
        // Without points an edge is its nodes' segment: they must differ.
        let (field, _, allowed) = error(
            "id = \"ramp\"\n        x = -25.0\n        y = -10.0",
            "id = \"ramp\"\n        x = -30.0\n        y = 1.75",
        );
        assert_eq!(field, "edges[3].to");
        assert!(allowed.contains("coincide"), "{allowed}");
    }

    #[test]
    fn duplicates_bad_ids_and_sizes_are_named() {
        let (field, _, allowed) = error(r#"id = "s""#, r#"id = "n""#);
        assert_eq!(
            (field.as_str(), allowed.as_str()),
            ("nodes[1].id", "an id no other node has")
        );
        let (field, _, _) = error(r#"id = "westbound""#, r#"id = "southbound""#);
        assert_eq!(field, "edges[1].id");
        let (field, _, allowed) = error(r#"name = "ramp-a""#, r#"name = "ramp""#);
        assert_eq!(field, "routes[3].name");
        assert!(allowed.contains("routes[2] has it"), "{allowed}");
        let (field, value, _) = error(r#"id = "far-b""#, r#"id = "far b""#);
        assert_eq!(
            (field.as_str(), value.as_str()),
            ("nodes[8].id", r#""far b""#)
        );
        let (field, _, _) = error("x = -50.0", "x = inf");
        assert_eq!(field, "nodes[7].x");
        let NetworkSpec::Explicit(mut e) = parse(JUNCTION) else {
            panic!("an explicit network");
        };
        e.routes.clear();
        let (field, value, allowed) = match e.validate() {
            Err(RoadError::Parameter {
                field,
                value,
                allowed,
            }) => (field, value, allowed),
            other => panic!("expected a parameter error, got {other:?}"),
        };
        assert_eq!((field.as_str(), value.as_str()), ("routes", "0 tables"));
        assert_eq!(allowed, "1 to 100 [[network.routes]] tables");
    }

    #[test]
    fn route_names_match_the_built_network_for_every_template() {
        let specs = [
            "template = \"cross\"\narm_m = 20.0",
            "template = \"t-junction\"\nangle_deg = 60.0",
            "template = \"four-way\"",
            "template = \"roundabout\"\narms = 3",
            "template = \"lane-drop\"\nlanes = 3\nkept_lanes = 1",
            "template = \"on-ramp\"\nmain_lanes = 2\nramp_lanes = 2",
        ];
        for text in specs {
            let spec = parse(&format!("[network]\n{text}\n"));
            let (_, routes) = spec.build().unwrap();
            let built: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
            assert_eq!(built, spec.route_names(), "{text}");
            // What a run manifest carries round-trips.
            let json = serde_json::to_string(&spec).unwrap();
            assert_eq!(serde_json::from_str::<NetworkSpec>(&json).unwrap(), spec);
        }
        let spec = parse(JUNCTION);
        let json = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<NetworkSpec>(&json).unwrap(), spec);
    }

    #[test]
    fn template_parameters_default_and_reject_unknown_fields() {
        assert_eq!(
            parse("[network]\ntemplate = \"four-way\"\n"),
            NetworkSpec::FourWay(FourWay::default())
        );
        let e = toml::from_str::<Table>("[network]\ntemplate = \"roundabout\"\nlegs = 4\n");
        let m = e.unwrap_err().to_string();
        assert!(m.contains("unknown field `legs`"), "{m}");
        assert!(m.contains("`arms`"), "{m}");
    }
}
