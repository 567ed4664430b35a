//! The double integrator and its exact step.
//!
//! A vehicle's state along its route is `(s, v)`; its control is the
//! acceleration `u`, held constant over a tick. [`step`] integrates one tick
//! exactly, clamping the commanded `u` to `[−b_max, a_max]` and stopping the
//! integration at the instant the speed reaches 0 or `v_max` (the vehicle
//! neither reverses nor exceeds the limit), so the world's plant never
//! drifts from the closed form.

use serde::{Deserialize, Serialize};

use crate::Params;

/// A vehicle's longitudinal state.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct VehicleState {
    /// Route distance (m) of the vehicle's front.
    pub s: f64,
    /// Speed (m/s), in `[0, v_max]`.
    pub v: f64,
    /// Acceleration (m/s²) applied over the last tick, after clamping.
    pub a: f64,
}

/// Integrates one tick of `dt` seconds under the commanded acceleration
/// `u_cmd` (m/s²). A non-finite command is treated as a full stop request
/// (`−b_max`): the plant never takes NaN from a controller.
pub fn step(state: VehicleState, u_cmd: f64, dt: f64, params: &Params) -> VehicleState {
    let u = if u_cmd.is_finite() {
        u_cmd.clamp(-params.b_max_mps2, params.a_max_mps2)
    } else {
        -params.b_max_mps2
    };
    let v0 = state.v.clamp(0.0, params.v_max_mps);
    // Time until the speed saturates at 0 or v_max under u.
    let t_sat = if u < 0.0 {
        v0 / -u
    } else if u > 0.0 {
        (params.v_max_mps - v0) / u
    } else {
        f64::INFINITY
    };
    let t1 = t_sat.min(dt);
    let v1 = (v0 + u * t1).clamp(0.0, params.v_max_mps);
    let s1 = state.s + v0 * t1 + 0.5 * u * t1 * t1 + v1 * (dt - t1);
    // The mean acceleration over the tick is what was really applied.
    VehicleState {
        s: s1,
        v: v1,
        a: (v1 - v0) / dt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_acceleration_is_exact() {
        let p = Params::default();
        let s = step(
            VehicleState {
                s: 1.0,
                v: 2.0,
                a: 0.0,
            },
            1.0,
            0.5,
            &p,
        );
        assert!((s.s - (1.0 + 1.0 + 0.125)).abs() < 1e-12);
        assert!((s.v - 2.5).abs() < 1e-12);
    }

    #[test]
    fn braking_stops_at_zero_and_never_reverses() {
        let p = Params::default();
        let s = step(
            VehicleState {
                s: 0.0,
                v: 1.0,
                a: 0.0,
            },
            -100.0,
            1.0,
            &p,
        );
        // clamped to b_max = 6: stops after 1/6 s having travelled 1/12 m
        assert_eq!(s.v, 0.0);
        assert!((s.s - 1.0 / 12.0).abs() < 1e-12);
    }

    #[test]
    fn speed_limit_holds_and_nan_brakes() {
        let p = Params::default();
        let s = step(
            VehicleState {
                s: 0.0,
                v: 7.9,
                a: 0.0,
            },
            3.0,
            1.0,
            &p,
        );
        assert_eq!(s.v, p.v_max_mps);
        let s = step(
            VehicleState {
                s: 0.0,
                v: 3.0,
                a: 0.0,
            },
            f64::NAN,
            0.1,
            &p,
        );
        assert!((s.v - (3.0 - 0.6)).abs() < 1e-12);
    }
}
