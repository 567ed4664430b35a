//! The fault model: what can go wrong on the beacon channel, and when.
//!
//! Faults act on what agents *sense*. Each receiving agent passes every
//! beacon it hears through [`Faults::fate`], which decides — from the run's
//! seed, the receiver, the sender and the beacon's tick alone — whether the
//! beacon is dropped, how late it is delivered, and whether it is delivered
//! twice. Because the fate of a beacon does not depend on when or in which
//! order it arrived, a faulty lockstep run replays exactly.
//!
//! - `drop`: probability that a beacon is lost;
//! - `delay` + `jitter`: a fixed delay plus a uniform extra in `0..=jitter`
//!   (ticks in lockstep, milliseconds in realtime);
//! - `duplicate`: probability that a beacon is delivered a second time, one
//!   tick (or `delay` ms) later;
//! - `reorder`: probability that a beacon is held back one or two extra
//!   ticks, so that a later one overtakes it;
//! - `burst`: Gilbert–Elliott burst loss per link (sender → receiver): a
//!   two-state Markov chain over ticks, advanced with its own seeded draws;
//! - `partition`: the listed vehicles hear nothing and are heard by nobody
//!   during `[from_s, until_s)`;
//! - `crash`: the launcher kills the agent at `at_s` (process control, not
//!   the channel; listed here so that a scenario carries all its faults).

use serde::{Deserialize, Serialize};

use crate::VehicleId;

/// Gilbert–Elliott burst loss.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Burst {
    /// Probability per tick of going from the good to the bad state.
    pub enter: f64,
    /// Probability per tick of going from the bad to the good state.
    pub leave: f64,
    /// Loss probability in the bad state (the good state loses nothing
    /// beyond `drop`).
    pub loss: f64,
}

/// A partition: the vehicles hear nothing and are heard by nobody.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partition {
    /// The partitioned vehicles.
    pub vehicles: Vec<VehicleId>,
    /// Start (s of simulated time), inclusive.
    pub from_s: f64,
    /// End (s of simulated time), exclusive.
    pub until_s: f64,
}

/// A crash: the launcher kills the vehicle's agent process.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Crash {
    /// The vehicle whose agent is killed.
    pub vehicle: VehicleId,
    /// When (s of simulated time).
    pub at_s: f64,
}

/// A scenario's `[faults]` section. Everything defaults to "no fault".
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// Probability that a beacon is lost, in `[0, 1]`.
    pub drop: f64,
    /// Fixed delivery delay: ticks in lockstep (a whole number), ms in
    /// realtime; in `[0, 1000]`.
    pub delay: f64,
    /// Uniform extra delay in `0..=jitter`, same unit as `delay`; in
    /// `[0, 1000]`.
    pub jitter: f64,
    /// Probability that a beacon is delivered twice, in `[0, 1]`.
    pub duplicate: f64,
    /// Probability that a beacon is held back behind the next one, in
    /// `[0, 1]`.
    pub reorder: f64,
    /// Burst loss, if any.
    pub burst: Option<Burst>,
    /// Partitions.
    pub partition: Vec<Partition>,
    /// Crashed agents.
    pub crash: Vec<Crash>,
}

/// A field of [`Faults`] out of its allowed range.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultError {
    /// The field, as written in the scenario (`faults.drop`).
    pub field: String,
    /// What was found.
    pub value: String,
    /// What is allowed.
    pub allowed: &'static str,
}

impl std::fmt::Display for FaultError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} = {}: must be {}",
            self.field, self.value, self.allowed
        )
    }
}

impl std::error::Error for FaultError {}

fn check(field: &str, x: f64, lo: f64, hi: f64, allowed: &'static str) -> Result<(), FaultError> {
    if x.is_finite() && (lo..=hi).contains(&x) {
        Ok(())
    } else {
        Err(FaultError {
            field: field.to_owned(),
            value: x.to_string(),
            allowed,
        })
    }
}

/// What happens to one beacon on its way to one receiver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    /// Delivered after `delay` (ticks or ms), and again `duplicate_after`
    /// later when duplicated.
    Deliver {
        /// Delivery delay beyond the normal one.
        delay: u32,
        /// Whether the beacon was held back behind the next one.
        reordered: bool,
        /// A second copy, this much after the first.
        duplicate_after: Option<u32>,
    },
    /// Lost.
    Dropped(DropCause),
}

/// Why a beacon was lost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DropCause {
    /// Independent loss (`drop`).
    Random,
    /// The link was in the bad state of the burst-loss chain.
    Burst,
    /// Sender or receiver was partitioned.
    Partition,
}

impl DropCause {
    /// The name used in events.
    pub fn name(self) -> &'static str {
        match self {
            Self::Random => "drop",
            Self::Burst => "burst",
            Self::Partition => "partition",
        }
    }
}

/// One link's burst-loss chain: its state after tick `k`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BurstState {
    bad: bool,
    k: Option<u64>,
}

impl Faults {
    /// Checks every field; errors name the field and the allowed range.
    pub fn validate(&self) -> Result<(), FaultError> {
        let p = "a probability in [0, 1]";
        check("faults.drop", self.drop, 0.0, 1.0, p)?;
        check("faults.duplicate", self.duplicate, 0.0, 1.0, p)?;
        check("faults.reorder", self.reorder, 0.0, 1.0, p)?;
        check("faults.delay", self.delay, 0.0, 1000.0, "in [0, 1000]")?;
        check("faults.jitter", self.jitter, 0.0, 1000.0, "in [0, 1000]")?;
        if let Some(b) = &self.burst {
            check("faults.burst.enter", b.enter, 0.0, 1.0, p)?;
            check("faults.burst.leave", b.leave, 0.0, 1.0, p)?;
            check("faults.burst.loss", b.loss, 0.0, 1.0, p)?;
        }
        for (i, pt) in self.partition.iter().enumerate() {
            let f = |n: &str| format!("faults.partition[{i}].{n}");
            check(&f("from_s"), pt.from_s, 0.0, 1e6, "in [0, 1e6] s")?;
            check(
                &f("until_s"),
                pt.until_s,
                pt.from_s,
                1e6,
                "in [from_s, 1e6] s",
            )?;
            if pt.vehicles.is_empty() {
                return Err(FaultError {
                    field: f("vehicles"),
                    value: "[]".into(),
                    allowed: "at least one vehicle id",
                });
            }
        }
        for (i, c) in self.crash.iter().enumerate() {
            check(
                &format!("faults.crash[{i}].at_s"),
                c.at_s,
                0.0,
                1e6,
                "in [0, 1e6] s",
            )?;
        }
        Ok(())
    }

    /// Checks that `delay` and `jitter` are whole numbers of ticks, as
    /// lockstep needs.
    pub fn validate_lockstep(&self) -> Result<(), FaultError> {
        for (field, x) in [("faults.delay", self.delay), ("faults.jitter", self.jitter)] {
            if x.fract() != 0.0 {
                return Err(FaultError {
                    field: field.into(),
                    value: x.to_string(),
                    allowed: "a whole number of ticks in lockstep",
                });
            }
        }
        Ok(())
    }

    /// Whether any fault acts on the beacon channel.
    pub fn any_channel_fault(&self) -> bool {
        self.drop > 0.0
            || self.delay > 0.0
            || self.jitter > 0.0
            || self.duplicate > 0.0
            || self.reorder > 0.0
            || self.burst.is_some_and(|b| b.enter > 0.0 && b.loss > 0.0)
            || !self.partition.is_empty()
    }

    /// Whether `who` is partitioned at time `t` (s).
    pub fn partitioned(&self, who: &VehicleId, t: f64) -> bool {
        self.partition
            .iter()
            .any(|p| t >= p.from_s && t < p.until_s && p.vehicles.contains(who))
    }

    /// The fate of the beacon that `sender` stamped `k` (at time `t`), as
    /// heard by `receiver`; `burst` is that link's chain, advanced here.
    pub fn fate(
        &self,
        seed: u64,
        receiver: &VehicleId,
        sender: &VehicleId,
        k: u64,
        t: f64,
        burst: &mut BurstState,
    ) -> Fate {
        let link = hash_str(sender.as_str(), hash_str(receiver.as_str(), seed));
        let draw = |salt: u64| unit(mix(link ^ mix(k ^ salt.rotate_left(32))));
        if self.partitioned(receiver, t) || self.partitioned(sender, t) {
            return Fate::Dropped(DropCause::Partition);
        }
        if let Some(b) = self.burst {
            // advance the chain tick by tick, each step with its own draw
            let from = burst.k.map_or(k, |last| last + 1);
            for kk in from..=k {
                let u = unit(mix(link ^ mix(kk ^ 0x6765_6c62)));
                burst.bad = if burst.bad { u >= b.leave } else { u < b.enter };
            }
            burst.k = Some(burst.k.map_or(k, |last| last.max(k)));
            if burst.bad && draw(1) < b.loss {
                return Fate::Dropped(DropCause::Burst);
            }
        }
        if draw(2) < self.drop {
            return Fate::Dropped(DropCause::Random);
        }
        let jitter = self.jitter.max(0.0) as u32;
        let mut delay = self.delay.max(0.0) as u32;
        if jitter > 0 {
            delay += (draw(3) * f64::from(jitter + 1))
                .floor()
                .min(f64::from(jitter)) as u32;
        }
        let reordered = draw(4) < self.reorder;
        if reordered {
            delay += 1 + u32::from(draw(5) < 0.5);
        }
        let duplicate_after = (draw(6) < self.duplicate).then_some(1);
        Fate::Deliver {
            delay,
            reordered,
            duplicate_after,
        }
    }
}

/// SplitMix64's finalizer: a well-mixed 64-bit hash of `x`.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// FNV-1a of `s`, folded into `h`.
fn hash_str(s: &str, h: u64) -> u64 {
    let mut x = h ^ 0xCBF2_9CE4_8422_2325;
    for b in s.bytes() {
        x ^= u64::from(b);
        x = x.wrapping_mul(0x0100_0000_01B3);
    }
    mix(x)
}

/// A uniform number in `[0, 1)` from 53 bits of `x`.
fn unit(x: u64) -> f64 {
    (x >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(s: &str) -> VehicleId {
        s.into()
    }

    fn rate(f: &Faults, n: u64, pred: impl Fn(Fate) -> bool) -> f64 {
        let mut burst = BurstState::default();
        let hits = (0..n)
            .filter(|&k| pred(f.fate(7, &id("r"), &id("s"), k, k as f64 * 0.1, &mut burst)))
            .count();
        hits as f64 / n as f64
    }

    #[test]
    fn no_faults_delivers_everything_on_time() {
        let f = Faults::default();
        assert!(!f.any_channel_fault());
        let on_time = |x| {
            x == Fate::Deliver {
                delay: 0,
                reordered: false,
                duplicate_after: None,
            }
        };
        assert_eq!(rate(&f, 1000, on_time), 1.0);
    }

    #[test]
    fn rates_match_the_probabilities() {
        let f = Faults {
            drop: 0.3,
            ..Faults::default()
        };
        let r = rate(&f, 20_000, |x| matches!(x, Fate::Dropped(_)));
        assert!((r - 0.3).abs() < 0.02, "{r}");
        let f = Faults {
            duplicate: 0.2,
            ..Faults::default()
        };
        let r = rate(&f, 20_000, |x| {
            matches!(
                x,
                Fate::Deliver {
                    duplicate_after: Some(_),
                    ..
                }
            )
        });
        assert!((r - 0.2).abs() < 0.02, "{r}");
        // Gilbert–Elliott: stationary bad fraction enter/(enter+leave)
        let f = Faults {
            burst: Some(Burst {
                enter: 0.05,
                leave: 0.2,
                loss: 1.0,
            }),
            ..Faults::default()
        };
        let r = rate(&f, 50_000, |x| x == Fate::Dropped(DropCause::Burst));
        assert!((r - 0.2).abs() < 0.03, "{r}");
    }

    #[test]
    fn fates_depend_only_on_seed_link_and_tick() {
        let f = Faults {
            drop: 0.4,
            jitter: 3.0,
            reorder: 0.2,
            ..Faults::default()
        };
        let mut b1 = BurstState::default();
        let mut b2 = BurstState::default();
        let forward: Vec<Fate> = (0..200)
            .map(|k| f.fate(1, &id("a"), &id("b"), k, 0.0, &mut b1))
            .collect();
        let again: Vec<Fate> = (0..200)
            .map(|k| f.fate(1, &id("a"), &id("b"), k, 0.0, &mut b2))
            .collect();
        assert_eq!(forward, again);
        let other_seed: Vec<Fate> = (0..200)
            .map(|k| f.fate(2, &id("a"), &id("b"), k, 0.0, &mut BurstState::default()))
            .collect();
        assert_ne!(forward, other_seed);
        // jitter stays within its bound
        assert!(forward.iter().all(|x| match x {
            Fate::Deliver { delay, .. } => *delay <= 3 + 2,
            Fate::Dropped(_) => true,
        }));
    }

    #[test]
    fn partitions_cut_both_directions_for_their_interval() {
        let f = Faults {
            partition: vec![Partition {
                vehicles: vec![id("p")],
                from_s: 10.0,
                until_s: 20.0,
            }],
            ..Faults::default()
        };
        let mut b = BurstState::default();
        let cut = Fate::Dropped(DropCause::Partition);
        assert_eq!(f.fate(0, &id("p"), &id("x"), 100, 10.0, &mut b), cut);
        assert_eq!(f.fate(0, &id("x"), &id("p"), 150, 15.0, &mut b), cut);
        assert_ne!(f.fate(0, &id("x"), &id("p"), 200, 20.0, &mut b), cut);
        assert_ne!(f.fate(0, &id("x"), &id("y"), 150, 15.0, &mut b), cut);
    }

    #[test]
    fn validation_names_the_field() {
        let bad = Faults {
            drop: 1.5,
            ..Faults::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "faults.drop");
        let bad = Faults {
            partition: vec![Partition {
                vehicles: vec![id("a")],
                from_s: 5.0,
                until_s: 1.0,
            }],
            ..Faults::default()
        };
        assert_eq!(
            bad.validate().unwrap_err().field,
            "faults.partition[0].until_s"
        );
        let frac = Faults {
            delay: 2.5,
            ..Faults::default()
        };
        assert!(frac.validate().is_ok());
        assert_eq!(frac.validate_lockstep().unwrap_err().field, "faults.delay");
    }
}
