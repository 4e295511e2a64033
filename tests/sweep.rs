//! `psac sweep`: a 16-trial batched sweep whose CSV matches each trial's own metrics, the
//! plan / run --trial / collect cycle, a non-finite member stopped without stopping the
//! others, resuming, and bad sweep files.

mod common;

use common::{psac, text};
use psac::sweep::{csv_header, csv_row, load_manifest, result_of, Status, TrialResult};
use psac::train::metrics::read_rows;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    common::fresh_dir(&format!("sweep-{name}"))
}

use common::TINY_SWEEP_SET as SMALL;

fn write_sweep(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("sweep.toml");
    std::fs::write(&p, format!("{SMALL}\n{body}")).unwrap();
    p
}

fn run_ok(args: &[&str]) -> String {
    let out = psac(args, "");
    assert!(
        out.status.success(),
        "psac {args:?} failed ({:?}): {}",
        out.status.code(),
        text(&out.stderr)
    );
    text(&out.stderr) + &text(&out.stdout)
}

/// `psac sweep --config FILE --out OUT --device cpu`; its stderr and stdout.
fn sweep_cpu(file: impl AsRef<Path>, out: impl AsRef<Path>) -> String {
    let (f, o) = (file.as_ref(), out.as_ref());
    run_ok(&[
        "sweep",
        "--config",
        f.to_str().unwrap(),
        "--out",
        o.to_str().unwrap(),
        "--device",
        "cpu",
    ])
}

/// sweep.csv as (header, rows), read back by the `csv` crate.
fn csv(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(dir.join("sweep.csv")).unwrap();
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(str::to_string).collect())
        .collect();
    (header, rows)
}

/// Checks every CSV row against its trial's own files: result.json and the metrics rows.
fn check_against_trials(dir: &Path, expect_batched: bool) -> Vec<TrialResult> {
    let manifest = load_manifest(dir).unwrap();
    let (header, rows) = csv(dir);
    assert_eq!(header, csv_header(&manifest.keys));
    assert_eq!(rows.len(), manifest.trials.len());
    let mut results = Vec::new();
    for (t, line) in manifest.trials.iter().zip(&rows) {
        let tdir = dir.join(&t.dir);
        let r: TrialResult =
            serde_json::from_str(&std::fs::read_to_string(tdir.join("result.json")).unwrap())
                .unwrap();
        assert_eq!(r.status, Status::Done, "trial {}: {:?}", t.index, r.message);
        // The trial's own metrics give the same figures.
        let own = read_rows(&tdir).unwrap();
        assert_eq!(own.len(), 5, "trial {}: 5 epochs", t.index);
        assert!(own.iter().all(|r| r.member == 0));
        assert_eq!(
            own.last().unwrap().env_steps,
            320,
            "the member's own budget"
        );
        let again = result_of(&own, t, Status::Done, None, r.batch, r.batch_members);
        // sweep.csv is exactly what the trial's own metrics give ...
        assert_eq!(*line, csv_row(&manifest.keys, &again), "trial {}", t.index);
        // ... and result.json agrees (its floats through a JSON round trip).
        let close = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => (a - b).abs() <= 1e-12 * a.abs().max(1.0),
            (a, b) => a == b,
        };
        assert!(
            close(again.final_avg_ep_ret, r.final_avg_ep_ret),
            "trial {}",
            t.index
        );
        assert!(close(again.final_success_rate, r.final_success_rate));
        assert!(close(Some(again.wall_s), Some(r.wall_s)));
        assert_eq!(
            (
                again.epochs,
                again.env_steps,
                again.steps_to_90,
                &again.params,
                again.seed
            ),
            (r.epochs, r.env_steps, r.steps_to_90, &r.params, r.seed)
        );
        let r = again;
        assert!(r.final_avg_ep_ret.is_some_and(f64::is_finite));
        // "final" is the last epoch's figure; the mean over the run has its own name.
        let rets: Vec<f64> = own.iter().filter_map(|x| x.avg_ep_ret).collect();
        assert_eq!(r.final_avg_ep_ret, rets.last().copied());
        let mean = rets.iter().sum::<f64>() / rets.len() as f64;
        assert!((r.avg_ep_ret_last_100.unwrap() - mean).abs() <= 1e-9 * mean.abs().max(1.0));
        assert_eq!(r.batch.is_some(), expect_batched);
        // The metrics.csv beside it has the same epochs.
        let mcsv = std::fs::read_to_string(tdir.join("metrics.csv")).unwrap();
        assert_eq!(mcsv.lines().count(), 1 + own.len());
        results.push(r);
    }
    results
}

#[test]
fn a_batched_sweep_of_16_trials_matches_the_trials_own_metrics() {
    let dir = tmp("grid16");
    let file = write_sweep(
        &dir,
        "seeds = [0, 1, 2, 3]\n[grid]\n\"sac.actor_lr\" = [1e-4, 3e-4, 1e-3, 3e-3]\n",
    );
    let out = dir.join("out");
    let log = sweep_cpu(&file, &out);
    assert!(log.contains("16 trial(s) in 1 batched run(s)"), "{log}");
    let manifest = load_manifest(&out).unwrap();
    assert_eq!(manifest.keys, vec!["sac.actor_lr".to_string()]);
    assert_eq!(manifest.batches, vec![(0..16).collect::<Vec<_>>()]);
    // Trial order: point-major, seed-minor.
    let t5 = &manifest.trials[5];
    assert_eq!(
        (t5.seed, t5.params["sac.actor_lr"].as_float()),
        (1, Some(3e-4))
    );
    let results = check_against_trials(&out, true);
    assert!(results.iter().all(|r| r.batch_members == 16));
    // Each trial's rows are its member's rows of the batched run.
    let batch = read_rows(&out.join("batches/000")).unwrap();
    assert_eq!(batch.len(), 16 * 5);
    for (m, t) in manifest.trials.iter().enumerate() {
        let own = read_rows(&out.join(&t.dir)).unwrap();
        let mine: Vec<_> = batch.iter().filter(|r| r.member == m).collect();
        for (a, b) in own.iter().zip(mine) {
            assert_eq!(
                (a.epoch, a.env_steps, a.avg_ep_ret, a.q_loss),
                (b.epoch, b.env_steps, b.avg_ep_ret, b.q_loss)
            );
        }
    }
    // Members are independent learners: different seeds or rates, different losses.
    let q = |i: usize| read_rows(&out.join(&manifest.trials[i].dir)).unwrap()[4].q_loss;
    assert_ne!(q(0), q(1));
    assert_ne!(q(0), q(4));
    // A trial's checkpoint is an ordinary one-learner run: eval takes it.
    let ev = run_ok(&[
        "eval",
        "--checkpoint",
        out.join("trials/0006").to_str().unwrap(),
        "--episodes",
        "2",
        "--json",
    ]);
    assert!(ev.contains("success_rate"), "{ev}");
    assert!(!out.join("batches/000/checkpoint.bin").exists());
    let png = std::fs::metadata(out.join("sweep.png")).unwrap();
    assert!(png.len() > 10_000, "sweep.png has {} bytes", png.len());
    // Running it again redoes nothing.
    let before = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let log = sweep_cpu(&file, &out);
    assert!(log.contains("batch 1: already finished"), "{log}");
    assert_eq!(
        std::fs::read_to_string(out.join("sweep.csv")).unwrap(),
        before
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plan_run_collect_gives_the_batched_sweeps_rows() {
    let dir = tmp("prc");
    let file = write_sweep(
        &dir,
        "seeds = [0, 1]\n[grid]\n\"sac.critic_lr\" = [1e-3, 3e-3]\n",
    );
    let f = file.to_str().unwrap();
    let cluster = dir.join("cluster");
    let c = cluster.to_str().unwrap();
    let log = run_ok(&["sweep", "plan", "--config", f, "--out", c]);
    assert!(log.contains("planned 4 trial(s)"), "{log}");
    for i in 0..4 {
        assert!(cluster.join(format!("trials/{i:04}/config.toml")).is_file());
    }
    // Nothing has run: collect lists four pending trials.
    run_ok(&["sweep", "collect", "--out", c]);
    let (_, rows) = csv(&cluster);
    assert!(
        rows.iter().all(|r| r.iter().any(|c| c == "pending")),
        "{rows:?}"
    );
    // Each trial alone, as an array job would run it (in reverse order, to show order is free).
    for i in (0..4).rev() {
        let i = i.to_string();
        run_ok(&["sweep", "run", "--out", c, "--trial", &i, "--device", "cpu"]);
    }
    let again = run_ok(&[
        "sweep", "run", "--out", c, "--trial", "2", "--device", "cpu",
    ]);
    assert!(again.contains("already finished"), "{again}");
    let bad = psac(
        &[
            "sweep", "run", "--out", c, "--trial", "4", "--device", "cpu",
        ],
        "",
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        text(&bad.stderr).contains("has 4 trials (0..=3)"),
        "{}",
        text(&bad.stderr)
    );
    run_ok(&["sweep", "collect", "--out", c]);
    let split = check_against_trials(&cluster, false);
    assert!(split.iter().all(|r| r.batch_members == 1));
    // The batched sweep of the same file: same header, same trials, same columns.
    let batched = dir.join("batched");
    sweep_cpu(f, &batched);
    let joint = check_against_trials(&batched, true);
    assert_eq!(csv(&cluster).0, csv(&batched).0);
    for (a, b) in split.iter().zip(&joint) {
        assert_eq!(
            (a.trial, a.seed, &a.params, a.status, a.epochs, a.env_steps),
            (b.trial, b.seed, &b.params, b.status, b.epochs, b.env_steps)
        );
    }
    // The score command (Optuna's objective) reads a run directory's result.
    let s = run_ok(&[
        "sweep",
        "score",
        cluster.join("trials/0001").to_str().unwrap(),
    ]);
    let v: f64 = s.lines().last().unwrap().trim().parse().unwrap();
    assert_eq!(Some(v), split[1].final_avg_ep_ret);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_non_finite_member_is_stopped_and_the_others_finish() {
    let dir = tmp("nan");
    let file = write_sweep(
        &dir,
        r#"
[[list]]
"sac.critic_lr" = 1e-3
[[list]]
"sac.critic_lr" = 1e30
"sac.actor_lr" = 1e30
[[list]]
"sac.critic_lr" = 3e-4
"#,
    );
    let out = dir.join("out");
    sweep_cpu(&file, &out);
    let manifest = load_manifest(&out).unwrap();
    assert_eq!(manifest.batches, vec![vec![0, 1, 2]]);
    let result = |i: usize| -> TrialResult {
        serde_json::from_str(
            &std::fs::read_to_string(out.join(format!("trials/{i:04}/result.json"))).unwrap(),
        )
        .unwrap()
    };
    let bad = result(1);
    assert_eq!(bad.status, Status::Nonfinite);
    assert!(
        bad.message
            .as_deref()
            .unwrap()
            .contains("became non-finite"),
        "{:?}",
        bad.message
    );
    assert!(bad.env_steps < 320, "it stopped early: {}", bad.env_steps);
    for i in [0, 2] {
        let r = result(i);
        assert_eq!(r.status, Status::Done);
        assert_eq!(r.env_steps, 320);
        let rows = read_rows(&out.join(format!("trials/{i:04}"))).unwrap();
        assert!(rows.iter().all(
            |r| r.q_loss.is_none_or(f64::is_finite) && r.avg_ep_ret.is_some_and(f64::is_finite)
        ));
    }
    let (_, rows) = csv(&out);
    assert!(rows[1].iter().any(|c| c == "nonfinite"), "{:?}", rows[1]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn incompatible_trials_are_queued_and_random_search_is_seeded() {
    let dir = tmp("queue");
    // Batch size is shared by a batch: two values, two batched runs; lr is per member.
    let file = write_sweep(
        &dir,
        r#"
seeds = [3]
samples = 3
sample_seed = 7
[grid]
"sac.batch_size" = [16, 32]
[random]
"sac.actor_lr" = { log_uniform = [1e-4, 1e-2] }
"#,
    );
    let a = dir.join("a");
    let b = dir.join("b");
    for d in [&a, &b] {
        run_ok(&[
            "sweep",
            "plan",
            "--config",
            file.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
        ]);
    }
    let (ma, mb) = (load_manifest(&a).unwrap(), load_manifest(&b).unwrap());
    assert_eq!(ma, {
        let mut m = mb.clone();
        m.sweep_file = ma.sweep_file.clone();
        m
    });
    assert_eq!(ma.trials.len(), 6);
    assert_eq!(ma.batches, vec![vec![0, 1, 2], vec![3, 4, 5]]);
    for t in &ma.trials {
        let lr = t.params["sac.actor_lr"].as_float().unwrap();
        assert!((1e-4..1e-2).contains(&lr), "{lr}");
    }
    // The draws repeat across the grid values (the random points cross the grid).
    assert_eq!(
        ma.trials[0].params["sac.actor_lr"],
        ma.trials[3].params["sac.actor_lr"]
    );
    assert_ne!(
        ma.trials[0].params["sac.actor_lr"],
        ma.trials[1].params["sac.actor_lr"]
    );
    let cfg = std::fs::read_to_string(a.join("trials/0004/config.toml")).unwrap();
    assert!(cfg.contains("batch_size = 32"), "{cfg}");
    assert!(cfg.contains("seed = 3"), "{cfg}");
    // Planning another sweep into the same directory is refused.
    let other = write_sweep(&dir, "seeds = [1]\n");
    let out = psac(
        &[
            "sweep",
            "plan",
            "--config",
            other.to_str().unwrap(),
            "--out",
            a.to_str().unwrap(),
        ],
        "",
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("holds another sweep"),
        "{}",
        text(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_sweep_files_name_the_problem() {
    let dir = tmp("bad");
    let cases: &[(&str, &str)] = &[
        (
            "[grid]\n\"sac.actor_lrr\" = [1e-3]\n",
            "[grid] key `sac.actor_lrr`",
        ),
        (
            "[[list]]\n\"env.step_size\" = -1.0\n",
            "[list] key `env.step_size` = -1",
        ),
        ("[grid]\n\"run.seed\" = [1, 2]\n", "seeds = [...]"),
        ("[grid]\n\"sac.actor_lr\" = []\n", "at least one value"),
        ("[grid]\n\"sac.actor_lr\" = [-1.0]\n", "sac.actor_lr"),
        ("seeds = [1, 1]\n", "appears twice"),
        ("max_batch = 0\n", "max_batch"),
        ("samples = 2\n", "no [random] section"),
        (
            "samples = 2\n[random]\n\"sac.tau\" = { log_uniform = [0.0, 1.0] }\n",
            "0 < lo < hi",
        ),
        (
            "samples = 2\n[random]\n\"sac.tau\" = { normal = [0.0, 1.0] }\n",
            "normal",
        ),
        ("grids = 3\n", "grids"),
        (
            "[grid]\n\"sac.tau\" = [0.1]\n[[list]]\n\"sac.tau\" = 0.2\n",
            "both [grid] and [list]",
        ),
    ];
    for (i, (body, needle)) in cases.iter().enumerate() {
        let file = dir.join(format!("bad{i}.toml"));
        std::fs::write(&file, format!("{SMALL}\n{body}")).unwrap();
        let out = psac(
            &[
                "sweep",
                "plan",
                "--config",
                file.to_str().unwrap(),
                "--out",
                dir.join(format!("o{i}")).to_str().unwrap(),
            ],
            "",
        );
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "case {i}: {err}");
        assert!(
            err.contains(needle),
            "case {i}: expected `{needle}` in: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sweep_set_overrides_every_trial_and_a_sweep_directory_keeps_its_overrides() {
    let dir = tmp("set");
    let file = write_sweep(&dir, "[grid]\n\"sac.tau\" = [0.01, 0.02]\n");
    let out = dir.join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    let plan = |sets: &[&str]| {
        let mut args = vec!["sweep", "plan", "--config", f, "--out", o];
        for s in sets {
            args.extend(["--set", s]);
        }
        psac(&args, "")
    };
    let ok = plan(&["run.env_steps=640", "sac.gamma=0.95"]);
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    for t in ["trials/0000", "trials/0001"] {
        let c = psac::config::Config::load(Some(&out.join(t).join("config.toml")), &[]).unwrap();
        assert_eq!((c.run.env_steps, c.sac.gamma), (640, 0.95), "{t}");
    }
    assert!(c_tau(&out, 1) == 0.02);
    // The same overrides again: a no-op; others: refused, naming both.
    assert!(plan(&["run.env_steps=640", "sac.gamma=0.95"])
        .status
        .success());
    let other = plan(&["run.env_steps=999"]);
    assert_eq!(other.status.code(), Some(2));
    assert!(
        text(&other.stderr).contains("run.env_steps=999"),
        "{}",
        text(&other.stderr)
    );
    // A bad override is blamed on --set, not on the sweep file or its base.
    let bad = psac(
        &[
            "sweep",
            "plan",
            "--config",
            f,
            "--out",
            dir.join("o2").to_str().unwrap(),
            "--set",
            "sac.gama=1",
        ],
        "",
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        text(&bad.stderr).contains("--set sac.gama=1"),
        "{}",
        text(&bad.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn c_tau(out: &Path, trial: usize) -> f64 {
    let p = out.join(format!("trials/{trial:04}/config.toml"));
    psac::config::Config::load(Some(&p), &[]).unwrap().sac.tau
}

#[test]
fn p_sac_trials_batch_by_seed_and_share_their_seeds_pre_fill() {
    let dir = tmp("psac");
    let file = write_sweep(
        &dir,
        r#"
seeds = [0, 1]
[[list]]
"train.algo" = "psac"
"psac.random_transitions" = 64
"psac.pretrain_steps" = 20
"psac.perturb_count" = 0
"sac.critic_lr" = 1e-3
[[list]]
"train.algo" = "psac"
"psac.random_transitions" = 64
"psac.pretrain_steps" = 20
"psac.perturb_count" = 0
"sac.critic_lr" = 3e-4
"#,
    );
    let out = dir.join("out");
    sweep_cpu(&file, &out);
    let manifest = load_manifest(&out).unwrap();
    // P-SAC's pre-fill depends on the seed: one batch per seed, both rates in each.
    assert_eq!(manifest.batches, vec![vec![0, 2], vec![1, 3]]);
    let report = |i: usize| -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(out.join(format!("trials/{i:04}/psac.json"))).unwrap(),
        )
        .unwrap()
    };
    assert_eq!(report(0)["dataset"], report(2)["dataset"]);
    assert!(report(0)["dataset"].as_u64().unwrap() > 0);
    check_against_trials(&out, true);
    let _ = std::fs::remove_dir_all(&dir);
}

/// sweep.csv goes through the `csv` crate: values with commas, quotes and newlines (a list
/// of hidden sizes, a string) come back cell for cell.
#[test]
fn sweep_csv_cells_round_trip_through_a_csv_reader() {
    use std::collections::BTreeMap;
    let keys = vec!["sac.hidden".to_string(), "note \"x\"".to_string()];
    let result = |trial: usize, hidden: Vec<i64>, note: &str| TrialResult {
        trial,
        seed: trial as u64,
        params: BTreeMap::from([
            (
                "sac.hidden".to_string(),
                toml::Value::Array(hidden.into_iter().map(toml::Value::Integer).collect()),
            ),
            ("note \"x\"".to_string(), toml::Value::String(note.into())),
        ]),
        status: Status::Done,
        message: None,
        epochs: 3,
        env_steps: 960,
        final_avg_ep_ret: Some(-12.345678901234567),
        avg_ep_ret_last_100: Some(-20.5),
        final_success_rate: None,
        steps_to_90: Some(640),
        wall_s: 1.5,
        batch: Some(0),
        batch_members: 2,
    };
    let results = vec![
        result(0, vec![64, 64], "a, \"quoted\"\nline"),
        result(1, vec![128], "plain"),
    ];
    let bytes = psac::sweep::sweep_csv(&keys, &results);
    let mut r = csv::Reader::from_reader(&bytes[..]);
    let header: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    assert_eq!(header, csv_header(&keys));
    assert_eq!(header[3], "note \"x\"");
    let rows: Vec<Vec<String>> = r
        .records()
        .map(|x| x.unwrap().iter().map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 2);
    for (row, res) in rows.iter().zip(&results) {
        assert_eq!(*row, csv_row(&keys, res));
    }
    assert_eq!(rows[0][2], "[64, 64]");
    assert_eq!(rows[0][3], "a, \"quoted\"\nline");
    assert_eq!(rows[0][7].parse::<f64>().unwrap(), -12.345678901234567);
    assert_eq!(rows[0][8], "-20.5", "avg_ep_ret_last_100");
    assert_eq!(rows[0][9], "", "no success rate: an empty cell");
}
