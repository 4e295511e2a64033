//! A run's estimated memory, by part, against what the machine offers.

use super::{Algo, Config, ConfigError, Distribution};
use crate::error::InputError;
use crate::model::JOINTS;

/// Bytes per environment instance besides the actor's activations, for observations of
/// `w` values: the CPU env's state (w float64 observations, a u32 step count, a float64
/// return, a u64 episode count, a u32 scenario index: 8w + 24) and one step's transients (the
/// float64 next and reset observations: 16w; the float32 observations the agent sees and the
/// true next ones: 8w; the action, the reward, the flags and the finished episode: 48; the
/// transition as tensors, 2w + 8 floats). 1304 for the paper's w = 30.
pub const fn env_instance_bytes(w: u64) -> u64 {
    (8 * w + 24) + 16 * w + 8 * w + 48 + 4 * (2 * w + ACT + 2)
}

/// Floats in one replay row for observations of `w` values: s and s' (w each), a (6), r and
/// terminated. 68 for the paper's w = 30.
pub const fn replay_row_floats(w: u64) -> u64 {
    2 * w + ACT + 2
}

/// Bytes per particle: x, v and the personal best (7 float32 each), the personal best's
/// fitness, the fitness result (48 bytes on the device) and the particle's scenario index.
pub const PARTICLE_BYTES: u64 = 3 * 7 * 4 + 4 + 48 + 4;

/// Bytes per scenario besides its wires (start, goal, the fitness parameters and the env's,
/// kernels' and swarms' copies, and its plan's record in a PSO report: under `ulimit -v`,
/// `psac pso` held about 1.4 kB per scenario besides its particles), and per wire of a
/// scenario (its float64 end points and radius and the kernels' float32 copy, in each copy).
pub const SCENARIO_BYTES: u64 = 2048;
/// See [`SCENARIO_BYTES`].
pub const WIRE_BYTES: u64 = 128;

/// Network evaluations an update keeps activations and gradients of, times the copies each
/// keeps (layer inputs, outputs, gradients): the actor on s and s', both critics on (s, a),
/// (s', a') and (s, ã), the target critics on (s', a').
pub const UPDATE_ACTIVATION_COPIES: u64 = 8 * 3;

const ACT: u64 = JOINTS as u64;

/// A run's memory, estimated from its config by part (bytes; see [`Config::memory_estimate_for`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MemoryEstimate {
    /// The environment instances (`env.num_envs`, and the actor over them: `sac.hidden`).
    pub env: u64,
    /// The replay rings (`sac.buffer_size`, capped by `run.env_steps`).
    pub replay: u64,
    /// A checkpoint's host copy of the rings' filled rows, held while it is written.
    pub checkpoint: u64,
    /// The networks' weights, gradients, Adam moments and target critics (`sac.hidden`).
    pub networks: u64,
    /// One update's minibatch and activations (`sac.batch_size` × `sac.hidden`).
    pub minibatch: u64,
    /// The particles (`pso.population` × `scenario.count`).
    pub swarms: u64,
    /// The scenarios and their wires (`scenario.count`).
    pub scenarios: u64,
}

impl MemoryEstimate {
    /// The sum of the parts (saturating).
    pub fn total(&self) -> u64 {
        self.parts()
            .iter()
            .fold(0u64, |t, (_, _, b)| t.saturating_add(*b))
    }

    /// `(part, the keys that drive it, bytes)`, largest first.
    pub fn parts(&self) -> Vec<(&'static str, &'static str, u64)> {
        let mut p = vec![
            ("env", "env.num_envs", self.env),
            ("replay", "sac.buffer_size", self.replay),
            ("checkpoint", "sac.buffer_size", self.checkpoint),
            ("networks", "sac.hidden", self.networks),
            ("minibatch", "sac.batch_size", self.minibatch),
            ("swarms", "pso.population", self.swarms),
            ("scenarios", "scenario.count", self.scenarios),
        ];
        p.sort_by_key(|x| std::cmp::Reverse(x.2));
        p
    }
}

/// What the machine offers a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Available {
    /// Bytes.
    pub bytes: u64,
    /// Where the figure comes from (for messages).
    pub source: String,
}

/// The memory this machine offers a new run: `MemAvailable` of `/proc/meminfo` (`MemTotal`
/// where the kernel gives no `MemAvailable`), or the cgroup v2 limit `memory.max` when that is
/// smaller (a container, a Slurm job), or what an address-space limit leaves this process
/// (`address_space_headroom`, `ulimit -v`) when that is smaller still; `None` when none can
/// be read (nothing is checked).
pub fn available_memory() -> Option<Available> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let field = |name: &str| -> Option<u64> {
        meminfo.as_deref()?.lines().find_map(|l| {
            let rest = l.strip_prefix(name)?.strip_prefix(':')?.trim();
            let kb: u64 = rest
                .strip_suffix("kB")
                .unwrap_or(rest)
                .trim()
                .parse()
                .ok()?;
            Some(kb.saturating_mul(1024))
        })
    };
    let mut best = match (field("MemAvailable"), field("MemTotal")) {
        (Some(b), _) => Some(Available {
            bytes: b,
            source: "MemAvailable in /proc/meminfo".into(),
        }),
        (None, Some(b)) => Some(Available {
            bytes: b,
            source: "MemTotal in /proc/meminfo".into(),
        }),
        _ => None,
    };
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|t| t.trim().parse::<u64>().ok());
    if let Some(limit) = cgroup {
        if best.as_ref().is_none_or(|b| limit < b.bytes) {
            best = Some(Available {
                bytes: limit,
                source: "the cgroup limit /sys/fs/cgroup/memory.max".into(),
            });
        }
    }
    if let Some(room) = address_space_headroom() {
        if best.as_ref().is_none_or(|b| room.bytes < b.bytes) {
            best = Some(room);
        }
    }
    best
}

/// Address space a run keeps mapped besides its data, whatever its sizes: the allocators'
/// reservations (glibc's per-thread arenas, mimalloc's segments) and the threads' stacks,
/// [`RESERVE_PER_THREAD`] per core on top of this.
pub const RESERVE_BASE: u64 = 256 << 20;
/// See [`RESERVE_BASE`]: glibc reserves 64 MiB per thread that mallocs, plus a stack.
pub const RESERVE_PER_THREAD: u64 = 72 << 20;

/// What the address-space limit (`ulimit -v`, `RLIMIT_AS`; or `ulimit -d`, `RLIMIT_DATA`,
/// when smaller) leaves this process: the limit less what it maps now (`VmSize` in
/// `/proc/self/status`: after a device is opened, its driver's mappings too) and
/// [`RESERVE_BASE`] + [`RESERVE_PER_THREAD`] per core. `None` without a limit (the usual
/// case). Under such a limit an allocation beyond it aborts the process, so sizes are
/// checked against it like against the machine's memory.
#[allow(clippy::unnecessary_cast)] // rlim_t is u64 on Linux, not on every Unix
pub fn address_space_headroom() -> Option<Available> {
    let limit = |resource| {
        let mut r = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes the struct it is given and nothing else.
        let ok = unsafe { libc::getrlimit(resource, &mut r) } == 0;
        (ok && r.rlim_cur != libc::RLIM_INFINITY).then_some(r.rlim_cur as u64)
    };
    let (flag, limit) = match (limit(libc::RLIMIT_AS), limit(libc::RLIMIT_DATA)) {
        (Some(a), Some(d)) if d < a => ("ulimit -d", d),
        (Some(a), _) => ("ulimit -v", a),
        (None, Some(d)) => ("ulimit -d", d),
        (None, None) => return None,
    };
    let mapped = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| {
                let kb = l.strip_prefix("VmSize:")?.trim().strip_suffix("kB")?;
                kb.trim().parse::<u64>().ok()
            })
        })
        .unwrap_or(0)
        .saturating_mul(1024);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    let reserve = RESERVE_BASE.saturating_add(RESERVE_PER_THREAD.saturating_mul(threads));
    Some(Available {
        bytes: limit.saturating_sub(mapped).saturating_sub(reserve),
        source: format!(
            "the address-space limit `{flag}` of {}, less the {} this process maps now and {} \
             kept for its threads and allocators",
            format_bytes(limit),
            format_bytes(mapped),
            format_bytes(reserve)
        ),
    })
}

/// `bytes` in decimal units, e.g. `24.0 GB`.
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [&str; 7] = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut x = bytes as f64;
    let mut u = 0;
    while x >= 1000.0 && u + 1 < UNITS.len() {
        x /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{x:.1} {}", UNITS[u])
    }
}

/// The message refusing `what`, which needs an estimated `bytes`, when that is more than
/// `available` (a pure function: see [`check_memory`]).
pub fn memory_problem(what: &str, bytes: u64, available: &Available) -> Option<InputError> {
    (bytes > available.bytes).then(|| {
        InputError::about(
            what,
            format!(
                "needs an estimated {} of memory, more than the {} this machine offers ({})",
                format_bytes(bytes),
                format_bytes(available.bytes),
                available.source
            ),
        )
    })
}

/// Refuses (exit 2) `what` needing an estimated `bytes` of memory when that is more than this
/// machine offers ([`available_memory`]; unknown: accepted). For sizes that do not come from a
/// config key, e.g. `check_memory("--envs 100000000", n * env_bytes)`.
pub fn check_memory(what: &str, bytes: u64) -> Result<(), ConfigError> {
    match available_memory().and_then(|a| memory_problem(what, bytes, &a)) {
        Some(m) => Err(ConfigError::Invalid(vec![m])),
        None => Ok(()),
    }
}

impl Config {
    /// The memory an evaluation of `episodes` episodes holds (bytes, estimated): each keeps
    /// its path (`env.max_episode_steps` + 1 configurations of 6 float64) and an env instance
    /// with its observation (4 kB).
    pub fn eval_bytes(&self, episodes: usize) -> u64 {
        let per = (self.env.max_episode_steps as u128 + 1) * 48 + 4096;
        to_u64(mul(&[episodes as u128, per]))
    }
}

/// The product of `xs` in u128, saturating.
fn mul(xs: &[u128]) -> u128 {
    xs.iter().fold(1u128, |p, &x| p.saturating_mul(x))
}

fn to_u64(x: u128) -> u64 {
    u64::try_from(x).unwrap_or(u64::MAX)
}

/// Parameters of an MLP through `sizes` (weights and biases), with a LayerNorm (scale and
/// shift) after each hidden layer when `layer_norm`.
fn mlp_params(sizes: &[u128], layer_norm: bool) -> u128 {
    let mut p = 0u128;
    for w in sizes.windows(2) {
        p = p.saturating_add(mul(&[w[0].saturating_add(1), w[1]]));
    }
    if layer_norm && sizes.len() > 2 {
        for &h in &sizes[1..sizes.len() - 1] {
            p = p.saturating_add(mul(&[2, h]));
        }
    }
    p
}

impl Config {
    /// Replay rows per member: `sac.buffer_size`, capped by what the run can fill
    /// (`run.env_steps + env.num_envs + prefill`), at least `sac.batch_size`; the same as
    /// `sac::config::replay_capacity`.
    pub fn replay_rows(&self, prefill: usize) -> u128 {
        let run = (self.run.env_steps as u128)
            .saturating_add(self.env.num_envs as u128)
            .saturating_add(prefill as u128);
        (self.sac.buffer_size as u128)
            .min(run)
            .max(self.sac.batch_size as u128)
    }

    /// The estimated memory of a run of this config with one learner, in bytes
    /// ([`Config::memory_estimate_for`]`(1).total()`).
    pub fn memory_estimate(&self) -> u64 {
        self.memory_estimate_for(1).total()
    }

    /// The estimated memory of a run of this config with `members` learners trained together
    /// (a batched sweep), by part, in bytes. All floats are 4 bytes; with
    /// K = `members`, N = K · `env.num_envs`, H = Σ `sac.hidden`, B = `sac.batch_size`,
    /// S = `scenario.count`:
    ///
    /// W = `env.observation`'s width (30, 48 extended or 54 gradient):
    ///
    /// - env = N · ([`env_instance_bytes`]`(W)` + 4 · (2·W + H + 2·6)): each instance's state
    ///   and step, and the actor's activations over it when acting;
    /// - replay = (K · C + P) · 4 · [`replay_row_floats`]`(W)` (68 for W = 30): C = min(`sac.buffer_size`,
    ///   `run.env_steps` + `env.num_envs` + P), at least B, rows per member
    ///   ([`Config::replay_rows`]); P = `psac.random_transitions` for `train.algo = "psac"`
    ///   (the pre-fill, also held on the host); D1's plans are found at run time and left out
    ///   (typically a few thousand rows);
    /// - checkpoint = K · C · 4 · row: a checkpoint reads the rings' rows back to the host
    ///   and holds them while it writes the file;
    /// - networks = K · 4 · 5 · (actor + 2 critics): weights, gradients, Adam's m and v and the
    ///   target critics, the actor W → `sac.hidden` → 12 and each critic W + 6 → `sac.hidden` → 1
    ///   (weights and biases, LayerNorm with `sac.critic_layer_norm`);
    /// - minibatch = K · B · 4 · (2 · row + [`UPDATE_ACTIVATION_COPIES`] (24) · (W + 6 + H + 12)):
    ///   the sampled rows and the activations and gradients of one update;
    /// - swarms = `pso.population` · S · [`PARTICLE_BYTES`] (140);
    /// - scenarios = S · ([`SCENARIO_BYTES`] + [`WIRE_BYTES`] · wires per scenario), the wires
    ///   `scenario.wires` or `scenario.random.wires_max`.
    ///
    /// A deliberately generous upper bound (parts that live at different times are added; on
    /// `--device gpu` the rings and networks are on the adapter) that stays small for real
    /// runs: the paper config needs a few tens of MB. Saturates at `u64::MAX`; never panics.
    pub fn memory_estimate_for(&self, members: usize) -> MemoryEstimate {
        let k = members as u128;
        let a = &self.sac;
        let h = a
            .hidden
            .iter()
            .fold(0u128, |t, &w| t.saturating_add(w as u128));
        let w = self.env.observation.width() as u64;
        let (obs, act) = (w as u128, ACT as u128);
        let n = mul(&[k, self.env.num_envs as u128]);
        let per_env = (env_instance_bytes(w) as u128)
            .saturating_add(mul(&[4, (2 * obs + 2 * act).saturating_add(h)]));
        let prefill = if self.train.algo == Algo::Psac {
            self.psac.random_transitions
        } else {
            0
        };
        let rows = mul(&[k, self.replay_rows(prefill)]).saturating_add(prefill as u128);
        let sizes = |input: u128, output: u128| {
            let mut s = vec![input];
            s.extend(a.hidden.iter().map(|&w| w as u128));
            s.push(output);
            s
        };
        let params = mlp_params(&sizes(obs, 2 * act), false).saturating_add(mul(&[
            2,
            mlp_params(&sizes(obs + act, 1), a.critic_layer_norm),
        ]));
        let widths = (obs + act + 2 * act).saturating_add(h);
        let minibatch_row = (2 * replay_row_floats(w) as u128)
            .saturating_add(mul(&[UPDATE_ACTIVATION_COPIES as u128, widths]));
        let s = &self.scenario;
        let wires = match s.distribution {
            Distribution::Fixed => s.wires.len(),
            Distribution::Random => s.random.wires_max,
        } as u128;
        let ring = mul(&[k, self.replay_rows(prefill)]);
        MemoryEstimate {
            env: to_u64(mul(&[n, per_env])),
            replay: to_u64(mul(&[rows, 4, replay_row_floats(w) as u128])),
            checkpoint: to_u64(mul(&[ring, 4, replay_row_floats(w) as u128])),
            networks: to_u64(mul(&[k, 4, 5, params])),
            minibatch: to_u64(mul(&[k, a.batch_size as u128, 4, minibatch_row])),
            swarms: to_u64(mul(&[
                self.pso.population as u128,
                s.count as u128,
                PARTICLE_BYTES as u128,
            ])),
            scenarios: to_u64(mul(&[
                s.count as u128,
                (SCENARIO_BYTES as u128).saturating_add(mul(&[WIRE_BYTES as u128, wires])),
            ])),
        }
    }

    /// The message refusing this config with `members` learners when its
    /// [`Config::memory_estimate_for`] is more than `available` (a pure function): it names the
    /// largest part's key and value, the estimate, every part with its bytes, and what the
    /// machine offers.
    pub fn memory_problem(&self, members: usize, available: &Available) -> Option<InputError> {
        let est = self.memory_estimate_for(members);
        let total = est.total();
        if total <= available.bytes {
            return None;
        }
        let parts = est.parts();
        let (field, value) = match parts[0].1 {
            "env.num_envs" => ("env.num_envs", self.env.num_envs.to_string()),
            "sac.buffer_size" => ("sac.buffer_size", self.sac.buffer_size.to_string()),
            "sac.hidden" => ("sac.hidden", format!("{:?}", self.sac.hidden)),
            "sac.batch_size" => ("sac.batch_size", self.sac.batch_size.to_string()),
            "pso.population" => (
                "pso.population",
                format!(
                    "{}, scenario.count = {}",
                    self.pso.population, self.scenario.count
                ),
            ),
            _ => ("scenario.count", self.scenario.count.to_string()),
        };
        let list: Vec<String> = parts
            .iter()
            .map(|(part, _, b)| {
                let keys = match *part {
                    "env" => "env.num_envs × sac.hidden",
                    "replay" => "sac.buffer_size, run.env_steps",
                    "checkpoint" => "the replay rows a checkpoint copies",
                    "networks" => "sac.hidden",
                    "minibatch" => "sac.batch_size × sac.hidden",
                    "swarms" => "pso.population × scenario.count",
                    _ => "scenario.count",
                };
                format!("{part} ({keys}) {}", format_bytes(*b))
            })
            .collect();
        let members = if members > 1 {
            format!(" with {members} learners")
        } else {
            String::new()
        };
        Some(InputError::new(
            field,
            value,
            format!(
                "must be small enough for this machine's memory: the run{members} needs an \
                 estimated {} ({}), more than the {} this machine offers ({})",
                format_bytes(total),
                list.join(", "),
                format_bytes(available.bytes),
                available.source
            ),
        ))
    }

    /// Refuses (exit 2) this config with `members` learners trained together when its estimate
    /// is more than this machine offers ([`available_memory`]; unknown: accepted).
    /// [`Config::validate`] checks one learner; a batched sweep calls this with its K.
    pub fn check_memory_for(&self, members: usize) -> Result<(), ConfigError> {
        match available_memory().and_then(|a| self.memory_problem(members, &a)) {
            Some(m) => Err(ConfigError::Invalid(vec![m])),
            None => Ok(()),
        }
    }

    /// What [`Config::validate`] checks of one learner, for `members` learners trained
    /// together (a batched sweep): their `members · env.num_envs` instances are indexed in u32,
    /// and the run fits this machine's memory ([`Config::check_memory_for`]).
    pub fn check_members(&self, members: usize) -> Result<(), ConfigError> {
        let n = (members as u128) * (self.env.num_envs as u128);
        if n > u32::MAX as u128 {
            return Err(ConfigError::Invalid(vec![InputError::new(
                "env.num_envs",
                self.env.num_envs,
                format!(
                    "must be at most {} with {members} learners trained together: {members} · \
                     env.num_envs = {n} instances, more than {} (instances are indexed in u32 by \
                     the env and its kernel)",
                    u32::MAX as usize / members.max(1),
                    u32::MAX
                ),
            )]));
        }
        self.check_memory_for(members)
    }
}
