//! Turns: when a vehicle that has waited at its stop line may give up its
//! last chance to stop there — the rule that resolves a standoff the
//! shield cannot prove its way out of.
//!
//! The shield ([`crate::shield`]) lets a vehicle become unstoppable at a
//! zone only when every vehicle of another class there is proven out or
//! proven stoppable, "proven" meaning: from its last beacon, however old,
//! assuming it accelerated flat out since. Two vehicles resting at their
//! lines can prove each other stoppable only from beacons younger than
//! about 8 ticks (the 2 m standoff; more room would not fit a 20 m arm at
//! 3 s of staleness). When every beacon arrives older, neither can ever
//! prove the other, and both wait for good (issue 11: at a delay of 12
//! ticks not one vehicle left cross-paper).
//!
//! **The rule.** A vehicle is *bound* at its next stop line once it has
//! *waited* there: it has moved at most [`STILL_M`] over the last
//! [`BIND_TICKS`] ticks (as its published beacons show), within
//! [`BIND_BAND_M`] before that line. No vehicle stops there but by choice:
//! order-parked vehicles rest 0.5 m back, held ones 2 m back. A vehicle
//! chooses to when it has found, for a while, a vehicle of another class
//! there that it cannot prove and that is at rest, or that it could prove
//! from a fresh beacon but not from the one it has — a standoff, not a
//! crossing — and then creeps up to [`BIND_MARK_M`].
//! From then until it passes the line, it may give up stoppability at the
//! zones of that line only at ticks of its *turn*. Turns come from the
//! world's clock, the one thing every process knows alike (ticks are never
//! lost, delayed or forged by the fault model): the tick axis is cut into
//! blocks ([`Turns::block`]: a cycle of [`TURN_CYCLE_TICKS`] shared among
//! the colours), and block `b` belongs to colour
//! `b mod colours`. Each (zone, class) of the road has a colour, chosen once
//! from the geometry so that the classes of one zone differ and the zones
//! of one stop line (a chain) agree ([`Turns::new`]).
//!
//! **The proof it adds.** Vehicle `j` is *proven stoppable by its turn* at
//! a moment `m` when two of its beacons, stamped `k1 ≤ k2 − BIND_TICKS`,
//! put it at most [`STILL_M`] apart before the zone's line (which is the
//! next line on its route), and no tick of `j`'s turn lies in `[k2, m]`.
//! Sound: speed is never negative, so `j` moved at most [`STILL_M`] over
//! `[k2 − BIND_TICKS, k2]` and was bound at `k2`; it was at rest before its
//! line, so stoppable, at `k2`; bound, it gave up stoppability at no tick
//! of `[k2, m]`; so it is stoppable at `m`. Nothing in it depends on what
//! `j` heard, and nothing is sent: the binding is read off `j`'s motion and
//! the turn off the clock. The shield's safety argument goes through
//! unchanged, since it needs only that every proof is sound
//! (`ARCHITECTURE.md`, "Safety").
//!
//! **Why it ends a standoff.** Two bound vehicles of different colours:
//! in the turn of `i`, once a beacon of `j` stamped after `j`'s last turn
//! has reached `i`, `i` proves `j` and goes; `j` sees `i` out later and
//! goes in its own turn. That needs a beacon younger than the turn itself,
//! so a delay of up to about a block; lost beacons only wait
//! for the next turn. A vehicle that is not bound is not restricted, so
//! the rule costs nothing where beacons are fresh and nobody waits, and
//! at most a turn's wait (less than a cycle) to a vehicle
//! that has waited at its line.

use std::collections::{BTreeMap, BTreeSet};

use crate::run::{RouteZone, RunRoad};

/// Ticks a vehicle must have stood still before its next stop line to be
/// bound by its turn there: 1 s at 0.1 s a tick. Only a vehicle that chose
/// to wait in the band ([`BIND_BAND_M`]) stands there that long.
pub const BIND_TICKS: u64 = 10;

/// How far (m) a vehicle may creep over [`BIND_TICKS`] and still count as
/// standing still: more than twice the creep of a vehicle the shield holds
/// at rest (under 0.2 mm in all: `shield::hold`), far less than any
/// vehicle that is driving covers. Small enough that a bound vehicle can
/// show itself unbound by creeping on slower than
/// [`crate::shield::REST_MPS`] — at rest, so stoppable wherever it is
/// before its line, as a bound vehicle must stay — for a withdrawal's 12 s
/// within the room any bound vehicle has (about 9 mm:
/// `agent::guard::Withdrawal`). It was 5 cm before withdrawals.
pub const STILL_M: f64 = 0.0005;

/// A vehicle counts as waiting at its line only at rest within this far
/// (m) of it: nearer than any vehicle parks by its order
/// ([`crate::shield::PROVABLE_REST_M`], 0.5 m) or is held by the shield
/// (the 2 m standoff). A vehicle is bound there when it chose to be, by
/// creeping up to [`BIND_MARK_M`], or when the shield held it too late to
/// rest further back — and there, nobody could prove it stoppable from a
/// beacon two ticks old, so without the turn it would block for good.
pub const BIND_BAND_M: f64 = 0.45;

/// Where (m before its line) a vehicle that chose to be bound comes to
/// rest: inside [`BIND_BAND_M`], and still stoppable.
pub const BIND_MARK_M: f64 = 0.3;

/// Ticks of one turn cycle: 100 s, shared out in equal blocks among the
/// road's colours ([`Turns::block`]: 50 s each on a cross, 25 s on the
/// four arms of `b3d/jnc02`). A bound vehicle can be proven by a beacon
/// stamped in its own block's gap only if that beacon reaches the other
/// within the other's block, so the block bounds the staleness the rule
/// resolves (the goal is 20 ticks of delay plus 10 of jitter). It also
/// sets what each handover costs: under staleness a turn passes only once
/// the road that crossed last is seen out and the other road's new head
/// has waited and been bound (8–15 s at a delay of 1 s), and a block
/// carries its road's queue for the rest. With 4 s blocks that cost
/// outlasted the block: at `--drop 0.5 --delay 10 --jitter 5 --reorder
/// 0.2` on cross-paper one road got one vehicle out per cycle and the
/// other none for 230 s, and 51–66 of the 70–88 vehicles of seeds 1–5
/// left; with 50 s blocks all of them do (`BENCHMARKS.md`, "Turns of
/// 50 s"). The price is a bound vehicle's wait, up to `colours − 1`
/// blocks, so the cycle, not the block, is fixed: 50 s blocks on the five
/// colours of `jnc02` left bound vehicles standing for minutes. A vehicle
/// is bound only after a standoff, so runs with fresh beacons rarely wait
/// for a turn.
pub const TURN_CYCLE_TICKS: u64 = 1000;

/// The shortest block (ticks), however many colours: 4 s.
pub const MIN_TURN_TICKS: u64 = 40;

/// The colours of a road's (zone, class) pairs and the turn cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct Turns {
    colour: BTreeMap<(usize, usize), usize>,
    colours: usize,
}

/// Which groups of (zone, class) nodes meet: `roots[i]` is the group of
/// node `i` (`index` maps a node to `i`), and two groups meet where two
/// classes of one zone belong to them.
fn meetings(
    road: &RunRoad,
    index: &BTreeMap<(usize, usize), usize>,
    roots: &[usize],
) -> BTreeMap<usize, BTreeSet<usize>> {
    let mut adjacent: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
    for (z, pt) in road.points.iter().enumerate() {
        for a in &pt.members {
            for b in &pt.members {
                let (ra, rb) = (roots[index[&(z, a.class)]], roots[index[&(z, b.class)]]);
                if a.class != b.class && ra != rb {
                    adjacent.entry(ra).or_default().insert(rb);
                }
            }
        }
    }
    adjacent
}

/// The groups of `lines` (the group of each node: the nodes of one stop
/// line) joined by entry lane: in the order of the lanes' first routes,
/// each group with a route of the lane joins the lane's first group unless
/// some node of the one meets some node of the other. A lane's routes
/// leave it one file, so its head blocks every route behind it: with a
/// colour per line, a head whose route's turn had not come held the
/// vehicles of the lane's other routes too, through their turns, and the
/// heads of a junction of shared lanes waited for a block of their colour
/// among five (`b3d/jnc02`: 4 of 5 runs stuck at a delay of 20 ticks).
/// Joined, the lane crosses in its block whatever route its head takes —
/// the split phasing of a signal. Roads whose routes keep their lanes to
/// themselves (the crosses, the highways) keep their colours.
fn lane_phases(
    road: &RunRoad,
    index: &BTreeMap<(usize, usize), usize>,
    lines: &[usize],
) -> Vec<usize> {
    let adjacent = meetings(road, index, lines);
    let mut of_lane: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
    for (z, pt) in road.points.iter().enumerate() {
        for m in &pt.members {
            of_lane
                .entry(road.entry_lane(m.route))
                .or_default()
                .insert(lines[index[&(z, m.class)]]);
        }
    }
    let mut joined: Vec<usize> = (0..lines.len()).collect();
    for groups in of_lane.values() {
        let mut groups = groups.iter().copied();
        let Some(first) = groups.next() else {
            continue;
        };
        for g in groups {
            let (a, b) = (root(&mut joined, first), root(&mut joined, g));
            if a == b {
                continue;
            }
            let mut of = |r: usize| -> Vec<usize> {
                (0..lines.len())
                    .filter(|&i| lines[i] == i && root(&mut joined, i) == r)
                    .collect()
            };
            let (xs, ys) = (of(a), of(b));
            let meet = xs.iter().any(|x| {
                adjacent
                    .get(x)
                    .is_some_and(|near| ys.iter().any(|y| near.contains(y)))
            });
            if !meet {
                joined[a.max(b)] = a.min(b);
            }
        }
    }
    lines.iter().map(|&g| root(&mut joined, g)).collect()
}

/// Union–find over node indices.
fn root(parent: &mut [usize], mut a: usize) -> usize {
    while parent[a] != a {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    a
}

impl Turns {
    /// Colours every (zone, class) of `road`:
    /// - the zones that share a stop line on some route take one colour (a
    ///   vehicle bound there gives up stoppability at all of them at once);
    /// - so do the groups of one entry lane wherever none of them meets
    ///   another ([`lane_phases`]): the lane's queue then flows in its
    ///   block whatever route its head takes;
    /// - the classes of one zone take different colours wherever that is
    ///   possible (greedy, in index order, so every process finds the same
    ///   colours). Where it is not — one line's zones meeting a class of
    ///   their own chain's zone — the two share a turn: still safe, only
    ///   not resolved by turns.
    pub fn new(road: &RunRoad) -> Self {
        let nodes: Vec<(usize, usize)> = road
            .points
            .iter()
            .enumerate()
            .flat_map(|(z, pt)| pt.members.iter().map(move |m| (z, m.class)))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let index: BTreeMap<(usize, usize), usize> =
            nodes.iter().enumerate().map(|(i, &n)| (n, i)).collect();
        let mut parent: Vec<usize> = (0..nodes.len()).collect();
        for zones in &road.stops {
            for pair in zones.windows(2) {
                let (a, b) = (&pair[0], &pair[1]);
                if (a.member.line - b.member.line).abs() < 1e-9 {
                    let (ia, ib) = (
                        index[&(a.zone, a.member.class)],
                        index[&(b.zone, b.member.class)],
                    );
                    let (ra, rb) = (root(&mut parent, ia), root(&mut parent, ib));
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
        let lines: Vec<usize> = (0..nodes.len()).map(|i| root(&mut parent, i)).collect();
        let roots = lane_phases(road, &index, &lines);
        let adjacent = meetings(road, &index, &roots);
        let mut of_root: BTreeMap<usize, usize> = BTreeMap::new();
        for &r in roots.iter().collect::<BTreeSet<_>>() {
            let taken: BTreeSet<usize> = adjacent
                .get(&r)
                .into_iter()
                .flatten()
                .filter_map(|n| of_root.get(n).copied())
                .collect();
            let c = (0..).find(|c| !taken.contains(c)).unwrap_or(0);
            of_root.insert(r, c);
        }
        let colour: BTreeMap<(usize, usize), usize> = nodes
            .iter()
            .enumerate()
            .map(|(i, &n)| (n, of_root[&roots[i]]))
            .collect();
        let colours = colour.values().max().map_or(1, |c| c + 1);
        Self { colour, colours }
    }

    /// A cycle of `colours` colours and no road: every pair has colour 0
    /// (for tests of the turn arithmetic).
    pub fn with_colours(colours: usize) -> Self {
        Self {
            colour: BTreeMap::new(),
            colours: colours.max(1),
        }
    }

    /// The colour of `class` at `zone` (0 for a pair the road does not
    /// have).
    pub fn colour(&self, zone: usize, class: usize) -> usize {
        self.colour.get(&(zone, class)).copied().unwrap_or(0)
    }

    /// How many colours the cycle has.
    pub fn colours(&self) -> usize {
        self.colours
    }

    /// Ticks of one block: [`TURN_CYCLE_TICKS`] shared among the colours,
    /// at least [`MIN_TURN_TICKS`].
    pub fn block(&self) -> u64 {
        (TURN_CYCLE_TICKS / self.colours.max(1) as u64).max(MIN_TURN_TICKS)
    }

    /// Whether tick `k` is in the turn of `colour`.
    pub fn in_turn(&self, k: u64, colour: usize) -> bool {
        (k / self.block()) % self.colours as u64 == colour as u64
    }

    /// The first tick after `k` at which a turn of `colour` begins.
    pub fn next_start(&self, k: u64, colour: usize) -> u64 {
        let n = self.colours as u64;
        let colour = colour as u64 % n;
        let b = k / self.block() + 1;
        (b + (colour + n - b % n) % n) * self.block()
    }

    /// Whether any tick of `[from, to]` is in the turn of `colour`.
    pub fn any_turn(&self, from: u64, to: u64, colour: usize) -> bool {
        if to < from {
            return false;
        }
        let n = self.colours as u64;
        let block = self.block();
        if (to / block) - (from / block) + 1 >= n {
            return true;
        }
        (from / block..=to / block).any(|b| b % n == colour as u64)
    }
}

/// The stop line (m of route distance) a vehicle at `s` on a route with
/// `zones` waits at next: the nearest line ahead of it.
pub fn next_line(zones: &[RouteZone], s: f64) -> Option<f64> {
    zones
        .iter()
        .map(|z| z.member.line)
        .filter(|&l| l > s)
        .reduce(f64::min)
}

/// Whether a vehicle at `s`, before its next stop line at `line`, stands
/// where waiting binds it ([`BIND_BAND_M`]).
pub fn in_band(line: f64, s: f64) -> bool {
    let x = line - s;
    x > 0.0 && x <= BIND_BAND_M
}

/// A vehicle's own binding, tracked from the beacons it published.
#[derive(Clone, Debug, Default)]
pub struct Binding {
    /// Its published `(tick, s)` within [`STILL_M`] of the latest.
    still: std::collections::VecDeque<(u64, f64)>,
    /// The stop lines (m) it is bound at.
    lines: Vec<f64>,
}

impl Binding {
    /// Records the beacon it publishes at tick `k` from `s` on a route with
    /// `zones`. A vehicle is bound at its next line from the first tick at which it
    /// has stood still there for [`BIND_TICKS`], until it passes that line.
    pub fn publish(&mut self, k: u64, s: f64, zones: &[RouteZone]) {
        self.still.push_back((k, s));
        while self.still.front().is_some_and(|&(_, s0)| s - s0 > STILL_M) {
            self.still.pop_front();
        }
        self.lines.retain(|&l| l > s);
        if let (true, Some(line)) = (self.shows_bound(zones), next_line(zones, s)) {
            if !self.bound_at(line) {
                self.lines.push(line);
            }
        }
    }

    /// Whether it is bound at the stop line `line` (m).
    pub fn bound_at(&self, line: f64) -> bool {
        self.lines.iter().any(|&l| (l - line).abs() < 1e-9)
    }

    /// Whether the beacon it published last shows it bound to the others
    /// on a route with `zones`: still for [`BIND_TICKS`] up to it, within
    /// the band before its next line (what the others read off the
    /// beacons they receive: two beacons a binding's span apart and within
    /// [`STILL_M`] of each other, whichever of them arrived).
    pub fn shows_bound(&self, zones: &[RouteZone]) -> bool {
        match (self.still.front(), self.still.back()) {
            (Some(&(k1, _)), Some(&(k, s))) => {
                k1 + BIND_TICKS <= k && next_line(zones, s).is_some_and(|line| in_band(line, s))
            }
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    fn road(text: &str) -> RunRoad {
        RunRoad::new(&Scenario::parse_toml(text, "test").expect("scenario")).expect("road")
    }

    const CROSS: &str = include_str!("../../scenarios/cross-paper.toml");

    #[test]
    fn the_two_roads_of_a_cross_take_turns() {
        let r = road(CROSS);
        let t = Turns::new(&r);
        assert_eq!(t.colours(), 2);
        let pt = &r.points[0];
        let cs: BTreeSet<usize> = pt.members.iter().map(|m| t.colour(0, m.class)).collect();
        assert_eq!(cs.len(), 2, "{t:?}");
        // blocks alternate
        let b = t.block();
        assert_eq!(b, TURN_CYCLE_TICKS / 2, "two colours share the cycle");
        assert!(t.in_turn(0, 0) && !t.in_turn(0, 1));
        assert!(t.in_turn(b, 1) && !t.in_turn(b, 0));
        assert!(t.in_turn(2 * b + 3, 0));
        assert!(!t.any_turn(b, 2 * b - 1, 0));
        assert!(t.any_turn(b, 2 * b, 0));
        assert!(!t.any_turn(5, 4, 0), "an empty range has no turn");
    }

    #[test]
    fn the_next_start_of_a_turn_is_the_first_block_of_its_colour_after_the_tick() {
        for n in 1..=5usize {
            let t = Turns::with_colours(n);
            let block = t.block();
            assert!(block * n as u64 <= TURN_CYCLE_TICKS && block >= MIN_TURN_TICKS);
            for k in (0..(2 * n as u64 + 1) * block).step_by(7) {
                for c in 0..n {
                    let next = t.next_start(k, c);
                    assert!(next > k && next % block == 0, "{n} {k} {c}: {next}");
                    assert!(t.in_turn(next, c), "{n} {k} {c}: {next}");
                    let earlier = (k / block + 1..next / block).any(|b| t.in_turn(b * block, c));
                    assert!(!earlier, "{n} {k} {c}: a block of its colour before {next}");
                }
            }
        }
    }

    #[test]
    fn every_b3d_road_colours_each_zone_apart_and_each_line_alike() {
        macro_rules! b3d {
            ($($n:literal),*) => { [$(($n, include_str!(concat!("../../scenarios/b3d/", $n, ".toml")))),*] };
        }
        for (name, text) in b3d!(
            "jnc00", "jnc01", "jnc02", "jnc03", "jnc04", "jnc05", "jnc06", "jnc07", "hwy06",
            "hwy07", "hwy08", "hwy09", "hwy10", "hwy11"
        ) {
            let r = road(text);
            let t = Turns::new(&r);
            // one line's zones share a colour
            for zones in &r.stops {
                for pair in zones.windows(2) {
                    if (pair[0].member.line - pair[1].member.line).abs() < 1e-9 {
                        assert_eq!(
                            t.colour(pair[0].zone, pair[0].member.class),
                            t.colour(pair[1].zone, pair[1].member.class),
                            "{name}"
                        );
                    }
                }
            }
            // the classes of a zone differ, counted where they can
            let mut apart = 0;
            let mut pairs = 0;
            for (z, pt) in r.points.iter().enumerate() {
                let classes: BTreeSet<usize> = pt.members.iter().map(|m| m.class).collect();
                for &a in &classes {
                    for &b in classes.iter().filter(|&&b| b > a) {
                        pairs += 1;
                        apart += usize::from(t.colour(z, a) != t.colour(z, b));
                    }
                }
            }
            assert!(
                pairs == 0 || apart * 10 >= pairs * 9,
                "{name}: {apart} of {pairs} class pairs apart, {} colours",
                t.colours()
            );
        }
    }

    #[test]
    fn the_routes_of_one_entry_lane_share_a_turn_where_they_never_meet() {
        // jnc02: left, through and right share each arm's lane; the arm
        // crosses in its block whatever route its head takes (split
        // phasing), four blocks of 25 s, one per arm
        let r = road(include_str!("../../scenarios/b3d/jnc02.toml"));
        let t = Turns::new(&r);
        assert_eq!(t.colours(), 4, "{t:?}");
        let line_colour = |route: usize| -> BTreeSet<usize> {
            r.zones_on(route)
                .iter()
                .map(|z| t.colour(z.zone, z.member.class))
                .collect()
        };
        let mut arms = BTreeSet::new();
        for a in 0..r.routes.len() {
            assert_eq!(line_colour(a).len(), 1, "route {a}: one line, one colour");
            for b in 0..r.routes.len() {
                let lane = r.one_file_until(a, b).is_some();
                assert_eq!(
                    line_colour(a) == line_colour(b),
                    lane,
                    "routes {a} and {b}: one colour exactly when they share a lane"
                );
            }
            arms.insert(line_colour(a).into_iter().next());
        }
        assert_eq!(arms.len(), 4);
        // a cross keeps one colour per road: its routes have lanes of
        // their own
        let cross = road(CROSS);
        let t = Turns::new(&cross);
        assert_eq!(t.colours(), 2);
        let c0 = t.colour(0, cross.points[0].members[0].class);
        let c1 = t.colour(0, cross.points[0].members[1].class);
        assert_ne!(c0, c1);
    }

    #[test]
    fn a_vehicle_is_bound_once_it_has_stood_still_at_its_line() {
        let r = road(CROSS);
        let zones = r.zones_on(0);
        let line = zones[0].member.line;
        let mut b = Binding::default();
        // approaching: never bound
        let s = line - 2.0;
        for k in 0..40u64 {
            b.publish(k, s * k as f64 / 40.0, zones);
            assert!(!b.bound_at(line));
        }
        // standing 2 m before the line, at the standoff: not bound
        for k in 40..80 {
            b.publish(k, s, zones);
            assert!(!b.bound_at(line), "{k}");
        }
        // creeping up to the mark, then standing there
        let mark = line - BIND_MARK_M;
        for k in 80..80 + BIND_TICKS {
            b.publish(k, mark, zones);
            assert!(!b.bound_at(line), "{k}");
        }
        b.publish(80 + BIND_TICKS, mark + 0.8 * STILL_M, zones);
        assert!(b.bound_at(line));
        // creeping on keeps the binding; passing the line ends it
        b.publish(81 + BIND_TICKS, line - 0.1, zones);
        assert!(b.bound_at(line));
        b.publish(82 + BIND_TICKS, line + 0.1, zones);
        assert!(!b.bound_at(line));
    }
}
