//! The dynamic program over per-lane prefix counts (see the module
//! overview in [`super`]).

use std::cmp::Ordering;

use super::{Problem, Solution};
use crate::planner::{plan, Leader, Plan};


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
pub(super) struct Dp<'a> {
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
    pub(super) fn new(pb: &'a Problem) -> Self {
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

    pub(super) fn run(mut self, prefix: &[usize], forbid: Option<usize>) -> Option<Solution> {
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
