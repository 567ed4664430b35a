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
//! The runner-up (second-best order) comes from Lawler's partition: the best
//! order among those that agree with the best on the first `k` vehicles and
//! differ at the `k`-th, minimised over `k`.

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
            c.distance_m = quantize(c.distance_m, params.distance_quantum_m);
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

    /// Every lane-consistent order, in lexicographic index order.
    pub fn lane_consistent_orders(&self) -> Vec<Vec<usize>> {
        let mut out = Vec::new();
        let mut next = vec![0usize; self.lanes.len()];
        let mut cur = Vec::with_capacity(self.candidates.len());
        self.interleave(&mut next, &mut cur, &mut out);
        out
    }

    fn interleave(&self, next: &mut [usize], cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if cur.len() == self.candidates.len() {
            out.push(cur.clone());
            return;
        }
        for l in 0..self.lanes.len() {
            if next[l] < self.lanes[l].len() {
                cur.push(self.lanes[l][next[l]]);
                next[l] += 1;
                self.interleave(next, cur, out);
                next[l] -= 1;
                cur.pop();
            }
        }
    }

    /// Every lane-consistent order with its evaluation, best first
    /// (infeasible ones last).
    pub fn all_orders(&self) -> Vec<(Vec<usize>, Option<Solution>)> {
        let mut all: Vec<(Vec<usize>, Option<Solution>)> = self
            .lane_consistent_orders()
            .into_iter()
            .map(|o| {
                let s = self.evaluate(&o);
                (o, s)
            })
            .collect();
        all.sort_by(|(oa, a), (ob, b)| match (a, b) {
            (Some(a), Some(b)) => a.cost_q.cmp(&b.cost_q).then_with(|| self.key_cmp(oa, ob)),
            (Some(_), None) => Ordering::Less,
            (None, Some(_)) => Ordering::Greater,
            (None, None) => self.key_cmp(oa, ob),
        });
        all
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
        match method {
            Method::Brute => {
                let mut best: Option<Solution> = None;
                for o in self.lane_consistent_orders() {
                    if !o.starts_with(prefix)
                        || (forbid.is_some() && o.get(prefix.len()).copied() == forbid)
                    {
                        continue;
                    }
                    if let Some(s) = self.evaluate(&o) {
                        if best.as_ref().is_none_or(|b| self.better(&s, b)) {
                            best = Some(s);
                        }
                    }
                }
                best
            }
            Method::Dp => Dp::new(self).run(prefix, forbid),
        }
    }

    /// The least-action order.
    pub fn solve(&self, method: Method) -> Option<Solution> {
        self.solve_constrained(method, &[], None)
    }

    /// The best and the second-best order (Lawler's partition of the orders
    /// that differ from the best).
    pub fn solve_with_runner_up(&self, method: Method) -> (Option<Solution>, Option<Solution>) {
        let Some(best) = self.solve(method) else {
            return (None, None);
        };
        let mut second: Option<Solution> = None;
        for k in 0..best.order.len() {
            if let Some(s) = self.solve_constrained(method, &best.order[..k], Some(best.order[k])) {
                if second.as_ref().is_none_or(|b| self.better(&s, b)) {
                    second = Some(s);
                }
            }
        }
        (Some(best), second)
    }
}

/// "No node" and "no label" in the DP's arenas.
const NONE: u32 = u32::MAX;

/// A node of the DP's prefix tree: one placed vehicle and its plan.
#[derive(Clone, Copy, Debug)]
struct Node {
    vehicle: usize,
    plan: Plan,
    parent: u32,
    /// Its plan's [`LeaderClass`], [`NONE`] until a follower needs it.
    class: u32,
}

/// One vehicle's bit-equal plans as a leader: what its follower's plans
/// depend on (see [`Dp::plan_next`]).
#[derive(Clone, Copy, Debug)]
struct LeaderClass {
    plan: Plan,
    /// The first follower plan remembered behind this plan, or [`NONE`].
    follow: u32,
    /// The next class of the same vehicle, or [`NONE`].
    next: u32,
}

/// A follower's plan for a required entry time, behind a leader class.
#[derive(Clone, Copy, Debug)]
struct FollowPlan {
    t_req: f64,
    plan: Option<Plan>,
    /// The next plan remembered behind the same leader class, or [`NONE`].
    next: u32,
}

/// A partial schedule, in the DP's label arena.
#[derive(Clone, Copy, Debug)]
struct Label {
    /// `J̃` so far, in cost quanta.
    cost: i64,
    /// A lower bound, in cost quanta, on `J̃` of every completion.
    bound: i64,
    /// The last placed node (prefix tree leaf), [`NONE`] when empty.
    node: u32,
    /// The next label of the same state, [`NONE`] at the end of the list.
    next: u32,
}

/// The dynamic program over per-lane prefix counts.
///
/// Everything lives in flat arenas that grow by amortised pushes: labels,
/// their per-lane leader nodes (`lane_last`, a fixed stride per label), the
/// prefix tree, and per state the head of a linked list of its labels. No
/// transition allocates.
#[derive(Debug)]
struct Dp<'a> {
    pb: &'a Problem,
    nodes: Vec<Node>,
    /// Leaders' plans, as classes of bit-equal ones.
    classes: Vec<LeaderClass>,
    /// Per candidate, its first leader class, or [`NONE`] (empty until a
    /// follower is planned).
    class_head: Vec<u32>,
    /// Followers' plans remembered per leader class.
    follow: Vec<FollowPlan>,
    labels: Vec<Label>,
    /// Per state, its first label.
    head: Vec<u32>,
    /// Mixed-radix weights of the per-lane counts.
    weights: Vec<usize>,
    /// The queue lanes: lanes with at least two vehicles, the only ones
    /// whose last placed vehicle can lead one still to place.
    queue_lanes: Vec<usize>,
    /// Per lane, its index in `queue_lanes`, or [`NONE`].
    slot: Vec<u32>,
    /// Per label, `queue_lanes.len()` entries: the node of the last placed
    /// vehicle of each queue lane, or [`NONE`].
    lane_last: Vec<u32>,
    /// Per label, one entry per lane: the exit time (s) of that lane's last
    /// placed vehicle (−∞ before any), which sets the other lanes' next
    /// required entry.
    lane_exit: Vec<f64>,
    /// Per candidate, the sum of `max(round(ξ), 0)` over it and the
    /// vehicles behind it on its lane: what their slack can take off, per
    /// vehicle they precede.
    slack_behind: Vec<i64>,
    /// The cost of a feasible order that meets the constraints
    /// (`i64::MAX` until one is known). A label whose bound exceeds it
    /// cannot lead to the optimum, nor tie with it.
    incumbent: i64,
    /// Scratch for tie-break keys.
    key_a: Vec<u32>,
    key_b: Vec<u32>,
}

impl<'a> Dp<'a> {
    fn new(pb: &'a Problem) -> Self {
        let mut weights = Vec::with_capacity(pb.lanes.len());
        let mut w = 1usize;
        for lane in &pb.lanes {
            weights.push(w);
            w *= lane.len() + 1;
        }
        let mut queue_lanes = Vec::new();
        let mut slot = vec![NONE; pb.lanes.len()];
        for (l, lane) in pb.lanes.iter().enumerate() {
            if lane.len() >= 2 {
                slot[l] = queue_lanes.len() as u32;
                queue_lanes.push(l);
            }
        }
        let mut slack_behind = vec![0i64; pb.candidates.len()];
        for lane in &pb.lanes {
            let mut sum = 0i64;
            for &i in lane.iter().rev() {
                sum = sum.saturating_add(pb.slack(i).max(0));
                slack_behind[i] = sum;
            }
        }
        Self {
            pb,
            nodes: Vec::new(),
            classes: Vec::new(),
            class_head: Vec::new(),
            follow: Vec::new(),
            labels: Vec::new(),
            head: Vec::new(),
            weights,
            queue_lanes,
            slot,
            lane_last: Vec::new(),
            lane_exit: Vec::new(),
            slack_behind,
            incumbent: i64::MAX,
            key_a: Vec::new(),
            key_b: Vec::new(),
        }
    }

    fn stride(&self) -> usize {
        self.queue_lanes.len()
    }

    /// The leader node of lane `l` in label `label`, if it has one.
    fn leader_node(&self, label: u32, l: usize) -> u32 {
        match self.slot[l] {
            NONE => NONE,
            k => self.lane_last[label as usize * self.stride() + k as usize],
        }
    }

    /// The entry time the next vehicle of lane `l` may not precede after
    /// `label`: the last exit on every other lane plus the headway.
    fn required_entry(&self, label: u32, l: usize) -> f64 {
        let lanes = self.pb.lanes.len();
        let row = &self.lane_exit[label as usize * lanes..(label as usize + 1) * lanes];
        row.iter()
            .enumerate()
            .filter(|&(o, _)| o != l)
            .map(|(_, &t)| t + self.pb.params.headway_s)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The plan of vehicle `i`, the next on lane `l`, placed right after
    /// `label`; `None` if infeasible.
    ///
    /// A follower's plans are remembered per leader plan (bit-equal plans of
    /// one vehicle, reached through different orders, share them), because
    /// the planner's grid search for a follower can reject many entry times
    /// in a row. The planner tries a fixed candidate set and takes the first
    /// feasible one: `T_free` unless delayed, then the grid points `k·q`
    /// from `max(T_free, T_req)` on. So if `T_req = r1` gave the entry
    /// `t_in`, any `r2 ≥ r1` whose grid index `⌈r2/q⌉` is still below
    /// `t_in`'s gives the very same plan (its candidates below `t_in` are
    /// among those rejected for `r1`); and if `r1` had no feasible entry,
    /// neither has any later `r2`. The strict index comparison also covers
    /// `t_in = T_free`, which is not on the grid: then `r2 < T_free`.
    fn plan_next(&mut self, label: u32, l: usize, i: usize) -> Option<Plan> {
        let pb = self.pb;
        let t_req = self.required_entry(label, l);
        let ln = self.leader_node(label, l);
        if ln == NONE {
            return plan(&pb.approaches[i], t_req, None, &pb.params);
        }
        let class = self.leader_class(ln);
        let q = pb.params.entry_time_quantum_s;
        let index = (t_req / q).ceil();
        let mut e = self.classes[class as usize].follow;
        while e != NONE {
            let f = &self.follow[e as usize];
            if f.t_req <= t_req && f.plan.is_none_or(|p| index < (p.t_in / q).round()) {
                return f.plan;
            }
            e = f.next;
        }
        let node = &self.nodes[ln as usize];
        let leader = Leader {
            plan: &node.plan,
            offset_m: pb.leader_offset(node.vehicle, i),
        };
        let p = plan(&pb.approaches[i], t_req, Some(leader), &pb.params);
        let c = &mut self.classes[class as usize];
        self.follow.push(FollowPlan {
            t_req,
            plan: p,
            next: c.follow,
        });
        c.follow = (self.follow.len() - 1) as u32;
        p
    }

    /// The class of node `n`'s plan among its vehicle's plans, found or
    /// made on first use.
    fn leader_class(&mut self, n: u32) -> u32 {
        let node = self.nodes[n as usize];
        if node.class != NONE {
            return node.class;
        }
        if self.class_head.is_empty() {
            self.class_head = vec![NONE; self.pb.candidates.len()];
        }
        let head = &mut self.class_head[node.vehicle];
        let mut c = *head;
        while c != NONE && self.classes[c as usize].plan != node.plan {
            c = self.classes[c as usize].next;
        }
        if c == NONE {
            c = self.classes.len() as u32;
            self.classes.push(LeaderClass {
                plan: node.plan,
                follow: NONE,
                next: *head,
            });
            *head = c;
        }
        self.nodes[n as usize].class = c;
        c
    }

    /// Appends a label (and its `lane_last` row, copied from `from`, with
    /// lane `l`'s entry set to the label's node) and returns its index.
    fn push_label(&mut self, label: Label, from: Option<u32>, l: usize) -> u32 {
        let idx = self.labels.len() as u32;
        self.labels.push(label);
        let lanes = self.pb.lanes.len();
        match from {
            Some(f) => {
                let at = f as usize * lanes;
                self.lane_exit.extend_from_within(at..at + lanes);
            }
            None => self
                .lane_exit
                .extend(std::iter::repeat_n(f64::NEG_INFINITY, lanes)),
        }
        let stride = self.stride();
        match from {
            Some(f) => {
                let at = f as usize * stride;
                self.lane_last.extend_from_within(at..at + stride);
            }
            None => self.lane_last.extend(std::iter::repeat_n(NONE, stride)),
        }
        if from.is_some() && self.slot[l] != NONE {
            self.lane_last[idx as usize * stride + self.slot[l] as usize] = label.node;
        }
        idx
    }

    /// Places vehicle `i` (next on lane `l`, with plan `p`) after `parent`:
    /// the new label's index.
    fn push_child(
        &mut self,
        parent: u32,
        l: usize,
        i: usize,
        p: Plan,
        cost: i64,
        bound: i64,
    ) -> u32 {
        self.nodes.push(Node {
            vehicle: i,
            plan: p,
            parent: self.labels[parent as usize].node,
            class: NONE,
        });
        let node = (self.nodes.len() - 1) as u32;
        let label = Label {
            cost,
            bound,
            node,
            next: NONE,
        };
        let idx = self.push_label(label, Some(parent), l);
        // lanes are placed in order, so the new vehicle leaves its lane last
        self.lane_exit[idx as usize * self.pb.lanes.len() + l] = p.t_out;
        idx
    }

    /// Fills `buf` with the tie-break ranks of the order ending at `node`,
    /// followed by `extra` if given.
    fn ranks_into(&self, mut node: u32, extra: Option<usize>, buf: &mut Vec<u32>) {
        buf.clear();
        if let Some(i) = extra {
            buf.push(self.pb.rank[i]);
        }
        while node != NONE {
            let n = &self.nodes[node as usize];
            buf.push(self.pb.rank[n.vehicle]);
            node = n.parent;
        }
        buf.reverse();
    }

    /// Compares the tie-break key of the order ending at node `a` with that
    /// of the order ending at node `b`, followed by `b_extra` if given.
    fn key_cmp(&mut self, a: u32, b: u32, b_extra: Option<usize>) -> Ordering {
        let (mut ka, mut kb) = (
            std::mem::take(&mut self.key_a),
            std::mem::take(&mut self.key_b),
        );
        self.ranks_into(a, None, &mut ka);
        self.ranks_into(b, b_extra, &mut kb);
        let ord = ka.cmp(&kb);
        (self.key_a, self.key_b) = (ka, kb);
        ord
    }

    /// Inserts the label that places vehicle `i` (next on lane `l`, plan
    /// `p`, new cost and bound) after label `parent` into state `ns`,
    /// unless a label there dominates it; removes the labels it dominates.
    ///
    /// Dominance, in a state whose per-lane counts are `counts` (those of
    /// the parent's state; lane `l` gains one): A dominates B when A's exit
    /// is no later, A's last plan on every lane that still has a vehicle to
    /// place behind a placed one is identical to B's, and A is no worse in
    /// `(J, tie-break)`. While a same-lane pair remains unplaced
    /// (`pair_ahead`), the leader's plan depends on the exit time and its
    /// follower's cost need not be monotone in that plan (found by the
    /// property test against brute force): there only bit-equal exit times
    /// are comparable.
    #[allow(clippy::too_many_arguments)]
    fn insert(
        &mut self,
        ns: usize,
        parent: u32,
        l: usize,
        i: usize,
        p: Plan,
        cost: i64,
        bound: i64,
        pair_ahead: bool,
        counts: &[usize],
    ) {
        let stride = self.stride();
        let parent_row = parent as usize * stride;
        // Whether existing label `e` and the new one have identical plans on
        // every queue lane with a leader placed and a vehicle still to place.
        let same_leaders = |dp: &Self, e: u32| {
            let e_row = e as usize * stride;
            dp.queue_lanes.iter().enumerate().all(|(k, &lq)| {
                let c = counts[lq] + usize::from(lq == l);
                if c == 0 || c >= dp.pb.lanes[lq].len() {
                    return true;
                }
                let ne = dp.lane_last[e_row + k];
                if lq == l {
                    dp.nodes[ne as usize].plan == p
                } else {
                    let nc = dp.lane_last[parent_row + k];
                    ne == nc || dp.nodes[ne as usize].plan == dp.nodes[nc as usize].plan
                }
            })
        };
        // (existing dominates new, new dominates existing)
        let lanes = self.pb.lanes.len();
        let parent_exits = parent as usize * lanes;
        // The new label's exit on lane `o`.
        let new_exit = |dp: &Self, o: usize| {
            if o == l {
                p.t_out
            } else {
                dp.lane_exit[parent_exits + o]
            }
        };
        let compare = |dp: &mut Self, e: u32| -> (bool, bool) {
            let el = dp.labels[e as usize];
            let (mut e_dom, mut n_dom) = (el.cost <= cost, cost <= el.cost);
            let e_exits = e as usize * lanes;
            for o in 0..lanes {
                let (te, tn) = (dp.lane_exit[e_exits + o], new_exit(dp, o));
                if pair_ahead {
                    if te.to_bits() != tn.to_bits() {
                        return (false, false);
                    }
                } else {
                    e_dom &= te <= tn;
                    n_dom &= tn <= te;
                }
            }
            if !(e_dom || n_dom) || !same_leaders(dp, e) {
                return (false, false);
            }
            if el.cost == cost {
                let ord = dp.key_cmp(el.node, dp.labels[parent as usize].node, Some(i));
                e_dom &= ord != Ordering::Greater;
                n_dom &= ord != Ordering::Less;
            }
            (e_dom, n_dom)
        };
        let mut e = self.head[ns];
        while e != NONE {
            if compare(self, e).0 {
                return;
            }
            e = self.labels[e as usize].next;
        }
        let (mut prev, mut e) = (NONE, self.head[ns]);
        while e != NONE {
            let next = self.labels[e as usize].next;
            if compare(self, e).1 {
                if prev == NONE {
                    self.head[ns] = next;
                } else {
                    self.labels[prev as usize].next = next;
                }
            } else {
                prev = e;
            }
            e = next;
        }
        let new = self.push_child(parent, l, i, p, cost, bound);
        self.labels[new as usize].next = self.head[ns];
        self.head[ns] = new;
    }

    /// A quick feasible completion of `start` (in the state with `counts`),
    /// honouring `forbid` for the next place: at each step the next vehicle
    /// of some lane whose own term is cheapest, ties to the lower rank. Its
    /// cost, or `i64::MAX` if it runs into an infeasible plan.
    fn greedy(&mut self, start: u32, counts: &[usize], forbid: Option<usize>) -> i64 {
        let pb = self.pb;
        let n = pb.candidates.len();
        let mut counts = counts.to_vec();
        let mut cur = start;
        let placed: usize = counts.iter().sum();
        for step in placed..n {
            let mut best: Option<(i64, u32, usize, usize, Plan)> = None;
            for (l, lane) in pb.lanes.iter().enumerate() {
                let Some(&i) = lane.get(counts[l]) else {
                    continue;
                };
                if step == placed && forbid == Some(i) {
                    continue;
                }
                let Some(p) = self.plan_next(cur, l, i) else {
                    return i64::MAX;
                };
                let t = pb.term(i, &p, n - step - 1);
                if best.as_ref().is_none_or(|b| (t, pb.rank[i]) < (b.0, b.1)) {
                    best = Some((t, pb.rank[i], l, i, p));
                }
            }
            let Some((t, _, l, i, p)) = best else {
                return i64::MAX;
            };
            let cost = self.labels[cur as usize].cost + t;
            cur = self.push_child(cur, l, i, p, cost, i64::MIN);
            counts[l] += 1;
        }
        self.labels[cur as usize].cost
    }

    fn run(mut self, prefix: &[usize], forbid: Option<usize>) -> Option<Solution> {
        let pb = self.pb;
        let n = pb.candidates.len();
        let n_lanes = pb.lanes.len();
        let n_states: usize = pb.lanes.iter().map(|l| l.len() + 1).product();
        let full = n_states - 1;
        let empty = Label {
            cost: 0,
            bound: i64::MIN,
            node: NONE,
            next: NONE,
        };
        let mut cur = self.push_label(empty, None, 0);
        let mut counts = vec![0usize; n_lanes];
        let mut state = 0usize;
        // The forced prefix, placed in order.
        for (k, &i) in prefix.iter().enumerate() {
            let l = *pb.lane_of.get(i)?;
            if pb.lanes[l].get(counts[l]) != Some(&i) {
                return None;
            }
            let p = self.plan_next(cur, l, i)?;
            let cost = self.labels[cur as usize].cost + pb.term(i, &p, n - k - 1);
            // No bound: with slack, later terms can be negative.
            cur = self.push_child(cur, l, i, p, cost, i64::MIN);
            counts[l] += 1;
            state += self.weights[l];
        }
        let start = cur;
        // With two vehicles or fewer left there is next to nothing to prune.
        if n - prefix.len() > 2 {
            self.incumbent = self.greedy(start, &counts, forbid);
        }
        self.head = vec![NONE; n_states];
        self.head[state] = start;
        let all_xi_zero = self.slack_behind.iter().all(|&s| s == 0);
        // The next vehicle of every lane that has one: (lane, vehicle).
        let mut open: Vec<(usize, usize)> = Vec::with_capacity(n_lanes);
        let mut plans: Vec<(Plan, i64)> = Vec::with_capacity(n_lanes);
        for s in state..full {
            if s > state {
                // The mixed-radix counter of state s.
                for (l, c) in counts.iter_mut().enumerate() {
                    *c += 1;
                    if *c <= pb.lanes[l].len() {
                        break;
                    }
                    *c = 0;
                }
            }
            if self.head[s] == NONE {
                continue;
            }
            open.clear();
            let (mut placed, mut pairs, mut slack_left) = (0usize, 0usize, 0i64);
            for (l, lane) in pb.lanes.iter().enumerate() {
                let c = counts[l];
                placed += c;
                if let Some(&i) = lane.get(c) {
                    open.push((l, i));
                    slack_left = slack_left.saturating_add(self.slack_behind[i]);
                }
                pairs += usize::from(lane.len() >= c + 2);
            }
            let left = n - placed;
            let mut li = self.head[s];
            while li != NONE {
                let label = self.labels[li as usize];
                let next_label = label.next;
                if label.bound > self.incumbent {
                    li = next_label;
                    continue;
                }
                // Every lane's next vehicle after this label. Each one's
                // plan only gets later and dearer if others go first (the
                // planner's monotonicity, with its leader fixed): so its
                // action here bounds its term below in every completion,
                // and if it is infeasible here, no completion is feasible.
                plans.clear();
                let mut heads_action = 0i64;
                let mut dead = false;
                for &(l, i) in &open {
                    let Some(p) = self.plan_next(li, l, i) else {
                        dead = true;
                        break;
                    };
                    let a = pb.action(&p);
                    heads_action += a;
                    plans.push((p, a));
                }
                if !dead {
                    for (&(l, i), &(p, a)) in open.iter().zip(&plans) {
                        if s == state && forbid == Some(i) {
                            continue;
                        }
                        let cost = label.cost + pb.term(i, &p, left - 1);
                        // The others' slack: at most max(ξ, 0) per vehicle
                        // preceded, and they precede at most left − 2 each.
                        let slack_rest = if all_xi_zero || left < 2 {
                            0
                        } else {
                            (slack_left - pb.slack(i).max(0)).saturating_mul((left - 2) as i64)
                        };
                        let bound = cost
                            .saturating_add(heads_action - a)
                            .saturating_sub(slack_rest);
                        if bound > self.incumbent {
                            continue;
                        }
                        let ns = s + self.weights[l];
                        let len = pb.lanes[l].len();
                        let pair_ahead = pairs - usize::from(len == counts[l] + 2) > 0;
                        self.insert(ns, li, l, i, p, cost, bound, pair_ahead, &counts);
                        if ns == full {
                            self.incumbent = self.incumbent.min(cost);
                        }
                    }
                }
                li = next_label;
            }
        }
        // The best complete label: lowest cost, then the tie-break.
        let mut best = NONE;
        let mut e = self.head[full];
        while e != NONE {
            let el = self.labels[e as usize];
            let better = best == NONE || {
                let bl = self.labels[best as usize];
                el.cost < bl.cost
                    || (el.cost == bl.cost
                        && self.key_cmp(el.node, bl.node, None) == Ordering::Less)
            };
            if better {
                best = e;
            }
            e = el.next;
        }
        if best == NONE {
            return None;
        }
        let best = self.labels[best as usize];
        let mut order = Vec::with_capacity(n);
        let mut plans = Vec::with_capacity(n);
        let mut node = best.node;
        while node != NONE {
            let nd = &self.nodes[node as usize];
            order.push(nd.vehicle);
            plans.push(nd.plan);
            node = nd.parent;
        }
        order.reverse();
        plans.reverse();
        Some(Solution {
            order,
            cost_q: best.cost,
            plans,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cand(id: &str, lane: usize, distance_m: f64, speed_mps: f64) -> Candidate {
        Candidate {
            id: id.into(),
            lane,
            distance_m,
            speed_mps,
            xi: 0.0,
        }
    }

    fn ids(pb: &Problem, s: &Solution) -> Vec<String> {
        s.order
            .iter()
            .map(|&i| pb.candidates()[i].id.to_string())
            .collect()
    }

    #[test]
    fn slow_vehicle_near_the_point_yields_to_fast_one_far_away() {
        let pb = Problem::new(
            vec![cand("slow", 0, 8.0, 0.3), cand("fast", 1, 30.0, 8.0)],
            Params::default(),
        )
        .unwrap();
        let best = pb.solve(Method::Dp).unwrap();
        assert_eq!(ids(&pb, &best), ["fast", "slow"]);
        // and it is the expensive alternative that is avoided, not a tie
        let other = pb.evaluate(&[0, 1]).unwrap();
        assert!(other.cost_q > best.cost_q + (1.0 / pb.params().cost_quantum) as i64);
    }

    #[test]
    fn vehicle_inside_the_zone_goes_first() {
        let pb = Problem::new(
            vec![cand("fast", 1, 30.0, 6.0), cand("inside", 0, 3.0, 1.0)],
            Params::default(),
        )
        .unwrap();
        assert_eq!(ids(&pb, &pb.solve(Method::Dp).unwrap()), ["inside", "fast"]);
        // the other order is infeasible: an occupant cannot be made to wait
        assert!(pb.evaluate(&[0, 1]).is_none());
    }

    #[test]
    fn symmetric_tie_breaks_on_id() {
        let pb = Problem::new(
            vec![cand("b", 0, 20.0, 3.0), cand("a", 1, 20.0, 3.0)],
            Params::default(),
        )
        .unwrap();
        let (best, second) = pb.solve_with_runner_up(Method::Dp);
        let (best, second) = (best.unwrap(), second.unwrap());
        assert_eq!(best.cost_q, second.cost_q, "a real tie");
        assert_eq!(ids(&pb, &best), ["a", "b"]);
    }

    #[test]
    fn bad_candidates_are_rejected_with_names() {
        let e = Problem::new(
            vec![cand("a", 0, 10.0, 3.0), cand("a", 1, 10.0, 3.0)],
            Params::default(),
        )
        .unwrap_err();
        assert_eq!(e, SolveError::DuplicateId("a".into()));
        let e = Problem::new(vec![cand("a", 0, -10.0, 3.0)], Params::default()).unwrap_err();
        assert!(e.to_string().contains("distance_m = -10"), "{e}");
        let e = Problem::new(vec![cand("a", 0, 1.0, f64::NAN)], Params::default()).unwrap_err();
        assert!(e.to_string().contains("speed_mps = NaN"), "{e}");
        let e = Problem::new(
            vec![cand("a", 0, 10.0, 3.0), cand("b", 0, 12.0, 3.0)],
            Params::default(),
        )
        .unwrap_err();
        assert!(matches!(e, SolveError::Overlap { .. }), "{e}");
    }

    /// Random snapshots: up to `max_n` vehicles on up to 4 lanes, values on
    /// a coarse grid so that exact ties (equal vehicles on different lanes)
    /// are frequent.
    fn problem(max_n: usize) -> impl Strategy<Value = Problem> {
        let vehicle = (0usize..4, 0u32..8, 0u32..9, prop::bool::weighted(0.3));
        prop::collection::vec(vehicle, 1..=max_n).prop_map(|vs| {
            let mut per_lane = [0.0f64; 4];
            let cands = vs
                .into_iter()
                .enumerate()
                .map(|(k, (lane, gap, speed, coarse))| {
                    // Same-lane vehicles queue 6..20 m apart; the first of a
                    // lane is 2..30 m from the point.
                    let step = if coarse {
                        2.0 * (gap / 2) as f64
                    } else {
                        gap as f64 * 1.7
                    };
                    let d = if per_lane[lane] == 0.0 {
                        2.0 + step * 4.0
                    } else {
                        per_lane[lane] + 6.0 + step * 2.0
                    };
                    per_lane[lane] = d;
                    let v = if coarse {
                        (speed / 3 * 3) as f64
                    } else {
                        speed as f64 * 0.9
                    };
                    cand(&format!("v{k}"), lane, d, v)
                })
                .collect();
            Problem::new(cands, Params::default()).expect("generated problems are valid")
        })
    }

    /// `problem`, with every vehicle's ξ drawn from a few values of either
    /// sign, so that the DP's slack bound is exercised.
    fn problem_with_slack(max_n: usize) -> impl Strategy<Value = Problem> {
        (problem(max_n), prop::collection::vec(-2i32..=3, max_n)).prop_map(|(pb, xs)| {
            let mut cands = pb.candidates().to_vec();
            for (c, x) in cands.iter_mut().zip(xs) {
                c.xi = f64::from(x) * 0.5;
            }
            Problem::new(cands, *pb.params()).expect("still valid")
        })
    }

    /// The DP's order and cost equal brute force's, including the
    /// tie-break, and so does the runner-up against the full enumeration.
    fn dp_matches_enumeration(pb: &Problem) -> Result<(), TestCaseError> {
        let (dp, dp2) = pb.solve_with_runner_up(Method::Dp);
        let bf = pb.solve(Method::Brute);
        prop_assert_eq!(
            dp.as_ref().map(|s| (&s.order, s.cost_q)),
            bf.as_ref().map(|s| (&s.order, s.cost_q))
        );
        // The full enumeration, sorted, is the reference for both places.
        let all = pb.all_orders();
        let feasible: Vec<(Vec<usize>, i64)> = all
            .into_iter()
            .filter_map(|(o, s)| s.map(|s| (o, s.cost_q)))
            .take(2)
            .collect();
        prop_assert_eq!(dp.map(|s| (s.order, s.cost_q)), feasible.first().cloned());
        prop_assert_eq!(dp2.map(|s| (s.order, s.cost_q)), feasible.get(1).cloned());
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// The DP's order and cost equal brute force's, including the
        /// tie-break, and so does the runner-up.
        #[test]
        fn dp_equals_brute_force(pb in problem(7)) {
            dp_matches_enumeration(&pb)?;
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(500))]

        /// The same with slack of either sign, which the DP's lower bound
        /// must account for.
        #[test]
        fn dp_equals_brute_force_with_slack(pb in problem_with_slack(7)) {
            dp_matches_enumeration(&pb)?;
        }

        /// What the DP relies on behind a fixed leader: a later required
        /// entry never gives a cheaper plan, an earlier exit, or feasibility
        /// back (its lower bound and its dead-label rule); and a later one
        /// whose grid index is still below the entry found for the earlier
        /// one gives the very same plan (its memo of followers' plans).
        #[test]
        fn follower_plans_are_monotone_and_reusable(
            lead_x in 0.5f64..30.0,
            lead_v in 0.0f64..8.0,
            lead_req in 0.0f64..15.0,
            spacing in 4.5f64..20.0,
            v in 0.0f64..8.0,
            r1 in 0.0f64..30.0,
            dr in prop_oneof![0.0f64..0.3, 0.0f64..10.0],
        ) {
            let p = Params::default();
            let la = Approach { entry_m: lead_x, speed_mps: lead_v };
            let Some(lead) = plan(&la, lead_req, None, &p) else { return Ok(()) };
            let fa = Approach { entry_m: lead_x + spacing, speed_mps: v };
            let leader = Some(Leader { plan: &lead, offset_m: spacing });
            let r2 = r1 + dr;
            match (plan(&fa, r1, leader, &p), plan(&fa, r2, leader, &p)) {
                (None, Some(_)) => prop_assert!(false, "feasible at {} but not at {}", r2, r1),
                (Some(a), Some(b)) => {
                    prop_assert!(a.energy <= b.energy, "E({})={} > E({})={}", r1, a.energy, r2, b.energy);
                    prop_assert!(a.t_out <= b.t_out);
                    let q = p.entry_time_quantum_s;
                    if (r2 / q).ceil() < (a.t_in / q).round() {
                        prop_assert_eq!(a, b);
                    }
                }
                _ => {}
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Raising one vehicle's ξ can only move it earlier.
        #[test]
        fn more_slack_never_moves_a_vehicle_later(pb in problem(6), pick in 0usize..6, xi in 0.01f64..5.0) {
            let i = pick % pb.candidates().len();
            let Some(base) = pb.solve(Method::Dp) else { return Ok(()) };
            let mut cands = pb.candidates().to_vec();
            cands[i].xi += xi;
            let raised = Problem::new(cands, *pb.params()).unwrap();
            let new = raised.solve(Method::Dp).expect("same feasibility");
            let pos = |s: &Solution| s.order.iter().position(|&k| k == i);
            prop_assert!(pos(&new) <= pos(&base), "{:?} -> {:?}", base.order, new.order);
        }

        /// A follower never overtakes its leader, and keeps the gap at
        /// every instant of its plan.
        #[test]
        fn followers_never_overtake(pb in problem(6)) {
            let Some(best) = pb.solve(Method::Dp) else { return Ok(()) };
            prop_assert!(pb.is_lane_consistent(&best.order));
            let p = pb.params();
            for (k, &f) in best.order.iter().enumerate() {
                let lane = pb.candidates()[f].lane;
                let Some(lk) = best.order[..k].iter().rposition(|&j| pb.candidates()[j].lane == lane) else { continue };
                let l = best.order[lk];
                let offset = pb.candidates()[f].distance_m - pb.candidates()[l].distance_m;
                let (lt, ft) = (best.plans[lk].trajectory(), best.plans[k].trajectory());
                let need = p.gap_min_m.min(offset - p.length_m) - 1e-6;
                let t_end = best.plans[k].t_out + 5.0;
                for s in 0..=2000 {
                    let t = t_end * s as f64 / 2000.0;
                    let gap = lt.at(t).s + offset - ft.at(t).s - p.length_m;
                    prop_assert!(gap >= need, "gap {} < {} at t={}", gap, need, t);
                }
            }
        }
    }
}
