//! The input lines of `psac model`, one type per op, and how a line resolves against the
//! config (its wire, start and goal overrides); the `fitness` output.

use super::check::duration;
use psac::config::Config;
use psac::model::{self, Wire, JOINTS};
use serde::{Deserialize, Serialize};

/// A wire on an input line: two end points; its radius is the config's `scenario.wire_radius`.
pub(super) type WireIn = [[f64; 3]; 2];

/// `fk` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FkIn {
    /// Joint configuration (rad).
    pub q: [f64; JOINTS],
}

/// `segdist` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegdistIn {
    /// First segment start.
    pub p1: [f64; 3],
    /// First segment end.
    pub q1: [f64; 3],
    /// Second segment start.
    pub p2: [f64; 3],
    /// Second segment end.
    pub q2: [f64; 3],
}

/// `sextic` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub(super) struct SexticIn {
    pub(super) theta0: f64,
    pub(super) dtheta0: f64,
    pub(super) ddtheta0: f64,
    pub(super) thetaT: f64,
    pub(super) dthetaT: f64,
    pub(super) ddthetaT: f64,
    pub(super) a6: f64,
    pub(super) T: f64,
    pub(super) t: Vec<f64>,
}

/// `fitness` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitnessIn {
    /// `(a_6^1..a_6^6, T)`.
    pub x: [f64; JOINTS + 1],
    /// Overrides the config's start.
    pub q_s: Option<[f64; JOINTS]>,
    /// Overrides the config's goal.
    pub q_g: Option<[f64; JOINTS]>,
    /// Overrides the config's wires.
    pub wires: Option<Vec<WireIn>>,
}

/// `reward` input.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardIn {
    /// Previous configuration.
    pub q_l: [f64; JOINTS],
    /// Current configuration.
    pub q: [f64; JOINTS],
    /// Overrides the config's goal.
    pub q_g: Option<[f64; JOINTS]>,
    /// Overrides the config's wires.
    pub wires: Option<Vec<WireIn>>,
}

/// `fitness` output.
#[derive(Debug, Serialize)]
pub struct FitnessOut {
    /// 0 or 1.
    pub f_ob: u32,
    /// Δθ per joint.
    pub dtheta: [f64; JOINTS],
    /// Σ Δθ.
    pub sum_dtheta: f64,
    /// ΔL.
    #[serde(rename = "dL")]
    pub d_l: f64,
    /// eq. 10.
    pub f: f64,
    /// Minimum of distance − threshold; `null` with no wires.
    pub min_clearance: f64,
}

impl From<model::FitnessResult<f64>> for FitnessOut {
    fn from(r: model::FitnessResult<f64>) -> Self {
        FitnessOut {
            f_ob: r.f_ob,
            dtheta: r.dtheta,
            sum_dtheta: r.sum_dtheta,
            d_l: r.path_length,
            f: r.f,
            min_clearance: r.min_clearance,
        }
    }
}

/// Parses one input line as `T`, with a message that says what was expected.
pub fn parse_line<T: for<'de> Deserialize<'de>>(line: &str) -> Result<T, String> {
    if line.trim().is_empty() {
        return Err("empty line: expected one JSON object".into());
    }
    serde_json::from_str(line).map_err(|e| format!("malformed input: {e}"))
}

/// Resolves a line's wire override against the config (radius from `scenario.wire_radius`).
pub fn line_wires(config: &Config, wires: &Option<Vec<WireIn>>) -> Result<Vec<Wire>, String> {
    match wires {
        None => Ok(config.wires()),
        Some(ws) => {
            for (k, [from, to]) in ws.iter().enumerate() {
                super::check::coordinates(&format!("wires[{k}].from"), from)?;
                super::check::coordinates(&format!("wires[{k}].to"), to)?;
            }
            Ok(ws
                .iter()
                .map(|[from, to]| Wire {
                    from: *from,
                    to: *to,
                    radius: config.scenario.wire_radius,
                })
                .collect())
        }
    }
}

/// Fitness parameters for one line: the config's, with the line's overrides.
pub fn line_fitness_params(
    config: &Config,
    input: &FitnessIn,
) -> Result<model::FitnessParams, String> {
    duration("x[6] = T", input.x[JOINTS], false)?;
    let mut p = config.fitness_params();
    if let Some(q) = input.q_s {
        p.start = q;
    }
    if let Some(q) = input.q_g {
        p.goal = q;
    }
    p.wires = line_wires(config, &input.wires)?;
    Ok(p)
}
