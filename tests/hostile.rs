//! Untrusted files and hostile runs: FIFOs and directories where files belong,
//! planted links, forged policies, checkpoints and sweep files, sizes that would fill memory
//! or run without end, values whose arithmetic stops being exact, line breaks in overrides,
//! endless input lines, and the run directory's lock. Each is a named error (exit 2) or the
//! documented behaviour, and no file outside the run directory is touched.

mod common;

use common::{psac, refused, text, train_small as train};
use psac::config::Config;
use psac::sac::Sac;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Runs psac with `args`, killed (and the test failed) if it does not end within a minute:
/// nothing may wait forever on a FIFO.
fn psac_within(args: &[&str]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("psac {args:?} hung");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

const SMALL: &[&str] = common::SMALL_TRAIN;

#[test]
fn a_fifo_or_a_directory_where_a_file_belongs_is_refused_by_name_not_waited_on() {
    let dir = common::fresh_dir("fifo");
    let fifo = dir.join("config.toml");
    mkfifo(&fifo);
    let f = fifo.to_str().unwrap();
    refused(&psac_within(&["check", "--config", f]), "is a FIFO");
    let d = dir.to_str().unwrap();
    refused(&psac_within(&["check", "--config", d]), "is a directory");
    // A policy, a scenario file and a sweep file likewise.
    refused(&psac_within(&["eval", "--policy", f]), "is a FIFO");
    refused(&psac_within(&["plan", "--scenario", f]), "is a FIFO");
    refused(
        &psac_within(&["sweep", "plan", "--config", f, "--out", d]),
        "is a FIFO",
    );
    // A FIFO as a run's checkpoint: resume refuses it.
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    mkfifo(&run.join("checkpoint.bin"));
    std::fs::write(run.join("config.toml"), "").unwrap();
    let o = psac_within(&["train", "--resume", run.to_str().unwrap()]);
    assert_ne!(o.status.code(), Some(0));
    assert!(text(&o.stderr).contains("is a FIFO"), "{}", text(&o.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn planted_links_are_replaced_never_followed_and_the_lock_file_goes_with_the_run() {
    let dir = common::fresh_dir("links");
    let victim = dir.join("victim");
    std::fs::write(&victim, "precious").unwrap();
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    for name in [".psac.lock", "config.toml", "metrics.jsonl", "psac.json"] {
        std::os::unix::fs::symlink(&victim, run.join(name)).unwrap();
    }
    // Links where a run's files belong look like an earlier run's: refused, then removed by
    // --force (the links, not what they point to).
    refused(
        &train(&run, &["--set", "run.env_steps=320"]),
        "holds an earlier run's files",
    );
    let o = train(&run, &["--set", "run.env_steps=320", "--force"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
    for name in ["config.toml", "metrics.jsonl"] {
        let m = std::fs::symlink_metadata(run.join(name)).unwrap();
        assert!(m.is_file(), "{name} is the run's own file now");
    }
    // The run is over: its lock file is gone, and no temporary is left.
    assert!(!run.join(".psac.lock").exists());
    let names: Vec<String> = std::fs::read_dir(&run)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
    // An evaluation's outputs likewise.
    let out = dir.join("eval");
    std::fs::create_dir_all(&out).unwrap();
    for name in ["eval.json", "trajectory.csv", "motion.png", "motion.gif"] {
        std::os::unix::fs::symlink(&victim, out.join(name)).unwrap();
    }
    let r = run.to_str().unwrap();
    let o = psac(
        &[
            "eval",
            "--checkpoint",
            r,
            "--episodes",
            "2",
            "--out",
            out.to_str().unwrap(),
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn deleting_the_lock_file_does_not_let_a_second_run_in() {
    let dir = common::fresh_dir("lockdel");
    let run = dir.join("run");
    let mut a = vec!["train", "--device", "cpu", "--out", run.to_str().unwrap()];
    a.extend_from_slice(SMALL);
    a.extend_from_slice(&[
        "--set",
        "run.env_steps=640000",
        "--set",
        "sac.hidden=[128,128]",
    ]);
    let mut first = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args(&a)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !run.join(".psac.lock").is_file() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no lock file");
        std::thread::sleep(Duration::from_millis(10));
    }
    std::fs::remove_file(run.join(".psac.lock")).unwrap();
    let second = train(&run, &["--set", "run.env_steps=320"]);
    let _ = first.kill();
    let _ = first.wait();
    refused(&second, "in use by another psac");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn overrides_and_sweep_keys_with_a_line_break_are_refused() {
    refused(
        &psac(&["check", "--set", "env.num_envs=8\nsac.batch_size=64"], ""),
        "control character",
    );
    let dir = common::fresh_dir("newline");
    let file = dir.join("sweep.toml");
    std::fs::write(
        &file,
        format!(
            "{}\nseeds = [0]\n[grid]\n\"sac.actor_lr\\nsac.critic_lr\" = [1e-3]\n",
            common::TINY_SWEEP_SET
        ),
    )
    .unwrap();
    let o = psac(
        &[
            "sweep",
            "plan",
            "--config",
            file.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ],
        "",
    );
    refused(&o, "control character");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sweep_files_that_would_panic_or_never_end_are_refused_by_name() {
    let dir = common::fresh_dir("sweeps");
    let plan = |body: &str| {
        let file = dir.join("s.toml");
        std::fs::write(
            &file,
            format!("{}\nseeds = [0]\n{body}", common::TINY_SWEEP_SET),
        )
        .unwrap();
        psac(
            &[
                "sweep",
                "plan",
                "--config",
                file.to_str().unwrap(),
                "--out",
                dir.join("out").to_str().unwrap(),
            ],
            "",
        )
    };
    refused(
        &plan("samples = 4\n[random]\n\"sac.tau\" = { uniform = [-1.7e308, 1.7e308] }\n"),
        "hi − lo finite",
    );
    let grid: String = (0..9)
        .map(|k| {
            format!(
                "\"sac.hidden.{k}\" = [{}]\n",
                (1..=10)
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
        .collect();
    refused(&plan(&format!("[grid]\n{grid}")), "1000000000 trials");
    refused(
        &plan("samples = 1000000000000\n[random]\n\"sac.tau\" = { uniform = [0.001, 0.01] }\n"),
        "at most 100000 in one sweep",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sizes_that_pass_the_types_but_would_fill_memory_or_never_end_are_refused() {
    for (set, needle) in [
        (
            "train.eval_episodes=1000000000",
            "train.eval_episodes = 1000000000",
        ),
        (
            "psac.perturb_count=4000000000",
            "psac.perturb_count = 4000000000",
        ),
        ("psac.plans=100000000", "psac.plans = 100000000"),
        ("pso.samples=4000000000", "pso.samples = 4000000000"),
        (
            "psac.pretrain_steps=3000000000",
            "psac.pretrain_steps = 3000000000",
        ),
    ] {
        refused(&psac(&["check", "--set", set], ""), needle);
    }
    // The blame for too many gradient steps lands on the key that has them.
    let o = psac(&["check", "--set", "psac.pretrain_steps=3000000000"], "");
    assert!(
        !text(&o.stderr).contains("train.updates_per_step ="),
        "{}",
        text(&o.stderr)
    );
}

#[test]
fn coordinates_whose_squares_overflow_are_refused_not_computed_wrong() {
    // A wire far beyond the arm's reach, through it: the squared lengths would overflow.
    refused(
        &psac(
            &[
                "check",
                "--set",
                "scenario.wires=[{from=[-1e160,30,10],to=[1e160,30,10]}]",
            ],
            "",
        ),
        "scenario.wires[0].from[0] = -1e160",
    );
    let line = r#"{"p1":[-1e160,0,0],"q1":[1e160,0,0],"p2":[0,99,0],"q2":[0,99,1]}"#;
    let o = psac(
        &["model", "segdist", "--device", "cpu"],
        &format!("{line}\n"),
    );
    assert!(o.status.success());
    let out: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).unwrap();
    assert!(out["error"].as_str().unwrap().contains("p1[0]"), "{out}");
    // 1e6 cm is still computed, exactly as before.
    let line = r#"{"p1":[-1e6,0,0],"q1":[1e6,0,0],"p2":[0,99,0],"q2":[0,99,1]}"#;
    let o = psac(
        &["model", "segdist", "--device", "cpu"],
        &format!("{line}\n"),
    );
    let out: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).unwrap();
    assert!(
        (out["distance"].as_f64().unwrap() - 99.0).abs() < 1e-9,
        "{out}"
    );
}

#[test]
fn an_endless_line_is_an_error_line_and_the_lines_before_it_are_kept() {
    let good = r#"{"q":[0,0,0,0,0,0]}"#;
    let mut input = format!("{good}\n").into_bytes();
    input.extend(std::iter::repeat_n(b' ', 3 << 20));
    let o = common::run_bytes(env!("CARGO_BIN_EXE_psac"), &["model", "fk"], &input);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let lines: Vec<serde_json::Value> = text(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(lines[0]["points"].is_array());
    assert!(
        lines[1]["error"].as_str().unwrap().contains("longer than"),
        "{}",
        lines[1]
    );
}

/// A policy file of `config`'s shape, its metadata edited by `edit`, at `path`.
fn forged_policy(
    path: &Path,
    config: &Config,
    edit: impl Fn(
        &mut std::collections::HashMap<String, String>,
        &mut Vec<(String, Vec<f32>, Vec<usize>)>,
    ),
) {
    let device = burn::tensor::Device::flex();
    let sac = Sac::new(
        psac::sac::config::sac_shape(config),
        vec![psac::sac::config::member(config)],
        &device,
    );
    psac::train::policy::export(&sac, path).unwrap();
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let mut meta = header.metadata().clone().unwrap_or_default();
    let mut tensors: Vec<(String, Vec<f32>, Vec<usize>)> = st
        .names()
        .into_iter()
        .map(|n| {
            let v = st.tensor(n).unwrap();
            let data = v
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            (n.to_string(), data, v.shape().to_vec())
        })
        .collect();
    edit(&mut meta, &mut tensors);
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(n, d, s)| {
            (
                n.clone(),
                safetensors::tensor::TensorView::new(
                    safetensors::Dtype::F32,
                    s.clone(),
                    bytemuck::cast_slice(d),
                )
                .unwrap(),
            )
        })
        .collect();
    let out = safetensors::serialize(views, Some(meta)).unwrap();
    std::fs::write(path, out).unwrap();
}

#[test]
fn a_forged_policy_is_refused_by_name_and_a_non_finite_evaluation_is_an_error() {
    let dir = common::fresh_dir("policy");
    let config = Config::default();
    let file = dir.join("p.safetensors");
    let f = file.to_str().unwrap();
    let eval = |f: &str| {
        psac(
            &[
                "eval",
                "--policy",
                f,
                "--episodes",
                "2",
                "--out",
                dir.join("e").to_str().unwrap(),
            ],
            "",
        )
    };
    forged_policy(&file, &config, |m, _| {
        m.insert("hidden".into(), "0".into());
    });
    refused(&eval(f), "metadata `hidden` = \"0\"");
    forged_policy(&file, &config, |m, _| {
        m.insert("hidden".into(), "1000000,1000000".into());
    });
    refused(&eval(f), "metadata `hidden` = \"1000000,1000000\"");
    forged_policy(&file, &config, |m, _| {
        m.insert("log_std_max".into(), "NaN".into());
    });
    refused(&eval(f), "metadata `log_std_max` = NaN");
    // Numbers the actor clips to or divides by (a cap of -1 panicked in the clamp), and the
    // log-std bounds out of order.
    for (key, value, needle) in [
        (
            "clearance_cap",
            "-1",
            "metadata `clearance_cap` = -1: must be > 0",
        ),
        ("log_std_min", "3", "is not below `log_std_max`"),
    ] {
        forged_policy(&file, &config, |m, _| {
            m.insert("clearance_threshold".into(), "10".into());
            m.insert("clearance_cap".into(), "5".into());
            m.insert(key.into(), value.into());
        });
        refused(&eval(f), needle);
    }
    // Finite weights so large that the actions are not: an error, not time-outs.
    forged_policy(&file, &config, |_, ts| {
        for (name, data, _) in ts.iter_mut() {
            if name.starts_with("actor.weight") {
                data.iter_mut()
                    .for_each(|x| *x = if *x >= 0.0 { 3e38 } else { -3e38 });
            }
        }
    });
    refused(&eval(f), "non-finite");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An edit of a checkpoint's header.
type HeaderEdit = Box<dyn Fn(&mut serde_json::Value)>;

/// `src`'s checkpoint with its header edited by `edit` and the checksum recomputed.
fn forge_checkpoint(src: &Path, dst: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let b = std::fs::read(src.join("checkpoint.bin")).unwrap();
    let (mut h, _) = common::checkpoint_header(&b);
    edit(&mut h);
    std::fs::create_dir_all(dst).unwrap();
    std::fs::write(dst.join("checkpoint.bin"), common::with_header(&b, &h)).unwrap();
    std::fs::copy(src.join("config.toml"), dst.join("config.toml")).unwrap();
}

#[test]
fn forged_checkpoint_headers_with_a_valid_checksum_are_refused_by_name() {
    let dir = common::fresh_dir("forged");
    let good = dir.join("good");
    let o = train(&good, &["--set", "run.env_steps=320"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let cases: Vec<(&str, HeaderEdit, &str)> = vec![
        (
            "env-steps",
            Box::new(|h| h["counters"]["env_steps"] = u64::MAX.into()),
            "env_steps = 18446744073709551615",
        ),
        (
            "epoch",
            Box::new(|h| h["counters"]["epoch"] = (u32::MAX as u64).into()),
            "",
        ),
        (
            "adam",
            Box::new(|h| h["adam_steps"][0] = (1u64 << 40).into()),
            "adam_steps[0]",
        ),
        (
            "overlap",
            Box::new(|h| {
                let t = h["tensors"].as_object_mut().unwrap();
                let first = t.values().next().unwrap()["offset"].clone();
                let second = t.keys().nth(1).unwrap().clone();
                t[&second]["offset"] = first;
            }),
            "overlap",
        ),
    ];
    for (name, edit, needle) in cases {
        let run = dir.join(name);
        forge_checkpoint(&good, &run, edit);
        let o = psac(&["train", "--resume", run.to_str().unwrap()], "");
        if needle.is_empty() {
            // Within range (2^32 epochs): accepted or refused, never a panic.
            assert!(
                matches!(o.status.code(), Some(0 | 2)),
                "{name}: {}",
                text(&o.stderr)
            );
            assert!(
                !text(&o.stderr).contains("panicked"),
                "{name}: {}",
                text(&o.stderr)
            );
        } else {
            refused(&o, needle);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A metrics row with every field, `over` replacing some.
fn metrics_row(over: &[(&str, &str)]) -> String {
    let mut fields: Vec<(String, String)> = [
        ("epoch", "1"),
        ("member", "0"),
        ("env_steps", "320"),
        ("updates", "10"),
        ("episodes", "4"),
        ("success_rate", "0.5"),
        ("collision_rate", "0.5"),
        ("out_of_range_rate", "0"),
        ("timeout_rate", "0"),
        ("avg_ep_ret", "1.5"),
        ("q_loss", "2"),
        ("pi_loss", "-1"),
        ("alpha", "0.1"),
        ("entropy", "-3"),
        ("updates_per_s", "10"),
        ("env_steps_per_s", "100"),
        ("wall_s", "3"),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    for (k, v) in over {
        fields.iter_mut().find(|f| f.0 == *k).unwrap().1 = v.to_string();
    }
    let body: Vec<String> = fields.iter().map(|(k, v)| format!("\"{k}\":{v}")).collect();
    format!("{{{}}}\n", body.join(","))
}

#[test]
fn plot_draws_huge_metrics_and_refuses_a_forged_member_id() {
    let dir = common::fresh_dir("plot-huge");
    let d = dir.to_str().unwrap();
    // A metric at 1e308 (an unbounded tick search spins on it): drawn without it.
    let rows = metrics_row(&[]) + &metrics_row(&[("epoch", "2"), ("avg_ep_ret", "1e308")]);
    std::fs::write(dir.join("metrics.jsonl"), rows).unwrap();
    let o = psac_within(&["plot", d]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    // A member id of 1e9 in a file of one row (a curve per possible id would fill 22 GB).
    std::fs::write(
        dir.join("metrics.jsonl"),
        metrics_row(&[("member", "1000000000")]),
    )
    .unwrap();
    refused(
        &psac_within(&["plot", d]),
        "member 1000000000 in a file of 1 rows",
    );
    // Empty metrics: exit 2 from plot as from sweep score.
    std::fs::write(dir.join("metrics.jsonl"), "").unwrap();
    refused(&psac_within(&["plot", d]), "no epochs");
    assert_eq!(psac_within(&["sweep", "score", d]).status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_directory_is_owned_by_its_run() {
    let dir = common::fresh_dir("owned");
    let run = dir.join("run");
    let r = run.to_str().unwrap();
    let o = train(&run, &["--set", "run.env_steps=320"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let config_before = std::fs::read(run.join("config.toml")).unwrap();
    let ckpt_before = std::fs::read(run.join("checkpoint.bin")).unwrap();
    // Commands that write into a directory refuse the run's, and its own files.
    refused(
        &psac(&["pso", "--device", "cpu", "--out", r], ""),
        "holds a training run",
    );
    refused(
        &psac(
            &["eval", "--checkpoint", r, "--episodes", "1", "--out", r],
            "",
        ),
        "holds a training run",
    );
    for own in ["checkpoint.bin", "metrics.jsonl", "config.toml"] {
        let target = run.join(own);
        refused(
            &psac(
                &[
                    "export",
                    "--checkpoint",
                    r,
                    "--out",
                    target.to_str().unwrap(),
                ],
                "",
            ),
            "is a training run's own file",
        );
    }
    assert_eq!(
        std::fs::read(run.join("config.toml")).unwrap(),
        config_before
    );
    assert_eq!(
        std::fs::read(run.join("checkpoint.bin")).unwrap(),
        ckpt_before
    );
    // A run stopped before its first checkpoint leaves files: a fresh run there is refused by
    // name, and --force removes them first (no old best policy left beside the new run).
    std::fs::remove_file(run.join("checkpoint.bin")).unwrap();
    std::fs::write(run.join("best.safetensors"), "old").unwrap();
    let o = train(&run, &["--set", "run.env_steps=320"]);
    refused(
        &o,
        "holds an earlier run's files (metrics.jsonl, metrics.csv, best.safetensors",
    );
    assert!(text(&o.stderr).contains("--force"), "{}", text(&o.stderr));
    let o = train(&run, &["--set", "run.env_steps=320", "--force"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        !run.join("best.safetensors").exists(),
        "the old run's best policy is gone"
    );
    assert!(run.join("checkpoint.bin").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_interrupted_comparison_says_to_run_the_comparison_again() {
    let dir = common::fresh_dir("compare-int");
    let d = dir.to_str().unwrap();
    let mut args = vec![
        "compare",
        "--device",
        "cpu",
        "--seeds",
        "1",
        "--out",
        d,
        "--set",
        "run.env_steps=64000",
    ];
    args.extend_from_slice(SMALL);
    args.extend_from_slice(&[
        "--set",
        "sac.hidden=[128,128]",
        "--set",
        "sac.batch_size=256",
    ]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // D-SAC seed 0 trains first: stop it once it has written an epoch.
    let metrics = dir.join("dsac/seed-0/metrics.jsonl");
    let t0 = Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |s| s.lines().count()) < 1 {
        assert!(t0.elapsed() < Duration::from_secs(300), "no progress");
        assert!(child.try_wait().unwrap().is_none(), "finished too soon");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "SIGINT not honoured"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("run the same psac compare command again"),
        "{err}"
    );
    assert!(!err.contains("psac train --resume"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_whose_config_does_not_load_is_bad_input_for_every_command() {
    let dir = common::fresh_dir("badcfg");
    std::fs::write(dir.join("config.toml"), "garbage = [\n").unwrap();
    let d = dir.to_str().unwrap();
    let out = dir.join("p.safetensors");
    for args in [
        vec!["eval", "--checkpoint", d],
        vec!["export", "--checkpoint", d, "--out", out.to_str().unwrap()],
        vec![
            "check",
            "--config",
            dir.join("config.toml").to_str().unwrap(),
        ],
    ] {
        refused(&psac(&args, ""), "config.toml");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_directory_where_a_run_file_belongs_is_named_once_with_exit_2() {
    let dir = common::fresh_dir("dirfile");
    let good = dir.join("good");
    let o = train(&good, &["--set", "run.env_steps=320"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    for name in ["metrics.jsonl", "checkpoint.bin"] {
        let run = dir.join(name.replace('.', "-"));
        std::fs::create_dir_all(&run).unwrap();
        for f in [
            "config.toml",
            "checkpoint.bin",
            "metrics.jsonl",
            "metrics.csv",
        ] {
            std::fs::copy(good.join(f), run.join(f)).unwrap();
        }
        std::fs::remove_file(run.join(name)).unwrap();
        std::fs::create_dir(run.join(name)).unwrap();
        let o = psac(
            &[
                "train",
                "--resume",
                run.to_str().unwrap(),
                "--env-steps",
                "640",
            ],
            "",
        );
        refused(&o, &format!("{name}: is a directory"));
        assert_eq!(
            text(&o.stderr).matches("is a directory").count(),
            1,
            "{}",
            text(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs psac with `args` under an address-space limit of `limit` bytes (`ulimit -v`), in
/// `dir`.
fn psac_under_limit(limit: u64, args: &[&str], dir: &Path) -> Output {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_psac"));
    cmd.args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // SAFETY: setrlimit is async-signal-safe and touches only the child.
    unsafe {
        cmd.pre_exec(move || {
            let r = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &r) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    cmd.output().unwrap()
}

/// Under `ulimit -v 4000000` (4.1 GB of address space) a size either runs or is refused
/// before anything is allocated, naming the key and the limit (exit 2): never an abort in
/// the middle of the run. The ladders cross the limit (the software adapter's driver maps
/// about 2 GB of its own, so its refusals start lower, checked once the device is open).
#[test]
fn under_an_address_space_limit_every_size_runs_or_is_refused_naming_the_limit() {
    let dir = common::fresh_dir("hostile-ulimit");
    let limit = 4_000_000 * 1024;
    let mut cases: Vec<(String, Vec<String>)> = Vec::new();
    for n in [50_000, 200_000, 800_000, 3_200_000] {
        cases.push((
            format!("rollout --envs {n} (cpu)"),
            format!("rollout --envs {n} --steps 1 --device cpu")
                .split(' ')
                .map(String::from)
                .collect(),
        ));
    }
    for n in [50_000, 800_000] {
        cases.push((
            format!("rollout --envs {n} (software)"),
            format!("rollout --envs {n} --steps 1 --device software")
                .split(' ')
                .map(String::from)
                .collect(),
        ));
    }
    for e in [1_000, 10_000_000] {
        cases.push((
            format!("eval --episodes {e}"),
            format!(
                "eval --policy {} --episodes {e} --out eval-{e}",
                demo_policy(&dir)
            )
            .split(' ')
            .map(String::from)
            .collect(),
        ));
    }
    let (mut ran, mut refused_at_limit) = (0, 0);
    for (what, args) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = psac_under_limit(limit, &args, &dir);
        let err = text(&o.stderr);
        match o.status.code() {
            Some(0) => ran += 1,
            // The limit, or the machine's memory where that is smaller still.
            Some(2) if err.contains("ulimit -v") || err.contains("this machine offers") => {
                refused_at_limit += 1
            }
            _ => panic!(
                "{what} under ulimit -v 4000000: {:?}, neither a run nor a refusal naming the \
                 limit: {err}",
                o.status
            ),
        }
    }
    assert!(ran >= 3, "small sizes run under the limit ({ran} ran)");
    assert!(
        refused_at_limit >= 3,
        "the largest sizes are refused naming the limit ({refused_at_limit} refused)"
    );
}

/// An exported policy of the default config's shape in `dir` (its path).
fn demo_policy(dir: &Path) -> String {
    let file = dir.join("demo.safetensors");
    forged_policy(&file, &Config::default(), |_, _| {});
    file.to_str().unwrap().to_string()
}

/// More instances than the replay ring holds rows: one vector step cannot fit (it panicked in
/// the ring after the run had started, under `ulimit -v` sizes that passed the memory check).
#[test]
fn a_replay_ring_smaller_than_one_vector_step_is_refused_by_name() {
    let o = psac(
        &[
            "check",
            "--set",
            "env.num_envs=2000",
            "--set",
            "sac.buffer_size=1000",
            "--set",
            "sac.batch_size=256",
        ],
        "",
    );
    refused(
        &o,
        "sac.buffer_size = 1000: must be at least env.num_envs = 2000",
    );
}

/// A reader that closes its end early (`psac model fk < big | head -1`) ends psac by SIGPIPE,
/// as it ends any Unix tool, not by a panic on the failed write.
#[test]
fn a_closed_stdout_ends_psac_quietly() {
    use std::io::{BufRead, BufReader, Write};
    use std::os::unix::process::ExitStatusExt;
    let mut child = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args(["model", "fk"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || {
        let line = "{\"q\":[0.1,0.2,0.3,0.4,0.5,0.6]}\n";
        for _ in 0..200_000 {
            if stdin.write_all(line.as_bytes()).is_err() {
                break; // psac has gone
            }
        }
    });
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    out.read_line(&mut first).unwrap();
    assert!(first.contains("points"), "{first}");
    drop(out);
    let o = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert!(!text(&o.stderr).contains("panicked"), "{}", text(&o.stderr));
    assert_eq!(o.status.signal(), Some(libc::SIGPIPE), "{:?}", o.status);
}

/// A parent that blocks SIGINT and SIGTERM (Ray's worker threads do) hands psac that mask: psac
/// unblocks them, so SIGINT during training still checkpoints and exits 130.
#[test]
fn a_signal_blocked_by_the_parent_is_still_honoured() {
    use std::os::unix::process::CommandExt;
    let dir = common::fresh_dir("hostile-sigmask");
    let run = dir.join("run");
    let mut args = vec![
        "train".to_string(),
        "--device".into(),
        "cpu".into(),
        "--out".into(),
        run.to_str().unwrap().into(),
        "--set".into(),
        "run.env_steps=3200000".into(),
    ];
    args.extend(common::SMALL_TRAIN.iter().map(|s| s.to_string()));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_psac"));
    cmd.args(&args).stdout(Stdio::null()).stderr(Stdio::piped());
    // SAFETY: sigprocmask is async-signal-safe and changes only the child.
    unsafe {
        cmd.pre_exec(|| {
            let mut set: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, libc::SIGINT);
            libc::sigaddset(&mut set, libc::SIGTERM);
            libc::sigprocmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
            Ok(())
        });
    }
    let mut child = cmd.spawn().unwrap();
    let t0 = Instant::now();
    while !run.join("checkpoint.bin").is_file() {
        assert!(t0.elapsed() < Duration::from_secs(300), "no checkpoint");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let t1 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t1.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("SIGINT was not honoured: the run went on");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o.stderr));
    let rows = psac::train::metrics::read_rows(&run).unwrap();
    assert!(
        (rows.len() as u64) < 10_000,
        "it stopped, not ran to the end"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// P-SAC's corrective demonstrations are sized at run time (a plan's waypoints are known only
/// once PSO has found it): under `ulimit -v 4000000`, `psac.perturb_count = 4096` (which the
/// config accepts) aborted while D1 grew; it is refused naming the key before the
/// demonstrations are made.
#[test]
fn corrective_demonstrations_beyond_memory_are_refused_by_name() {
    let dir = common::fresh_dir("hostile-perturb");
    // SMALL_TRAIN asks for D-SAC by --set; --algo wins over it.
    let mut args = vec!["train", "--algo", "psac", "--device", "cpu", "--out", "run"];
    args.extend_from_slice(common::SMALL_TRAIN);
    args.extend_from_slice(&[
        "--set",
        "pso.iterations=2",
        "--set",
        "pso.population=16",
        "--set",
        "psac.perturb_count=4096",
    ]);
    let o = psac_under_limit(4_000_000 * 1024, &args, &dir);
    refused(&o, "psac.perturb_count = 4096 (a plan of");
    assert!(text(&o.stderr).contains("ulimit -v"), "{}", text(&o.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}
