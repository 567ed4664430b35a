//! Vehicles whose agent is lost: how the world drives them, and which
//! vehicles are stopped behind them.

use etiquette_common::shield::STOP_MARGIN_M;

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
/// inside it). It stays an obstacle in the separation check throughout.
pub(crate) fn lost_vehicle_accel(v: &Vehicle, p: &etiquette_common::Params) -> f64 {
    let stop = v.state.v * v.state.v / (2.0 * p.b_max_mps2);
    let keep_going = ((p.v_cross_mps - v.state.v) / p.tick_s).clamp(0.0, p.a_max_mps2);
    match v.zones.iter().find(|z| !z.3) {
        Some(&(_, m, _, _)) => {
            // before the stop line of the zone's chain: stop if it can
            let line = if v.state.s < m.entry {
                m.line.min(m.entry)
            } else {
                m.entry
            };
            if v.state.s >= line || v.state.s + stop > line - STOP_MARGIN_M {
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
