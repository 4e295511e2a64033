//! A plan request as JSON (`psac plan --scenario`, `psac plan --serve`, the Python front's
//! `psac.plan`): `{"start": [6], "goal": [6], "wires": [...], "method": "hybrid"}`, every key
//! optional (the config's start, goal and wires, and `planner.method`); a wire is
//! `{"from": [x, y, z], "to": [x, y, z], "radius": r}` (radius optional:
//! `scenario.wire_radius`) or `[[x, y, z], [x, y, z]]`. The answer is the [`Plan`] with
//! `"planned": true`, or the [`Unplanned`] with `"planned": false`.

use super::{actor::HostActor, Plan, Planner, Unplanned};
use crate::config::{Config, PlanMethod};
use crate::model::{Wire, JOINTS};
use crate::problem::scenario::Scenario;
use serde::Deserialize;
use serde_json::{json, Value};
use std::path::Path;

/// A wire as input.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum WireIn {
    /// `{"from", "to", "radius"}`.
    Object(WireObject),
    /// `[from, to]`.
    Pair([[f64; 3]; 2]),
}

/// A wire as an object (`{"from", "to", "radius"}`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireObject {
    /// One end (cm).
    pub from: [f64; 3],
    /// The other end (cm).
    pub to: [f64; 3],
    /// The radius (cm; default `scenario.wire_radius`).
    pub radius: Option<f64>,
}

/// A scenario as input (every key optional).
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ScenarioIn {
    /// Start (rad).
    pub start: Option<[f64; JOINTS]>,
    /// Goal (rad).
    pub goal: Option<[f64; JOINTS]>,
    /// Wires.
    pub wires: Option<Vec<WireIn>>,
    /// Method.
    pub method: Option<PlanMethod>,
}

/// The wires of `ws`, radii defaulting to `scenario.wire_radius`.
pub fn wires_of(config: &Config, ws: Vec<WireIn>) -> Vec<Wire> {
    ws.into_iter()
        .map(|w| match w {
            WireIn::Object(o) => Wire {
                from: o.from,
                to: o.to,
                radius: o.radius.unwrap_or(config.scenario.wire_radius),
            },
            WireIn::Pair([from, to]) => Wire {
                from,
                to,
                radius: config.scenario.wire_radius,
            },
        })
        .collect()
}

impl ScenarioIn {
    /// The scenario (the config's where a key is absent) and the method.
    pub fn resolve(self, config: &Config) -> (Scenario, PlanMethod) {
        let s = Scenario {
            start: self.start.unwrap_or_else(|| config.start()),
            goal: self.goal.unwrap_or_else(|| config.goal()),
            wires: match self.wires {
                Some(ws) => wires_of(config, ws),
                None => config.wires(),
            },
        };
        (s, self.method.unwrap_or(config.planner.method))
    }
}

/// A planner for `config` with the exported policy `policy` (if any), set to observe what the
/// policy observes.
pub fn planner_for(
    config: &Config,
    policy: Option<&Path>,
) -> Result<Planner, crate::train::TrainError> {
    match policy {
        Some(file) => {
            let (config, sac) = crate::train::policy::load_for(file, config)?;
            Ok(Planner::new(&config, Some(HostActor::of(&sac)))?)
        }
        None => Ok(Planner::new(config, None)?),
    }
}

/// A plan or its absence as one JSON object.
pub fn plan_json(r: &Result<Plan, Unplanned>) -> Value {
    let (v, planned) = match r {
        Ok(p) => (serde_json::to_value(p), true),
        Err(u) => (serde_json::to_value(u), false),
    };
    let mut v = v.unwrap_or_else(|e| json!({ "error": e.to_string() }));
    if let Value::Object(m) = &mut v {
        m.insert("planned".into(), Value::Bool(planned));
    }
    v
}

/// One line of `psac plan --serve`: its plan, or an error object.
pub fn serve_line(planner: &Planner, line: &str) -> Value {
    let input: ScenarioIn = match serde_json::from_str(line) {
        Ok(v) => v,
        Err(e) => return json!({ "error": format!("malformed input: {e}") }),
    };
    let (s, method) = input.resolve(planner.config());
    match planner.plan(&s, method) {
        Ok(r) => plan_json(&r),
        Err(e) => json!({ "error": e.to_string() }),
    }
}
