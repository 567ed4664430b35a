//! The directed graph of lanes ([`RoadNetwork`]) and the routes through it.

use std::collections::HashMap;

use super::{Point, Polyline, RoadError, TOLERANCE_M};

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
