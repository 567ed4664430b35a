//! Reading, parsing and validating a scenario, and building its network.

use std::path::Path;

use crate::road::{RoadError, RoadLayout, RoadNetwork, Route};

use super::{Scenario, ScenarioError, DRAIN_MAX_S, DURATION_MAX_S, NAME_MAX_LEN, RATE_MAX_VEH_H};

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

        self.drivers
            .validate(self.params.xi)
            .map_err(|e| field(e.field, e.value, e.allowed))?;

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
}
