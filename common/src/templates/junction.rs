//! The junction templates ([`TJunction`], [`FourWay`]) and the junction
//! of two-way arms they are built as.

use std::f64::consts::{FRAC_PI_2, PI};

use serde::{Deserialize, Serialize};

use crate::road::{Point, RoadError, RoadNetwork, Route, LANE_OFFSET_M};

use super::builder::{Anchor, Builder};
use super::geometry::{angle_of, right_of, turn, unit};
use super::validate::{arm_length, range};
use super::{Vector, LANE_WIDTH_M};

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
pub(super) const T_MOVEMENTS: [Movement; 6] = [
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

pub(super) const FOUR_ARMS: [&str; 4] = ["north", "east", "south", "west"];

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

/// One movement of a junction: from arm, to arm, its name.
#[derive(Clone, Copy, Debug)]
pub(super) struct Movement(pub(super) usize, pub(super) usize, pub(super) &'static str);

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
pub(super) fn corner_stop(gamma: f64, corner_m: f64) -> f64 {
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
