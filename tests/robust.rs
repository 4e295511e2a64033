//! Nothing lost, nothing trusted blindly: run-directory locks, self-verifying checkpoints,
//! budgets extended on resume, sweeps that never redo a finished trial, exit codes.

mod common;

use common::{psac, refused, text, train_small as train};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A small run on the CPU (see common::SMALL_TRAIN).
const SMALL: &[&str] = common::SMALL_TRAIN;

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "{}\n{}",
        text(&o.stdout),
        text(&o.stderr)
    );
}

fn rows(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A child process killed when the test ends, panicking or not (no orphan keeps a lock).
struct Guard(std::process::Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The epoch column of a run's metrics.
fn epochs(dir: &Path) -> Vec<u64> {
    rows(dir)
        .iter()
        .map(|r| r["epoch"].as_u64().unwrap())
        .collect()
}

/// `psac sweep plan` of `file` into `out`.
fn plan_sweep(file: &Path, out: &str) {
    ok(&psac(
        &[
            "sweep",
            "plan",
            "--config",
            file.to_str().unwrap(),
            "--out",
            out,
        ],
        "",
    ));
}

fn wait_for_rows(dir: &Path, n: usize, child: &mut std::process::Child) {
    let t0 = Instant::now();
    while std::fs::read_to_string(dir.join("metrics.jsonl")).map_or(0, |s| s.lines().count()) < n {
        assert!(t0.elapsed() < Duration::from_secs(300), "no progress");
        assert!(child.try_wait().unwrap().is_none(), "finished too soon");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_second_writer_is_refused_with_the_holders_pid_and_a_killed_holder_leaves_no_lock() {
    let dir = common::fresh_dir("lock");
    let run = dir.join("run");
    let mut a = vec!["train", "--device", "cpu", "--out", run.to_str().unwrap()];
    a.extend_from_slice(SMALL);
    a.extend_from_slice(&[
        "--set",
        "run.env_steps=64000",
        "--set",
        "sac.hidden=[128,128]",
    ]);
    let mut guard = Guard(
        Command::new(env!("CARGO_BIN_EXE_psac"))
            .args(&a)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let first = &mut guard.0;
    wait_for_rows(&run, 1, first);
    // Before and after its first checkpoint, a second run into the directory is refused and
    // writes nothing there.
    let before = std::fs::read(run.join("metrics.jsonl")).unwrap();
    let second = train(&run, &["--set", "run.env_steps=640", "--set", "run.seed=1"]);
    refused(
        &second,
        &format!("in use by another psac (pid {},", first.id()),
    );
    let resume = psac(&["train", "--resume", run.to_str().unwrap()], "");
    refused(&resume, &format!("pid {}", first.id()));
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        config.contains("seed = 0"),
        "the first run's config is kept"
    );
    let after = std::fs::read(run.join("metrics.jsonl")).unwrap();
    assert!(
        after.starts_with(&before),
        "rows were rewritten by the refused runs"
    );
    // SIGKILL leaves the lock file but not the lock: the run resumes (from its first
    // checkpoint, which a loaded machine may write well after the first row).
    let t0 = Instant::now();
    while !run.join("checkpoint.bin").is_file() {
        assert!(t0.elapsed() < Duration::from_secs(300), "no checkpoint");
        assert!(first.try_wait().unwrap().is_none(), "finished too soon");
        std::thread::sleep(Duration::from_millis(10));
    }
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(run.join(".psac.lock").is_file());
    let resumed = psac(
        &[
            "train",
            "--resume",
            run.to_str().unwrap(),
            "--env-steps",
            "1280",
        ],
        "",
    );
    ok(&resumed);
    let e = epochs(&run);
    assert_eq!(e, (1..=e.len() as u64).collect::<Vec<_>>());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Header length, payload length and CRC sit after the 18-byte magic line.
const MAGIC_LEN: usize = 18;

fn corrupt(src: &Path, name: &str, f: impl Fn(&mut Vec<u8>)) -> PathBuf {
    let dir = src.parent().unwrap().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for file in ["config.toml", "metrics.csv", "metrics.jsonl"] {
        std::fs::copy(src.join(file), dir.join(file)).unwrap();
    }
    let mut bytes = std::fs::read(src.join("checkpoint.bin")).unwrap();
    f(&mut bytes);
    std::fs::write(dir.join("checkpoint.bin"), &bytes).unwrap();
    dir
}

/// Where `pat` first occurs in `b`.
fn find(b: &[u8], pat: &[u8]) -> usize {
    b.windows(pat.len())
        .position(|w| w == pat)
        .expect("pattern in the checkpoint")
}

/// Rewrites the CRC so that only the deeper checks can catch an edit.
fn fix_crc(b: &mut [u8]) {
    let at = MAGIC_LEN + 16;
    let crc = crc32c::crc32c(&b[at + 4..]);
    b[at..at + 4].copy_from_slice(&crc.to_le_bytes());
}

/// The byte offset of tensor `name`'s first value.
fn tensor_at(b: &[u8], name: &str) -> usize {
    let hlen = u64::from_le_bytes(b[MAGIC_LEN..MAGIC_LEN + 8].try_into().unwrap()) as usize;
    let start = MAGIC_LEN + 20;
    let h: serde_json::Value = serde_json::from_slice(&b[start..start + hlen]).unwrap();
    start + hlen + 4 * h["tensors"][name]["offset"].as_u64().unwrap() as usize
}

/// A damage case: its name, the edit, and what the refusal must say.
type Case<'a> = (&'a str, Box<dyn Fn(&mut Vec<u8>)>, &'a str);

#[test]
fn a_damaged_checkpoint_is_refused_by_name_and_left_as_it_is() {
    let dir = common::fresh_dir("ckpt");
    let good = dir.join("good");
    ok(&train(&good, &["--set", "run.env_steps=640"]));
    let cases: Vec<Case> = vec![
        (
            "ff-length",
            Box::new(|b| b[MAGIC_LEN..MAGIC_LEN + 8].fill(0xff)),
            "preamble announces",
        ),
        (
            "huge-length",
            Box::new(|b| b[MAGIC_LEN..MAGIC_LEN + 8].copy_from_slice(&(1u64 << 40).to_le_bytes())),
            "preamble announces",
        ),
        (
            "flipped",
            Box::new(|b| {
                let n = b.len();
                for x in &mut b[n - 5000..n - 904] {
                    *x ^= 0x5a;
                }
            }),
            "checksum mismatch",
        ),
        (
            "appended",
            Box::new(|b| b.extend(std::iter::repeat_n(7u8, 1000))),
            "truncated, extended or corrupted",
        ),
        (
            "truncated",
            Box::new(|b| b.truncate(b.len() - 999)),
            "truncated, extended or corrupted",
        ),
        (
            "edited-counter",
            Box::new(|b| {
                let at = find(b, b"\"epoch\":2");
                b[at + 8] = b'9';
            }),
            "checksum mismatch",
        ),
        (
            "nan-weights",
            Box::new(|b| {
                let at = tensor_at(b, "actor.0");
                for i in 0..10 {
                    b[at + 4 * i..at + 4 * i + 4].copy_from_slice(&f32::NAN.to_le_bytes());
                }
                fix_crc(b);
            }),
            "tensor actor.0 holds 10 non-finite value(s)",
        ),
        (
            "bad-extent",
            Box::new(|b| {
                let at = find(b, b"\"len\":") + 6;
                b[at] = if b[at] == b'9' { b'8' } else { b'9' };
                fix_crc(b);
            }),
            "do not fit the payload",
        ),
        ("not-a-checkpoint", Box::new(|b| b[0] = b'X'), "bad magic"),
    ];
    for (name, f, needle) in &cases {
        let d = corrupt(&good, name, f);
        let before = std::fs::read(d.join("checkpoint.bin")).unwrap();
        let ds = d.to_str().unwrap();
        let r = psac(&["train", "--resume", ds], "");
        refused(&r, needle);
        let e = psac(&["eval", "--checkpoint", ds, "--episodes", "2"], "");
        refused(&e, needle);
        let x = psac(
            &[
                "export",
                "--checkpoint",
                ds,
                "--out",
                d.join("p.safetensors").to_str().unwrap(),
            ],
            "",
        );
        refused(&x, needle);
        assert_eq!(
            std::fs::read(d.join("checkpoint.bin")).unwrap(),
            before,
            "{name}: the file was touched"
        );
        assert!(
            !text(&r.stderr).contains("panicked"),
            "{name}: {}",
            text(&r.stderr)
        );
    }
    // The intact copy still resumes (with a larger budget).
    ok(&psac(
        &[
            "train",
            "--resume",
            good.to_str().unwrap(),
            "--env-steps",
            "960",
        ],
        "",
    ));
    // A resumed run with another architecture is refused by name, with exit 2.
    let r = psac(
        &[
            "train",
            "--resume",
            good.to_str().unwrap(),
            "--set",
            "sac.hidden=[16,16]",
        ],
        "",
    );
    refused(&r, "the config needs");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_extended_budget_survives_the_next_resume_and_the_replay_ring_grows() {
    let dir = common::fresh_dir("extend");
    let run = dir.join("run");
    ok(&train(&run, &["--set", "run.env_steps=640"]));
    // Extend to 1920, stop it (SIGKILL) after a checkpoint of the extended run ...
    let mut child = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args([
            "train",
            "--resume",
            run.to_str().unwrap(),
            "--set",
            "run.env_steps=1920",
            "--set",
            "train.updates_per_step=64",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_rows(&run, 4, &mut child);
    std::thread::sleep(Duration::from_millis(50));
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        text(&out.stderr).contains("the replay ring grows from"),
        "{}",
        text(&out.stderr)
    );
    // ... then a plain resume trains to 1920, not to the first budget.
    let plain = psac(&["train", "--resume", run.to_str().unwrap()], "");
    ok(&plain);
    let last = rows(&run).last().unwrap().clone();
    assert_eq!(last["env_steps"], 1920);
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("env_steps = 1920"), "{config}");
    // A replay buffer smaller than what the ring holds is refused, not ignored.
    let small = psac(
        &[
            "train",
            "--resume",
            run.to_str().unwrap(),
            "--set",
            "sac.buffer_size=100",
            "--env-steps",
            "2560",
        ],
        "",
    );
    refused(&small, "sac.buffer_size = 100");
    refused(&small, "cannot shrink");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_trial_finished_alone_is_never_retrained_by_the_sweep() {
    let dir = common::fresh_dir("noredo");
    let file = dir.join("sweep.toml");
    std::fs::write(
        &file,
        format!(
            "{}\nseeds = [0, 1]\n[grid]\n\"sac.actor_lr\" = [1e-4]\n",
            common::TINY_SWEEP_SET
        ),
    )
    .unwrap();
    let out = dir.join("sweep");
    let o = out.to_str().unwrap();
    plan_sweep(&file, o);
    ok(&psac(
        &[
            "sweep", "run", "--out", o, "--trial", "1", "--device", "cpu",
        ],
        "",
    ));
    let t1 = out.join("trials/0001");
    let keep: Vec<(String, Vec<u8>)> = ["result.json", "metrics.jsonl", "checkpoint.bin"]
        .iter()
        .map(|f| (f.to_string(), std::fs::read(t1.join(f)).unwrap()))
        .collect();
    let s = psac(
        &[
            "sweep",
            "--config",
            file.to_str().unwrap(),
            "--out",
            o,
            "--device",
            "cpu",
        ],
        "",
    );
    ok(&s);
    for (f, bytes) in &keep {
        assert_eq!(
            &std::fs::read(t1.join(f)).unwrap(),
            bytes,
            "{f} was rewritten"
        );
    }
    // Trial 0 was trained, alone in its batch.
    let r0: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("trials/0000/result.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(r0["status"], "done");
    assert_eq!(r0["batch_members"], 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_places_to_write_are_input_errors() {
    let dir = common::fresh_dir("badout");
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let o = train(&file, &["--set", "run.env_steps=320"]);
    refused(&o, "cannot be used as a run directory");
    // P-SAC learns that before it plans anything, and so for a directory holding a run.
    let o = train(&file, &["--algo", "psac"]);
    refused(&o, "cannot be used as a run directory");
    assert!(!text(&o.stderr).contains("planning"), "{}", text(&o.stderr));
    let run = dir.join("run");
    ok(&train(&run, &["--set", "run.env_steps=320"]));
    let o = train(&run, &["--algo", "psac"]);
    refused(&o, "already holds a run");
    assert!(!text(&o.stderr).contains("planning"), "{}", text(&o.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The checkpoint loader on damaged files: random bytes flipped or overwritten, the file cut
/// or extended at random, random preamble fields. It returns an error or a checkpoint that
/// passed every check, and never panics or aborts.
#[test]
fn fuzzing_the_checkpoint_loader_finds_no_panic() {
    use proptest::prelude::*;
    let dir = common::fresh_dir("ckpt-fuzz");
    let run = dir.join("run");
    ok(&train(
        &run,
        &["--set", "run.env_steps=320", "--set", "sac.buffer_size=400"],
    ));
    let config = psac::config::Config::load(Some(&run.join("config.toml")), &[]).unwrap();
    let good = std::fs::read(run.join("checkpoint.bin")).unwrap();
    let path = dir.join("fuzzed.bin");
    let d = burn::tensor::Device::flex();
    let load = |bytes: &[u8]| {
        std::fs::write(&path, bytes).unwrap();
        let mut sac = psac::sac::Sac::new(
            psac::sac::config::sac_shape(&config),
            vec![psac::sac::config::member(&config)],
            &d,
        );
        let mut replay = psac::sac::replay::Replay::new(1, 400, psac::model::OBS, &d);
        psac::train::checkpoint::load(&path, &mut sac, Some(&mut replay), None, &d)
    };
    assert!(load(&good).is_ok(), "the intact file loads");
    let n = good.len();
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 2000,
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let edits = prop::collection::vec((0..n, any::<u8>()), 1..8);
    runner
        .run(
            &(edits, 0..n + 64, any::<u64>(), any::<bool>()),
            |(edits, cut, field, preamble)| {
                let mut b = good.clone();
                for (at, v) in edits {
                    b[at] = v;
                }
                if preamble {
                    // A random header or payload length.
                    let at = MAGIC_LEN + 8 * (field as usize % 2);
                    b[at..at + 8].copy_from_slice(&field.to_le_bytes());
                }
                if cut < n {
                    b.truncate(cut);
                } else {
                    b.extend(std::iter::repeat_n(0u8, cut - n));
                }
                // Ok only when nothing that matters changed (an edit that wrote the same byte).
                if load(&b).is_ok() {
                    prop_assert_eq!(&b, &good);
                }
                Ok(())
            },
        )
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn input_errors_exit_2() {
    let dir = common::fresh_dir("exit2");
    // An adapter that matches none, by flag or by environment.
    for device in ["gpu", "auto"] {
        let o = psac(
            &[
                "rollout",
                "--device",
                device,
                "--adapter",
                "bogusname-xyz",
                "--steps",
                "2",
            ],
            "",
        );
        refused(&o, "matches no adapter");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args(["rollout", "--device", "gpu", "--steps", "2"])
        .env("PSAC_ADAPTER", "bogusname-xyz")
        .output()
        .unwrap();
    refused(&o, "matches no adapter");
    refused(
        &psac(&["rollout", "--steps", "0", "--device", "cpu"], ""),
        "--steps = 0",
    );
    // A garbage result.json on collect.
    let file = dir.join("sweep.toml");
    std::fs::write(&file, format!("{}\nseeds = [0]\n", common::TINY_SWEEP_SET)).unwrap();
    let out = dir.join("sweep");
    let o = out.to_str().unwrap();
    plan_sweep(&file, o);
    std::fs::write(out.join("trials/0000/result.json"), "{garbage").unwrap();
    refused(
        &psac(&["sweep", "collect", "--out", o], ""),
        "not a trial result",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_torn_or_missing_metrics_file_does_not_block_resume_and_the_rounded_budget_is_said() {
    let dir = common::fresh_dir("torn");
    let run = dir.join("run");
    let o = train(&run, &["--set", "run.env_steps=1000"]);
    ok(&o);
    assert!(
        text(&o.stderr).contains("run.env_steps = 1000 is not a multiple of env.num_envs = 16")
            && text(&o.stderr).contains("trains 1008 env steps"),
        "{}",
        text(&o.stderr)
    );
    // A row cut short by a kill mid-write.
    let mut m = std::fs::read(run.join("metrics.jsonl")).unwrap();
    m.extend_from_slice(b"{\"epoch\":5,\"member\":0,\"env_st");
    std::fs::write(run.join("metrics.jsonl"), &m).unwrap();
    ok(&psac(
        &[
            "train",
            "--resume",
            run.to_str().unwrap(),
            "--env-steps",
            "1280",
        ],
        "",
    ));
    assert_eq!(epochs(&run), vec![1, 2, 3, 4, 5]);
    // A missing one loses its rows, not the run.
    std::fs::remove_file(run.join("metrics.jsonl")).unwrap();
    let o = psac(
        &[
            "train",
            "--resume",
            run.to_str().unwrap(),
            "--env-steps",
            "1600",
        ],
        "",
    );
    ok(&o);
    assert!(
        text(&o.stderr).contains("is missing"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(epochs(&run), vec![6]);
    let _ = std::fs::remove_dir_all(&dir);
}
