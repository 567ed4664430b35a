//! The street grid template ([`Grid`]): `rows` × `cols` four-way
//! junctions of two-way streets, every one unsignalized.

use std::collections::BTreeMap;
use std::f64::consts::FRAC_PI_2;

use serde::{Deserialize, Serialize};

use crate::road::{Point, RoadError, RoadNetwork, Route, LANE_OFFSET_M};

use super::builder::{Anchor, Builder};
use super::geometry::{right_of, turn, unit};
use super::junction::corner_stop;
use super::validate::{arm_length, count, param, range};
use super::{Vector, MIN_APPROACH_M};

/// A street grid: `rows` streets running east–west and `cols` running
/// north–south, crossing at `rows · cols` four-way junctions `block_m`
/// apart, one lane each way, every stop line `3.5 + corner_radius_m` m
/// from its junction's centre (as [`super::FourWay`]'s). The outer streets
/// run on `arm_m` beyond the outer junctions.
///
/// Routes enter at the grid's edge, on every street from both ends, and
/// cross it: per entry, `through` (straight across every junction of its
/// street), `left` and `right` (straight up to the `turn_at`-th junction
/// on the way, turning there, then straight across every junction of the
/// cross street to the edge). Named `<side><i>-<movement>` after the side
/// the route comes *from* and the street, numbered from 1 from the north
/// (east–west streets) or the west (north–south streets): `west2-left`
/// enters the second street from the north at its west end. In index
/// order: the sides `north`, `east`, `south`, `west`, each street in turn,
/// each `left`, `through`, `right`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Grid {
    /// Streets running east–west (rows of junctions); in `[1, 8]`;
    /// default 4.
    pub rows: usize,
    /// Streets running north–south (columns of junctions); in `[1, 8]`;
    /// default 4.
    pub cols: usize,
    /// Distance (m) between neighbouring junctions' centres; default 60;
    /// at least twice the stop line's distance plus 10 m, at most 5000.
    pub block_m: f64,
    /// Length (m) of the outer streets beyond the outer junctions' centres;
    /// default 40; at least 10 m beyond the stop line, at most 5000.
    pub arm_m: f64,
    /// Radius of the kerb at each corner (m); in `[0, 30]`; default 4.5.
    pub corner_radius_m: f64,
    /// At which junction on its way (from 1) a turning route turns; in
    /// `[1, min(rows, cols)]`; default 2.
    pub turn_at: usize,
}

impl Default for Grid {
    fn default() -> Self {
        Self {
            rows: 4,
            cols: 4,
            block_m: 60.0,
            arm_m: 40.0,
            corner_radius_m: 4.5,
            turn_at: 2,
        }
    }
}

/// Compass headings, clockwise from north (the direction of travel).
const SIDES: [&str; 4] = ["north", "east", "south", "west"];

/// The unit vector of heading `h` (0 north, 1 east, 2 south, 3 west).
fn dir(h: usize) -> Vector {
    unit(FRAC_PI_2 - FRAC_PI_2 * h as f64)
}

/// The heading after a movement from heading `h`.
fn after(h: usize, movement: &str) -> usize {
    match movement {
        "left" => (h + 3) % 4,
        "right" => (h + 1) % 4,
        _ => h,
    }
}

/// A junction of the grid: row (from the north) and column (from the west).
type At = (usize, usize);

impl Grid {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), RoadError> {
        count("rows", self.rows, 1, 8)?;
        count("cols", self.cols, 1, 8)?;
        range("corner_radius_m", self.corner_radius_m, 0.0, 30.0, "")?;
        let stop = self.stop_m();
        arm_length(self.arm_m, stop)?;
        if self.rows.max(self.cols) > 1 {
            let lo = ((2.0 * stop + MIN_APPROACH_M) * 100.0).ceil() / 100.0;
            range(
                "block_m",
                self.block_m,
                lo,
                super::LENGTH_MAX_M,
                &format!(
                    " (two stop lines {stop:.2} m from their junctions, and at least \
                     {MIN_APPROACH_M} m of street between)"
                ),
            )?;
        }
        let most = self.rows.min(self.cols);
        if !(1..=most).contains(&self.turn_at) {
            return Err(param(
                "turn_at",
                self.turn_at,
                format!("[1, {most}] (the junctions on the shorter street)"),
            ));
        }
        Ok(())
    }

    /// Distance (m) of every stop line from its junction's centre.
    pub fn stop_m(&self) -> f64 {
        corner_stop(FRAC_PI_2, self.corner_radius_m)
    }

    /// Every route: the heading it enters with, its street and movement,
    /// in index order.
    fn entries(&self) -> Vec<(usize, usize, &'static str)> {
        let mut out = Vec::new();
        for side in 0..4 {
            // from the north side a route heads south, and so on
            let h = (side + 2) % 4;
            let streets = if h % 2 == 0 { self.cols } else { self.rows };
            for street in 0..streets {
                for movement in ["left", "through", "right"] {
                    out.push((h, street, movement));
                }
            }
        }
        out
    }

    /// The route names, in index order.
    pub fn route_names(&self) -> Vec<String> {
        self.entries()
            .into_iter()
            .map(|(h, street, movement)| format!("{}{}-{movement}", SIDES[(h + 2) % 4], street + 1))
            .collect()
    }

    /// The junctions a vehicle heading `h` meets on street `street`, from
    /// the edge on, and the one it leaves the grid after.
    fn along(&self, h: usize, street: usize) -> Vec<At> {
        let (rows, cols) = (self.rows, self.cols);
        match h {
            0 => (0..rows).rev().map(|r| (r, street)).collect(),
            1 => (0..cols).map(|c| (street, c)).collect(),
            2 => (0..rows).map(|r| (r, street)).collect(),
            _ => (0..cols).rev().map(|c| (street, c)).collect(),
        }
    }

    /// The junction's centre.
    fn centre(&self, (r, c): At) -> Point {
        Point::new(c as f64 * self.block_m, -(r as f64) * self.block_m)
    }

    /// The neighbour of a junction in heading `h`, if inside the grid.
    fn next(&self, (r, c): At, h: usize) -> Option<At> {
        match h {
            0 => r.checked_sub(1).map(|r| (r, c)),
            1 => (c + 1 < self.cols).then_some((r, c + 1)),
            2 => (r + 1 < self.rows).then_some((r + 1, c)),
            _ => c.checked_sub(1).map(|c| (r, c)),
        }
    }

    /// Builds the network and its routes.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        self.validate()?;
        let mut g = GridBuilder {
            grid: *self,
            b: Builder::default(),
            nodes: BTreeMap::new(),
            edges: BTreeMap::new(),
        };
        let names = self.route_names();
        let mut routes = Vec::with_capacity(names.len());
        for ((h, street, movement), name) in self.entries().into_iter().zip(names) {
            let mut edges = Vec::new();
            let mut at = self.along(h, street)[0];
            // into the grid, on the arm it comes from
            edges.push(g.entry(at, h)?);
            let mut heading = h;
            let mut k = 1;
            loop {
                let out = if movement != "through" && k == self.turn_at {
                    after(heading, movement)
                } else {
                    heading
                };
                edges.push(g.movement(at, heading, out)?);
                heading = out;
                match self.next(at, heading) {
                    Some(to) => {
                        edges.push(g.street(at, heading, to)?);
                        at = to;
                        k += 1;
                    }
                    None => {
                        edges.push(g.exit(at, heading)?);
                        break;
                    }
                }
            }
            routes.push(g.b.route(&name, &edges)?);
        }
        Ok((g.b.net, routes))
    }
}

/// The network as it is built: every node and edge made once, when a
/// route first needs it.
struct GridBuilder {
    grid: Grid,
    b: Builder,
    nodes: BTreeMap<String, Anchor>,
    edges: BTreeMap<String, String>,
}

impl GridBuilder {
    fn node(&mut self, name: String, at: Point) -> Result<Anchor, RoadError> {
        if let Some(&n) = self.nodes.get(&name) {
            return Ok(n);
        }
        let n = self.b.node(name.clone(), at)?;
        self.nodes.insert(name, n);
        Ok(n)
    }

    /// The stop line of the lane into junction `j` from its arm `a`
    /// (the arm pointing heading `a` from the centre).
    fn stop(&mut self, j: At, a: usize) -> Result<Anchor, RoadError> {
        let d = dir(a);
        let at = self.grid.centre(j) + d * self.grid.stop_m() + right_of(-d) * LANE_OFFSET_M;
        self.node(format!("j{}.{}-{}-stop", j.0 + 1, j.1 + 1, SIDES[a]), at)
    }

    /// Where the lane out of junction `j` along its arm `a` starts.
    fn out(&mut self, j: At, a: usize) -> Result<Anchor, RoadError> {
        let d = dir(a);
        let at = self.grid.centre(j) + d * self.grid.stop_m() + right_of(d) * LANE_OFFSET_M;
        self.node(format!("j{}.{}-{}-out", j.0 + 1, j.1 + 1, SIDES[a]), at)
    }

    fn edge(
        &mut self,
        name: String,
        from: Anchor,
        to: Anchor,
        points: Vec<Point>,
    ) -> Result<String, RoadError> {
        if let Some(e) = self.edges.get(&name) {
            return Ok(e.clone());
        }
        let e = self.b.edge(&name, from, to, points)?;
        self.edges.insert(name, e.clone());
        Ok(e)
    }

    /// Into junction `j` heading `h`, from the grid's edge.
    fn entry(&mut self, j: At, h: usize) -> Result<String, RoadError> {
        let a = (h + 2) % 4;
        let d = dir(a);
        let far = self.grid.centre(j) + d * self.grid.arm_m + right_of(-d) * LANE_OFFSET_M;
        let start = self.node(format!("j{}.{}-{}-start", j.0 + 1, j.1 + 1, SIDES[a]), far)?;
        let stop = self.stop(j, a)?;
        let name = format!("j{}.{}-{}-in", j.0 + 1, j.1 + 1, SIDES[a]);
        self.edge(name, start, stop, vec![start.1, stop.1])
    }

    /// Out of junction `j` heading `h`, to the grid's edge.
    fn exit(&mut self, j: At, h: usize) -> Result<String, RoadError> {
        let d = dir(h);
        let far = self.grid.centre(j) + d * self.grid.arm_m + right_of(d) * LANE_OFFSET_M;
        let start = self.out(j, h)?;
        let end = self.node(format!("j{}.{}-{}-end", j.0 + 1, j.1 + 1, SIDES[h]), far)?;
        let name = format!("j{}.{}-{}-exit", j.0 + 1, j.1 + 1, SIDES[h]);
        self.edge(name, start, end, vec![start.1, end.1])
    }

    /// Across junction `j`, arriving heading `h` and leaving heading `out`.
    fn movement(&mut self, j: At, h: usize, out: usize) -> Result<String, RoadError> {
        let a = (h + 2) % 4;
        let (stop, exit) = (self.stop(j, a)?, self.out(j, out)?);
        let name = format!("j{}.{}-{}-{}", j.0 + 1, j.1 + 1, SIDES[a], SIDES[out]);
        let Some(points) = turn(stop.1, dir(h), exit.1, dir(out)) else {
            // right angles and the corner radius's range keep every turn
            // possible; this guards the geometry, not the input
            return Err(param(
                "corner_radius_m",
                self.grid.corner_radius_m,
                format!("a radius at which `{name}` has a turning path"),
            ));
        };
        self.edge(name, stop, exit, points)
    }

    /// Along the street from junction `j` heading `h` to the next one, `to`.
    fn street(&mut self, j: At, h: usize, to: At) -> Result<String, RoadError> {
        let start = self.out(j, h)?;
        let stop = self.stop(to, (h + 2) % 4)?;
        let name = format!("j{}.{}-{}-street", j.0 + 1, j.1 + 1, SIDES[h]);
        self.edge(name, start, stop, vec![start.1, stop.1])
    }
}
