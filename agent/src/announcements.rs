//! What an agent hears of the others' decisions under `--policy announce`:
//! their announced orders, checked, passed through the run's fault model
//! and delivered when their time comes, exactly as beacons are
//! ([`crate::sense`]).
//!
//! An announcement is a message of its own, not a field of the beacon: its
//! fate is drawn on a link of its own (`<sender>@announce` to the
//! receiver), so a beacon can arrive while the decision sent with it is
//! lost, and the other way round. In lockstep one stamped `k` is due at
//! tick `k + 1 + delay`: the agent publishes it before its beacon, so it
//! reaches every subscriber before the odometry of `k + 1`.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use etiquette_common::announce::agrees;
use etiquette_common::consensus::{Decision, Observed, MAX_COUPLED};
use etiquette_common::keys::{Family, Keys};
use etiquette_common::run::{ClockMode, Manifest, RouteZone, RunRoad};
use etiquette_common::wire::{self, Announce, Message};
use etiquette_common::VehicleId;
use serde_json::{json, Value};

use etiquette_common::channel::Channel;

/// An announcement stamped more than this many ticks after the agent's
/// own tick is rejected (as a beacon is).
const FUTURE_TICKS: u64 = 3;

/// An announcement not renewed for this many ticks no longer counts: its
/// sender has stopped deciding that zone (it left, or its agent is gone).
pub const FORGET_TICKS: u64 = 100;

/// The announcements an agent has heard.
#[derive(Debug)]
pub struct Announcements {
    me: VehicleId,
    mode: ClockMode,
    keys: Keys,
    demand: BTreeSet<VehicleId>,
    /// Every vehicle's length (m): its rear is `s − length_m`.
    length_m: f64,
    channel: Channel<Announce>,
    /// The latest delivered per (point, sender).
    latest: BTreeMap<(u32, VehicleId), Announce>,
    now_k: Option<u64>,
    /// Rejected payloads by cause.
    pub rejected: BTreeMap<String, u64>,
    /// Payloads heard, rejected ones included.
    pub received: u64,
    logged: BTreeSet<(String, String)>,
}

impl Announcements {
    /// The store of vehicle `me` of the run `m`.
    pub fn new(me: VehicleId, m: &Manifest) -> Self {
        Self {
            channel: Channel::new(me.clone(), m),
            me,
            mode: m.mode,
            keys: Keys::new(&m.prefix),
            demand: m.demand.iter().map(|a| a.id.clone()).collect(),
            length_m: m.scenario.params.length_m,
            latest: BTreeMap::new(),
            now_k: None,
            rejected: BTreeMap::new(),
            received: 0,
            logged: BTreeSet::new(),
        }
    }

    /// The fault records not yet written out.
    pub fn take_faults(&mut self, k: u64) -> Vec<Value> {
        self.channel.take_records(k)
    }

    fn reject(&mut self, cause: &str, sender: &str) {
        *self.rejected.entry(cause.to_owned()).or_default() += 1;
        if self.logged.insert((cause.to_owned(), sender.to_owned())) {
            tracing::warn!(id = %self.me, cause, sender, "rejected an announcement");
        }
    }

    /// A payload heard on `key` at wall time `now`.
    pub fn receive(&mut self, key: &str, payload: &[u8], now: Instant) {
        self.received += 1;
        let sender = Keys::last_chunk(key).to_owned();
        let a = match wire::decode(payload) {
            Ok(Message::Announce(a)) => a,
            Ok(_) => return self.reject("wrong_kind", &sender),
            Err(e) => return self.reject(e.cause(), &sender),
        };
        if let Err(cause) = self.check(key, &a) {
            return self.reject(cause, &sender);
        }
        let (id, k) = (a.id.clone(), a.k);
        let link = VehicleId::new(format!("{id}@announce"));
        let mut fields = serde_json::Map::new();
        fields.insert("message".into(), json!("announce"));
        fields.insert("announce_k".into(), json!(k));
        self.channel.admit(a, &id, &link, k, now, fields);
    }

    /// The identity checks; the cause of the first failure.
    fn check(&self, key: &str, a: &Announce) -> Result<(), &'static str> {
        match self.keys.family(key) {
            Some(Family::Announce(point, id))
                if id == a.id.as_str() && point == a.point as usize => {}
            _ => return Err("forged_id"),
        }
        if !self.demand.contains(&a.id) || a.order.iter().any(|x| !self.demand.contains(x)) {
            return Err("unknown_vehicle");
        }
        if a.order.len() > MAX_COUPLED || !a.order.contains(&a.id) {
            return Err("impossible_order");
        }
        if let (Some(now), ClockMode::Lockstep) = (self.now_k, self.mode) {
            if a.k > now + FUTURE_TICKS {
                return Err("future_tick");
            }
        }
        Ok(())
    }

    /// Delivers everything due by tick `k` (lockstep) or by `now`.
    pub fn deliver(&mut self, k: u64, now: Instant) {
        self.now_k = Some(self.now_k.map_or(k, |n| n.max(k)));
        for a in self.channel.due(k, now) {
            let slot = (a.point, a.id.clone());
            if self.latest.get(&slot).is_none_or(|old| old.k < a.k) {
                self.latest.insert(slot, a);
            }
        }
    }

    /// `sender`'s latest announced order at `point`, as delivered by tick
    /// `k`, unless it is older than [`FORGET_TICKS`].
    pub fn order(&self, point: usize, sender: &VehicleId, k: u64) -> Option<&[VehicleId]> {
        let a = self
            .latest
            .get(&(u32::try_from(point).ok()?, sender.clone()))?;
        (a.k + FORGET_TICKS >= k).then_some(a.order.as_slice())
    }
}

impl Announcements {
    /// The zones of `chain` before which this agent may not give up its
    /// last chance to stop at tick `k`, with the coupled vehicles of
    /// another class whose announcements do not place them and `me` as
    /// its own decision there does ([`agrees`]).
    pub fn unagreed(
        &self,
        me: &VehicleId,
        k: u64,
        chain: &[RouteZone],
        decisions: &[(RouteZone, Decision)],
        snapshot: &[Observed],
        road: &RunRoad,
    ) -> BTreeMap<usize, Vec<VehicleId>> {
        let mut out = BTreeMap::new();
        for z in chain {
            let point = &road.points[z.zone];
            // no order of its own there (it is no candidate yet, or no
            // order is feasible, where the agent stops anyway): nothing to
            // agree on. Holding for it held a clean `grid-small` run still
            // for 78 s: a far zone of a chain, beyond the horizon, never
            // gets an order until the vehicle moves up.
            let Some((_, d)) = decisions.iter().find(|(dz, _)| dz.zone == z.zone) else {
                continue;
            };
            let other_class = |j: &VehicleId| {
                snapshot
                    .iter()
                    .find(|o| &o.id == j)
                    .and_then(|o| point.member(o.route))
                    .is_some_and(|m| m.class != z.member.class)
            };
            // Whether `j` decides this zone now, as its beacon shows: the
            // zone is its next one not yet left, or chained to that. One
            // that does not has not said anything here yet and can still
            // stop comfortably before the zone: its silence objects to
            // nothing (when it comes to decide, it must agree with what
            // this agent has announced). Counting such silence as "it
            // goes first" held a clean `grid-small` run still for good: a
            // vehicle two zones away never announces the farther one.
            let deciding = |j: &VehicleId| {
                snapshot.iter().find(|o| &o.id == j).is_some_and(|o| {
                    let zones = road.zones_on(o.route);
                    let Some(i) = zones
                        .iter()
                        .position(|zz| o.s - self.length_m < zz.member.exit)
                    else {
                        return false;
                    };
                    zones[i..]
                        .iter()
                        .enumerate()
                        .take_while(|(n, zz)| *n == 0 || zz.chained)
                        .any(|(_, zz)| zz.zone == z.zone)
                })
            };
            let who: Vec<VehicleId> = d
                .order
                .iter()
                .filter(|j| *j != me && other_class(j))
                .filter(|j| {
                    let said = self.order(z.zone, j, k);
                    (said.is_some() || deciding(j)) && !agrees(&d.order, said, me, j)
                })
                .cloned()
                .collect();
            if !who.is_empty() {
                out.insert(z.zone, who);
            }
        }
        out
    }
}
