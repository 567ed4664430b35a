//! Scenarios: the network, the demand and the parameters of a run.
//!
//! A scenario is a TOML file (the shipped ones live in `scenarios/`):
//!
//! ```toml
//! name = "cross-paper"   # [a-z0-9-], 1 to 64 characters; names the run directory
//! duration_s = 300.0     # simulated seconds of arrivals; (0, 86400]
//! seed = 1               # default seed (u64); `--seed` overrides it
//! drain_s = 120.0        # optional, default 120: simulated time after
//!                        # `duration_s` for the last vehicles to clear; [0, 3600]
//!
//! [network]              # a template and its parameters (see `templates`:
//! template = "cross"     # cross, t-junction, four-way, roundabout,
//! arm_m = 20.0           # lane-drop, on-ramp) or "explicit" nodes, edges
//!                        # and routes (see `network`)
//!
//! [[flows]]              # one or more, each on a different route
//! route = "southbound"   # a route of the network, by name
//! rate_veh_h = 450.0     # Poisson arrival rate (veh/h); [0, 20000]
//! speed_mean_mps = 3.0   # initial speed ~ N(mean, sd) truncated to [min, max]
//! speed_sd_mps = 1.0     # (m/s); >= 0
//! speed_min_mps = 0.0    # (m/s); [0, params.v_max_mps]
//! speed_max_mps = 4.0    # (m/s); [speed_min_mps, params.v_max_mps]
//!
//! [sensing]              # optional; the defaults are shown
//! cell_m = 20.0          # spatial cell size (m); [5, 1000]
//! radius_m = 40.0        # sensing-disc radius around the vehicle (m); [0, 5000]
//! horizon_m = 60.0       # radius around each conflict point an agent watches (m); [0, 5000]
//!
//! [params]               # optional overrides of `Params` fields, by name
//! headway_s = 1.5
//! ```
//!
//! `speed_mean_mps` must lie in `[speed_min_mps, speed_max_mps]`. Every table
//! rejects unknown fields, every number must be finite, and every error names
//! the file, the field (`flows[1].rate_veh_h`) and the allowed range.
//!
//! [`Scenario::parse_toml`] is the two-stage configuration of the style
//! guide: the raw text is deserialized and then validated once, so a
//! [`Scenario`] in hand is known to be good. It also serializes (to the run
//! manifest, or to a child process as JSON); whoever deserializes one from
//! anywhere but [`Scenario::parse_toml`] should call [`Scenario::validate`].
//!
//! [`Scenario::load`] is the one function here that touches the file
//! system, a thin convenience over [`Scenario::parse_toml`] that every
//! binary would otherwise repeat; the rest of the module is pure.
//!
//! The demand ([`Scenario::draw_demand`]) is a pure function of the
//! scenario and a seed. [`Scenario::road_layout`] builds the network and
//! relates its routes (conflicts, entry lanes, splits), from the geometry
//! alone.

use std::fmt;
use std::path::Path;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Exp1, StandardNormal};
use serde::{Deserialize, Serialize};

pub use crate::network::{NetworkSpec, ARM_MAX_M};
use crate::road::{RoadError, RoadLayout, RoadNetwork, Route};
use crate::{Params, VehicleId};

/// Longest allowed scenario name (characters).
pub const NAME_MAX_LEN: usize = 64;
/// Longest allowed arrival window `duration_s` (s): one simulated day.
pub const DURATION_MAX_S: f64 = 86_400.0;
/// Longest allowed `drain_s` (s): one simulated hour.
pub const DRAIN_MAX_S: f64 = 3_600.0;
/// Default `drain_s` (s): two minutes is ample for the last vehicle of an
/// uncongested run to cross 40 m of road at walking pace.
pub const DRAIN_DEFAULT_S: f64 = 120.0;
/// Highest allowed flow rate (veh/h): far beyond any lane's capacity, so the
/// bound only catches typing errors.
pub const RATE_MAX_VEH_H: f64 = 20_000.0;
/// Rejections of the truncated normal before the speed draw falls back to
/// clamping the last sample into `[speed_min_mps, speed_max_mps]`.
pub const SPEED_MAX_REJECTIONS: usize = 1_000;

/// A parsed and validated scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name: `[a-z0-9-]`, 1 to 64 characters. Runs are recorded under
    /// `runs/<name>-<seed>/`.
    pub name: String,
    /// Length of the arrival window (s of simulated time); in `(0, 86400]`.
    pub duration_s: f64,
    /// Default seed of the demand draw; a `--seed` option overrides it.
    pub seed: u64,
    /// Simulated time (s) after `duration_s` that the run goes on for the
    /// last vehicles to clear; in `[0, 3600]`, default 120.
    #[serde(default = "default_drain_s")]
    pub drain_s: f64,
    /// The road network.
    pub network: NetworkSpec,
    /// The arrival flows, at most one per route.
    pub flows: Vec<FlowSpec>,
    /// What an agent sees and watches.
    #[serde(default)]
    pub sensing: Sensing,
    /// The model's parameters: defaults overridden by name.
    #[serde(default)]
    pub params: Params,
    /// Faults injected into the run (none by default).
    #[serde(default)]
    pub faults: crate::faults::Faults,
}

fn default_drain_s() -> f64 {
    DRAIN_DEFAULT_S
}

/// One Poisson stream of vehicles entering at the start of a route.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowSpec {
    /// The route's name; one of the network's routes.
    pub route: String,
    /// Mean arrival rate (veh/h); in `[0, 20000]`. Inter-arrival times are
    /// exponential with rate `rate_veh_h / 3600` per second.
    pub rate_veh_h: f64,
    /// Mean of the initial speed's normal distribution before truncation
    /// (m/s); in `[speed_min_mps, speed_max_mps]`.
    pub speed_mean_mps: f64,
    /// Standard deviation of the initial speed before truncation (m/s);
    /// `>= 0`. Zero gives every vehicle exactly the mean.
    pub speed_sd_mps: f64,
    /// Lowest initial speed (m/s); in `[0, params.v_max_mps]`.
    pub speed_min_mps: f64,
    /// Highest initial speed (m/s); in `[speed_min_mps, params.v_max_mps]`.
    pub speed_max_mps: f64,
}

/// What an agent sees of the others and how far it looks ahead.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sensing {
    /// Side of the square spatial cells beacons are published to (m); in
    /// `[5, 1000]`. 20 m: an arm of the paper's cross is one cell, so an
    /// agent holds a handful of subscriptions.
    pub cell_m: f64,
    /// Radius of the disc about the vehicle whose cells an agent subscribes
    /// to (m); in `[0, 5000]`. 40 m: twice the arm, so a vehicle sees the
    /// whole paper intersection from its entrance.
    pub radius_m: f64,
    /// Radius about each upcoming conflict point whose cells an agent also
    /// subscribes to (m); in `[0, 5000]`. 60 m: what a vehicle at the
    /// speed limit covers in the ~7.5 s before it would need to commit.
    pub horizon_m: f64,
}

impl Default for Sensing {
    fn default() -> Self {
        Self {
            cell_m: 20.0,
            radius_m: 40.0,
            horizon_m: 60.0,
        }
    }
}

/// One vehicle of the demand: when and how it enters its route.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Arrival {
    /// Its id, `v0001`, `v0002`, … in order of arrival.
    pub id: VehicleId,
    /// The route's name.
    pub route: String,
    /// The route's index in the network's route list.
    pub route_index: usize,
    /// Arrival time at the route's start (s of simulated time), in
    /// `[0, duration_s)`.
    pub time_s: f64,
    /// Initial speed (m/s), in `[speed_min_mps, speed_max_mps]`.
    pub speed_mps: f64,
}

/// Why a scenario was rejected.
#[derive(Clone, Debug, PartialEq)]
pub enum ScenarioError {
    /// The file could not be read.
    Io {
        /// The path, as given.
        path: String,
        /// The kind of the operating system's error.
        kind: std::io::ErrorKind,
        /// The operating system's message.
        message: String,
    },
    /// The text is not TOML (or JSON), or has unknown, missing or mistyped
    /// fields. The message is the parser's and includes the line and column.
    Parse {
        /// The file (or other source) the text came from.
        origin: String,
        /// The parser's message.
        message: String,
    },
    /// A field is out of its allowed range.
    Field {
        /// The file (or other source) the scenario came from.
        origin: String,
        /// Path of the field, such as `flows[1].rate_veh_h`.
        field: String,
        /// The value as read.
        value: String,
        /// The allowed range or values.
        allowed: String,
    },
    /// The network template rejected its dimensions.
    Network {
        /// The file (or other source) the scenario came from.
        origin: String,
        /// The road module's error.
        source: RoadError,
    },
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, message, .. } => write!(f, "{path}: cannot read: {message}"),
            Self::Parse { origin, message } => write!(f, "{origin}: {}", message.trim_end()),
            Self::Field {
                origin,
                field,
                value,
                allowed,
            } => write!(
                f,
                "{origin}: {field} = {value} is out of range: allowed {allowed}"
            ),
            Self::Network { origin, source } => write!(f, "{origin}: network: {source}"),
        }
    }
}

impl std::error::Error for ScenarioError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Network { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl Scenario {
    /// Parses and validates a scenario's TOML text; `origin` (usually the
    /// file's path) prefixes every error.
    pub fn parse_toml(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let scenario: Self = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        scenario.validate(origin)?;
        Ok(scenario)
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: origin.clone(),
            kind: e.kind(),
            message: e.to_string(),
        })?;
        Self::parse_toml(&text, &origin)
    }

    /// Checks every field; `origin` prefixes the error. Checks run in the
    /// order the fields are documented and the first failure is reported.
    pub fn validate(&self, origin: &str) -> Result<(), ScenarioError> {
        let field = |field: String, value: String, allowed: String| ScenarioError::Field {
            origin: origin.to_owned(),
            field,
            value,
            allowed,
        };
        let number = |name: String, value: f64, ok: bool, allowed: String| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(field(name, value.to_string(), allowed))
            }
        };

        let name_ok = !self.name.is_empty()
            && self.name.chars().count() <= NAME_MAX_LEN
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
        if !name_ok {
            return Err(field(
                "name".into(),
                format!("{:?}", self.name),
                format!("1 to {NAME_MAX_LEN} characters of [a-z0-9-]"),
            ));
        }
        number(
            "duration_s".into(),
            self.duration_s,
            self.duration_s > 0.0 && self.duration_s <= DURATION_MAX_S,
            format!("(0, {DURATION_MAX_S}]"),
        )?;
        number(
            "drain_s".into(),
            self.drain_s,
            (0.0..=DRAIN_MAX_S).contains(&self.drain_s),
            format!("[0, {DRAIN_MAX_S}]"),
        )?;

        if let Err(e) = self.network.validate() {
            return Err(match e {
                RoadError::Parameter {
                    field: name,
                    value,
                    allowed,
                } => field(format!("network.{name}"), value, allowed),
                source => ScenarioError::Network {
                    origin: origin.to_owned(),
                    source,
                },
            });
        }

        // Params before flows: the flows' speed bounds refer to v_max.
        self.params.validate().map_err(|e| {
            field(
                format!("params.{}", e.field),
                e.value.to_string(),
                e.allowed.to_owned(),
            )
        })?;

        self.faults
            .validate()
            .map_err(|e| field(e.field, e.value, e.allowed.to_owned()))?;

        let s = &self.sensing;
        number(
            "sensing.cell_m".into(),
            s.cell_m,
            (5.0..=1000.0).contains(&s.cell_m),
            "[5, 1000]".into(),
        )?;
        number(
            "sensing.radius_m".into(),
            s.radius_m,
            (0.0..=5000.0).contains(&s.radius_m),
            "[0, 5000]".into(),
        )?;
        number(
            "sensing.horizon_m".into(),
            s.horizon_m,
            (0.0..=5000.0).contains(&s.horizon_m),
            "[0, 5000]".into(),
        )?;

        let (_, routes) = self.build_network_from(origin)?;
        let route_names: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        if self.flows.is_empty() {
            return Err(field(
                "flows".into(),
                "[]".into(),
                "at least one [[flows]] table".into(),
            ));
        }
        let v_max = self.params.v_max_mps;
        for (k, flow) in self.flows.iter().enumerate() {
            let at = |name: &str| format!("flows[{k}].{name}");
            if !route_names.contains(&flow.route.as_str()) {
                let names: Vec<String> = route_names.iter().map(|n| format!("{n:?}")).collect();
                return Err(field(
                    at("route"),
                    format!("{:?}", flow.route),
                    format!("a route of the network: one of {}", names.join(", ")),
                ));
            }
            if let Some(j) = self.flows[..k].iter().position(|f| f.route == flow.route) {
                return Err(field(
                    at("route"),
                    format!("{:?}", flow.route),
                    format!("a route no other flow uses (flows[{j}] has it)"),
                ));
            }
            number(
                at("rate_veh_h"),
                flow.rate_veh_h,
                (0.0..=RATE_MAX_VEH_H).contains(&flow.rate_veh_h),
                format!("[0, {RATE_MAX_VEH_H}]"),
            )?;
            number(
                at("speed_min_mps"),
                flow.speed_min_mps,
                (0.0..=v_max).contains(&flow.speed_min_mps),
                format!("[0, params.v_max_mps] = [0, {v_max}]"),
            )?;
            let min = flow.speed_min_mps;
            number(
                at("speed_max_mps"),
                flow.speed_max_mps,
                (min..=v_max).contains(&flow.speed_max_mps),
                format!("[speed_min_mps, params.v_max_mps] = [{min}, {v_max}]"),
            )?;
            let max = flow.speed_max_mps;
            number(
                at("speed_mean_mps"),
                flow.speed_mean_mps,
                (min..=max).contains(&flow.speed_mean_mps),
                format!("[speed_min_mps, speed_max_mps] = [{min}, {max}]"),
            )?;
            number(
                at("speed_sd_mps"),
                flow.speed_sd_mps,
                flow.speed_sd_mps >= 0.0,
                "a finite number >= 0".into(),
            )?;
        }
        Ok(())
    }

    /// Builds the scenario's network and its routes. Errors name the
    /// scenario by its `name`.
    pub fn build_network(&self) -> Result<(RoadNetwork, Vec<Route>), ScenarioError> {
        self.build_network_from(&format!("scenario {:?}", self.name))
    }

    /// Builds the scenario's network and relates its routes: their
    /// conflicts, entry lanes and splits ([`RoadLayout`]).
    pub fn road_layout(&self) -> Result<RoadLayout, ScenarioError> {
        let (_, routes) = self.build_network()?;
        Ok(RoadLayout::new(routes))
    }

    fn build_network_from(&self, origin: &str) -> Result<(RoadNetwork, Vec<Route>), ScenarioError> {
        self.network
            .build()
            .map_err(|source| ScenarioError::Network {
                origin: origin.to_owned(),
                source,
            })
    }

    /// Simulated time (s) at which the run ends: `duration_s + drain_s`.
    pub fn end_s(&self) -> f64 {
        self.duration_s + self.drain_s
    }

    /// Draws the demand for `seed`: every flow's arrivals in
    /// `[0, duration_s)`, merged and sorted by (time, route index), with ids
    /// `v0001`, `v0002`, … in that order (zero-padded to four digits, or to
    /// as many as the count needs).
    ///
    /// Flow `k` draws from its own `StdRng` seeded with
    /// [`flow_seed`]`(seed, k)`, so adding or removing a later flow leaves
    /// the earlier flows' vehicles unchanged. Per vehicle it draws, in this
    /// order, an exponential inter-arrival time (rate `rate_veh_h / 3600`
    /// per s; the first vehicle arrives one inter-arrival time after 0) and
    /// an initial speed from `N(mean, sd)` truncated to
    /// `[speed_min_mps, speed_max_mps]` by rejection; after
    /// [`SPEED_MAX_REJECTIONS`] rejections the last sample is clamped into
    /// the range. With `sd = 0` the speed is the mean, clamped.
    ///
    /// The draw is reproducible for a given version of `rand` (the
    /// workspace's `Cargo.lock` pins it). A flow whose route the network
    /// lacks, possible only in a scenario that skipped
    /// [`Scenario::validate`], contributes no vehicles.
    pub fn draw_demand(&self, seed: u64) -> Vec<Arrival> {
        let route_names = self.network.route_names();
        // Only a scenario that skipped validation can have an unbounded
        // window; it gets no vehicles rather than an endless draw.
        if !(self.duration_s.is_finite() && self.duration_s <= DURATION_MAX_S) {
            return Vec::new();
        }
        let mut draws: Vec<(f64, usize, f64)> = Vec::new();
        for (k, flow) in self.flows.iter().enumerate() {
            let Some(route_index) = route_names.iter().position(|n| *n == flow.route) else {
                continue;
            };
            let rate_per_s = flow.rate_veh_h / 3600.0;
            if !(rate_per_s.is_finite() && rate_per_s > 0.0) {
                continue;
            }
            let mut rng = StdRng::seed_from_u64(flow_seed(seed, k));
            let mut t = 0.0;
            loop {
                let gap: f64 = rng.sample(Exp1);
                t += gap / rate_per_s;
                if t < self.duration_s {
                    let speed = draw_speed(&mut rng, flow);
                    draws.push((t, route_index, speed));
                } else {
                    break;
                }
            }
        }
        // A stable sort: equal (time, route) pairs, which only a zero
        // inter-arrival draw could produce, keep their draw order.
        draws.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let width = draws.len().to_string().len().max(4);
        draws
            .into_iter()
            .enumerate()
            .map(|(i, (time_s, route_index, speed_mps))| Arrival {
                id: VehicleId(format!("v{:0width$}", i + 1)),
                route: route_names
                    .get(route_index)
                    .map_or_else(String::new, Clone::clone),
                route_index,
                time_s,
                speed_mps,
            })
            .collect()
    }
}

/// The seed of flow `flow_index`'s random stream for the demand seed
/// `seed`: the `(flow_index + 1)`-th output of the SplitMix64 generator
/// started at `seed`. SplitMix64 is the standard way to spread one 64-bit
/// seed into many well-separated ones; neighbouring seeds and neighbouring
/// flows get unrelated streams.
pub fn flow_seed(seed: u64, flow_index: usize) -> u64 {
    const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut z = seed.wrapping_add(GOLDEN_GAMMA.wrapping_mul(flow_index as u64 + 1));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One initial speed from `N(mean, sd)` truncated to `[min, max]`.
fn draw_speed(rng: &mut StdRng, flow: &FlowSpec) -> f64 {
    let (min, max) = (flow.speed_min_mps, flow.speed_max_mps);
    let clamp = |v: f64| v.max(min).min(max);
    if flow.speed_sd_mps.is_nan() || flow.speed_sd_mps <= 0.0 {
        return clamp(flow.speed_mean_mps);
    }
    let mut sample = flow.speed_mean_mps;
    for _ in 0..=SPEED_MAX_REJECTIONS {
        let z: f64 = rng.sample(StandardNormal);
        sample = flow.speed_mean_mps + flow.speed_sd_mps * z;
        if (min..=max).contains(&sample) {
            return sample;
        }
    }
    clamp(sample)
}

#[cfg(test)]
// A failed unwrap is a failed test; the workspace lint is for library code.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const PAPER: &str = include_str!("../../../scenarios/cross-paper.toml");
    const SATURATED: &str = include_str!("../../../scenarios/cross-saturated.toml");
    const SMOKE: &str = include_str!("../../../scenarios/cross-smoke.toml");

    fn paper() -> Scenario {
        Scenario::parse_toml(PAPER, "scenarios/cross-paper.toml").unwrap()
    }

    fn field_error(text: &str) -> (String, String, String) {
        match Scenario::parse_toml(text, "x.toml") {
            Err(ScenarioError::Field {
                field,
                value,
                allowed,
                ..
            }) => (field, value, allowed),
            other => panic!("expected a field error, got {other:?}"),
        }
    }

    #[test]
    fn shipped_scenarios_parse() {
        let p = paper();
        assert_eq!(p.name, "cross-paper");
        assert_eq!(p.duration_s, 300.0);
        assert_eq!(p.seed, 1);
        assert_eq!(p.drain_s, 120.0);
        assert_eq!(p.network, NetworkSpec::Cross { arm_m: 20.0 });
        assert_eq!(p.sensing, Sensing::default());
        assert_eq!(p.params, Params::default());
        let routes: Vec<&str> = p.flows.iter().map(|f| f.route.as_str()).collect();
        assert_eq!(routes, ["southbound", "westbound"]);
        for f in &p.flows {
            assert_eq!(
                (f.rate_veh_h, f.speed_mean_mps, f.speed_sd_mps),
                (450.0, 3.0, 1.0)
            );
            assert_eq!((f.speed_min_mps, f.speed_max_mps), (0.0, 4.0));
        }

        let s = Scenario::parse_toml(SATURATED, "scenarios/cross-saturated.toml").unwrap();
        assert_eq!(s.name, "cross-saturated");
        assert!(s.flows.iter().all(|f| f.rate_veh_h == 900.0));
        // Otherwise the paper's experiment.
        let mut as_paper = s.clone();
        as_paper.name = p.name.clone();
        for f in &mut as_paper.flows {
            f.rate_veh_h = 450.0;
        }
        assert_eq!(as_paper, p);

        let m = Scenario::parse_toml(SMOKE, "scenarios/cross-smoke.toml").unwrap();
        assert_eq!(m.name, "cross-smoke");
        assert_eq!((m.duration_s, m.drain_s, m.seed), (40.0, 120.0, 7));
        assert!(m.flows.iter().all(|f| f.rate_veh_h == 450.0));
        assert!(!m.draw_demand(m.seed).is_empty());
    }

    #[test]
    fn round_trips_through_json() {
        let p = paper();
        let json = serde_json::to_string(&p).unwrap();
        assert!(
            json.contains(r#""network":{"template":"cross","arm_m":20.0}"#),
            "{json}"
        );
        let back: Scenario = serde_json::from_str(&json).unwrap();
        assert_eq!(back, p);
        assert_eq!(back.validate("json"), Ok(()));
    }

    #[test]
    fn route_names_match_the_built_network() {
        let p = paper();
        let (_, routes) = p.build_network().unwrap();
        let built: Vec<&str> = routes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(built, p.network.route_names());
    }

    #[test]
    fn negative_rate_names_field_and_range() {
        // Make the second flow's rate negative.
        let mut text = PAPER.to_owned();
        let i = text.rfind("rate_veh_h = 450.0").unwrap();
        text.replace_range(i..i + "rate_veh_h = 450.0".len(), "rate_veh_h = -3.0");
        let e = Scenario::parse_toml(&text, "scenarios/x.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "scenarios/x.toml: flows[1].rate_veh_h = -3 is out of range: allowed [0, 20000]"
        );
    }

    #[test]
    fn unknown_fields_carry_tomls_message() {
        for (from, to, unknown) in [
            ("seed = 1", "seed = 1\nspeed = 2", "speed"),
            ("arm_m = 20.0", "arm_m = 20.0\nlanes = 2", "lanes"),
            ("speed_sd_mps = 1.0", "speed_sd_mps = 1.0\nsd = 1.0", "sd"),
        ] {
            let text = PAPER.replacen(from, to, 1);
            let e = Scenario::parse_toml(&text, "scenarios/x.toml").unwrap_err();
            let ScenarioError::Parse { .. } = e else {
                panic!("expected a parse error, got {e:?}");
            };
            let m = e.to_string();
            assert!(m.starts_with("scenarios/x.toml: "), "{m}");
            assert!(m.contains(&format!("unknown field `{unknown}`")), "{m}");
            assert!(m.contains("line"), "{m}");
        }
        let text = PAPER.replacen("[network]", "[network]\n[sensing]\ncell = 3\n[x]", 1);
        let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
        assert!(matches!(e, ScenarioError::Parse { .. }), "{e}");
        let text = PAPER.replacen(r#"template = "cross""#, r#"template = "cloverleaf""#, 1);
        let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
        let m = e.to_string();
        assert!(m.contains("unknown variant `cloverleaf`"), "{m}");
        assert!(m.contains("`four-way`") && m.contains("`explicit`"), "{m}");
    }

    #[test]
    fn unknown_and_duplicate_routes_are_named() {
        let text = PAPER.replacen(r#"route = "westbound""#, r#"route = "eastbound""#, 1);
        let (field, value, allowed) = field_error(&text);
        assert_eq!(field, "flows[1].route");
        assert_eq!(value, r#""eastbound""#);
        assert!(
            allowed.contains(r#""southbound", "westbound""#),
            "{allowed}"
        );

        let text = PAPER.replacen(r#"route = "westbound""#, r#"route = "southbound""#, 1);
        let (field, _, allowed) = field_error(&text);
        assert_eq!(field, "flows[1].route");
        assert!(allowed.contains("flows[0]"), "{allowed}");

        let start = PAPER.find("[[flows]]").unwrap();
        let (field, _, _) = field_error(&format!("flows = []\n{}", &PAPER[..start]));
        assert_eq!(field, "flows");
    }

    #[test]
    fn bad_params_are_reported_as_params_fields() {
        let text = format!("{PAPER}\n[params]\nheadway_s = -1.0\n");
        let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "x.toml: params.headway_s = -1 is out of range: allowed a finite number >= 0"
        );
        let text = format!("{PAPER}\n[params]\nheadway = 1.0\n");
        let e = Scenario::parse_toml(&text, "x.toml").unwrap_err();
        assert!(e.to_string().contains("unknown field `headway`"), "{e}");
        // Speed bounds are checked against the overridden speed limit.
        let text = format!("{PAPER}\n[params]\nv_max_mps = 3.5\nv_cross_mps = 3.0\n");
        let (field, value, allowed) = field_error(&text);
        assert_eq!(
            (field.as_str(), value.as_str()),
            ("flows[0].speed_max_mps", "4")
        );
        assert!(allowed.ends_with("[0, 3.5]"), "{allowed}");
    }

    #[test]
    fn other_ranges_are_checked() {
        let cases = [
            ("name = \"cross-paper\"", "name = \"Cross Paper\"", "name"),
            ("duration_s = 300.0", "duration_s = 0.0", "duration_s"),
            ("duration_s = 300.0", "duration_s = nan", "duration_s"),
            ("arm_m = 20.0", "arm_m = 3.5", "network.arm_m"),
            ("arm_m = 20.0", "arm_m = inf", "network.arm_m"),
            (
                "speed_sd_mps = 1.0",
                "speed_sd_mps = -1.0",
                "flows[0].speed_sd_mps",
            ),
            (
                "speed_mean_mps = 3.0",
                "speed_mean_mps = 5.0",
                "flows[0].speed_mean_mps",
            ),
            (
                "speed_min_mps = 0.0",
                "speed_min_mps = -1.0",
                "flows[0].speed_min_mps",
            ),
        ];
        for (from, to, expected) in cases {
            let (field, _, _) = field_error(&PAPER.replacen(from, to, 1));
            assert_eq!(field, expected, "{to}");
        }
        let (field, _, allowed) =
            field_error(&PAPER.replacen("drain_s = 120.0", "drain_s = 4000.0", 1));
        assert_eq!((field.as_str(), allowed.as_str()), ("drain_s", "[0, 3600]"));
        let (field, _, allowed) = field_error(&format!("{PAPER}\n[sensing]\ncell_m = 1.0\n"));
        assert_eq!(
            (field.as_str(), allowed.as_str()),
            ("sensing.cell_m", "[5, 1000]")
        );
    }

    /// Every `.toml` file under `dir`, recursively, sorted.
    fn toml_files(dir: &Path) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                out.extend(toml_files(&path));
            } else if path.extension().is_some_and(|e| e == "toml") {
                out.push(path);
            }
        }
        out.sort();
        out
    }

    #[test]
    fn every_shipped_scenario_loads_and_builds() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let files = toml_files(&dir);
        let b3d = files
            .iter()
            .filter(|f| f.parent().unwrap().ends_with("b3d"));
        assert_eq!(b3d.count(), 14, "jnc00-07 and hwy06-11: {files:?}");
        let mut names = std::collections::BTreeSet::new();
        for file in &files {
            let s = Scenario::load(file).unwrap_or_else(|e| panic!("{e}"));
            assert!(names.insert(s.name.clone()), "{}: name taken", s.name);
            let stem = file.file_stem().unwrap().to_str().unwrap();
            assert_eq!(s.name, stem, "a scenario is named after its file");
            let layout = s.road_layout().unwrap();
            let built: Vec<&str> = layout.routes.iter().map(|r| r.name.as_str()).collect();
            assert_eq!(built, s.network.route_names(), "{stem}");
            // A vehicle enters at its route's start with its front at 0: it
            // must then be outside every conflict zone on its way.
            for c in &layout.conflicts {
                for (k, &r) in c.routes.iter().enumerate() {
                    assert!(
                        c.at[k] > s.params.zone_half_m,
                        "{stem}: {c:?} is within a zone of {}'s start",
                        layout.routes[r].name
                    );
                }
            }
            let demand = s.draw_demand(s.seed);
            assert!(!demand.is_empty(), "{stem}");
            assert!(demand.len() < 200, "{stem}: {} vehicles", demand.len());
            assert!(s.duration_s <= 300.0, "{stem}");
        }
    }

    #[test]
    fn template_and_explicit_errors_name_the_network_field() {
        let four = PAPER
            .replacen(r#"template = "cross""#, r#"template = "four-way""#, 1)
            .replacen(r#"route = "southbound""#, r#"route = "south-left""#, 1)
            .replacen(r#"route = "westbound""#, r#"route = "west-through""#, 1);
        let s = Scenario::parse_toml(&four, "x.toml").unwrap();
        assert_eq!(s.network.template(), "four-way");
        let d = s.draw_demand(1);
        assert!(d
            .iter()
            .any(|v| v.route == "south-left" && v.route_index == 6));
        assert!(d
            .iter()
            .any(|v| v.route == "west-through" && v.route_index == 10));

        let e = Scenario::parse_toml(&four.replacen("arm_m = 20.0", "arm_m = 12.0", 1), "x.toml")
            .unwrap_err();
        assert!(
            e.to_string().starts_with(
                "x.toml: network.arm_m = 12 is out of range: allowed [18, 5000] (the approach"
            ),
            "{e}"
        );
        let (field, value, allowed) =
            field_error(&four.replacen(r#"route = "south-left""#, r#"route = "south-u-turn""#, 1));
        assert_eq!(
            (field.as_str(), value.as_str()),
            ("flows[0].route", r#""south-u-turn""#)
        );
        assert!(
            allowed.contains(r#""north-left", "north-through""#),
            "{allowed}"
        );

        let explicit = r#"
            name = "filmed"
            duration_s = 60.0
            seed = 3

            [network]
            template = "explicit"
            [[network.nodes]]
            id = "a"
            x = 0.0
            y = 0.0
            [[network.nodes]]
            id = "b"
            x = 50.0
            y = 0.0
            [[network.edges]]
            id = "ab"
            from = "a"
            to = "b"
            [[network.routes]]
            name = "eastbound"
            edges = ["ab"]

            [[flows]]
            route = "eastbound"
            rate_veh_h = 300.0
            speed_mean_mps = 3.0
            speed_sd_mps = 1.0
            speed_min_mps = 0.0
            speed_max_mps = 4.0
        "#;
        let s = Scenario::parse_toml(explicit, "filmed.toml").unwrap();
        assert_eq!(s.network.route_names(), ["eastbound"]);
        assert!(!s.draw_demand(3).is_empty());
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<Scenario>(&json).unwrap(), s);
        let e = Scenario::parse_toml(
            &explicit.replacen(r#"to = "b""#, r#"to = "c""#, 1),
            "f.toml",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            r#"f.toml: network.edges[0].to = "c" is out of range: allowed a node id: one of "a", "b""#
        );
    }

    #[test]
    fn missing_file_names_path_and_os_error() {
        let path = Path::new("/nonexistent/etiquette/none.toml");
        let e = Scenario::load(path).unwrap_err();
        assert!(matches!(
            e,
            ScenarioError::Io {
                kind: std::io::ErrorKind::NotFound,
                ..
            }
        ));
        let m = e.to_string();
        assert!(
            m.starts_with("/nonexistent/etiquette/none.toml: cannot read: "),
            "{m}"
        );
        assert!(m.contains("No such file"), "{m}");
    }

    #[test]
    fn load_reads_a_shipped_file() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/cross-smoke.toml");
        assert_eq!(Scenario::load(&path).unwrap().name, "cross-smoke");
    }

    #[test]
    fn demand_is_deterministic_and_seeded() {
        let p = paper();
        let a = p.draw_demand(1);
        assert_eq!(a, p.draw_demand(1));
        assert_ne!(a, p.draw_demand(2));
        assert!(!a.is_empty());
        for (i, v) in a.iter().enumerate() {
            assert_eq!(v.id.as_str(), format!("v{:04}", i + 1));
            assert!(v.time_s >= 0.0 && v.time_s < p.duration_s);
            assert_eq!(v.route, p.network.route_names()[v.route_index]);
        }
        assert!(a.windows(2).all(|w| w[0].time_s <= w[1].time_s));
        assert!(a.iter().any(|v| v.route == "southbound"));
        assert!(a.iter().any(|v| v.route == "westbound"));
    }

    #[test]
    fn adding_a_flow_leaves_the_others_alone() {
        let mut one = paper();
        one.flows.truncate(1);
        let both = paper();
        let only: Vec<(f64, f64)> = one
            .draw_demand(5)
            .iter()
            .map(|v| (v.time_s, v.speed_mps))
            .collect();
        let same: Vec<(f64, f64)> = both
            .draw_demand(5)
            .iter()
            .filter(|v| v.route_index == 0)
            .map(|v| (v.time_s, v.speed_mps))
            .collect();
        assert_eq!(only, same);
    }

    #[test]
    fn zero_rate_and_zero_sd() {
        let mut p = paper();
        p.flows[0].rate_veh_h = 0.0;
        p.flows[1].speed_sd_mps = 0.0;
        p.flows[1].speed_mean_mps = 2.5;
        let d = p.draw_demand(3);
        assert!(!d.is_empty());
        assert!(d
            .iter()
            .all(|v| v.route == "westbound" && v.speed_mps == 2.5));
    }

    /// The mean of `N(mu, sd)` truncated to `[a, b]`, by Simpson's rule.
    fn truncated_mean(mu: f64, sd: f64, a: f64, b: f64) -> f64 {
        let n = 10_000;
        let h = (b - a) / n as f64;
        let (mut mass, mut moment) = (0.0, 0.0);
        for i in 0..=n {
            let x = a + h * i as f64;
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let pdf = (-0.5 * ((x - mu) / sd).powi(2)).exp();
            mass += w * pdf;
            moment += w * pdf * x;
        }
        moment / mass
    }

    #[test]
    fn long_draw_matches_rate_and_truncated_speed() {
        let mut p = paper();
        p.duration_s = DURATION_MAX_S;
        let d = p.draw_demand(11);
        // More than 9999 vehicles: ids widen to keep sorting numerically.
        assert!(d.len() > 9_999);
        assert_eq!(d[0].id.as_str(), "v00001");
        assert!(d.windows(2).all(|w| w[0].id < w[1].id));
        for (k, flow) in p.flows.iter().enumerate() {
            let mine: Vec<&Arrival> = d.iter().filter(|v| v.route_index == k).collect();
            let expected = flow.rate_veh_h * p.duration_s / 3600.0;
            let n = mine.len() as f64;
            assert!((n - expected).abs() < 0.05 * expected, "{n} vs {expected}");
            assert!(mine
                .iter()
                .all(|v| (flow.speed_min_mps..=flow.speed_max_mps).contains(&v.speed_mps)));
            let mean = mine.iter().map(|v| v.speed_mps).sum::<f64>() / n;
            let target = truncated_mean(3.0, 1.0, 0.0, 4.0);
            assert!((target - 2.717).abs() < 1e-3, "{target}");
            assert!((mean - target).abs() < 0.02, "{mean} vs {target}");
        }
    }

    #[test]
    fn narrow_speed_range_falls_back_to_clamping() {
        let mut p = paper();
        for f in &mut p.flows {
            f.speed_min_mps = 3.0;
            f.speed_max_mps = 3.0 + 1e-9;
            f.speed_mean_mps = 3.0;
        }
        assert_eq!(p.validate("x"), Ok(()));
        let d = p.draw_demand(1);
        assert!(d.iter().all(|v| (3.0..=3.0 + 1e-9).contains(&v.speed_mps)));
    }

    #[test]
    fn flow_seeds_differ() {
        let seeds: Vec<u64> = (0..4).map(|k| flow_seed(1, k)).collect();
        for i in 0..seeds.len() {
            for j in 0..i {
                assert_ne!(seeds[i], seeds[j]);
            }
        }
        assert_ne!(flow_seed(1, 0), flow_seed(2, 0));
        // SplitMix64's published first output for seed 0.
        assert_eq!(flow_seed(0, 0), 0xE220_A839_7B1D_CDAF);
    }
}
