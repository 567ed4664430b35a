//! The control group that does communicate (`--policy reservation`): an
//! intersection manager per junction, after AIM (Dresner & Stone, "A
//! Multiagent Approach to Autonomous Intersection Management", JAIR 2008).
//!
//! - **Junctions.** Conflict points are grouped into junctions: two points
//!   are one junction when some route passes both with too little room to
//!   wait between them (the zones are chained) or when they lie within
//!   [`JUNCTION_M`] of each other ([`junctions`]). Each junction has one
//!   manager process.
//! - **Passages.** A route's stretch through one junction ([`Passage`]):
//!   its zones there, in order, and its stop line (the first zone's).
//! - **Requests.** A vehicle within its horizon of a passage's line, and
//!   without a grant, asks the junction's manager for one, giving the time
//!   and speed at which it would reach its line ([`crate::wire::Request`]):
//!   [`REQUEST_LEAD_S`] after its free approach would, at the speed its
//!   plan for that time has there.
//!   A new request replaces any reservation the vehicle held there.
//! - **Grants, first come first served.** The manager books the vehicle's
//!   occupancy of every zone of its passage ([`occupancy`]) if no zone's
//!   interval, widened by the headway, overlaps a booked one of another
//!   class; else it rejects the request ([`Manager::handle`]). Requests
//!   are handled once per tick, in a fixed order (stamp, then vehicle), so
//!   a lockstep run replays exactly.
//! - **The promise.** A granted vehicle reaches its line no earlier than
//!   granted and, from its line on, drives at least as fast as from
//!   [`FLOOR`] of its granted speed accelerating at [`PROMISE_ACCEL_MPS2`]
//!   up to the crossing speed; the booked interval of each zone runs from
//!   the earliest the vehicle could enter it (full acceleration from its
//!   granted speed) to the latest its rear could leave it under that
//!   promise. A vehicle that finds it cannot reach its line within
//!   [`LATE_S`] of the grant asks again. The shield still guards every
//!   zone: a lost grant costs time, never separation.
//! - **Done, as in AIM.** Out of the junction, a vehicle says so
//!   ([`crate::wire::Done`], [`DONE_REPEATS`] times, [`DONE_EVERY_TICKS`]
//!   apart, since a word can be lost) and its manager frees the booking
//!   ([`Manager::done`]). A vehicle can fall behind its promise (held by
//!   the vehicle ahead in a queue through a long merge zone): a booking
//!   whose interval has passed without its Done is *overdue*, and its
//!   zones count as still occupied, with no end, until the Done arrives or
//!   [`OVERDUE_S`] have passed ([`Manager::expire`]). Expiring bookings on
//!   their intervals alone left vehicles inside zones whose slots had been
//!   granted to others: on `b3d/hwy11`, clean, 599 vehicle-ticks of grants
//!   their manager no longer booked, one vehicle 27 s past its booking.
//!   A vehicle says Done too of a booking it gives up (AIM's cancel): a
//!   grant it missed, or a request that timed out, whose reply, lost, may
//!   have been a grant. Without it a missed grant's booking stood overdue
//!   in the others' way until its vehicle asked again (`b3d/hwy06`, clean:
//!   1 349 vehicle-ticks of bookings their vehicles did not know of; 40
//!   with it, each a Done in flight).

use std::collections::BTreeMap;

use crate::run::{RouteZone, RunRoad};
use crate::wire::Request;
use crate::{Params, VehicleId};

/// Conflict points this close (m) are one junction.
pub const JUNCTION_M: f64 = 30.0;

/// Share of its granted speed a vehicle keeps, at least, past its line.
pub const FLOOR: f64 = 0.8;

/// Acceleration (m/s²) a granted vehicle keeps, at least, past its line
/// until it crosses at the crossing speed.
pub const PROMISE_ACCEL_MPS2: f64 = 0.5;

/// How late (s) a granted vehicle may still reach its line.
pub const LATE_S: f64 = 0.3;

/// How much later (s) than its free approach a vehicle asks to reach its
/// line: the reply takes at least two ticks, more when delayed, and a
/// vehicle that may not pass its line meanwhile slows for it. Asked for its
/// free arrival, a vehicle waiting at rest missed every grant by the
/// reply's latency (a faulty smoke run: 62 of 69 grants missed, stuck).
pub const REQUEST_LEAD_S: f64 = 1.0;

/// Ticks a rejected vehicle waits before it asks again (AIM's back-off).
pub const BACKOFF_TICKS: u64 = 5;

/// Ticks a vehicle waits for a reply before it asks again: the request or
/// its reply may be lost.
pub const REPLY_TIMEOUT_TICKS: u64 = 10;

/// How many times a vehicle out of a junction says Done there.
pub const DONE_REPEATS: u32 = 10;

/// Ticks between two of a vehicle's Done words.
pub const DONE_EVERY_TICKS: u64 = 10;

/// How long (s) after its interval an overdue booking, whose Done never
/// came, is held before it is forgotten (its vehicle lost, or every Done
/// lost).
pub const OVERDUE_S: f64 = 60.0;

/// The name junction `j`'s manager goes by: its bus user, and its end of
/// every link of the fault model.
pub fn manager_name(j: usize) -> String {
    format!("manager-{j}")
}

/// Each conflict point's junction, numbered from 0 in the order of their
/// lowest point.
pub fn junctions(road: &RunRoad) -> Vec<usize> {
    let n = road.points.len();
    let mut up: Vec<usize> = (0..n).collect();
    fn root(up: &mut [usize], mut i: usize) -> usize {
        while up[i] != i {
            up[i] = up[up[i]];
            i = up[i];
        }
        i
    }
    let join = |up: &mut Vec<usize>, a: usize, b: usize| {
        let (ra, rb) = (root(up, a), root(up, b));
        if ra != rb {
            up[ra.max(rb)] = ra.min(rb);
        }
    };
    for zones in &road.stops {
        for w in zones.windows(2) {
            if w[1].chained {
                join(&mut up, w[0].zone, w[1].zone);
            }
        }
    }
    for a in 0..n {
        for b in a + 1..n {
            let (pa, pb) = (&road.points[a], &road.points[b]);
            if (pa.x - pb.x).hypot(pa.y - pb.y) < JUNCTION_M {
                join(&mut up, a, b);
            }
        }
    }
    let mut number: BTreeMap<usize, usize> = BTreeMap::new();
    (0..n)
        .map(|i| {
            let r = root(&mut up, i);
            let next = number.len();
            *number.entry(r).or_insert(next)
        })
        .collect()
}

/// How many junctions (so reservation managers) `road` has.
pub fn junction_count(road: &RunRoad) -> usize {
    junctions(road).into_iter().max().map_or(0, |j| j + 1)
}

/// A route's stretch through one junction.
#[derive(Clone, Debug, PartialEq)]
pub struct Passage {
    /// The junction.
    pub junction: usize,
    /// Its zones on the route, in order of entry.
    pub zones: Vec<RouteZone>,
    /// Route distance (m) of its stop line: the first zone's.
    pub line: f64,
    /// Route distance (m) the rear must pass to have left the last zone.
    pub exit: f64,
}

/// The passages of every route, in order along it.
pub fn passages(road: &RunRoad, junction_of: &[usize]) -> Vec<Vec<Passage>> {
    road.stops
        .iter()
        .map(|zones| {
            let mut out: Vec<Passage> = Vec::new();
            for z in zones {
                let j = junction_of[z.zone];
                match out.last_mut() {
                    Some(p) if p.junction == j => {
                        p.zones.push(*z);
                        p.exit = p.exit.max(z.member.exit);
                    }
                    _ => out.push(Passage {
                        junction: j,
                        zones: vec![*z],
                        line: z.member.line.min(z.member.entry),
                        exit: z.member.exit,
                    }),
                }
            }
            out
        })
        .collect()
}

/// One zone booked for one vehicle: its point, the vehicle's class there,
/// and the interval (s) from the earliest its front may enter to the
/// latest its rear may leave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slot {
    /// The conflict point.
    pub point: usize,
    /// The vehicle's class there.
    pub class: usize,
    /// Earliest entry (s).
    pub from_s: f64,
    /// Latest exit (s).
    pub to_s: f64,
}

/// Time (s) to cover `d` m from speed `v0`, accelerating at `a` up to
/// `v_top` and holding it then.
fn time_to_cover(d: f64, v0: f64, a: f64, v_top: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    let v0 = v0.max(0.0);
    if v0 >= v_top || a <= 0.0 {
        return if v0 > 0.0 { d / v0 } else { f64::INFINITY };
    }
    let d_acc = (v_top * v_top - v0 * v0) / (2.0 * a);
    if d <= d_acc {
        ((v0 * v0 + 2.0 * a * d).sqrt() - v0) / a
    } else {
        (v_top - v0) / a + (d - d_acc) / v_top
    }
}

/// The zones of `passage` as booked for a vehicle reaching the line at
/// `arrive_s` at `speed_mps` (see the module's documentation).
pub fn occupancy(passage: &Passage, arrive_s: f64, speed_mps: f64, p: &Params) -> Vec<Slot> {
    let slow_top = p.v_cross_mps.max(FLOOR * speed_mps);
    passage
        .zones
        .iter()
        .map(|z| {
            let d_in = z.member.entry - passage.line;
            let d_out = z.member.exit + p.length_m - passage.line;
            Slot {
                point: z.zone,
                class: z.member.class,
                from_s: arrive_s + time_to_cover(d_in, speed_mps, p.a_max_mps2, p.v_max_mps),
                to_s: arrive_s
                    + time_to_cover(d_out, FLOOR * speed_mps, PROMISE_ACCEL_MPS2, slow_top),
            }
        })
        .collect()
}

/// One junction's book of reservations: per vehicle, the tick of the
/// request it booked, and its slots.
#[derive(Clone, Debug, Default)]
pub struct Manager {
    booked: BTreeMap<VehicleId, (u64, Vec<Slot>)>,
}

impl Manager {
    /// A manager with nothing booked.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets every reservation overdue by more than [`OVERDUE_S`] at
    /// `now_s` (no Done came), and says whose they were.
    pub fn expire(&mut self, now_s: f64) -> Vec<VehicleId> {
        let mut gone = Vec::new();
        self.booked.retain(|who, (_, slots)| {
            let live = slots.iter().any(|s| s.to_s + OVERDUE_S >= now_s);
            if !live {
                gone.push(who.clone());
            }
            live
        });
        gone
    }

    /// `who` is out of the junction, having held the grant of its request
    /// of `request_k`: its booking is freed. Whether one was (a repeated or
    /// stale Done frees nothing).
    pub fn done(&mut self, who: &VehicleId, request_k: u64) -> bool {
        if self.booked.get(who).is_some_and(|(k, _)| *k == request_k) {
            self.booked.remove(who);
            true
        } else {
            false
        }
    }

    /// Handles `req`, a request to reach `passage`'s line, at `now_s`: the
    /// vehicle's earlier reservation here is cancelled, and the new one
    /// booked if it overlaps no other vehicle's of another class at any
    /// zone, each interval widened by the headway. A zone whose booked
    /// interval has passed without its vehicle's Done is still occupied,
    /// with no end. Whether granted.
    pub fn handle(&mut self, req: &Request, passage: &Passage, now_s: f64, p: &Params) -> bool {
        self.booked.remove(&req.id);
        let mine = occupancy(passage, req.arrive_s, req.speed_mps, p);
        if mine.iter().any(|s| !s.to_s.is_finite()) {
            return false;
        }
        let h = p.headway_s;
        let clash = self.booked.values().flat_map(|(_, b)| b).any(|b| {
            let to_s = if b.to_s < now_s {
                f64::INFINITY
            } else {
                b.to_s
            };
            mine.iter().any(|m| {
                m.point == b.point
                    && m.class != b.class
                    && m.from_s - h < to_s
                    && b.from_s - h < m.to_s
            })
        });
        if !clash {
            self.booked.insert(req.id.clone(), (req.k, mine));
        }
        !clash
    }

    /// Vehicles holding a reservation.
    pub fn holders(&self) -> impl Iterator<Item = &VehicleId> {
        self.booked.keys()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::consensus::Member;

    fn zone(point: usize, class: usize, entry: f64, exit: f64) -> RouteZone {
        RouteZone {
            zone: point,
            member: Member {
                route: class,
                at: 0.5 * (entry + exit),
                class,
                entry,
                exit,
                line: entry,
                clear: exit,
            },
            chained: false,
        }
    }

    /// `id`'s request (of tick 0) to reach the line at `arrive_s`.
    fn ask(id: &str, arrive_s: f64, speed_mps: f64) -> Request {
        Request {
            id: id.into(),
            k: 0,
            junction: 0,
            arrive_s,
            speed_mps,
        }
    }

    fn passage(class: usize) -> Passage {
        Passage {
            junction: 0,
            zones: vec![zone(0, class, 50.0, 56.0)],
            line: 50.0,
            exit: 56.0,
        }
    }

    #[test]
    fn the_first_request_is_granted_and_an_overlapping_one_rejected() {
        let p = Params::default();
        let mut m = Manager::new();
        assert!(m.handle(&ask("a", 10.0, 5.0), &passage(0), 0.0, &p));
        assert!(
            !m.handle(&ask("b", 10.5, 5.0), &passage(1), 0.0, &p),
            "overlap"
        );
        // the same file is car-following, not a conflict
        assert!(m.handle(&ask("c", 10.5, 5.0), &passage(0), 0.0, &p));
        // later, clear of a's interval and the headway
        let a_out = occupancy(&passage(0), 10.0, 5.0, &p)[0].to_s;
        assert!(m.handle(
            &ask("b", a_out + p.headway_s + 1.0, 5.0),
            &passage(1),
            0.0,
            &p
        ));
    }

    #[test]
    fn a_repeated_request_replaces_the_vehicles_own_and_is_granted_again() {
        let p = Params::default();
        let mut m = Manager::new();
        assert!(m.handle(&ask("a", 10.0, 5.0), &passage(0), 0.0, &p));
        // the duplicate (or a retry) does not clash with itself
        assert!(m.handle(&ask("a", 10.0, 5.0), &passage(0), 0.0, &p));
        assert!(m.handle(&ask("a", 15.0, 5.0), &passage(0), 0.0, &p));
        assert_eq!(m.holders().count(), 1);
        // its earlier slot is free for another now
        assert!(m.handle(&ask("b", 10.0, 5.0), &passage(1), 0.0, &p));
    }

    #[test]
    fn a_rejected_request_cancels_the_earlier_reservation_and_old_ones_expire() {
        let p = Params::default();
        let mut m = Manager::new();
        assert!(m.handle(&ask("a", 10.0, 5.0), &passage(0), 0.0, &p));
        assert!(m.handle(&ask("b", 20.0, 5.0), &passage(1), 0.0, &p));
        // a asks again for a time b holds: rejected, and a holds nothing
        assert!(!m.handle(&ask("a", 20.0, 5.0), &passage(0), 0.0, &p));
        assert_eq!(m.holders().collect::<Vec<_>>(), [&VehicleId::from("b")]);
        assert_eq!(m.expire(1000.0), [VehicleId::from("b")], "overdue for long");
        assert_eq!(m.holders().count(), 0);
    }

    #[test]
    fn done_frees_a_booking_at_once_and_a_stale_done_frees_nothing() {
        let p = Params::default();
        let mut m = Manager::new();
        let a = Request {
            k: 3,
            ..ask("a", 10.0, 5.0)
        };
        assert!(m.handle(&a, &passage(0), 0.0, &p));
        assert!(!m.handle(&ask("b", 10.5, 5.0), &passage(1), 0.0, &p));
        assert!(!m.done(&"a".into(), 2), "a Done for another request");
        assert!(m.done(&"a".into(), 3));
        assert!(!m.done(&"a".into(), 3), "repeated: nothing left to free");
        assert!(m.handle(&ask("b", 10.5, 5.0), &passage(1), 0.0, &p));
    }

    #[test]
    fn an_overdue_booking_occupies_its_zone_until_done_then_expires() {
        let p = Params::default();
        let mut m = Manager::new();
        assert!(m.handle(&ask("a", 10.0, 5.0), &passage(0), 0.0, &p));
        let a_out = occupancy(&passage(0), 10.0, 5.0, &p)[0].to_s;
        // b asks for a time after a's interval and its headway: granted
        // while a may still keep it ...
        let later = ask("b", a_out + p.headway_s + 1.0, 5.0);
        let mut early = m.clone();
        assert!(early.handle(&later, &passage(1), a_out - 1.0, &p));
        // ... not once a's interval is over and a has not said Done: a
        // is still in the zone, for all the manager knows
        assert!(!m.handle(&later, &passage(1), a_out + 0.5, &p));
        assert_eq!(m.expire(a_out + OVERDUE_S - 0.5), Vec::<VehicleId>::new());
        assert_eq!(m.expire(a_out + OVERDUE_S + 0.5), [VehicleId::from("a")]);
        assert!(m.handle(&later, &passage(1), a_out + OVERDUE_S + 0.5, &p));
    }

    #[test]
    fn the_booked_interval_covers_the_fastest_entry_and_the_slowest_exit() {
        let p = Params::default();
        let s = occupancy(&passage(0), 10.0, 5.0, &p)[0];
        assert_eq!(s.from_s, 10.0, "the line is the zone's entry");
        // the rear leaves after 6 + L m at no more than the promise's pace
        let slowest = 10.0 + (6.0 + p.length_m) / (FLOOR * 5.0);
        let fastest = 10.0 + (6.0 + p.length_m) / p.v_max_mps;
        assert!(s.to_s <= slowest + 1e-9 && s.to_s >= fastest, "{s:?}");
        // from rest the promise still bounds the exit
        assert!(occupancy(&passage(0), 10.0, 0.0, &p)[0].to_s.is_finite());
    }

    #[test]
    fn time_to_cover_matches_the_kinematics() {
        assert!((time_to_cover(8.0, 0.0, 1.0, 10.0) - 4.0).abs() < 1e-12);
        assert!((time_to_cover(10.0, 5.0, 1.0, 5.0) - 2.0).abs() < 1e-12);
        // 2 s to reach 4 m/s (6 m), then 4 m at 4 m/s
        assert!((time_to_cover(10.0, 2.0, 1.0, 4.0) - 3.0).abs() < 1e-12);
        assert!(time_to_cover(1.0, 0.0, 0.0, 4.0).is_infinite());
    }
}
