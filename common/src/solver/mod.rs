//! The least-action cost and the exact solvers.
//!
//! For a priority order `R` of the vehicles coupled at one conflict zone,
//! every vehicle's plan is computed in order ([`crate::planner::plan`]):
//! it may enter once every vehicle of *another* lane placed before it has
//! left, plus the headway `h`; behind a vehicle of its own lane it only
//! follows (the planner's same-lane constraints), so a lane's batch crosses
//! as a platoon, not one vehicle at a time. Then
//!
//! `J̃(R) = Σ_i ( round(√E_i) − round(ξ_i)·n_i(R) )`
//!
//! where `E_i = ∫u_i² dt` from the common observation time to the vehicle's
//! exit, `n_i(R)` the number of vehicles `i` precedes, and `round` rounds to
//! a multiple of `Params::cost_quantum`. Rounding every term makes sums exact
//! integers, so a tie is a real tie. Ties break lexicographically on the
//! order's sequence of (`T_free`, id): the order that lets vehicles go in
//! their free arrival order wins. Infeasible orders (one vehicle has no
//! plan) cost infinity.
//!
//! Two solvers return the same answer:
//! - [`Method::Brute`] enumerates every lane-consistent order and evaluates
//!   each from scratch: the reference.
//! - [`Method::Dp`], a dynamic program over the per-lane prefix counts (lane
//!   order: nobody overtakes on its lane). A partial schedule is a label
//!   `(J so far, per lane the exit time of its last vehicle, per lane the
//!   plan of its last vehicle, the prefix)`. Label A dominates B in the same
//!   state when A's exits are no later on every lane, A's lane plans are
//!   identical to B's on every lane that
//!   still has vehicles to place, and A is no worse in `(J, tie-break)`.
//!   Because a vehicle's cost and exit never decrease when the required
//!   entry comes later (the planner's monotonicity, property-tested there),
//!   every completion of B is matched by a no-worse completion of A, so
//!   pruning B never loses the optimum or its tie-break. While a same-lane
//!   pair is still to place, only bit-equal exits are comparable (a
//!   follower's cost need not be monotone in its leader's plan).
//!
//!   Two more exact cuts. Every lane's next vehicle is planned right after
//!   each label; by the same monotonicity its action there bounds its term
//!   below in every completion, and if it has no plan there it has none
//!   later, so the label is dead. A label whose cost plus those bounds
//!   (less what the others' positive slack could take off) exceeds the cost
//!   of a known feasible order (a greedy one first, then any complete label)
//!   cannot reach the optimum, nor tie with it, and is dropped. Followers'
//!   plans are remembered per leader plan, reused only where the planner's
//!   fixed candidate grid makes the answer provably the same.
//!
//! The runner-up (second-best order) comes from the same run
//! ([`Problem::solve_best_two`]): a 2-best label DP keeps a label unless
//! *two* distinct kept labels dominate it. Dominance is transitive and the
//! `(J̃, tie-break)` order is total, so no prefix of the second-best order
//! is ever dominated twice; the prune threshold is the second-best known
//! order. Brute force evaluates every order once and keeps the best two.

use std::cmp::Ordering;
use std::fmt;

use crate::planner::{free_entry, plan, Approach, FreeEntry, Leader, Plan};
use crate::{Params, VehicleId};

/// A vehicle coupled at the zone, as the solver sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// Identity; the last tie-break.
    pub id: VehicleId,
    /// Lane (approach) index: vehicles on the same lane keep their order.
    pub lane: usize,
    /// Distance (m) from the front to the conflict point.
    pub distance_m: f64,
    /// Speed (m/s).
    pub speed_mps: f64,
    /// The vehicle's slack `ξ` (see [`Params::xi`]).
    pub xi: f64,
}

/// Which solver to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// The dynamic program over subsets (production).
    Dp,
    /// Enumerate every lane-consistent order (reference).
    Brute,
}

/// Why a set of candidates cannot be solved.
#[derive(Clone, Debug, PartialEq)]
pub enum SolveError {
    /// Two candidates share an id.
    DuplicateId(VehicleId),
    /// A number is non-finite or out of range.
    OutOfRange {
        /// The vehicle.
        id: VehicleId,
        /// The field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, in words.
        allowed: String,
    },
    /// Two vehicles on one lane overlap.
    Overlap {
        /// The vehicle in front.
        leader: VehicleId,
        /// The vehicle behind.
        follower: VehicleId,
        /// Front-to-front distance (m).
        spacing_m: f64,
    },
    /// The parameters are invalid.
    Params(crate::params::ParamError),
}

impl fmt::Display for SolveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::DuplicateId(id) => write!(f, "duplicate vehicle id {id}"),
            Self::OutOfRange { id, field, value, allowed } => {
                write!(f, "vehicle {id}: {field} = {value} is out of range: allowed {allowed}")
            }
            Self::Overlap { leader, follower, spacing_m } => write!(
                f,
                "vehicles {leader} and {follower} share a lane and overlap: their fronts are {spacing_m} m apart, less than the vehicle length"
            ),
            Self::Params(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for SolveError {}

/// An order and what it costs.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Candidate indices, first to cross first.
    pub order: Vec<usize>,
    /// `J̃` in cost quanta.
    pub cost_q: i64,
    /// Every vehicle's plan, in `order`'s order.
    pub plans: Vec<Plan>,
}

/// A validated, quantized problem at one conflict zone.
#[derive(Clone, Debug)]
pub struct Problem {
    candidates: Vec<Candidate>,
    approaches: Vec<Approach>,
    free: Vec<FreeEntry>,
    /// Tie-break rank of each candidate: position when sorted by (T_free, id).
    rank: Vec<u32>,
    /// Per lane, candidate indices from the front of the queue backwards.
    lanes: Vec<Vec<usize>>,
    /// Per candidate, the index of its lane in `lanes`.
    lane_of: Vec<usize>,
    params: Params,
}

fn quantize(x: f64, q: f64) -> f64 {
    (x / q).round() * q
}

impl Problem {
    /// Validates and quantizes the candidates: distances are rounded to
    /// `distance_quantum_m` and speeds to `speed_quantum_mps`, as every agent
    /// does, so equal observations give bit-equal problems.
    pub fn new(mut candidates: Vec<Candidate>, params: Params) -> Result<Self, SolveError> {
        params.validate().map_err(SolveError::Params)?;
        let mut seen = std::collections::BTreeSet::new();
        for c in &mut candidates {
            if !seen.insert(c.id.clone()) {
                return Err(SolveError::DuplicateId(c.id.clone()));
            }
            let range = |field: &'static str, value: f64, ok: bool, allowed: String| {
                if value.is_finite() && ok {
                    Ok(())
                } else {
                    Err(SolveError::OutOfRange {
                        id: c.id.clone(),
                        field,
                        value,
                        allowed,
                    })
                }
            };
            // A vehicle whose front is past the point but whose rear is
            // still in the zone has a negative distance, down to −(z + L).
            let rear_out = -(params.zone_half_m + params.length_m);
            range(
                "distance_m",
                c.distance_m,
                c.distance_m > rear_out,
                format!("a finite number > {rear_out} (the rear still in the zone)"),
            )?;
            range(
                "speed_mps",
                c.speed_mps,
                (0.0..=params.v_max_mps).contains(&c.speed_mps),
                format!("[0, v_max_mps = {}]", params.v_max_mps),
            )?;
            range("xi", c.xi, true, "a finite number".into())?;
            // (rounding never takes a front inside the zone back out: one
            // 1 cm in and at rest, rounded out to its entry, could only
            // enter at a crawl, and was planned to leave never)
            let inside = c.distance_m <= params.zone_half_m;
            c.distance_m = quantize(c.distance_m, params.distance_quantum_m);
            if inside {
                c.distance_m = c.distance_m.min(params.zone_half_m);
            }
            c.speed_mps = quantize(c.speed_mps, params.speed_quantum_mps).min(params.v_max_mps);
        }
        let n_lanes = candidates.iter().map(|c| c.lane + 1).max().unwrap_or(0);
        let mut lanes = vec![Vec::new(); n_lanes];
        for (i, c) in candidates.iter().enumerate() {
            lanes[c.lane].push(i);
        }
        for lane in &mut lanes {
            lane.sort_by(|&a, &b| {
                candidates[a]
                    .distance_m
                    .total_cmp(&candidates[b].distance_m)
                    .then_with(|| candidates[a].id.cmp(&candidates[b].id))
            });
            for w in lane.windows(2) {
                let spacing = candidates[w[1]].distance_m - candidates[w[0]].distance_m;
                if spacing < params.length_m {
                    return Err(SolveError::Overlap {
                        leader: candidates[w[0]].id.clone(),
                        follower: candidates[w[1]].id.clone(),
                        spacing_m: spacing,
                    });
                }
            }
        }
        lanes.retain(|l| !l.is_empty());
        let mut lane_of = vec![0usize; candidates.len()];
        for (l, lane) in lanes.iter().enumerate() {
            for &i in lane {
                lane_of[i] = l;
            }
        }
        let approaches: Vec<Approach> = candidates
            .iter()
            .map(|c| Approach {
                entry_m: c.distance_m - params.zone_half_m,
                speed_mps: c.speed_mps,
            })
            .collect();
        let free: Vec<FreeEntry> = approaches.iter().map(|a| free_entry(a, &params)).collect();
        let mut by_key: Vec<usize> = (0..candidates.len()).collect();
        by_key.sort_by(|&a, &b| {
            free[a]
                .t_in
                .total_cmp(&free[b].t_in)
                .then_with(|| candidates[a].id.cmp(&candidates[b].id))
        });
        let mut rank = vec![0u32; candidates.len()];
        for (r, &i) in by_key.iter().enumerate() {
            rank[i] = r as u32;
        }
        Ok(Self {
            candidates,
            approaches,
            free,
            rank,
            lanes,
            lane_of,
            params,
        })
    }

    /// The candidates, quantized.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// `T_free` (s) of candidate `i`.
    pub fn free_entry_s(&self, i: usize) -> f64 {
        self.free[i].t_in
    }

    /// Converts a cost in quanta to its value.
    pub fn cost_value(&self, cost_q: i64) -> f64 {
        cost_q as f64 * self.params.cost_quantum
    }

    /// A plan's action `round(√E)`, in cost quanta.
    fn action(&self, p: &Plan) -> i64 {
        (p.energy.max(0.0).sqrt() / self.params.cost_quantum).round() as i64
    }

    /// Candidate `i`'s slack `round(ξ_i)`, in cost quanta.
    fn slack(&self, i: usize) -> i64 {
        (self.candidates[i].xi / self.params.cost_quantum).round() as i64
    }

    fn term(&self, i: usize, p: &Plan, precedes: usize) -> i64 {
        self.action(p) - self.slack(i) * precedes as i64
    }

    fn leader_offset(&self, leader: usize, follower: usize) -> f64 {
        self.approaches[follower].entry_m - self.approaches[leader].entry_m
    }

    /// Whether `order` is a permutation of the candidates that keeps every
    /// lane's queue order.
    pub fn is_lane_consistent(&self, order: &[usize]) -> bool {
        let n = self.candidates.len();
        if order.len() != n {
            return false;
        }
        let mut seen = vec![false; n];
        let mut next = vec![0usize; self.lanes.len()];
        for &i in order {
            if i >= n || seen[i] {
                return false;
            }
            seen[i] = true;
            let Some(l) = self.lanes.iter().position(|lane| lane.contains(&i)) else {
                return false;
            };
            if self.lanes[l][next[l]] != i {
                return false;
            }
            next[l] += 1;
        }
        true
    }

    /// `J̃` and the plans of one order, evaluated from scratch; `None` when
    /// the order is infeasible. The order must be lane-consistent.
    pub fn evaluate(&self, order: &[usize]) -> Option<Solution> {
        let n = order.len();
        let mut plans: Vec<Plan> = Vec::with_capacity(n);
        let mut lane_last: std::collections::BTreeMap<usize, usize> = Default::default();
        let mut cost = 0i64;
        for (k, &i) in order.iter().enumerate() {
            let lane = self.candidates[i].lane;
            let leader = lane_last.get(&lane).map(|&pos| Leader {
                plan: &plans[pos],
                offset_m: self.leader_offset(order[pos], i),
            });
            // After every vehicle of another lane has left, plus the
            // headway; the lane's own leader is the planner's constraint.
            let t_req = lane_last
                .iter()
                .filter(|(&l, _)| l != lane)
                .map(|(_, &pos)| plans[pos].t_out + self.params.headway_s)
                .fold(f64::NEG_INFINITY, f64::max);
            let p = plan(&self.approaches[i], t_req, leader, &self.params)?;
            lane_last.insert(lane, k);
            cost += self.term(i, &p, n - k - 1);
            plans.push(p);
        }
        Some(Solution {
            order: order.to_vec(),
            cost_q: cost,
            plans,
        })
    }

    /// Compares two orders' tie-break keys.
    fn key_cmp(&self, a: &[usize], b: &[usize]) -> Ordering {
        a.iter()
            .map(|&i| self.rank[i])
            .cmp(b.iter().map(|&i| self.rank[i]))
    }

    /// Whether solution `a` beats `b`: lower cost, then the tie-break.
    fn better(&self, a: &Solution, b: &Solution) -> bool {
        a.cost_q < b.cost_q
            || (a.cost_q == b.cost_q && self.key_cmp(&a.order, &b.order) == Ordering::Less)
    }

    /// The least-action order, with `prefix` forced first and, if `forbid`
    /// is given, that vehicle not in the position right after the prefix.
    /// `None` when no such order is feasible.
    pub fn solve_constrained(
        &self,
        method: Method,
        prefix: &[usize],
        forbid: Option<usize>,
    ) -> Option<Solution> {
        self.best_orders(method, prefix, forbid, 1)
            .into_iter()
            .next()
    }

    /// The least-action order.
    pub fn solve(&self, method: Method) -> Option<Solution> {
        self.solve_constrained(method, &[], None)
    }

    /// The best and the second-best order among those that start with
    /// `prefix`, in `(J̃, tie-break)` order; `None` where there are fewer
    /// feasible ones. The DP finds both in one run (it keeps a label unless
    /// two others dominate it), at about the cost of the best alone.
    pub fn solve_best_two(
        &self,
        method: Method,
        prefix: &[usize],
    ) -> (Option<Solution>, Option<Solution>) {
        let mut two = self.best_orders(method, prefix, None, 2).into_iter();
        (two.next(), two.next())
    }

    /// The best and the second-best order.
    pub fn solve_with_runner_up(&self, method: Method) -> (Option<Solution>, Option<Solution>) {
        self.solve_best_two(method, &[])
    }

    /// The `keep` best orders (1 or 2) that start with `prefix` and, if
    /// `forbid` is given, do not place it right after; best first.
    fn best_orders(
        &self,
        method: Method,
        prefix: &[usize],
        forbid: Option<usize>,
        keep: usize,
    ) -> Vec<Solution> {
        match method {
            Method::Brute => self.brute_best(prefix, forbid, keep),
            Method::Dp => Dp::new(self, keep).run(prefix, forbid),
        }
    }
}

mod brute;
mod dp;

use dp::Dp;

#[cfg(test)]
mod tests;
