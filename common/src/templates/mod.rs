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

use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::fmt::Display;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::road::{NodeId, Point, Polyline, RoadError, RoadNetwork, Route, LANE_OFFSET_M};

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

/// A T-junction: a straight two-way main road (east and west arms) and a
/// two-way stem on its south side, meeting it at `angle_deg`.
///
/// The stem points away from the centre at `angle_deg` clockwise from east:
/// 90 is a right angle (the stem points south); less puts the stem towards
/// the east arm. Every arm has one lane each way. Each arm's stop line is
/// where the kerbs' corner curves (radius `corner_radius_m`) end: at
/// `(3.5 + corner_radius_m) / tan(γ/2)` m from the centre for the corner of
/// angle `γ` beside it (the larger of the two for the stem), but never less
/// than 3.5 m. At a right angle with the default radius every stop line is
/// 8 m from the centre.
///
/// Routes: `east-through`, `east-left` (east arm into the stem),
/// `west-through`, `west-right` (west arm into the stem), `stem-left`
/// (to the west), `stem-right` (to the east). A turn is a circular arc
/// tangent to the approach lane and to the exit lane, joined by a straight
/// piece on the longer side.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TJunction {
    /// Length of each arm from the junction's centre (m); default 40; at
    /// least 10 m beyond the arm's stop line, at most 5000.
    pub arm_m: f64,
    /// Angle between the east arm and the stem (degrees); in `[30, 150]`;
    /// default 90 (a right angle).
    pub angle_deg: f64,
    /// Radius of the kerb at each corner (m); in `[0, 30]`; default 4.5.
    pub corner_radius_m: f64,
}

impl Default for TJunction {
    fn default() -> Self {
        Self {
            arm_m: 40.0,
            angle_deg: 90.0,
            corner_radius_m: 4.5,
        }
    }
}

/// The T-junction's movements: (from arm, to arm, name), arms being east,
/// west, stem.
const T_MOVEMENTS: [Movement; 6] = [
    Movement(0, 1, "through"),
    Movement(0, 2, "left"),
    Movement(1, 0, "through"),
    Movement(1, 2, "right"),
    Movement(2, 1, "left"),
    Movement(2, 0, "right"),
];
const T_ARMS: [&str; 3] = ["east", "west", "stem"];

impl TJunction {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), RoadError> {
        range("angle_deg", self.angle_deg, 30.0, 150.0, "")?;
        range("corner_radius_m", self.corner_radius_m, 0.0, 30.0, "")?;
        let stop = self.stop_distances().into_iter().fold(0.0, f64::max);
        arm_length(self.arm_m, stop)
    }

    /// The route names, in index order.
    pub fn route_names(&self) -> Vec<String> {
        movement_names(&T_ARMS, &T_MOVEMENTS)
    }

    /// Distances (m) of the east, west and stem arms' stop lines from the
    /// centre.
    pub fn stop_distances(&self) -> [f64; 3] {
        let theta = self.angle_deg.to_radians();
        let east = corner_stop(theta, self.corner_radius_m);
        let west = corner_stop(PI - theta, self.corner_radius_m);
        [east, west, east.max(west)]
    }

    /// Builds the network and its routes.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        self.validate()?;
        let [e, w, s] = self.stop_distances();
        let arms = [
            Arm::new(T_ARMS[0], 0.0, e),
            Arm::new(T_ARMS[1], PI, w),
            Arm::new(T_ARMS[2], -self.angle_deg.to_radians(), s),
        ];
        junction(&arms, self.arm_m, &T_MOVEMENTS)
    }
}

/// A four-way junction of two straight two-way roads crossing at right
/// angles, with left, through and right movements from every arm.
///
/// Arms point north, east, south and west, one lane each way; every stop
/// line is `3.5 + corner_radius_m` m from the centre (8 m by default). A
/// turn is a quarter circle tangent to the approach and exit lanes: radius
/// `corner_radius_m + 1.75` to the right, `corner_radius_m + 5.25` to the
/// left. Through movements are straight.
///
/// Routes, in order: for the arms north, east, south, west,
/// `<arm>-left`, `<arm>-through`, `<arm>-right`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FourWay {
    /// Length of each arm from the centre (m); default 40; at least 10 m
    /// beyond the stop line, at most 5000.
    pub arm_m: f64,
    /// Radius of the kerb at each corner (m); in `[0, 30]`; default 4.5.
    /// Below about 0.7 m the two opposing left turns cross each other.
    pub corner_radius_m: f64,
}

impl Default for FourWay {
    fn default() -> Self {
        Self {
            arm_m: 40.0,
            corner_radius_m: 4.5,
        }
    }
}

const FOUR_ARMS: [&str; 4] = ["north", "east", "south", "west"];

/// Left, through and right from every arm (arms in compass order, so the
/// arm to an approach's left is the next one).
const FOUR_MOVEMENTS: [Movement; 12] = {
    let mut m = [Movement(0, 0, ""); 12];
    let mut k = 0;
    while k < 4 {
        m[3 * k] = Movement(k, (k + 1) % 4, "left");
        m[3 * k + 1] = Movement(k, (k + 2) % 4, "through");
        m[3 * k + 2] = Movement(k, (k + 3) % 4, "right");
        k += 1;
    }
    m
};

impl FourWay {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), RoadError> {
        range("corner_radius_m", self.corner_radius_m, 0.0, 30.0, "")?;
        arm_length(self.arm_m, self.stop_m())
    }

    /// The route names, in index order.
    pub fn route_names(&self) -> Vec<String> {
        movement_names(&FOUR_ARMS, &FOUR_MOVEMENTS)
    }

    /// Distance (m) of every stop line from the centre.
    pub fn stop_m(&self) -> f64 {
        corner_stop(FRAC_PI_2, self.corner_radius_m)
    }

    /// Builds the network and its routes.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        self.validate()?;
        let stop = self.stop_m();
        let arms: Vec<Arm> = FOUR_ARMS
            .iter()
            .enumerate()
            .map(|(k, name)| Arm::new(name, FRAC_PI_2 - FRAC_PI_2 * k as f64, stop))
            .collect();
        junction(&arms, self.arm_m, &FOUR_MOVEMENTS)
    }
}

/// A single-lane roundabout: a circulating lane (counter-clockwise) with
/// `arms` two-way arms evenly spaced round it.
///
/// Arm 1 points south, the others follow counter-clockwise (for four arms:
/// south, east, north, west). An arm's entry lane leaves the arm on a curve
/// of radius `entry_radius_m` that meets the ring tangentially: the entry is
/// a merge onto the ring. Its exit lane leaves the ring the same way on a
/// curve of radius `exit_radius_m` (a diverge). On every arm the exit comes
/// before the entry in the circulating direction, so a vehicle going round
/// passes an arm's exit, then its entry.
///
/// Routes `arm<i>-to-arm<j>` for every arm `i` and every other arm `j`, in
/// the order of the exits from `i` (first exit first); no U-turns. Two
/// routes from one arm share their entry lane. The conflicts are merges:
/// a route entering the ring merges with every route already circulating
/// past its entry; nothing crosses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Roundabout {
    /// Number of arms; in `[3, 8]`, and no more than fit round the ring
    /// with these radii; default 4.
    pub arms: usize,
    /// Radius of the circulating lane's centre line (m); in `[5, 100]`;
    /// default 15 (an inscribed circle of about 34 m, a common single-lane
    /// roundabout).
    pub radius_m: f64,
    /// Length of each arm from the centre (m); default 60; its straight
    /// approach must be at least 10 m long; at most 5000.
    pub arm_m: f64,
    /// Radius of the entry curves (m); in `[2, 200]`; default 12.
    pub entry_radius_m: f64,
    /// Radius of the exit curves (m); in `[2, 200]`; default 15.
    pub exit_radius_m: f64,
}

impl Default for Roundabout {
    fn default() -> Self {
        Self {
            arms: 4,
            radius_m: 15.0,
            arm_m: 60.0,
            entry_radius_m: 12.0,
            exit_radius_m: 15.0,
        }
    }
}

/// Where one arm's entry and exit curves meet its lanes and the ring, in
/// the arm's own frame (the arm along +x from the centre).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmCurves {
    /// Distance (m) from the centre, along the arm, at which the entry
    /// curve leaves the entry lane.
    pub entry_x_m: f64,
    /// Angle (rad) from the arm's axis, counter-clockwise, of the point
    /// where the entry merges onto the ring.
    pub entry_angle_rad: f64,
    /// Distance (m) along the arm at which the exit curve joins the exit
    /// lane.
    pub exit_x_m: f64,
    /// Angle (rad) from the arm's axis, clockwise, of the point where the
    /// exit leaves the ring.
    pub exit_angle_rad: f64,
}

impl Roundabout {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), RoadError> {
        range("radius_m", self.radius_m, 5.0, 100.0, "")?;
        range("entry_radius_m", self.entry_radius_m, 2.0, 200.0, "")?;
        range("exit_radius_m", self.exit_radius_m, 2.0, 200.0, "")?;
        let c = self.curves();
        let per_arm = c.entry_angle_rad + c.exit_angle_rad + MIN_RING_GAP_M / self.radius_m;
        // Truncation is the point: whole arms that fit.
        let fit = (TAU / per_arm).floor() as usize;
        if !(3..=8).contains(&self.arms) || self.arms > fit {
            let why = format!(
                "; with radius_m = {}, entry_radius_m = {} and exit_radius_m = {} each arm \
                 needs {:.1}° of the ring, so at most {fit} fit",
                self.radius_m,
                self.entry_radius_m,
                self.exit_radius_m,
                per_arm.to_degrees()
            );
            return Err(param("arms", self.arms, format!("[3, 8]{why}")));
        }
        arm_length(self.arm_m, c.entry_x_m.max(c.exit_x_m))
    }

    /// The route names, in index order.
    pub fn route_names(&self) -> Vec<String> {
        let n = self.arms;
        (0..n)
            .flat_map(|i| (1..n).map(move |k| format!("arm{}-to-arm{}", i + 1, (i + k) % n + 1)))
            .collect()
    }

    /// Where the entry and exit curves meet the lanes and the ring.
    pub fn curves(&self) -> ArmCurves {
        // A curve of radius `rc` tangent to a lane `LANE_OFFSET_M` off the
        // arm's axis and externally tangent to the ring: its centre is
        // `rc + LANE_OFFSET_M` off the axis and `radius_m + rc` from the
        // ring's centre.
        let tangent = |rc: f64| {
            let off = LANE_OFFSET_M + rc;
            let x = ((self.radius_m + rc).powi(2) - off * off).sqrt();
            (x, off.atan2(x))
        };
        let (entry_x_m, entry_angle_rad) = tangent(self.entry_radius_m);
        let (exit_x_m, exit_angle_rad) = tangent(self.exit_radius_m);
        ArmCurves {
            entry_x_m,
            entry_angle_rad,
            exit_x_m,
            exit_angle_rad,
        }
    }

    /// The direction (rad from east) of arm `k` (0-based).
    pub fn arm_angle(&self, k: usize) -> f64 {
        -FRAC_PI_2 + TAU * k as f64 / self.arms as f64
    }

    /// Builds the network and its routes.
    pub fn build(&self) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
        self.validate()?;
        let n = self.arms;
        let (r, off) = (self.radius_m, LANE_OFFSET_M);
        let c = self.curves();
        let (re, rx) = (self.entry_radius_m, self.exit_radius_m);
        let mut b = Builder::default();
        let ring = |a: f64| Point::origin() + unit(a) * r;
        // Per arm: its merge and diverge nodes on the ring.
        let mut merges = Vec::with_capacity(n);
        let mut diverges = Vec::with_capacity(n);
        for k in 0..n {
            let name = format!("arm{}", k + 1);
            let alpha = self.arm_angle(k);
            let at = |x: f64, y: f64| Point::origin() + rotate(Vector::new(x, y), alpha);
            let in_end = b.node(format!("{name}_in_end"), at(self.arm_m, off))?;
            let entry = b.node(format!("{name}_entry"), at(c.entry_x_m, off))?;
            let merge = b.node(format!("{name}_merge"), ring(alpha + c.entry_angle_rad))?;
            let diverge = b.node(format!("{name}_diverge"), ring(alpha - c.exit_angle_rad))?;
            let exit = b.node(format!("{name}_exit"), at(c.exit_x_m, -off))?;
            let out_end = b.node(format!("{name}_out_end"), at(self.arm_m, -off))?;
            b.line(&format!("{name}_in"), in_end, entry)?;
            // The entry curve turns clockwise from below its centre to the
            // ring; the exit curve clockwise from the ring to above its
            // centre.
            let entry_centre = at(c.entry_x_m, off + re);
            let a0 = -FRAC_PI_2 + alpha;
            let pts = arc(entry_centre, re, a0, c.entry_angle_rad - FRAC_PI_2);
            b.edge(&format!("{name}_entry"), entry, merge, pts)?;
            let exit_centre = at(c.exit_x_m, -off - rx);
            let a0 = PI - c.exit_angle_rad + alpha;
            let pts = arc(exit_centre, rx, a0, c.exit_angle_rad - FRAC_PI_2);
            b.edge(&format!("{name}_exit"), diverge, exit, pts)?;
            b.line(&format!("{name}_out"), exit, out_end)?;
            merges.push(merge);
            diverges.push(diverge);
        }
        for k in 0..n {
            let alpha = self.arm_angle(k);
            let (from, to) = (alpha - c.exit_angle_rad, alpha + c.entry_angle_rad);
            let pts = arc(Point::origin(), r, from, to - from);
            b.edge(&format!("ring{}", k + 1), diverges[k], merges[k], pts)?;
            let next = (k + 1) % n;
            let to = alpha + TAU / n as f64 - c.exit_angle_rad;
            let pts = arc(
                Point::origin(),
                r,
                alpha + c.entry_angle_rad,
                to - alpha - c.entry_angle_rad,
            );
            let name = format!("ring{}_{}", k + 1, next + 1);
            b.edge(&name, merges[k], diverges[next], pts)?;
        }
        let names = self.route_names();
        let mut routes = Vec::with_capacity(names.len());
        // Route `from → from + steps`, in the order of `route_names`.
        let movements = (0..n).flat_map(|from| (1..n).map(move |steps| (from, steps)));
        for ((from, steps), name) in movements.zip(names) {
            let mut edges = vec![
                format!("arm{}_in", from + 1),
                format!("arm{}_entry", from + 1),
            ];
            for s in 0..steps {
                let k = (from + s) % n;
                if s > 0 {
                    edges.push(format!("ring{}", k + 1));
                }
                edges.push(format!("ring{}_{}", k + 1, (k + 1) % n + 1));
            }
            let to = (from + steps) % n + 1;
            edges.push(format!("arm{to}_exit"));
            edges.push(format!("arm{to}_out"));
            routes.push(b.route(&name, &edges)?);
        }
        Ok((b.net, routes))
    }
}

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

/// Where lane `i` (0-based, lane 1 = 0) runs at `x` (m): y = −3.5 i.
fn lane_point(x: f64, i: usize) -> Point {
    Point::new(x, -LANE_WIDTH_M * i as f64)
}

/// The lane changes shared by [`LaneDrop`] and [`OnRamp`].
#[derive(Clone, Copy, Debug)]
struct Taper {
    taper_m: f64,
    spacing_m: f64,
    downstream_m: f64,
}

impl Taper {
    fn validate(&self) -> Result<(), RoadError> {
        range("taper_m", self.taper_m, 10.0, 500.0, "")?;
        let why = format!(" = [taper_m + {MIN_WEAVE_M}, {LENGTH_MAX_M}]");
        let lo = self.taper_m + MIN_WEAVE_M;
        range("spacing_m", self.spacing_m, lo, LENGTH_MAX_M, &why)?;
        range("downstream_m", self.downstream_m, 10.0, LENGTH_MAX_M, "")
    }

    /// Parallel lanes heading east from `starts` (lane 1 first), named
    /// after `labels`: the first `kept` run to the road's end; each other
    /// one ends in a lane change into its left neighbour, the rightmost
    /// first, its change starting at x = `first_x`. Returns per lane the
    /// edges from its start to the road's end.
    ///
    /// Lane `i`'s nodes: `<label>_start` (given), `<label>_join` where the
    /// lane to its right changes into it, and `<label>_leave` where it
    /// changes out (or `<label>_end`). Its edges: `<label>_1` up to the
    /// join (or all the way), `<label>_2` after it, `<label>_merge` the
    /// lane change.
    fn cascade(
        &self,
        b: &mut Builder,
        labels: &[String],
        starts: &[Anchor],
        kept: usize,
        first_x: f64,
    ) -> Result<Vec<Vec<String>>, RoadError> {
        let n = starts.len();
        // Where lane `i`'s change ends on lane `i - 1`.
        let merge_x = |i: usize| first_x + self.taper_m + (n - 1 - i) as f64 * self.spacing_m;
        let end_x = merge_x(kept) + self.downstream_m;
        struct Lane {
            join: Option<Anchor>,
            last: Anchor,
            up: String,
            down: Option<String>,
            merge: Option<String>,
        }
        let mut lanes: Vec<Lane> = Vec::with_capacity(n);
        for (i, (label, &start)) in labels.iter().zip(starts).enumerate() {
            let y = start.1.y;
            let join = if i + 1 < n && i + 1 >= kept {
                Some(b.node(format!("{label}_join"), Point::new(merge_x(i + 1), y))?)
            } else {
                None
            };
            let last = if i >= kept {
                b.node(
                    format!("{label}_leave"),
                    Point::new(merge_x(i) - self.taper_m, y),
                )?
            } else {
                b.node(format!("{label}_end"), Point::new(end_x, y))?
            };
            let (up, down) = match join {
                Some(j) => (
                    b.line(&format!("{label}_1"), start, j)?,
                    Some(b.line(&format!("{label}_2"), j, last)?),
                ),
                None => (b.line(&format!("{label}_1"), start, last)?, None),
            };
            lanes.push(Lane {
                join,
                last,
                up,
                down,
                merge: None,
            });
        }
        for i in kept.max(1)..n {
            if let Some(to) = lanes[i - 1].join {
                let from = lanes[i].last;
                let pts = lane_change(from.1, to.1, Vector::x());
                lanes[i].merge = Some(b.edge(&format!("{}_merge", labels[i]), from, to, pts)?);
            }
        }
        Ok((0..n)
            .map(|i| {
                let mut edges = vec![lanes[i].up.clone()];
                edges.extend(lanes[i].down.clone());
                let mut cur = i;
                while let (Some(m), true) = (&lanes[cur].merge, cur > 0) {
                    edges.push(m.clone());
                    cur -= 1;
                    edges.extend(lanes[cur].down.clone());
                }
                edges
            })
            .collect())
    }
}

/// One movement of a junction: from arm, to arm, its name.
#[derive(Clone, Copy, Debug)]
struct Movement(usize, usize, &'static str);

fn movement_names(arms: &[&str], movements: &[Movement]) -> Vec<String> {
    movements
        .iter()
        .map(|m| format!("{}-{}", arms[m.0], m.2))
        .collect()
}

/// A two-way arm of a junction: its outward direction and stop line.
#[derive(Clone, Copy, Debug)]
struct Arm {
    name: &'static str,
    /// Unit vector from the centre outwards.
    dir: Vector,
    /// Distance (m) of its stop line (and of its exit lane's start) from
    /// the centre.
    stop_m: f64,
}

impl Arm {
    fn new(name: &'static str, angle: f64, stop_m: f64) -> Self {
        Self {
            name,
            dir: unit(angle),
            stop_m,
        }
    }
}

/// The distance (m) from a junction's centre of the stop line of an arm
/// beside a corner of angle `gamma` (rad) with kerb radius `corner_m`:
/// where the kerb's arc meets the arm's kerb line, or 3.5 m at least.
fn corner_stop(gamma: f64, corner_m: f64) -> f64 {
    ((LANE_WIDTH_M + corner_m) / (gamma / 2.0).tan()).max(LANE_WIDTH_M)
}

/// A junction of two-way arms radiating from the origin, one lane each way
/// (inbound lane on the right of the inbound direction), and the movements
/// between them. Per arm: edges `<arm>_in` (the inbound lane, from the
/// arm's end to its stop line) and `<arm>_out`; per movement an edge
/// `<from>_<movement>` across the junction. Routes `<from>-<movement>`,
/// in `movements`' order.
fn junction(
    arms: &[Arm],
    arm_m: f64,
    movements: &[Movement],
) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
    let mut b = Builder::default();
    // Per arm: the stop (inbound lane's end) and the exit lane's start.
    let mut ends: Vec<(Anchor, Anchor)> = Vec::with_capacity(arms.len());
    for arm in arms {
        let d = arm.dir;
        let (inbound, outbound) = (right_of(-d) * LANE_OFFSET_M, right_of(d) * LANE_OFFSET_M);
        let far = Point::origin() + d * arm_m;
        let near = Point::origin() + d * arm.stop_m;
        let name = arm.name;
        let in_end = b.node(format!("{name}_in_end"), far + inbound)?;
        let stop = b.node(format!("{name}_in_stop"), near + inbound)?;
        let out_start = b.node(format!("{name}_out_start"), near + outbound)?;
        let out_end = b.node(format!("{name}_out_end"), far + outbound)?;
        b.line(&format!("{name}_in"), in_end, stop)?;
        b.line(&format!("{name}_out"), out_start, out_end)?;
        ends.push((stop, out_start));
    }
    let mut routes = Vec::with_capacity(movements.len());
    for &Movement(from, to, movement) in movements {
        let (stop, exit) = (ends[from].0, ends[to].1);
        let (u1, u2) = (-arms[from].dir, arms[to].dir);
        let edge = format!("{}_{movement}", arms[from].name);
        let Some(pts) = turn(stop.1, u1, exit.1, u2) else {
            // The templates' ranges keep every turn possible (a test builds
            // the whole range); this guards the geometry, not the input.
            return Err(RoadError::Parameter {
                field: "angle_deg".into(),
                value: format!("{:.1}", angle_of(-arms[from].dir).to_degrees()),
                allowed: format!("an angle at which `{edge}` has a turning path"),
            });
        };
        b.edge(&edge, stop, exit, pts)?;
        let route = format!("{}-{movement}", arms[from].name);
        let edges = [
            format!("{}_in", arms[from].name),
            edge,
            format!("{}_out", arms[to].name),
        ];
        routes.push(b.route(&route, &edges)?);
    }
    Ok((b.net, routes))
}

/// A node and its position (m).
type Anchor = (NodeId, Point);

/// A network under construction.
#[derive(Debug, Default)]
struct Builder {
    net: RoadNetwork,
}

impl Builder {
    fn node(&mut self, name: String, position: Point) -> Result<Anchor, RoadError> {
        Ok((self.net.add_node(name, position)?, position))
    }

    /// Adds the edge `name` along `points` (its ends included); returns
    /// the name.
    fn edge(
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

    fn line(&mut self, name: &str, from: Anchor, to: Anchor) -> Result<String, RoadError> {
        self.edge(name, from, to, vec![from.1, to.1])
    }

    fn route(&self, name: &str, edges: &[String]) -> Result<Route, RoadError> {
        let edges: Vec<&str> = edges.iter().map(String::as_str).collect();
        self.net.route(name, &edges)
    }
}

/// A parameter error.
fn param(field: &str, value: impl Display, allowed: String) -> RoadError {
    RoadError::Parameter {
        field: field.to_owned(),
        value: value.to_string(),
        allowed,
    }
}

/// Checks that `value` is finite and in `[lo, hi]`; `why` follows the
/// range in the error.
fn range(field: &str, value: f64, lo: f64, hi: f64, why: &str) -> Result<(), RoadError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(param(field, value, format!("[{lo}, {hi}]{why}")))
    }
}

/// Checks that a count is in `[lo, hi]`.
fn count(field: &str, value: usize, lo: usize, hi: usize) -> Result<(), RoadError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(param(field, value, format!("[{lo}, {hi}]")))
    }
}

/// Checks `arm_m` against the farthest point (m from the centre) its
/// approach must reach before the junction: [`MIN_APPROACH_M`] beyond it.
fn arm_length(arm_m: f64, reach_m: f64) -> Result<(), RoadError> {
    // Rounded up to the centimetre, so the range reads well and a value
    // typed from it passes.
    let lo = ((reach_m + MIN_APPROACH_M) * 100.0).ceil() / 100.0;
    let why = format!(
        " (the approach reaches {reach_m:.2} m from the centre and must be at least \
         {MIN_APPROACH_M} m long)"
    );
    range("arm_m", arm_m, lo, LENGTH_MAX_M, &why)
}

fn unit(angle: f64) -> Vector {
    Vector::new(angle.cos(), angle.sin())
}

fn rotate(v: Vector, angle: f64) -> Vector {
    let (s, c) = angle.sin_cos();
    Vector::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

fn left_of(u: Vector) -> Vector {
    Vector::new(-u.y, u.x)
}

fn right_of(u: Vector) -> Vector {
    Vector::new(u.y, -u.x)
}

fn cross(u: Vector, v: Vector) -> f64 {
    u.x * v.y - u.y * v.x
}

fn angle_of(v: Vector) -> f64 {
    v.y.atan2(v.x)
}

/// The points of the arc about `centre` of `radius` (m) from angle `from`
/// (rad) through `sweep` (rad, counter-clockwise positive), both ends
/// included, in equal steps no longer than [`ARC_MAX_STEP_RAD`] and short
/// enough for [`ARC_SAGITTA_M`].
fn arc(centre: Point, radius: f64, from: f64, sweep: f64) -> Vec<Point> {
    let sagitta_step = if ARC_SAGITTA_M < radius {
        2.0 * (1.0 - ARC_SAGITTA_M / radius).acos()
    } else {
        ARC_MAX_STEP_RAD
    };
    let step = ARC_MAX_STEP_RAD.min(sagitta_step);
    // A whole number of steps; the sweep is finite and at most a turn.
    let n = ((sweep.abs() / step).ceil() as usize).max(1);
    (0..=n)
        .map(|i| centre + unit(from + sweep * i as f64 / n as f64) * radius)
        .collect()
}

/// The path that turns from `p1`, heading `u1`, to `p2`, heading `u2`
/// (unit vectors): the circular arc tangent to both headings' lines,
/// joined by a straight piece to whichever end is farther from where the
/// two lines meet. It is straight if the headings agree and `p2` lies
/// ahead on `p1`'s line. `None` if there is no such path: the lines meet
/// behind `p1` or beyond `p2`, or the headings are opposite.
fn turn(p1: Point, u1: Vector, p2: Point, u2: Vector) -> Option<Vec<Point>> {
    const EPS: f64 = crate::road::TOLERANCE_M;
    let (sin, cos) = (cross(u1, u2), u1.dot(&u2));
    let chord = p2 - p1;
    if sin.abs() < 1e-9 {
        let ahead = cos > 0.0 && cross(u1, chord).abs() <= EPS && chord.dot(&u1) > EPS;
        return ahead.then(|| vec![p1, p2]);
    }
    // The lines meet at p1 + t u1 = p2 + s u2.
    let t = cross(chord, u2) / sin;
    let s = cross(chord, u1) / sin;
    if t <= EPS || s >= -EPS {
        return None;
    }
    let d = t.min(-s);
    let phi = sin.atan2(cos);
    let radius = d / (phi.abs() / 2.0).tan();
    let start = p1 + u1 * (t - d);
    let centre = start + left_of(u1) * (phi.signum() * radius);
    let mut pts = arc(centre, radius, angle_of(start - centre), phi);
    // Ends that coincide with p1 or p2 are set to them exactly.
    let head = if t - d > EPS { vec![p1] } else { Vec::new() };
    if head.is_empty() {
        pts[0] = p1;
    }
    let tail = -s - d > EPS;
    if !tail {
        if let Some(last) = pts.last_mut() {
            *last = p2;
        }
    }
    let mut out = head;
    out.extend(pts);
    if tail {
        out.push(p2);
    }
    Some(out)
}

/// A lane change from `p1` to `p2`, both heading `u` (a unit vector), `p2`
/// ahead of `p1` and beside it: a reverse curve of two equal circular arcs
/// meeting at the midpoint. Over `a` m along the road and `w` m across,
/// each arc turns `φ = 2 atan(w / a)` with radius `a / (2 sin φ)`; the
/// whole curve is `a φ / sin φ` long.
fn lane_change(p1: Point, p2: Point, u: Vector) -> Vec<Point> {
    let chord = p2 - p1;
    let (along, lateral) = (chord.dot(&u), cross(u, chord));
    let phi = 2.0 * (lateral.abs() / along).atan();
    let radius = along / (2.0 * phi.sin());
    let side = left_of(u) * lateral.signum();
    let (c1, c2) = (p1 + side * radius, p2 - side * radius);
    let a1 = angle_of(p1 - c1);
    let sweep = lateral.signum() * phi;
    let mut pts = arc(c1, radius, a1, sweep);
    let second = arc(c2, radius, a1 + sweep + PI, -sweep);
    pts[0] = p1;
    pts.extend_from_slice(&second[1..]);
    if let Some(last) = pts.last_mut() {
        *last = p2;
    }
    pts
}

#[cfg(test)]
// A failed unwrap is a failed test; the workspace lint is for library code.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::network::NetworkSpec;
    use crate::road::{find_conflicts, Conflict, ConflictKind, RoadLayout};
    use proptest::prelude::*;

    /// Tolerance (m) of distances along sampled curves against their
    /// closed forms: the chords of a 2° step fall short of the arc by about
    /// 5e-5 of its length, 1 mm on a 15 m quarter circle.
    const TOL: f64 = 0.005;
    const O: f64 = LANE_OFFSET_M;

    /// A conflict as expected: route names, distances, kind, shared length.
    #[derive(Clone, Debug)]
    struct Expect {
        routes: [String; 2],
        at: [f64; 2],
        kind: ConflictKind,
        shared_m: f64,
    }

    fn crossing(a: &str, b: &str, at: [f64; 2]) -> Expect {
        Expect {
            routes: [a.into(), b.into()],
            at,
            kind: ConflictKind::Crossing,
            shared_m: 0.0,
        }
    }

    fn merge(a: &str, b: &str, at: [f64; 2], shared_m: f64) -> Expect {
        Expect {
            routes: [a.into(), b.into()],
            at,
            kind: ConflictKind::Merge,
            shared_m,
        }
    }

    /// Asserts that the geometry's conflicts are exactly `expected`, in any
    /// order and with either route first.
    fn assert_conflicts(routes: &[Route], expected: &[Expect]) {
        let found = find_conflicts(routes);
        let index = |name: &str| routes.iter().position(|r| r.name == name).unwrap();
        let mut unmatched: Vec<&Conflict> = found.iter().collect();
        for e in expected {
            let (mut ids, mut at) = ([index(&e.routes[0]), index(&e.routes[1])], e.at);
            if ids[0] > ids[1] {
                ids.swap(0, 1);
                at.swap(0, 1);
            }
            let hit = unmatched.iter().position(|c| {
                c.routes == ids
                    && c.kind == e.kind
                    && (c.at[0] - at[0]).abs() < TOL
                    && (c.at[1] - at[1]).abs() < TOL
                    && (c.shared_m - e.shared_m).abs() < TOL
            });
            let Some(hit) = hit else {
                let near: Vec<_> = found.iter().filter(|c| c.routes == ids).collect();
                panic!("expected {e:?} (ids {ids:?}, at {at:?}); that pair has {near:?}");
            };
            unmatched.remove(hit);
        }
        assert!(unmatched.is_empty(), "unexpected conflicts: {unmatched:?}");
        assert_eq!(found.len(), expected.len());
    }

    fn kinds(routes: &[Route]) -> (usize, usize) {
        let c = find_conflicts(routes);
        let crossings = c
            .iter()
            .filter(|c| c.kind == ConflictKind::Crossing)
            .count();
        (crossings, c.len() - crossings)
    }

    #[test]
    fn right_angled_t_junction_conflicts_by_hand() {
        let t = TJunction::default();
        let (_, routes) = t.build().unwrap();
        let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, t.route_names());
        assert!(t.stop_distances().iter().all(|d| (d - 8.0).abs() < 1e-9));
        let (a, b) = (t.arm_m, 8.0);
        let approach = a - b;
        let (left, right) = (b + O, b - O); // turning radii
        let quarter = |r: f64| approach + r * FRAC_PI_2;
        // Where a left turn meets the lane 1.75 m off the far axis: the
        // circle about a corner, radius b + 1.75, crosses the line b - 1.75
        // from its centre.
        let phi = ((b - O) / left).asin();
        let reach = (left * left - (b - O).powi(2)).sqrt(); // = sqrt(56)
                                                            // The two left turns (centres (±b, −b)) cross on x = 0.
        let h = (left * left - b * b).sqrt();
        let psi = h.atan2(b); // from either centre, above the horizontal
        let expected = [
            merge(
                "east-through",
                "stem-left",
                [a + b, quarter(left)],
                approach,
            ),
            crossing(
                "east-left",
                "west-through",
                [approach + left * (FRAC_PI_2 - phi), a + b - reach],
            ),
            merge(
                "east-left",
                "west-right",
                [quarter(left), quarter(right)],
                approach,
            ),
            crossing(
                "east-left",
                "stem-left",
                [approach + left * (FRAC_PI_2 - psi), approach + left * psi],
            ),
            crossing(
                "west-through",
                "stem-left",
                [a - b + reach, approach + left * phi],
            ),
            merge(
                "west-through",
                "stem-right",
                [a + b, quarter(right)],
                approach,
            ),
        ];
        assert_conflicts(&routes, &expected);
    }

    /// A route's shape in closed form: straight pieces and circular arcs.
    #[derive(Clone, Copy, Debug)]
    enum Piece {
        Line(Point, Point),
        /// Centre, radius, start angle, sweep (rad, counter-clockwise).
        Arc(Point, f64, f64, f64),
    }

    impl Piece {
        fn length(&self) -> f64 {
            match *self {
                Self::Line(p, q) => (q - p).norm(),
                Self::Arc(_, r, _, sweep) => r * sweep.abs(),
            }
        }

        /// Distance (m) from `p` to the piece and the arc length along it
        /// of the nearest point.
        fn project(&self, p: Point) -> (f64, f64) {
            match *self {
                Self::Line(a, b) => {
                    let u = (b - a) / (b - a).norm();
                    let t = (p - a).dot(&u).clamp(0.0, (b - a).norm());
                    ((a + u * t - p).norm(), t)
                }
                Self::Arc(c, r, from, sweep) => {
                    let rel = (angle_of(p - c) - from) * sweep.signum();
                    let rel = rel.rem_euclid(TAU).min(sweep.abs());
                    let q = c + unit(from + rel * sweep.signum()) * r;
                    ((q - p).norm(), r * rel)
                }
            }
        }
    }

    /// Distance from `p` to a shape and the route distance of its nearest
    /// point.
    fn project(shape: &[Piece], p: Point) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0);
        let mut s0 = 0.0;
        for piece in shape {
            let (d, s) = piece.project(p);
            if d < best.0 {
                best = (d, s0 + s);
            }
            s0 += piece.length();
        }
        best
    }

    /// The closed-form shape of a junction movement: in lane, fillet (line,
    /// arc, line), out lane.
    fn movement_shape(arms: &[(Vector, f64)], arm_m: f64, from: usize, to: usize) -> Vec<Piece> {
        let (d1, stop1) = arms[from];
        let (d2, stop2) = arms[to];
        let far_in = Point::origin() + d1 * arm_m + right_of(-d1) * O;
        let p1 = Point::origin() + d1 * stop1 + right_of(-d1) * O;
        let p2 = Point::origin() + d2 * stop2 + right_of(d2) * O;
        let far_out = Point::origin() + d2 * arm_m + right_of(d2) * O;
        let (u1, u2) = (-d1, d2);
        let mut shape = vec![Piece::Line(far_in, p1)];
        let sin = cross(u1, u2);
        if sin.abs() < 1e-9 {
            shape.push(Piece::Line(p1, p2));
        } else {
            // The lines p1 + t u1 and p2 + s u2 meet at x.
            let t = cross(p2 - p1, u2) / sin;
            let x = p1 + u1 * t;
            let (l1, l2) = (t, (p2 - x).norm());
            let d = l1.min(l2);
            let phi = sin.atan2(u1.dot(&u2));
            let r = d / (phi.abs() / 2.0).tan();
            let (a, b) = (x - u1 * d, x + u2 * d);
            let c = a + left_of(u1) * (phi.signum() * r);
            shape.push(Piece::Line(p1, a));
            shape.push(Piece::Arc(c, r, angle_of(a - c), phi));
            shape.push(Piece::Line(b, p2));
        }
        shape.push(Piece::Line(p2, far_out));
        shape
    }

    #[test]
    fn skewed_t_junction_conflicts_lie_on_the_closed_form_paths() {
        for angle in [30.0, 45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0, 150.0] {
            let t = TJunction {
                angle_deg: angle,
                ..TJunction::default()
            };
            let (net, routes) = t.build().unwrap();
            let [e, w, s] = t.stop_distances();
            let arms = [
                (unit(0.0), e),
                (unit(PI), w),
                (unit(-f64::to_radians(angle)), s),
            ];
            let shapes: Vec<Vec<Piece>> = T_MOVEMENTS
                .iter()
                .map(|m| movement_shape(&arms, t.arm_m, m.0, m.1))
                .collect();
            for (r, shape) in routes.iter().zip(&shapes) {
                let total: f64 = shape.iter().map(Piece::length).sum();
                assert!((r.path.length() - total).abs() < TOL, "{angle}° {}", r.name);
            }
            let conflicts = find_conflicts(&routes);
            assert_eq!(kinds(&routes), (3, 3), "{angle}°: {conflicts:?}");
            for c in &conflicts {
                for k in 0..2 {
                    let (d, s) = project(&shapes[c.routes[k]], c.point);
                    assert!(d < TOL, "{angle}°: {c:?} is {d} m off its path");
                    assert!((s - c.at[k]).abs() < TOL, "{angle}°: {c:?}: {s}");
                }
                if c.kind == ConflictKind::Merge {
                    // A merge is where two turns (or a turn and a through
                    // movement) end: the exit lane's start; they share the
                    // exit lane.
                    let exit = net.edge(routes[c.routes[0]].edges[2]).unwrap();
                    assert!((exit.path.start() - c.point).norm() < 1e-9, "{c:?}");
                    assert!((c.shared_m - exit.path.length()).abs() < 1e-9, "{c:?}");
                }
            }
        }
    }

    /// The four-way's conflicts for the south arm's movements (and the
    /// through pair south × west); the others are their rotations by 90°.
    fn four_way_expected(f: &FourWay) -> Vec<Expect> {
        let (a, b) = (f.arm_m, f.stop_m());
        let approach = a - b;
        let (left, right) = (b + O, b - O);
        let quarter = |r: f64| approach + r * FRAC_PI_2;
        let phi = ((b - O) / left).asin(); // left turn meets a lane b − 1.75 off its centre
        let reach = (left * left - (b - O).powi(2)).sqrt();
        let h = (left * left - b * b).sqrt();
        let psi = b.atan2(h); // adjacent left turns meet on an axis
                              // Arms: north 0, east 1, south 2, west 3; rotating clockwise maps
                              // arm k to arm k + 1.
        let base = [
            // (from, movement), (from, movement), at, kind, shared
            ((2, "through"), (3, "through"), [a - O, a + O], false),
            (
                (2, "left"),
                (0, "through"),
                [approach + left * (FRAC_PI_2 - phi), a + b - reach],
                false,
            ),
            (
                (2, "left"),
                (3, "through"),
                [approach + left * phi, a - b + reach],
                false,
            ),
            (
                (2, "left"),
                (3, "left"),
                [approach + left * psi, approach + left * (FRAC_PI_2 - psi)],
                false,
            ),
            ((2, "left"), (1, "through"), [quarter(left), a + b], true),
            (
                (2, "left"),
                (0, "right"),
                [quarter(left), quarter(right)],
                true,
            ),
            ((2, "right"), (3, "through"), [quarter(right), a + b], true),
        ];
        let mut out = Vec::new();
        for k in 0..4 {
            for &((fa, ma), (fb, mb), at, is_merge) in &base {
                let name = |arm: usize, m: &str| format!("{}-{m}", FOUR_ARMS[(arm + k) % 4]);
                let (x, y) = (name(fa, ma), name(fb, mb));
                out.push(if is_merge {
                    merge(&x, &y, at, approach)
                } else {
                    crossing(&x, &y, at)
                });
            }
        }
        out
    }

    #[test]
    fn four_way_conflicts_by_hand() {
        for corner in [1.0, 4.5, 12.0, 30.0] {
            let f = FourWay {
                corner_radius_m: corner,
                arm_m: 60.0,
            };
            let (_, routes) = f.build().unwrap();
            let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
            assert_eq!(names, f.route_names());
            assert_conflicts(&routes, &four_way_expected(&f));
            assert_eq!(kinds(&routes), (16, 12));
        }
        // A very tight box makes the opposing left turns cross twice.
        let tight = FourWay {
            corner_radius_m: 0.0,
            ..FourWay::default()
        };
        assert_eq!(kinds(&tight.build().unwrap().1), (20, 12));
    }

    /// The roundabout's merges by its rule: route `i → j` entering at arm
    /// `i` merges with every route `k → l` that passes arm `i`'s entry on
    /// the ring (arm `i` strictly between `k` and `l`, counter-clockwise).
    fn roundabout_expected(r: &Roundabout) -> Vec<Expect> {
        let n = r.arms;
        let c = r.curves();
        let sector = TAU / n as f64;
        let to_merge = r.arm_m - c.entry_x_m + r.entry_radius_m * (FRAC_PI_2 - c.entry_angle_rad);
        let exit_tail = r.exit_radius_m * (FRAC_PI_2 - c.exit_angle_rad) + r.arm_m - c.exit_x_m;
        let routes: Vec<(usize, usize)> =
            (0..n).flat_map(|i| (1..n).map(move |s| (i, s))).collect();
        let name = |(i, s): (usize, usize)| format!("arm{}-to-arm{}", i + 1, (i + s) % n + 1);
        let mut out = Vec::new();
        for &(i, si) in &routes {
            for &(k, sk) in &routes {
                let passed = (i + n - k) % n; // sectors from k's entry to i's
                if passed == 0 || passed >= sk {
                    continue;
                }
                // Shared from arm i's merge to the first of the two exits.
                let ring_to = |sectors: usize| {
                    r.radius_m * (sector * sectors as f64 - c.entry_angle_rad - c.exit_angle_rad)
                };
                let (ei, ek) = (si, sk - passed);
                let shared = if ei == ek {
                    ring_to(ei) + exit_tail
                } else {
                    ring_to(ei.min(ek))
                };
                let at = [to_merge, to_merge + r.radius_m * sector * passed as f64];
                out.push(merge(&name((i, si)), &name((k, sk)), at, shared));
            }
        }
        out
    }

    #[test]
    fn roundabout_conflicts_by_hand() {
        let wide = Roundabout {
            radius_m: 20.0,
            entry_radius_m: 10.0,
            exit_radius_m: 12.0,
            arm_m: 70.0,
            ..Roundabout::default()
        };
        let cases = [
            (
                Roundabout {
                    arms: 3,
                    ..Roundabout::default()
                },
                6,
            ),
            (Roundabout::default(), 36),
            (Roundabout { arms: 5, ..wide }, 120),
            (
                Roundabout {
                    arms: 6,
                    radius_m: 25.0,
                    ..wide
                },
                300,
            ),
        ];
        for (r, merges) in cases {
            let (_, routes) = r.build().unwrap();
            let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
            assert_eq!(names, r.route_names());
            assert_eq!(routes.len(), r.arms * (r.arms - 1));
            assert_eq!(kinds(&routes), (0, merges), "{} arms", r.arms);
            assert_conflicts(&routes, &roundabout_expected(&r));
        }
    }

    /// The length (m) of a lane change over `taper_m`.
    fn change(taper_m: f64) -> f64 {
        let phi = 2.0 * (LANE_WIDTH_M / taper_m).atan();
        taper_m * phi / phi.sin()
    }

    #[test]
    fn lane_drop_conflicts_by_hand() {
        let d = LaneDrop::default();
        let (_, routes) = d.build().unwrap();
        let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["lane-1", "lane-2", "lane-3", "lane-4"]);
        let (u, t, s, down) = (d.upstream_m, d.taper_m, d.spacing_m, d.downstream_m);
        let lc = change(t);
        let weave = s - t;
        // Lane 4 changes into lane 3 ending at u + t; lane 3 into lane 2
        // ending s later.
        let (m4, m3) = (u + t, u + t + s);
        let expected = [
            merge("lane-3", "lane-4", [m4, u + lc], weave + lc + down),
            merge("lane-2", "lane-3", [m3, m4 + weave + lc], down),
            merge("lane-2", "lane-4", [m3, u + lc + weave + lc], down),
        ];
        assert_conflicts(&routes, &expected);
        assert!((routes[0].path.length() - (m3 + down)).abs() < 1e-9);
        assert!((routes[3].path.length() - (m3 + down + 2.0 * (lc - t))).abs() < TOL);
        // Every pair of routes that ends in the last kept lane merges once;
        // the other kept lanes have none.
        for lanes in 2..=6 {
            for kept in 1..lanes {
                let d = LaneDrop {
                    lanes,
                    kept_lanes: kept,
                    ..LaneDrop::default()
                };
                let funnel = lanes - kept + 1;
                let (_, routes) = d.build().unwrap();
                assert_eq!(
                    kinds(&routes),
                    (0, funnel * (funnel - 1) / 2),
                    "{lanes} → {kept}"
                );
            }
        }
    }

    #[test]
    fn on_ramp_conflicts_by_hand() {
        let o = OnRamp::default();
        let (_, routes) = o.build().unwrap();
        let names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            ["main-1", "main-2", "main-3", "main-4", "ramp-1", "ramp-2", "ramp-3"]
        );
        let psi = o.ramp_angle_deg.to_radians();
        // Ramp lane j's way to the gore: the straight and its bend.
        let ramp = |j: usize| o.ramp_m + (o.ramp_radius_m - LANE_WIDTH_M * j as f64) * psi;
        let lc = change(o.taper_m);
        let weave = o.spacing_m - o.taper_m;
        // Merge points from the gore: ramp 3 into ramp 2, ramp 2 into ramp 1,
        // ramp 1 into main 4.
        let m = |k: f64| o.parallel_m + o.taper_m + k * o.spacing_m;
        let (m32, m21, m1) = (m(0.0), m(1.0), m(2.0));
        let down = o.downstream_m;
        let r3 = ramp(2) + o.parallel_m + lc; // ramp 3 reaches ramp 2's lane
        let r2 = ramp(1) + m21 - o.taper_m + lc; // ramp 2 reaches ramp 1's lane
        let r1 = ramp(0) + m1 - o.taper_m + lc; // ramp 1 reaches main 4
        let expected = [
            merge(
                "ramp-2",
                "ramp-3",
                [ramp(1) + m32, r3],
                weave + lc + weave + lc + down,
            ),
            merge("ramp-1", "ramp-2", [ramp(0) + m21, r2], weave + lc + down),
            merge(
                "ramp-1",
                "ramp-3",
                [ramp(0) + m21, r3 + weave + lc],
                weave + lc + down,
            ),
            merge("main-4", "ramp-1", [o.upstream_m + m1, r1], down),
            merge(
                "main-4",
                "ramp-2",
                [o.upstream_m + m1, r2 + weave + lc],
                down,
            ),
            merge(
                "main-4",
                "ramp-3",
                [o.upstream_m + m1, r3 + 2.0 * (weave + lc)],
                down,
            ),
        ];
        assert_conflicts(&routes, &expected);
        for (main_lanes, ramp_lanes) in [(1, 1), (2, 1), (3, 2), (6, 4)] {
            let o = OnRamp {
                main_lanes,
                ramp_lanes,
                ramp_radius_m: 60.0,
                ..OnRamp::default()
            };
            let (_, routes) = o.build().unwrap();
            let funnel = ramp_lanes + 1;
            assert_eq!(kinds(&routes), (0, funnel * (funnel - 1) / 2));
        }
    }

    /// Every template variant the tests exercise.
    fn variants() -> Vec<(&'static str, NetworkSpec)> {
        let wide = Roundabout {
            arms: 5,
            radius_m: 20.0,
            entry_radius_m: 10.0,
            exit_radius_m: 12.0,
            ..Roundabout::default()
        };
        let skewed = |angle_deg| TJunction {
            angle_deg,
            ..TJunction::default()
        };
        vec![
            ("t", NetworkSpec::TJunction(TJunction::default())),
            ("t-30", NetworkSpec::TJunction(skewed(30.0))),
            ("t-135", NetworkSpec::TJunction(skewed(135.0))),
            ("four-way", NetworkSpec::FourWay(FourWay::default())),
            ("roundabout", NetworkSpec::Roundabout(Roundabout::default())),
            (
                "roundabout-3",
                NetworkSpec::Roundabout(Roundabout {
                    arms: 3,
                    ..Roundabout::default()
                }),
            ),
            ("roundabout-5", NetworkSpec::Roundabout(wide)),
            ("lane-drop", NetworkSpec::LaneDrop(LaneDrop::default())),
            (
                "lane-drop-6-1",
                NetworkSpec::LaneDrop(LaneDrop {
                    lanes: 6,
                    kept_lanes: 1,
                    ..LaneDrop::default()
                }),
            ),
            ("on-ramp", NetworkSpec::OnRamp(OnRamp::default())),
        ]
    }

    #[test]
    fn every_route_is_smooth() {
        // Consecutive segments turn by at most one arc step: no kinks where
        // a turn, a ring or a lane change meets a straight.
        for (name, spec) in variants() {
            let (_, routes) = spec.build().unwrap();
            for r in &routes {
                let p = r.path.points();
                for w in p.windows(3) {
                    let (u, v) = (w[1] - w[0], w[2] - w[1]);
                    let turn = cross(u, v).atan2(u.dot(&v)).abs();
                    assert!(
                        turn <= ARC_MAX_STEP_RAD + 1e-9,
                        "{name} {}: {turn} at {:?}",
                        r.name,
                        w[1]
                    );
                }
            }
        }
    }

    #[test]
    fn entry_lanes_and_splits() {
        let f = FourWay::default();
        let layout = RoadLayout::new(f.build().unwrap().1);
        assert_eq!(layout.lanes.len(), 4);
        for (k, lane) in layout.lanes.iter().enumerate() {
            assert_eq!(lane.routes, [3 * k, 3 * k + 1, 3 * k + 2]);
        }
        assert_eq!(layout.lane_of(7), Some(2));
        assert_eq!(layout.splits.len(), 12);
        for s in &layout.splits {
            // One approach, then apart at its stop line.
            assert!((s.shared_m - (f.arm_m - f.stop_m())).abs() < 1e-9, "{s:?}");
        }
        // The south approach's left turn: its conflicts in order along it.
        let south_left = 6;
        let on: Vec<(f64, &str)> = layout
            .conflicts_on(south_left)
            .iter()
            .map(|c| (c.at_m, layout.routes[c.other].name.as_str()))
            .collect();
        assert_eq!(on.len(), 6, "{on:?}");
        assert!(on.windows(2).all(|w| w[0].0 <= w[1].0));
        // First the adjacent left turn from the east (at 37.9 m), then the
        // through lane from the west (38.8 m).
        assert_eq!(on[0].1, "east-left");
        assert_eq!(on[1].1, "west-through");

        // Roundabout: routes from one arm share the approach, the entry and
        // the ring up to the first exit.
        let r = Roundabout::default();
        let layout = RoadLayout::new(r.build().unwrap().1);
        let c = r.curves();
        let first_exit = r.arm_m - c.entry_x_m
            + r.entry_radius_m * (FRAC_PI_2 - c.entry_angle_rad)
            + r.radius_m * (FRAC_PI_2 - c.entry_angle_rad - c.exit_angle_rad);
        let s = layout.split(2, 0).unwrap();
        assert_eq!(s.routes, [0, 2]);
        assert!(
            (s.shared_m - first_exit).abs() < TOL,
            "{s:?} vs {first_exit}"
        );
        assert!(layout.split(0, 3).is_none());

        // Lane drop and on-ramp: every lane is its own entry.
        let layout = RoadLayout::new(OnRamp::default().build().unwrap().1);
        assert_eq!(layout.lanes.len(), 7);
        assert!(layout.splits.is_empty());
    }

    #[test]
    fn extents_of_crossings_and_lane_changes() {
        let clearance = 2.8;
        // A right-angled crossing is near for the clearance either side.
        let f = FourWay::default();
        let layout = RoadLayout::new(f.build().unwrap().1);
        let (i, c) = layout
            .conflicts
            .iter()
            .enumerate()
            .find(|(_, c)| {
                c.kind == ConflictKind::Crossing && (c.point - Point::new(-O, O)).norm() < 1e-9
            })
            .unwrap();
        for (k, e) in layout.extent(i, clearance).unwrap().iter().enumerate() {
            assert!((e[0] - (c.at[k] - clearance)).abs() < 2e-3, "{e:?} {c:?}");
            assert!((e[1] - (c.at[k] + clearance)).abs() < 2e-3, "{e:?} {c:?}");
        }

        // Lane 4 changes into lane 3 over the taper from x = upstream_m: the
        // first arc of its reverse curve (radius r, centre r above lane 4's
        // line) comes within the clearance of lane 3's line once it has
        // risen w − c, and lane 3's line is within c of that arc once
        // |p − centre| = r − c.
        let d = LaneDrop::default();
        let layout = RoadLayout::new(d.build().unwrap().1);
        let (t, w) = (d.taper_m, LANE_WIDTH_M);
        let phi = 2.0 * (w / t).atan();
        let r = t / (2.0 * phi.sin());
        let dx_change = (r * r - (r - (w - clearance)).powi(2)).sqrt();
        let dx_lane = ((r - clearance).powi(2) - (r - w).powi(2)).sqrt();
        let i = layout
            .conflicts
            .iter()
            .position(|c| c.routes == [2, 3])
            .unwrap();
        let c = layout.conflicts[i];
        let [lane3, lane4] = layout.extent(i, clearance).unwrap();
        // The chords stray up to ARC_SAGITTA_M towards lane 3; at the
        // curve's slope there (about 4°) that moves the edge by up to 3 cm.
        let slope = (dx_change / r).asin().tan();
        let tol = ARC_SAGITTA_M / slope + 1e-3;
        assert!(
            (lane3[0] - (d.upstream_m + dx_lane)).abs() < tol,
            "{lane3:?}"
        );
        let along = d.upstream_m + r * (dx_change / r).asin();
        assert!((lane4[0] - along).abs() < tol, "{lane4:?}");
        assert_eq!([lane3[1], lane4[1]], c.at);
        // About 41 m of the 60 m taper is too near to ride beside.
        assert!((c.at[0] - lane3[0] - 41.0).abs() < 1.0, "{lane3:?}");

        // Every conflict of every variant has a finite stretch about it.
        for (name, spec) in variants() {
            let layout = RoadLayout::new(spec.build().unwrap().1);
            for i in 0..layout.conflicts.len() {
                let c = layout.conflicts[i];
                for (k, e) in layout.extent(i, clearance).unwrap().iter().enumerate() {
                    assert!(e[0] <= c.at[k] && c.at[k] <= e[1], "{name}: {c:?} {e:?}");
                    assert!(e[1] - e[0] < 100.0, "{name}: {c:?} {e:?}");
                }
            }
        }
    }

    fn field_of(e: RoadError) -> (String, String) {
        match e {
            RoadError::Parameter { field, allowed, .. } => (field, allowed),
            other => panic!("expected a parameter error, got {other:?}"),
        }
    }

    #[test]
    fn bad_parameters_name_field_and_range() {
        let t = |f: fn(&mut TJunction)| {
            let mut t = TJunction::default();
            f(&mut t);
            field_of(t.build().unwrap_err())
        };
        assert_eq!(
            t(|t| t.angle_deg = 20.0),
            ("angle_deg".into(), "[30, 150]".into())
        );
        assert_eq!(t(|t| t.angle_deg = f64::NAN).0, "angle_deg");
        assert_eq!(t(|t| t.corner_radius_m = -1.0).0, "corner_radius_m");
        let (field, allowed) = t(|t| t.arm_m = 17.0);
        assert_eq!(field, "arm_m");
        assert!(allowed.starts_with("[18, 5000]"), "{allowed}");
        // A skewed stem's stop line is farther out; so is the shortest arm.
        let (_, allowed) = t(|t| {
            t.angle_deg = 30.0;
            t.arm_m = 30.0;
        });
        assert!(allowed.starts_with("[39.86, 5000]"), "{allowed}");

        let e = FourWay {
            arm_m: 10.0,
            ..FourWay::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(field_of(e).0, "arm_m");

        let r = |f: fn(&mut Roundabout)| {
            let mut r = Roundabout::default();
            f(&mut r);
            field_of(r.build().unwrap_err())
        };
        let (field, allowed) = r(|r| r.arms = 5);
        assert_eq!(field, "arms");
        assert!(allowed.contains("at most 4 fit"), "{allowed}");
        assert_eq!(r(|r| r.arms = 2).0, "arms");
        assert_eq!(
            r(|r| r.radius_m = 1.0),
            ("radius_m".into(), "[5, 100]".into())
        );
        assert_eq!(r(|r| r.entry_radius_m = 0.0).0, "entry_radius_m");
        assert_eq!(r(|r| r.exit_radius_m = 1e9).0, "exit_radius_m");
        assert_eq!(r(|r| r.arm_m = 30.0).0, "arm_m");

        let d = |f: fn(&mut LaneDrop)| {
            let mut d = LaneDrop::default();
            f(&mut d);
            field_of(d.build().unwrap_err())
        };
        assert_eq!(d(|d| d.lanes = 1), ("lanes".into(), "[2, 8]".into()));
        assert_eq!(
            d(|d| d.kept_lanes = 4),
            ("kept_lanes".into(), "[1, 3]".into())
        );
        assert_eq!(d(|d| d.kept_lanes = 0).0, "kept_lanes");
        assert_eq!(d(|d| d.taper_m = 5.0).0, "taper_m");
        let (field, allowed) = d(|d| d.spacing_m = 65.0);
        assert_eq!(field, "spacing_m");
        assert_eq!(allowed, "[70, 5000] = [taper_m + 10, 5000]");
        assert_eq!(d(|d| d.upstream_m = 0.0).0, "upstream_m");
        assert_eq!(d(|d| d.downstream_m = f64::INFINITY).0, "downstream_m");

        let o = |f: fn(&mut OnRamp)| {
            let mut o = OnRamp::default();
            f(&mut o);
            field_of(o.build().unwrap_err())
        };
        assert_eq!(o(|o| o.main_lanes = 0).0, "main_lanes");
        assert_eq!(o(|o| o.ramp_lanes = 5).0, "ramp_lanes");
        assert_eq!(o(|o| o.ramp_angle_deg = 60.0).0, "ramp_angle_deg");
        let (field, allowed) = o(|o| o.ramp_radius_m = 15.0);
        assert_eq!(field, "ramp_radius_m");
        assert!(allowed.starts_with("[17, 5000]"), "{allowed}");
        assert_eq!(o(|o| o.parallel_m = 0.0).0, "parallel_m");
        assert_eq!(o(|o| o.ramp_m = 1.0).0, "ramp_m");
    }

    #[test]
    fn every_angle_and_corner_builds() {
        for angle in (30..=150).step_by(5) {
            for corner in [0.0, 2.0, 4.5, 10.0, 30.0] {
                let t = TJunction {
                    angle_deg: f64::from(angle),
                    corner_radius_m: corner,
                    arm_m: 200.0,
                };
                let (_, routes) = t.build().unwrap();
                assert_eq!(kinds(&routes), (3, 3), "{angle}° corner {corner}");
            }
        }
    }

    /// `route` moved rigidly: rotated by `angle` about the origin, then
    /// shifted by `shift`.
    fn moved(route: &Route, angle: f64, shift: Vector) -> Route {
        let pts = route
            .path
            .points()
            .iter()
            .map(|p| Point::origin() + rotate(p.coords, angle) + shift)
            .collect();
        Route {
            path: Polyline::new(pts).unwrap(),
            ..route.clone()
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        /// Conflicts are properties of the geometry, not of where the
        /// network sits: moving every route by one rigid motion moves the
        /// conflict points with them and leaves every route distance, kind
        /// and shared length as it was, and the entry lanes and splits too.
        #[test]
        fn conflicts_are_invariant_under_rigid_motions(
            which in 0usize..10,
            angle in -PI..PI,
            x in -5_000.0f64..5_000.0,
            y in -5_000.0f64..5_000.0,
        ) {
            let (_, routes) = variants()[which].1.build().unwrap();
            let shift = Vector::new(x, y);
            let moved_routes: Vec<Route> = routes.iter().map(|r| moved(r, angle, shift)).collect();
            let (a, b) = (RoadLayout::new(routes), RoadLayout::new(moved_routes));
            prop_assert_eq!(a.conflicts.len(), b.conflicts.len());
            let eps = 1e-6;
            for (c, d) in a.conflicts.iter().zip(&b.conflicts) {
                prop_assert_eq!((c.kind, c.routes), (d.kind, d.routes));
                prop_assert!((c.at[0] - d.at[0]).abs() < eps && (c.at[1] - d.at[1]).abs() < eps,
                    "{:?} vs {:?}", c, d);
                prop_assert!((c.shared_m - d.shared_m).abs() < eps);
                let p = Point::origin() + rotate(c.point.coords, angle) + shift;
                prop_assert!((p - d.point).norm() < eps, "{:?} vs {:?}", p, d.point);
            }
            let lanes = |l: &RoadLayout| l.lanes.iter().map(|l| l.routes.clone()).collect::<Vec<_>>();
            prop_assert_eq!(lanes(&a), lanes(&b));
            prop_assert_eq!(a.splits.len(), b.splits.len());
            for (s, t) in a.splits.iter().zip(&b.splits) {
                prop_assert_eq!(s.routes, t.routes);
                prop_assert!((s.shared_m - t.shared_m).abs() < eps);
            }
        }
    }
}
