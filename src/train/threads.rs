//! `run.threads` (`--threads N`): how many CPU threads a command's parallel work uses. Rayon's
//! global pool (the env, the swarms, the vectorised engine and burn flex's matmuls run on it)
//! is built with that many threads before any work starts, and the learner's part pool uses
//! at most as many. The first config a command loads decides; results do not depend on it.

use crate::config::Config;

/// Builds rayon's global pool with `config.run.threads` threads (0: every core) unless a
/// pool was built already.
pub fn use_threads(config: &Config) {
    use_count(config.run.threads)
}

/// [`use_threads`] with a count given directly (`psac sweep --threads N`: a machine's grant,
/// not a trial's setting, so not one of the sweep's remembered overrides).
pub fn use_count(threads: usize) {
    let n = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    // An error means the pool exists (an earlier call built it, or a library caller its own):
    // it is kept, so the first count asked for stands.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .thread_name(|i| format!("psac-{i}"))
        .build_global();
}
