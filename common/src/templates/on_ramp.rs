//! The on-ramp template ([`OnRamp`]).

use std::f64::consts::FRAC_PI_2;

use serde::{Deserialize, Serialize};

use crate::road::{RoadError, RoadNetwork, Route};

use super::builder::Builder;
use super::geometry::{arc, unit};
use super::taper::{lane_point, Taper};
use super::validate::{count, range};
use super::{Vector, LANE_WIDTH_M, LENGTH_MAX_M};

/// A multi-lane on-ramp joining a multi-lane road on its right: the ramp's
/// lanes run beside the road for a while, then end one after the other,
/// each merging into its left neighbour, the last into the road's
/// rightmost lane.
///
/// The main road heads east from x = −`upstream_m`; its lane 1 (the
/// leftmost) runs along y = 0, each next lane 3.5 m to the right. The
/// ramp climbs from the south-west at `ramp_angle_deg` to the road: a
/// straight `ramp_m` long, then a bend (concentric arcs, `ramp_radius_m`
/// for ramp lane 1) that ends at the gore, x = 0, where the ramp's lanes
/// continue east beside the road's (ramp lane 1 next to main lane
/// `main_lanes`). After `parallel_m` the rightmost ramp lane changes into
/// the lane to its left (a reverse curve, `taper_m` long); each next lane
/// to the left follows `spacing_m` further on, as in [`LaneDrop`]. The road
/// ends `downstream_m` after the last merge point.
///
/// Routes `main-1` … `main-<main_lanes>`, then `ramp-1` …
/// `ramp-<ramp_lanes>`. The conflicts are merges: every ramp route merges
/// with the rightmost main lane, and ramp lanes merge with each other in
/// turn.
///
/// [`LaneDrop`]: super::LaneDrop
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnRamp {
    /// Lanes of the main road; in `[1, 6]`; default 4.
    pub main_lanes: usize,
    /// Lanes of the ramp; in `[1, 4]`; default 3.
    pub ramp_lanes: usize,
    /// Length (m) of the main road before the gore; in `[10, 5000]`;
    /// default 100.
    pub upstream_m: f64,
    /// Length (m) of the ramp's straight part, before its bend; in
    /// `[10, 5000]`; default 60.
    pub ramp_m: f64,
    /// Angle between the ramp's straight part and the road (degrees); in
    /// `[1, 45]`; default 10.
    pub ramp_angle_deg: f64,
    /// Radius (m) of the bend of ramp lane 1 (the outer one; the other
    /// lanes' bends are concentric and tighter); in
    /// `[3.5 (ramp_lanes − 1) + 10, 5000]`; default 200.
    pub ramp_radius_m: f64,
    /// Length (m) the ramp's lanes run beside the road after the gore
    /// before the first lane change; in `[5, 5000]`; default 20.
    pub parallel_m: f64,
    /// Length (m) of each lane change, along the road; in `[10, 500]`;
    /// default 60.
    pub taper_m: f64,
    /// Distance (m) between successive merge points; in
    /// `[taper_m + 10, 5000]`; default 100.
    pub spacing_m: f64,
    /// Length (m) of road after the last merge point; in `[10, 5000]`;
    /// default 100.
    pub downstream_m: f64,
}

impl Default for OnRamp {
    fn default() -> Self {
        Self {
            main_lanes: 4,
            ramp_lanes: 3,
            upstream_m: 100.0,
            ramp_m: 60.0,
            ramp_angle_deg: 10.0,
            ramp_radius_m: 200.0,
            parallel_m: 20.0,
            taper_m: 60.0,
            spacing_m: 100.0,
            downstream_m: 100.0,
        }
    }
}

impl OnRamp {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), RoadError> {
        count("main_lanes", self.main_lanes, 1, 6)?;
        count("ramp_lanes", self.ramp_lanes, 1, 4)?;
        range("upstream_m", self.upstream_m, 10.0, LENGTH_MAX_M, "")?;
        range("ramp_m", self.ramp_m, 10.0, LENGTH_MAX_M, "")?;
        range("ramp_angle_deg", self.ramp_angle_deg, 1.0, 45.0, "")?;
        let tightest = LANE_WIDTH_M * (self.ramp_lanes - 1) as f64 + 10.0;
        let why = format!(
            " (ramp lane {} bends {} m tighter, and no bend is tighter than 10 m)",
            self.ramp_lanes,
            LANE_WIDTH_M * (self.ramp_lanes - 1) as f64
        );
        range(
            "ramp_radius_m",
            self.ramp_radius_m,
            tightest,
            LENGTH_MAX_M,
            &why,
        )?;
        range("parallel_m", self.parallel_m, 5.0, LENGTH_MAX_M, "")?;
        Taper {
            taper_m: self.taper_m,
            spacing_m: self.spacing_m,
            downstream_m: self.downstream_m,
        }
        .validate()
    }

    /// The route names, in index order.
    pub fn route_names(&self) -> Vec<String> {
        let main = (1..=self.main_lanes).map(|i| format!("main-{i}"));
        main.chain((1..=self.ramp_lanes).map(|j| format!("ramp-{j}")))
            .collect()
    }

    /// Builds the network and its routes.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        self.validate()?;
        let mut b = Builder::default();
        let lanes = self.main_lanes + self.ramp_lanes;
        let mut labels = Vec::with_capacity(lanes);
        let mut starts = Vec::with_capacity(lanes);
        let mut ramp_edges = Vec::with_capacity(self.ramp_lanes);
        for i in 0..self.main_lanes {
            let label = format!("main{}", i + 1);
            starts.push(b.node(format!("{label}_start"), lane_point(-self.upstream_m, i))?);
            labels.push(label);
        }
        // The bends are concentric about a centre below the gore.
        let psi = self.ramp_angle_deg.to_radians();
        let centre = lane_point(0.0, self.main_lanes) - Vector::new(0.0, self.ramp_radius_m);
        for j in 0..self.ramp_lanes {
            let label = format!("ramp{}", j + 1);
            let radius = self.ramp_radius_m - LANE_WIDTH_M * j as f64;
            let gore = lane_point(0.0, self.main_lanes + j);
            let bend_start = centre + unit(FRAC_PI_2 + psi) * radius;
            let far = bend_start - unit(psi) * self.ramp_m;
            let far = b.node(format!("{label}_far"), far)?;
            let bend = b.node(format!("{label}_bend"), bend_start)?;
            let gore = b.node(format!("{label}_gore"), gore)?;
            let straight = b.line(&format!("{label}_in"), far, bend)?;
            let pts = arc(centre, radius, FRAC_PI_2 + psi, -psi);
            let curve = b.edge(&format!("{label}_bend"), bend, gore, pts)?;
            ramp_edges.push([straight, curve]);
            starts.push(gore);
            labels.push(label);
        }
        let taper = Taper {
            taper_m: self.taper_m,
            spacing_m: self.spacing_m,
            downstream_m: self.downstream_m,
        };
        let mut edges =
            taper.cascade(&mut b, &labels, &starts, self.main_lanes, self.parallel_m)?;
        for (j, prefix) in ramp_edges.into_iter().enumerate() {
            edges[self.main_lanes + j].splice(0..0, prefix);
        }
        let routes = self
            .route_names()
            .iter()
            .zip(&edges)
            .map(|(name, e)| b.route(name, e))
            .collect::<Result<_, _>>()?;
        Ok((b.net, routes))
    }
}
