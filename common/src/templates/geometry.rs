//! Plane geometry of the templates: vectors, sampled arcs, turns and lane
//! changes.

use std::f64::consts::PI;

use crate::road::Point;

use super::{Vector, ARC_MAX_STEP_RAD, ARC_SAGITTA_M};

pub(super) fn unit(angle: f64) -> Vector {
    Vector::new(angle.cos(), angle.sin())
}

pub(super) fn rotate(v: Vector, angle: f64) -> Vector {
    let (s, c) = angle.sin_cos();
    Vector::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

pub(super) fn left_of(u: Vector) -> Vector {
    Vector::new(-u.y, u.x)
}

pub(super) fn right_of(u: Vector) -> Vector {
    Vector::new(u.y, -u.x)
}

pub(super) fn cross(u: Vector, v: Vector) -> f64 {
    u.x * v.y - u.y * v.x
}

pub(super) fn angle_of(v: Vector) -> f64 {
    v.y.atan2(v.x)
}

/// The points of the arc about `centre` of `radius` (m) from angle `from`
/// (rad) through `sweep` (rad, counter-clockwise positive), both ends
/// included, in equal steps no longer than [`ARC_MAX_STEP_RAD`] and short
/// enough for [`ARC_SAGITTA_M`].
pub(super) fn arc(centre: Point, radius: f64, from: f64, sweep: f64) -> Vec<Point> {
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
pub(super) fn turn(p1: Point, u1: Vector, p2: Point, u2: Vector) -> Option<Vec<Point>> {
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
pub(super) fn lane_change(p1: Point, p2: Point, u: Vector) -> Vec<Point> {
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
