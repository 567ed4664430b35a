//! The dynamic program over per-lane prefix counts (see the module
//! overview in [`super`]).

use super::{Problem, Solution};
use crate::planner::{Plan, Planner};

mod dominance;
mod incumbent;
mod plans;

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
    /// Its follower's planner behind it, made on first use.
    planner: Option<Planner>,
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
    /// What the other lanes' exits mean for the vehicles still to place.
    exits: Exits,
    /// Whether a kept label of the same state dominates this one (only
    /// when the DP keeps two: a second one prunes it).
    shadowed: bool,
}

/// The latest exit of a partial schedule and the latest on the other lanes:
/// all that the required entries depend on.
///
/// A lane's next vehicle may enter once the last placed vehicle of every
/// *other* lane has left, plus the headway: `max_{o ≠ l} exit_o + h`. That
/// maximum is `first` on every lane but `first_lane`, and `second` on it.
/// Lanes with nothing left to place matter only through these two, so two
/// labels are compared on the required entries of the lanes still open,
/// not on every lane's exit (which kept labels apart that have the same
/// future, and made the label sets explode).
#[derive(Clone, Copy, Debug)]
struct Exits {
    /// The latest exit (s) over all lanes, −∞ before any.
    first: f64,
    /// The lane of `first`, [`NONE`] before any.
    first_lane: u32,
    /// The latest exit (s) over the lanes other than `first_lane`.
    second: f64,
}

impl Exits {
    const NONE: Self = Self {
        first: f64::NEG_INFINITY,
        first_lane: NONE,
        second: f64::NEG_INFINITY,
    };

    /// The two latest of per-lane exits.
    fn of(exits: impl Iterator<Item = f64>) -> Self {
        let mut e = Self::NONE;
        for (o, t) in exits.enumerate() {
            if e.first_lane == NONE || t > e.first {
                e.second = e.first;
                (e.first, e.first_lane) = (t, o as u32);
            } else if t > e.second {
                e.second = t;
            }
        }
        e
    }

    /// The latest exit (s) on the lanes other than `l`.
    fn others(&self, l: usize) -> f64 {
        if self.first_lane as usize == l {
            self.second
        } else {
            self.first
        }
    }
}

/// One vehicle placed after a label, before it becomes a label itself.
#[derive(Clone, Copy, Debug)]
struct Step {
    parent: u32,
    /// Its lane.
    lane: usize,
    vehicle: usize,
    plan: Plan,
    /// `J̃` with it, and the lower bound on every completion.
    cost: i64,
    bound: i64,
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
    /// Per candidate, the earliest required entry (s) known to leave it no
    /// plan when it has no leader placed (+∞ until one is known).
    no_plan_from: Vec<f64>,
    /// Per candidate, its planner with no leader placed, made on first use.
    lone: Vec<Option<Planner>>,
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
    /// placed vehicle (−∞ before any), from which its [`Exits`] are found.
    lane_exit: Vec<f64>,
    /// Per candidate, the sum of `max(round(ξ), 0)` over it and the
    /// vehicles behind it on its lane: what their slack can take off, per
    /// vehicle they precede.
    slack_behind: Vec<i64>,
    /// How many of the best orders are wanted: 1, or 2 for the runner-up.
    /// A label is dropped only when `keep` distinct kept labels dominate it.
    keep: usize,
    /// The cost of the `keep`-th best of the distinct feasible orders that
    /// meet the constraints and are known so far (`i64::MAX` until there
    /// are `keep`). A label whose bound exceeds it cannot lead to one of the
    /// `keep` best, nor tie with one.
    incumbent: i64,
    /// The costs of the complete orders the DP has built (all distinct),
    /// the lowest first, at most `keep`.
    complete: Vec<i64>,
    /// Scratch for tie-break keys.
    key_a: Vec<u32>,
    key_b: Vec<u32>,
    /// Scratch for [`Dp::insert`]: the lanes still open, the labels the
    /// new one dominates.
    open_scratch: Vec<usize>,
    dominated_scratch: Vec<u32>,
}

impl<'a> Dp<'a> {
    /// A DP for the `keep` best orders (1 or 2).
    pub(super) fn new(pb: &'a Problem, keep: usize) -> Self {
        debug_assert!((1..=2).contains(&keep));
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
            no_plan_from: vec![f64::INFINITY; pb.candidates.len()],
            lone: vec![None; pb.candidates.len()],
            labels: Vec::new(),
            head: Vec::new(),
            weights,
            queue_lanes,
            slot,
            lane_last: Vec::new(),
            lane_exit: Vec::new(),
            slack_behind,
            keep,
            incumbent: i64::MAX,
            complete: Vec::with_capacity(keep + 1),
            key_a: Vec::new(),
            key_b: Vec::new(),
            open_scratch: Vec::new(),
            dominated_scratch: Vec::new(),
        }
    }

    fn stride(&self) -> usize {
        self.queue_lanes.len()
    }

    /// Appends the empty label (nothing placed) and returns its index.
    fn push_empty(&mut self) -> u32 {
        let idx = self.labels.len() as u32;
        self.labels.push(Label {
            cost: 0,
            bound: i64::MIN,
            node: NONE,
            next: NONE,
            exits: Exits::NONE,
            shadowed: false,
        });
        let (lanes, stride) = (self.pb.lanes.len(), self.stride());
        self.lane_exit
            .extend(std::iter::repeat_n(f64::NEG_INFINITY, lanes));
        self.lane_last.extend(std::iter::repeat_n(NONE, stride));
        idx
    }

    /// The [`Exits`] of the label that `st` would make.
    fn child_exits(&self, st: &Step) -> Exits {
        let lanes = self.pb.lanes.len();
        let row = &self.lane_exit[st.parent as usize * lanes..][..lanes];
        // lanes are placed in order, so the new vehicle leaves its lane last
        Exits::of((0..lanes).map(|o| if o == st.lane { st.plan.t_out } else { row[o] }))
    }

    /// Makes `st` a label (with `exits`, from [`Dp::child_exits`]): its
    /// node in the prefix tree, and its per-lane rows copied from its
    /// parent's with its own lane's entries set. Returns its index.
    fn push_child(&mut self, st: &Step, exits: Exits, shadowed: bool) -> u32 {
        self.nodes.push(Node {
            vehicle: st.vehicle,
            plan: st.plan,
            parent: self.labels[st.parent as usize].node,
            class: NONE,
        });
        let node = (self.nodes.len() - 1) as u32;
        let idx = self.labels.len() as u32;
        self.labels.push(Label {
            cost: st.cost,
            bound: st.bound,
            node,
            next: NONE,
            exits,
            shadowed,
        });
        let (lanes, stride) = (self.pb.lanes.len(), self.stride());
        let at = st.parent as usize * lanes;
        self.lane_exit.extend_from_within(at..at + lanes);
        self.lane_exit[idx as usize * lanes + st.lane] = st.plan.t_out;
        let at = st.parent as usize * stride;
        self.lane_last.extend_from_within(at..at + stride);
        if self.slot[st.lane] != NONE {
            self.lane_last[idx as usize * stride + self.slot[st.lane] as usize] = node;
        }
        idx
    }

    /// Places vehicle `i` (next on lane `l`, plan `p`, `J̃` with it `cost`)
    /// after `parent` as a label in no state's list: a forced prefix or a
    /// greedy completion. No bound: with slack, later terms can be negative.
    fn place(&mut self, parent: u32, l: usize, i: usize, p: Plan, cost: i64) -> u32 {
        let st = Step {
            parent,
            lane: l,
            vehicle: i,
            plan: p,
            cost,
            bound: i64::MIN,
        };
        let exits = self.child_exits(&st);
        self.push_child(&st, exits, false)
    }

    /// The order and plans of a complete label.
    fn solution(&self, label: u32) -> Solution {
        let label = self.labels[label as usize];
        let mut order = Vec::with_capacity(self.pb.candidates.len());
        let mut plans = Vec::with_capacity(self.pb.candidates.len());
        let mut node = label.node;
        while node != NONE {
            let nd = &self.nodes[node as usize];
            order.push(nd.vehicle);
            plans.push(nd.plan);
            node = nd.parent;
        }
        order.reverse();
        plans.reverse();
        Solution {
            order,
            cost_q: label.cost,
            plans,
        }
    }

    /// The `keep` best orders that start with `prefix` and, if `forbid` is
    /// given, do not place that vehicle right after it; best first, fewer
    /// when fewer are feasible.
    pub(super) fn run(mut self, prefix: &[usize], forbid: Option<usize>) -> Vec<Solution> {
        let pb = self.pb;
        let n = pb.candidates.len();
        let n_lanes = pb.lanes.len();
        let n_states: usize = pb.lanes.iter().map(|l| l.len() + 1).product();
        let full = n_states - 1;
        let mut cur = self.push_empty();
        let mut counts = vec![0usize; n_lanes];
        let mut state = 0usize;
        // The forced prefix, placed in order.
        for (k, &i) in prefix.iter().enumerate() {
            let Some(&l) = pb.lane_of.get(i) else {
                return Vec::new();
            };
            if pb.lanes[l].get(counts[l]) != Some(&i) {
                return Vec::new();
            }
            let Some(p) = self.plan_next(cur, l, i) else {
                return Vec::new();
            };
            let cost = self.labels[cur as usize].cost + pb.term(i, &p, n - k - 1);
            cur = self.place(cur, l, i, p, cost);
            counts[l] += 1;
            state += self.weights[l];
        }
        let start = cur;
        // With two vehicles or fewer left there is next to nothing to prune.
        if n - prefix.len() > 2 {
            if let Some(chain) = self.greedy(start, &counts, forbid) {
                let g1 = chain
                    .last()
                    .map_or(i64::MAX, |&e| self.labels[e as usize].cost);
                self.incumbent = match self.keep {
                    1 => g1,
                    // With a second distinct order, the pair bounds the
                    // runner-up.
                    _ => g1.max(self.second_order(start, &chain, forbid)),
                };
            }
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
                        let st = Step {
                            parent: li,
                            lane: l,
                            vehicle: i,
                            plan: p,
                            cost,
                            bound,
                        };
                        self.insert(ns, st, pair_ahead, &counts);
                        if ns == full {
                            self.record_complete(cost);
                        }
                    }
                }
                li = next_label;
            }
        }
        // The `keep` best complete labels: lowest cost, then the tie-break.
        let mut best: Vec<u32> = Vec::with_capacity(self.keep + 1);
        let mut e = self.head[full];
        while e != NONE {
            let mut at = best.len();
            while at > 0 && self.before(e, best[at - 1]) {
                at -= 1;
            }
            if at < self.keep {
                best.insert(at, e);
                best.truncate(self.keep);
            }
            e = self.labels[e as usize].next;
        }
        best.into_iter().map(|b| self.solution(b)).collect()
    }
}
