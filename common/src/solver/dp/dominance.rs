//! Dominance between the labels of one state, and the tie-break between
//! orders.

use std::cmp::Ordering;

use super::{Dp, Step, NONE};

impl Dp<'_> {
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

    /// Inserts step `st` into state `ns` as a label, unless `keep` labels
    /// there dominate it. Of the labels it dominates, it drops those that
    /// another kept label dominates too, or all of them when `keep` is 1;
    /// it marks the others shadowed.
    ///
    /// Dominance, in a state whose per-lane counts are `counts` (those of
    /// the parent's state; `st.lane` gains one): A dominates B when the
    /// required entry of every lane still open (with a vehicle to place)
    /// is no later after A than after B, A's last plan on every lane that
    /// still has a vehicle to place behind a placed one is identical to
    /// B's, and A is no worse in `(J, tie-break)`. A lane's exits only grow
    /// (a follower leaves after its leader, any vehicle after its required
    /// entry), so every later required entry is the maximum of one now and
    /// the exits placed since: no later after A, by the planner's
    /// monotonicity, step by step. While a same-lane pair remains unplaced
    /// (`pair_ahead`), the leader's plan depends on its required entry and
    /// its follower's cost need not be monotone in that plan (found by the
    /// property test against brute force): there only bit-equal required
    /// entries are comparable.
    ///
    /// Keeping two: dominance is transitive and `(J, tie-break)` a total
    /// order on orders, so if two kept labels dominate a prefix of the
    /// second-best order, completing them as it is completed gives two
    /// distinct orders better than it, which cannot be. A label dropped
    /// later is itself dominated by two kept ones, which dominate what it
    /// dominated: so a shadowed label always has a kept dominator.
    pub(super) fn insert(&mut self, ns: usize, st: Step, pair_ahead: bool, counts: &[usize]) {
        let pb = self.pb;
        let mut open = std::mem::take(&mut self.open_scratch);
        open.clear();
        open.extend(
            (0..pb.lanes.len())
                .filter(|&o| counts[o] + usize::from(o == st.lane) < pb.lanes[o].len()),
        );
        let exits = self.child_exits(&st);
        let stride = self.stride();
        let parent_row = st.parent as usize * stride;
        // Whether existing label `e` and the new one have identical plans on
        // every queue lane with a leader placed and a vehicle still to place.
        let same_leaders = |dp: &Self, e: u32| {
            let e_row = e as usize * stride;
            dp.queue_lanes.iter().enumerate().all(|(k, &lq)| {
                let c = counts[lq] + usize::from(lq == st.lane);
                if c == 0 || c >= dp.pb.lanes[lq].len() {
                    return true;
                }
                let ne = dp.lane_last[e_row + k];
                if lq == st.lane {
                    dp.nodes[ne as usize].plan == st.plan
                } else {
                    let nc = dp.lane_last[parent_row + k];
                    ne == nc || dp.nodes[ne as usize].plan == dp.nodes[nc as usize].plan
                }
            })
        };
        // (existing dominates new, new dominates existing)
        let compare = |dp: &mut Self, e: u32| -> (bool, bool) {
            let el = dp.labels[e as usize];
            let (mut e_dom, mut n_dom) = (el.cost <= st.cost, st.cost <= el.cost);
            for &o in &open {
                let (te, tn) = (el.exits.others(o), exits.others(o));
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
            if el.cost == st.cost {
                let ord = dp.key_cmp(
                    el.node,
                    dp.labels[st.parent as usize].node,
                    Some(st.vehicle),
                );
                e_dom &= ord != Ordering::Greater;
                n_dom &= ord != Ordering::Less;
            }
            (e_dom, n_dom)
        };
        let mut dominated = std::mem::take(&mut self.dominated_scratch);
        dominated.clear();
        let mut dominators = 0;
        let mut e = self.head[ns];
        while e != NONE {
            match compare(self, e) {
                (true, _) => dominators += 1,
                (false, true) => dominated.push(e),
                (false, false) => {}
            }
            if dominators >= self.keep {
                break;
            }
            e = self.labels[e as usize].next;
        }
        self.open_scratch = open;
        if dominators < self.keep {
            // `dominated` is in list order: unlink or shadow in one walk.
            let (mut prev, mut e, mut k) = (NONE, self.head[ns], 0);
            while e != NONE && k < dominated.len() {
                let next = self.labels[e as usize].next;
                if e == dominated[k] {
                    k += 1;
                    if self.keep == 1 || self.labels[e as usize].shadowed {
                        match prev {
                            NONE => self.head[ns] = next,
                            _ => self.labels[prev as usize].next = next,
                        }
                        e = next;
                        continue;
                    }
                    self.labels[e as usize].shadowed = true;
                }
                prev = e;
                e = next;
            }
            let new = self.push_child(&st, exits, dominators > 0);
            self.labels[new as usize].next = self.head[ns];
            self.head[ns] = new;
        }
        self.dominated_scratch = dominated;
    }

    /// Whether complete label `a` comes before `b`: lower cost, then the
    /// tie-break.
    pub(super) fn before(&mut self, a: u32, b: u32) -> bool {
        let (la, lb) = (self.labels[a as usize], self.labels[b as usize]);
        la.cost < lb.cost
            || (la.cost == lb.cost && self.key_cmp(la.node, lb.node, None) == Ordering::Less)
    }
}
