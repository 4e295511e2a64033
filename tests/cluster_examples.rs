//! The cluster examples in cluster/ drive the real psac binary: the Slurm array task script,
//! the Ray Jobs submitter (with a stand-in `ray` that runs the entrypoint after `--`, as
//! `ray job submit` does on a worker) and the Optuna ask/tell loop (with a stand-in `optuna`
//! that proposes fixed parameters and records what it is told).

mod common;

use common::text;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    common::fresh_dir(&format!("cluster-{name}"))
}

/// Two seeds of the tiny sweep.
fn sweep_file() -> String {
    format!("{}\nseeds = [0, 1]\n", common::TINY_SWEEP_SET)
}

fn bash(script: &str, args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = Command::new("bash");
    c.arg(Path::new(env!("CARGO_MANIFEST_DIR")).join(script))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("PSAC", env!("CARGO_BIN_EXE_psac"))
        .env("PSAC_DEVICE", "cpu");
    for (k, v) in env {
        c.env(k, v);
    }
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{script} failed: {}\n{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    out
}

fn plan(dir: &Path) -> PathBuf {
    let file = dir.join("sweep.toml");
    std::fs::write(&file, sweep_file()).unwrap();
    let out = dir.join("sweep");
    let o = common::psac(
        &[
            "sweep",
            "plan",
            "--config",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    out
}

fn status(dir: &Path, i: usize) -> String {
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join(format!("trials/{i:04}/result.json"))).unwrap(),
    )
    .unwrap();
    r["status"].as_str().unwrap().to_string()
}

#[test]
fn the_slurm_array_task_runs_its_trial() {
    let dir = tmp("slurm");
    let sweep = plan(&dir);
    let s = sweep.to_str().unwrap();
    bash(
        "cluster/slurm/sweep.sbatch",
        &[],
        &[("SWEEP_DIR", s), ("SLURM_ARRAY_TASK_ID", "1")],
    );
    assert_eq!(status(&sweep, 1), "done");
    assert!(
        !sweep.join("trials/0000/result.json").exists(),
        "only its own trial"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_ray_submitter_runs_every_trial_and_collects() {
    let dir = tmp("ray");
    let file = dir.join("sweep.toml");
    std::fs::write(&file, sweep_file()).unwrap();
    // `ray job submit [options] -- ENTRYPOINT...` runs the entrypoint and returns its status.
    let ray = dir.join("ray");
    std::fs::write(
        &ray,
        "#!/usr/bin/env bash\nwhile [ \"$1\" != \"--\" ]; do shift; done; shift; exec \"$@\"\n",
    )
    .unwrap();
    std::process::Command::new("chmod")
        .arg("+x")
        .arg(&ray)
        .status()
        .unwrap();
    let sweep = dir.join("sweep");
    bash(
        "cluster/ray/submit.sh",
        &[file.to_str().unwrap(), sweep.to_str().unwrap()],
        &[("RAY", ray.to_str().unwrap())],
    );
    assert_eq!(
        (status(&sweep, 0), status(&sweep, 1)),
        ("done".into(), "done".into())
    );
    let csv = std::fs::read_to_string(sweep.join("sweep.csv")).unwrap();
    assert_eq!(
        csv.lines().filter(|l| l.contains(",done,")).count(),
        2,
        "{csv}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_optuna_loop_tells_optuna_each_runs_score() {
    let dir = tmp("optuna");
    let base = dir.join("base.toml");
    std::fs::write(
        &base,
        "[scenario]\nwires = []\n[env]\nnum_envs = 4\nmax_episode_steps = 16\n[sac]\nhidden = [16, 16]\nbatch_size = 32\nbuffer_size = 2000\n[train]\nlearning_starts = 64\n[run]\nenv_steps = 128\nepoch_env_steps = 64\n",
    )
    .unwrap();
    let told = dir.join("told.txt");
    let optuna = dir.join("optuna");
    std::fs::write(
        &optuna,
        format!(
            r#"#!/usr/bin/env bash
case "$1" in
  ask) n=$(cat {d}/n 2>/dev/null || echo 0); echo $((n + 1)) > {d}/n
       echo '[I] Asked trial' >&2
       echo "{{\"number\": $n, \"params\": {{\"sac.actor_lr\": 0.0005, \"sac.critic_lr\": 0.001, \"sac.gamma\": 0.97}}}}" ;;
  tell) echo "$@" >> {told} ;;
esac
"#,
            d = dir.display(),
            told = told.display()
        ),
    )
    .unwrap();
    std::process::Command::new("chmod")
        .arg("+x")
        .arg(&optuna)
        .status()
        .unwrap();
    let root = dir.join("runs");
    bash(
        "cluster/optuna/ask_tell.sh",
        &["2", base.to_str().unwrap(), root.to_str().unwrap()],
        &[("OPTUNA", optuna.to_str().unwrap())],
    );
    let told = std::fs::read_to_string(&told).unwrap();
    let lines: Vec<&str> = told.lines().collect();
    assert_eq!(lines.len(), 2, "{told}");
    for (n, line) in lines.iter().enumerate() {
        let run = root.join(format!("trial-{n}"));
        let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(cfg.contains("gamma = 0.97"), "{cfg}");
        let score = common::psac(&["sweep", "score", run.to_str().unwrap()], "");
        let value = text(&score.stdout).trim().to_string();
        assert!(
            line.contains(&format!(
                "--trial-number {n} --values {value} --state complete"
            )),
            "{line} (score {value})"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
