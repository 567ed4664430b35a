//! The wire: every message of a run, and the only place the codec is called.
//!
//! A payload is one schema-version byte, one message-kind byte, then the
//! message in `bincode` 2 (standard configuration, through serde). Swapping
//! the codec means changing [`encode`] and [`decode`] and nothing else.
//! Decoding never panics: garbage, truncated or trailing bytes, an unknown
//! version or kind, and non-finite numbers are typed errors.
//!
//! Under the default policies no message carries an order, a slot, a plan
//! or an intention: agents share only their state. Only the control groups
//! say their decisions, each on key families of its own: `--policy
//! announce` in [`Announce`], `--policy reservation` in [`Request`],
//! [`Done`] and [`Reply`] (and its managers' [`Tick`] on
//! `reserve/<j>/ready`).

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::VehicleId;

/// Schema version carried in every payload's first byte.
pub const SCHEMA_VERSION: u8 = 2;

/// The world's clock: tick `k` at simulated time `t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tick {
    /// Tick index.
    pub k: u64,
    /// Simulated time (s).
    pub t: f64,
}

/// A vehicle's true state, from the world to that vehicle's agent only.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Tick index of the state.
    pub k: u64,
    /// Route distance of the front (m).
    pub s: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Acceleration applied over the last tick (m/s²).
    pub a: f64,
    /// The vehicle has left the network: the agent may exit.
    pub done: bool,
    /// What the vehicle's own range sensor sees ahead on its lane, if
    /// anything is within [`LEAD_RANGE_M`]. Like the odometry, this is the
    /// vehicle's own wiring, not the beacon channel: it is what keeps a
    /// follower behind a car it has never heard (a partitioned one).
    pub lead: Option<Lead>,
}

/// Range (m) of a vehicle's own forward sensor.
pub const LEAD_RANGE_M: f64 = 100.0;

/// The vehicle ahead on the same lane, as seen by the range sensor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lead {
    /// Bumper-to-bumper gap (m) along the lane.
    pub gap_m: f64,
    /// Its speed (m/s).
    pub v: f64,
}

/// An agent's acceleration command for one tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Command {
    /// The tick the command is for.
    pub k: u64,
    /// Commanded acceleration (m/s²).
    pub accel: f64,
}

/// What a vehicle shows the others: its state, as lights and motion would.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Beacon {
    /// Who.
    pub id: VehicleId,
    /// Tick index of the state.
    pub k: u64,
    /// Route index in the scenario's network.
    pub route: u32,
    /// Route distance of the front (m).
    pub s: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Acceleration (m/s²).
    pub a: f64,
    /// Position of the front (m).
    pub x: f64,
    /// Position of the front (m).
    pub y: f64,
    /// Heading (rad).
    pub heading: f64,
    /// Vehicle length (m).
    pub length: f64,
    /// Simulated time (s) at which the vehicle entered the network, so that
    /// a waiting-time rule can be computed by everyone from beacons alone.
    pub entered_at: f64,
    /// Hazard lights: the vehicle is disabled (its driver is gone) and will
    /// not take its turn. Set by the world, which keeps a disabled
    /// vehicle's beacon going.
    pub hazard: bool,
}

/// One agent's decision at one conflict zone, said out loud: sent only
/// under `--policy announce` ([`crate::consensus::Policy::Announce`]), on
/// `announce/<point>/<id>`, every tick the agent decides that zone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Announce {
    /// Who decided.
    pub id: VehicleId,
    /// The tick it decided at.
    pub k: u64,
    /// The conflict point (its index in the run's road).
    pub point: u32,
    /// The order it chose there, first to enter first.
    pub order: Vec<VehicleId>,
}

/// A vehicle's request for a reservation of its passage through a
/// junction (`--policy reservation`), on `reserve/<j>/request/<id>`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Request {
    /// Who asks.
    pub id: VehicleId,
    /// The tick it asked at.
    pub k: u64,
    /// The junction.
    pub junction: u32,
    /// When (s) it would reach its stop line there.
    pub arrive_s: f64,
    /// At what speed (m/s).
    pub speed_mps: f64,
}

/// A vehicle's word that it is out of a junction it held a grant for (as
/// AIM's DONE), on its request key `reserve/<j>/request/<id>`: its
/// manager frees the booking. Repeated a few times, since it may be lost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Done {
    /// Who is out.
    pub id: VehicleId,
    /// The tick it says so at.
    pub k: u64,
    /// The junction.
    pub junction: u32,
    /// The tick of the request whose grant it held.
    pub request_k: u64,
}

/// A manager's answer to a [`Request`], on `reserve/<j>/reply/<id>`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// To whom.
    pub id: VehicleId,
    /// The tick the manager handled the request at.
    pub k: u64,
    /// The junction.
    pub junction: u32,
    /// The request's tick.
    pub request_k: u64,
    /// Granted (booked as asked) or rejected.
    pub granted: bool,
    /// The request's arrival time (s), as booked.
    pub arrive_s: f64,
    /// The request's speed (m/s), as booked.
    pub speed_mps: f64,
}

/// Any message of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// See [`Tick`].
    Tick(Tick),
    /// See [`Odometry`].
    Odometry(Odometry),
    /// See [`Command`].
    Command(Command),
    /// See [`Beacon`].
    Beacon(Beacon),
    /// See [`Announce`].
    Announce(Announce),
    /// See [`Request`].
    Request(Request),
    /// See [`Reply`].
    Reply(Reply),
    /// See [`Done`].
    Done(Done),
}

impl Message {
    fn kind(&self) -> u8 {
        match self {
            Self::Tick(_) => 1,
            Self::Odometry(_) => 2,
            Self::Command(_) => 3,
            Self::Beacon(_) => 4,
            Self::Announce(_) => 5,
            Self::Request(_) => 6,
            Self::Reply(_) => 7,
            Self::Done(_) => 8,
        }
    }

    fn all_finite(&self) -> bool {
        match self {
            Self::Tick(m) => m.t.is_finite(),
            Self::Odometry(m) => {
                [m.s, m.v, m.a].iter().all(|x| x.is_finite())
                    && m.lead
                        .is_none_or(|l| l.gap_m.is_finite() && l.v.is_finite())
            }
            Self::Command(m) => m.accel.is_finite(),
            Self::Beacon(m) => [m.s, m.v, m.a, m.x, m.y, m.heading, m.length, m.entered_at]
                .iter()
                .all(|x| x.is_finite()),
            Self::Announce(_) => true,
            Self::Request(m) => m.arrive_s.is_finite() && m.speed_mps.is_finite(),
            Self::Reply(m) => m.arrive_s.is_finite() && m.speed_mps.is_finite(),
            Self::Done(_) => true,
        }
    }
}

/// Why a payload was rejected.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum WireError {
    /// Fewer than the two header bytes.
    Truncated,
    /// A schema version this build does not speak.
    Version(u8),
    /// An unknown message kind.
    Kind(u8),
    /// The body does not decode as the kind's message.
    Body(String),
    /// Bytes left over after the message.
    Trailing(usize),
    /// A NaN or infinite number.
    NonFinite,
}

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Truncated => write!(f, "payload shorter than its 2-byte header"),
            Self::Version(v) => write!(f, "schema version {v}, expected {SCHEMA_VERSION}"),
            Self::Kind(k) => write!(f, "unknown message kind {k}"),
            Self::Body(e) => write!(f, "malformed body: {e}"),
            Self::Trailing(n) => write!(f, "{n} trailing bytes after the message"),
            Self::NonFinite => write!(f, "non-finite number"),
        }
    }
}

impl std::error::Error for WireError {}

impl WireError {
    /// A short stable name of the cause, for counting rejects.
    pub fn cause(&self) -> &'static str {
        match self {
            Self::Truncated => "truncated",
            Self::Version(_) => "schema_version",
            Self::Kind(_) => "unknown_kind",
            Self::Body(_) => "malformed",
            Self::Trailing(_) => "trailing_bytes",
            Self::NonFinite => "non_finite",
        }
    }
}

/// Largest body (bytes) a decoder will allocate for. A garbage length
/// prefix must be an error, not a multi-gigabyte allocation that aborts the
/// process (the proptests below found exactly that).
pub const MAX_BODY_BYTES: usize = 64 * 1024;

fn config() -> bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<MAX_BODY_BYTES>,
> {
    bincode::config::standard().with_limit::<MAX_BODY_BYTES>()
}

/// Encodes a message with its header.
pub fn encode(m: &Message) -> Vec<u8> {
    let mut out = vec![SCHEMA_VERSION, m.kind()];
    let body = match m {
        Message::Tick(x) => bincode::serde::encode_to_vec(x, config()),
        Message::Odometry(x) => bincode::serde::encode_to_vec(x, config()),
        Message::Command(x) => bincode::serde::encode_to_vec(x, config()),
        Message::Beacon(x) => bincode::serde::encode_to_vec(x, config()),
        Message::Announce(x) => bincode::serde::encode_to_vec(x, config()),
        Message::Request(x) => bincode::serde::encode_to_vec(x, config()),
        Message::Reply(x) => bincode::serde::encode_to_vec(x, config()),
        Message::Done(x) => bincode::serde::encode_to_vec(x, config()),
    };
    // Encoding plain structs into a Vec cannot fail; an empty body would be
    // rejected by every decoder anyway.
    out.extend(body.unwrap_or_default());
    out
}

/// What a process put on the bus, per key family: messages and payload
/// bytes (zenoh adds its framing and the key to each).
pub type Sent = std::collections::BTreeMap<&'static str, (u64, u64)>;

/// Encodes a message, counting it and its bytes in `sent` under `family`.
pub fn encode_counted(m: &Message, sent: &mut Sent, family: &'static str) -> Vec<u8> {
    let payload = encode(m);
    let tally = sent.entry(family).or_default();
    tally.0 += 1;
    tally.1 += payload.len() as u64;
    payload
}

fn body<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, WireError> {
    let (m, used): (T, usize) = bincode::serde::decode_from_slice(bytes, config())
        .map_err(|e| WireError::Body(e.to_string()))?;
    if used != bytes.len() {
        return Err(WireError::Trailing(bytes.len() - used));
    }
    Ok(m)
}

/// Decodes a payload; never panics.
pub fn decode(bytes: &[u8]) -> Result<Message, WireError> {
    let [version, kind, rest @ ..] = bytes else {
        return Err(WireError::Truncated);
    };
    if *version != SCHEMA_VERSION {
        return Err(WireError::Version(*version));
    }
    let m = match kind {
        1 => Message::Tick(body(rest)?),
        2 => Message::Odometry(body(rest)?),
        3 => Message::Command(body(rest)?),
        4 => Message::Beacon(body(rest)?),
        5 => Message::Announce(body(rest)?),
        6 => Message::Request(body(rest)?),
        7 => Message::Reply(body(rest)?),
        8 => Message::Done(body(rest)?),
        k => return Err(WireError::Kind(*k)),
    };
    if !m.all_finite() {
        return Err(WireError::NonFinite);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn samples() -> Vec<Message> {
        vec![
            Message::Tick(Tick { k: 7, t: 0.7 }),
            Message::Odometry(Odometry {
                k: 3,
                s: 1.5,
                v: 2.0,
                a: -0.5,
                done: false,
                lead: Some(Lead { gap_m: 7.5, v: 2.0 }),
            }),
            Message::Command(Command { k: 3, accel: 1.25 }),
            Message::Beacon(Beacon {
                id: "v0001".into(),
                k: 9,
                route: 1,
                s: 12.0,
                v: 3.0,
                a: 0.0,
                x: 1.0,
                y: -2.0,
                heading: 1.25,
                length: 4.5,
                entered_at: 2.0,
                hazard: false,
            }),
            Message::Announce(Announce {
                id: "v0002".into(),
                k: 9,
                point: 3,
                order: vec!["v0002".into(), "v0001".into()],
            }),
            Message::Request(Request {
                id: "v0002".into(),
                k: 9,
                junction: 1,
                arrive_s: 3.25,
                speed_mps: 4.5,
            }),
            Message::Reply(Reply {
                id: "v0002".into(),
                k: 10,
                junction: 1,
                request_k: 9,
                granted: true,
                arrive_s: 3.25,
                speed_mps: 4.5,
            }),
            Message::Done(Done {
                id: "v0002".into(),
                k: 30,
                junction: 1,
                request_k: 9,
            }),
        ]
    }

    #[test]
    fn every_message_round_trips() {
        for m in samples() {
            assert_eq!(decode(&encode(&m)), Ok(m));
        }
    }

    #[test]
    fn broken_payloads_are_typed_errors() {
        let good = encode(&samples()[3]);
        assert_eq!(decode(&[]), Err(WireError::Truncated));
        assert_eq!(decode(&[9, 1, 0]), Err(WireError::Version(9)));
        assert_eq!(decode(&[SCHEMA_VERSION, 42]), Err(WireError::Kind(42)));
        assert!(matches!(
            decode(&good[..good.len() - 3]),
            Err(WireError::Body(_))
        ));
        let mut long = good.clone();
        long.push(0);
        assert_eq!(decode(&long), Err(WireError::Trailing(1)));
        let nan = encode(&Message::Command(Command {
            k: 1,
            accel: f64::NAN,
        }));
        assert_eq!(decode(&nan), Err(WireError::NonFinite));
        // a beacon whose id claims 2^62 bytes: an error, not an allocation
        let huge = [SCHEMA_VERSION, 4, 0xfd, 0, 0, 0, 0, 0, 0, 0, 0x40];
        assert!(matches!(decode(&huge), Err(WireError::Body(_))));
    }

    proptest! {
        /// Arbitrary bytes decode to a message or an error, never a panic.
        #[test]
        fn garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
            let _ = decode(&bytes);
        }

        /// Any valid header followed by garbage is also handled.
        #[test]
        fn garbage_bodies_never_panic(kind in 0u8..6, bytes in prop::collection::vec(any::<u8>(), 0..128)) {
            let mut p = vec![SCHEMA_VERSION, kind];
            p.extend(bytes);
            let _ = decode(&p);
        }
    }
}
