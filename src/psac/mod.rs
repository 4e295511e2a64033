//! P-SAC's model-driven steps (SPEC §7, the paper's Algorithm 2), and what makes them work:
//!
//! 1. PSO plans every scenario of the run (one swarm per scenario, all at once; `psac.plans`
//!    swarms with their own seeds, planned with `psac.plan_margin` cm of clearance);
//! 2. each plan is resampled into waypoints whose per-joint increment never exceeds
//!    `psac.demo_action_max · α_s`, and the environment's own step and reward turn consecutive
//!    waypoints into transitions `(s, a = (q_{k+1} − q_k)/α_s, r, s', terminated)`; around each
//!    plan that reaches the goal collision-free, corrective demonstrations start from perturbed
//!    waypoints and steer back onto it ([`corrective_demos`], kept only when they succeed).
//!    That is the dataset D1, with its Monte-Carlo return-to-go. D1 (kept in a protected
//!    region when `psac.keep_dataset`) plus `psac.random_transitions` random-action
//!    transitions fill the replay buffer, and the agent takes `psac.pretrain_steps` gradient
//!    steps on it (behaviour cloning for the actor with `psac.pretrain_bc`);
//! 3. online SAC as D-SAC (the trainer), D1 still in the buffer and, with `psac.demo_ratio`,
//!    in every minibatch (`run::Run::online_guide`: BC term, MC floor).
//!
//! With `configs/psac-paper.toml` (one plan, no corrective demonstrations, uniform sampling,
//! plain SAC pre-training) it is the paper's algorithm exactly.

mod corrective;
mod dataset;
mod prefill;

pub use corrective::{corrective_demos, nearest_waypoint, steer, Corrective};
pub use dataset::{
    plan_transitions, random_transitions, returns_to_go, HostTransitions, PlanDataset,
};
pub use prefill::{
    critic_loss_chunked, critic_loss_on, open_run, Prefill, PrefillReport, LOSS_CHUNK,
};
