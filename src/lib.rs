//! psac: P-SAC manipulator motion planning (PSO-planned sextic trajectories + soft actor-critic),
//! batched in WGSL compute shaders.
//!
//! The engine's core, at the top level, each module above the ones it builds on:
//! - [`model`]: the float64 CPU reference of SPEC.md (kinematics, clearance, trajectory,
//!   fitness, reward). Every kernel is tested against it.
//! - [`config`]: typed TOML configuration with validation, `--set` overrides and derived
//!   sizes; [`error`]: bad input as one type (field, value, rule) and the one exit-code mapping.
//! - [`scenario`], [`problem`]: the scenarios, and the resolved problem (robot, scenarios drawn
//!   once, reward and fitness parameters) that every consumer takes.
//! - [`gpu`]: the wgpu context (adapter choice, read-back, launch planning, the burn ↔ wgpu
//!   buffer bridge), free of domain code; [`device`]: where work runs (`Device`, `Backend`).
//! - [`kernels`]: host side of the WGSL kernels in `shaders/`, and their assembly with the
//!   constants injected from Rust (`kernels::shader`).
//! - [`cpu`], [`rng`]: the rayon CPU twins of the kernels; the counter-based random numbers
//!   shared with WGSL.
//! - [`simd`]: the vectorised CPU engine: kinematics, clearance, the fitness and the env step
//!   for 16 items per instruction (AVX-512, AVX2 or portable, chosen at run time).
//! - [`env`](mod@env), [`pso`]: the vectorised environment (its CPU twin, the device env, the tensor
//!   view the learner reads, one driving loop) and the swarm.
//! - [`planner`], [`plot`]: PSO plans and their waypoints; figures.
//! - [`sac`]: soft actor-critic for K members at once, on burn (no wgpu types).
//! - [`train`]: the training loop, checkpoints, metrics and evaluation.
//! - [`psac`]: P-SAC's pre-fill (PSO plans into the buffer, then pre-training).
//!
//! The application above it:
//! - [`app`]: the commands' bodies, the arguments they take (`app::args`) and what only they
//!   use: fixed-policy rollouts, the `psac model` JSON-lines interface, `psac compare`,
//!   `psac sweep` and `psac bench`.
//! - [`cli`]: the command line (the commands and their flags, the dispatch to [`app`]).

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

// The binary's commands and flags: their fields are documented by their `--help` text.
#[allow(missing_docs)]
pub mod app;
#[allow(missing_docs)]
pub mod cli;
pub mod config;
pub mod cpu;
pub mod device;
pub mod env;
pub mod error;
pub mod files;
pub mod gpu;
pub mod kernels;
pub mod model;
pub mod plan;
pub mod planner;
pub mod plot;
pub mod problem;
pub mod provenance;
pub mod psac;
pub mod pso;
pub mod rng;
pub mod sac;
pub mod scenario;
pub mod simd;
pub mod train;

pub use config::{Config, ConfigError};
