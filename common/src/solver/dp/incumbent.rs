//! The incumbent: the cost no pruned label's bound may exceed, from a
//! greedy order, a swap of it, and the complete orders found.

use crate::planner::Plan;

use super::Dp;

impl Dp<'_> {
    /// Records the cost of a complete order the DP built (each one
    /// distinct), and lowers the incumbent once `keep` are known.
    pub(super) fn record_complete(&mut self, cost: i64) {
        let at = self.complete.partition_point(|&c| c <= cost);
        if at < self.keep {
            self.complete.insert(at, cost);
            self.complete.truncate(self.keep);
        }
        if self.complete.len() == self.keep {
            self.incumbent = self.incumbent.min(self.complete[self.keep - 1]);
        }
    }

    /// A quick feasible completion of `start` (in the state with `counts`),
    /// honouring `forbid` for the next place: at each step the next vehicle
    /// of some lane whose own term is cheapest, ties to the lower rank. Its
    /// labels, one per vehicle placed, or `None` if it runs into an
    /// infeasible plan.
    pub(super) fn greedy(
        &mut self,
        start: u32,
        counts: &[usize],
        forbid: Option<usize>,
    ) -> Option<Vec<u32>> {
        let pb = self.pb;
        let n = pb.candidates.len();
        let mut counts = counts.to_vec();
        let mut cur = start;
        let placed: usize = counts.iter().sum();
        let mut chain = Vec::with_capacity(n - placed);
        for step in placed..n {
            let mut best: Option<(i64, u32, usize, usize, Plan)> = None;
            for (l, lane) in pb.lanes.iter().enumerate() {
                let Some(&i) = lane.get(counts[l]) else {
                    continue;
                };
                if step == placed && forbid == Some(i) {
                    continue;
                }
                let p = self.plan_next(cur, l, i)?;
                let t = pb.term(i, &p, n - step - 1);
                if best.as_ref().is_none_or(|b| (t, pb.rank[i]) < (b.0, b.1)) {
                    best = Some((t, pb.rank[i], l, i, p));
                }
            }
            let (t, _, l, i, p) = best?;
            let cost = self.labels[cur as usize].cost + t;
            cur = self.place(cur, l, i, p, cost);
            chain.push(cur);
            counts[l] += 1;
        }
        Some(chain)
    }

    /// The cost of placing `vehicles` in order after `label`, `i64::MAX`
    /// if one has no plan. They must keep the lanes' order.
    fn extend(&mut self, mut label: u32, vehicles: &[usize]) -> i64 {
        let pb = self.pb;
        let n = pb.candidates.len();
        let mut placed = n - vehicles.len();
        for &i in vehicles {
            let l = pb.lane_of[i];
            let Some(p) = self.plan_next(label, l, i) else {
                return i64::MAX;
            };
            placed += 1;
            let cost = self.labels[label as usize].cost + pb.term(i, &p, n - placed);
            label = self.place(label, l, i, p, cost);
        }
        self.labels[label as usize].cost
    }

    /// The cost of a feasible order other than the one `chain` completes
    /// `start` with (its labels), `i64::MAX` if none is found: the
    /// best of the few that swap two neighbours of different lanes near the
    /// end, where a swap re-plans the fewest vehicles and often costs
    /// little (the last vehicles are the least delayed by the others).
    pub(super) fn second_order(&mut self, start: u32, chain: &[u32], forbid: Option<usize>) -> i64 {
        let pb = self.pb;
        let order: Vec<usize> = chain
            .iter()
            .map(|&e| self.nodes[self.labels[e as usize].node as usize].vehicle)
            .collect();
        let mut best = i64::MAX;
        let mut tried = 0;
        for k in (0..order.len().saturating_sub(1)).rev() {
            if tried == 3 {
                break;
            }
            if pb.lane_of[order[k]] == pb.lane_of[order[k + 1]]
                || (k == 0 && forbid == Some(order[1]))
            {
                continue;
            }
            tried += 1;
            let from = if k == 0 { start } else { chain[k - 1] };
            let mut rest = order[k..].to_vec();
            rest.swap(0, 1);
            best = best.min(self.extend(from, &rest));
        }
        best
    }
}
