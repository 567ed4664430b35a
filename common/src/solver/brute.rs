//! Brute force: every lane-consistent order, evaluated from scratch (the
//! reference the dynamic program is tested against).

use std::cmp::Ordering;

use super::{Problem, Solution};

impl Problem {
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

    /// The `keep` best of the feasible orders that start with `prefix` and,
    /// if `forbid` is given, do not place it right after; best first.
    pub(super) fn brute_best(
        &self,
        prefix: &[usize],
        forbid: Option<usize>,
        keep: usize,
    ) -> Vec<Solution> {
        let mut best: Vec<Solution> = Vec::with_capacity(keep + 1);
        for o in self.lane_consistent_orders() {
            if !o.starts_with(prefix)
                || (forbid.is_some() && o.get(prefix.len()).copied() == forbid)
            {
                continue;
            }
            if let Some(s) = self.evaluate(&o) {
                let at = best.partition_point(|b| !self.better(&s, b));
                if at < keep {
                    best.insert(at, s);
                    best.truncate(keep);
                }
            }
        }
        best
    }
}
