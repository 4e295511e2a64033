//! `psac train`, `psac eval` and `psac plot` on the CPU path: outputs, exact resume after
//! SIGKILL, and the non-finite stop.

mod common;

use common::{psac, text};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A small, quick run (see common::SMALL_TRAIN).
const SMALL: &[&str] = common::SMALL_TRAIN;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("psac-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn rows(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A row without its timing columns (which differ between runs).
fn strip(mut v: Value) -> Value {
    for k in ["updates_per_s", "env_steps_per_s", "wall_s", "unix_time"] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

fn train_args<'a>(out: &'a str, steps: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec!["train", "--device", "cpu", "--out", out, "--set", steps];
    a.extend_from_slice(SMALL);
    a.extend_from_slice(extra);
    a
}

/// `DIR/episodes.csv` (as Stable-Baselines3's Monitor writes: a `#` JSON line with `t_start`,
/// then `r,l,t,...`) holds each epoch's episodes: as many as its metrics row counts, ending
/// within the epoch, their mean return its AverageEpRet and their outcomes its rates.
fn assert_episodes_match_rows(dir: &Path) {
    let text = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    let first: Value =
        serde_json::from_str(text.lines().next().unwrap().trim_start_matches('#')).unwrap();
    assert!(
        first["t_start"].as_f64().is_some() && first["env_id"] == "psac",
        "{first}"
    );
    assert_eq!(
        text.lines().nth(1).unwrap(),
        "r,l,t,env_step,member,instance,outcome"
    );
    let eps = psac::train::metrics::read_episodes(dir).unwrap();
    let rows = psac::train::metrics::read_rows(dir).unwrap();
    let mut before = 0;
    let mut seen = 0;
    for row in &rows {
        let mine: Vec<_> = eps
            .iter()
            .filter(|e| e.env_step > before && e.env_step <= row.env_steps)
            .collect();
        assert_eq!(mine.len() as u64, row.episodes, "epoch {}", row.epoch);
        seen += mine.len();
        if !mine.is_empty() {
            let mean = mine.iter().map(|e| e.r).sum::<f64>() / mine.len() as f64;
            let want = row.avg_ep_ret.unwrap();
            assert!(
                (mean - want).abs() <= 1e-9 * want.abs().max(1.0),
                "{mean} vs {want}"
            );
            let success = mine.iter().filter(|e| e.outcome == "success").count() as f64;
            assert_eq!(Some(success / mine.len() as f64), row.success_rate);
            assert!(mine
                .iter()
                .all(|e| e.l >= 1 && e.instance < 16 && e.member == 0));
        }
        before = row.env_steps;
    }
    assert_eq!(seen, eps.len(), "every episode falls in an epoch");
    assert!(seen > 0, "episodes ended");
}

#[test]
fn train_writes_metrics_config_checkpoint_and_eval_and_plot_read_them() {
    let dir = tmp("smoke");
    let d = dir.to_str().unwrap();
    let out = psac(&train_args(d, "run.env_steps=1000", &[]), "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let r = rows(&dir);
    // 1000 env steps at 320 per epoch: epochs of 320, 320, 320 and a last one of 40 (rounded up
    // to whole vector steps of 16).
    assert_eq!(r.len(), 4);
    for (i, row) in r.iter().enumerate() {
        assert_eq!(row["epoch"], i as u64 + 1);
        assert_eq!(row["member"], 0);
    }
    assert_eq!(r[3]["env_steps"], 1008);
    assert_episodes_match_rows(&dir);
    // No update before learning_starts; then one per vector step.
    assert_eq!(r[0]["updates"], 0);
    assert!(r[0]["q_loss"].is_null());
    assert_eq!(r[3]["updates"], (1008 - 320) / 16);
    assert!(r[3]["q_loss"].as_f64().unwrap().is_finite());
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    assert!(csv.starts_with("epoch,member,env_steps,updates,episodes,success_rate"));
    let saved = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(saved.contains("num_envs = 16") && saved.contains("algo = \"dsac\""));
    assert!(dir.join("checkpoint.bin").is_file());
    // A second fresh run into the same directory is refused (it would lose the first).
    let again = psac(&train_args(d, "run.env_steps=1000", &[]), "");
    assert_eq!(again.status.code(), Some(2));
    assert!(
        text(&again.stderr).contains("--resume"),
        "{}",
        text(&again.stderr)
    );

    let ev = psac(
        &["eval", "--checkpoint", d, "--episodes", "3", "--json"],
        "",
    );
    assert!(ev.status.success(), "{}", text(&ev.stderr));
    let report: Value = serde_json::from_str(&text(&ev.stdout)).unwrap();
    assert_eq!(report["episodes"], 3);
    assert_eq!(report["per_episode"].as_array().unwrap().len(), 3);
    for f in [
        "eval.json",
        "trajectory.csv",
        "joints.png",
        "joints.svg",
        "motion.png",
        "motion.svg",
        "motion.gif",
    ] {
        assert!(dir.join("eval-1").join(f).is_file(), "{f}");
    }
    let gif = std::fs::read(dir.join("eval-1/motion.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a", "an animation of the episode");
    let svg = std::fs::read_to_string(dir.join("eval-1/motion.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("x (cm)") && svg.contains("end-effector path"));
    // Titled by the run's method (this one is D-SAC: SMALL sets it).
    assert!(svg.contains("D-SAC policy"), "the figure names the method");
    let traj = std::fs::read_to_string(dir.join("eval-1/trajectory.csv")).unwrap();
    let steps0 = report["per_episode"][0]["steps"].as_u64().unwrap() as usize;
    assert_eq!(
        traj.lines().count(),
        steps0 + 2,
        "header, start, one row per step"
    );
    // A second evaluation goes to a fresh directory: the first is kept as it was.
    let first = std::fs::read(dir.join("eval-1/eval.json")).unwrap();
    let ev2 = psac(
        &["eval", "--checkpoint", d, "--episodes", "2", "--json"],
        "",
    );
    assert!(ev2.status.success(), "{}", text(&ev2.stderr));
    assert!(dir.join("eval-2/eval.json").is_file());
    assert_eq!(std::fs::read(dir.join("eval-1/eval.json")).unwrap(), first);
    // On the fixed scenario from its exact start the deterministic policy repeats one
    // episode: the summary says so, and how to vary it; with start noise it does not.
    let txt = psac(&["eval", "--checkpoint", d, "--episodes", "2"], "");
    assert!(
        text(&txt.stdout).contains("every episode is the same one"),
        "{}",
        text(&txt.stdout)
    );
    let noisy = psac(
        &[
            "eval",
            "--checkpoint",
            d,
            "--episodes",
            "2",
            "--set",
            "env.start_noise=0.05",
        ],
        "",
    );
    assert!(noisy.status.success(), "{}", text(&noisy.stderr));
    assert!(!text(&noisy.stdout).contains("every episode is the same one"));

    let p = psac(&["plot", d], "");
    assert!(p.status.success(), "{}", text(&p.stderr));
    assert!(dir.join("learning_curves.png").is_file());
    let svg = std::fs::read_to_string(dir.join("learning_curves.svg")).unwrap();
    assert!(svg.contains("env steps") && svg.contains("fraction of episodes"));
    // One quantity per axis: each loss and α and the entropy on its own panel.
    for title in [
        "Critic loss",
        "Actor loss",
        "Temperature α",
        "Policy entropy",
    ] {
        assert!(svg.contains(title), "{title}");
    }
    assert!(!svg.contains("Temperature and entropy") && !svg.contains(">Losses<"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_killed_mid_way_resumes_exactly() {
    let budget = "run.env_steps=6400"; // 20 epochs of 320
    let a = tmp("resume-a");
    // Networks large enough that the run lasts a few seconds (it must be killed mid-way).
    let slow = [
        "--set",
        "sac.hidden=[128,128]",
        "--set",
        "sac.batch_size=256",
        "--set",
        "train.updates_per_step=4",
    ];
    // The uninterrupted run.
    let out = psac(&train_args(a.to_str().unwrap(), budget, &slow), "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let want: Vec<Value> = rows(&a).into_iter().map(strip).collect();
    assert_eq!(want.len(), 20);

    // The same run SIGKILLed four times, each at a random instant once it has written a few
    // more rows (mid-epoch, mid-checkpoint or between), and resumed after each kill.
    let b = tmp("resume-b");
    let bs = b.to_str().unwrap();
    let mut rng = common::seeded("resume-kills");
    let mut args: Vec<&str> = train_args(bs, budget, &slow);
    let resume_args = ["train", "--resume", bs];
    for (kill, after_rows) in [3usize, 7, 11, 15].into_iter().enumerate() {
        let mut child = Command::new(env!("CARGO_BIN_EXE_psac"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        loop {
            let n =
                std::fs::read_to_string(b.join("metrics.jsonl")).map_or(0, |s| s.lines().count());
            if n >= after_rows {
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(300),
                "the run made no progress"
            );
            assert!(
                child.try_wait().unwrap().is_none(),
                "the run finished before kill {kill} ({n} rows)"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        // A random moment within the next epoch.
        let wait = rand::Rng::random_range(&mut rng, 0..150);
        std::thread::sleep(Duration::from_millis(wait));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        assert!(rows(&b).len() < 20, "kill {kill} came after the end");
        args = resume_args.to_vec();
    }
    let out = psac(&resume_args, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let got: Vec<Value> = rows(&b).into_iter().map(strip).collect();
    // No gap, no duplicate, and every cell (but the timing ones) exactly as in the run that
    // was never stopped: serde_json reads each float back bit for bit.
    let epochs: Vec<u64> = got.iter().map(|r| r["epoch"].as_u64().unwrap()).collect();
    assert_eq!(epochs, (1..=20).collect::<Vec<u64>>());
    for (g, w) in got.iter().zip(&want) {
        for (k, v) in w.as_object().unwrap() {
            match (v.as_f64(), g[k].as_f64()) {
                (Some(x), Some(y)) => assert_eq!(x.to_bits(), y.to_bits(), "{k}: {x} vs {y}"),
                _ => assert_eq!(&g[k], v, "{k}"),
            }
        }
    }
    // episodes.csv too: every episode once, as in the run never stopped (but its wall time).
    let eps = |d: &Path| -> Vec<(u64, usize, u32, u64, String)> {
        psac::train::metrics::read_episodes(d)
            .unwrap()
            .into_iter()
            .map(|e| (e.r.to_bits(), e.instance, e.l, e.env_step, e.outcome))
            .collect()
    };
    assert_eq!(eps(&b), eps(&a));
    assert_episodes_match_rows(&b);
    // metrics.csv holds the same rows, cell for cell.
    let csv = psac::train::metrics::read_csv(&b).unwrap();
    let json = psac::train::metrics::read_rows(&b).unwrap();
    assert_eq!(csv, json);
    assert_eq!(csv.len(), 20);
    // Resuming a finished run has nothing left to do and changes nothing.
    let out = psac(&resume_args, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(rows(&b).into_iter().map(strip).collect::<Vec<_>>(), want);
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn a_non_finite_loss_stops_the_run_and_keeps_the_last_good_checkpoint() {
    let dir = tmp("nan");
    let d = dir.to_str().unwrap();
    // Epoch 1 is warm-up (no updates) and is checkpointed; absurd learning rates then blow up.
    let out = psac(
        &train_args(
            d,
            "run.env_steps=1600",
            &["--set", "sac.critic_lr=1e30", "--set", "sac.actor_lr=1e30"],
        ),
        "",
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(err.contains("became non-finite at gradient step"), "{err}");
    assert!(err.contains("last good checkpoint"), "{err}");
    assert!(dir.join("checkpoint.bin").is_file());
    // The kept checkpoint evaluates (its weights are finite).
    let ev = psac(
        &["eval", "--checkpoint", d, "--episodes", "2", "--json"],
        "",
    );
    assert!(ev.status.success(), "{}", text(&ev.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_train_input_is_named() {
    let out = psac(
        &["train", "--device", "cpu", "--set", "run.epoch_env_steps=0"],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("run.epoch_env_steps = 0"),
        "{}",
        text(&out.stderr)
    );
    let missing = tmp("missing");
    let out = psac(&["train", "--resume", missing.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("no config.toml"),
        "{}",
        text(&out.stderr)
    );
    let out = psac(&["eval", "--checkpoint", missing.to_str().unwrap()], "");
    assert_ne!(out.status.code(), Some(0));
}

#[test]
fn compare_writes_the_report_and_the_table_as_data() {
    let dir = tmp("compare");
    let d = dir.to_str().unwrap();
    // The budget in the base file, and a method of its own budget laid over it.
    std::fs::create_dir_all(&dir).unwrap();
    let (base, short) = (dir.join("base.toml"), dir.join("short.toml"));
    std::fs::write(&base, "[run]\nenv_steps = 960\n").unwrap();
    std::fs::write(
        &short,
        "[train]\nalgo = \"dsac\"\n\n[run]\nenv_steps = 640\n",
    )
    .unwrap();
    let method = format!("short={}", short.display());
    let mut args = vec![
        "compare",
        "--device",
        "cpu",
        "--seeds",
        "2",
        "--out",
        d,
        "--config",
        base.to_str().unwrap(),
        "--method",
        &method,
    ];
    args.extend_from_slice(SMALL);
    args.extend_from_slice(&[
        "--set",
        "psac.pretrain_steps=20",
        "--set",
        "psac.random_transitions=320",
    ]);
    let out = psac(&args, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("compare.json")).unwrap()).unwrap();
    let methods = report["methods"].as_array().unwrap();
    let names: Vec<&str> = methods
        .iter()
        .map(|m| m["method"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["pso", "dsac", "psac", "short"]);
    for m in methods {
        for key in [
            "final_avg_ep_ret",
            "ci95",
            "eval_success_rate",
            "eval_collision_rate",
        ] {
            assert!(
                m[key].as_f64().is_some_and(f64::is_finite),
                "{}: {key} = {}",
                m["method"],
                m[key]
            );
        }
        for key in ["steps_to_first_success", "steps_to_90pct_success"] {
            assert!(m.get(key).is_some(), "{key} missing");
        }
    }
    // PSO's plan reaches the goal collision-free on every seed.
    assert_eq!(methods[0]["eval_success_rate"], 1.0);
    // Each learner's best seed is exported and judged from noisy starts too.
    for m in &methods[1..] {
        let file = m["policy"].as_str().unwrap();
        assert!(dir.join(file).is_file(), "{file}");
        assert!(m["noisy_start_success_rate"].as_f64().is_some());
        assert!(m["best_seed"].as_u64().is_some());
    }
    assert!(methods[0]["policy"].is_null());
    assert!(
        methods[0]["steps_to_first_success"].is_null(),
        "PSO takes no env steps"
    );
    // The same budget and seeds for both learners: 3 epochs each, two seeds; the method's
    // own budget for it.
    for (algo, budget) in [("dsac", 960), ("psac", 960), ("short", 640)] {
        for s in 0..2 {
            let r = rows(&dir.join(algo).join(format!("seed-{s}")));
            assert_eq!(r.last().unwrap()["env_steps"], budget, "{algo} seed {s}");
        }
    }
    // Every env transition and update counted: P-SAC's pre-fill from its psac.json, the same
    // in every seed's file, and none for D-SAC.
    let f = |v: &Value| v.as_f64().unwrap();
    let (pso_b, dsac_b, psac_b) = (
        &methods[0]["budget"],
        &methods[1]["budget"],
        &methods[2]["budget"],
    );
    assert_eq!(f(&dsac_b["env_transitions_online"]), 960.0);
    assert_eq!(f(&methods[3]["budget"]["env_transitions_online"]), 640.0);
    assert_eq!(f(&dsac_b["env_transitions_prefill"]), 0.0);
    assert_eq!(f(&dsac_b["env_transitions_total"]), 960.0);
    assert_eq!(f(&dsac_b["updates_pretrain"]), 0.0);
    assert_eq!(f(&dsac_b["pso_evaluations"]), 0.0);
    assert!(f(&dsac_b["updates_online"]) > 0.0);
    let mut prefill = 0.0;
    for s in 0..2 {
        let p: Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("psac/seed-{s}/psac.json"))).unwrap(),
        )
        .unwrap();
        let parts = [
            "plan_replay_transitions",
            "corrective_transitions",
            "random",
        ];
        let sum: f64 = parts.iter().map(|k| f(&p[*k])).sum();
        assert_eq!(f(&p["env_transitions"]), sum, "seed {s}: {p}");
        // Discarded demonstrations count too: at least the kept rows.
        assert!(f(&p["corrective_transitions"]) >= f(&p["corrective_rows"]));
        assert!(f(&p["plan_replay_transitions"]) >= f(&p["plan_rows"]));
        assert_eq!(f(&p["random"]), 320.0);
        assert!(f(&p["pso_evaluations"]) > 0.0);
        prefill += f(&p["env_transitions"]) / 2.0;
    }
    assert_eq!(f(&psac_b["env_transitions_prefill"]), prefill);
    assert_eq!(f(&psac_b["env_transitions_total"]), prefill + 960.0);
    assert_eq!(f(&psac_b["updates_pretrain"]), 20.0);
    assert_eq!(
        f(&psac_b["updates_total"]),
        20.0 + f(&psac_b["updates_online"])
    );
    assert!(f(&pso_b["pso_evaluations"]) > 0.0 && f(&pso_b["env_transitions_total"]) == 0.0);
    if let Some(online) = methods[2]["steps_to_90pct_success"].as_f64() {
        let all = f(&methods[2]["env_transitions_to_90pct_success"]);
        assert!(all > online, "{all} vs {online}");
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| method | final AverageEpRet (last epoch) ± 95% CI"));
    assert!(
        md.contains("| method | env transitions online | before online | total |"),
        "{md}"
    );
    // What made it: in the data and in the report.
    common::assert_provenance(&report["provenance"], Some("cpu"));
    assert!(
        md.contains(&format!(
            "Written by psac {} (commit {}",
            psac::files::provenance::VERSION,
            psac::files::provenance::GIT_COMMIT
        )),
        "{md}"
    );
    assert!(md.contains("## Verdict") && md.contains("```toml"));
    assert!(md.contains("budget of their own (online env steps per training run): short 640."));
    assert!(dir.join("learning_curves.png").is_file() && dir.join("joints.png").is_file());
    // The same command again: every run is finished, nothing trained or resumed.
    let rerun_trains_nothing = || {
        let again = psac(&args, "");
        let err = text(&again.stderr);
        assert!(again.status.success(), "{err}");
        assert!(
            !err.contains("training") && !err.contains("resuming"),
            "{err}"
        );
    };
    // Run again: the table is the same; a method whose budget is not the base's is finished
    // at its own.
    rerun_trains_nothing();
    // Every seed kept its final actor; with the checkpoints gone (a committed study on a
    // clone), the runs are reused from those, evaluated again to the same figures.
    let evals = |dir: &std::path::Path| -> Vec<String> {
        ["dsac", "psac", "short"]
            .iter()
            .flat_map(|m| (0..2).map(move |s| format!("{m}/seed-{s}")))
            .map(|run| std::fs::read_to_string(dir.join(run).join("eval/eval.json")).unwrap())
            .collect()
    };
    let judged = |dir: &std::path::Path| -> Vec<Value> {
        let report: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("compare.json")).unwrap())
                .unwrap();
        let keys = [
            "eval_success_rate",
            "noisy_start_success_rate",
            "best_seed",
            "budget",
        ];
        report["methods"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|m| keys.map(|k| m[k].clone()))
            .collect()
    };
    let (evals_before, judged_before) = (evals(&dir), judged(&dir));
    let exported_before = std::fs::read(dir.join("psac.safetensors")).unwrap();
    for m in ["dsac", "psac", "short"] {
        for s in 0..2 {
            let run = dir.join(m).join(format!("seed-{s}"));
            assert!(run.join("policy.safetensors").is_file(), "{m} seed {s}");
            std::fs::remove_file(run.join("checkpoint.bin")).unwrap();
        }
    }
    rerun_trains_nothing();
    assert_eq!(evals(&dir), evals_before);
    assert_eq!(judged(&dir), judged_before);
    assert_eq!(
        std::fs::read(dir.join("psac.safetensors")).unwrap(),
        exported_before
    );
    // The figures again from the files alone: nothing trained or evaluated, the report kept.
    let report_before = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for f in ["learning_curves.png", "joints.png", "learning_curves.svg"] {
        std::fs::remove_file(dir.join(f)).unwrap();
    }
    let mut only = args.clone();
    only.push("--figures-only");
    let out = psac(&only, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("learning_curves.png"));
    for f in ["learning_curves.png", "joints.png", "learning_curves.svg"] {
        assert!(dir.join(f).is_file(), "{f} drawn again");
    }
    assert_eq!(
        std::fs::read_to_string(dir.join("report.md")).unwrap(),
        report_before
    );
    // A run's missing trajectory is named.
    std::fs::remove_file(dir.join("short/seed-0/eval/trajectory.csv")).unwrap();
    let out = psac(&only, "");
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("short/seed-0/eval/trajectory.csv"),
        "{}",
        text(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn compare_judges_every_method_and_pso_on_heldout_and_out_of_distribution_scenarios() {
    let dir = tmp("compare-heldout");
    let d = dir.to_str().unwrap();
    let mut args = vec![
        "compare",
        "--device",
        "cpu",
        "--seeds",
        "1",
        "--out",
        d,
        "--heldout-seed",
        "77",
        "--heldout-scenarios",
        "6",
        "--recheck-draws",
        "2",
        "--ood",
        "scenario.random.wires_min=3",
        "--ood",
        "scenario.random.wires_max=3",
        "--noise-eval",
        "0",
        "--set",
        "run.env_steps=640",
        "--set",
        "scenario.distribution=random",
        "--set",
        "scenario.count=8",
    ];
    args.extend_from_slice(SMALL);
    args.extend_from_slice(&[
        "--set",
        "psac.pretrain_steps=20",
        "--set",
        "psac.random_transitions=320",
        "--set",
        "psac.perturb_count=1",
        "--set",
        "pso.iterations=20",
    ]);
    // A bad out-of-distribution override is refused before anything runs.
    let mut bad = args.clone();
    bad.extend_from_slice(&["--ood", "scenario.random.wires_max=-1"]);
    let out = psac(&bad, "");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("wires_max"),
        "{}",
        text(&out.stderr)
    );
    // The selection draw must be another than the held-out one.
    let mut same = args.clone();
    same.extend_from_slice(&["--select-seed", "77"]);
    let out = psac(&same, "");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("--select-seed") && text(&out.stderr).contains("77"),
        "{}",
        text(&out.stderr)
    );
    assert!(!dir.join("dsac").exists());
    let out = psac(&args, "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("compare.json")).unwrap()).unwrap();
    // Each learner's seed ran on the selection draw (seed 78 by default); its exported policy
    // on the two further draws (79, 80), whose figures `psac eval --policy` reproduces.
    for m in &report["methods"].as_array().unwrap()[1..] {
        let sel = m["selection"].as_array().unwrap();
        assert_eq!(sel.len(), 1, "{}", m["method"]);
        assert_eq!(sel[0]["episodes"], 6);
        let re = m["recheck"].as_array().unwrap();
        let seeds: Vec<u64> = re
            .iter()
            .map(|c| c["scenario_seed"].as_u64().unwrap())
            .collect();
        assert_eq!(seeds, [79, 80], "{}", m["method"]);
        let file = dir.join(m["policy"].as_str().unwrap());
        let config = dir.join("config.toml");
        let eval_out = dir.join("eval-79");
        let out = psac(
            &[
                "eval",
                "--policy",
                file.to_str().unwrap(),
                "--config",
                config.to_str().unwrap(),
                "--scenarios",
                "6",
                "--scenario-seed",
                "79",
                "--device",
                "cpu",
                "--json",
                "--out",
                eval_out.to_str().unwrap(),
            ],
            "",
        );
        assert!(out.status.success(), "{}", text(&out.stderr));
        let e: Value = serde_json::from_str(&text(&out.stdout)).unwrap();
        for k in ["success", "collision", "out_of_range", "timeout"] {
            assert_eq!(
                e["policy"][k]["count"], re[0]["outcomes"][k]["count"],
                "{} {k}",
                m["method"]
            );
        }
    }
    assert!(report["methods"][0]["selection"]
        .as_array()
        .unwrap()
        .is_empty());
    for m in report["methods"].as_array().unwrap() {
        for set in ["heldout", "ood"] {
            let list = m[set].as_array().unwrap();
            assert_eq!(list.len(), 1, "{} {set}", m["method"]);
            let o = &list[0];
            assert_eq!(o["episodes"], 6);
            let counted: u64 = ["success", "collision", "out_of_range", "timeout"]
                .iter()
                .map(|k| o[k]["count"].as_u64().unwrap())
                .sum();
            assert_eq!(counted, 6, "{} {set}: {o}", m["method"]);
            let r = &o["success"];
            assert!(
                r["lo"].as_f64() <= r["rate"].as_f64() && r["rate"].as_f64() <= r["hi"].as_f64()
            );
        }
        assert_eq!(
            m["heldout_success_rate"],
            m["heldout"][0]["success"]["rate"]
        );
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("### Held-out scenarios") && md.contains("### Out of distribution"));
    assert!(md.contains("`scenario.random.wires_max=3`") && md.contains("0 (exported)"));
    assert!(
        md.contains("### Choosing the exported policy")
            && md.contains("scenario.random.seed = 78")
            && md.contains("### The exported policies on other draws")
            && md.contains("scenario.random.seed = 79, 80"),
        "{md}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigint_checkpoints_the_epoch_and_the_run_resumes() {
    let dir = tmp("sigint");
    let d = dir.to_str().unwrap();
    let slow = [
        "--set",
        "sac.hidden=[128,128]",
        "--set",
        "sac.batch_size=256",
        "--set",
        "train.checkpoint_every=1000",
    ];
    let child = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args(train_args(d, "run.env_steps=6400", &slow))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while std::fs::read_to_string(dir.join("metrics.jsonl")).map_or(0, |s| s.lines().count()) < 2 {
        assert!(t0.elapsed() < Duration::from_secs(300), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Only the final checkpoint is scheduled (checkpoint_every = 1000): SIGINT must write one.
    assert!(!dir.join("checkpoint.bin").exists());
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("interrupted after epoch"),
        "{}",
        text(&out.stderr)
    );
    let done = rows(&dir).len();
    assert!(done < 20 && dir.join("checkpoint.bin").is_file());
    let out = psac(&["train", "--resume", d], "");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let epochs: Vec<u64> = rows(&dir)
        .iter()
        .map(|r| r["epoch"].as_u64().unwrap())
        .collect();
    assert_eq!(epochs, (1..=20).collect::<Vec<u64>>());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The algorithm comes from `--algo` when given, else from the config: its file or `--set`;
/// with neither it is P-SAC, the product's job.
#[test]
fn the_algorithm_is_chosen_by_the_flag_the_config_file_or_set_and_defaults_to_p_sac() {
    let dir = tmp("algo");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("dsac.toml");
    std::fs::write(&file, "[train]\nalgo = \"dsac\"\n").unwrap();
    let f = file.to_str().unwrap();
    // SMALL without its algo; a cheap P-SAC: one plan, few pre-training steps, one epoch.
    let small: Vec<&str> = SMALL
        .chunks(2)
        .filter(|kv| kv[1] != "train.algo=dsac")
        .flatten()
        .copied()
        .collect();
    assert_eq!(small.len() + 2, SMALL.len(), "SMALL sets the algo once");
    let cheap = [
        "--set",
        "psac.plans=1",
        "--set",
        "psac.perturb_count=0",
        "--set",
        "psac.pretrain_steps=2",
        "--set",
        "psac.random_transitions=64",
        "--set",
        "pso.iterations=20",
        "--set",
        "pso.population=32",
    ];
    let cases: [(&str, &[&str], &str); 5] = [
        ("default", &[], "psac"),
        ("flag", &["--algo", "dsac"], "dsac"),
        ("file", &["--config", f], "dsac"),
        ("set", &["--set", "train.algo=dsac"], "dsac"),
        ("flag-over-file", &["--config", f, "--algo", "psac"], "psac"),
    ];
    for (name, how, want) in cases {
        let out = dir.join(name);
        let o_s = out.to_str().unwrap();
        let mut a = vec![
            "train",
            "--device",
            "cpu",
            "--out",
            o_s,
            "--set",
            "run.env_steps=320",
        ];
        a.extend_from_slice(&small);
        a.extend_from_slice(how);
        a.extend_from_slice(&cheap);
        let o = psac(&a, "");
        assert!(o.status.success(), "{name}: {}", text(&o.stderr));
        let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
        assert!(
            saved.contains(&format!("algo = \"{want}\"")),
            "{name}: config.toml has {}",
            saved
                .lines()
                .find(|l| l.starts_with("algo"))
                .unwrap_or("no algo")
        );
        let label = if want == "psac" {
            "training P-SAC"
        } else {
            "training D-SAC"
        };
        assert!(
            text(&o.stderr).contains(label),
            "{name}: {}",
            text(&o.stderr)
        );
        assert_eq!(out.join("psac.json").is_file(), want == "psac", "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without a terminal (a batch job) every epoch is one plain log line on stderr, warm-up
/// epochs say so, and RUST_LOG can silence them.
#[test]
fn without_a_terminal_each_epoch_is_one_progress_line() {
    let dir = tmp("lines");
    let d = dir.to_str().unwrap();
    let o = psac(&train_args(d, "run.env_steps=1000", &[]), "");
    assert!(o.status.success(), "{}", text(&o.stderr));
    let err = text(&o.stderr);
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("psac::progress"))
        .collect();
    assert_eq!(lines.len(), 4, "{err}");
    for (i, (l, steps)) in lines.iter().zip([320, 640, 960, 1008]).enumerate() {
        assert!(l.contains(" INFO psac::progress: epoch"), "{l}");
        assert!(!l.contains('\x1b'), "colour codes in a log file: {l:?}");
        let epoch = format!("epoch {}", i + 1);
        assert!(l.contains(&epoch), "{l}");
        assert!(l.contains(&format!("env steps {steps}/1000")), "{l}");
        for field in [
            "success ",
            "collision ",
            "AvgEpRet ",
            "steps/s",
            "updates/s",
            "ETA ",
        ] {
            assert!(l.contains(field), "{field} missing: {l}");
        }
        // Epoch 1 is all random actions (train.learning_starts = 320).
        assert_eq!(l.contains("(warm-up: random actions)"), i == 0, "{l}");
    }
    let quiet = dir.join("quiet");
    let mut c = Command::new(env!("CARGO_BIN_EXE_psac"));
    c.args(train_args(
        quiet.to_str().unwrap(),
        "run.env_steps=640",
        &[],
    ))
    .env("RUST_LOG", "error");
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        !text(&o.stderr).contains("psac::progress"),
        "{}",
        text(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without --out each run gets a fresh numbered directory; --seed and --env-steps set
/// run.seed and run.env_steps.
#[test]
fn runs_without_out_get_fresh_numbered_directories() {
    let dir = tmp("numbered");
    let base = dir.join("runs/psac");
    let set = format!("run.out_dir={}", base.display());
    for n in 1..=2 {
        let mut a = vec!["train", "--device", "cpu", "--set", &set];
        a.extend_from_slice(SMALL);
        a.extend_from_slice(&["--seed", "7", "--env-steps", "320"]);
        let o = psac(&a, "");
        assert!(o.status.success(), "{}", text(&o.stderr));
        let run = dir.join(format!("runs/psac-{n}"));
        assert!(
            run.join("checkpoint.bin").is_file(),
            "run {n} in {}",
            run.display()
        );
        let saved = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(saved.contains("seed = 7"), "{saved}");
        assert!(saved.contains("env_steps = 320"), "{saved}");
        assert!(
            saved.contains(&format!("out_dir = \"{}\"", run.display())),
            "{saved}"
        );
        assert_eq!(rows(&run).last().unwrap()["env_steps"], 320);
    }
    assert!(!dir.join("runs/psac").exists() && !dir.join("runs/psac-3").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// train.eval_every: eval columns in the metrics at each multiple and at the end, the best
/// policy kept; metrics.csv reads back to exactly the JSON rows; the TensorBoard file's
/// records pass their CRCs and hold every row's scalars.
#[test]
fn periodic_evaluation_keeps_the_best_policy_and_every_sink_holds_the_rows() {
    let dir = tmp("evalevery");
    let d = dir.to_str().unwrap();
    let o = psac(
        &train_args(
            d,
            "run.env_steps=1000",
            &[
                "--set",
                "train.eval_every=640",
                "--set",
                "train.eval_episodes=3",
            ],
        ),
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let r = psac::train::metrics::read_rows(&dir).unwrap();
    let evaluated: Vec<u64> = r
        .iter()
        .filter(|x| x.eval_success_rate.is_some())
        .map(|x| x.epoch)
        .collect();
    // 640 is crossed in epoch 2; epoch 4 ends the run.
    assert_eq!(evaluated, vec![2, 4]);
    for x in &r {
        assert_eq!(x.eval_return.is_some(), x.eval_success_rate.is_some());
        if let Some(s) = x.eval_success_rate {
            assert!((0.0..=1.0).contains(&s) && (s * 3.0).fract() == 0.0, "{s}");
        }
    }
    let best = dir.join("best.safetensors");
    assert!(best.is_file());
    // The kept policy evaluates to the best evaluation of the run.
    let ev = psac(
        &[
            "eval",
            "--policy",
            best.to_str().unwrap(),
            "--episodes",
            "3",
            "--json",
            "--set",
            "env.num_envs=16",
            "--set",
            "sac.hidden=[32,32]",
        ],
        "",
    );
    assert!(ev.status.success(), "{}", text(&ev.stderr));
    let rep: Value = serde_json::from_str(&text(&ev.stdout)).unwrap();
    let top = r
        .iter()
        .filter_map(|x| Some((x.eval_success_rate?, x.eval_return?)))
        .fold((f64::MIN, f64::MIN), |b, x| {
            if x.0 > b.0 || (x.0 == b.0 && x.1 > b.1) {
                x
            } else {
                b
            }
        });
    assert_eq!(rep["success_rate"].as_f64().unwrap(), top.0);
    assert!((rep["mean_return"].as_f64().unwrap() - top.1).abs() < 1e-9 * top.1.abs().max(1.0));
    // CSV round trip: every cell as the JSON row has it.
    assert_eq!(psac::train::metrics::read_csv(&dir).unwrap(), r);
    // TensorBoard: a version record, then one record per row at step = env steps.
    let tb = std::fs::read(psac::train::metrics::tb_file(&dir, 0, 1)).unwrap();
    let events = psac::train::tensorboard::read(&tb).unwrap();
    assert_eq!(events.len(), r.len() + 1);
    assert_eq!(
        events[0].file_version.as_deref(),
        Some(psac::train::tensorboard::FILE_VERSION)
    );
    for (e, row) in events[1..].iter().zip(&r) {
        assert_eq!(e.step as u64, row.env_steps);
        // Unix seconds (TensorBoard's wall-time axis shows the date the row was written).
        assert_eq!(Some(e.wall_time), row.unix_time);
        assert!(
            (e.wall_time - psac::train::metrics::unix_now()).abs() < 3600.0,
            "wall time {} is not now",
            e.wall_time
        );
        assert_eq!(e.scalars, psac::train::metrics::tb_scalars(row));
        let get = |t: &str| e.scalars.iter().find(|(k, _)| k == t).map(|(_, v)| *v);
        assert_eq!(get("rollout/ep_rew_mean"), row.avg_ep_ret.map(|v| v as f32));
        assert_eq!(
            get("eval/success_rate"),
            row.eval_success_rate.map(|v| v as f32)
        );
        assert_eq!(get("train/critic_loss"), row.q_loss.map(|v| v as f32));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// SIGINT during P-SAC's planning or pre-training, before any checkpoint: exit 130 at once
/// (not after the whole pre-fill and an epoch), saying nothing was saved, and the directory
/// holds nothing of the run, so the same command starts it afresh.
#[test]
fn a_signal_during_p_sacs_pre_fill_stops_it_with_130_and_leaves_nothing_behind() {
    use std::io::{BufRead, BufReader};
    for (stage, wait_for, sets) in [
        (
            // Waiting for pre-training's own progress line (at least every 5 s) checks it too.
            "pre-training",
            "P-SAC pre-training: ",
            vec![
                "psac.pretrain_steps=1000000",
                "psac.plans=1",
                "psac.perturb_count=0",
            ],
        ),
        (
            "PSO planning",
            "P-SAC: planning",
            vec![
                "scenario.distribution=\"random\"",
                "scenario.count=4096",
                "psac.plans=1",
                "psac.perturb_count=0",
            ],
        ),
    ] {
        let dir = tmp(&format!("prefill-{}", stage.len()));
        let d = dir.to_str().unwrap();
        let mut args = vec!["train", "--algo", "psac", "--device", "cpu", "--out", d];
        for s in &sets {
            args.extend(["--set", s]);
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_psac"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut err = BufReader::new(child.stderr.take().unwrap());
        let mut seen = String::new();
        while !seen.contains(wait_for) {
            let mut line = String::new();
            assert!(
                err.read_line(&mut line).unwrap() > 0,
                "{stage}: ended early: {seen}"
            );
            seen += &line;
        }
        if stage == "pre-training" {
            let line = seen.lines().last().unwrap();
            assert!(line.contains("/1000000") && line.contains("ETA"), "{line}");
        }
        std::thread::sleep(Duration::from_millis(300));
        let t0 = Instant::now();
        let pid = child.id().to_string();
        assert!(Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success());
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
        let status = child.wait().unwrap();
        let all = seen + &rest;
        assert_eq!(status.code(), Some(130), "{stage}: {all}");
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "{stage}: took {:?}",
            t0.elapsed()
        );
        assert!(
            all.contains(&format!("interrupted during P-SAC's {stage}"))
                && all.contains("nothing was saved"),
            "{stage}: {all}"
        );
        for f in [
            "config.toml",
            "checkpoint.bin",
            "metrics.jsonl",
            "psac.json",
        ] {
            assert!(!dir.join(f).exists(), "{stage}: {f} left behind");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// A second arm from config alone: configs/ur5e.toml (Universal Robots' DH table) passes
/// `psac check`; its wire is in the way (the straight joint path collides) and a short P-SAC
/// run on it trains and evaluates a policy that reaches the goal.
#[test]
fn a_second_arm_from_config_alone_checks_and_trains() {
    let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/ur5e.toml");
    let o = psac(&["check", "--config", cfg], "");
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("name = \"ur5e\""));
    let o = psac(
        &[
            "rollout", "--config", cfg, "--policy", "straight", "--envs", "1", "--steps", "200",
            "--device", "cpu", "--json",
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        r["collision_rate"], 1.0,
        "the wire is in the straight path's way: {r}"
    );
    let dir = tmp("ur5e");
    let o = psac(
        &[
            "train",
            "--config",
            cfg,
            "--out",
            dir.to_str().unwrap(),
            "--env-steps",
            "640",
            "--device",
            "cpu",
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let eval: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval/eval.json")).unwrap())
            .unwrap();
    assert!(
        eval["success_rate"].as_f64().unwrap() > 0.0,
        "the policy reaches the goal: {eval}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
