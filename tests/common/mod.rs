//! Helpers shared by the integration tests: run a program with stdin, read JSON lines, seeds.
#![allow(dead_code)] // each test binary uses its own subset

use serde_json::Value;

/// The allocator psac's programs use ([`psac::Allocator`]), for every test binary.
#[global_allocator]
static ALLOCATOR: psac::Allocator = mimalloc::MiMalloc;
use std::io::Write;
use std::process::{Command, Output, Stdio};

/// Runs `program args` in the crate root with `input` on stdin (written from a thread, so
/// large inputs cannot deadlock against a full stdout pipe).
pub fn run(program: &str, args: &[&str], input: &str) -> Output {
    run_bytes(program, args, input.as_bytes())
}

/// As [`run`], with any bytes on stdin.
pub fn run_bytes(program: &str, args: &[&str], input: &[u8]) -> Output {
    let mut child = Command::new(program)
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {program}: {e}"));
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_vec();
    let writer = std::thread::spawn(move || stdin.write_all(&input).unwrap());
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    out
}

/// A small, quick training run: D-SAC (no PSO pre-fill; `--algo psac` after it wins), 16
/// envs, small networks, 320 env steps per epoch, a checkpoint every epoch, one update per
/// vector step.
pub const SMALL_TRAIN: &[&str] = &[
    "--set",
    "train.algo=dsac",
    "--set",
    "env.num_envs=16",
    "--set",
    "sac.hidden=[32,32]",
    "--set",
    "sac.batch_size=64",
    "--set",
    "run.epoch_env_steps=320",
    "--set",
    "train.learning_starts=320",
    "--set",
    "train.checkpoint_every=1",
    "--set",
    "train.updates_per_step=1",
];

/// Runs the psac binary.
pub fn psac(args: &[&str], input: &str) -> Output {
    run(env!("CARGO_BIN_EXE_psac"), args, input)
}

/// Standard output as text.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A successful run's stdout as JSON lines.
pub fn json_lines(out: &Output, what: &str) -> Vec<Value> {
    assert!(out.status.success(), "{what} failed: {}", text(&out.stderr));
    text(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A fresh seed per run (printed; `PSAC_TEST_SEED` replays one).
pub fn seed() -> u64 {
    let s = std::env::var("PSAC_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
        });
    eprintln!("PSAC_TEST_SEED={s}");
    s
}

/// A ChaCha generator from [`seed`], salted per test.
pub fn seeded(test: &str) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    let salt = test.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    rand_chacha::ChaCha8Rng::seed_from_u64(seed() ^ salt)
}

/// An empty scratch directory for one test (named after it and this process).
pub fn fresh_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("psac-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The `set = [...]` line of a quick sweep file: open scenario, 4 envs per member, tiny
/// networks, 320 env steps per member in 5 epochs, episodes of at most 16 steps (so every
/// epoch ends some).
pub const TINY_SWEEP_SET: &str = r#"
set = [
  "train.algo=dsac",
  "scenario.wires=[]",
  "env.num_envs=4",
  "env.max_episode_steps=16",
  "sac.hidden=[16,16]",
  "sac.batch_size=32",
  "sac.buffer_size=2000",
  "run.env_steps=320",
  "run.epoch_env_steps=64",
  "train.learning_starts=64",
  "train.checkpoint_every=2",
]
"#;

/// A `[·, ·, ·]` tensor from host values.
pub fn t3(v: Vec<f32>, shape: [usize; 3], d: &burn::tensor::Device) -> burn::tensor::Tensor<3> {
    burn::tensor::Tensor::from_data(burn::tensor::TensorData::new(v, shape), d)
}

/// A tensor's values on the host.
pub fn host(t: burn::tensor::Tensor<3>) -> Vec<f32> {
    t.into_data().try_into_vec().unwrap()
}

/// A random minibatch `[k, b, ·]`: observations in ±3, actions in ±1, rewards in ±2, 20% of
/// next states terminal.
pub fn random_batch(
    rng: &mut rand_chacha::ChaCha8Rng,
    k: usize,
    b: usize,
    d: &burn::tensor::Device,
) -> psac::sac::Batch {
    use psac::{model::OBS, sac::ACT};
    use rand::Rng;
    let mut r = |n: usize, lo: f32, hi: f32| {
        (0..n)
            .map(|_| rng.random_range(lo..hi))
            .collect::<Vec<f32>>()
    };
    let obs = r(k * b * OBS, -3.0, 3.0);
    let action = r(k * b * ACT, -1.0, 1.0);
    let reward = r(k * b, -2.0, 2.0);
    let next_obs = r(k * b * OBS, -3.0, 3.0);
    let terminated: Vec<f32> = r(k * b, 0.0, 1.0)
        .into_iter()
        .map(|u| if u < 0.2 { 1.0 } else { 0.0 })
        .collect();
    psac::sac::Batch {
        obs: t3(obs, [k, b, OBS], d),
        action: t3(action, [k, b, ACT], d),
        reward: t3(reward, [k, b, 1], d),
        next_obs: t3(next_obs, [k, b, OBS], d),
        terminated: t3(terminated, [k, b, 1], d),
    }
}

/// Exit 2 with `needle` in the message.
pub fn refused(o: &Output, needle: &str) {
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains(needle), "{}", text(&o.stderr));
}

/// A small run ([`SMALL_TRAIN`]) on the CPU into `out`, with `extra` flags after it.
pub fn train_small(out: &std::path::Path, extra: &[&str]) -> Output {
    let mut a = vec!["train", "--device", "cpu", "--out", out.to_str().unwrap()];
    a.extend_from_slice(SMALL_TRAIN);
    a.extend_from_slice(extra);
    psac(&a, "")
}

/// The length of a checkpoint's magic line (format 2).
pub const CHECKPOINT_MAGIC_LEN: usize = b"PSAC-CHECKPOINT-2\n".len();

/// A checkpoint's JSON header and where its payload starts.
pub fn checkpoint_header(b: &[u8]) -> (Value, usize) {
    let m = CHECKPOINT_MAGIC_LEN;
    let hlen = u64::from_le_bytes(b[m..m + 8].try_into().unwrap()) as usize;
    let start = m + 20;
    let h = serde_json::from_slice(&b[start..start + hlen]).unwrap();
    (h, start + hlen)
}

/// The checkpoint `b` with its header replaced by `header` and the checksum recomputed, so
/// that only the loader's deeper checks can refuse it.
pub fn with_header(b: &[u8], header: &Value) -> Vec<u8> {
    let m = CHECKPOINT_MAGIC_LEN;
    let payload = &b[checkpoint_header(b).1..];
    let json = serde_json::to_vec(header).unwrap();
    let mut out = b[..m].to_vec();
    out.extend((json.len() as u64).to_le_bytes());
    out.extend(&b[m + 8..m + 16]);
    let crc = crc32c::crc32c_append(crc32c::crc32c(&json), payload);
    out.extend(crc.to_le_bytes());
    out.extend(&json);
    out.extend(payload);
    out
}

/// Checks a `"provenance"` object: this build's version, commit and compiler, this machine's
/// CPU, the adapter (`adapter`, when given; else any non-empty one), a thread count and a
/// Unix time of today.
pub fn assert_provenance(p: &Value, adapter: Option<&str>) {
    assert_eq!(p["psac_version"], psac::files::provenance::VERSION, "{p}");
    assert_eq!(p["git_commit"], psac::files::provenance::GIT_COMMIT, "{p}");
    assert_eq!(p["rustc"], psac::files::provenance::RUSTC, "{p}");
    assert_eq!(
        p["cpu"],
        psac::files::provenance::cpu_model().as_str(),
        "{p}"
    );
    match adapter {
        Some(a) => assert_eq!(p["adapter"], a, "{p}"),
        None => assert!(p["adapter"].as_str().is_some_and(|a| !a.is_empty()), "{p}"),
    }
    assert!(p["threads"].as_u64().is_some_and(|t| t >= 1), "{p}");
    let now = psac::train::metrics::unix_now();
    let t = p["unix_time"].as_f64().unwrap_or(0.0);
    assert!(
        (now - t).abs() < 86_400.0,
        "unix_time {t} is not today: {p}"
    );
}
