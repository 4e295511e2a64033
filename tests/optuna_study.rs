//! `cluster/optuna/optimize.py` run for real: Optuna from PyPI (`pip install optuna`; the
//! python is `PSAC_PYTHON`, else `python3`) drives the real psac binary through a five-trial
//! study with a median pruner, and the study's own storage (its journal file, reloaded by a
//! second, trial-less run of the script) is checked against the run directories.
//!
//! The outcome does not depend on the machine's speed or on any seed: with
//! `env.success_tolerance = 100` (more than any two joint vectors within the limits are apart)
//! every episode succeeds on its first step, so every epoch's AvgEpRet is exactly the trial's
//! `reward.reward_success`, which the study searches. Its first three trials are enqueued with
//! 50, −100 and 100: trial 0 completes (the median pruner's one start-up trial), trial 1 is
//! below it at epoch 1 and must be pruned there, and trial 2 is above it and must complete as
//! the best. The last two are sampled (either outcome is fine). A pruned run is stopped after
//! its first epoch of 100, so it cannot reach its budget unless psac ran 99 epochs in the time
//! Python takes to read one line and signal it (here an epoch takes ~40 ms).

mod common;

use common::{fresh_dir, text};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

const PSAC: &str = env!("CARGO_BIN_EXE_psac");
/// Epochs in a trial's budget (`run.env_steps` / `run.epoch_env_steps`).
const EPOCHS: usize = 100;
const EPOCH_ENV_STEPS: usize = 64;

/// Every trial's `--set`s: a tiny open-scenario D-SAC run of [`EPOCHS`] epochs, a checkpoint
/// each, and episodes that all succeed at once (see the module doc).
fn sets() -> Vec<String> {
    [
        "train.algo=dsac",
        "scenario.wires=[]",
        "env.num_envs=4",
        "env.max_episode_steps=16",
        "env.success_tolerance=100",
        "sac.hidden=[16,16]",
        "sac.batch_size=32",
        "sac.buffer_size=20000",
        "train.learning_starts=64",
        "train.checkpoint_every=1",
        "train.eval_episodes=2",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([
        format!("run.epoch_env_steps={EPOCH_ENV_STEPS}"),
        format!("run.env_steps={}", EPOCHS * EPOCH_ENV_STEPS),
    ])
    .collect()
}

fn python() -> String {
    std::env::var("PSAC_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Fails (never skips) when the python cannot import optuna, saying how to get it.
fn require_optuna(py: &str) -> String {
    let o = Command::new(py)
        .args(["-c", "import optuna; print(optuna.__version__)"])
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run {py} ({e}): this test needs Python with Optuna: pip install optuna (or set PSAC_PYTHON)")
        });
    assert!(
        o.status.success(),
        "this test needs Optuna in {py}: pip install optuna (or set PSAC_PYTHON to a python that has it)\n{}",
        text(&o.stderr)
    );
    text(&o.stdout).trim().to_string()
}

/// `python optimize.py args` in the crate root, its output echoed for the test log.
fn optimize(py: &str, args: &[String]) -> Output {
    let mut a = vec!["cluster/optuna/optimize.py".to_string()];
    a.extend_from_slice(args);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let o = common::run(py, &a, "");
    eprintln!(
        "--- optimize.py {}\n{}{}",
        args.join(" "),
        text(&o.stdout),
        text(&o.stderr)
    );
    o
}

fn read_json(p: &Path) -> Value {
    let s = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&s).unwrap_or_else(|e| panic!("{}: {e}\n{s}", p.display()))
}

/// A run's metrics.jsonl, one JSON object per epoch.
fn metrics(run: &Path) -> Vec<Value> {
    let p = run.join("metrics.jsonl");
    std::fs::read_to_string(&p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Equal up to float32 rounding (psac's rewards are float32).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * b.abs().max(1.0)
}

#[test]
fn an_optuna_study_prunes_a_bad_trial_resumably_and_writes_the_best_config() {
    let started = std::time::Instant::now();
    let py = python();
    let version = require_optuna(&py);
    eprintln!("optuna {version} in {py}");
    let dir = fresh_dir("optuna-study");
    let out = dir.join("study");
    let out_s = out.to_str().unwrap().to_string();
    let mut args: Vec<String> = [
        "--psac",
        PSAC,
        "--out",
        &out_s,
        "--study-name",
        "test",
        "--trials",
        "5",
        "--sampler",
        "tpe",
        "--seed",
        "7",
        "--pruner",
        "median",
        "--startup-trials",
        "1",
        "--warmup-steps",
        "0",
        "--threads",
        "1",
        "--device",
        "cpu",
        "--base",
        "configs/open.toml",
        "--param",
        "reward.reward_success=float:-100:100",
        "--param",
        "default",
        "--enqueue",
        r#"{"reward.reward_success": 50}"#,
        "--enqueue",
        r#"{"reward.reward_success": -100}"#,
        "--enqueue",
        r#"{"reward.reward_success": 100}"#,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for s in sets() {
        args.push("--set".into());
        args.push(s);
    }
    let o = optimize(&py, &args);
    assert!(
        o.status.success(),
        "optimize.py failed: {}",
        text(&o.stderr)
    );
    let best_toml = out.join("best.toml");
    assert!(
        text(&o.stdout).contains(&format!("best config: {}", best_toml.display())),
        "{}",
        text(&o.stdout)
    );
    let first = read_json(&out.join("summary.json"));

    // The study as its storage holds it, read back by a fresh process.
    let reloaded = dir.join("reloaded.json");
    let o = optimize(
        &py,
        &[
            "--psac",
            PSAC,
            "--out",
            &out_s,
            "--study-name",
            "test",
            "--trials",
            "0",
            "--summary",
            reloaded.to_str().unwrap(),
        ]
        .map(String::from),
    );
    assert!(
        o.status.success(),
        "reloading the study failed: {}",
        text(&o.stderr)
    );
    let study = read_json(&reloaded);
    assert_eq!(study["study"], "test");
    let trials = study["trials"].as_array().unwrap();
    let brief = |t: &Value| (t["number"].clone(), t["state"].clone(), t["value"].clone());
    assert_eq!(
        trials.iter().map(brief).collect::<Vec<_>>(),
        first["trials"]
            .as_array()
            .unwrap()
            .iter()
            .map(brief)
            .collect::<Vec<_>>(),
        "the journal read back differs from the running study's summary"
    );
    assert_eq!(trials.len(), 5, "{study:#}");
    let state = |n: usize| trials[n]["state"].as_str().unwrap();
    for t in trials {
        assert!(
            matches!(t["state"].as_str(), Some("COMPLETE" | "PRUNED")),
            "every trial completes or is pruned: {t:#}"
        );
    }
    assert_eq!(
        (state(0), state(1), state(2)),
        ("COMPLETE", "PRUNED", "COMPLETE"),
        "{study:#}"
    );
    assert_eq!(trials[1]["params"]["reward.reward_success"], -100.0);

    let mut pruned = vec![];
    for t in trials {
        let run = Path::new(t["dir"].as_str().unwrap()).to_path_buf();
        let m = metrics(&run);
        let success = t["params"]["reward.reward_success"].as_f64().unwrap();
        // The metric reported is the one psac wrote: every epoch's AvgEpRet is reward_success.
        for row in &m {
            assert!(close(row["avg_ep_ret"].as_f64().unwrap(), success), "{row}");
        }
        assert_eq!(t["epochs"].as_u64(), Some(m.len() as u64), "{t:#}");
        let reported = t["intermediate"].as_object().unwrap();
        assert!(!reported.is_empty() && reported.len() <= m.len(), "{t:#}");
        if t["state"] == "COMPLETE" {
            assert_eq!(
                m.len(),
                EPOCHS,
                "a complete trial runs its whole budget: {t:#}"
            );
            assert_eq!(reported.len(), EPOCHS, "{t:#}");
            assert!(close(t["value"].as_f64().unwrap(), success), "{t:#}");
        } else {
            assert!(
                m.len() < EPOCHS,
                "a pruned trial stops early: {} of {EPOCHS} epochs: {t:#}",
                m.len()
            );
            assert_eq!(
                t["exit_code"], 130,
                "stopped by SIGINT, checkpointed: {t:#}"
            );
            assert!(run.join("checkpoint.bin").is_file(), "{t:#}");
            assert_eq!(
                t["checkpoint"].as_str().map(Path::new),
                Some(run.join("checkpoint.bin").as_path())
            );
            pruned.push((run, m.len(), success));
        }
    }
    assert!(!pruned.is_empty());

    // Trial 1's checkpoint is intact: the pruned run resumes where it stopped and finishes
    // its budget, epoch numbers running on without a gap or a repeat.
    let (run, done, success) = &pruned[0];
    let o = common::psac(
        &[
            "train",
            "--resume",
            run.to_str().unwrap(),
            "--device",
            "cpu",
            "--threads",
            "1",
            "--set",
            &format!("run.env_steps={}", EPOCHS * EPOCH_ENV_STEPS),
        ],
        "",
    );
    assert!(
        o.status.success(),
        "resuming {}: {}",
        run.display(),
        text(&o.stderr)
    );
    let m = metrics(run);
    let epochs: Vec<u64> = m.iter().map(|r| r["epoch"].as_u64().unwrap()).collect();
    assert_eq!(
        epochs,
        (1..=EPOCHS as u64).collect::<Vec<_>>(),
        "resumed after epoch {done}"
    );
    assert!(m
        .iter()
        .all(|r| close(r["avg_ep_ret"].as_f64().unwrap(), *success)));

    // The best trial (2, value 100: nothing sampled in [-100, 100] beats it) and its config.
    assert_eq!(study["best"]["number"], 2, "{:#}", study["best"]);
    assert!(close(study["best"]["value"].as_f64().unwrap(), 100.0));
    assert_eq!(
        study["best"]["toml"].as_str().map(Path::new),
        Some(best_toml.as_path())
    );
    let o = common::psac(&["check", "--config", best_toml.to_str().unwrap()], "");
    assert!(
        o.status.success(),
        "psac check refuses best.toml: {}",
        text(&o.stderr)
    );
    let resolved = text(&o.stdout);
    for want in ["reward_success = 100.0", "success_tolerance = 100.0"] {
        assert!(
            resolved.lines().any(|l| l.trim() == want),
            "{want} in\n{resolved}"
        );
    }
    let actor_lr = study["best"]["params"]["sac.actor_lr"].as_f64().unwrap();
    let got: f64 = resolved
        .lines()
        .find_map(|l| l.trim().strip_prefix("actor_lr = "))
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        close(got, actor_lr),
        "best.toml's actor_lr {got}, the trial's {actor_lr}"
    );

    eprintln!(
        "optuna study test: {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
