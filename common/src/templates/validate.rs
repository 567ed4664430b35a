//! The checks of the templates' parameters and their errors.

use std::fmt::Display;

use crate::road::RoadError;

use super::{LENGTH_MAX_M, MIN_APPROACH_M};

/// A parameter error.
pub(super) fn param(field: &str, value: impl Display, allowed: String) -> RoadError {
    RoadError::Parameter {
        field: field.to_owned(),
        value: value.to_string(),
        allowed,
    }
}

/// Checks that `value` is finite and in `[lo, hi]`; `why` follows the
/// range in the error.
pub(super) fn range(field: &str, value: f64, lo: f64, hi: f64, why: &str) -> Result<(), RoadError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(param(field, value, format!("[{lo}, {hi}]{why}")))
    }
}

/// Checks that a count is in `[lo, hi]`.
pub(super) fn count(field: &str, value: usize, lo: usize, hi: usize) -> Result<(), RoadError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(param(field, value, format!("[{lo}, {hi}]")))
    }
}

/// Checks `arm_m` against the farthest point (m from the centre) its
/// approach must reach before the junction: [`MIN_APPROACH_M`] beyond it.
pub(super) fn arm_length(arm_m: f64, reach_m: f64) -> Result<(), RoadError> {
    // Rounded up to the centimetre, so the range reads well and a value
    // typed from it passes.
    let lo = ((reach_m + MIN_APPROACH_M) * 100.0).ceil() / 100.0;
    let why = format!(
        " (the approach reaches {reach_m:.2} m from the centre and must be at least \
         {MIN_APPROACH_M} m long)"
    );
    range("arm_m", arm_m, lo, LENGTH_MAX_M, &why)
}
