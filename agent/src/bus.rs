//! The agent's side of the bus: what it subscribes to (the beacon cells it
//! can see, the world's clock, its odometry, and under the policies that
//! have them the others' announcements or the managers' replies) and how
//! it publishes, counting what it puts per key family.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use etiquette_common::keys::{block_of, Keys};
use etiquette_common::run::RouteZone;
use etiquette_common::wire::{self, Message, Odometry};
use etiquette_common::VehicleId;
use tokio::sync::mpsc;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::Session;

use crate::announcements::Announcements;
use crate::reserve::Reserver;
use crate::sense::{Cell, Sensor};
use crate::AgentError;

/// A zenoh failure, as the agent reports it.
pub(crate) fn bus<E: std::fmt::Display>(e: E) -> AgentError {
    AgentError::Bus(e.to_string())
}

pub(crate) use etiquette_common::wire::Sent;

/// One message on the bus, blocking rather than dropping when congested:
/// lockstep relies on every beacon and command arriving. Counted in
/// `sent` by its key's family.
pub(crate) async fn publish(
    session: &Session,
    keys: &Keys,
    sent: &mut Sent,
    key: String,
    msg: &Message,
) -> Result<(), AgentError> {
    let family = keys.family(&key).map_or("other", |f| f.name());
    let payload = wire::encode_counted(msg, sent, family);
    session
        .put(key, payload)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(bus)
}

/// The beacon cells an agent watches, as its vehicle moves, and the block
/// subscribers that hear them: a cell is held while it is wanted and one
/// tick after (see [`Sensor::watch`] for why a lockstep run needs both
/// halves), and a block has a subscriber while it holds a held cell. The
/// sensor's windows take from a block only the cells watched, each from
/// the tick it was first wanted, exactly as a subscriber per cell would.
#[derive(Default)]
pub(crate) struct Watched {
    cells: BTreeSet<Cell>,
    dropping: BTreeSet<Cell>,
    blocks: BTreeMap<Cell, Subscriber<()>>,
    /// Block subscribers declared so far.
    pub declarations: usize,
    /// The most block subscribers at once.
    pub peak: usize,
    /// The most cells watched at once.
    pub peak_cells: usize,
}

impl Watched {
    /// Watches the cells `wanted` (of side `cell_m`) from tick `k` on
    /// (`None`: before the vehicle entered), into `sensor`, before the
    /// agent's command of `k`:
    /// - a cell newly wanted is watched from `k + 1`, its block's
    ///   subscriber declared now if it has none;
    /// - a cell no longer wanted is dropped from the sensor's window after
    ///   `k`, and let go at the next call, its block's subscriber with it
    ///   if the block holds no other;
    /// - the sensor forgets every other vehicle last heard outside `wanted`.
    pub(crate) async fn update(
        &mut self,
        session: &Session,
        keys: &Keys,
        sensor: &Arc<Mutex<Sensor>>,
        wanted: &BTreeSet<Cell>,
        k: Option<u64>,
        cell_m: f64,
    ) -> Result<(), AgentError> {
        {
            let mut sn = sensor
                .lock()
                .map_err(|_| AgentError::Bus("sensor poisoned".into()))?;
            // dropped at an earlier tick: gone now, unless wanted again
            for cell in std::mem::take(&mut self.dropping) {
                if wanted.contains(&cell) {
                    sn.watch(cell, k);
                } else {
                    self.cells.remove(&cell);
                    sn.unwatch(cell);
                }
            }
            // no longer wanted: dropped after this tick (before the vehicle
            // entered there is no tick to wait for: dropped now)
            let unwanted: Vec<Cell> = self
                .cells
                .iter()
                .filter(|c| !wanted.contains(c))
                .copied()
                .collect();
            for cell in unwanted {
                match k {
                    Some(k) => {
                        sn.unwatch_after(cell, k);
                        self.dropping.insert(cell);
                    }
                    None => {
                        self.cells.remove(&cell);
                        sn.unwatch(cell);
                    }
                }
            }
            sn.forget_outside(wanted, cell_m);
            for &cell in wanted {
                if self.cells.insert(cell) {
                    sn.watch(cell, k);
                }
            }
        }
        let needed: BTreeSet<Cell> = self.cells.iter().map(|&c| block_of(c)).collect();
        // (subscribers are dropped after the sensor's lock is released: a
        // callback may be waiting for it)
        self.blocks.retain(|b, _| needed.contains(b));
        for &(bx, by) in &needed {
            if self.blocks.contains_key(&(bx, by)) {
                continue;
            }
            let sn = Arc::clone(sensor);
            let sub = session
                .declare_subscriber(keys.block(bx, by))
                .callback(move |sample| {
                    if let Ok(mut sn) = sn.lock() {
                        let bytes = sample.payload().to_bytes();
                        sn.receive(sample.key_expr().as_str(), &bytes, Instant::now());
                    }
                })
                .await
                .map_err(bus)?;
            self.blocks.insert((bx, by), sub);
            self.declarations += 1;
        }
        self.peak = self.peak.max(self.blocks.len());
        self.peak_cells = self.peak_cells.max(self.cells.len());
        Ok(())
    }
}

/// The world's clock: each tick's start delivers to `sensor` what is due
/// by then.
pub(crate) async fn subscribe_clock(
    session: &Session,
    keys: &Keys,
    sensor: &Arc<Mutex<Sensor>>,
) -> Result<Subscriber<()>, AgentError> {
    let sn = Arc::clone(sensor);
    session
        .declare_subscriber(keys.clock())
        .callback(move |sample| {
            if let Ok(Message::Tick(tick)) = wire::decode(&sample.payload().to_bytes()) {
                if let Ok(mut sn) = sn.lock() {
                    sn.deliver(tick.k, Instant::now());
                }
            }
        })
        .await
        .map_err(bus)
}

/// Vehicle `me`'s odometry, one message per tick, onto the channel it
/// returns with the subscriber.
pub(crate) async fn subscribe_odometry(
    session: &Session,
    keys: &Keys,
    me: &VehicleId,
) -> Result<(Subscriber<()>, mpsc::UnboundedReceiver<Odometry>), AgentError> {
    let (otx, orx) = mpsc::unbounded_channel();
    let sub = session
        .declare_subscriber(keys.odom(me))
        .callback(move |sample| {
            if let Ok(Message::Odometry(o)) = wire::decode(&sample.payload().to_bytes()) {
                let _ = otx.send(o);
            }
        })
        .await
        .map_err(bus)?;
    Ok((sub, orx))
}

/// The others' announced decisions (`--policy announce`) at every
/// conflict point of `zones`, into `an`: one subscriber per point.
pub(crate) async fn subscribe_announcements(
    session: &Session,
    keys: &Keys,
    an: &Arc<Mutex<Announcements>>,
    zones: &[RouteZone],
) -> Result<Vec<Subscriber<()>>, AgentError> {
    let mut subs = Vec::new();
    let points: BTreeSet<usize> = zones.iter().map(|z| z.zone).collect();
    for point in points {
        let an = Arc::clone(an);
        subs.push(
            session
                .declare_subscriber(keys.announce_at(point))
                .callback(move |sample| {
                    if let Ok(mut an) = an.lock() {
                        let bytes = sample.payload().to_bytes();
                        an.receive(sample.key_expr().as_str(), &bytes, Instant::now());
                    }
                })
                .await
                .map_err(bus)?,
        );
    }
    Ok(subs)
}

/// The managers' replies to `me` (`--policy reservation`), from every
/// junction on its route, into `rs`: one subscriber per junction.
pub(crate) async fn subscribe_replies(
    session: &Session,
    keys: &Keys,
    rs: &Arc<Mutex<Reserver>>,
    me: &VehicleId,
) -> Result<Vec<Subscriber<()>>, AgentError> {
    let mut subs = Vec::new();
    let js = rs.lock().map(|rs| rs.junctions()).unwrap_or_default();
    for j in js {
        let rs = Arc::clone(rs);
        subs.push(
            session
                .declare_subscriber(keys.reply(j, me))
                .callback(move |sample| {
                    if let Ok(mut rs) = rs.lock() {
                        let bytes = sample.payload().to_bytes();
                        rs.receive(sample.key_expr().as_str(), &bytes, Instant::now());
                    }
                })
                .await
                .map_err(bus)?,
        );
    }
    Ok(subs)
}

#[cfg(test)]
mod tests {
    use etiquette_common::keys::{block_of, Keys, BLOCK_CELLS};
    use etiquette_common::VehicleId;
    use zenoh::key_expr::KeyExpr;

    /// What a block's subscriber hears, by zenoh's own matching: every cell
    /// of the block, and no cell of another.
    #[test]
    fn a_block_subscriber_hears_its_cells_and_no_others() {
        let keys = Keys::new("bus-test");
        let id = VehicleId::new("v0007");
        for (bx, by) in [(0, 0), (-1, 2), (3, -4)] {
            let block = KeyExpr::new(keys.block(bx, by)).expect("a block's key expression");
            let b = BLOCK_CELLS;
            for cx in bx * b - 2..(bx + 1) * b + 2 {
                for cy in by * b - 2..(by + 1) * b + 2 {
                    let beacon = KeyExpr::new(keys.beacon(cx, cy, &id)).expect("a beacon's key");
                    let cell = KeyExpr::new(keys.cell(cx, cy)).expect("a cell's key expression");
                    assert_eq!(
                        block.intersects(&beacon),
                        block_of((cx, cy)) == (bx, by),
                        "{block} and {beacon}"
                    );
                    assert!(
                        cell.intersects(&beacon)
                            && block.includes(&cell) == (block_of((cx, cy)) == (bx, by))
                    );
                }
            }
        }
    }
}
