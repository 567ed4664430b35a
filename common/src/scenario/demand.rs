//! The seeded demand draw ([`Scenario::draw_demand`]).

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Exp1, StandardNormal};

use crate::VehicleId;

use super::{Arrival, FlowSpec, Scenario, DURATION_MAX_S, SPEED_MAX_REJECTIONS};

impl Scenario {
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
