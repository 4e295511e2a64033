//! The learner's configuration glue: what the [`Config`] says of the SAC types (the shape,
//! the member, the replay capacity, P-SAC's online guidance).

use super::{Guide, Member, SacShape};
use crate::config::Config;
use crate::model::JOINTS;
use crate::model::OBS;

/// The learner's shape from the config. The networks' input features are a fixed invertible
/// linear map of the observed values: `q`, the last step `(q − q_l)/α_s`, the goal error
/// `q_g − q`, and the distances `d`, `d_l` times `sac.distance_scale` (and the extended
/// observation's wire vectors times `sac.distance_scale`, when observed).
pub fn sac_shape(config: &Config) -> SacShape {
    let a = &config.sac;
    let j = JOINTS;
    let w = config.env.observation.width();
    let mut m = vec![0.0f32; w * w];
    let mut put = |row: usize, col: usize, v: f64| m[row * w + col] += v as f32;
    let inv_step = 1.0 / config.env.step_size;
    for i in 0..j {
        put(i, i, 1.0); // q
        put(i, j + i, inv_step); // (q − q_l)/α_s
        put(j + i, j + i, -inv_step);
        put(2 * j + i, 2 * j + i, 1.0); // q_g − q
        put(i, 2 * j + i, -1.0);
        put(3 * j + i, 3 * j + i, a.distance_scale); // d
        put(4 * j + i, 4 * j + i, a.distance_scale); // d_l
    }
    for r in OBS..w {
        put(r, r, a.distance_scale); // the wire vectors (cm, like d)
    }
    SacShape {
        obs_width: w,
        hidden: a.hidden.clone(),
        batch_size: a.batch_size,
        log_std_min: a.log_std_min,
        log_std_max: a.log_std_max,
        input_map: m,
        critic_layer_norm: a.critic_layer_norm,
        wire_range: (a.wire_feature_range > 0.0).then_some(a.wire_feature_range as f32),
        clearance: a.clearance_feature.then(|| {
            let threshold = config.robot.link_radius
                + config.scenario.wire_radius
                + config.scenario.safety_margin;
            (threshold as f32, CLEARANCE_CAP as f32)
        }),
    }
}

/// The clearance feature (`sac.clearance_feature`) is clipped to this many cm above the
/// collision threshold.
pub const CLEARANCE_CAP: f64 = 5.0;

/// The single member the config describes.
pub fn member(config: &Config) -> Member {
    let a = &config.sac;
    Member {
        seed: config.run.seed,
        gamma: a.gamma,
        tau: a.tau,
        actor_lr: a.actor_lr,
        critic_lr: a.critic_lr,
        alpha_lr: a.alpha_lr,
        initial_alpha: a.initial_alpha,
        target_entropy: a.target_entropy,
    }
}

/// Replay rows per member: the configured capacity, or less when the whole run (plus any
/// pre-filled dataset) needs less.
pub fn replay_capacity(config: &Config, prefill: usize) -> usize {
    let run = config.run.env_steps + config.env.num_envs + prefill;
    config.sac.buffer_size.min(run).max(config.sac.batch_size)
}

/// Behaviour-cloning targets are clipped to ±this, inside the range of a tanh policy.
pub const BC_CLIP: f64 = 0.97;

/// How an online P-SAC step uses D1 after `online_steps` env steps (per member).
pub fn online_guide(config: &Config, online_steps: u64) -> Guide {
    let p = &config.psac;
    let decay = if p.bc_decay_steps == 0 {
        1.0
    } else {
        (1.0 - online_steps as f64 / p.bc_decay_steps as f64).max(0.0)
    };
    Guide {
        demos: config.demo_rows(),
        floor: None,
        bc_weight: p.bc_weight * decay,
        q_filter: p.q_filter,
        bc_clip: BC_CLIP,
        bc_only: false,
        freeze_alpha: false,
    }
}
