//! The paper's network: a four-arm cross ([`cross_intersection`]).

use nalgebra::Vector2;

use super::{
    EdgeId, NodeId, Point, Polyline, RoadError, RoadNetwork, Route, BOX_HALF_M, LANE_OFFSET_M,
    TOLERANCE_M,
};

/// The paper's network: a four-arm cross centred at the origin (x east,
/// y north), each arm `arm_m` (m) long from the centre, one lane per
/// direction offset [`LANE_OFFSET_M`] to the right of the road's centre line
/// (right-hand traffic).
///
/// Per arm (`north`, `east`, `south`, `west`), nodes `<arm>_in_end` (the
/// arm's far end) and `<arm>_in_stop` (the edge of the central box, at
/// [`BOX_HALF_M`]) bound the inbound edge `<arm>_in`; `<arm>_out_start` and
/// `<arm>_out_end` bound the outbound edge `<arm>_out`; and a straight edge
/// `<arm>_to_<opposite>` crosses the box. Routes: `"southbound"` (north arm
/// in, south arm out) and `"westbound"` (east arm in, west arm out), each
/// `2 * arm_m` long. They cross once, at (−1.75, 1.75): `arm_m − 1.75` along
/// the southbound route and `arm_m + 1.75` along the westbound one.
pub fn cross_intersection(arm_m: f64) -> Result<(RoadNetwork, Vec<Route>), RoadError> {
    if !(arm_m.is_finite() && arm_m > BOX_HALF_M + TOLERANCE_M) {
        return Err(RoadError::ArmTooShort { arm_m });
    }
    // Each arm's outward direction, in order round the compass so that
    // arm `k`'s opposite is arm `k + 2`.
    let arms: [(&str, Vector2<f64>); 4] = [
        ("north", Vector2::new(0.0, 1.0)),
        ("east", Vector2::new(1.0, 0.0)),
        ("south", Vector2::new(0.0, -1.0)),
        ("west", Vector2::new(-1.0, 0.0)),
    ];
    // The lane offset to the right of travel direction `d`.
    let right = |d: Vector2<f64>| Vector2::new(d.y, -d.x) * LANE_OFFSET_M;
    let mut net = RoadNetwork::new();
    let origin = Point::origin();
    // Per arm, the inbound lane's stop node and the outbound lane's start.
    let mut box_ends: Vec<(Anchor, Anchor)> = Vec::with_capacity(arms.len());
    for &(arm, d) in &arms {
        let (inbound, outbound) = (right(-d), right(d));
        let far = origin + d * arm_m;
        let near = origin + d * BOX_HALF_M;
        let in_end = anchor(&mut net, format!("{arm}_in_end"), far + inbound)?;
        let in_stop = anchor(&mut net, format!("{arm}_in_stop"), near + inbound)?;
        let out_start = anchor(&mut net, format!("{arm}_out_start"), near + outbound)?;
        let out_end = anchor(&mut net, format!("{arm}_out_end"), far + outbound)?;
        straight(&mut net, format!("{arm}_in"), in_end, in_stop)?;
        straight(&mut net, format!("{arm}_out"), out_start, out_end)?;
        box_ends.push((in_stop, out_start));
    }
    for (k, &(arm, _)) in arms.iter().enumerate() {
        let opposite = (k + 2) % arms.len();
        let name = format!("{arm}_to_{}", arms[opposite].0);
        straight(&mut net, name, box_ends[k].0, box_ends[opposite].1)?;
    }
    let routes = vec![
        net.route("southbound", &["north_in", "north_to_south", "south_out"])?,
        net.route("westbound", &["east_in", "east_to_west", "west_out"])?,
    ];
    Ok((net, routes))
}

/// A node and its position (m).
type Anchor = (NodeId, Point);

fn anchor(net: &mut RoadNetwork, name: String, position: Point) -> Result<Anchor, RoadError> {
    Ok((net.add_node(name, position)?, position))
}

/// Adds a straight edge.
fn straight(
    net: &mut RoadNetwork,
    name: String,
    from: Anchor,
    to: Anchor,
) -> Result<EdgeId, RoadError> {
    net.add_edge(name, from.0, to.0, Polyline::new(vec![from.1, to.1])?)
}
