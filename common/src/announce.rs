//! The control group's rule (`--policy announce`): least action with its
//! decisions said out loud.
//!
//! Every agent computes least action's order exactly as in the default
//! policy, and also publishes it ([`crate::wire::Announce`]). It gives up
//! its last chance to stop before a zone only when every coupled vehicle of
//! another class there has announced an order that places the two of them
//! as its own does ([`agrees`]). So explicit agreement is required, not
//! assumed: the difference between a run of this policy and a least-action
//! run of the same seed is exactly what saying the decision buys or costs.

use crate::VehicleId;

/// Whether `them`, whose latest announced order at the zone is `theirs`
/// (`None`: nothing heard), places itself and `me` as `mine` does.
///
/// - Both in `theirs`: their relative place must be the same as in `mine`.
/// - `me` missing from `theirs`: `them` does not wait for `me`, so it
///   agrees only if `mine` also has `them` first.
/// - Nothing heard: `them` may not know of `me` at all, which agrees in
///   the same case only.
///
/// `mine` must contain both; if it does not, there is nothing to agree on
/// and the answer is `true`.
pub fn agrees(
    mine: &[VehicleId],
    theirs: Option<&[VehicleId]>,
    me: &VehicleId,
    them: &VehicleId,
) -> bool {
    let place = |order: &[VehicleId], id: &VehicleId| order.iter().position(|x| x == id);
    let (Some(my_me), Some(my_them)) = (place(mine, me), place(mine, them)) else {
        return true;
    };
    let them_first = my_them < my_me;
    match theirs.map(|t| (place(t, me), place(t, them))) {
        Some((Some(a), Some(b))) => (b < a) == them_first,
        _ => them_first,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids(xs: &[&str]) -> Vec<VehicleId> {
        xs.iter().map(|x| (*x).into()).collect()
    }

    #[test]
    fn the_same_relative_place_agrees_whatever_else_the_orders_hold() {
        let (a, b) = (VehicleId::from("a"), VehicleId::from("b"));
        let mine = ids(&["a", "c", "b"]);
        assert!(agrees(&mine, Some(&ids(&["d", "a", "b"])), &a, &b));
        assert!(!agrees(&mine, Some(&ids(&["b", "a"])), &a, &b));
        // from b's side: b is second in a's order
        assert!(agrees(&mine, Some(&ids(&["a", "b"])), &b, &a));
    }

    #[test]
    fn silence_or_an_order_without_me_agrees_only_when_they_go_first() {
        let (a, b) = (VehicleId::from("a"), VehicleId::from("b"));
        // a is first in its own order: b must have said so
        assert!(!agrees(&ids(&["a", "b"]), None, &a, &b));
        assert!(!agrees(&ids(&["a", "b"]), Some(&ids(&["b", "c"])), &a, &b));
        // b is first in a's order: b not waiting for a is what a expects
        assert!(agrees(&ids(&["b", "a"]), None, &a, &b));
        assert!(agrees(&ids(&["b", "a"]), Some(&ids(&["b"])), &a, &b));
    }

    #[test]
    fn an_order_without_both_has_nothing_to_agree_on() {
        let (a, b) = (VehicleId::from("a"), VehicleId::from("b"));
        assert!(agrees(&ids(&["a"]), None, &a, &b));
    }
}
