//! The SAC learner on burn's flex backend: log-probability, Bellman target, Polyak averaging,
//! temperature, and K batched members against K separate learners.
#![allow(clippy::needless_range_loop)] // samples index several parallel arrays

mod common;

use common::{host, random_batch, t3};

use burn::tensor::{Device, Tensor, TensorData};
use psac::config::Config;
use psac::model::OBS;
use psac::sac::net::Mlp;
use psac::sac::replay::Replay;
use psac::sac::{tanh_gaussian, Batch, Guide, Member, Noise, Sac, ACT};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

fn member(seed: u64) -> Member {
    let c = Config::default();
    Member {
        seed,
        gamma: c.sac.gamma,
        tau: c.sac.tau,
        actor_lr: c.sac.actor_lr,
        critic_lr: c.sac.critic_lr,
        alpha_lr: c.sac.alpha_lr,
        initial_alpha: c.sac.initial_alpha,
        target_entropy: c.sac.target_entropy,
    }
}

fn small_shape(batch: usize) -> psac::sac::SacShape {
    let mut s = psac::sac::config::sac_shape(&Config::default());
    s.hidden = vec![16, 16];
    s.batch_size = batch;
    s
}

fn normal(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    // Box–Muller.
    (0..n)
        .map(|_| {
            let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
            ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
        })
        .collect()
}

#[test]
fn tanh_gaussian_log_prob_matches_a_numerical_density() {
    let d = Device::flex();
    let mut rng = common::seeded("tanh_gaussian");
    let n = 4000;
    let mean: Vec<f32> = (0..n * ACT).map(|_| rng.random_range(-2.0..2.0)).collect();
    let log_std: Vec<f32> = (0..n * ACT).map(|_| rng.random_range(-3.0..1.0)).collect();
    let eps = normal(&mut rng, n * ACT);
    let u: Vec<f32> = (0..n * ACT)
        .map(|i| mean[i] + log_std[i].exp() * eps[i])
        .collect();
    let (a, logp) = tanh_gaussian(
        t3(u.clone(), [1, n, ACT], &d),
        t3(log_std.clone(), [1, n, ACT], &d),
        t3(eps.clone(), [1, n, ACT], &d),
    );
    let (a, logp) = (host(a), host(logp));
    for i in 0..n {
        // Reference in float64: the density of a = tanh(u), u ~ N(μ, σ²), by change of
        // variables with the Jacobian of tanh taken by central differences.
        let mut reference = 0.0f64;
        for j in 0..ACT {
            let k = i * ACT + j;
            let (m, s, uu) = (mean[k] as f64, (log_std[k] as f64).exp(), u[k] as f64);
            let z = (uu - m) / s;
            let log_normal = -0.5 * z * z - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
            let h = 1e-5 * (1.0 + uu.abs());
            let jac = ((uu + h).tanh() - (uu - h).tanh()) / (2.0 * h);
            reference += log_normal - jac.ln();
            assert!((a[k] as f64 - uu.tanh()).abs() < 1e-6, "a = tanh(u)");
        }
        let got = logp[i] as f64;
        // Where tanh saturates, 1 − tanh² underflows in float32 and the reference's finite
        // difference loses digits: the stated tolerance is 1e-3 relative or 2e-3 absolute.
        let tol = 2e-3f64.max(1e-3 * reference.abs());
        assert!(
            (got - reference).abs() <= tol,
            "sample {i}: {got} vs {reference}"
        );
    }
}

/// Actor, critic and target of `sac` set so that the target is known by hand: the actor
/// outputs mean `m` and raw log-std `r` everywhere (zero weights), every target critic outputs
/// `c` (zero weights, bias c), every online critic `q`.
fn constant_networks(sac: &mut Sac, m: f32, r: f32, c: f32, q: f32) {
    let set = |net: &mut Mlp, last_bias: &dyn Fn(usize) -> f32| {
        for w in net.weights.iter_mut() {
            *w = w.zeros_like();
        }
        let last = net.biases.len() - 1;
        for (l, b) in net.biases.iter_mut().enumerate() {
            if l < last {
                *b = b.zeros_like();
            } else {
                let [k, _, o] = b.dims();
                let v: Vec<f32> = (0..k * o).map(|i| last_bias(i % o)).collect();
                *b = t3(v, [k, 1, o], &b.device());
            }
        }
    };
    set(&mut sac.actor, &|j| if j < ACT { m } else { r });
    set(&mut sac.critic_target, &|_| c);
    set(&mut sac.critic, &|_| q);
}

#[test]
fn bellman_target_on_a_hand_made_batch() {
    let d = Device::flex();
    let mut sac = Sac::new(small_shape(4), vec![member(1)], &d);
    let (m, r, c, q) = (0.3f32, 0.0f32, 5.0f32, 1.5f32);
    constant_networks(&mut sac, m, r, c, q);
    // raw log-std 0 → log σ = lo + (hi − lo)/2.
    let shape = &sac.shape;
    let log_std = (shape.log_std_min + 0.5 * (shape.log_std_max - shape.log_std_min)) as f32;
    let rewards = [1.0f32, -2.0, 0.5, 200.0];
    // Rows 0 and 2 go on (row 2 as a time-out would: not terminal), rows 1 and 3 are terminal.
    let terminated = [0.0f32, 1.0, 0.0, 1.0];
    let eps: Vec<f32> = (0..4 * ACT).map(|i| (i as f32 * 0.37).sin()).collect();
    let b = Batch {
        obs: Tensor::zeros([1, 4, OBS], &d),
        action: Tensor::zeros([1, 4, ACT], &d),
        reward: t3(rewards.to_vec(), [1, 4, 1], &d),
        next_obs: Tensor::ones([1, 4, OBS], &d),
        terminated: t3(terminated.to_vec(), [1, 4, 1], &d),
    };
    let y = host(sac.bellman_target(&b, t3(eps.clone(), [1, 4, ACT], &d)));
    let gamma = Config::default().sac.gamma;
    let alpha = Config::default().sac.initial_alpha;
    for row in 0..4 {
        // log π(a'|s') by hand, float64.
        let mut logp = 0.0f64;
        for j in 0..ACT {
            let e = eps[row * ACT + j] as f64;
            let u = m as f64 + (log_std as f64).exp() * e;
            logp += -0.5 * e * e
                - log_std as f64
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - (1.0 - u.tanh().powi(2)).ln();
        }
        let expect = rewards[row] as f64
            + gamma * (1.0 - terminated[row] as f64) * (c as f64 - alpha * logp);
        assert!(
            (y[row] as f64 - expect).abs() < 1e-4 * (1.0 + expect.abs()),
            "row {row}: y = {} vs {expect}",
            y[row]
        );
    }
    // The critic loss is the mean of (Q − y)² (both critics output q).
    let noise = t3(eps, [1, 4, ACT], &d);
    let loss = host(sac.critic_loss(&b, noise))[0] as f64;
    let expect: f64 = y
        .iter()
        .map(|&v| (q as f64 - v as f64).powi(2))
        .sum::<f64>()
        / 4.0;
    assert!(
        (loss - expect).abs() < 1e-4 * (1.0 + expect),
        "{loss} vs {expect}"
    );
}

#[test]
fn polyak_update_blends_each_member_with_its_own_tau() {
    let d = Device::flex();
    let online = Mlp::new(&[5, 7, 3], &[1, 2], &d);
    let mut target = Mlp::new(&[5, 7, 3], &[3, 4], &d);
    let before = target.clone();
    let tau = t3(vec![0.005, 0.5], [2, 1, 1], &d);
    target.polyak_toward(&online, &tau);
    for ((t, b), o) in target
        .params()
        .into_iter()
        .zip(before.params())
        .zip(online.params())
    {
        let [k, _, _] = t.dims();
        let per = t.dims()[1] * t.dims()[2];
        let (t, b, o) = (host(t), host(b), host(o));
        for i in 0..t.len() {
            let tau = [0.005f64, 0.5][i / per % k];
            let expect = tau * o[i] as f64 + (1.0 - tau) * b[i] as f64;
            assert!((t[i] as f64 - expect).abs() < 1e-6, "element {i}");
        }
    }
}

#[test]
fn alpha_moves_toward_the_target_entropy() {
    let d = Device::flex();
    let mut rng = common::seeded("alpha");
    for (target_entropy, grows) in [(50.0, true), (-50.0, false)] {
        let mut m = member(7);
        m.target_entropy = target_entropy;
        let mut sac = Sac::new(small_shape(64), vec![m], &d);
        let before = host(sac.log_alpha.clone())[0];
        for _ in 0..20 {
            let b = random_batch(&mut rng, 1, 64, &d);
            let noise = Noise {
                next: t3(normal(&mut rng, 64 * ACT), [1, 64, ACT], &d),
                current: t3(normal(&mut rng, 64 * ACT), [1, 64, ACT], &d),
            };
            sac.update(&b, &noise);
        }
        let after = host(sac.log_alpha.clone())[0];
        // The entropy of this policy is far below 50 nats and far above −50.
        assert_eq!(
            after > before,
            grows,
            "H̄ = {target_entropy}: log α {before} → {after}"
        );
        // Adam moves log α by about lr per step.
        assert!(
            (after - before).abs() > 0.5 * 20.0 * 1e-3,
            "{before} → {after}"
        );
    }
}

#[test]
fn batched_members_match_separate_learners() {
    batched_members_match_separate_learners_at(32);
}

#[test]
fn batched_members_match_separate_learners_in_a_sharded_update() {
    // 160 samples: the CPU update cuts each minibatch into two parts.
    let d = Device::flex();
    let sac = Sac::new(small_shape(160), vec![member(1)], &d);
    assert_eq!(sac.shards(160), psac::sac::MAX_PARTS);
    batched_members_match_separate_learners_at(160);
}

#[test]
fn an_update_in_two_parts_equals_the_update_in_one() {
    // Every loss is a sum over samples, so cutting the minibatch into parts (each with its own
    // graph, on its own thread) and summing their gradients is the same gradient step.
    let d = Device::flex();
    let mut rng = common::seeded("parts");
    let (k, b) = (2usize, 201usize); // an odd size: parts of 100 and 101
    let members = vec![member(7), member(8)];
    let mut whole = Sac::new(small_shape(b), members.clone(), &d);
    let mut parted = Sac::new(small_shape(b), members, &d);
    // Plain SAC, then P-SAC's guided steps (D1 rows in both parts: 150 of 201): MC floor and
    // behaviour cloning, with the Q-filter, and BC alone with α held (pre-training).
    for step in 0..5 {
        let data = random_batch(&mut rng, k, b, &d);
        let noise = Noise {
            next: t3(normal(&mut rng, k * b * ACT), [k, b, ACT], &d),
            current: t3(normal(&mut rng, k * b * ACT), [k, b, ACT], &d),
        };
        let demos = 150;
        let floor: Vec<f32> = (0..k * demos)
            .map(|_| rng.random_range(-5.0..5.0))
            .collect();
        let guide = match step {
            0 | 1 => Guide::none(),
            _ => Guide {
                demos,
                floor: Some(t3(floor, [k, demos, 1], &d)),
                bc_weight: 0.5,
                q_filter: step == 3,
                bc_clip: 0.97,
                bc_only: step == 4,
                freeze_alpha: step == 4,
            },
        };
        let s1: Vec<f32> = whole
            .update_guided(&data, &noise, &guide, 1)
            .into_data()
            .try_into_vec()
            .unwrap();
        let s2: Vec<f32> = parted
            .update_guided(&data, &noise, &guide, 2)
            .into_data()
            .try_into_vec()
            .unwrap();
        for (j, (x, y)) in s1.iter().zip(&s2).enumerate() {
            assert!(
                (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                "step {step} statistic {j}: {x} in one part vs {y} in two"
            );
        }
    }
    let all = |s: &Sac| {
        let mut p = s.actor.params();
        p.extend(s.critic.params());
        p.extend(s.critic_target.params());
        p.push(s.log_alpha.clone());
        p.into_iter().flat_map(host).collect::<Vec<f32>>()
    };
    let (w, p) = (all(&whole), all(&parted));
    assert_eq!(w.len(), p.len());
    let mut moved = 0;
    for (j, (x, y)) in w.iter().zip(&p).enumerate() {
        assert!(
            (x - y).abs() <= 1e-5 + 1e-4 * y.abs(),
            "parameter {j}: {x} in one part vs {y} in two"
        );
        moved += usize::from(x != y);
    }
    // Float rounding differs between the two (the sums are taken in another order), so
    // identical parameters everywhere would mean the parts were never used.
    assert!(
        moved > 0,
        "the two-part update gave bit-identical parameters"
    );
}

#[test]
fn a_two_part_update_gives_the_same_bits_whichever_thread_runs_what() {
    // The two halves share a two-thread pool: a thread that finishes its half first takes
    // work of the other half (gemm's column blocks, flex's chunks), so which thread computes
    // what changes from one update to the next. At batch 500 the hidden layers' matmuls are
    // large enough for gemm to split them. The arithmetic of every element must not depend
    // on that: two copies of a learner, updated on the same data, stay the same bits.
    let config = psac::config::Config::default();
    let d = Device::flex();
    let (mut a, data, noise) = psac::sac::bench_learner(&config, 1, 500, &d);
    let mut b = a.clone();
    assert_eq!(a.shards(500), 2, "the update runs in two parts");
    let (mut sa, mut sb) = (Vec::new(), Vec::new());
    for _ in 0..8 {
        sa.push(bits(a.update(&data, &noise).unsqueeze()));
    }
    for _ in 0..8 {
        sb.push(bits(b.update(&data, &noise).unsqueeze()));
    }
    assert_eq!(sa, sb, "the statistics of the two copies");
    let all = |s: &Sac| {
        let mut p = s.actor.params();
        p.extend(s.critic.params());
        p.extend(s.critic_target.params());
        p.extend(s.critic_opt.m.iter().cloned());
        p.extend(s.actor_opt.v.iter().cloned());
        p.push(s.log_alpha.clone());
        p.into_iter().flat_map(bits).collect::<Vec<u32>>()
    };
    assert_eq!(
        all(&a),
        all(&b),
        "the parameters and moments of the two copies"
    );
    assert_ne!(sa[0], sa[7], "the learner moved");
}

/// K batched members against K separate learners, for `b` samples per minibatch.
fn batched_members_match_separate_learners_at(b: usize) {
    let d = Device::flex();
    let mut rng = common::seeded("batched");
    let (k, steps) = (3usize, 5);
    let members: Vec<Member> = (0..k)
        .map(|i| {
            let mut m = member(100 + i as u64);
            m.actor_lr = [1e-3, 3e-4, 3e-3][i];
            m.critic_lr = [1e-3, 2e-3, 5e-4][i];
            m.gamma = [0.99, 0.95, 0.9][i];
            m.tau = [0.005, 0.01, 0.05][i];
            m.target_entropy = [-6.0, -3.0, 0.0][i];
            m
        })
        .collect();
    let mut batched = Sac::new(small_shape(b), members.clone(), &d);
    let mut single: Vec<Sac> = members
        .iter()
        .map(|m| Sac::new(small_shape(b), vec![m.clone()], &d))
        .collect();
    for _ in 0..steps {
        let data = random_batch(&mut rng, k, b, &d);
        let noise = Noise {
            next: t3(normal(&mut rng, k * b * ACT), [k, b, ACT], &d),
            current: t3(normal(&mut rng, k * b * ACT), [k, b, ACT], &d),
        };
        batched.update(&data, &noise);
        let part = |t: &Tensor<3>, i: usize| {
            let [_, n, c] = t.dims();
            t.clone().slice([i..i + 1, 0..n, 0..c])
        };
        for (i, s) in single.iter_mut().enumerate() {
            let mine = Batch {
                obs: part(&data.obs, i),
                action: part(&data.action, i),
                reward: part(&data.reward, i),
                next_obs: part(&data.next_obs, i),
                terminated: part(&data.terminated, i),
            };
            let n = Noise {
                next: part(&noise.next, i),
                current: part(&noise.current, i),
            };
            s.update(&mine, &n);
        }
    }
    // Every parameter of member i equals learner i's (float32 tolerance).
    let nets = |s: &Sac| {
        vec![
            s.actor.params(),
            s.critic.params(),
            s.critic_target.params(),
            vec![s.log_alpha.clone()],
        ]
    };
    for (i, s) in single.iter().enumerate() {
        for (net, (bp, sp)) in nets(&batched).into_iter().zip(nets(s)).enumerate() {
            for (bt, st) in bp.into_iter().zip(sp) {
                let [rows, n, c] = bt.dims();
                // Critic nets hold 2K members: critic c of member m is row c·K + m.
                let pick: Vec<usize> = if rows == 2 * k {
                    vec![i, k + i]
                } else {
                    vec![i]
                };
                let mine: Vec<f32> = pick
                    .iter()
                    .flat_map(|&r| host(bt.clone().slice([r..r + 1, 0..n, 0..c])))
                    .collect();
                let theirs = host(st);
                assert_eq!(mine.len(), theirs.len());
                for (j, (x, y)) in mine.iter().zip(&theirs).enumerate() {
                    assert!(
                        (x - y).abs() <= 1e-5 + 1e-4 * y.abs(),
                        "member {i} net {net} element {j}: {x} vs {y}"
                    );
                }
            }
        }
    }
}

#[test]
fn replay_ring_wraps_and_keeps_its_protected_rows() {
    let d = Device::flex();
    let mut r = Replay::new(1, 10, OBS, &d);
    let rows = |start: usize, n: usize| {
        let v = |c: usize| {
            (start..start + n)
                .flat_map(|i| std::iter::repeat_n(i as f32, c))
                .collect::<Vec<f32>>()
        };
        Batch {
            obs: t3(v(OBS), [1, n, OBS], &d),
            action: t3(v(ACT), [1, n, ACT], &d),
            reward: t3(v(1), [1, n, 1], &d),
            next_obs: t3(v(OBS), [1, n, OBS], &d),
            terminated: t3(v(1), [1, n, 1], &d),
        }
    };
    r.insert(&rows(0, 3));
    r.protect_current();
    r.insert(&rows(100, 5));
    r.insert(&rows(200, 4)); // 2 fit, 2 wrap to row 3
    assert_eq!(r.len, 10);
    let reward = host(r.data().reward);
    assert_eq!(
        reward,
        vec![0.0, 1.0, 2.0, 202.0, 203.0, 102.0, 103.0, 104.0, 200.0, 201.0]
    );
    assert_eq!(r.pos, 5);
    let idx = burn::tensor::Tensor::<2, burn::tensor::Int>::from_data(
        TensorData::new(vec![0i64, 9, 3], [1, 3]),
        &d,
    );
    let g = host(r.gather(idx).obs);
    assert_eq!(g[0], 0.0);
    assert_eq!(g[OBS], 201.0);
    assert_eq!(g[2 * OBS], 202.0);
    // Sampled indices stay inside the filled rows.
    let s: Vec<i64> = r
        .sample_indices(1000)
        .into_data()
        .try_into_vec_as::<i64>()
        .unwrap();
    assert!(s.iter().all(|&i| (0..10).contains(&i)));
}

/// A buffer kept in parts (a binding cap holding 2 members' columns, 5 members: parts of
/// 2, 2, 1) holds, samples, selects and returns exactly what the one-part buffer does.
#[test]
fn replay_in_parts_equals_the_buffer_in_one_part() {
    use psac::sac::replay::{member_column_bytes, member_parts};
    let d = Device::flex();
    let (k, cap) = (5usize, 40usize);
    let one = member_column_bytes(cap, OBS);
    assert_eq!(one, (cap * OBS * 4) as u64);
    assert_eq!(
        member_parts(k, cap, OBS, 2 * one + 7).unwrap(),
        vec![0..2, 2..4, 4..5]
    );
    assert_eq!(member_parts(k, cap, OBS, 100 * one).unwrap(), vec![0..5]);
    assert_eq!(member_parts(k, cap, OBS, one).unwrap().len(), 5);
    let e = member_parts(k, cap, OBS, one - 1).unwrap_err();
    assert!(e.contains("40 rows × 30 floats"), "{e}");
    let mut whole = Replay::new(k, cap, OBS, &d);
    let mut split = Replay::within_binding(k, cap, OBS, &d, 2 * one + 7).unwrap();
    assert_eq!((whole.parts(), split.parts()), (1, 3));
    let mut r = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0x9a);
    let mut insert = |n: usize, protect: bool| {
        let b = random_batch(&mut r, k, n, &d);
        whole.insert(&b);
        split.insert(&b);
        if protect {
            whole.protect_current();
            split.protect_current();
        }
    };
    insert(7, true);
    for n in [16, 16, 9, 16] {
        insert(n, false); // wraps past the protected rows
    }
    assert_eq!((whole.len, whole.pos), (split.len, split.pos));
    let cols = |b: Batch| {
        [b.obs, b.action, b.reward, b.next_obs, b.terminated]
            .into_iter()
            .map(host)
            .collect::<Vec<_>>()
    };
    assert_eq!(cols(whole.data()), cols(split.data()));
    assert_eq!(cols(whole.rows(1..4, 3..20)), cols(split.rows(1..4, 3..20)));
    for m in 0..k {
        assert_eq!(cols(whole.select(m).data()), cols(split.select(m).data()));
    }
    // The same draws give the same minibatch, plain and with D1 rows.
    for demos in [0usize, 5] {
        d.seed(77);
        let (a, _) = whole.sample_with_demos(24, demos);
        d.seed(77);
        let (b, _) = split.sample_with_demos(24, demos);
        assert_eq!(cols(a), cols(b), "demos = {demos}");
    }
    // Host round trip (the checkpoint's path): read back part by part, refilled part by part.
    let host_cols = split.rows_to_host(split.len);
    assert_eq!(host_cols, whole.rows_to_host(whole.len));
    let mut refilled = split.emptied(cap).unwrap();
    let c: [&[f32]; 5] = std::array::from_fn(|i| host_cols[i].as_slice());
    refilled.fill_from_host(c, split.len);
    assert_eq!(
        cols(refilled.rows(0..k, 0..split.len)),
        cols(whole.rows(0..k, 0..whole.len))
    );
    // A grown copy keeps the parts; too big a member is refused.
    assert_eq!(split.emptied(cap).unwrap().parts(), 3);
    assert!(split.emptied(10 * cap).is_err());
}

/// The host draw source: the same seed gives the same draws on any device, with the
/// distributions' moments; the device source is back afterwards.
#[test]
fn host_draws_repeat_for_a_seed_and_have_the_right_moments() {
    use burn::tensor::Distribution;
    use psac::sac::draw;
    let d = Device::flex();
    draw::draw_on_host(5);
    let a = host(draw::random::<3>(
        [10, 100, 10],
        Distribution::Normal(1.0, 2.0),
        &d,
    ));
    draw::reseed(&d, 5);
    let b = host(draw::random::<3>(
        [10, 100, 10],
        Distribution::Normal(1.0, 2.0),
        &d,
    ));
    let u = host(draw::random::<3>(
        [10, 100, 10],
        Distribution::Uniform(-1.0, 3.0),
        &d,
    ));
    draw::draw_on_device();
    assert_eq!(a, b);
    let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    let var = |v: &[f32]| {
        let m = mean(v);
        v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / v.len() as f64
    };
    // 10,000 draws: the mean within ~5 standard errors.
    assert!((mean(&a) - 1.0).abs() < 0.1, "{}", mean(&a));
    assert!((var(&a) - 4.0).abs() < 0.3, "{}", var(&a));
    assert!(u.iter().all(|&x| (-1.0..=3.0).contains(&x)));
    assert!((mean(&u) - 1.0).abs() < 0.06, "{}", mean(&u));
    d.seed(5);
    let c = host(draw::random::<3>(
        [10, 100, 10],
        Distribution::Normal(1.0, 2.0),
        &d,
    ));
    assert_ne!(a, c, "the device's generator is in use again");
}

/// A `[k, r, c]` tensor of standard-normal values (times `scale`, plus `shift`).
fn normal_t3(
    rng: &mut ChaCha8Rng,
    dims: [usize; 3],
    scale: f32,
    shift: f32,
    d: &Device,
) -> Tensor<3> {
    let v = normal(rng, dims.iter().product())
        .into_iter()
        .map(|x| x * scale + shift)
        .collect();
    t3(v, dims, d)
}

fn bits(t: Tensor<3>) -> Vec<u32> {
    host(t).into_iter().map(f32::to_bits).collect()
}

#[test]
fn fused_adam_gives_the_bits_of_the_burn_ops_and_the_float64_formula() {
    use psac::sac::adam::{Adam, BETA1, BETA2, EPS};
    let d = Device::flex();
    let mut rng = common::seeded("fused adam");
    // Odd sizes (not a multiple of any vector width), three members with their own rates.
    let dims = [3, 7, 13];
    let lr = t3(vec![1e-3, 3e-4, 0.0], [3, 1, 1], &d);
    let mut opt = Adam::new(&[normal_t3(&mut rng, dims, 1.0, 0.0, &d)], lr.clone());
    for step in 1..=5 {
        opt.begin_step();
        let p = normal_t3(&mut rng, dims, 1.0, 0.0, &d);
        let m = normal_t3(&mut rng, dims, 0.1, 0.0, &d);
        let v = normal_t3(&mut rng, dims, 0.01, 0.0, &d).abs();
        let g0 = normal_t3(&mut rng, dims, 1.0, 0.0, &d);
        // The second part's gradient a transposed view (not contiguous).
        let g1 = normal_t3(&mut rng, [3, 13, 7], 1.0, 0.0, &d).swap_dims(1, 2);
        // The moments also held elsewhere: the fused step must copy, not write them.
        let (m_kept, v_kept) = (m.clone(), v.clone());
        let (p_host, m_host, v_host) = (host(p.clone()), host(m.clone()), host(v.clone()));
        let g2 = normal_t3(&mut rng, dims, 0.5, 0.1, &d);
        // One, two and three parts (a minibatch's shares of the gradient).
        let grads = match step % 3 {
            0 => vec![g0],
            1 => vec![g0, g1],
            _ => vec![g0, g1, g2],
        };
        let parts: Vec<Vec<f32>> = grads.iter().map(|g| host(g.clone())).collect();
        let fused = psac::sac::fused::adam(
            p.clone(),
            grads.clone(),
            (m.clone(), v.clone()),
            lr.clone(),
            (1.0 - BETA1.powi(step), 1.0 - BETA2.powi(step)),
        );
        let ops = opt.moved_ops(p, grads, m, v);
        assert_eq!(bits(fused.0.clone()), bits(ops.0), "θ at step {step}");
        assert_eq!(bits(fused.1.clone()), bits(ops.1), "m at step {step}");
        assert_eq!(bits(fused.2.clone()), bits(ops.2), "v at step {step}");
        assert_eq!(host(m_kept), m_host, "a shared m is left as it was");
        assert_eq!(host(v_kept), v_host, "a shared v is left as it was");
        // Against Adam in float64 (relative 1e-5 of the step, and 1e-6 absolute).
        let (p1, m1, v1) = (host(fused.0), host(fused.1), host(fused.2));
        let rates = [1e-3f64, 3e-4, 0.0];
        let per = dims[1] * dims[2];
        let (b1, b2) = (BETA1 as f64, BETA2 as f64);
        for i in 0..p1.len() {
            let g: f64 = parts.iter().map(|g| g[i] as f64).sum();
            let m = b1 * m_host[i] as f64 + (1.0 - b1) * g;
            let v = b2 * v_host[i] as f64 + (1.0 - b2) * g * g;
            let mhat = m / (1.0 - b1.powi(step));
            let vhat = v / (1.0 - b2.powi(step));
            let p = p_host[i] as f64 - rates[i / per] * mhat / (vhat.sqrt() + EPS as f64);
            assert!((m1[i] as f64 - m).abs() <= 1e-6 + 1e-5 * m.abs(), "m[{i}]");
            assert!((v1[i] as f64 - v).abs() <= 1e-9 + 1e-5 * v.abs(), "v[{i}]");
            let step_size = (p - p_host[i] as f64).abs();
            assert!(
                (p1[i] as f64 - p).abs() <= 1e-6 + 1e-5 * step_size,
                "θ[{i}] at step {step}: {} vs {p}",
                p1[i]
            );
        }
    }
}

#[test]
fn adam_sets_moments_that_turn_subnormal_to_zero_on_both_paths() {
    // A weight with a zero gradient (a dead ReLU unit) has m shrink by β₁ each step, into
    // the subnormal range, where every operation on it is slow: both paths set it to 0
    // there, and agree bit for bit on the way.
    use psac::sac::adam::{Adam, BETA1, BETA2};
    let d = Device::flex();
    let tiny = f32::MIN_POSITIVE;
    // Per element (m₀, v₀, g): g = 0 except for the last two, which keep moving.
    let cases: [(f32, f32, f32); 8] = [
        (1e-4, 1e-9, 0.0),
        (-3e-6, 2e-12, 0.0),
        (1e-30, 1e-30, 0.0),
        (-1.3 * tiny, 0.0, 0.0),
        // v₀ · β₂ falls below 2⁻¹²⁶ at the first step.
        (0.0, 1.0005 * tiny, 0.0),
        (0.0, 0.0, 0.0),
        (0.2, 0.01, 0.5),
        (-0.1, 0.02, -1e-3),
    ];
    let dims = [2, 1, 4];
    let lr = t3(vec![1e-3, 3e-4], [2, 1, 1], &d);
    let col = |f: fn(&(f32, f32, f32)) -> f32| t3(cases.iter().map(f).collect(), dims, &d);
    let g = col(|c| c.2);
    let (mut fused, mut ops) = (
        (col(|_| 0.5), col(|c| c.0), col(|c| c.1)),
        (col(|_| 0.5), col(|c| c.0), col(|c| c.1)),
    );
    // The same recurrences in float32, element by element: β x + (1 − β) g, then 0 if that
    // is subnormal (recording the first step m was set to 0).
    let mut reference: Vec<(f32, f32)> = cases.iter().map(|c| (c.0, c.1)).collect();
    let mut zeroed_at = [None; 8];
    let mut opt = Adam::new(std::slice::from_ref(&g), lr.clone());
    for step in 1..=1000 {
        opt.begin_step();
        let bc = (1.0 - BETA1.powi(step), 1.0 - BETA2.powi(step));
        fused =
            psac::sac::fused::adam(fused.0, vec![g.clone()], (fused.1, fused.2), lr.clone(), bc);
        ops = opt.moved_ops(ops.0, vec![g.clone()], ops.1, ops.2);
        for (a, b, what) in [
            (&fused.0, &ops.0, "θ"),
            (&fused.1, &ops.1, "m"),
            (&fused.2, &ops.2, "v"),
        ] {
            assert_eq!(bits(a.clone()), bits(b.clone()), "{what} at step {step}");
        }
        let (m, v) = (host(fused.1.clone()), host(fused.2.clone()));
        for (i, (rm, rv)) in reference.iter_mut().enumerate() {
            let gi = cases[i].2;
            let next_m = *rm * BETA1 + gi * (1.0 - BETA1);
            let next_v = *rv * BETA2 + (gi * gi) * (1.0 - BETA2);
            if next_m.is_subnormal() && zeroed_at[i].is_none() {
                zeroed_at[i] = Some(step);
            }
            *rm = if next_m.is_subnormal() { 0.0 } else { next_m };
            *rv = if next_v.is_subnormal() { 0.0 } else { next_v };
            assert!(
                !m[i].is_subnormal() && !v[i].is_subnormal(),
                "element {i}, step {step}: m {} v {}",
                m[i],
                v[i]
            );
            assert_eq!(m[i].to_bits(), rm.to_bits(), "m[{i}] at step {step}");
            assert_eq!(v[i].to_bits(), rv.to_bits(), "v[{i}] at step {step}");
        }
    }
    // m₀ = 1e-4 turns subnormal near step ln(2⁻¹²⁶ / 1e-4) / ln 0.9 ≈ 742, 1e-30 near 173,
    // −1.3 · 2⁻¹²⁶ at step 3; the moving elements never do.
    let near = |i: usize, s: i32| matches!(zeroed_at[i], Some(z) if z.abs_diff(s) <= 3);
    assert!(
        near(0, 742) && near(1, 709) && near(2, 173),
        "{zeroed_at:?}"
    );
    assert_eq!(zeroed_at[3], Some(3), "{zeroed_at:?}");
    assert_eq!(&zeroed_at[6..], &[None, None], "{zeroed_at:?}");
    assert_eq!(host(fused.2)[4], 0.0, "v₀ · β₂ below 2⁻¹²⁶ is 0");
}

#[test]
fn fused_polyak_gives_the_bits_of_the_burn_ops() {
    let d = Device::flex();
    let mut rng = common::seeded("fused polyak");
    let dims = [2, 9, 5];
    let tau = t3(vec![0.005, 0.5], [2, 1, 1], &d);
    for _ in 0..3 {
        let t = normal_t3(&mut rng, dims, 1.0, 0.0, &d);
        let o = normal_t3(&mut rng, dims, 1.0, 0.5, &d);
        let kept = t.clone();
        let before = host(t.clone());
        let fused = psac::sac::fused::polyak(t.clone(), &o, &tau);
        let ops = psac::sac::net::polyak_ops(t, &o, &tau);
        assert_eq!(bits(fused), bits(ops));
        assert_eq!(host(kept), before, "a shared target is left as it was");
    }
}

/// `a [B, m, k] × b [B, k, n]` in float64 (batch dims of size 1 broadcast), with each
/// element's float32 rounding bound γ_{k+2} Σ|a b| (u = 2⁻²⁴).
fn matmul_f64(a: &[f32], ad: [usize; 3], b: &[f32], bd: [usize; 3]) -> (Vec<f64>, Vec<f64>) {
    let (batch, m, k, n) = (ad[0].max(bd[0]), ad[1], ad[2], bd[2]);
    let (mut out, mut bound) = (Vec::new(), Vec::new());
    let gamma = (k as f64 + 2.0) * f64::powi(2.0, -24);
    for bi in 0..batch {
        let (ab, bb) = (
            if ad[0] == 1 { 0 } else { bi },
            if bd[0] == 1 { 0 } else { bi },
        );
        for i in 0..m {
            for j in 0..n {
                let (mut s, mut abs) = (0.0f64, 0.0f64);
                for l in 0..k {
                    let p = a[(ab * m + i) * k + l] as f64 * b[(bb * k + l) * n + j] as f64;
                    s += p;
                    abs += p.abs();
                }
                out.push(s);
                bound.push(gamma * abs);
            }
        }
    }
    (out, bound)
}

/// flex's matmul outputs are not zeroed before gemm writes them (vendor/burn-flex,
/// PATCH.md): every element must still be written, on every path (2-D, batched, broadcast
/// batch, the rayon batch split, transposed and offset views, k = 0, sizes that take the zeroed
/// fallback). Each output's size is first allocated, filled with NaN and freed, so that an
/// element gemm did not write would show the poison the allocator hands back.
#[test]
fn flex_matmul_writes_every_output_element_and_matches_float64() {
    let d = Device::flex();
    let mut rng = common::seeded("flex matmul");
    // (lhs [B, m, k], rhs [B, k, n], rank 2, rhs given transposed, lhs an offset view)
    type Case = ([usize; 3], [usize; 3], bool, bool, bool);
    let cases: &[Case] = &[
        ([1, 3, 5], [1, 5, 7], true, false, false), // 84 bytes: the zeroed fallback
        ([1, 4, 8], [1, 8, 4], true, false, false), // 64 bytes: unzeroed
        ([1, 250, 128], [1, 128, 256], true, true, false),
        ([1, 4, 0], [1, 0, 4], true, false, false), // k = 0: zeros
        ([1, 250, 36], [1, 36, 128], false, false, true),
        ([2, 250, 36], [2, 36, 128], false, false, false), // the rayon batch split
        ([3, 5, 3], [1, 3, 4], false, true, false),        // broadcast batch
        ([8, 64, 128], [8, 128, 64], false, false, true),
        ([1, 1, 128], [1, 128, 1], false, false, false),
        ([3, 0, 4], [3, 4, 5], false, false, false), // an empty output
    ];
    for &(ad, bd, two_d, transposed, offset) in cases {
        let a_host = normal(&mut rng, ad.iter().product());
        let b_host = normal(&mut rng, bd.iter().product());
        let (want, bound) = matmul_f64(&a_host, ad, &b_host, bd);
        let out_dims = [ad[0].max(bd[0]), ad[1], bd[2]];
        // The lhs as a view at an offset into a larger tensor.
        let a = if offset {
            let pad = vec![f32::NAN; 3 * ad[2]];
            let mut v = Vec::new();
            for bi in 0..ad[0] {
                v.extend_from_slice(&pad);
                v.extend_from_slice(&a_host[bi * ad[1] * ad[2]..(bi + 1) * ad[1] * ad[2]]);
            }
            t3(v, [ad[0], ad[1] + 3, ad[2]], &d).narrow(1, 3, ad[1])
        } else {
            t3(a_host.clone(), ad, &d)
        };
        // The rhs built transposed, then swapped back (a non-contiguous view).
        let b = if transposed {
            let mut v = vec![0.0; b_host.len()];
            for bi in 0..bd[0] {
                for l in 0..bd[1] {
                    for j in 0..bd[2] {
                        v[(bi * bd[2] + j) * bd[1] + l] = b_host[(bi * bd[1] + l) * bd[2] + j];
                    }
                }
            }
            t3(v, [bd[0], bd[2], bd[1]], &d).swap_dims(1, 2)
        } else {
            t3(b_host.clone(), bd, &d)
        };
        // Three rounds, each after a poison of the output's size, made two ways: a tensor
        // filled with NaN, and a matmul of a NaN lhs (the outputs' own allocation path). Which
        // freed block the allocator hands back is its choice: the rounds give it three chances
        // to hand back a poisoned one (a probe with mimalloc saw it do so for most shapes).
        let nan_lhs = Tensor::<3>::full(ad, f32::NAN, &d);
        for round in 0..3 {
            if round == 1 {
                drop(nan_lhs.clone().matmul(b.clone()));
            } else {
                drop(Tensor::<3>::full(out_dims, f32::NAN, &d));
            }
            check_matmul(
                &d,
                (&a, &b),
                (ad, bd),
                (two_d, transposed, offset),
                (&want, &bound),
            );
        }
    }
}

/// One matmul of `a × b` (as 2-D tensors when `two_d`, the rhs then transposed back from a
/// transposed copy when `transposed`) against the float64 `want`, each element within its
/// `bound`.
fn check_matmul(
    d: &Device,
    (a, b): (&Tensor<3>, &Tensor<3>),
    (ad, bd): ([usize; 3], [usize; 3]),
    (two_d, transposed, offset): (bool, bool, bool),
    (want, bound): (&[f64], &[f64]),
) {
    let got: Vec<f32> = if two_d {
        // (burn's reshape reads a 0 as "keep this dimension": the 2-D tensors are built from
        // the values instead)
        let a2 = Tensor::<2>::from_data(TensorData::new(host(a.clone()), [ad[1], ad[2]]), d);
        let b2 = if transposed {
            let t = host(b.clone().swap_dims(1, 2));
            Tensor::<2>::from_data(TensorData::new(t, [bd[2], bd[1]]), d).transpose()
        } else {
            Tensor::<2>::from_data(TensorData::new(host(b.clone()), [bd[1], bd[2]]), d)
        };
        drop(Tensor::<2>::full([ad[1], bd[2]], f32::NAN, d));
        a2.matmul(b2).into_data().try_into_vec().unwrap()
    } else {
        host(a.clone().matmul(b.clone()))
    };
    assert_eq!(got.len(), want.len(), "{ad:?} × {bd:?}");
    for (i, ((&g, &w), &e)) in got.iter().zip(want).zip(bound).enumerate() {
        assert!(
            (g as f64 - w).abs() <= e,
            "{ad:?} × {bd:?} (2-D {two_d}, transposed {transposed}, offset {offset}): \
             element {i} is {g}, float64 {w} (bound {e:e})"
        );
    }
}
