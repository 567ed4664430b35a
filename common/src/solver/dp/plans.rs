//! The plan of a lane's next vehicle after a label, remembered per leader
//! plan.

use crate::planner::{Leader, Plan, Planner};

use super::{Dp, FollowPlan, LeaderClass, NONE};

impl Dp<'_> {
    /// The leader node of lane `l` in label `label`, if it has one.
    fn leader_node(&self, label: u32, l: usize) -> u32 {
        match self.slot[l] {
            NONE => NONE,
            k => self.lane_last[label as usize * self.stride() + k as usize],
        }
    }

    /// The entry time the next vehicle of lane `l` may not precede after
    /// `label`: the last exit on every other lane plus the headway (the
    /// bits of [`Problem::evaluate`]'s: adding `h` keeps the maximum).
    ///
    /// [`Problem::evaluate`]: super::Problem::evaluate
    fn required_entry(&self, label: u32, l: usize) -> f64 {
        self.labels[label as usize].exits.others(l) + self.pb.params.headway_s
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
    /// (Property-tested: behind a leader in the solver's
    /// `follower_plans_are_monotone_and_reusable`, without one in the
    /// planner's `later_requirement_never_cheaper`.)
    pub(super) fn plan_next(&mut self, label: u32, l: usize, i: usize) -> Option<Plan> {
        let pb = self.pb;
        let t_req = self.required_entry(label, l);
        let ln = self.leader_node(label, l);
        if ln == NONE {
            // Alone on its lane so far, only the first part of the argument
            // is needed: an infeasible search is the one that scans the
            // whole horizon.
            if t_req >= self.no_plan_from[i] {
                return None;
            }
            let planner = self.lone[i]
                .get_or_insert_with(|| Planner::new(&pb.approaches[i], None, &pb.params));
            let p = planner.plan(t_req);
            if p.is_none() {
                self.no_plan_from[i] = t_req;
            }
            return p;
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
        // A leader's follower is always the next vehicle of its lane, so
        // one planner per class serves every required entry.
        let c = &mut self.classes[class as usize];
        let planner = c
            .planner
            .get_or_insert_with(|| Planner::new(&pb.approaches[i], Some(leader), &pb.params));
        let p = planner.plan(t_req);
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
                planner: None,
                follow: NONE,
                next: *head,
            });
            *head = c;
        }
        self.nodes[n as usize].class = c;
        c
    }
}
