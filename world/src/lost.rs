//! Vehicles whose agent is lost: how the world drives them, and which
//! vehicles are stopped behind them.

use etiquette_common::shield;
use etiquette_common::wire::Lead;

use crate::{Status, Vehicle, STILL_MPS};

/// Which vehicles are stopped behind a lost one: following what each one's
/// range sensor sees ahead (`ahead`, from [`ahead`]), vehicle by vehicle,
/// the chain ends at a lost vehicle at rest. Lost vehicles themselves are
/// not behind one.
///
/// [`ahead`]: crate::sensor::ahead
pub(crate) fn behind_lost(vehicles: &[Vehicle], ahead: &[Option<(f64, usize)>]) -> Vec<bool> {
    (0..vehicles.len())
        .map(|i| {
            if vehicles[i].status != Status::Active {
                return false;
            }
            let mut j = ahead.get(i).copied().flatten().map(|(_, j)| j);
            // at most one step per vehicle: a chain cannot be longer
            for _ in 0..vehicles.len() {
                let Some(l) = j else { return false };
                let lead = &vehicles[l];
                if lead.status == Status::Lost && lead.state.v <= STILL_MPS {
                    return true;
                }
                j = ahead.get(l).copied().flatten().map(|(_, j)| j);
            }
            false
        })
        .collect()
}

/// A vehicle whose agent is gone: brake to a stop before its next conflict
/// zone if it still can; otherwise keep going at no less than the crossing
/// speed, through the zone and on to the end of its route, where it leaves
/// like any other (stopping just past a zone would trap its followers
/// inside it). Either way it never runs into the vehicle its range sensor
/// sees ahead (`lead`), by the agents' own car following
/// ([`shield::follow`]): without it, a lost vehicle at rest just past its
/// line, queued behind a stopped one, drove into it at the crossing speed
/// (`scenarios/grid.toml`: 198 ticks of violation at 0.92 m). It stays an
/// obstacle in the separation check throughout.
pub(crate) fn lost_vehicle_accel(
    v: &Vehicle,
    lead: Option<Lead>,
    p: &etiquette_common::Params,
) -> f64 {
    let u = route_accel(v, p);
    u.min(shield::follow(lead, v.state.v, u, p))
}

/// What the route asks of a lost vehicle: stop before the next zone's line,
/// or, past it, go on through.
fn route_accel(v: &Vehicle, p: &etiquette_common::Params) -> f64 {
    let keep_going = ((p.v_cross_mps - v.state.v) / p.tick_s).clamp(0.0, p.a_max_mps2);
    match v.zones.iter().find(|z| !z.3) {
        Some(&(_, m, _, _)) => {
            // before the stop line of the zone's chain: stop if it can
            let line = if v.state.s < m.entry {
                m.line.min(m.entry)
            } else {
                m.entry
            };
            // (stoppable as the shield judges it: with its margin, or at
            // rest before the line; driven through from rest within the
            // margin, a lost vehicle that others proved stoppable — bound
            // by its turn, or resting there — would break their proofs)
            if v.state.s >= line || !shield::stoppable(line - v.state.s, v.state.v, p) {
                keep_going
            } else {
                -p.b_max_mps2
            }
        }
        None => keep_going,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etiquette_common::dynamics::VehicleState;
    use etiquette_common::VehicleId;

    fn vehicle(id: &str, route: usize, s: f64, v: f64, status: Status) -> Vehicle {
        Vehicle {
            id: VehicleId::new(id),
            route,
            state: VehicleState { s, v, a: 0.0 },
            status,
            cmd: None,
            zones: Vec::new(),
            done_sent: false,
            arrival_s: 0.0,
        }
    }

    /// A lost vehicle driven by [`lost_vehicle_accel`] for `ticks` behind a
    /// leader that drives `lead_u` (m/s²) and starts `gap` m ahead: the
    /// smallest gap seen.
    fn closest(v0: f64, gap: f64, v_lead: f64, lead_u: f64, ticks: usize) -> f64 {
        let p = etiquette_common::Params::default();
        let mut lost = vehicle("lost", 0, 0.0, v0, Status::Lost);
        let mut lead = VehicleState {
            s: gap + p.length_m,
            v: v_lead,
            a: 0.0,
        };
        let mut least = gap;
        for _ in 0..ticks {
            let g = lead.s - p.length_m - lost.state.s;
            let u = lost_vehicle_accel(
                &lost,
                Some(Lead {
                    gap_m: g,
                    v: lead.v,
                }),
                &p,
            );
            lost.state = etiquette_common::dynamics::step(lost.state, u, p.tick_s, &p);
            lead = etiquette_common::dynamics::step(lead, lead_u, p.tick_s, &p);
            least = least.min(lead.s - p.length_m - lost.state.s);
        }
        least
    }

    #[test]
    fn a_lost_vehicle_never_runs_into_the_one_ahead() {
        let p = etiquette_common::Params::default();
        // past every zone (none left), so the route alone says: keep going
        let lost = vehicle("lost", 0, 0.0, 0.0, Status::Lost);
        assert!(lost_vehicle_accel(&lost, None, &p) > 0.0);
        // at rest 2 m behind a stopped vehicle: it stays at rest
        assert!(closest(0.0, p.gap_min_m, 0.0, 0.0, 300) >= p.gap_min_m - 1e-9);
        // fast, behind one braking hard or standing: never within ε
        for (v0, gap, v_lead, u) in [
            (3.0, 10.0, 0.0, 0.0),
            (6.0, 15.0, 6.0, -p.b_max_mps2),
            (3.0, 3.0, 3.0, -p.b_max_mps2),
            (0.0, 2.5, 0.5, 0.0),
        ] {
            let least = closest(v0, gap, v_lead, u, 600);
            assert!(
                least >= p.epsilon_m,
                "{v0} m/s {gap} m behind {v_lead} m/s at {u}: {least} m"
            );
        }
        // behind one that drives away, it follows (it is not stuck)
        let p0 = etiquette_common::Params::default();
        let mut lost = vehicle("lost", 0, 0.0, 0.0, Status::Lost);
        lost.state = etiquette_common::dynamics::step(
            lost.state,
            lost_vehicle_accel(
                &lost,
                Some(Lead {
                    gap_m: 10.0,
                    v: 3.0,
                }),
                &p0,
            ),
            p0.tick_s,
            &p0,
        );
        assert!(lost.state.v > 0.0);
    }

    #[test]
    fn a_lost_vehicle_at_rest_within_its_margin_stays_before_its_line() {
        // at rest 0.15 m before its line — where a late hold leaves a
        // vehicle, and where others prove it stoppable (at rest, bound by
        // its turn) — it is held there; moving and unable to stop with the
        // margin, it goes on through
        let p = etiquette_common::Params::default();
        let member = etiquette_common::consensus::Member {
            route: 0,
            at: 12.0,
            class: 0,
            entry: 10.0,
            exit: 15.0,
            line: 10.0,
            clear: 20.0,
        };
        let mut lost = vehicle("lost", 0, 9.85, 0.0, Status::Lost);
        lost.zones = vec![(0, member, false, false)];
        assert_eq!(route_accel(&lost, &p), -p.b_max_mps2);
        lost.state.v = 1e-6;
        assert_eq!(route_accel(&lost, &p), -p.b_max_mps2);
        lost.state.v = 1.0;
        assert!(route_accel(&lost, &p) >= 0.0);
        // well before its line, moving: it stops
        lost.state.s = 2.0;
        assert_eq!(route_accel(&lost, &p), -p.b_max_mps2);
    }

    #[test]
    fn vehicles_queued_behind_a_lost_one_at_rest_are_behind_it_and_no_others() {
        let mut vehicles = vec![
            vehicle("lost", 0, 20.0, 0.0, Status::Lost),
            vehicle("next", 0, 12.0, 0.0, Status::Active),
            vehicle("third", 0, 5.0, 0.0, Status::Active),
            vehicle("other-road", 1, 15.0, 0.0, Status::Active),
            vehicle("behind-other", 1, 8.0, 0.0, Status::Active),
        ];
        let ahead = [None, Some((2.0, 0)), Some((2.0, 1)), None, Some((2.0, 3))];
        assert_eq!(
            behind_lost(&vehicles, &ahead),
            [false, true, true, false, false]
        );
        // a lost vehicle still driving (through its zone and off) blocks
        // nobody
        vehicles[0].state.v = 2.0;
        assert_eq!(
            behind_lost(&vehicles, &ahead),
            [false, false, false, false, false]
        );
    }
}
