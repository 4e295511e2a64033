//! P-SAC's demonstrations used well: the D1 share of a minibatch, the Q-filter, the
//! behaviour-cloning gradient, the Monte-Carlo floor, corrective demonstrations, and the
//! exported policy.

#![allow(clippy::needless_range_loop)] // rows index several parallel arrays

mod common;

use common::{host, random_batch, t3};

use burn::tensor::Device;
use psac::config::Config;
use psac::env::{cpu::CpuEnv, EnvSetup, VecEnv};
use psac::model::OBS;
use psac::model::{RewardKind, JOINTS};
use psac::sac::replay::Replay;
use psac::sac::{Batch, Guide, Member, Noise, Sac, ACT};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

fn member(seed: u64) -> Member {
    Member {
        seed,
        ..psac::sac::config::member(&Config::default())
    }
}

fn small(batch: usize, k: usize) -> Sac {
    let mut s = psac::sac::config::sac_shape(&Config::default());
    s.hidden = vec![16, 16];
    s.batch_size = batch;
    Sac::new(s, (0..k as u64).map(member).collect(), &Device::flex())
}

fn noise(rng: &mut ChaCha8Rng, k: usize, b: usize, d: &Device) -> Noise {
    let mut n = || {
        let v: Vec<f32> = (0..k * b * ACT)
            .map(|_| rng.random_range(-2.0f32..2.0))
            .collect();
        t3(v, [k, b, ACT], d)
    };
    Noise {
        next: n(),
        current: n(),
    }
}

#[test]
fn the_demo_share_of_a_minibatch_is_exact_and_its_floor_is_the_rows_return() {
    // Rows tell where they come from: reward = −1 − row for D1 (protected) rows, +1 + row for
    // the others; the return-to-go of D1 row i is 1000 + i, so the floor can be checked row by
    // row.
    let d = Device::flex();
    let (k, n_demo, n_rest) = (2usize, 37usize, 300usize);
    let mut replay = Replay::new(k, 1000, OBS, &d);
    let rows = |n: usize, sign: f32, base: f32| {
        let r: Vec<f32> = (0..k)
            .flat_map(|m| (0..n).map(move |i| sign * (1.0 + i as f32) + base * m as f32))
            .collect();
        Batch {
            obs: t3(vec![0.0; k * n * OBS], [k, n, OBS], &d),
            action: t3(vec![0.0; k * n * ACT], [k, n, ACT], &d),
            reward: t3(r, [k, n, 1], &d),
            next_obs: t3(vec![0.0; k * n * OBS], [k, n, OBS], &d),
            terminated: t3(vec![0.0; k * n], [k, n, 1], &d),
        }
    };
    // Member m's rows are offset by 10000·m, so a row from another member's region shows.
    replay.insert(&rows(n_demo, -1.0, -10_000.0));
    replay.protect_current();
    let ret: Vec<f32> = (0..k)
        .flat_map(|m| (0..n_demo).map(move |i| 1000.0 + i as f32 + 10_000.0 * m as f32))
        .collect();
    replay.demo_return = Some(t3(ret, [k, n_demo, 1], &d));
    replay.insert(&rows(n_rest, 1.0, 10_000.0));
    for (batch, demos) in [(256usize, 128usize), (256, 1), (100, 99), (64, 64)] {
        let (b, floor) = replay.sample_with_demos(batch, demos);
        let r = host(b.reward);
        let f = host(floor.expect("the replay knows D1's return"));
        assert_eq!(r.len(), k * batch);
        assert_eq!(f.len(), k * demos);
        for m in 0..k {
            for i in 0..batch {
                let x = r[m * batch + i] - if i < demos { -10_000.0 } else { 10_000.0 } * m as f32;
                if i < demos {
                    assert!(
                        (-(n_demo as f32)..=-1.0).contains(&x),
                        "batch {batch}, {demos} D1 rows: member {m} row {i} has reward {x}, not a D1 row"
                    );
                    let row = -x - 1.0;
                    let want = 1000.0 + row + 10_000.0 * m as f32;
                    assert_eq!(f[m * demos + i], want, "floor of member {m} row {i}");
                } else {
                    assert!(
                        (1.0..=n_rest as f32).contains(&x),
                        "batch {batch}, {demos} D1 rows: member {m} row {i} has reward {x}, a D1 row"
                    );
                }
            }
        }
    }
    // Without D1 rows it is the plain uniform sample, draw for draw.
    d.seed(5);
    let (a, none) = replay.sample_with_demos(64, 0);
    d.seed(5);
    let b = replay.sample(64);
    assert!(none.is_none());
    assert_eq!(host(a.reward), host(b.reward));
}

/// A critic pair whose value is Q(s, a) = a₀ + 2 (ReLU never cuts: a₀ ∈ [−1, 1]), both twins.
fn q_is_first_action_plus_two(sac: &mut Sac) {
    let d = sac.device().clone();
    let params = sac.critic.params();
    let layers = params.len() / 2;
    let mut out = Vec::new();
    for (l, w) in params[..layers].iter().enumerate() {
        let [m, i, o] = w.dims();
        let mut v = vec![0.0f32; m * i * o];
        for mm in 0..m {
            // Layer 0 reads action 0 (input column OBS); later layers pass unit 0 on.
            let from = if l == 0 { OBS } else { 0 };
            v[mm * i * o + from * o] = 1.0;
        }
        out.push(t3(v, [m, i, o], &d));
    }
    for (l, b) in params[layers..].iter().enumerate() {
        let [m, _, o] = b.dims();
        let mut v = vec![0.0f32; m * o];
        if l == 0 {
            for mm in 0..m {
                v[mm * o] = 2.0;
            }
        }
        out.push(t3(v, [m, 1, o], &d));
    }
    sac.critic = psac::sac::net::Mlp::from_params(out);
}

#[test]
fn the_q_filter_keeps_exactly_the_rows_where_the_demo_is_worth_more() {
    let mut sac = small(8, 1);
    q_is_first_action_plus_two(&mut sac);
    let d = sac.device().clone();
    let demo0 = [0.5f32, -0.5, 0.2, 0.9, -1.0, 0.0];
    let pi0 = [0.1f32, 0.1, 0.2, -0.9, -0.99, 0.01];
    let want = [1.0f32, 0.0, 1.0, 1.0, 0.0, 0.0];
    let n = demo0.len();
    let mut a_demo = vec![0.3f32; n * ACT];
    let mut a_pi = vec![-0.3f32; n * ACT];
    for i in 0..n {
        a_demo[i * ACT] = demo0[i];
        a_pi[i * ACT] = pi0[i];
    }
    let feats = t3(vec![0.0; n * OBS], [1, n, OBS], &d);
    let keep = host(sac.q_filter(
        feats,
        t3(a_demo, [1, n, ACT], &d),
        t3(a_pi, [1, n, ACT], &d),
    ));
    assert_eq!(keep, want);
}

#[test]
fn the_bc_gradient_matches_a_finite_difference() {
    let d = Device::flex();
    let mut rng = common::seeded("bc-grad");
    let (k, b) = (2usize, 24usize);
    let sac = small(b, k);
    let batch = random_batch(&mut rng, k, b, &d);
    let guide = Guide {
        bc_weight: 0.7,
        bc_clip: 0.97,
        ..Guide::none()
    };
    let (_, grads) = sac.bc_loss(&batch, &guide);
    let loss_with = |p: usize, at: usize, h: f32| -> f64 {
        let mut s = sac.clone();
        let mut params = s.actor.params();
        let mut v = host(params[p].clone());
        v[at] += h;
        params[p] = t3(v, params[p].dims(), &d);
        s.actor = psac::sac::net::Mlp::from_params(params);
        host(s.bc_loss(&batch, &guide).0)
            .iter()
            .map(|&x| x as f64)
            .sum()
    };
    let (mut checked, mut kinks) = (0, 0);
    let n_params = sac.actor.params().len();
    for p in 0..n_params {
        let g = host(grads[p].clone());
        for _ in 0..6 {
            let at = rng.random_range(0..g.len());
            let h = 1e-3f32;
            let (up, mid, down) = (
                loss_with(p, at, h),
                loss_with(p, at, 0.0),
                loss_with(p, at, -h),
            );
            let (up2, down2) = (loss_with(p, at, h / 2.0), loss_with(p, at, -h / 2.0));
            let (fwd, bwd) = ((up - mid) / h as f64, (mid - down) / h as f64);
            let coarse = (up - down) / (2.0 * h as f64);
            let fine = (up2 - down2) / h as f64;
            // A ReLU kink within ±h makes the one-sided differences disagree, and two kinks
            // whose effects cancel there still make the central differences over h and h/2
            // disagree: not a smooth point, where no finite difference is the gradient.
            let tol = |x: f64| 2e-3 + 1e-2 * x.abs();
            if (fwd - bwd).abs() > tol(fine) || (coarse - fine).abs() > tol(fine) {
                kinks += 1;
                continue;
            }
            let an = g[at] as f64;
            assert!(
                (fine - an).abs() <= 3e-3 + 2e-2 * an.abs(),
                "parameter {p}[{at}]: finite difference {fine}, gradient {an}"
            );
            checked += usize::from(an != 0.0);
        }
    }
    assert!(
        checked > 10,
        "only {checked} nonzero gradient entries checked"
    );
    assert!(
        kinks <= 6,
        "{kinks} of {} entries sat on a kink",
        6 * n_params
    );
}

#[test]
fn the_mc_floor_raises_exactly_the_d1_targets_below_their_return() {
    let d = Device::flex();
    let mut rng = common::seeded("mc-floor");
    let (k, b, demos) = (2usize, 40usize, 16usize);
    let sac = small(b, k);
    let batch = random_batch(&mut rng, k, b, &d);
    let n = noise(&mut rng, k, b, &d);
    let y = host(sac.bellman_target(&batch, n.next.clone()));
    // Floors alternately above and below the plain target.
    let floor: Vec<f32> = (0..k)
        .flat_map(|m| (0..demos).map(move |i| (m, i)))
        .map(|(m, i)| y[m * b + i] + if i % 2 == 0 { 3.0 } else { -3.0 })
        .collect();
    let got = host(sac.floored_target(
        &batch,
        n.next.clone(),
        &t3(floor.clone(), [k, demos, 1], &d),
    ));
    for m in 0..k {
        for i in 0..b {
            let want = if i < demos {
                y[m * b + i].max(floor[m * demos + i])
            } else {
                y[m * b + i]
            };
            assert_eq!(got[m * b + i], want, "member {m} row {i}");
            if i < demos && i % 2 == 0 {
                assert!(got[m * b + i] > y[m * b + i], "row {i} was not raised");
            }
        }
    }
}

#[test]
fn behaviour_cloning_alone_fits_the_demonstrations() {
    // The pre-training step (bc_only): the mean action approaches the clipped D1 actions.
    let d = Device::flex();
    let mut rng = common::seeded("bc-fit");
    let (k, b) = (1usize, 64usize);
    let mut sac = small(b, k);
    let batch = random_batch(&mut rng, k, b, &d);
    let guide = Guide {
        demos: b,
        bc_weight: 1.0,
        bc_clip: 0.97,
        bc_only: true,
        freeze_alpha: true,
        ..Guide::none()
    };
    let before = host(sac.bc_loss(&batch, &guide).0)[0];
    let alpha = host(sac.log_alpha.clone());
    for _ in 0..300 {
        let n = noise(&mut rng, k, b, &d);
        sac.update_guided(&batch, &n, &guide, 1);
    }
    let after = host(sac.bc_loss(&batch, &guide).0)[0];
    assert!(after < 0.2 * before, "BC loss {before} -> {after}");
    assert_eq!(host(sac.log_alpha.clone()), alpha, "α moved while frozen");
}

#[test]
fn every_corrective_demonstration_replays_with_its_rewards_and_ends_in_success() {
    let c = Config::load(None, &["psac.plans=1".into()]).unwrap();
    let run = psac::run::Run::resolve(c.clone()).unwrap();
    let problem = &run.problem;
    let plan = psac::plan::swarm::plan(
        problem,
        run.plan_swarms(0),
        &psac::gpu::device::Backend::Cpu,
        |_| {},
    )
    .unwrap();
    let sc = &problem.scenarios[0];
    let step = c.env.step_size * c.psac.demo_action_max;
    let w = psac::plan::swarm::waypoints(&problem.fitness_for(sc), &plan.plans[0].x, step);
    let demos = psac::psac::corrective_demos(&run, 0, &w, 3, c.psac.perturb_scale, 11);
    assert_eq!(demos.len(), 3 * (w.len() - 1));
    let kept: Vec<_> = demos
        .iter()
        .filter(|d| d.outcome == psac::env::Outcome::Success)
        .collect();
    assert!(
        kept.len() * 2 > demos.len(),
        "{} of {} kept",
        kept.len(),
        demos.len()
    );
    for (n, demo) in kept.iter().enumerate() {
        let t = &demo.transitions;
        // Replayed from its start in a fresh env with its own actions.
        let mut setup = EnvSetup::new(&c, problem, 1);
        setup.scenarios[0].start = demo.start;
        setup.max_steps = u32::MAX;
        let mut env = CpuEnv::new(setup);
        for i in 0..t.len() {
            assert_eq!(env.observations()[0], t.obs[i], "demo {n} step {i}: state");
            for a in t.action[i] {
                assert!(a.abs() <= c.psac.demo_action_max as f32 + 1e-6);
            }
            let b = env.step(&[t.action[i]]);
            assert_eq!(b.reward[0], t.reward[i], "demo {n} step {i}: reward");
            assert_eq!(
                b.next_obs[0], t.next_obs[i],
                "demo {n} step {i}: next state"
            );
            assert_ne!(b.kind[0], RewardKind::Collision, "demo {n} step {i}");
            assert_eq!(
                b.terminated[0],
                i + 1 == t.len(),
                "demo {n} step {i}: terminal"
            );
            if i + 1 == t.len() {
                assert_eq!(b.kind[0], RewardKind::Success, "demo {n} ends");
            }
        }
        // Its return-to-go is the discounted sum of its rewards.
        let g = psac::psac::returns_to_go(&t.reward, c.sac.gamma);
        let direct: f64 = t
            .reward
            .iter()
            .enumerate()
            .map(|(i, &r)| c.sac.gamma.powi(i as i32) * r as f64)
            .sum();
        assert!((g[0] as f64 - direct).abs() <= 1e-3 * direct.abs().max(1.0));
    }
}

/// A small D-SAC run in `dir/run` (with `sets` as extra overrides), exported to
/// `dir/policy.safetensors`: (the run, the file).
fn small_run_exported(dir: &Path, sets: &[&str]) -> (PathBuf, PathBuf) {
    let run = dir.join("run");
    let mut args = vec![
        "train",
        "--algo",
        "dsac",
        "--device",
        "cpu",
        "--out",
        run.to_str().unwrap(),
        "--set",
        "run.env_steps=2304",
        "--set",
        "sac.hidden=[32,32]",
        "--set",
        "sac.batch_size=64",
        "--set",
        "train.eval_episodes=2",
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let out = common::psac(&args, "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let file = dir.join("policy.safetensors");
    let run_s = run.to_str().unwrap();
    let out = common::psac(
        &[
            "export",
            "--checkpoint",
            run_s,
            "--out",
            file.to_str().unwrap(),
        ],
        "",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (run, file)
}

/// `psac eval --policy FILE` (with `extra` flags, writing to `out`) gives the evaluation of
/// `psac eval --checkpoint RUN`: the same success rate and mean return over 3 episodes.
fn assert_file_evaluates_as_checkpoint(run: &Path, file: &Path, extra: &[&str], out: &Path) {
    let summary = |args: &[&str]| {
        let o = common::psac(args, "");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (v["success_rate"].clone(), v["mean_return"].clone())
    };
    let run = run.to_str().unwrap();
    let by_ckpt = summary(&["eval", "--checkpoint", run, "--episodes", "3", "--json"]);
    let mut args = vec!["eval", "--policy", file.to_str().unwrap()];
    args.extend_from_slice(extra);
    args.extend(["--episodes", "3", "--json", "--out", out.to_str().unwrap()]);
    assert_eq!(by_ckpt, summary(&args));
}

#[test]
fn an_exported_policy_acts_as_the_checkpoint_actor() {
    let dir = std::env::temp_dir().join(format!("psac-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (run, file) = small_run_exported(&dir, &[]);
    let (config, ckpt) = psac::train::eval::load_policy(&run, &[]).unwrap();
    let policy = psac::train::policy::load(&file, &config).unwrap();
    let d = Device::flex();
    let mut rng = common::seeded("export");
    let n = 50;
    let obs: Vec<f32> = (0..n * OBS).map(|_| rng.random_range(-3.0..3.0)).collect();
    let x = t3(obs, [1, n, OBS], &d);
    let a = host(ckpt.act(x.clone(), None));
    let b = host(policy.act(x, None));
    assert_eq!(a, b, "the exported actor acts differently");
    // psac eval --policy gives the checkpoint's evaluation.
    let config_file = run.join("config.toml");
    let extra = ["--config", config_file.to_str().unwrap()];
    assert_file_evaluates_as_checkpoint(&run, &file, &extra, &dir.join("e"));
    // A damaged file is refused with its name, not a panic.
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let o = common::psac(&["eval", "--policy", file.to_str().unwrap()], "");
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("policy.safetensors"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_extended_observation_run_trains_exports_and_evaluates_with_its_own_observation() {
    let dir = std::env::temp_dir().join(format!("psac-extended-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (run, file) = small_run_exported(
        &dir,
        &["env.observation=extended", "sac.clearance_feature=true"],
    );
    let (config, ckpt) = psac::train::eval::load_policy(&run, &[]).unwrap();
    assert_eq!(ckpt.shape.obs_width, 48);
    // Loaded on the paper's config, the policy still takes its own 48 values.
    let policy = psac::train::policy::load(&file, &Config::default()).unwrap();
    assert_eq!(
        psac::train::policy::observation_of(&policy),
        psac::model::Observation::Extended
    );
    let d = Device::flex();
    let mut rng = common::seeded("extended");
    let n = 40;
    let obs: Vec<f32> = (0..n * 48).map(|_| rng.random_range(-3.0..3.0)).collect();
    let x = t3(obs.clone(), [1, n, 48], &d);
    assert_eq!(
        host(ckpt.act(x.clone(), None)),
        host(policy.act(x.clone(), None))
    );
    // The features keep the wire vectors (times sac.distance_scale) after the clearance ones.
    let f = host(ckpt.features(x));
    for i in 0..n {
        for k in 30..48 {
            let want = obs[i * 48 + k] * config.sac.distance_scale as f32;
            assert!((f[i * 48 + k] - want).abs() < 1e-6, "row {i} feature {k}");
        }
    }
    // psac eval --policy on the default (paper) config evaluates it as the checkpoint does.
    assert_file_evaluates_as_checkpoint(&run, &file, &[], &dir.join("e"));
    // Resuming with the paper's observation is refused, naming the key.
    let o = common::psac(
        &[
            "train",
            "--algo",
            "dsac",
            "--device",
            "cpu",
            "--resume",
            run.to_str().unwrap(),
            "--set",
            "env.observation=paper",
            "--set",
            "run.env_steps=3000",
        ],
        "",
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("env.observation"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn start_noise_moves_each_start_within_its_bound_and_is_reproducible() {
    let c = Config::load(None, &["env.start_noise=0.05".into()]).unwrap();
    let setup = EnvSetup::new(&c, &psac::problem::Problem::resolve(&c).unwrap(), 8);
    let start = c.start();
    let mut env = CpuEnv::new(setup.clone());
    let first = env.observations();
    let mut moved = 0;
    for (i, o) in first.iter().enumerate() {
        for j in 0..JOINTS {
            let dq = o[j] as f64 - start[j];
            assert!(dq.abs() <= 0.05 + 1e-6, "instance {i} joint {j}: {dq}");
            moved += usize::from(dq.abs() > 1e-4);
            assert_eq!(o[j], o[JOINTS + j], "q_l is the start");
        }
    }
    assert!(moved > 40, "only {moved} of 48 joints moved");
    // Another env with the same seed starts the same; instances differ from each other.
    assert_eq!(CpuEnv::new(setup.clone()).observations(), first);
    assert_ne!(first[0], first[1]);
    // Episode e of instance i starts at start_of(i, e): the first is what the env shows, the
    // next a new draw.
    for i in 0..8 {
        let s0 = setup.start_of(i, 0, 0);
        for j in 0..JOINTS {
            assert_eq!(first[i][j], s0[j] as f32);
        }
        assert_ne!(
            setup.start_of(i, 0, 1),
            s0,
            "instance {i}: episode 1 starts where episode 0 did"
        );
    }
    // Without start noise every episode starts at the exact start.
    let plain = Config::load(None, &[]).unwrap();
    let exact = EnvSetup::new(&plain, &psac::problem::Problem::resolve(&plain).unwrap(), 2);
    assert_eq!(exact.start_of(1, 0, 7), start);
}

#[test]
fn a_p_sac_checkpoint_keeps_d1_and_its_return_to_go() {
    // D1's return-to-go (the MC floor) is part of the checkpoint: loaded back, it is the
    // discounted return of each protected row's episode (D1 is whole successful episodes).
    let dir = std::env::temp_dir().join(format!("psac-ckpt-psac-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = [
        "train",
        "--algo",
        "psac",
        "--device",
        "cpu",
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "sac.hidden=[32,32]",
        "--set",
        "sac.batch_size=64",
        "--set",
        "psac.pretrain_steps=20",
        "--set",
        "psac.perturb_count=2",
        "--set",
        "run.env_steps=320",
        "--set",
        "run.epoch_env_steps=320",
        "--set",
        "train.eval_episodes=1",
    ];
    let out = common::psac(&args, "");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let config = Config::load(Some(&dir.join("config.toml")), &[]).unwrap();
    let d = Device::flex();
    let mut sac = Sac::new(
        psac::sac::config::sac_shape(&config),
        vec![psac::sac::config::member(&config)],
        &d,
    );
    let mut replay = Replay::new(1, 1, OBS, &d);
    psac::train::checkpoint::load(
        &dir.join("checkpoint.bin"),
        &mut sac,
        Some(&mut replay),
        None,
        &d,
    )
    .unwrap();
    let p = replay.protected;
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("psac.json")).unwrap()).unwrap();
    assert_eq!(p as u64, report["dataset"].as_u64().unwrap());
    let g = host(replay.demo_return.clone().expect("the floor was saved"));
    let r = host(replay.rows(0..1, 0..p).reward);
    let t = host(replay.rows(0..1, 0..p).terminated);
    assert_eq!(g.len(), p);
    assert_eq!(t[p - 1], 1.0, "D1 ends with a terminal row");
    let mut want = 0.0f64;
    for i in (0..p).rev() {
        if t[i] == 1.0 {
            want = 0.0;
        }
        want = r[i] as f64 + config.sac.gamma * want;
        assert!(
            (g[i] as f64 - want).abs() <= 1e-3 * want.abs().max(1.0),
            "row {i}: floor {} vs return-to-go {want}",
            g[i]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn layer_norm_and_the_clearance_feature_change_exactly_what_they_say() {
    let d = Device::flex();
    // LayerNorm: every hidden row has mean 0 and variance 1 (up to ε).
    let mut rng = common::seeded("layer-norm");
    let h: Vec<f32> = (0..2 * 7 * 33)
        .map(|_| rng.random_range(-4.0..9.0))
        .collect();
    let n = host(psac::sac::net::normalise(t3(h, [2, 7, 33], &d)));
    for row in n.chunks(33) {
        let m = row.iter().map(|&x| x as f64).sum::<f64>() / 33.0;
        let v = row.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / 33.0;
        assert!(
            m.abs() < 1e-5 && (v - 1.0).abs() < 1e-3,
            "mean {m}, variance {v}"
        );
    }
    // The clearance feature: the networks' inputs 18..30 are clip(d − 10, 0, 5) / 5 at the
    // paper's radii (threshold 5 + 3 + 2 cm); the other 18 are the linear map's.
    let plain = Config::load(None, &[]).unwrap();
    let feat = Config::load(None, &["sac.clearance_feature=true".into()]).unwrap();
    let shape = psac::sac::config::sac_shape(&feat);
    assert_eq!(shape.clearance, Some((10.0, 5.0)));
    let a = Sac::new(psac::sac::config::sac_shape(&plain), vec![member(3)], &d);
    let b = Sac::new(shape, vec![member(3)], &d);
    let mut obs = vec![0.0f32; 4 * OBS];
    let ds = [0.0f32, 9.0, 10.0, 10.5, 12.0, 14.9, 15.0, 80.0];
    for (i, o) in obs.chunks_mut(OBS).enumerate() {
        for j in 0..OBS {
            o[j] = if j >= 3 * JOINTS {
                ds[(i + j) % ds.len()]
            } else {
                0.1 * j as f32 - 0.7 * i as f32
            };
        }
    }
    let fa = host(a.features(t3(obs.clone(), [1, 4, OBS], &d)));
    let fb = host(b.features(t3(obs.clone(), [1, 4, OBS], &d)));
    for i in 0..4 {
        for j in 0..OBS {
            let (x, y) = (fa[i * OBS + j], fb[i * OBS + j]);
            if j < 3 * JOINTS {
                assert_eq!(x, y, "row {i} feature {j}");
            } else {
                let dist = obs[i * OBS + j];
                let want = ((dist - 10.0).clamp(0.0, 5.0)) / 5.0;
                assert!(
                    (y - want).abs() < 1e-6,
                    "row {i} feature {j}: {y} vs {want} (d = {dist})"
                );
                assert!(
                    (x - 0.01 * dist).abs() < 1e-6,
                    "row {i} feature {j} without it"
                );
            }
        }
    }
}

#[test]
fn the_critics_layer_norm_is_wired_and_the_clearance_feature_travels_with_a_policy() {
    let d = Device::flex();
    let mut rng = common::seeded("ln-wiring");
    // forward_normed = ReLU(normalise(x W + b)) per hidden layer, plain last layer.
    let net = psac::sac::net::Mlp::new(&[5, 8, 8, 3], &[1, 2], &d);
    let x: Vec<f32> = (0..2 * 4 * 5)
        .map(|_| rng.random_range(-2.0..2.0))
        .collect();
    let x = t3(x, [2, 4, 5], &d);
    let mut h = x.clone();
    for l in 0..3 {
        h = h.matmul(net.weights[l].clone()) + net.biases[l].clone();
        if l < 2 {
            h = burn::tensor::activation::relu(psac::sac::net::normalise(h));
        }
    }
    assert_eq!(host(net.forward_normed(x.clone(), true)), host(h));
    assert_ne!(
        host(net.forward_normed(x.clone(), true)),
        host(net.forward(x))
    );
    // The critics use it when sac.critic_layer_norm is set (same weights, other targets).
    let with = Config::load(None, &["sac.critic_layer_norm=true".into()]).unwrap();
    let plain = Config::load(None, &[]).unwrap();
    let a = Sac::new(psac::sac::config::sac_shape(&plain), vec![member(1)], &d);
    let b = Sac::new(psac::sac::config::sac_shape(&with), vec![member(1)], &d);
    let batch = random_batch(&mut rng, 1, 16, &d);
    let n = noise(&mut rng, 1, 16, &d);
    assert_ne!(
        host(a.critic_loss(&batch, n.next.clone())),
        host(b.critic_loss(&batch, n.next.clone()))
    );
    // A policy trained with the clearance feature keeps it when exported and loaded.
    let feat = Config::load(None, &["sac.clearance_feature=true".into()]).unwrap();
    let s = Sac::new(psac::sac::config::sac_shape(&feat), vec![member(2)], &d);
    let file =
        std::env::temp_dir().join(format!("psac-clearance-{}.safetensors", std::process::id()));
    psac::train::policy::export(&s, &file).unwrap();
    let back = psac::train::policy::load(&file, &plain).unwrap();
    assert_eq!(back.shape.clearance, Some((10.0, 5.0)));
    let obs: Vec<f32> = (0..20 * OBS).map(|_| rng.random_range(0.0..20.0)).collect();
    let o = t3(obs, [1, 20, OBS], &d);
    assert_eq!(host(s.act(o.clone(), None)), host(back.act(o, None)));
    let _ = std::fs::remove_file(&file);
}

#[test]
fn the_wire_feature_is_direction_times_nearness_and_travels_with_a_policy() {
    let d = Device::flex();
    let mut rng = common::seeded("wire-feature");
    let sets = ["env.observation=extended", "sac.wire_feature_range=10"].map(String::from);
    let c = Config::load(None, &sets).unwrap();
    let s = Sac::new(psac::sac::config::sac_shape(&c), vec![member(3)], &d);
    let n = 30;
    let obs: Vec<f32> = (0..n * 48).map(|_| rng.random_range(-8.0..8.0)).collect();
    let f = host(s.features(t3(obs.clone(), [1, n, 48], &d)));
    for i in 0..n {
        for link in 0..6 {
            let v = &obs[i * 48 + 30 + 3 * link..i * 48 + 33 + 3 * link];
            let len = v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
            let near = (1.0 - len / 10.0).clamp(0.0, 1.0);
            for k in 0..3 {
                let want = v[k] as f64 / len * near;
                let got = f[i * 48 + 30 + 3 * link + k] as f64;
                assert!(
                    (got - want).abs() < 1e-5,
                    "row {i} link {link}: {got} vs {want}"
                );
            }
        }
    }
    // The first 30 features are the linear map's, as without it.
    let plain = Config::load(None, &sets[..1]).unwrap();
    let p = Sac::new(psac::sac::config::sac_shape(&plain), vec![member(3)], &d);
    let g = host(p.features(t3(obs.clone(), [1, n, 48], &d)));
    for i in 0..n {
        assert_eq!(&f[i * 48..i * 48 + 30], &g[i * 48..i * 48 + 30]);
    }
    // Exported and loaded, the policy keeps it.
    let file = std::env::temp_dir().join(format!("psac-wire-{}.safetensors", std::process::id()));
    psac::train::policy::export(&s, &file).unwrap();
    let back = psac::train::policy::load(&file, &Config::default()).unwrap();
    assert_eq!(back.shape.wire_range, Some(10.0));
    let o = t3(obs, [1, n, 48], &d);
    assert_eq!(host(s.act(o.clone(), None)), host(back.act(o, None)));
    let _ = std::fs::remove_file(&file);
    // Without the extended observation there is nothing to transform: refused, named.
    let e = Config::load(None, &["sac.wire_feature_range=10".into()])
        .and_then(|c| c.validate().map(|_| c))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sac.wire_feature_range") && e.contains("extended"),
        "{e}"
    );
}

#[test]
fn the_margin_gradient_feature_is_its_direction_times_the_nearest_wire_s_nearness() {
    // The gradient observation (54 values) through sac.wire_feature_range = 10: the wire
    // vectors as with the extended one, then g/|g| · clip(1 − m/10, 0, 1), m the smallest
    // wire vector's length; without the range, g times distance_scale; exported and loaded,
    // a policy keeps its width (54) and its feature.
    let d = Device::flex();
    let mut rng = common::seeded("gradient-feature");
    let sets = ["env.observation=gradient", "sac.wire_feature_range=10"].map(String::from);
    let c = Config::load(None, &sets).unwrap();
    c.validate().unwrap();
    let s = Sac::new(psac::sac::config::sac_shape(&c), vec![member(3)], &d);
    let (n, w) = (40, 54);
    let mut obs: Vec<f32> = (0..n * w).map(|_| rng.random_range(-8.0..8.0)).collect();
    // Every other row with all its wire vectors beyond 10 cm (each component 8–20 cm).
    for i in (1..n).step_by(2) {
        for x in &mut obs[i * w + 30..i * w + 48] {
            *x = rng.random_range(8.0..20.0f32).copysign(*x);
        }
    }
    let f = host(s.features(t3(obs.clone(), [1, n, w], &d)));
    let ext = Config::load(None, &["env.observation=extended".into(), sets[1].clone()]).unwrap();
    let e = Sac::new(psac::sac::config::sac_shape(&ext), vec![member(3)], &d);
    let narrow: Vec<f32> = (0..n)
        .flat_map(|i| obs[i * w..i * w + 48].to_vec())
        .collect();
    let fe = host(e.features(t3(narrow, [1, n, 48], &d)));
    let (mut near_rows, mut far_rows) = (0, 0);
    for i in 0..n {
        assert_eq!(&f[i * w..i * w + 48], &fe[i * 48..i * 48 + 48], "row {i}");
        let m = (0..6)
            .map(|link| {
                let v = &obs[i * w + 30 + 3 * link..i * w + 33 + 3 * link];
                v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        let near = (1.0 - m / 10.0).clamp(0.0, 1.0);
        let g = &obs[i * w + 48..i * w + 54];
        let len = g.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
        for j in 0..6 {
            let want = g[j] as f64 / len * near;
            let got = f[i * w + 48 + j] as f64;
            assert!(
                (got - want).abs() < 1e-5,
                "row {i} joint {j}: {got} vs {want}"
            );
        }
        if near > 0.0 {
            near_rows += 1;
        } else {
            far_rows += 1;
        }
    }
    assert!(
        near_rows > 5 && far_rows > 5,
        "{near_rows} near, {far_rows} far"
    );
    // Without the range: the linear map, g times distance_scale.
    let plain = Config::load(None, &sets[..1]).unwrap();
    let p = Sac::new(psac::sac::config::sac_shape(&plain), vec![member(3)], &d);
    let fp = host(p.features(t3(obs.clone(), [1, n, w], &d)));
    let scale = plain.sac.distance_scale as f32;
    for i in 0..n {
        for j in 48..54 {
            assert!((fp[i * w + j] - obs[i * w + j] * scale).abs() < 1e-6);
        }
    }
    let file = std::env::temp_dir().join(format!("psac-grad-{}.safetensors", std::process::id()));
    psac::train::policy::export(&s, &file).unwrap();
    let back = psac::train::policy::load(&file, &Config::default()).unwrap();
    assert_eq!(
        (back.shape.obs_width, back.shape.wire_range),
        (w, Some(10.0))
    );
    let o = t3(obs, [1, n, w], &d);
    assert_eq!(host(s.act(o.clone(), None)), host(back.act(o, None)));
    let _ = std::fs::remove_file(&file);
}

#[test]
fn demo_resets_start_from_the_given_states_and_are_not_counted() {
    use psac::env::tensor::{HostEnv, TensorEnv};
    use rand::SeedableRng;
    let c = Config::load(None, &["env.max_episode_steps=3".into()]).unwrap();
    let d = Device::flex();
    let problem = psac::problem::Problem::resolve(&c).unwrap();
    let mut env = HostEnv::new(CpuEnv::new(EnvSetup::new(&c, &problem, 4)), &d);
    let still = || t3(vec![0.0; 4 * ACT], [1, 4, ACT], &d).reshape([4, ACT]);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // A D1-like state: the start moved by 0.1 rad in joint 1 (its observation as the env
    // builds it: q, q_l, q_g, d, d_l).
    let mut state = [0.0f32; OBS];
    let mut sc = problem.scenarios[0].clone();
    sc.start[0] += 0.1;
    let o = EnvSetup::new(&c, &problem, 1).reset_obs(&sc);
    for j in 0..OBS {
        state[j] = o[j] as f32;
    }
    let round = |env: &mut HostEnv<CpuEnv>| {
        for _ in 0..3 {
            env.step(still());
        }
    };
    round(&mut env); // four time-outs from the start
    assert_eq!(env.take_episode_stats(1)[0].episodes, 4);
    let states = psac::env::Rows::from_flat(OBS, state.to_vec());
    let n = env.demo_reset(1.0, &states, &mut rng).unwrap();
    assert_eq!(n, 4);
    let obs = host(env.observations().reshape([1, 4, OBS]));
    for i in 0..4 {
        assert_eq!(&obs[i * OBS..(i + 1) * OBS], &state[..], "instance {i}");
    }
    // A step moves from that state.
    let b = env.step(t3(vec![1.0; 4 * ACT], [1, 4, ACT], &d).reshape([4, ACT]));
    let next = host(b.next_obs.reshape([1, 4, OBS]));
    assert!((next[0] - (state[0] + c.env.step_size as f32)).abs() < 1e-6);
    env.step(still());
    env.step(still());
    // The episodes from D1 states are left out; the next ones (from the start) count.
    assert_eq!(env.take_episode_stats(1)[0].episodes, 0);
    round(&mut env);
    let s = env.take_episode_stats(1)[0];
    assert_eq!(s.episodes, 4);
    // Nothing ended at the last step but those four; with share 0 nobody restarts.
    assert_eq!(env.demo_reset(0.0, &states, &mut rng).unwrap(), 0);
}

#[test]
fn heldout_eval_of_a_policy_file_is_fixed_by_its_scenario_seed_and_plans_the_same_scenarios() {
    let dir = common::fresh_dir("heldout");
    let cfg = dir.join("config.toml");
    let sets = [
        "scenario.distribution=random",
        "scenario.count=4",
        "sac.hidden=[16, 16]",
        "pso.iterations=15",
        "pso.population=40",
    ]
    .map(String::from);
    let config = Config::load(None, &sets).unwrap();
    std::fs::write(&cfg, config.to_toml()).unwrap();
    let sac = Sac::new(
        psac::sac::config::sac_shape(&config),
        vec![psac::sac::config::member(&config)],
        &Device::flex(),
    );
    let file = dir.join("policy.safetensors");
    psac::train::policy::export(&sac, &file).unwrap();
    let heldout = |seed: &str, out: &str| -> serde_json::Value {
        let o = common::psac(
            &[
                "eval",
                "--policy",
                file.to_str().unwrap(),
                "--config",
                cfg.to_str().unwrap(),
                "--scenarios",
                "12",
                "--scenario-seed",
                seed,
                "--pso",
                "--device",
                "cpu",
                "--json",
                "--out",
                dir.join(out).to_str().unwrap(),
            ],
            "",
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let file: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(out).join("heldout.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(v, file, "stdout and heldout.json agree");
        v
    };
    let a = heldout("5", "a");
    let b = heldout("5", "b");
    let c = heldout("6", "c");
    for (v, seed) in [(&a, 5), (&c, 6)] {
        assert_eq!(v["scenario_seed"], seed);
        assert_eq!(v["scenarios"], 12);
        for who in ["policy", "pso"] {
            let o = &v[who];
            assert_eq!(o["episodes"], 12, "{who}");
            let counts: u64 = ["success", "collision", "out_of_range", "timeout"]
                .iter()
                .map(|k| {
                    let r = &o[*k];
                    let (rate, lo, hi) = (
                        r["rate"].as_f64().unwrap(),
                        r["lo"].as_f64().unwrap(),
                        r["hi"].as_f64().unwrap(),
                    );
                    assert!(lo <= rate && rate <= hi && (0.0..=1.0).contains(&lo) && hi <= 1.0);
                    assert!(hi - lo > 0.05, "12 episodes cannot pin a rate down: {r}");
                    r["count"].as_u64().unwrap()
                })
                .sum();
            assert_eq!(counts, 12, "{who}: every episode ends one way");
        }
    }
    // The same seed, the same scenarios and the same outcomes (timings aside).
    for who in ["policy", "pso"] {
        for k in [
            "success",
            "collision",
            "out_of_range",
            "timeout",
            "mean_steps_to_goal",
        ] {
            assert_eq!(a[who][k], b[who][k], "{who}.{k}");
        }
    }
    // An untrained policy does not reach these goals; the swarm plans most of them.
    assert_eq!(a["policy"]["success"]["count"], 0);
    let e: Vec<serde_json::Value> = serde_json::from_str::<serde_json::Value>(
        &std::fs::read_to_string(dir.join("c").join("eval.json")).unwrap(),
    )
    .unwrap()["per_episode"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(e.len(), 12);
    // A fixed distribution has no held-out set: exit 2, naming the flag.
    let fixed = dir.join("fixed.toml");
    std::fs::write(&fixed, Config::default().to_toml()).unwrap();
    let o = common::psac(
        &[
            "eval",
            "--policy",
            file.to_str().unwrap(),
            "--config",
            fixed.to_str().unwrap(),
            "--scenarios",
            "4",
            "--scenario-seed",
            "1",
        ],
        "",
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--scenario-seed = 1"));
    let _ = std::fs::remove_dir_all(&dir);
}
