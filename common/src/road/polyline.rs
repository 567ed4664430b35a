//! Piecewise-linear paths ([`Polyline`]) and their segments.

use nalgebra::Vector2;

use super::{Point, RoadError, TOLERANCE_M};

/// A position and a direction of travel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Heading (rad, `atan2(dy, dx)`, in `(-π, π]`).
    pub heading: f64,
}

/// A piecewise-linear path with its cumulative arc length.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    pub(super) points: Vec<Point>,
    /// `cumulative[i]` is the arc length (m) from the first point to point `i`.
    cumulative: Vec<f64>,
}

/// One segment of a polyline, with its place along it.
#[derive(Clone, Copy, Debug)]
pub(super) struct Segment {
    pub(super) start: Point,
    /// Unit tangent.
    pub(super) dir: Vector2<f64>,
    /// Arc length (m) at `start`.
    pub(super) s0: f64,
    /// Length (m).
    pub(super) len: f64,
}

impl Polyline {
    /// A polyline through `points`: at least two, all finite, and no
    /// segment shorter than [`TOLERANCE_M`].
    pub fn new(points: Vec<Point>) -> Result<Self, RoadError> {
        if points.len() < 2 {
            return Err(RoadError::TooFewPoints {
                count: points.len(),
            });
        }
        if let Some(index) = points
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(RoadError::NonFinitePoint { index });
        }
        let mut cumulative = Vec::with_capacity(points.len());
        let mut s = 0.0;
        cumulative.push(s);
        for (index, w) in points.windows(2).enumerate() {
            let len = (w[1] - w[0]).norm();
            if len < TOLERANCE_M {
                return Err(RoadError::ZeroLengthSegment { index });
            }
            s += len;
            cumulative.push(s);
        }
        Ok(Self { points, cumulative })
    }

    /// Joins polylines end to start. Each part must start within
    /// [`TOLERANCE_M`] of where the previous one ends; the duplicate joint
    /// point is dropped (the previous part's end is kept).
    pub fn concat<'a>(parts: impl IntoIterator<Item = &'a Polyline>) -> Result<Self, RoadError> {
        let mut points: Vec<Point> = Vec::new();
        for (part, line) in parts.into_iter().enumerate() {
            match points.last() {
                None => points.extend_from_slice(&line.points),
                Some(end) => {
                    let gap_m = (line.start() - end).norm();
                    if gap_m > TOLERANCE_M {
                        return Err(RoadError::Disjoint { part, gap_m });
                    }
                    points.extend_from_slice(&line.points[1..]);
                }
            }
        }
        Self::new(points)
    }

    /// Total arc length (m).
    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// The vertices (m).
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// The first vertex (m).
    pub fn start(&self) -> Point {
        self.points[0]
    }

    /// The last vertex (m).
    pub fn end(&self) -> Point {
        self.points[self.points.len() - 1]
    }

    /// The pose at arc length `s` (m). Before the start (`s < 0`) and past
    /// the end (`s > length`) the path is extended along its first and last
    /// segments' tangents: vehicles appear before a route's start and leave
    /// past its end.
    pub fn pose_at(&self, s: f64) -> Pose {
        // The last vertex at or before `s`, but never the final one, so
        // that `s` past the end falls on the last segment.
        let i = self
            .cumulative
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .min(self.points.len() - 2);
        let seg = self.segment(i);
        Pose {
            position: seg.start + seg.dir * (s - seg.s0),
            heading: seg.dir.y.atan2(seg.dir.x),
        }
    }

    /// Segment `i`; `i` must be below `points.len() - 1`.
    fn segment(&self, i: usize) -> Segment {
        let start = self.points[i];
        let len = self.cumulative[i + 1] - self.cumulative[i];
        Segment {
            start,
            dir: (self.points[i + 1] - start) / len,
            s0: self.cumulative[i],
            len,
        }
    }

    pub(super) fn segments(&self) -> impl Iterator<Item = Segment> + '_ {
        (0..self.points.len() - 1).map(|i| self.segment(i))
    }

    /// Distance (m) from `p` to the part of the path between arc lengths
    /// `window[0]` and `window[1]` (m), clamped to the path.
    pub fn distance_within(&self, p: Point, window: [f64; 2]) -> f64 {
        let [lo, hi] = [window[0].max(0.0), window[1].min(self.length())];
        self.segments()
            .filter(|seg| seg.s0 + seg.len >= lo && seg.s0 <= hi)
            .map(|seg| {
                let t = (p - seg.start).dot(&seg.dir);
                let t = t.clamp((lo - seg.s0).max(0.0), (hi - seg.s0).min(seg.len));
                (seg.start + seg.dir * t - p).norm()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

impl Segment {
    /// The segment's axis-aligned bounding box: lowest and highest corner.
    pub(super) fn bounds(&self) -> [Point; 2] {
        let end = self.start + self.dir * self.len;
        [
            Point::new(self.start.x.min(end.x), self.start.y.min(end.y)),
            Point::new(self.start.x.max(end.x), self.start.y.max(end.y)),
        ]
    }
}
