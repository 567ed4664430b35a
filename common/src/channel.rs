//! One receiving end of the run's fault model: what an accepted message
//! goes through before the agent may use it — dropped, delayed, held back
//! or duplicated, as the seed decides per link and stamp
//! ([`crate::faults::Faults::fate`]) — and its delivery when
//! its time comes. An agent's beacons and announced decisions, a
//! reservation manager's requests and an agent's replies each take one.
//! Pure: the caller hears the messages and says what time it is.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::faults::{BurstState, Fate, Faults};
use crate::run::{ClockMode, Manifest};
use crate::VehicleId;
use serde_json::{json, Map, Value};

/// When a held message becomes visible.
#[derive(Clone, Copy, Debug)]
enum Due {
    Tick(u64),
    Wall(Instant),
}

/// Messages of one kind on their way to one receiver.
#[derive(Debug)]
pub struct Channel<T> {
    me: VehicleId,
    seed: u64,
    faults: Faults,
    mode: ClockMode,
    tick_s: f64,
    bursts: BTreeMap<VehicleId, BurstState>,
    held: Vec<(Due, T)>,
    /// Fault records not yet written out ([`Channel::take_records`]).
    fault_log: Vec<Value>,
}

impl<T: Clone> Channel<T> {
    /// The channel into `me` (a vehicle's agent, or a manager) of the run
    /// `m`.
    pub fn new(me: VehicleId, m: &Manifest) -> Self {
        Self {
            me,
            seed: m.seed,
            faults: m.scenario.faults.clone(),
            mode: m.mode,
            tick_s: m.scenario.params.tick_s,
            bursts: BTreeMap::new(),
            held: Vec::new(),
            fault_log: Vec::new(),
        }
    }

    /// Passes `item`, which `sender` stamped `k` and which was heard at
    /// `now`, through the fault model of the link from `link` (the sender,
    /// or a link of its own for another kind of message) to this agent.
    /// In lockstep it is due at tick `k + 1 + delay`, in realtime `delay`
    /// ms after `now`. Every injected fault is recorded with `fields`.
    pub fn admit(
        &mut self,
        item: T,
        sender: &VehicleId,
        link: &VehicleId,
        k: u64,
        now: Instant,
        fields: Map<String, Value>,
    ) {
        let mode = self.mode;
        let due = |extra: u32| match mode {
            ClockMode::Lockstep => Due::Tick(k + 1 + u64::from(extra)),
            ClockMode::Realtime => Due::Wall(now + Duration::from_millis(u64::from(extra))),
        };
        if !self.faults.any_channel_fault() {
            self.held.push((due(0), item));
            return;
        }
        let t = k as f64 * self.tick_s;
        let burst = self.bursts.entry(link.clone()).or_default();
        let fate = self.faults.fate(self.seed, &self.me, link, k, t, burst);
        let tick_s = self.tick_s;
        let mut record = |more: Value| {
            let mut e = json!({"event": "fault", "receiver": self.me, "sender": sender});
            if mode == ClockMode::Lockstep {
                // the tick the message was due undelayed: the same in
                // every replay, unlike the tick it happened to be heard at
                e["k"] = json!(k + 1);
                e["t"] = json!((k + 1) as f64 * tick_s);
            }
            if let (Some(e), Value::Object(more)) = (e.as_object_mut(), more) {
                e.extend(more);
                e.extend(fields.clone());
            }
            self.fault_log.push(e);
        };
        match fate {
            Fate::Dropped(cause) => record(json!({"fault": cause.name()})),
            Fate::Deliver {
                delay,
                reordered,
                duplicate_after,
            } => {
                if delay > 0 || reordered || duplicate_after.is_some() {
                    record(json!({
                        "fault": if reordered { "reorder" } else if delay > 0 { "delay" } else { "duplicate" },
                        "delay": delay, "duplicate": duplicate_after.is_some(),
                    }));
                }
                if let Some(after) = duplicate_after {
                    // in realtime a duplicate trails by the fixed delay, or 1 ms
                    let gap = match mode {
                        ClockMode::Lockstep => after,
                        ClockMode::Realtime => (self.faults.delay as u32).max(1),
                    };
                    self.held.push((due(delay + gap), item.clone()));
                }
                self.held.push((due(delay), item));
            }
        }
    }

    /// The fault records to write out at tick `k`, each with its `k` and
    /// `t`. In lockstep a record carries the tick its message was due
    /// undelayed (its stamp + 1) and is given out once that tick has come,
    /// when every message stamped before it has been heard (the window
    /// argument of the agent's sensor), in the order of their tick and
    /// text: a message stamped `k` may be heard either side of the start of
    /// tick `k + 1`, so records stamped with the tick they were heard at,
    /// in the order heard, and those heard after the receiver's last tick
    /// differed between replays. What is still held when the
    /// receiver stops concerns messages due after its last tick, which
    /// nothing used, and is not written. In realtime every record is given
    /// out, stamped `k`.
    pub fn take_records(&mut self, k: u64) -> Vec<Value> {
        let tick_s = self.tick_s;
        match self.mode {
            ClockMode::Lockstep => {
                let (mut out, later): (Vec<Value>, _) = std::mem::take(&mut self.fault_log)
                    .into_iter()
                    .partition(|e| e["k"].as_u64().is_none_or(|due| due <= k));
                self.fault_log = later;
                // in an order of their own, not of their arrival
                out.sort_by_cached_key(|e| (e["k"].as_u64(), e.to_string()));
                out
            }
            ClockMode::Realtime => {
                let mut out = std::mem::take(&mut self.fault_log);
                for e in &mut out {
                    e["k"] = json!(k);
                    e["t"] = json!(k as f64 * tick_s);
                }
                out
            }
        }
    }

    /// Takes everything due by tick `k` (lockstep) or by `now` (realtime).
    pub fn due(&mut self, k: u64, now: Instant) -> Vec<T> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < self.held.len() {
            let ready = match self.held[i].0 {
                Due::Tick(d) => d <= k,
                Due::Wall(w) => w <= now,
            };
            if ready {
                out.push(self.held.swap_remove(i).1);
            } else {
                i += 1;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::consensus::Policy;
    use crate::run::BusSecurity;
    use crate::scenario::Scenario;

    fn channel(mode: ClockMode) -> Channel<u64> {
        let mut scenario = Scenario::parse_toml(
            include_str!("../../scenarios/cross-smoke.toml"),
            "cross-smoke.toml",
        )
        .expect("the smoke scenario parses");
        scenario.faults.drop = 0.5;
        scenario.faults.delay = 3.0;
        let m = Manifest {
            demand: scenario.draw_demand(1),
            scenario,
            seed: 7,
            policy: Policy::LeastAction,
            mode,
            prefix: "channel-test".into(),
            version: "test".into(),
            bus: BusSecurity::Secured,
        };
        Channel::new(VehicleId::from("me"), &m)
    }

    #[test]
    fn lockstep_records_carry_the_tick_due_and_wait_for_it() {
        let mut c = channel(ClockMode::Lockstep);
        let sender = VehicleId::from("other");
        for stamp in 0..20 {
            c.admit(stamp, &sender, &sender, stamp, Instant::now(), Map::new());
        }
        // every message is dropped or delayed: one record each
        let now = Instant::now();
        let out = c.take_records(10);
        let ticks: Vec<u64> = out.iter().map(|e| e["k"].as_u64().unwrap()).collect();
        assert_eq!(
            ticks,
            (1..=10).collect::<Vec<_>>(),
            "stamp + 1, up to tick 10"
        );
        assert!((out[4]["t"].as_f64().unwrap() - 5.0 * c.tick_s).abs() < 1e-12);
        // the rest is given out when its tick comes, heard early or late
        assert!(c.take_records(10).is_empty());
        let later = c.take_records(25);
        let ticks: Vec<u64> = later.iter().map(|e| e["k"].as_u64().unwrap()).collect();
        assert_eq!(ticks, (11..=20).collect::<Vec<_>>());
        // the same stamps give the same records in the same order, whatever
        // the order heard and however they are taken
        let mut again = channel(ClockMode::Lockstep);
        for stamp in (0..20).rev() {
            again.admit(stamp, &sender, &sender, stamp, now, Map::new());
        }
        let mut all = again.take_records(3);
        all.extend(again.take_records(30));
        let mut first = out;
        first.extend(later);
        assert_eq!(all, first);
    }

    #[test]
    fn realtime_records_are_given_out_at_once_stamped_with_the_tick() {
        let mut c = channel(ClockMode::Realtime);
        let sender = VehicleId::from("other");
        for stamp in 0..5 {
            c.admit(stamp, &sender, &sender, stamp, Instant::now(), Map::new());
        }
        let out = c.take_records(2);
        assert_eq!(out.len(), 5);
        assert!(out.iter().all(|e| e["k"] == 2));
    }
}
