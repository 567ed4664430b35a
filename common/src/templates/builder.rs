//! A network under construction, as the templates build it.

use crate::road::{NodeId, Point, Polyline, RoadError, RoadNetwork, Route};

/// A node and its position (m).
pub(super) type Anchor = (NodeId, Point);

/// A network under construction.
#[derive(Debug, Default)]
pub(super) struct Builder {
    pub(super) net: RoadNetwork,
}

impl Builder {
    pub(super) fn node(&mut self, name: String, position: Point) -> Result<Anchor, RoadError> {
        Ok((self.net.add_node(name, position)?, position))
    }

    /// Adds the edge `name` along `points` (its ends included); returns
    /// the name.
    pub(super) fn edge(
        &mut self,
        name: &str,
        from: Anchor,
        to: Anchor,
        points: Vec<Point>,
    ) -> Result<String, RoadError> {
        self.net
            .add_edge(name, from.0, to.0, Polyline::new(points)?)?;
        Ok(name.to_owned())
    }

    pub(super) fn line(
        &mut self,
        name: &str,
        from: Anchor,
        to: Anchor,
    ) -> Result<String, RoadError> {
        self.edge(name, from, to, vec![from.1, to.1])
    }

    pub(super) fn route(&self, name: &str, edges: &[String]) -> Result<Route, RoadError> {
        let edges: Vec<&str> = edges.iter().map(String::as_str).collect();
        self.net.route(name, &edges)
    }
}
