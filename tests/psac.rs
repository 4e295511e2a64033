//! P-SAC's dataset D1 and pre-training (SPEC §7).

use burn::tensor::{Device, Distribution, Tensor};
use psac::config::Config;
use psac::gpu::device::Backend;
use psac::model::{step_reward, RewardKind, JOINTS};
use psac::psac::Prefill;
use psac::sac::replay::Replay;
use psac::sac::Sac;
use psac::train::PrefillFn;

/// A small P-SAC config with the paper's Algorithm 2 (one plan, no corrective demonstrations,
/// plain SAC pre-training), as configs/psac-paper.toml.
fn config(extra: &[&str]) -> Config {
    let mut set: Vec<String> = vec![
        "psac.random_transitions=256".into(),
        "psac.pretrain_steps=300".into(),
        "sac.batch_size=128".into(),
        "sac.hidden=[64,64]".into(),
        "psac.plans=1".into(),
        "psac.plan_margin=0".into(),
        "psac.demo_action_max=1".into(),
        "psac.perturb_count=0".into(),
        "psac.demo_ratio=0".into(),
        "psac.bc_weight=0".into(),
        "psac.mc_floor=false".into(),
        "psac.pretrain_bc=false".into(),
        "psac.pretrain_alpha=0".into(),
    ];
    set.extend(extra.iter().map(|s| s.to_string()));
    Config::load(None, &set).unwrap()
}

/// P-SAC's D1 for `c` on the CPU.
fn plan(c: &Config) -> Prefill {
    Prefill::plan(&psac::run::Run::resolve(c.clone()).unwrap(), &Backend::Cpu).unwrap()
}

#[test]
fn d1_reaches_the_goal_collision_free_with_the_envs_own_rewards() {
    let c = config(&[]);
    let p = plan(&c);
    let d1 = p.dataset();
    assert!(d1.len() > 10, "{} transitions", d1.len());
    assert_eq!(p.report().rejected_plans, 0);
    let r = c.reward_params();
    let wires = c.wires();
    let goal = c.goal();
    let alpha = c.env.step_size;
    for i in 0..d1.len() {
        let s = &d1.obs[i];
        let s2 = &d1.next_obs[i];
        let q_l: [f64; JOINTS] = std::array::from_fn(|j| s[j] as f64);
        let q: [f64; JOINTS] = std::array::from_fn(|j| s2[j] as f64);
        // Consecutive transitions chain: s'_k = s_{k+1}; the first starts at q_s.
        if i == 0 {
            for (a, b) in q_l.iter().zip(c.start()) {
                assert!((a - b).abs() < 1e-6);
            }
        } else {
            assert_eq!(
                &d1.next_obs[i - 1],
                s,
                "transition {i} does not continue {}",
                i - 1
            );
        }
        // a = (q_{k+1} − q_k)/α_s within the action space, and q' = q + α_s a.
        for j in 0..JOINTS {
            let a = d1.action[i][j] as f64;
            assert!(
                a.abs() <= 1.0 + 1e-5,
                "transition {i} joint {j}: action {a}"
            );
            assert!((q[j] - (q_l[j] + alpha * a)).abs() < 1e-5);
        }
        // The reward is the environment's (SPEC §5), recomputed here from the float64 model.
        let out = step_reward(&r, &q_l, &q, &goal, &wires);
        assert!(
            (d1.reward[i] as f64 - out.reward).abs() <= 1e-3 * (1.0 + out.reward.abs()),
            "transition {i}: reward {} vs the model's {}",
            d1.reward[i],
            out.reward
        );
        assert_ne!(out.kind, RewardKind::Collision, "transition {i} collides");
        assert_ne!(
            out.kind,
            RewardKind::OutOfRange,
            "transition {i} leaves the range"
        );
        let last = i + 1 == d1.len();
        assert_eq!(
            d1.terminated[i], last,
            "only the last transition is terminal"
        );
        if last {
            assert_eq!(out.kind, RewardKind::Success, "D1 ends at the goal");
            assert_eq!(d1.reward[i] as f64, c.reward.reward_success);
        }
    }
}

#[test]
fn pretraining_lowers_the_critic_loss_on_d1_and_protects_it() {
    let c = config(&[]);
    let mut p = plan(&c);
    let d = Device::flex();
    let mut sac = Sac::new(
        psac::sac::config::sac_shape(&c),
        vec![psac::sac::config::member(&c)],
        &d,
    );
    let rows = p.rows();
    let mut replay = Replay::new(1, rows + 1000, psac::model::OBS, &d);
    let dir = std::env::temp_dir().join(format!("psac-pretrain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    p.fill(&mut sac, &mut replay, &dir).unwrap();
    let report = p.report();
    assert_eq!(replay.len, rows);
    assert_eq!(replay.protected, report.dataset);
    assert_eq!(sac.updates, 300);
    assert!(
        report.d1_q_loss_after < 0.9 * report.d1_q_loss_before,
        "critic loss on D1: {} → {}",
        report.d1_q_loss_before,
        report.d1_q_loss_after
    );
    assert!(dir.join("psac.json").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_critic_loss_on_d1_in_passes_is_the_loss_in_one() {
    // D1 can hold millions of rows: the loss is taken in passes, each weighted by its rows.
    let c = config(&[]);
    let p = plan(&c);
    let d = Device::flex();
    let sac = Sac::new(
        psac::sac::config::sac_shape(&c),
        vec![psac::sac::config::member(&c)],
        &d,
    );
    let data = p.dataset().to_batch(&d);
    let n = data.obs.dims()[1];
    assert!(n > 14 && !n.is_multiple_of(7), "D1 has {n} rows");
    let noise = Tensor::<3>::random([1, n, psac::sac::ACT], Distribution::Normal(0.0, 1.0), &d);
    let whole = psac::psac::critic_loss_chunked(&sac, &data, &noise, n);
    assert!(whole.is_finite() && whole > 0.0, "loss {whole}");
    assert_eq!(psac::psac::critic_loss_on(&sac, &data, &noise), whole);
    // Passes of 7 rows (the last one shorter unless 7 divides n).
    let parts = psac::psac::critic_loss_chunked(&sac, &data, &noise, 7);
    assert!(
        (parts - whole).abs() <= 1e-5 * whole,
        "in passes {parts}, in one {whole}"
    );
}
