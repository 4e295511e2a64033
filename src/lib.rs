//! psac: P-SAC manipulator motion planning (PSO-planned sextic trajectories + soft actor-critic),
//! batched in WGSL compute shaders.
//!
//! - [`model`]: the float64 CPU reference of SPEC.md (kinematics, clearance, trajectory,
//!   fitness, reward). Every kernel is tested against it.
//! - [`config`]: typed TOML configuration with validation and `--set` overrides.
//! - [`jsonl`]: the `psac model` JSON-lines interface.
//! - [`gpu`]: the device context (adapter choice, read-back, shader assembly).
//! - [`kernels`]: host side of the WGSL kernels in `shaders/`.
//! - [`sac`]: soft actor-critic for K members at once, on burn (no wgpu types).
//! - [`train`]: the training loop, checkpoints, metrics and evaluation.
//! - [`cli`]: the command-line front end.

/// mimalloc for every binary that links psac (the CLI, the tests, the benches): the CPU
/// learner allocates and frees hundreds of tensors per update, and glibc's malloc hands the
/// large ones back to the kernel each time (page faults and TLB shootdowns were ~15% of an
/// update's CPU time).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

pub mod bench;
pub mod cli;
pub mod compare;
pub mod config;
pub mod cpu;
pub mod env;
pub mod gpu;
pub mod jsonl;
pub mod kernels;
pub mod model;
pub mod planner;
pub mod plot;
pub mod psac;
pub mod pso;
pub mod rng;
pub mod rollout;
pub mod sac;
pub mod scenario;
pub mod sweep;
pub mod train;

pub use config::{Config, ConfigError};
