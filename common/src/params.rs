//! The model's parameters.
//!
//! One `Copy + Default` struct, in the spirit of rapier's
//! `IntegrationParameters`: every field documents its unit and why its
//! default is what it is. Scenario files and `solve` snapshots override
//! fields by name; [`Params::validate`] checks every field against its
//! allowed range and names the offending one.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Parameters of the vehicles, the conflict zones and the solver.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Vehicle length `L` (m). 4.5 m: a mid-size passenger car.
    pub length_m: f64,
    /// Vehicle width `W` (m). 1.8 m: a mid-size passenger car.
    pub width_m: f64,
    /// Separation margin `ε` (m): the footprints of two vehicles must stay at
    /// least this far apart at every tick. 1 m: the paper's safety distance.
    pub epsilon_m: f64,
    /// Conflict-zone half-width `z` (m): half the box two crossing lanes
    /// share (about 3.8 m for two 3.5 m lanes and a vehicle's width) plus
    /// `ε`. 4.8 m.
    pub zone_half_m: f64,
    /// Time headway `h` (s) between one vehicle leaving a conflict zone and
    /// the next one entering it. 1.5 s: a common comfortable gap.
    pub headway_s: f64,
    /// Same-lane headway `h_f` (s): a follower enters and leaves at least
    /// this long after its leader. 1.5 s, as `h`.
    pub follow_headway_s: f64,
    /// Minimum bumper-to-bumper gap (m) a follower keeps behind its leader
    /// at every instant of its plan. 2 m: twice `ε`, the usual standstill
    /// gap of car-following models.
    pub gap_min_m: f64,
    /// Minimum crossing speed `v_c` (m/s): vehicles cross a zone at a
    /// constant speed of at least this, so that they clear it promptly.
    /// 3 m/s, the paper's mean initial speed.
    pub v_cross_mps: f64,
    /// Speed limit `v_max` (m/s). 8 m/s (~29 km/h), an urban junction.
    pub v_max_mps: f64,
    /// Maximum acceleration `a_max` (m/s²). 3.5 m/s²: brisk for a car.
    pub a_max_mps2: f64,
    /// Comfortable deceleration `b_comf` (m/s²) that plans may use.
    /// 3 m/s²: the usual comfort limit.
    pub b_comf_mps2: f64,
    /// Maximum deceleration `b_max` (m/s²) the safety shield may use.
    /// 6 m/s²: a firm emergency stop on dry asphalt.
    pub b_max_mps2: f64,
    /// Slack `ξ` (√(m²/s³), the unit of a cost term): positive is
    /// aggressive, negative defensive. 0: the paper's neutral driver.
    pub xi: f64,
    /// Lockstep tick (s). 0.1 s: 10 Hz, a typical vehicle control rate.
    pub tick_s: f64,
    /// Distance quantum (m) the solver rounds its inputs to, so agents with
    /// the same observations compute the same order to the bit. 0.1 m.
    pub distance_quantum_m: f64,
    /// Speed quantum (m/s) the solver rounds its inputs to. 0.05 m/s.
    pub speed_quantum_mps: f64,
    /// Cost quantum: each vehicle's cost term is rounded to a multiple of
    /// this before costs are summed and compared, so sums are exact and ties
    /// are real ties. 1e-6.
    pub cost_quantum: f64,
    /// Entry-time grid (s): an entry time that an order delays is rounded up
    /// to a multiple of this, and a plan that is not feasible at its
    /// required time is searched for on this grid. 0.05 s, half a tick.
    pub entry_time_quantum_s: f64,
    /// How far beyond its free entry time (s) the planner searches for a
    /// feasible entry before it declares an order infeasible. 120 s.
    pub entry_search_horizon_s: f64,
    /// Max-wait rule (s): a vehicle that entered the network this long ago
    /// and has not crossed yet goes before every uncommitted vehicle that
    /// entered after it. 120 s bounds the least-action order's unfairness
    /// (stopped cars yield for free) as a backstop against starvation; a
    /// shorter one turns least action into first-come-first-served
    /// whenever the junction is congested.
    pub max_wait_s: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            length_m: 4.5,
            width_m: 1.8,
            epsilon_m: 1.0,
            zone_half_m: 4.8,
            headway_s: 1.5,
            follow_headway_s: 1.5,
            gap_min_m: 2.0,
            v_cross_mps: 3.0,
            v_max_mps: 8.0,
            a_max_mps2: 3.5,
            b_comf_mps2: 3.0,
            b_max_mps2: 6.0,
            xi: 0.0,
            tick_s: 0.1,
            distance_quantum_m: 0.1,
            speed_quantum_mps: 0.05,
            cost_quantum: 1e-6,
            entry_time_quantum_s: 0.05,
            entry_search_horizon_s: 120.0,
            max_wait_s: 120.0,
        }
    }
}

/// A parameter outside its allowed range.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamError {
    /// The field's name, as written in a scenario or snapshot.
    pub field: &'static str,
    /// The rejected value.
    pub value: f64,
    /// The allowed range, in words.
    pub allowed: &'static str,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "params.{} = {} is out of range: allowed {}",
            self.field, self.value, self.allowed
        )
    }
}

impl std::error::Error for ParamError {}

impl Params {
    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = "a finite number > 0";
        let non_negative = "a finite number >= 0";
        let checks: [(&'static str, f64, bool, &'static str); 20] = [
            (
                "max_wait_s",
                self.max_wait_s,
                self.max_wait_s > 0.0,
                positive,
            ),
            ("length_m", self.length_m, self.length_m > 0.0, positive),
            ("width_m", self.width_m, self.width_m > 0.0, positive),
            (
                "epsilon_m",
                self.epsilon_m,
                self.epsilon_m >= 0.0,
                non_negative,
            ),
            (
                "zone_half_m",
                self.zone_half_m,
                self.zone_half_m > 0.0,
                positive,
            ),
            (
                "headway_s",
                self.headway_s,
                self.headway_s >= 0.0,
                non_negative,
            ),
            (
                "follow_headway_s",
                self.follow_headway_s,
                self.follow_headway_s >= 0.0,
                non_negative,
            ),
            (
                "gap_min_m",
                self.gap_min_m,
                self.gap_min_m >= 0.0,
                non_negative,
            ),
            ("v_max_mps", self.v_max_mps, self.v_max_mps > 0.0, positive),
            (
                "v_cross_mps",
                self.v_cross_mps,
                self.v_cross_mps > 0.0 && self.v_cross_mps <= self.v_max_mps,
                "a finite number in (0, v_max_mps]",
            ),
            (
                "a_max_mps2",
                self.a_max_mps2,
                self.a_max_mps2 > 0.0,
                positive,
            ),
            (
                "b_comf_mps2",
                self.b_comf_mps2,
                self.b_comf_mps2 > 0.0,
                positive,
            ),
            (
                "b_max_mps2",
                self.b_max_mps2,
                self.b_max_mps2 >= self.b_comf_mps2,
                "a finite number >= b_comf_mps2",
            ),
            ("xi", self.xi, true, "a finite number"),
            ("tick_s", self.tick_s, self.tick_s > 0.0, positive),
            (
                "distance_quantum_m",
                self.distance_quantum_m,
                self.distance_quantum_m > 0.0,
                positive,
            ),
            (
                "speed_quantum_mps",
                self.speed_quantum_mps,
                self.speed_quantum_mps > 0.0,
                positive,
            ),
            (
                "cost_quantum",
                self.cost_quantum,
                self.cost_quantum > 0.0,
                positive,
            ),
            (
                "entry_time_quantum_s",
                self.entry_time_quantum_s,
                self.entry_time_quantum_s > 0.0,
                positive,
            ),
            (
                "entry_search_horizon_s",
                self.entry_search_horizon_s,
                self.entry_search_horizon_s > 0.0 && self.entry_search_horizon_s <= 3600.0,
                "a finite number in (0, 3600]",
            ),
        ];
        for (field, value, ok, allowed) in checks {
            if !value.is_finite() || !ok {
                return Err(ParamError {
                    field,
                    value,
                    allowed,
                });
            }
        }
        Ok(())
    }

    /// Length (m) of route, measured at the vehicle's front, over which a
    /// vehicle occupies a conflict zone: `2z + L`.
    pub fn occupancy_m(&self) -> f64 {
        2.0 * self.zone_half_m + self.length_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert_eq!(Params::default().validate(), Ok(()));
    }

    #[test]
    fn bad_fields_are_named() {
        let p = Params {
            v_cross_mps: 9.0,
            ..Params::default()
        };
        assert_eq!(p.validate().map_err(|e| e.field), Err("v_cross_mps"));
        let p = Params {
            headway_s: f64::NAN,
            ..Params::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "headway_s");
        assert!(e.to_string().contains("headway_s"));
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let e = serde_json::from_str::<Params>(r#"{"headway": 1.0}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `headway`"), "{e}");
        let p: Params = serde_json::from_str(r#"{"headway_s": 2.0}"#).unwrap();
        assert_eq!(p.headway_s, 2.0);
        assert_eq!(p.length_m, 4.5);
    }
}
