//! psac: P-SAC manipulator motion planning (PSO-planned sextic trajectories + soft actor-critic),
//! batched in WGSL compute shaders.
//!
//! The engine, each module above the ones it builds on:
//! - [`model`]: the float64 CPU reference of SPEC.md (kinematics, clearance, trajectory,
//!   fitness, reward). Every kernel is tested against it.
//! - [`config`]: typed TOML configuration with validation, `--set` overrides and derived
//!   sizes; [`error`]: bad input as one type (field, value, rule) and the one exit-code mapping;
//!   [`files`]: reading and writing files safely, and the provenance every output records.
//! - [`problem`]: the scenarios (`problem::scenario`) and the resolved problem (robot,
//!   scenarios drawn once, reward and fitness parameters) that every consumer takes.
//! - [`gpu`]: the wgpu context (adapter choice, read-back, launch planning, the burn ↔ wgpu
//!   buffer bridge) and where work runs ([`Backend`], `gpu::device`), free of domain code.
//! - [`kernels`]: host side of the WGSL kernels in `shaders/` (parameters, bind groups,
//!   dispatch), their assembly with the constants injected from Rust, and the rayon CPU twins.
//! - [`simd`]: the vectorised CPU engine: kinematics, clearance, the fitness and the env step
//!   for 16 items per instruction (AVX-512, AVX2 or portable, chosen at run time).
//! - [`env`](mod@env), [`pso`]: the vectorised environment (its CPU twins, the device env, the
//!   tensor view the learner reads, one driving loop) and the swarms (CPU and device), each
//!   opened once for a [`Backend`].
//! - [`sac`]: soft actor-critic for K members at once, on burn (no wgpu types).
//! - [`run`]: a config resolved once ([`run::Run`]: the problem, the base environment, the
//!   swarm spec, the learner's shape and member) for the modules above to take.
//! - [`train`]: the training loop, checkpoints, metrics, evaluation and exported policies.
//! - [`psac`]: P-SAC's pre-fill (PSO plans and corrective demonstrations into the buffer,
//!   then pre-training).
//! - [`plan`]: PSO plans of one scenario (`plan::swarm`) and the certified planner
//!   (policy, PSO or both, every returned path checked).
//! - [`sweep`]: hyperparameter sweeps as batched learners, and their files.
//! - [`plot`]: the figures.
//!
//! The `psac` program (its commands and their flags) is built on this API and is not part of
//! it. Three short programs in `examples/` show the library in use: plan a scenario with PSO,
//! step 1024 envs, run an exported policy.

#![warn(missing_docs)]

/// The allocator psac's own programs use (the CLI in `main.rs`, the tests, the benches declare
/// it with `#[global_allocator]`; a program that links psac as a library chooses its own): the
/// CPU learner allocates and frees hundreds of tensors per update, and glibc's malloc hands
/// the large ones back to the kernel each time, at a cost in page faults and TLB shootdowns.
pub type Allocator = mimalloc::MiMalloc;

/// Tells mimalloc to keep the memory it frees for reuse instead of handing it back to the
/// kernel after 10 ms (its `purge_delay` = −1; no effect where mimalloc is not the program's
/// allocator): the CPU learner frees and allocates the same tensors every few milliseconds,
/// and each hand-back costs page faults and page clearing when the memory returns. The
/// learner calls it when it starts its threads.
pub fn keep_freed_memory() {
    /// `mi_option_purge_delay` in mimalloc.h (the Rust bindings do not name it).
    const PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;
    // SAFETY: setting an option is thread-safe and takes effect at the next purge.
    unsafe { libmimalloc_sys::mi_option_set(PURGE_DELAY, -1) };
}

pub mod config;
pub mod env;
pub mod error;
pub mod files;
pub mod gpu;
pub mod kernels;
pub mod model;
pub mod plan;
pub mod plot;
pub mod problem;
pub mod psac;
pub mod pso;
pub mod run;
pub mod sac;
pub mod simd;
pub mod sweep;
pub mod train;

pub use config::{Config, ConfigError};
pub use gpu::device::Backend;
