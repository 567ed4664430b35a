//! What an agent senses: the beacons it hears, checked, passed through the
//! run's fault model, and delivered when their time comes.
//!
//! Every beacon takes one path, whichever subscriber heard it:
//!
//! 1. **Checks** ([`Sensor::receive`]): it must decode; be a beacon; sit on
//!    its own vehicle's key; name a vehicle of the run's demand on that
//!    vehicle's route; be physically possible (speed within bounds, position
//!    on the route at its distance, no jump beyond what the bounds allow
//!    since the sender's previous beacon); and not repeat or precede one
//!    already accepted. A rejected payload is counted by cause and logged
//!    once per cause and sender; nothing else happens.
//! 2. **Faults** ([`etiquette_common::faults::Faults::fate`]): dropped,
//!    delayed, held back or duplicated, as the seed decides per link and
//!    tick. Every injected fault is recorded for the run's events.
//! 3. **Delivery** ([`Sensor::deliver`]): in lockstep a beacon stamped `k`
//!    is due at tick `k + 1 + delay`; in realtime, `delay` ms after it was
//!    heard. Only delivered beacons exist for the decision.
//!
//! Before the checks, a beacon must come from a watched cell and be stamped
//! inside that cell's **window**: the stamps its subscriber is sure to hear,
//! whatever the scheduling. That is what makes a lockstep run replay exactly
//! when the machine is loaded (a 240-process grid once parted at tick 674).
//! The guarantee comes from the order of one link: a subscriber declared at
//! tick `k` before the agent's command of `k` reaches the router before
//! that command does, so before the world can start tick `k + 1`, and so
//! before anyone can send a beacon stamped `k + 1` ([`Sensor::watch`]). A
//! beacon stamped `k` may have passed the router either side of it, so it
//! is never taken. A cell the agent stops watching at tick `k` keeps its
//! subscriber one tick more, takes the stamps up to `k` (all of them have
//! arrived by the odometry of `k + 1`) and nothing later
//! ([`Sensor::unwatch_after`]). Before its vehicle enters, an agent keeps
//! what it hears aside, and at its first odometry takes only the stamps
//! from its **entry floor** on, the tick from which the world held the
//! clock until the agent was up ([`Sensor::enter`]). So nothing that could
//! have been missed is ever used: not by the decision, nor by the fault
//! model's burst state, nor by the continuity checks. (The order argument
//! holds for one router. Across a mesh of routers a declaration travels
//! apart from the data, and exact replay there is observed, not proven.)

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use etiquette_common::keys::{cell_of, Family, Keys};
use etiquette_common::road::Route;
use etiquette_common::run::{agent_ready_lead_s, ClockMode, Manifest};
use etiquette_common::turns::STILL_M;
use etiquette_common::wire::{self, Beacon, Message};
use etiquette_common::{Params, VehicleId};

use etiquette_common::channel::Channel;
use serde_json::{json, Value};

/// How many delivered beacons are kept per vehicle.
const KEEP: usize = 16;

/// A beacon stamped more than this many ticks after the agent's own tick is
/// rejected (the world's clock cannot be that far ahead of it).
const FUTURE_TICKS: u64 = 3;

/// A beacon stamped more than this many ticks before the agent's own tick
/// is rejected: even the largest injected delay is shorter.
const STALE_TICKS: u64 = 2100;

/// A vehicle not heard for this many ticks (10 s) is forgotten: it has
/// left, most likely while this agent heard nothing (a partition). A
/// vehicle still present beacons every tick (a disabled one through the
/// world), and no vehicle stays inside a zone that long, so forgetting it
/// is safe unless every one of its beacons to this agent is lost for 10 s
/// while this agent's reach it — a one-sided outage the fault model makes
/// only with vanishing probability (burst loss ends in ticks).
pub const FORGET_TICKS: u64 = 100;

/// Consecutive agreeing beacons that take a sender's stream over from an
/// anchor they do not follow.
const RIVAL_CONFIRM: u32 = 3;

/// Slack (m, m/s) on the physical checks: rounding, not driving.
const SLACK: f64 = 0.05;

/// A cell of the beacon grid, by its indices.
pub type Cell = (i64, i64);

/// The stamps a watched cell's beacons are taken from: `from` on (`None`:
/// from the entry floor, for the cells watched before the vehicle
/// entered) and up to `until`, if the cell is being dropped.
#[derive(Clone, Copy, Debug)]
struct Window {
    from: Option<u64>,
    until: Option<u64>,
}

/// Where a beacon's stamp falls against its cell's window.
enum InWindow {
    Yes,
    No,
    CellNotWatched,
}

/// One vehicle as the agent last knew it at a decision time.
#[derive(Clone, Debug)]
pub struct Known {
    /// Its freshest delivered beacon stamped before the decision tick.
    pub beacon: Beacon,
    /// Ticks from that stamp to the snapshot tick (`k − 1`): 0 when fresh.
    pub age: u64,
    /// The earliest stamp of a delivered beacon of it at most
    /// [`STILL_M`] behind this one: it has stood still since (speed is
    /// never negative), as far as this agent heard.
    pub still_since: u64,
}

/// The agent's senses. Shared between the subscribers' callbacks and the
/// decision loop.
#[derive(Debug)]
pub struct Sensor {
    me: VehicleId,
    mode: ClockMode,
    params: Params,
    keys: Keys,
    /// Every vehicle of the demand, with its route.
    demand: BTreeMap<VehicleId, usize>,
    routes: Vec<Route>,
    /// Last accepted (tick, s, v) per sender, before faults: the anchor.
    accepted: BTreeMap<VehicleId, (u64, f64, f64)>,
    /// Per sender, beacons that do not follow the anchor (or precede one)
    /// but follow each other: the last one and how many.
    rivals: BTreeMap<VehicleId, ((u64, f64, f64), u32)>,
    channel: Channel<Beacon>,
    heard: BTreeMap<VehicleId, BTreeMap<u64, Beacon>>,
    /// Per sender, the `(stamp, s)` of its delivered beacons within
    /// [`STILL_M`] of the furthest one: how long it has stood still.
    still: BTreeMap<VehicleId, BTreeMap<u64, f64>>,
    /// Latest tick at which any beacon (one's own echo included) was
    /// delivered.
    last_delivery: Option<u64>,
    /// Rejected payloads by cause.
    pub rejected: BTreeMap<String, u64>,
    /// Payloads heard on the beacon keys, rejected ones included.
    pub received: u64,
    logged: BTreeSet<(String, String)>,
    /// The world's current tick, once the clock (or the odometry) told.
    now_k: Option<u64>,
    /// The cells watched, and which of their stamps are taken.
    windows: BTreeMap<Cell, Window>,
    /// Once the vehicle entered: the earliest stamp taken from the cells
    /// watched before it did ([`Sensor::enter`]).
    entry_floor: Option<u64>,
    /// Before the vehicle entered: the beacons heard, by stamp and sender,
    /// with their keys; kept aside until the entry floor is known.
    early: BTreeMap<(u64, String), Vec<(String, Beacon)>>,
    /// The world's ready lead in ticks ([`agent_ready_lead_s`]).
    lead_ticks: u64,
    /// Beacons heard outside a watched cell's window (not faults and not
    /// rejections: in flight when a subscription changed).
    pub unwatched: u64,
    /// Beacons heard from a cell not watched: its block's subscriber hears
    /// every cell of the block (and one let go may have some in flight).
    pub outside: u64,
}

impl Sensor {
    /// A sensor for vehicle `me` of the run `m`, whose routes are `routes`.
    pub fn new(me: VehicleId, m: &Manifest, routes: Vec<Route>) -> Self {
        Self {
            channel: Channel::new(me.clone(), m),
            me,
            mode: m.mode,
            params: m.scenario.params,
            keys: Keys::new(&m.prefix),
            demand: m
                .demand
                .iter()
                .map(|a| (a.id.clone(), a.route_index))
                .collect(),
            routes,
            accepted: BTreeMap::new(),
            rivals: BTreeMap::new(),
            heard: BTreeMap::new(),
            still: BTreeMap::new(),
            last_delivery: None,
            rejected: BTreeMap::new(),
            received: 0,
            logged: BTreeSet::new(),
            now_k: None,
            windows: BTreeMap::new(),
            entry_floor: None,
            early: BTreeMap::new(),
            lead_ticks: (agent_ready_lead_s(m) / m.scenario.params.tick_s + 1e-6).floor() as u64,
            unwatched: 0,
            outside: 0,
        }
    }

    /// Takes the beacons heard in `cell` stamped after tick `k`: its
    /// subscriber is declared at `k`, before the agent's command of `k`.
    /// With `k` `None` (declared before the vehicle entered, before the
    /// agent's liveliness token) from the entry floor on. A cell being
    /// dropped that is watched again keeps what it took, skips `k` and
    /// takes the stamps after it.
    pub fn watch(&mut self, cell: Cell, k: Option<u64>) {
        self.windows.insert(
            cell,
            Window {
                from: k.map(|k| k + 1),
                until: None,
            },
        );
    }

    /// Takes no beacon heard in `cell` stamped after tick `k`: the agent
    /// stops watching it at `k`, and drops its subscriber a tick later.
    pub fn unwatch_after(&mut self, cell: Cell, k: u64) {
        if let Some(w) = self.windows.get_mut(&cell) {
            w.until = Some(k);
        }
    }

    /// Takes nothing more from `cell`: its subscriber is gone.
    pub fn unwatch(&mut self, cell: Cell) {
        self.windows.remove(&cell);
    }

    /// The vehicle entered the network at tick `k`, its first odometry.
    /// The world held the clock until this agent was up no later than the
    /// ready lead before `k` (a tick's rounding allowed, see
    /// `agent_ready_lead_s`); from then on its first subscribers heard
    /// every beacon, before then perhaps some. So of what it heard before,
    /// it takes only the stamps from `k + 2 −` the lead on (the entry
    /// floor), in the order of stamp and sender. Later calls do nothing.
    pub fn enter(&mut self, k: u64, now: Instant) {
        if self.entry_floor.is_some() {
            return;
        }
        self.entry_floor = Some((k + 2).saturating_sub(self.lead_ticks));
        self.now_k = Some(self.now_k.map_or(k, |n| n.max(k)));
        for ((_, sender), heard) in std::mem::take(&mut self.early) {
            for (key, b) in heard {
                self.take(&key, &sender, b, now);
            }
        }
    }

    /// Where a beacon stamped `k`, heard on a key of `family`, falls: in
    /// its cell's window, outside it, or in a cell not watched. (A key that
    /// is not a cell's is left to the checks.)
    fn window_of(&self, family: Option<&Family>, k: u64) -> InWindow {
        let Some(&Family::Cell(cx, cy, _)) = family else {
            return InWindow::Yes;
        };
        let floor = self.entry_floor.unwrap_or(u64::MAX);
        match self.windows.get(&(cx, cy)) {
            None => InWindow::CellNotWatched,
            Some(w) if w.from.unwrap_or(floor) <= k && w.until.is_none_or(|until| k <= until) => {
                InWindow::Yes
            }
            Some(_) => InWindow::No,
        }
    }

    /// The fault records to write out at tick `k`
    /// ([`Channel::take_records`]).
    pub fn take_faults(&mut self, k: u64) -> Vec<Value> {
        self.channel.take_records(k)
    }

    fn reject(&mut self, cause: &str, sender: &str) {
        *self.rejected.entry(cause.to_owned()).or_default() += 1;
        if self.logged.insert((cause.to_owned(), sender.to_owned())) {
            tracing::warn!(id = %self.me, cause, sender, "rejected a beacon");
        }
    }

    /// A payload heard on `key` at wall time `now`.
    pub fn receive(&mut self, key: &str, payload: &[u8], now: Instant) {
        self.received += 1;
        let sender = Keys::last_chunk(key).to_owned();
        let b = match wire::decode(payload) {
            Ok(Message::Beacon(b)) => b,
            Ok(_) => return self.reject("wrong_kind", &sender),
            Err(e) => return self.reject(e.cause(), &sender),
        };
        if self.entry_floor.is_none() {
            // the vehicle has not entered: kept aside, but never what is
            // older than any entry floor can be (the world's tick is at
            // most the entry's)
            let keep_from = self
                .now_k
                .map_or(0, |n| (n + 2).saturating_sub(self.lead_ticks));
            if b.k >= keep_from {
                self.early
                    .entry((b.k, sender))
                    .or_default()
                    .push((key.to_owned(), b));
            }
            if self
                .early
                .first_key_value()
                .is_some_and(|((k, _), _)| *k < keep_from)
            {
                self.early = self.early.split_off(&(keep_from, String::new()));
            }
            return;
        }
        self.take(key, &sender, b, now);
    }

    /// A decoded beacon heard on `key` from `sender`, once the vehicle
    /// entered: the window, the checks, the continuity, the faults.
    fn take(&mut self, key: &str, sender: &str, b: Beacon, now: Instant) {
        let family = self.keys.family(key);
        match self.window_of(family.as_ref(), b.k) {
            InWindow::Yes => {}
            InWindow::No => {
                self.unwatched += 1;
                return;
            }
            InWindow::CellNotWatched => {
                self.outside += 1;
                return;
            }
        }
        if let Err(cause) = self.check(family.is_some(), sender, &b) {
            return self.reject(cause, sender);
        }
        // Continuity. A sender's stream is anchored by two consecutive
        // beacons that agree; each later one must follow the anchor as a
        // car can. A lone forged beacon therefore never anchors a stream,
        // and a stream anchored on one is taken over by the sender's real
        // beacons once RIVAL_CONFIRM of them agree with each other.
        let here = (b.k, b.s, b.v);
        match self.accepted.get(&b.id).copied() {
            Some(anchor) => match self.follows(anchor, &b) {
                Ok(()) => {
                    self.rivals.remove(&b.id);
                }
                Err(cause) => {
                    let n = match self.rivals.get(&b.id) {
                        Some(&(track, n)) if self.follows(track, &b).is_ok() => n + 1,
                        _ => 1,
                    };
                    if n < RIVAL_CONFIRM {
                        self.rivals.insert(b.id.clone(), (here, n));
                        return self.reject(cause, sender);
                    }
                    tracing::warn!(id = %self.me, sender, "re-anchored a beacon stream");
                    self.rivals.remove(&b.id);
                }
            },
            None => match self.rivals.get(&b.id) {
                Some(&(track, _)) if self.follows(track, &b).is_ok() => {
                    self.rivals.remove(&b.id);
                }
                _ => {
                    // a sender's first beacon: held back until the next agrees
                    self.rivals.insert(b.id.clone(), (here, 1));
                    return;
                }
            },
        }
        self.accepted.insert(b.id.clone(), here);
        self.admit(b, now);
    }

    /// Whether `b` can follow the sender's beacon `prev = (k, s, v)`:
    /// stamped later, by no more than the bounds allow.
    fn follows(&self, prev: (u64, f64, f64), b: &Beacon) -> Result<(), &'static str> {
        let p = &self.params;
        let (k0, s0, v0) = prev;
        if b.k == k0 {
            return Err("duplicate");
        }
        if b.k < k0 {
            return Err("out_of_order");
        }
        let dt = (b.k - k0) as f64 * p.tick_s;
        let dv = b.v - v0;
        let ds = b.s - s0;
        if ds < -SLACK
            || ds > p.v_max_mps * dt + SLACK
            || dv > p.a_max_mps2 * dt + SLACK
            || dv < -p.b_max_mps2 * dt - SLACK
        {
            return Err("impossible_jump");
        }
        Ok(())
    }

    /// The physical and identity checks; the cause of the first failure.
    /// (`run_key`: whether it was heard on a key of this run.)
    fn check(&self, run_key: bool, sender: &str, b: &Beacon) -> Result<(), &'static str> {
        let p = &self.params;
        if !run_key || sender != b.id.as_str() {
            return Err("forged_id");
        }
        let route = *self.demand.get(&b.id).ok_or("unknown_vehicle")?;
        if b.route as usize != route {
            return Err("wrong_route");
        }
        let path = &self.routes.get(route).ok_or("wrong_route")?.path;
        let on_route = path.pose_at(b.s).position;
        let off = (on_route.x - b.x).hypot(on_route.y - b.y);
        if b.v < -SLACK
            || b.v > p.v_max_mps + SLACK
            || b.s < -SLACK
            || b.s > path.length() + 1000.0
            || off > 0.5
            || (b.length - p.length_m).abs() > SLACK
        {
            return Err("impossible_state");
        }
        // Stamped far from now: a replay, or a beacon from the future that
        // would shadow the sender's real ones.
        let ahead = match self.mode {
            ClockMode::Lockstep => FUTURE_TICKS,
            // a realtime agent may lag the clock by a few ticks
            ClockMode::Realtime => 10 * FUTURE_TICKS + 20,
        };
        // (Before the first tick is known there is nothing to compare with;
        // such beacons are held but anchor nothing, see `receive`.)
        if let Some(now) = self.now_k {
            if b.k > now + ahead {
                return Err("future_tick");
            }
            if b.k + STALE_TICKS < now {
                return Err("stale_tick");
            }
        }
        Ok(())
    }

    /// Passes an accepted beacon through the fault model.
    fn admit(&mut self, b: Beacon, now: Instant) {
        let (id, k) = (b.id.clone(), b.k);
        let mut fields = serde_json::Map::new();
        fields.insert("beacon_k".into(), json!(k));
        self.channel.admit(b, &id, &id, k, now, fields);
    }

    /// Delivers everything due by tick `k` (lockstep) or by `now`
    /// (realtime).
    pub fn deliver(&mut self, k: u64, now: Instant) {
        self.now_k = Some(self.now_k.map_or(k, |n| n.max(k)));
        for b in self.channel.due(k, now) {
            let mine = self.heard.entry(b.id.clone()).or_default();
            if mine.contains_key(&b.k) {
                let id = b.id.to_string();
                self.reject("duplicate", &id);
                continue;
            }
            let still = self.still.entry(b.id.clone()).or_default();
            still.insert(b.k, b.s);
            // s never decreases with the stamp: the latest is the furthest
            let furthest = still.last_key_value().map_or(b.s, |(_, &s)| s.max(b.s));
            while still
                .first_key_value()
                .is_some_and(|(_, &s)| furthest - s > STILL_M)
            {
                still.pop_first();
            }
            mine.insert(b.k, b);
            while mine.len() > KEEP {
                mine.pop_first();
            }
            self.last_delivery = Some(self.last_delivery.map_or(k, |l| l.max(k)));
        }
    }

    /// Forgets every other vehicle whose freshest beacon was heard in a cell
    /// outside `cells` (of side `cell_m`): the agent stopped listening
    /// there because nothing there matters to it any more (the zones it
    /// watched there are behind it, the place out of its disc). Kept, what
    /// it last heard there would age into a vehicle that might be anywhere.
    pub fn forget_outside(&mut self, cells: &BTreeSet<(i64, i64)>, cell_m: f64) {
        let gone: Vec<VehicleId> = self
            .heard
            .iter()
            .filter(|(id, _)| **id != self.me)
            .filter(|(_, by_k)| {
                by_k.values()
                    .next_back()
                    .is_some_and(|b| !cells.contains(&cell_of(b.x, b.y, cell_m)))
            })
            .map(|(id, _)| id.clone())
            .collect();
        for id in gone {
            self.heard.remove(&id);
            self.still.remove(&id);
        }
    }

    /// Whether nothing at all — not even one's own beacon — was delivered
    /// in the last `ticks` ticks before `k`.
    pub fn blind(&self, k: u64, ticks: u64) -> bool {
        self.last_delivery.is_none_or(|l| l + ticks < k)
    }

    /// Every other vehicle as known for a decision at tick `k`: its
    /// freshest delivered beacon stamped at or before `k − 1`, unless that
    /// is more than [`FORGET_TICKS`] old. A vehicle
    /// whose last beacon put it within one tick of leaving the network (its
    /// rear past the route's end), and that has not been heard since, has
    /// left: the world takes it off the road and it stops beaconing.
    pub fn known(&self, k: u64) -> Vec<Known> {
        let Some(snap) = k.checked_sub(1) else {
            return Vec::new();
        };
        self.heard
            .iter()
            .filter(|(id, _)| **id != self.me)
            .filter_map(|(_, by_k)| {
                let (&bk, b) = by_k.range(..=snap).next_back()?;
                if snap - bk > FORGET_TICKS {
                    return None;
                }
                let end = self.routes.get(b.route as usize)?.path.length();
                let leaving = b.s - self.params.length_m + b.v * self.params.tick_s >= end;
                if leaving && bk < snap {
                    return None;
                }
                // within STILL_M of this beacon and no later than it: since
                // s never decreases, it stood still from the earliest
                let still_since = self
                    .still
                    .get(&b.id)
                    .and_then(|st| {
                        st.range(..=bk)
                            .find(|(_, &s)| b.s - s <= STILL_M)
                            .map(|(&k1, _)| k1)
                    })
                    .unwrap_or(bk);
                Some(Known {
                    beacon: b.clone(),
                    age: snap - bk,
                    still_since,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
