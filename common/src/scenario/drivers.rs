//! Drivers who are not alike ([`Drivers`]): each vehicle's private slack ξ,
//! drawn from the scenario's seed, and the impatience that makes a waiting
//! driver's slack grow.
//!
//! The paper's slack ξ (DESIGN, "Slack ξ") makes a driver aggressive
//! (`ξ > 0`: it accepts an order that costs it up to ξ more than another
//! in which it goes first) or defensive (`ξ < 0`). A driver's own ξ is
//! private: its agent knows it and nobody else does. For every other
//! vehicle an agent assumes the population mean ([`Drivers::mean_xi`]), so
//! a population that is not alike can make agents disagree. The run record
//! keeps the true values (`drivers.json`); agents never send them.
//!
//! **Impatience** ([`Drivers::impatience_per_s`]) adds to every vehicle's
//! slack, in every agent's computation alike, `impatience_per_s · (t −
//! entered_at)`: the time since it entered the network, at the snapshot's
//! time `t`. Both inputs are observable by everyone, and alike: `t` is the
//! world's clock, `entered_at` a static field of every beacon. So the term
//! never causes disagreement, whatever the beacons' age — unlike a waiting
//! time read off motion, which two agents with beacons of different ages
//! would compute differently. A stopped queue waits at no cost in the
//! least-action sum; with impatience, the longer its vehicles have been
//! in the network, the more each accepts to go first at others' expense.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::{flow_seed, Arrival};

/// Largest |ξ| (and spread) a scenario may give: far beyond any cost the
/// model's roads produce (a few units), so the bound only catches typing
/// errors.
pub const XI_MAX: f64 = 100.0;

/// Largest `impatience_per_s`.
pub const IMPATIENCE_MAX_PER_S: f64 = 10.0;

/// Most driver classes.
pub const CLASSES_MAX: usize = 16;

/// The drivers of a scenario (`[drivers]`; every field optional).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drivers {
    /// Spread (standard deviation) of a normal ξ around the population
    /// mean `params.xi`; 0 (the default) makes every driver alike.
    #[serde(default)]
    pub xi_sd: f64,
    /// Named classes instead of a normal: each driver is of one, drawn by
    /// share. The shares sum to 1; the population mean is their weighted
    /// mean ξ, and `params.xi` must then stay at its default.
    #[serde(default)]
    pub classes: Vec<DriverClass>,
    /// How fast (per s in the network) every driver's slack grows, in
    /// every agent's computation alike; 0 (the default) is the paper.
    #[serde(default)]
    pub impatience_per_s: f64,
}

/// One named class of drivers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverClass {
    /// Its name: `[a-z0-9-]`, 1 to 32 characters, unique.
    pub name: String,
    /// Its share of the drivers, in `(0, 1]`.
    pub share: f64,
    /// Its drivers' ξ.
    pub xi: f64,
}

/// One vehicle's driver, as drawn: the truth the record keeps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Driver {
    /// The vehicle.
    pub id: crate::VehicleId,
    /// Its class's name (`normal` for a normal draw).
    pub class: String,
    /// Its private ξ.
    pub xi: f64,
}

/// A `[drivers]` field out of range: its path and the allowed values.
#[derive(Clone, Debug, PartialEq)]
pub struct DriversError {
    /// The field, such as `drivers.classes[1].share`.
    pub field: String,
    /// The value as read.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

/// The seed index of the drivers' stream: after any flow's
/// ([`flow_seed`]), so that the demand draw is unchanged by drivers.
const DRIVERS_STREAM: usize = 1 << 32;

impl Drivers {
    /// Whether every driver is alike and nobody grows impatient: the paper.
    pub fn is_paper(&self) -> bool {
        self.xi_sd == 0.0 && self.classes.is_empty() && self.impatience_per_s == 0.0
    }

    /// Checks every field, `params_xi` being the scenario's `params.xi`.
    pub fn validate(&self, params_xi: f64) -> Result<(), DriversError> {
        let err = |field: String, value: String, allowed: &str| DriversError {
            field,
            value,
            allowed: allowed.to_owned(),
        };
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        if !ok(self.xi_sd, 0.0, XI_MAX) {
            return Err(err(
                "drivers.xi_sd".into(),
                self.xi_sd.to_string(),
                "[0, 100]",
            ));
        }
        if !ok(self.impatience_per_s, 0.0, IMPATIENCE_MAX_PER_S) {
            return Err(err(
                "drivers.impatience_per_s".into(),
                self.impatience_per_s.to_string(),
                "[0, 10]",
            ));
        }
        if self.classes.is_empty() {
            return Ok(());
        }
        if self.classes.len() > CLASSES_MAX {
            return Err(err(
                "drivers.classes".into(),
                format!("{} classes", self.classes.len()),
                "1 to 16 classes",
            ));
        }
        if self.xi_sd != 0.0 {
            return Err(err(
                "drivers.xi_sd".into(),
                self.xi_sd.to_string(),
                "0 when drivers.classes is given (one distribution or the other)",
            ));
        }
        if params_xi != 0.0 {
            return Err(err(
                "params.xi".into(),
                params_xi.to_string(),
                "0 when drivers.classes is given (the classes' weighted mean is the population's)",
            ));
        }
        for (i, c) in self.classes.iter().enumerate() {
            let name_ok = !c.name.is_empty()
                && c.name.len() <= 32
                && c.name
                    .chars()
                    .all(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || ch == '-');
            if !name_ok {
                return Err(err(
                    format!("drivers.classes[{i}].name"),
                    format!("{:?}", c.name),
                    "1 to 32 characters of [a-z0-9-]",
                ));
            }
            if self.classes[..i].iter().any(|o| o.name == c.name) {
                return Err(err(
                    format!("drivers.classes[{i}].name"),
                    format!("{:?}", c.name),
                    "a name no other class has",
                ));
            }
            if !(c.share.is_finite() && c.share > 0.0 && c.share <= 1.0) {
                return Err(err(
                    format!("drivers.classes[{i}].share"),
                    c.share.to_string(),
                    "(0, 1]",
                ));
            }
            if !ok(c.xi, -XI_MAX, XI_MAX) {
                return Err(err(
                    format!("drivers.classes[{i}].xi"),
                    c.xi.to_string(),
                    "[-100, 100]",
                ));
            }
        }
        let total: f64 = self.classes.iter().map(|c| c.share).sum();
        if (total - 1.0).abs() > 1e-6 {
            return Err(err(
                "drivers.classes".into(),
                format!("shares summing to {total}"),
                "shares summing to 1",
            ));
        }
        Ok(())
    }

    /// The population's mean ξ: what every agent assumes for every vehicle
    /// but its own.
    pub fn mean_xi(&self, params_xi: f64) -> f64 {
        if self.classes.is_empty() {
            params_xi
        } else {
            self.classes.iter().map(|c| c.share * c.xi).sum()
        }
    }

    /// Every vehicle's driver for the demand `arrivals` drawn with `seed`,
    /// in their order: from one stream of its own
    /// ([`flow_seed`]`(seed, 2³²)`), one draw per vehicle — a standard
    /// normal, or a uniform number that picks the class by cumulative
    /// share. Drivers alike draw nothing and get `params_xi`.
    pub fn draw(&self, seed: u64, arrivals: &[Arrival], params_xi: f64) -> Vec<Driver> {
        let mut rng = StdRng::seed_from_u64(flow_seed(seed, DRIVERS_STREAM));
        arrivals
            .iter()
            .map(|a| {
                let (class, xi) = if !self.classes.is_empty() {
                    let u: f64 = rng.gen();
                    let mut acc = 0.0;
                    let pick = self
                        .classes
                        .iter()
                        .find(|c| {
                            acc += c.share;
                            u < acc
                        })
                        .or(self.classes.last());
                    pick.map_or(("normal".to_owned(), params_xi), |c| (c.name.clone(), c.xi))
                } else if self.xi_sd > 0.0 {
                    let z: f64 = rng.sample(StandardNormal);
                    ("normal".to_owned(), params_xi + self.xi_sd * z)
                } else {
                    ("normal".to_owned(), params_xi)
                };
                Driver {
                    id: a.id.clone(),
                    class,
                    xi,
                }
            })
            .collect()
    }

    /// A vehicle's slack in everyone's computation at time `t` (s), from
    /// the ξ assumed for it (its own, or the population's mean) and when it
    /// entered the network: `xi + impatience_per_s · max(0, t − entered_at)`.
    pub fn slack(&self, xi: f64, entered_at: f64, t: f64) -> f64 {
        xi + self.impatience_per_s * (t - entered_at).max(0.0)
    }
}
