//! Parallel lanes that end one after the other in lane changes: the road
//! shared by [`LaneDrop`] and [`OnRamp`].
//!
//! [`LaneDrop`]: super::LaneDrop
//! [`OnRamp`]: super::OnRamp

use crate::road::{Point, RoadError};

use super::builder::{Anchor, Builder};
use super::geometry::lane_change;
use super::validate::range;
use super::{Vector, LANE_WIDTH_M, LENGTH_MAX_M, MIN_WEAVE_M};

/// Where lane `i` (0-based, lane 1 = 0) runs at `x` (m): y = −3.5 i.
pub(super) fn lane_point(x: f64, i: usize) -> Point {
    Point::new(x, -LANE_WIDTH_M * i as f64)
}

/// The lane changes shared by [`LaneDrop`] and [`OnRamp`].
///
/// [`LaneDrop`]: super::LaneDrop
/// [`OnRamp`]: super::OnRamp
#[derive(Clone, Copy, Debug)]
pub(super) struct Taper {
    pub(super) taper_m: f64,
    pub(super) spacing_m: f64,
    pub(super) downstream_m: f64,
}

impl Taper {
    pub(super) fn validate(&self) -> Result<(), RoadError> {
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
    pub(super) fn cascade(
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
