//! Piecewise-cubic motion plans.
//!
//! Every plan the model makes has an acceleration that is linear in time on
//! each piece (see DESIGN.md, "Useful closed forms"), so a plan is a list of
//! [`Segment`]s with constant jerk. Positions, speeds, energies and the gap
//! between two plans are then exact closed forms: no numerical integration
//! anywhere in the model.

use serde::{Deserialize, Serialize};

/// A piece of motion with constant jerk, starting at time `t0`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Start time (s) relative to the plan's observation time.
    pub t0: f64,
    /// Duration (s), ≥ 0.
    pub dur: f64,
    /// Route distance (m) at the start.
    pub s0: f64,
    /// Speed (m/s) at the start.
    pub v0: f64,
    /// Acceleration (m/s²) at the start.
    pub a0: f64,
    /// Jerk (m/s³), constant over the segment.
    pub jerk: f64,
}

/// Kinematic state at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Kinematics {
    /// Route distance (m).
    pub s: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Acceleration (m/s²).
    pub a: f64,
}

impl Segment {
    /// End time (s).
    pub fn t1(&self) -> f64 {
        self.t0 + self.dur
    }

    /// State at local time `tau` (s) after the segment's start.
    pub fn at_local(&self, tau: f64) -> Kinematics {
        let (a, j) = (self.a0, self.jerk);
        Kinematics {
            s: self.s0 + tau * (self.v0 + tau * (a / 2.0 + tau * j / 6.0)),
            v: self.v0 + tau * (a + tau * j / 2.0),
            a: a + j * tau,
        }
    }

    /// `∫ u² dt` over the segment (m²/s³).
    pub fn energy(&self) -> f64 {
        let (a, j, d) = (self.a0, self.jerk, self.dur);
        d * (a * a + d * (a * j + d * j * j / 3.0))
    }
}

/// The most pieces a [`Trajectory`] holds. The model's plans have at most
/// three (brake, wait, pull away).
pub const MAX_PIECES: usize = 3;

/// A plan: contiguous segments from `t = 0`; after the last segment the
/// vehicle holds its final speed (zero acceleration) forever.
///
/// The pieces live inline, not on the heap: the planner builds a trajectory
/// at every candidate entry of every follower search, and an allocation
/// there cost more than the gap check itself.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Trajectory {
    /// The first `len` are the pieces; the rest stay at their default.
    pieces: [Segment; MAX_PIECES],
    len: usize,
    /// Final state, the start of the constant-speed tail.
    end: Kinematics,
    end_t: f64,
}

impl Trajectory {
    /// An empty plan at rest at the origin.
    pub fn new(v0: f64) -> Self {
        Self {
            pieces: [Segment::default(); MAX_PIECES],
            len: 0,
            end: Kinematics {
                s: 0.0,
                v: v0,
                a: 0.0,
            },
            end_t: 0.0,
        }
    }

    /// Appends a piece of motion with starting acceleration `a0` and jerk
    /// `jerk`, lasting `dur` seconds. Zero-length pieces are dropped.
    ///
    /// # Panics
    ///
    /// When the trajectory already holds [`MAX_PIECES`] pieces (like
    /// indexing past a slice: the planner's shapes never do).
    pub fn push(&mut self, dur: f64, a0: f64, jerk: f64) {
        if dur <= 0.0 {
            return;
        }
        assert!(
            self.len < MAX_PIECES,
            "a trajectory holds at most {MAX_PIECES} pieces"
        );
        let seg = Segment {
            t0: self.end_t,
            dur,
            s0: self.end.s,
            v0: self.end.v,
            a0,
            jerk,
        };
        let end = seg.at_local(dur);
        self.end = Kinematics {
            s: end.s,
            v: end.v,
            a: 0.0,
        };
        self.end_t = seg.t1();
        self.pieces[self.len] = seg;
        self.len += 1;
    }

    /// The pieces, in time order.
    pub fn segments(&self) -> &[Segment] {
        &self.pieces[..self.len]
    }

    /// Time (s) at which the last piece ends.
    pub fn end_time(&self) -> f64 {
        self.end_t
    }

    /// State at time `t` (s); before 0 the start state, after the end the
    /// constant-speed tail.
    pub fn at(&self, t: f64) -> Kinematics {
        match self.segment_index(t) {
            Some(i) => {
                let seg = &self.segments()[i];
                seg.at_local((t - seg.t0).clamp(0.0, seg.dur))
            }
            None if t <= 0.0 => self.start(),
            None => Kinematics {
                s: self.end.s + self.end.v * (t - self.end_t),
                v: self.end.v,
                a: 0.0,
            },
        }
    }

    /// State at `t = 0`.
    pub fn start(&self) -> Kinematics {
        self.segments()
            .first()
            .map(|s| Kinematics {
                s: s.s0,
                v: s.v0,
                a: s.a0,
            })
            .unwrap_or(self.end)
    }

    /// Jerk in force at time `t` (s).
    fn jerk_at(&self, t: f64) -> f64 {
        self.segment_index(t)
            .map_or(0.0, |i| self.segments()[i].jerk)
    }

    fn segment_index(&self, t: f64) -> Option<usize> {
        if self.segments().is_empty() || t < 0.0 || t > self.end_t {
            return None;
        }
        let i = self.segments().partition_point(|s| s.t1() < t);
        Some(i.min(self.segments().len() - 1))
    }

    /// `∫ u² dt` (m²/s³) over the whole plan (the tail contributes nothing).
    pub fn energy(&self) -> f64 {
        self.segments().iter().map(Segment::energy).sum()
    }

    /// `leader(t) + offset − self(t)` (m) at time `t` (s): the distance from
    /// this vehicle's front to its leader's, as [`Trajectory::min_gap_to`]
    /// computes it at its breakpoints, to the bit.
    pub fn gap_at(&self, leader: &Trajectory, offset: f64, t: f64) -> f64 {
        leader.at(t).s + offset - self.at(t).s
    }

    /// Minimum over `t ∈ [0, t_end]` of `leader(t) + offset − self(t)`, the
    /// distance (m) from this vehicle's front to its leader's front when the
    /// leader's route distance is shifted by `offset` into this vehicle's
    /// coordinate. Exact: on every piece the difference is a cubic, and its
    /// minimum is at an end or at a root of its derivative.
    pub fn min_gap_to(&self, leader: &Trajectory, offset: f64, t_end: f64) -> f64 {
        // The breakpoints, on the stack (this runs at every candidate entry
        // of every follower search).
        let mut buf = [0.0_f64; 2 * MAX_PIECES + 2];
        let mut len = 0;
        let all = std::iter::once(0.0)
            .chain(self.segments().iter().map(Segment::t1))
            .chain(leader.segments().iter().map(Segment::t1))
            .chain(std::iter::once(t_end));
        for t in all.filter(|t| *t >= 0.0 && *t <= t_end) {
            buf[len] = t;
            len += 1;
        }
        let breaks = &mut buf[..len];
        breaks.sort_unstable_by(f64::total_cmp);
        let mut kept = 0;
        for i in 0..breaks.len() {
            if kept == 0 || breaks[i] != breaks[kept - 1] {
                breaks[kept] = breaks[i];
                kept += 1;
            }
        }
        let breaks = &breaks[..kept];
        let gap = |t: f64| self.gap_at(leader, offset, t);
        let mut best = gap(0.0);
        for w in breaks.windows(2) {
            let (ta, tb) = (w[0], w[1]);
            best = best.min(gap(tb));
            let mid = 0.5 * (ta + tb);
            let (l, f) = (leader.at(ta), self.at(ta));
            // g'(τ) = dv + da·τ + dj·τ²/2 on this piece.
            let dv = l.v - f.v;
            let da = leader.at(mid).a
                - self.at(mid).a
                - (leader.jerk_at(mid) - self.jerk_at(mid)) * (mid - ta);
            let dj = leader.jerk_at(mid) - self.jerk_at(mid);
            for tau in quadratic_roots(dj / 2.0, da, dv) {
                if tau > 0.0 && ta + tau < tb {
                    best = best.min(gap(ta + tau));
                }
            }
        }
        best
    }
}

/// Real roots of `a·x² + b·x + c` (a linear or constant equation when `a` is
/// zero; no roots for the zero polynomial, whose extrema are its ends), at
/// most two, as an iterator that does not allocate.
fn quadratic_roots(a: f64, b: f64, c: f64) -> impl Iterator<Item = f64> {
    const TINY: f64 = 1e-12;
    let roots = if a.abs() < TINY {
        if b.abs() < TINY {
            [None, None]
        } else {
            [Some(-c / b), None]
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            [None, None]
        } else {
            let sq = disc.sqrt();
            // The numerically stable pair of roots.
            let q = -0.5 * (b + b.signum() * sq);
            [Some(q / a), (q.abs() > TINY).then(|| c / q)]
        }
    };
    roots.into_iter().flatten()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_jerk_segment_matches_closed_form() {
        let mut tr = Trajectory::new(2.0);
        tr.push(2.0, 1.0, -0.5);
        let k = tr.at(2.0);
        // s = 2·2 + 1·4/2 − 0.5·8/6
        assert!((k.s - (4.0 + 2.0 - 4.0 / 6.0)).abs() < 1e-12);
        assert!((k.v - (2.0 + 2.0 - 1.0)).abs() < 1e-12);
        // ∫(1 − 0.5t)² dt over [0,2] = 2 − 2 + 8/12
        assert!((tr.energy() - (2.0 / 3.0)).abs() < 1e-12);
        // the tail holds the final speed
        let tail = tr.at(3.0);
        assert!((tail.s - (k.s + k.v)).abs() < 1e-12 && tail.a == 0.0);
    }

    #[test]
    fn min_gap_finds_interior_minimum() {
        // Leader brakes to rest from 4 m/s at 2 m/s²; follower cruises at 4 m/s
        // and then brakes at 2 m/s² one second later.
        let mut leader = Trajectory::new(4.0);
        leader.push(2.0, -2.0, 0.0);
        let mut follower = Trajectory::new(4.0);
        follower.push(1.0, 0.0, 0.0);
        follower.push(2.0, -2.0, 0.0);
        // Gap starts at 10 m, loses 4 m during the first second, and is
        // restored by nothing: final gap is 10 − 4 = 6 m.
        let g = follower.min_gap_to(&leader, 10.0, 5.0);
        assert!((g - 6.0).abs() < 1e-9, "{g}");
        // Dense sampling never finds a smaller gap.
        let sampled = (0..=5000)
            .map(|i| i as f64 * 1e-3)
            .map(|t| leader.at(t).s + 10.0 - follower.at(t).s)
            .fold(f64::INFINITY, f64::min);
        assert!(g <= sampled + 1e-9);
    }
}
