//! The lane-drop template ([`LaneDrop`]).

use serde::{Deserialize, Serialize};

use crate::road::{RoadError, RoadNetwork, Route};

use super::builder::Builder;
use super::taper::{lane_point, Taper};
use super::validate::{count, range};
use super::LENGTH_MAX_M;

/// A road of `lanes` parallel lanes heading east whose rightmost lanes end
/// one after the other, each merging into its left neighbour, until
/// `kept_lanes` remain: a roadwork bottleneck.
///
/// Lanes are numbered from the left; lane 1 runs along y = 0 and lane `i`
/// 3.5 m further right (south) than lane `i − 1`, from x = 0. The rightmost
/// lane changes first: its lane change (a reverse curve of two arcs,
/// `taper_m` long) starts at x = `upstream_m` and ends on the lane to its
/// left, the merge point; each next lane to the left changes `spacing_m`
/// further on, after the traffic that merged into it. The road ends
/// `downstream_m` after the last merge point. A lane that ends carries its
/// traffic on: route `lane-4` of the default changes into lane 3, then with
/// lane 3's traffic into lane 2.
///
/// Routes `lane-1` … `lane-<lanes>`, one per lane, each starting at x = 0.
/// The conflicts are merges, one per pair of routes that end up in one
/// lane, at the merge point where the later of the two joins the other.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaneDrop {
    /// Lanes at the start; in `[2, 8]`; default 4.
    pub lanes: usize,
    /// Lanes that remain; in `[1, lanes − 1]`; default 2.
    pub kept_lanes: usize,
    /// Length (m) of road before the first lane change; in `[10, 5000]`;
    /// default 100.
    pub upstream_m: f64,
    /// Length (m) of each lane change, along the road; in `[10, 500]`;
    /// default 60 (a 3.5 m shift, 3.3° on average).
    pub taper_m: f64,
    /// Distance (m) between successive merge points; in
    /// `[taper_m + 10, 5000]`; default 100.
    pub spacing_m: f64,
    /// Length (m) of road after the last merge point; in `[10, 5000]`;
    /// default 100.
    pub downstream_m: f64,
}

impl Default for LaneDrop {
    fn default() -> Self {
        Self {
            lanes: 4,
            kept_lanes: 2,
            upstream_m: 100.0,
            taper_m: 60.0,
            spacing_m: 100.0,
            downstream_m: 100.0,
        }
    }
}

impl LaneDrop {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), RoadError> {
        count("lanes", self.lanes, 2, 8)?;
        count("kept_lanes", self.kept_lanes, 1, self.lanes - 1)?;
        range("upstream_m", self.upstream_m, 10.0, LENGTH_MAX_M, "")?;
        Taper {
            taper_m: self.taper_m,
            spacing_m: self.spacing_m,
            downstream_m: self.downstream_m,
        }
        .validate()
    }

    /// The route names, in index order.
    pub fn route_names(&self) -> Vec<String> {
        (1..=self.lanes).map(|i| format!("lane-{i}")).collect()
    }

    /// Builds the network and its routes.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        self.validate()?;
        let mut b = Builder::default();
        let mut labels = Vec::with_capacity(self.lanes);
        let mut starts = Vec::with_capacity(self.lanes);
        for i in 0..self.lanes {
            let label = format!("lane{}", i + 1);
            starts.push(b.node(format!("{label}_start"), lane_point(0.0, i))?);
            labels.push(label);
        }
        let taper = Taper {
            taper_m: self.taper_m,
            spacing_m: self.spacing_m,
            downstream_m: self.downstream_m,
        };
        let edges = taper.cascade(&mut b, &labels, &starts, self.kept_lanes, self.upstream_m)?;
        let routes = self
            .route_names()
            .iter()
            .zip(&edges)
            .map(|(name, e)| b.route(name, e))
            .collect::<Result<_, _>>()?;
        Ok((b.net, routes))
    }
}
