//! The cluster examples in cluster/ drive the real psac binary: the Slurm array task script
//! (and, with a stand-in psac and a stand-in `scontrol`, its requeue after an exit 130 and its
//! signal forwarding), the Slurm submitter (with a stand-in `sbatch`), the Ray Jobs submitter
//! (with a stand-in `ray` that unpacks the job's working_dir and runs the entrypoint after `--`
//! in a shell there, as `ray job submit` does on a worker) and the Optuna ask/tell loop (with a
//! stand-in `optuna` that proposes fixed parameters and records what it is told).

mod common;

use common::text;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    common::fresh_dir(&format!("cluster-{name}"))
}

/// Two seeds of the tiny sweep.
fn sweep_file() -> String {
    format!("{}\nseeds = [0, 1]\n", common::TINY_SWEEP_SET)
}

/// `bash cluster/SCRIPT args` in the crate root with the real psac (`PSAC`) on the CPU; `env`
/// adds or overrides variables.
fn bash_command(script: &str, args: &[&str], env: &[(&str, &str)]) -> Command {
    let mut c = Command::new("bash");
    c.arg(Path::new(env!("CARGO_MANIFEST_DIR")).join(script))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("PSAC", env!("CARGO_BIN_EXE_psac"))
        .env("PSAC_DEVICE", "cpu");
    for (k, v) in env {
        c.env(k, v);
    }
    c
}

/// Runs [`bash_command`] and checks that it succeeded.
fn bash(script: &str, args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let out = bash_command(script, args, env).output().unwrap();
    assert!(
        out.status.success(),
        "{script} failed: {}\n{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    out
}

/// Writes an executable script.
fn script(path: &Path, body: &str) {
    std::fs::write(path, body).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).unwrap();
}

/// `PATH` with `dir` first (where the stand-ins for scheduler commands are).
fn path_with(dir: &Path) -> String {
    format!(
        "{}:{}",
        dir.display(),
        std::env::var("PATH").unwrap_or_default()
    )
}

/// A stand-in `scontrol` in `dir/bin` that appends its arguments to `dir/scontrol.log`.
fn stand_in_scontrol(dir: &Path) -> (PathBuf, PathBuf) {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let log = dir.join("scontrol.log");
    script(
        &bin.join("scontrol"),
        &format!("#!/usr/bin/env bash\necho \"$*\" >> '{}'\n", log.display()),
    );
    (bin, log)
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
    // `ray job submit [options] -- ENTRYPOINT...` on a worker: the runtime env's working_dir
    // unpacked into a fresh directory, its files without the executable bit (Ray's zip drops
    // it), and the entrypoint's words joined and run by a shell there; it returns the
    // entrypoint's status. The stand-in records the --runtime-env-json it was given.
    let ray = dir.join("ray");
    let envs = dir.join("runtime-envs.log");
    script(
        &ray,
        &format!(
            r#"#!/usr/bin/env bash
set -euo pipefail
runtime_env=
while [ "$1" != "--" ]; do
  if [ "$1" = --runtime-env-json ]; then runtime_env=$2; shift; fi
  shift
done
shift
echo "$runtime_env" >> '{envs}'
wd=$(python3 -c 'import json, sys; print(json.loads(sys.argv[1])["working_dir"])' "$runtime_env")
job=$(mktemp -d '{dir}/job.XXXXXX')
cp -R "$wd/." "$job/"
find "$job" -type f -exec chmod a-x {{}} +
cd "$job"
exec sh -c "$*"
"#,
            envs = envs.display(),
            dir = dir.display()
        ),
    );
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
    // Every job got a runtime env whose working_dir held psac (the default: a temporary copy
    // of $PSAC, removed once the jobs are done).
    let envs = std::fs::read_to_string(&envs).unwrap();
    let lines: Vec<&str> = envs.lines().collect();
    assert_eq!(lines.len(), 2, "one --runtime-env-json per trial: {envs}");
    for l in &lines {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        let wd = v["working_dir"].as_str().unwrap_or_else(|| panic!("{l}"));
        assert!(
            !Path::new(wd).exists(),
            "the temporary working_dir {wd} is removed"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A stand-in psac that exits 130 (stopped by a signal after writing a checkpoint) makes the
/// array task requeue itself through `scontrol requeue JOBID_TASKID` and end successfully.
#[test]
fn the_slurm_array_task_requeues_itself_after_exit_130() {
    let dir = tmp("slurm-requeue");
    let (bin, log) = stand_in_scontrol(&dir);
    let psac = dir.join("psac");
    script(&psac, "#!/usr/bin/env bash\nexit 130\n");
    let path = path_with(&bin);
    let out = bash(
        "cluster/slurm/sweep.sbatch",
        &[],
        &[
            ("PATH", path.as_str()),
            ("PSAC", psac.to_str().unwrap()),
            ("SWEEP_DIR", dir.to_str().unwrap()),
            ("SLURM_ARRAY_JOB_ID", "4242"),
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_JOB_ID", "4245"),
        ],
    );
    assert_eq!(
        std::fs::read_to_string(&log).unwrap(),
        "requeue 4242_3\n",
        "{}",
        text(&out.stderr)
    );
    // Any other failure is the task's own: no requeue, its status passed on.
    std::fs::remove_file(&log).unwrap();
    script(&psac, "#!/usr/bin/env bash\nexit 1\n");
    let o = bash_command(
        "cluster/slurm/sweep.sbatch",
        &[],
        &[
            ("PATH", path.as_str()),
            ("PSAC", psac.to_str().unwrap()),
            ("SWEEP_DIR", dir.to_str().unwrap()),
            ("SLURM_ARRAY_JOB_ID", "4242"),
            ("SLURM_ARRAY_TASK_ID", "3"),
        ],
    )
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    assert!(!log.exists(), "no requeue after exit 1");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Slurm's SIGTERM reaches the batch shell (`--signal=B:TERM@120`): the shell forwards it to
/// psac, waits for psac to checkpoint and exit 130, and requeues the task.
#[test]
fn the_slurm_array_task_forwards_sigterm_to_psac_and_requeues() {
    let dir = tmp("slurm-signal");
    let (bin, log) = stand_in_scontrol(&dir);
    let (started, got) = (dir.join("started"), dir.join("got-term"));
    let psac = dir.join("psac");
    // Finishing the epoch takes a while: the shell must keep waiting for it.
    script(
        &psac,
        &format!(
            "#!/usr/bin/env bash\ntrap 'sleep 0.3; echo TERM > \"{got}\"; exit 130' TERM\ntouch \"{started}\"\nwhile :; do sleep 0.05; done\n",
            got = got.display(),
            started = started.display()
        ),
    );
    let path = path_with(&bin);
    let child = bash_command(
        "cluster/slurm/sweep.sbatch",
        &[],
        &[
            ("PATH", path.as_str()),
            ("PSAC", psac.to_str().unwrap()),
            ("SWEEP_DIR", dir.to_str().unwrap()),
            ("SLURM_ARRAY_JOB_ID", "77"),
            ("SLURM_ARRAY_TASK_ID", "1"),
        ],
    )
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    let t0 = std::time::Instant::now();
    while !started.exists() {
        assert!(
            t0.elapsed().as_secs() < 30,
            "the stand-in psac did not start"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "sweep.sbatch: {:?}\n{}",
        out.status,
        text(&out.stderr)
    );
    assert!(got.exists(), "psac received the forwarded SIGTERM");
    assert_eq!(std::fs::read_to_string(&log).unwrap(), "requeue 77_1\n");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The collect job gets the same extra sbatch arguments as the array, and a dependency on the
/// array's id alone when `sbatch --parsable` answers `id;cluster`.
#[test]
fn the_slurm_submitter_gives_the_collect_job_the_array_id_and_the_extra_args() {
    let dir = tmp("slurm-submit");
    let file = dir.join("sweep.toml");
    std::fs::write(&file, sweep_file()).unwrap();
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let log = dir.join("sbatch.log");
    script(
        &bin.join("sbatch"),
        &format!(
            "#!/usr/bin/env bash\nprintf '%s\\n' \"$*\" >> '{}'\necho '123;clusterA'\n",
            log.display()
        ),
    );
    let sweep = dir.join("sweep");
    let path = path_with(&bin);
    let out = bash(
        "cluster/slurm/submit.sh",
        &[
            file.to_str().unwrap(),
            sweep.to_str().unwrap(),
            "--partition=debug",
            "--account=proj42",
        ],
        &[("PATH", path.as_str())],
    );
    let calls = std::fs::read_to_string(&log).unwrap();
    let calls: Vec<&str> = calls.lines().collect();
    assert_eq!(calls.len(), 2, "{calls:?}");
    let (array, collect) = (calls[0], calls[1]);
    assert!(array.contains("--array=0-1"), "{array}");
    assert!(array.ends_with("cluster/slurm/sweep.sbatch"), "{array}");
    for call in [array, collect] {
        assert!(
            call.contains("--partition=debug --account=proj42"),
            "{call}"
        );
    }
    assert!(collect.contains("--dependency=afterany:123 "), "{collect}");
    assert!(!collect.contains("clusterA"), "{collect}");
    assert!(collect.contains("sweep collect --out"), "{collect}");
    assert!(
        text(&out.stdout).contains("submitted array job 123 (2 trials)"),
        "{}",
        text(&out.stdout)
    );
    assert!(sweep.join("manifest.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_optuna_loop_tells_optuna_each_runs_score() {
    let dir = tmp("optuna");
    let base = dir.join("base.toml");
    std::fs::write(
        &base,
        "[scenario]\nwires = []\n[env]\nnum_envs = 4\nmax_episode_steps = 16\n[sac]\nhidden = [16, 16]\nbatch_size = 32\nbuffer_size = 2000\n[train]\nalgo = \"dsac\"\nlearning_starts = 64\n[run]\nenv_steps = 128\nepoch_env_steps = 64\n",
    )
    .unwrap();
    let told = dir.join("told.txt");
    let optuna = dir.join("optuna");
    script(
        &optuna,
        &format!(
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
    );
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
