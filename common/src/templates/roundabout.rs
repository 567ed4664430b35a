//! The roundabout template ([`Roundabout`]).

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use serde::{Deserialize, Serialize};

use crate::road::{Point, RoadError, RoadNetwork, Route, LANE_OFFSET_M};

use super::builder::Builder;
use super::geometry::{arc, rotate, unit};
use super::validate::{arm_length, param, range};
use super::{Vector, MIN_RING_GAP_M};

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
