//! A vehicle's side of `--policy reservation`: it asks each junction's
//! manager for a reservation of its passage and drives to keep it
//! ([`etiquette_common::reservation`] has the protocol).
//!
//! Per passage (the route's stretch through one junction) the vehicle is
//! idle, waiting for a reply, or granted:
//! - **idle**, within its horizon of the line and first in its lane (its
//!   range sensor sees nobody ahead before the line, as in AIM, where only
//!   a lane's lead vehicle asks): it asks to reach the line
//!   [`REQUEST_LEAD_S`] after its free approach would, and waits;
//! - **waiting**: a grant makes it granted; a rejection makes it idle
//!   again for [`BACKOFF_TICKS`] (AIM's back-off); no reply within its
//!   timeout (the request or its reply lost, or late) and it asks again.
//!   The timeout starts at [`REPLY_TIMEOUT_TICKS`], grows by half a second
//!   at each miss (up to 4 s) and is set to at least twice the round trip
//!   at each reply; the arrival it
//!   asks for is at least twice that round trip after its free approach's.
//!   With a fixed timeout, a 5-tick delay each way (a reply 12 ticks after
//!   its request) outlived every request: `cross-paper --delay 5` had no
//!   vehicle out;
//! - **granted**: it plans to reach its line no earlier than granted; if
//!   its free approach can no longer make the line within [`LATE_S`] of
//!   the grant (held back by the vehicle ahead, or by the shield), the
//!   grant is missed and it asks again.
//!
//! Without a grant it does not pass its line: the agent's shield holds it
//! there. Replies come through the run's fault model ([`Channel`]), on the
//! link from the manager, stamped with the manager's tick: in lockstep one
//! stamped `k` is due at `k + 1 + delay`.
//!
//! Out of a junction it held a grant for, it says Done there
//! ([`DONE_REPEATS`] times, [`DONE_EVERY_TICKS`] apart), and its manager
//! frees the booking. It says the same of a booking it gives up: a missed
//! grant, or a request that timed out (its reply, lost, may have been a
//! grant) — AIM's cancel. Without it, a missed grant's booking stood,
//! overdue, in the others' way until the vehicle asked again.
//!
//! Its record: a `reservation` event (junction, `request_k`) for each grant,
//! rejection, missed grant and timeout, and a `released` one when it is out
//! of a junction it held a grant for: the vehicle's side of the run's
//! agreement with the managers' grants.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use etiquette_common::channel::Channel;
use etiquette_common::keys::{Family, Keys};
use etiquette_common::planner::{free_entry, Approach};
use etiquette_common::reservation::{
    junctions, manager_name, passages, Passage, BACKOFF_TICKS, DONE_EVERY_TICKS, DONE_REPEATS,
    LATE_S, REPLY_TIMEOUT_TICKS, REQUEST_LEAD_S,
};
use etiquette_common::run::{Manifest, RunRoad};
use etiquette_common::wire::{self, Done, Message, Reply, Request};
use etiquette_common::{Params, VehicleId};
use serde_json::{json, Value};

/// The longest a vehicle waits for a reply (ticks), however often its
/// requests went unanswered.
const MAX_TIMEOUT_TICKS: u64 = 40;

/// How much longer (ticks) a vehicle waits for a reply after a timeout.
const TIMEOUT_STEP_TICKS: u64 = 5;

/// Where the vehicle stands with one passage.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Ask {
    /// Asks again from tick `next_k` on.
    Idle { next_k: u64 },
    /// Asked at `request_k`; asks again at `deadline_k` without a reply.
    Waiting { request_k: u64, deadline_k: u64 },
    /// Booked, by its request of `request_k`, to reach the line at
    /// `arrive_s`, at `speed_mps`.
    Granted {
        request_k: u64,
        arrive_s: f64,
        speed_mps: f64,
    },
}

/// What the vehicle did with its reservations, for its counts.
#[derive(Clone, Copy, Debug, Default)]
pub struct Tally {
    /// Requests sent.
    pub requests: u64,
    /// Grants received.
    pub grants: u64,
    /// Rejections received.
    pub rejections: u64,
    /// Grants it could not keep (too late at its line).
    pub missed: u64,
    /// Requests that had no reply in time.
    pub timeouts: u64,
}

/// This tick's word from the reservations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Standing {
    /// The passage now ahead or under way: its index among the route's.
    pub passage: Option<usize>,
    /// Its grant, if any: when (s) to reach the line, and at what speed.
    pub granted: Option<(f64, f64)>,
}

/// The vehicle's reservations.
#[derive(Debug)]
pub struct Reserver {
    me: VehicleId,
    keys: Keys,
    /// The route's passages, in order.
    pub passages: Vec<Passage>,
    channel: Channel<Reply>,
    asks: BTreeMap<usize, Ask>,
    /// Ticks it waits for a reply: [`REPLY_TIMEOUT_TICKS`], doubled at each
    /// timeout, and at least twice the last round trip measured.
    timeout_ticks: u64,
    /// The last round trip measured (ticks from a request to its reply).
    rtt_ticks: Option<u64>,
    /// What it did.
    pub tally: Tally,
    /// Replies heard, rejected ones included; rejected by cause.
    pub received: u64,
    /// Rejected replies by cause.
    pub rejected: BTreeMap<String, u64>,
    logged: BTreeSet<String>,
    /// The passages it left holding a grant (each logged once).
    released: BTreeSet<usize>,
    /// Done words still to say: the word, how many times more, and from
    /// which tick.
    dones: Vec<(Done, u32, u64)>,
    /// Records for the run's events, not yet written out.
    pub log: Vec<Value>,
}

impl Reserver {
    /// Vehicle `me`'s reservations on route `route` of the run `m`.
    pub fn new(me: VehicleId, m: &Manifest, road: &RunRoad, route: usize) -> Self {
        let all = passages(road, &junctions(road));
        Self {
            channel: Channel::new(me.clone(), m),
            me,
            keys: Keys::new(&m.prefix),
            passages: all.into_iter().nth(route).unwrap_or_default(),
            asks: BTreeMap::new(),
            timeout_ticks: REPLY_TIMEOUT_TICKS,
            rtt_ticks: None,
            tally: Tally::default(),
            received: 0,
            rejected: BTreeMap::new(),
            logged: BTreeSet::new(),
            released: BTreeSet::new(),
            dones: Vec::new(),
            log: Vec::new(),
        }
    }

    /// The junctions on the route (whose replies it subscribes to).
    pub fn junctions(&self) -> BTreeSet<usize> {
        self.passages.iter().map(|p| p.junction).collect()
    }

    /// A payload heard on `key` at wall time `now`.
    pub fn receive(&mut self, key: &str, payload: &[u8], now: Instant) {
        self.received += 1;
        let cause = match wire::decode(payload) {
            Ok(Message::Reply(r)) => match self.keys.family(key) {
                Some(Family::Reply(j, id))
                    if id == self.me.as_str()
                        && r.id == self.me
                        && j == r.junction as usize
                        && self.passages.iter().any(|p| p.junction == j) =>
                {
                    let from = VehicleId::new(manager_name(j));
                    let link = VehicleId::new(format!("{from}@reply"));
                    let k = r.k;
                    let mut fields = serde_json::Map::new();
                    fields.insert("message".into(), json!("reply"));
                    fields.insert("reply_k".into(), json!(k));
                    self.channel.admit(r, &from, &link, k, now, fields);
                    return;
                }
                _ => "forged_id",
            },
            Ok(_) => "wrong_kind",
            Err(e) => e.cause(),
        };
        *self.rejected.entry(cause.to_owned()).or_default() += 1;
        if self.logged.insert(cause.to_owned()) {
            tracing::warn!(id = %self.me, cause, "rejected a reservation reply");
        }
    }

    /// The fault records to write out at tick `k`, and the reservation
    /// events.
    pub fn take_log(&mut self, k: u64) -> Vec<Value> {
        let mut out = self.channel.take_records(k);
        out.append(&mut self.log);
        out
    }

    /// Logs, once each, the grants of the passages before `current` (all
    /// of them when it is past every one), at tick `k`: the vehicle is out
    /// of those, holds nothing there any more, and will say Done.
    fn release_before(&mut self, k: u64, current: Option<usize>) {
        let granted: Vec<(usize, u64)> = self
            .asks
            .iter()
            .filter_map(|(&i, ask)| match *ask {
                Ask::Granted { request_k, .. } => Some((i, request_k)),
                _ => None,
            })
            .collect();
        for (i, request_k) in granted {
            if current.is_some_and(|c| i >= c) || !self.released.insert(i) {
                continue;
            }
            let Some(junction) = self.passages.get(i).map(|ps| ps.junction) else {
                continue;
            };
            self.log.push(json!({
                "event": "reservation", "id": self.me, "junction": junction,
                "action": "released", "request_k": request_k,
            }));
            self.say_done(k, junction, request_k);
        }
    }

    /// Queues the Done for its request of `request_k` at `junction`, said
    /// from tick `k` on: out of the junction, or giving up a booking it
    /// will not use (a missed grant, or a request whose reply never came
    /// and may have been a grant; AIM's cancel). A Done for a request that
    /// was never booked, or was since replaced, frees nothing.
    fn say_done(&mut self, k: u64, junction: usize, request_k: u64) {
        let done = Done {
            id: self.me.clone(),
            k,
            junction: junction as u32,
            request_k,
        };
        self.dones.push((done, DONE_REPEATS, k));
    }

    /// The Done words due at tick `k`, stamped `k`.
    fn due_dones(&mut self, k: u64) -> Vec<Message> {
        let mut out = Vec::new();
        for (done, left, next_k) in &mut self.dones {
            if *next_k <= k && *left > 0 {
                out.push(Message::Done(Done { k, ..done.clone() }));
                *left -= 1;
                *next_k = k + DONE_EVERY_TICKS;
            }
        }
        self.dones.retain(|(_, left, _)| *left > 0);
        out
    }

    /// Takes the replies due by tick `k`.
    pub fn deliver(&mut self, k: u64, now: Instant) {
        let mut due = self.channel.due(k, now);
        due.sort_by(|a, b| a.k.cmp(&b.k).then(a.request_k.cmp(&b.request_k)));
        for r in due {
            let Some(i) = self
                .passages
                .iter()
                .position(|p| p.junction == r.junction as usize)
            else {
                continue;
            };
            // only the answer to its latest request counts
            let Some(Ask::Waiting { request_k, .. }) = self.asks.get(&i).copied() else {
                continue;
            };
            if r.request_k != request_k {
                continue;
            }
            let rtt = k.saturating_sub(request_k);
            self.rtt_ticks = Some(rtt);
            self.timeout_ticks = REPLY_TIMEOUT_TICKS.max(2 * rtt);
            let next = if r.granted {
                self.tally.grants += 1;
                Ask::Granted {
                    request_k: r.request_k,
                    arrive_s: r.arrive_s,
                    speed_mps: r.speed_mps,
                }
            } else {
                self.tally.rejections += 1;
                Ask::Idle {
                    next_k: k + BACKOFF_TICKS,
                }
            };
            self.log.push(json!({
                "event": "reservation", "id": self.me, "junction": r.junction,
                "action": if r.granted { "granted" } else { "rejected" },
                "request_k": r.request_k, "arrive_s": r.arrive_s,
            }));
            self.asks.insert(i, next);
        }
    }

    /// This tick's standing, at tick `k` from the vehicle's state `(s, v)`
    /// at time `t0`, and what to send its managers: a request, if any, and
    /// the Done words due. `horizon_m`: how far
    /// before its line it starts to ask; `lead_gap_m`: the gap to the
    /// vehicle ahead on its path, if its range sensor sees one.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        k: u64,
        t0: f64,
        s: f64,
        v: f64,
        p: &Params,
        horizon_m: f64,
        lead_gap_m: Option<f64>,
    ) -> (Standing, Vec<Message>) {
        let current = self.passages.iter().position(|ps| s - p.length_m < ps.exit);
        self.release_before(k, current);
        let Some(i) = current else {
            return (Standing::default(), self.due_dones(k));
        };
        let mut request = None;
        let ps = &self.passages[i];
        let (line, junction) = (ps.line, ps.junction);
        let mut ask = self
            .asks
            .get(&i)
            .copied()
            .unwrap_or(Ask::Idle { next_k: 0 });
        let before = s < line;
        let free = || {
            let ap = Approach {
                entry_m: line - s,
                speed_mps: v.clamp(0.0, p.v_max_mps),
            };
            let f = free_entry(&ap, p);
            (t0 + f.t_in, v.max(f.v_lo).min(p.v_max_mps))
        };
        if let (
            Ask::Granted {
                request_k,
                arrive_s,
                ..
            },
            true,
        ) = (ask, before)
        {
            if free().0 > arrive_s + LATE_S {
                self.tally.missed += 1;
                self.log.push(json!({
                    "event": "reservation", "id": self.me, "junction": junction,
                    "action": "missed", "request_k": request_k, "arrive_s": arrive_s,
                }));
                self.say_done(k, junction, request_k);
                ask = Ask::Idle { next_k: k };
            }
        }
        if let Ask::Waiting {
            request_k,
            deadline_k,
        } = ask
        {
            if k >= deadline_k {
                // the reply may be on its way still: wait a little longer
                // next time (doubling instead left a vehicle 16 s between
                // attempts when half the messages were lost, and its
                // manager's bookings, never confirmed, in the others' way)
                self.tally.timeouts += 1;
                self.log.push(json!({
                    "event": "reservation", "id": self.me, "junction": junction,
                    "action": "timeout", "request_k": request_k,
                }));
                self.say_done(k, junction, request_k);
                self.timeout_ticks =
                    (self.timeout_ticks + TIMEOUT_STEP_TICKS).min(MAX_TIMEOUT_TICKS);
                ask = Ask::Idle { next_k: k };
            }
        }
        if let Ask::Idle { next_k } = ask {
            // someone ahead has not reached the line yet: it asks first
            let first = lead_gap_m.is_none_or(|g| g + p.length_m >= line - s);
            if before && first && k >= next_k && line - s <= horizon_m {
                let (free_s, free_v) = free();
                // at least the lead, and twice the round trip last measured
                let rtt_s = self.rtt_ticks.map_or(0.0, |t| t as f64 * p.tick_s);
                let arrive_s = free_s + REQUEST_LEAD_S.max(2.0 * rtt_s);
                let ap = Approach {
                    entry_m: line - s,
                    speed_mps: v.clamp(0.0, p.v_max_mps),
                };
                let speed_mps = etiquette_common::planner::plan(&ap, arrive_s - t0, None, p)
                    .map_or(free_v, |pl| pl.v_in);
                request = Some(Message::Request(Request {
                    id: self.me.clone(),
                    k,
                    junction: junction as u32,
                    arrive_s,
                    speed_mps,
                }));
                self.tally.requests += 1;
                ask = Ask::Waiting {
                    request_k: k,
                    deadline_k: k + self.timeout_ticks,
                };
            }
        }
        self.asks.insert(i, ask);
        // the Done words last, so that a booking given up this tick is
        // cancelled this tick
        let mut out = self.due_dones(k);
        out.extend(request);
        let granted = match ask {
            Ask::Granted {
                arrive_s,
                speed_mps,
                ..
            } => Some((arrive_s, speed_mps)),
            _ => None,
        };
        (
            Standing {
                passage: Some(i),
                granted,
            },
            out,
        )
    }
}

/// The plan under a grant: for the chain's head zone `h`, from the
/// vehicle's own published state `own` at `t0`, reaching the passage's line
/// no earlier than granted (its entry to `h` no earlier than that plus the
/// way from the line at full speed). As the agent's head plan: the plan,
/// its required entry (s, relative to `t0`), whether it is delayed, and
/// `false` (no later zone holds it back).
pub fn granted_plan(
    standing: &Standing,
    passages: &[Passage],
    h: &etiquette_common::run::RouteZone,
    own: &wire::Beacon,
    t0: f64,
    road: &RunRoad,
    p: &Params,
) -> Option<(etiquette_common::planner::Plan, f64, bool, bool)> {
    let (arrive_s, _) = standing.granted?;
    let ps = passages.get(standing.passage?)?;
    if !ps.zones.iter().any(|z| z.zone == h.zone) {
        return None;
    }
    let (zone_p, ap) = crate::chain::head_approach(h, own, road, p);
    let need = if own.s < ps.line {
        arrive_s - t0 + (h.member.entry - ps.line).max(0.0) / p.v_max_mps
    } else {
        0.0
    };
    let plan = etiquette_common::planner::plan(&ap, need, None, &zone_p)?;
    let delayed = plan.t_in > free_entry(&ap, &zone_p).t_in + 0.05;
    Some((plan, need, delayed, false))
}

impl Reserver {
    /// The zones of `chain` this vehicle may not enter for want of a grant.
    pub fn withheld(
        &self,
        standing: &Standing,
        chain: &[etiquette_common::run::RouteZone],
    ) -> BTreeMap<usize, Vec<VehicleId>> {
        chain
            .iter()
            .filter(|z| {
                let i = self
                    .passages
                    .iter()
                    .position(|ps| ps.zones.iter().any(|x| x.zone == z.zone));
                standing.granted.is_none() || i != standing.passage
            })
            .map(|z| (z.zone, Vec::new()))
            .collect()
    }

    /// Whether the vehicle at `s` is past the line of a passage it was
    /// granted, and not yet out of it: it keeps its promise there.
    pub fn keeping_promise(&self, standing: &Standing, s: f64) -> bool {
        standing.granted.is_some()
            && standing
                .passage
                .and_then(|i| self.passages.get(i))
                .is_some_and(|ps| s >= ps.line)
    }
}
