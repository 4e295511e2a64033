//! The learner on the device: burn on psac's own wgpu device, tensors and kernel buffers
//! exchanged by device-side copies, the device env as the learner sees it against the CPU
//! twin, a few updates of the whole training loop on the adapter (lavapipe in CI), and one
//! update and a short loop against the same on flex.

use burn::tensor::{Tensor, TensorData};
use kernels_tests::{assert_no_mismatch, close, ctx, rng};
use psac::config::Config;
use psac::env::gpu::GpuEnv;
use psac::env::tensor::{rows_tensor, tensor_rows, HostEnv, TensorEnv};
use psac::env::{cpu::CpuEnv, EnvSetup};
use psac::gpu::bridge::wgpu_view;
use psac::model::JOINTS;
use psac::model::OBS;
use rand::Rng;

#[test]
fn burn_runs_on_the_psac_device() {
    let device = ctx().burn_device().expect("burn initialises on GpuContext");
    let a = Tensor::<2>::from_data(
        TensorData::new(vec![1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0], [2, 3]),
        &device,
    );
    let b = Tensor::<2>::from_data(
        TensorData::new(vec![1.0f32, 0.0, -1.0, 2.0, 0.5, 1.0], [3, 2]),
        &device,
    );
    let c: Vec<f32> = a.matmul(b).into_data().try_into_vec().unwrap();
    // [[1,2,3],[4,5,6]] · [[1,0],[-1,2],[0.5,1]]
    assert_eq!(c, vec![0.5, 7.0, 2.0, 16.0]);
    // The same device again, not a second registration.
    assert!(ctx().burn_device().is_ok());
}

#[test]
fn tensor_buffers_round_trip_through_device_copies() {
    let c = ctx();
    let device = c.burn_device().unwrap();
    let mut r = rng(71);
    for n in [1usize, 16, 1000, 40_001] {
        let host: Vec<f32> = (0..n * 3).map(|_| r.random_range(-5.0..5.0)).collect();
        let t = Tensor::<2>::from_data(TensorData::new(host.clone(), [n, 3]), &device);
        // Tensor → psac buffer (poisoned first).
        let dst = c.poisoned_output("copy target", n * 3);
        let v = wgpu_view(&t).expect("a wgpu tensor");
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(&v.buffer, v.offset, &dst, 0, v.size);
        c.queue.submit([enc.finish()]);
        drop(v);
        let back: Vec<f32> = c.read_back(&dst, (n * 12) as u64);
        assert_eq!(back, host, "n = {n}: tensor → buffer");
        // psac buffer → a fresh tensor (poisoned first, so an unwritten element shows).
        let src = c.storage_from("copy source", &host);
        let fresh = Tensor::<2>::full([n, 3], f32::NAN, &device);
        let v = wgpu_view(&fresh).unwrap();
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(&src, 0, &v.buffer, v.offset, v.size);
        c.queue.submit([enc.finish()]);
        drop(v);
        let got: Vec<f32> = fresh.into_data().try_into_vec().unwrap();
        assert_eq!(got, host, "n = {n}: buffer → tensor");
    }
}

#[test]
fn device_env_matches_the_cpu_twin_through_tensors() {
    let c = ctx();
    let device = c.burn_device().unwrap();
    let flex = burn::tensor::Device::flex();
    let config = Config::load(None, &["env.max_episode_steps=7".into()]).unwrap();
    let n = 300;
    let setup = EnvSetup::new(
        &config,
        &psac::problem::Problem::resolve(&config).unwrap(),
        n,
    );
    let mut gpu = GpuEnv::with_learner(c, setup.clone(), &device).unwrap();
    let mut cpu = HostEnv::new(CpuEnv::new(setup), &flex);
    let mut r = rng(72);
    let mut bad = Vec::new();
    let obs0: Vec<[f32; OBS]> = tensor_rows(gpu.observations());
    let want0: Vec<[f32; OBS]> = tensor_rows(cpu.observations());
    assert_eq!(obs0.len(), n);
    for i in 0..n {
        for j in 0..OBS {
            if !close(obs0[i][j], want0[i][j] as f64, 1e-4, 1e-5) {
                bad.push(("obs0", i, j, obs0[i][j], want0[i][j]));
            }
        }
    }
    for step in 0..16 {
        let a: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| r.random_range(-1.2..1.2)))
            .collect();
        let g = gpu.step(rows_tensor(&a, &device));
        let w = cpu.step(rows_tensor(&a, &flex));
        let cols = |t: Tensor<2>| -> Vec<f32> { t.into_data().try_into_vec().unwrap() };
        for (name, gt, wt, tol) in [
            ("next_obs", g.next_obs, w.next_obs, 2e-3),
            ("obs", g.obs, w.obs, 2e-3),
            ("reward", g.reward, w.reward, 2e-2),
            ("terminated", g.terminated, w.terminated, 0.0),
        ] {
            let (gv, wv) = (cols(gt), cols(wt));
            assert_eq!(gv.len(), wv.len());
            for (k, (x, y)) in gv.iter().zip(&wv).enumerate() {
                if !close(*x, *y as f64, tol, 1e-4) {
                    bad.push((name, step, k, *x, *y));
                }
            }
        }
    }
    assert_no_mismatch(&bad);
    // Episode statistics summed on the device = those counted on the host.
    let gs = gpu.take_episode_stats(3);
    let cs = cpu.take_episode_stats(3);
    for (g, w) in gs.iter().zip(&cs) {
        assert_eq!(
            (
                g.episodes,
                g.success,
                g.collision,
                g.out_of_range,
                g.timeout
            ),
            (
                w.episodes,
                w.success,
                w.collision,
                w.out_of_range,
                w.timeout
            )
        );
        assert!(g.episodes > 0);
        assert!(
            (g.return_sum - w.return_sum).abs() <= 1e-2 * (1.0 + w.return_sum.abs()),
            "{} vs {}",
            g.return_sum,
            w.return_sum
        );
    }
}

#[test]
fn the_training_loop_runs_on_the_adapter() {
    use psac::train::Trainer;
    let dir = std::env::temp_dir().join(format!("psac-device-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let set: Vec<String> = [
        "env.num_envs=16",
        "sac.hidden=[32,32]",
        "sac.batch_size=64",
        "run.epoch_env_steps=160",
        "run.env_steps=320",
        "train.learning_starts=160",
        "train.algo=dsac",
        "train.updates_per_step=1",
        "train.checkpoint_every=1",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([format!("run.out_dir={:?}", dir.display().to_string())])
    .collect();
    let config = Config::load(None, &set).unwrap();
    let run = psac::run::Run::resolve(config).unwrap();
    let mut t = Trainer::open(run, kernels_tests::backend(), false, None).unwrap();
    let mut seen = Vec::new();
    let summary = t.run(|r| seen.push(r.clone())).unwrap();
    assert_eq!(seen.len(), 2);
    assert_eq!(summary.counters.env_steps, 320);
    // Ten vector steps after learning_starts, one update each.
    assert_eq!(summary.counters.updates, 10);
    let last = &seen[1];
    for (name, v) in [
        ("q_loss", last.q_loss),
        ("pi_loss", last.pi_loss),
        ("alpha", last.alpha),
        ("entropy", last.entropy),
    ] {
        assert!(v.is_some_and(f64::is_finite), "{name} = {v:?}");
    }
    assert!(dir.join("checkpoint.bin").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

/// One SAC update on burn's wgpu backend (the adapter) against the same update on flex: the
/// same weights (host-seeded), minibatch and noise (fresh random, host-drawn). The statistics
/// (computed before the step) agree to float32 rounding; so do the parameters after the
/// step, except where Adam's first step, lr · g / (|g| + ε), turns a gradient at the rounding
/// level into a different sign: those elements (at most 1 in 1000) may differ by up to 2 lr.
#[test]
fn one_sac_update_on_the_adapter_equals_the_update_on_flex() {
    use psac::sac::{Batch, Noise, Sac, ACT};
    let c = ctx();
    let gpu = c.burn_device().unwrap();
    let flex = burn::tensor::Device::flex();
    let config = Config::load(
        None,
        &["sac.hidden=[32,32]".into(), "sac.batch_size=96".into()],
    )
    .unwrap();
    let (k, b) = (2usize, 96usize);
    let members: Vec<_> = (0..k)
        .map(|i| {
            let mut m = psac::sac::config::member(&config);
            m.seed = 10 + i as u64;
            m
        })
        .collect();
    let mut r = rng(0x5ac);
    let mut draw = |n: usize, scale: f32| -> Vec<f32> {
        (0..n)
            .map(|_| scale * r.random_range(-1.0f32..1.0))
            .collect()
    };
    let obs = draw(k * b * OBS, 2.0);
    let action = draw(k * b * ACT, 0.99);
    let reward = draw(k * b, 3.0);
    let next_obs = draw(k * b * OBS, 2.0);
    let terminated: Vec<f32> = draw(k * b, 1.0)
        .iter()
        .map(|&x| f32::from(x > 0.8))
        .collect();
    let noise_next = draw(k * b * ACT, 1.5);
    let noise_cur = draw(k * b * ACT, 1.5);
    let run = |d: &burn::tensor::Device| {
        let t =
            |v: &[f32], w: usize| Tensor::<3>::from_data(TensorData::new(v.to_vec(), [k, b, w]), d);
        let batch = Batch {
            obs: t(&obs, OBS),
            action: t(&action, ACT),
            reward: t(&reward, 1),
            next_obs: t(&next_obs, OBS),
            terminated: t(&terminated, 1),
        };
        let noise = Noise {
            next: t(&noise_next, ACT),
            current: t(&noise_cur, ACT),
        };
        let mut sac = Sac::new(psac::sac::config::sac_shape(&config), members.clone(), d);
        // One part on both backends: the same arithmetic, only the device differs.
        let stats: Vec<f32> = sac
            .update_in_parts(&batch, &noise, 1)
            .into_data()
            .try_into_vec()
            .unwrap();
        let mut params: Vec<Vec<f32>> = sac
            .actor
            .params()
            .into_iter()
            .chain(sac.critic.params())
            .chain(sac.critic_target.params())
            .chain([sac.log_alpha.clone()])
            .map(|p| p.into_data().try_into_vec().unwrap())
            .collect();
        params.push(stats.clone());
        (stats, params)
    };
    let (want_stats, want) = run(&flex);
    let (got_stats, got) = run(&gpu);
    // Statistics: Q loss, π loss, α, entropy per member.
    let mut bad = Vec::new();
    for (i, (&g, &w)) in got_stats.iter().zip(&want_stats).enumerate() {
        if !close(g, w as f64, 1e-4, 1e-4) {
            bad.push((i, g, w));
        }
    }
    assert_no_mismatch(&bad);
    let lr = config
        .sac
        .actor_lr
        .max(config.sac.critic_lr)
        .max(config.sac.alpha_lr);
    let (mut total, mut flipped) = (0usize, 0usize);
    let mut bad = Vec::new();
    for (p, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g.len(), w.len());
        for (i, (&g, &w)) in g.iter().zip(w).enumerate() {
            total += 1;
            let d = (g as f64 - w as f64).abs();
            if d > 1e-5 + 1e-4 * (w as f64).abs() {
                flipped += 1;
                if !(g.is_finite() && d <= 2.0 * lr * 1.01 + 1e-5) {
                    bad.push((p, i, g, w));
                }
            }
        }
    }
    assert_no_mismatch(&bad);
    assert!(
        flipped * 1000 <= total,
        "{flipped} of {total} parameters differ by more than rounding"
    );
}

/// A short training loop on the device (the env kernels, the replay ring and the learner all
/// on the adapter) against the same loop on the CPU (the rayon/float64 twin and flex), every
/// random draw (warm-up actions, π's noise, minibatch indices, update noise) taken from one
/// seeded host source so both see the same ones. Per epoch the episode counts and outcomes
/// agree exactly and the statistics to 1e-4 · (1 + |x|) (float32 against float64 env
/// arithmetic, carried through 50 updates; seen: 3e-7); a different seed moves them by far more.
#[test]
fn a_short_device_training_loop_gives_the_statistics_of_the_cpu_loop() {
    use psac::gpu::device::Backend;
    use psac::sac::draw;
    use psac::train::Trainer;
    let run = |backend: &Backend, tag: &str, seed: u64| {
        let dir = std::env::temp_dir().join(format!("psac-loop-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let set: Vec<String> = [
            "env.num_envs=16",
            "env.max_episode_steps=12",
            "sac.hidden=[32,32]",
            "sac.batch_size=64",
            "run.epoch_env_steps=480",
            "run.env_steps=960",
            "train.learning_starts=160",
            "train.algo=dsac",
            "train.updates_per_step=1",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([
            format!("run.seed={seed}"),
            format!("run.out_dir={:?}", dir.display().to_string()),
        ])
        .collect();
        let config = Config::load(None, &set).unwrap();
        draw::draw_on_host(seed);
        let resolved = psac::run::Run::resolve(config).unwrap();
        let mut t = Trainer::open(resolved, backend, false, None).unwrap();
        let mut rows = Vec::new();
        t.run(|r| rows.push(r.clone())).unwrap();
        draw::draw_on_device();
        let _ = std::fs::remove_dir_all(&dir);
        rows
    };
    let want = run(&Backend::Cpu, "cpu", 3);
    let got = run(kernels_tests::backend(), "gpu", 3);
    let other = run(&Backend::Cpu, "cpu-other", 4);
    assert_eq!((want.len(), got.len()), (2, 2));
    let stats = |r: &psac::train::metrics::EpochRow| {
        [
            ("avg_ep_ret", r.avg_ep_ret),
            ("q_loss", r.q_loss),
            ("pi_loss", r.pi_loss),
            ("alpha", r.alpha),
            ("entropy", r.entropy),
        ]
    };
    let mut bad = Vec::new();
    let mut apart = 0.0f64;
    for ((g, w), o) in got.iter().zip(&want).zip(&other) {
        assert_eq!(g.episodes, w.episodes, "epoch {}", w.epoch);
        assert!(
            w.episodes >= 16,
            "epoch {}: {} episodes",
            w.epoch,
            w.episodes
        );
        assert_eq!(g.updates, w.updates);
        for (name, x, y) in [
            ("success_rate", g.success_rate, w.success_rate),
            ("collision_rate", g.collision_rate, w.collision_rate),
            (
                "out_of_range_rate",
                g.out_of_range_rate,
                w.out_of_range_rate,
            ),
            ("timeout_rate", g.timeout_rate, w.timeout_rate),
        ] {
            assert_eq!(x, y, "epoch {}: {name}", w.epoch);
        }
        for (((name, x), (_, y)), (_, z)) in stats(g).into_iter().zip(stats(w)).zip(stats(o)) {
            let (x, y) = (x.expect(name), y.expect(name));
            eprintln!(
                "epoch {} {name}: device {x} cpu {y} (other seed {z:?})",
                w.epoch
            );
            let near = (x - y).abs() <= 1e-4 * (1.0 + y.abs());
            if !near {
                bad.push((w.epoch, name, x, y));
            }
            if let Some(z) = z {
                apart = apart.max((z - y).abs() / (1e-4 * (1.0 + y.abs())));
            }
        }
    }
    assert_no_mismatch(&bad);
    assert!(
        apart > 100.0,
        "another seed should move the statistics: {apart}"
    );
}
