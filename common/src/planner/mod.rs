//! The traversal policy: one vehicle's plan through one conflict zone.
//!
//! Given a vehicle's observed speed `v0` and its distance `x = d − z` to the
//! zone entry, and the earliest entry time an order requires of it, the
//! planner returns the plan of DESIGN.md ("The traversal policy"):
//!
//! - **approach**: the least-`∫u²dt` motion from `(0, v0)` to `(x, v_in)`,
//!   either *direct* (acceleration linear in time, both end speeds fixed) or
//!   *stop-and-go* (come to rest, wait, start again; each phase the
//!   free-time optimum `v^{3/2}` linear in distance);
//! - **crossing** at the constant speed `v_in` through the zone, so that
//!   `t_out = t_in + (2z + L)/v_in`;
//! - **entry time** `t_in = max(T_free, T_req)`, where `T_free` is the
//!   vehicle's own energy-optimal pace.
//!
//! Two refinements make the policy a well-defined function that every agent
//! computes identically and that the exact solver can rely on:
//!
//! 1. An entry that an order delays (`T_req > T_free`) is rounded up to the
//!    entry-time grid (`Params::entry_time_quantum_s`); if the plan there is
//!    infeasible (a bound, or the gap to a leader), the next grid points are
//!    tried, up to `T_free + entry_search_horizon_s`. The candidate set is
//!    fixed, so the first feasible entry never comes earlier when `T_req`
//!    comes later.
//! 2. At each candidate the cheaper branch is chosen *before* the gap to a
//!    leader is checked, and a failed check rejects the candidate. So the
//!    energy is a non-decreasing function of `T_req` (the direct branch's
//!    energy grows with `T` up to `T_sg = 3x(√v0+√v_in)/(v0^{3/2}+v_in^{3/2})`,
//!    where it meets the constant stop-and-go energy), and so is `t_out`.
//!    Those two monotonicities are what make the dynamic program exact.
//!
//! The entry speed `v_in` is the clamp of the free-end optimum
//! `(3x/T − v0)/2` into `[v_lo, v_hi]`: `v_lo` is `v_c`, lowered to what the
//! vehicle can reach within `a_max` when it is slow and close; `v_hi` is
//! `v_max`, lowered to the leader's entry speed so that a follower never
//! closes in after the zone.

use serde::{Deserialize, Serialize};

use crate::trajectory::Trajectory;
use crate::Params;

/// Numerical slack for feasibility checks: bounds are met to within this.
const TOL: f64 = 1e-9;

/// One vehicle's view of one conflict zone at the observation time `t = 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Approach {
    /// Distance (m) from the vehicle's front to the zone entry, `x = d − z`;
    /// negative when the front is already inside the zone.
    pub entry_m: f64,
    /// Speed (m/s), in `[0, v_max]`.
    pub speed_mps: f64,
}

/// Which shape a plan has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlanKind {
    /// Acceleration linear in time all the way to the entry (includes
    /// cruising, where it is zero).
    Direct,
    /// Brake to rest, wait, accelerate to the entry speed.
    StopAndGo,
    /// The front is already inside the zone: hold speed (or accelerate at
    /// `a_max` to `v_c`) until the rear is out. Cannot wait.
    InZone,
}

/// A vehicle's plan through one zone, with times relative to the
/// observation time. `Copy` and allocation-free: the solver makes many;
/// [`Plan::trajectory`] builds the segments when they are needed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The plan's shape.
    pub kind: PlanKind,
    /// Entry time (s). For [`PlanKind::InZone`] it is in the past: the
    /// front's distance past the entry at its current speed (no earlier
    /// than 10 s per metre at rest), so that a follower's headway counts
    /// from when its leader entered, not from now.
    pub t_in: f64,
    /// Time (s) at which the rear leaves the zone.
    pub t_out: f64,
    /// Speed (m/s) at the entry, held through the zone (for
    /// [`PlanKind::InZone`], the speed it leaves with).
    pub v_in: f64,
    /// `∫u²dt` (m²/s³) from the observation time to `t_out`.
    pub energy: f64,
    /// Speed (m/s) at the observation time.
    v0: f64,
    /// Initial acceleration (m/s²) and jerk (m/s³) of the first piece.
    a0: f64,
    jerk0: f64,
    /// Duration (s) of the first piece.
    dur0: f64,
    /// Duration (s) of the wait at rest (stop-and-go only).
    wait: f64,
    /// Duration (s) and jerk (m/s³) of the final acceleration from rest
    /// (stop-and-go only).
    dur2: f64,
    jerk2: f64,
    /// Route distance (m) where a stop-and-go plan rests.
    rest_at: f64,
}

impl Plan {
    /// The plan's motion from `t = 0`; after its pieces the vehicle holds
    /// `v_in` (or its final speed) through the zone and beyond.
    pub fn trajectory(&self) -> Trajectory {
        let mut tr = Trajectory::new(self.v0);
        tr.push(self.dur0, self.a0, self.jerk0);
        if self.kind == PlanKind::StopAndGo {
            tr.push(self.wait, 0.0, 0.0);
            tr.push(self.dur2, 0.0, self.jerk2);
        }
        tr
    }

    /// Route distance (m) at which a stop-and-go plan rests.
    pub fn rest_position_m(&self) -> Option<f64> {
        (self.kind == PlanKind::StopAndGo).then_some(self.rest_at)
    }

    /// Acceleration (m/s²) the plan asks for at time `t` (s).
    pub fn accel_at(&self, t: f64) -> f64 {
        self.trajectory().at(t).a
    }
}

/// The plan of a vehicle's leader on the same lane, as a constraint.
#[derive(Clone, Copy, Debug)]
pub struct Leader<'a> {
    /// The leader's plan at the same zone.
    pub plan: &'a Plan,
    /// How far (m) the leader's front is ahead of the follower's front at
    /// the observation time (`D_follower − D_leader`).
    pub offset_m: f64,
}

/// A vehicle's own pace, free of any order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeEntry {
    /// `T_free` (s): entry time of the energy-optimal free approach; 0 when
    /// the front is already inside the zone.
    pub t_in: f64,
    /// Lowest entry speed (m/s) the vehicle plans with: `v_c`, or what it
    /// can reach by the entry when it is slow and close.
    pub v_lo: f64,
}

/// Peak acceleration (m/s²) of the free-time profile from `v0` to `v1` over
/// `x` (where it is largest: at the end, `u = (2/3)·B·√v` with
/// `B = (v1^{3/2} − v0^{3/2})/x`).
fn free_profile_peak(v0: f64, v1: f64, x: f64) -> f64 {
    (2.0 / 3.0) * (v1.powf(1.5) - v0.powf(1.5)) * v1.sqrt() / x
}

/// Time (s) of the free-time profile from `v0` to `v1` over `x`.
fn free_profile_time(v0: f64, v1: f64, x: f64) -> f64 {
    let den = v1.powf(1.5) - v0.powf(1.5);
    if den.abs() < 1e-12 {
        x / v0.max(1e-12)
    } else {
        3.0 * x * (v1.sqrt() - v0.sqrt()) / den
    }
}

/// The lowest entry speed for a vehicle at `(x, v0)`, no higher than `cap`.
fn entry_speed_floor(x: f64, v0: f64, cap: f64, p: &Params) -> f64 {
    let target = p.v_cross_mps.min(cap);
    if v0 >= target || free_profile_peak(v0, target, x) <= p.a_max_mps2 {
        return target;
    }
    // The peak grows with v1: bisect for the fastest reachable entry speed.
    let (mut lo, mut hi) = (v0, target);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if free_profile_peak(v0, mid, x) <= p.a_max_mps2 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// `T_free` and the entry-speed floor of a vehicle.
pub fn free_entry(a: &Approach, p: &Params) -> FreeEntry {
    let (x, v0) = (a.entry_m, a.speed_mps);
    if x <= 0.0 {
        return FreeEntry {
            t_in: 0.0,
            v_lo: v0,
        };
    }
    let v_lo = entry_speed_floor(x, v0, p.v_max_mps, p);
    let t_in = if v0 >= v_lo {
        x / v0
    } else {
        free_profile_time(v0, v_lo, x)
    };
    FreeEntry { t_in, v_lo }
}

/// The policy's plan for a vehicle that may enter no earlier than `t_req`
/// (s; `-inf` when nothing precedes it), behind `leader` if it has one on
/// its lane. `None` when no feasible plan exists: the front is inside the
/// zone but the order makes it wait, or nothing on the entry grid up to
/// the search horizon satisfies the bounds and the gap to the leader.
pub fn plan(a: &Approach, t_req: f64, leader: Option<Leader<'_>>, p: &Params) -> Option<Plan> {
    Planner::new(a, leader, p).plan(t_req)
}

/// How [`Planner::search`] judges a follower's stop-and-go candidates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Search {
    /// By their grid index, against the bisected first one that keeps the
    /// gap ([`StopAndGoGaps`]).
    Bisect,
    /// One gap check each: the definition, which the tests compare with.
    #[cfg_attr(not(test), allow(dead_code))]
    Every,
}

/// One vehicle's [`plan`] behind one leader (or none), prepared once for
/// any required entry: its pace, its bounds and its stop-and-go shape do
/// not depend on the entry an order requires. The solver asks the same
/// vehicle behind the same leader for many required entries.
#[derive(Clone, Copy, Debug)]
pub struct Planner {
    x: f64,
    v0: f64,
    occ: f64,
    /// The entry the leader's headway requires (s), −∞ without a leader.
    t_min: f64,
    v_lo: f64,
    v_hi: f64,
    t_start: f64,
    horizon: f64,
    stop: Option<StopShape>,
    /// The leader's trajectory, its offset (m) and the gap (m) to keep.
    check: Option<(Trajectory, f64, f64)>,
    p: Params,
}

impl Planner {
    /// What [`plan`] needs for vehicle `a` behind `leader`, whatever the
    /// required entry.
    pub fn new(a: &Approach, leader: Option<Leader<'_>>, p: &Params) -> Self {
        let (x, v0) = (a.entry_m, a.speed_mps);
        let t_min = leader.map_or(f64::NEG_INFINITY, |l| l.plan.t_in + p.follow_headway_s);
        if x <= 0.0 {
            // inside the zone: `search` plans it there and needs nothing else
            return Self {
                x,
                v0,
                occ: p.occupancy_m(),
                t_min,
                v_lo: 0.0,
                v_hi: 0.0,
                t_start: 0.0,
                horizon: 0.0,
                stop: None,
                check: None,
                p: *p,
            };
        }
        let free = free_entry(a, p);
        let v_hi = leader.map_or(p.v_max_mps, |l| l.plan.v_in.min(p.v_max_mps));
        let v_lo = free.v_lo.min(v_hi);
        let gap_req = leader.map(|l| p.gap_min_m.min(l.offset_m - p.length_m));
        // A follower may not rest closer to its leader's resting place than the gap.
        let rest_cap = leader
            .and_then(|l| {
                l.plan
                    .rest_position_m()
                    .map(|r| r + l.offset_m - p.length_m - gap_req.unwrap_or(0.0))
            })
            .unwrap_or(f64::INFINITY);
        // The earliest sensible entry: the free-time optimum towards the entry
        // speed nearest v0 in [v_lo, v_hi]. Without a leader this is T_free; a
        // slower leader lowers v_hi and so can make it later. From here on the
        // direct branch's energy only grows with the entry time.
        let t_start = {
            let v1 = v0.clamp(v_lo, v_hi);
            if (v1 - v0).abs() < 1e-12 {
                x / v0
            } else {
                free_profile_time(v0, v1, x)
            }
        };
        let check = match (leader, gap_req) {
            (Some(l), Some(g)) => Some((l.plan.trajectory(), l.offset_m, g)),
            _ => None,
        };
        let stop = stop_shape(
            x,
            v0,
            v_lo,
            rest_cap,
            check.as_ref().map(|(tr, off, g)| (tr, *off, *g)),
            p,
        );
        Self {
            x,
            v0,
            occ: p.occupancy_m(),
            t_min,
            v_lo,
            v_hi,
            t_start,
            horizon: t_start + p.entry_search_horizon_s,
            stop,
            check,
            p: *p,
        }
    }

    /// The plan for a required entry `t_req` (s), as [`plan`].
    pub fn plan(&self, t_req: f64) -> Option<Plan> {
        self.search(t_req, Search::Bisect)
    }

    fn search(&self, t_req: f64, how: Search) -> Option<Plan> {
        let (x, v0, occ, p) = (self.x, self.v0, self.occ, &self.p);
        let t_req = t_req.max(self.t_min);
        if x <= 0.0 {
            return (t_req <= TOL).then(|| in_zone_plan(x, v0, occ, p));
        }
        let (v_lo, v_hi, t_start, horizon) = (self.v_lo, self.v_hi, self.t_start, self.horizon);
        // No entry at an unbounded (or undefined) time: a free time that
        // never comes (a speed of 1e-12 m/s braked towards a leader that
        // enters at rest) once ran this grid from i64::MAX, wrapped, for
        // good — a property test hung on it.
        if !(t_start.is_finite() && horizon.is_finite()) {
            return None;
        }
        let q = p.entry_time_quantum_s;
        // Candidates: T_free itself when the order does not delay the vehicle,
        // then the grid points k·q after max(T_free, T_req), by integer index so
        // that rounding can never repeat a candidate.
        let start = t_req.max(t_start);
        let mut k = (start / q).ceil() as i64;
        let mut t = if t_req <= t_start {
            t_start
        } else {
            (k as f64 * q).max(t_start)
        };
        let gap_ok = |plan: &Plan| {
            self.check.as_ref().is_none_or(|(lead, off, g)| {
                let tr = plan.trajectory();
                let keeps = |gap: f64| gap - p.length_m >= g - TOL;
                // The gap where the follower enters and where it leaves
                // are two of the breakpoints `min_gap_to` looks at, to the
                // bit: a candidate that fails there is rejected for two
                // evaluations instead of the whole minimum.
                keeps(tr.gap_at(lead, *off, tr.end_time()))
                    && keeps(tr.gap_at(lead, *off, plan.t_out))
                    && keeps(tr.min_gap_to(lead, *off, plan.t_out))
            })
        };
        // A stop-and-go plan that keeps the gap at entry `t` keeps it at every
        // later entry too (see `StopAndGoGaps`), so the grid index from which
        // it does is found by bisection, and a stop-and-go candidate is judged
        // by its index alone. Only direct candidates need a gap check each.
        // The result is the same as checking every candidate: an infeasible
        // search used to make one gap check per grid point of the horizon.
        let stop_and_go_at = |t: f64| {
            self.stop
                .as_ref()
                .and_then(|sh| stop_and_go_plan(sh, v0, t, occ))
        };
        let bisect = how == Search::Bisect && self.check.is_some();
        let mut sg = StopAndGoGaps::new(k, (horizon / q).floor() as i64);
        while t <= horizon {
            let direct = direct_plan(x, v0, t, v_lo, v_hi, occ, p);
            let stopping = stop_and_go_at(t);
            // The cheaper branch first; the direct one on a tie.
            let chosen = match (direct, stopping) {
                (Some(d), Some(s)) => Some(if s.energy < d.energy { s } else { d }),
                (d, s) => d.or(s),
            };
            if let Some(plan) = chosen {
                let on_grid = t == k as f64 * q;
                let ok = if plan.kind == PlanKind::StopAndGo && on_grid && bisect {
                    sg.keeps_gap_at(k, |j| {
                        stop_and_go_at(j as f64 * q).is_some_and(|s| gap_ok(&s))
                    })
                } else {
                    gap_ok(&plan)
                };
                if ok {
                    return Some(plan);
                }
            }
            if t >= k as f64 * q {
                k = k.checked_add(1)?;
            }
            t = k as f64 * q;
        }
        None
    }
}

/// Where on the entry grid a follower's stop-and-go plan starts to keep
/// its gap to the leader, found by bisection on first use.
///
/// The stop-and-go shape does not depend on the entry time: a later entry
/// `t + Δ` brakes the same way, rests `Δ` longer, and pulls away the same
/// way `Δ` later. While it brakes the gap is the same; while it rests the
/// leader, which never reverses, only gets further ahead; and from then on
/// the follower is where it was `Δ` earlier, while the leader is no nearer.
/// So if the plan keeps the gap at one entry, it keeps it at every later
/// one: the grid indices that keep it are a final run of the grid.
#[derive(Debug)]
struct StopAndGoGaps {
    /// The grid indices searched: the first candidate's and the horizon's.
    k_first: i64,
    k_last: i64,
    /// The first index that keeps the gap, once searched (`i64::MAX`: none).
    first: Option<i64>,
}

impl StopAndGoGaps {
    fn new(k_first: i64, k_last: i64) -> Self {
        Self {
            k_first,
            k_last,
            first: None,
        }
    }

    /// Whether the stop-and-go plan entering at grid index `k` keeps the
    /// gap, where `keeps(j)` checks index `j` itself.
    fn keeps_gap_at(&mut self, k: i64, mut keeps: impl FnMut(i64) -> bool) -> bool {
        let (k_first, k_last) = (self.k_first, self.k_last);
        let first = *self.first.get_or_insert_with(|| {
            if k_last < k_first || !keeps(k_last) {
                return i64::MAX;
            }
            let (mut lo, mut hi) = (k_first, k_last);
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if keeps(mid) {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            hi
        });
        k >= first
    }
}

/// Direct approach: `u(t) = c1 + c2·t`, reaching `(x, v1)` at `t`.
fn direct_plan(
    x: f64,
    v0: f64,
    t: f64,
    v_lo: f64,
    v_hi: f64,
    occ: f64,
    p: &Params,
) -> Option<Plan> {
    let v1 = ((3.0 * x / t - v0) / 2.0).clamp(v_lo, v_hi);
    if v1 <= 0.0 {
        return None;
    }
    let (dx, dv) = (x - v0 * t, v1 - v0);
    let c1 = (6.0 * dx - 2.0 * dv * t) / (t * t);
    let c2 = 2.0 * (dv - c1 * t) / (t * t);
    let u_end = c1 + c2 * t;
    let accel_ok = |u: f64| u >= -p.b_comf_mps2 - TOL && u <= p.a_max_mps2 + TOL;
    if !accel_ok(c1) || !accel_ok(u_end) {
        return None;
    }
    // Extreme speed where u = 0 inside the approach.
    if c2 != 0.0 {
        let ts = -c1 / c2;
        if ts > 0.0 && ts < t {
            let vs = v0 + c1 * ts + 0.5 * c2 * ts * ts;
            if vs < -TOL || vs > p.v_max_mps + TOL {
                return None;
            }
        }
    }
    let energy = t * (c1 * c1 + t * (c1 * c2 + t * c2 * c2 / 3.0));
    Some(Plan {
        kind: PlanKind::Direct,
        t_in: t,
        t_out: t + occ / v1,
        v_in: v1,
        energy,
        v0,
        a0: c1,
        jerk0: c2,
        dur0: t,
        wait: 0.0,
        dur2: 0.0,
        jerk2: 0.0,
        rest_at: 0.0,
    })
}

/// The shape of a stop-and-go approach, which does not depend on the entry
/// time (only the wait at rest does).
#[derive(Clone, Copy, Debug)]
struct StopShape {
    v1: f64,
    x1: f64,
    t1: f64,
    t2: f64,
    a0: f64,
    jerk0: f64,
    jerk2: f64,
    energy: f64,
}

/// Chooses where a stop-and-go approach rests: the energy-optimal split of
/// the distance (`v0^{3/2} : v1^{3/2}`) if the bounds and the leader allow
/// it, else the nearest earlier resting place, on a fixed ladder of eight
/// steps down to the shortest comfortable stop, whose braking phase keeps
/// the gap to the leader. The choice is independent of the entry time, so
/// the stop-and-go energy is one constant per call.
fn stop_shape(
    x: f64,
    v0: f64,
    v1: f64,
    rest_cap: f64,
    leader: Option<(&Trajectory, f64, f64)>,
    p: &Params,
) -> Option<StopShape> {
    // Each phase's peak acceleration is (2/3)·v²/length: at the start of the
    // braking phase and at the end of the accelerating one.
    let x1_min = (2.0 / 3.0) * v0 * v0 / p.b_comf_mps2;
    // The entry-speed floor is what the vehicle can reach from its current
    // speed; crawling up to its line, that leaves no room to stop and pull
    // away again at it, and a vehicle that must wait there would have no
    // plan at all (two such vehicles at one merge made every order
    // infeasible, and everyone stopped for good). After a stop it enters at
    // what it can reach from rest in the room left.
    let v1 = if x1_min > (x - (2.0 / 3.0) * v1 * v1 / p.a_max_mps2).min(rest_cap) + TOL {
        v1.min((1.5 * p.a_max_mps2 * (x - x1_min).max(0.0)).sqrt())
    } else {
        v1
    };
    if v1 <= 0.0 {
        return None;
    }
    let w0 = v0.powf(1.5);
    let w1 = v1.powf(1.5);
    let x2_min = (2.0 / 3.0) * v1 * v1 / p.a_max_mps2;
    let x1_max = (x - x2_min).min(rest_cap);
    if x1_min > x1_max + TOL {
        return None;
    }
    let hi = (x * w0 / (w0 + w1)).clamp(x1_min, x1_max.max(x1_min));
    let shape = |x1: f64| -> Option<StopShape> {
        let x2 = x - x1;
        if x2 <= 0.0 {
            return None;
        }
        let moving = v0 > 0.0 && x1 > 0.0;
        let (t1, a0, jerk0, e1) = if moving {
            let t1 = 3.0 * x1 / v0;
            (
                t1,
                -(2.0 / 3.0) * v0 * v0 / x1,
                (2.0 / 9.0) * v0 * v0 * v0 / (x1 * x1),
                v0 * v0 * v0 / x1,
            )
        } else {
            (0.0, 0.0, 0.0, 0.0)
        };
        Some(StopShape {
            v1,
            x1,
            t1,
            t2: 3.0 * x2 / v1,
            a0,
            jerk0,
            jerk2: (2.0 / 9.0) * v1 * v1 * v1 / (x2 * x2),
            energy: (4.0 / 9.0) * (e1 + v1 * v1 * v1 / x2),
        })
    };
    let Some((lead, offset, gap)) = leader else {
        return shape(hi);
    };
    const STEPS: u32 = 8;
    for k in 0..=STEPS {
        let x1 = hi - (hi - x1_min) * f64::from(k) / f64::from(STEPS);
        let Some(sh) = shape(x1) else { continue };
        let mut braking = Trajectory::new(v0);
        braking.push(sh.t1, sh.a0, sh.jerk0);
        // While braking and at rest: the leader never reverses, so the gap
        // at rest is smallest when the vehicle has just stopped.
        let ok = braking.min_gap_to(lead, offset, sh.t1) - p.length_m >= gap - TOL
            && lead.at(sh.t1).s + offset - x1 - p.length_m >= gap - TOL;
        if ok {
            return Some(sh);
        }
    }
    shape(hi)
}

/// The stop-and-go plan of `shape` entering at `t`, if there is time.
fn stop_and_go_plan(shape: &StopShape, v0: f64, t: f64, occ: f64) -> Option<Plan> {
    if t + TOL < shape.t1 + shape.t2 {
        return None;
    }
    Some(Plan {
        kind: PlanKind::StopAndGo,
        t_in: t,
        t_out: t + occ / shape.v1,
        v_in: shape.v1,
        energy: shape.energy,
        v0,
        a0: shape.a0,
        jerk0: shape.jerk0,
        dur0: shape.t1,
        wait: (t - shape.t1 - shape.t2).max(0.0),
        dur2: shape.t2,
        jerk2: shape.jerk2,
        rest_at: shape.x1,
    })
}

/// A vehicle whose front is inside the zone: hold speed if at least `v_c`,
/// else accelerate at `a_max` towards `v_c`, until the rear is out.
///
/// A front can be further in than the zone the solver sees is long (`x <
/// −occ`): a member's own stretch of a zone is longer than the solver's
/// common one where a lane merges or splits there. Its rear counts as out
/// now. (Before, the root of a negative distance made the plan NaN, and
/// every agent that planned behind it panicked: nine of the 4 × 4 grid's
/// at one tick, a vehicle 14 m into a zone the solver saw as 11 m long.)
fn in_zone_plan(x: f64, v0: f64, occ: f64, p: &Params) -> Plan {
    let exit = (x + occ).max(0.0);
    let target = p.v_cross_mps.max(v0).min(p.v_max_mps);
    let a = p.a_max_mps2;
    let (dur, t_out) = if v0 >= target {
        (0.0, exit / v0.max(1e-9))
    } else {
        let t_acc = (target - v0) / a;
        let d_acc = 0.5 * (v0 + target) * t_acc;
        if d_acc >= exit {
            let t = (-v0 + (v0 * v0 + 2.0 * a * exit).sqrt()) / a;
            (t, t)
        } else {
            (t_acc, t_acc + (exit - d_acc) / target)
        }
    };
    let accel = if dur > 0.0 { a } else { 0.0 };
    Plan {
        kind: PlanKind::InZone,
        // Taken as 0, a leader inside a long merge zone would hold its
        // follower a headway from *now* at every tick: the follower slowed
        // tick after tick until no plan was left, and stopped at the line it
        // had committed to cross.
        t_in: x / v0.max(0.1),
        t_out: t_out.max(0.0),
        // The speed it leaves with, which is what a follower must not exceed.
        v_in: v0 + accel * dur,
        energy: accel * accel * dur,
        v0,
        a0: accel,
        jerk0: 0.0,
        dur0: dur,
        wait: 0.0,
        dur2: 0.0,
        jerk2: 0.0,
        rest_at: 0.0,
    }
}

#[cfg(test)]
mod tests;
