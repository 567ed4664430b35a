//! The `etiquette solve` input: vehicles approaching one conflict point.
//!
//! ```json
//! {"params": {"headway_s": 1.5},
//!  "vehicles": [
//!    {"id": "a", "lane": "south", "distance_m": 12.0, "speed_mps": 2.5},
//!    {"id": "b", "lane": "west",  "distance_m": 20.0, "speed_mps": 4.0, "xi": 0.0}]}
//! ```
//!
//! The same in TOML (`[params]` and `[[vehicles]]` tables). `distance_m` is
//! from the vehicle's front to the conflict point; vehicles that share a
//! `lane` queue on it and keep their order; `params` overrides
//! [`Params`] defaults by field name; `xi` defaults to `params.xi`.
//! Validation names the field (`vehicles[1].speed_mps`) and its range.

use std::collections::BTreeMap;
use std::fmt;

use serde::Deserialize;

use crate::solver::{Candidate, Problem, SolveError};
use crate::{Params, VehicleId};

/// The text format of a snapshot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// JSON.
    Json,
    /// TOML.
    Toml,
}

impl Format {
    /// The format a file name implies: TOML for `.toml`, JSON otherwise.
    pub fn from_path(path: &std::path::Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("toml") => Self::Toml,
            _ => Self::Json,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSnapshot {
    #[serde(default)]
    params: Params,
    vehicles: Vec<RawVehicle>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    id: String,
    lane: String,
    distance_m: f64,
    speed_mps: f64,
    xi: Option<f64>,
}

/// A parsed and validated snapshot.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// The problem, ready to solve.
    pub problem: Problem,
    /// Lane names, by the lane index the candidates carry.
    pub lanes: Vec<String>,
}

/// Why a snapshot was rejected.
#[derive(Clone, Debug, PartialEq)]
pub enum SnapshotError {
    /// The text does not parse, or has unknown or missing fields.
    Parse(String),
    /// A field is out of range.
    Field {
        /// Path of the field, such as `vehicles[1].speed_mps`.
        field: String,
        /// The value as written.
        value: String,
        /// The allowed range.
        allowed: String,
    },
}

impl fmt::Display for SnapshotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parse(m) => write!(f, "{m}"),
            Self::Field {
                field,
                value,
                allowed,
            } => {
                write!(f, "{field} = {value} is out of range: allowed {allowed}")
            }
        }
    }
}

impl std::error::Error for SnapshotError {}

impl Snapshot {
    /// Parses and validates a snapshot.
    pub fn parse(text: &str, format: Format) -> Result<Self, SnapshotError> {
        let raw: RawSnapshot = match format {
            Format::Json => {
                serde_json::from_str(text).map_err(|e| SnapshotError::Parse(e.to_string()))?
            }
            Format::Toml => {
                toml::from_str(text).map_err(|e| SnapshotError::Parse(e.to_string()))?
            }
        };
        let params = raw.params;
        params.validate().map_err(|e| SnapshotError::Field {
            field: format!("params.{}", e.field),
            value: e.value.to_string(),
            allowed: e.allowed.to_string(),
        })?;
        if raw.vehicles.is_empty() {
            return Err(SnapshotError::Field {
                field: "vehicles".into(),
                value: "[]".into(),
                allowed: "at least one vehicle".into(),
            });
        }
        let mut lanes: Vec<String> = Vec::new();
        let mut first_index: BTreeMap<String, usize> = BTreeMap::new();
        let mut candidates = Vec::with_capacity(raw.vehicles.len());
        for (k, v) in raw.vehicles.into_iter().enumerate() {
            if v.id.is_empty()
                || v.id.len() > 64
                || v.id.chars().any(|c| c.is_control() || c == '/' || c == '*')
            {
                return Err(SnapshotError::Field {
                    field: format!("vehicles[{k}].id"),
                    value: format!("{:?}", v.id),
                    allowed: "1 to 64 printable characters, no '/' or '*'".into(),
                });
            }
            if let Some(j) = first_index.insert(v.id.clone(), k) {
                return Err(SnapshotError::Field {
                    field: format!("vehicles[{k}].id"),
                    value: format!("{:?}", v.id),
                    allowed: format!("a unique id (vehicles[{j}] has it too)"),
                });
            }
            if v.distance_m.is_nan() || v.distance_m < 0.0 {
                return Err(SnapshotError::Field {
                    field: format!("vehicles[{k}].distance_m"),
                    value: v.distance_m.to_string(),
                    allowed: "a finite number >= 0 (from the front to the conflict point)".into(),
                });
            }
            let lane = match lanes.iter().position(|l| *l == v.lane) {
                Some(i) => i,
                None => {
                    lanes.push(v.lane.clone());
                    lanes.len() - 1
                }
            };
            candidates.push(Candidate {
                id: VehicleId::new(v.id),
                lane,
                distance_m: v.distance_m,
                speed_mps: v.speed_mps,
                xi: v.xi.unwrap_or(params.xi),
            });
        }
        let index_of = |id: &VehicleId| candidates.iter().position(|c| &c.id == id).unwrap_or(0);
        let problem = Problem::new(candidates.clone(), params).map_err(|e| match e {
            SolveError::OutOfRange {
                id,
                field,
                value,
                allowed,
            } => SnapshotError::Field {
                field: format!("vehicles[{}].{field}", index_of(&id)),
                value: value.to_string(),
                allowed,
            },
            SolveError::Overlap {
                leader,
                follower,
                spacing_m,
            } => SnapshotError::Field {
                field: format!("vehicles[{}].distance_m", index_of(&follower)),
                value: format!(
                    "{} ({spacing_m:.2} m behind {leader} on the same lane)",
                    candidates[index_of(&follower)].distance_m
                ),
                allowed: format!(
                    "at least length_m = {} m behind the vehicle ahead on its lane",
                    params.length_m
                ),
            },
            other => SnapshotError::Parse(other.to_string()),
        })?;
        Ok(Self { problem, lanes })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"{"params": {"headway_s": 1.5},
        "vehicles": [
          {"id": "a", "lane": "south", "distance_m": 12.0, "speed_mps": 2.5},
          {"id": "b", "lane": "west",  "distance_m": 20.0, "speed_mps": 4.0, "xi": 0.0}]}"#;

    #[test]
    fn parses_json_and_toml_alike() {
        let j = Snapshot::parse(EXAMPLE, Format::Json).unwrap();
        let t = Snapshot::parse(
            "[params]\nheadway_s = 1.5\n[[vehicles]]\nid = \"a\"\nlane = \"south\"\ndistance_m = 12.0\nspeed_mps = 2.5\n\
             [[vehicles]]\nid = \"b\"\nlane = \"west\"\ndistance_m = 20.0\nspeed_mps = 4.0\nxi = 0.0\n",
            Format::Toml,
        )
        .unwrap();
        assert_eq!(j.problem.candidates(), t.problem.candidates());
        assert_eq!(j.lanes, ["south", "west"]);
    }

    fn err(text: &str) -> String {
        Snapshot::parse(text, Format::Json).unwrap_err().to_string()
    }

    #[test]
    fn bad_snapshots_name_the_field() {
        let v = |body: &str| format!(r#"{{"vehicles": [{body}]}}"#);
        assert!(
            err(&v(r#"{"id":"a","lane":"s","distance_m":-1,"speed_mps":1}"#))
                .contains("vehicles[0].distance_m = -1")
        );
        assert!(
            err(&v(r#"{"id":"a","lane":"s","distance_m":1,"speed_mps":9}"#))
                .contains("vehicles[0].speed_mps = 9")
        );
        assert!(err(&v(r#"{"id":"a","lane":"s","distance_m":1,"speed_mps":1},{"id":"a","lane":"w","distance_m":1,"speed_mps":1}"#))
            .contains("vehicles[1].id"));
        assert!(
            err(r#"{"params":{"headway":1},"vehicles":[]}"#).contains("unknown field `headway`")
        );
        assert!(
            err(r#"{"params":{"headway_s":-1},"vehicles":[]}"#).contains("params.headway_s = -1")
        );
        assert!(err(r#"{"vehicles":[]}"#).contains("at least one vehicle"));
        assert!(err(&v(r#"{"id":"a","lane":"s","distance_m":1}"#))
            .contains("missing field `speed_mps`"));
        assert!(err(&v(r#"{"id":"a","lane":"s","distance_m":10,"speed_mps":1},{"id":"b","lane":"s","distance_m":12,"speed_mps":1}"#))
            .contains("vehicles[1].distance_m"));
        // JSON has no NaN literal; the parser rejects it rather than panicking.
        assert!(!err(&v(
            r#"{"id":"a","lane":"s","distance_m":NaN,"speed_mps":1}"#
        ))
        .is_empty());
    }
}
