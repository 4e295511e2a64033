//! The paths a large device run takes, reached with small inputs by lowering the limits psac
//! plans with (its own test binary: the limits are process-wide): the 2-D dispatch (more
//! workgroups than one dimension allows), launches chunked to the storage-binding size, and
//! a replay buffer larger than one binding (kept in parts, or refused when one member alone
//! does not fit). Every item must still be computed
//! exactly once, with the same tolerances as the kernels' own tests: outputs are poisoned by
//! the launchers, so an item the indexing skips is a NaN mismatch.

use kernels_tests::{assert_no_mismatch, close, ctx, random_configs, rng};
use psac::gpu::{
    dispatch_size, plan_launches_with_groups_per_dim, plan_with_max_binding, WORKGROUP_SIZE,
};
use psac::kernels::{FkKernel, SegdistKernel};
use psac::model::{segment_distance, Robot, V3};
use rand::Rng;

#[test]
fn kernels_cover_every_item_on_the_2d_path_and_in_chunks_and_big_replays_go_in_parts_or_are_refused(
) {
    plan_launches_with_groups_per_dim(5);
    // 2,000 items: 32 workgroups of 64 as 5 × 7 (three workgroups past the end idle) ...
    let n = 2_000usize;
    assert_eq!(dispatch_size(n as u32), (5, 7));
    // ... and a count that fills the last row exactly, and one a single item past it.
    for m in [
        35 * WORKGROUP_SIZE as usize,
        35 * WORKGROUP_SIZE as usize + 1,
        n,
    ] {
        let (x, y) = dispatch_size(m as u32);
        assert!(y > 1 && x <= 5, "{m}: {x} × {y}");
        let mut r = rng(0x2d + m as u64);
        let robot = Robot::puma560();
        let q = random_configs(&mut r, m);
        let out = FkKernel::new(ctx()).run(ctx(), &robot, &q);
        assert_eq!(out.len(), m);
        let mut bad = Vec::new();
        for (i, (qi, got)) in q.iter().zip(&out).enumerate() {
            let want = robot.joint_points(&qi.map(|x| x as f64));
            for k in 0..7 {
                for c in 0..3 {
                    if !close(got[k][c], want[k][c], 1e-3, 0.0) {
                        bad.push((i, k, c, got[k][c], want[k][c]));
                    }
                }
            }
        }
        assert_no_mismatch(&bad);
        let pairs: Vec<[[f32; 3]; 4]> = (0..m)
            .map(|_| std::array::from_fn(|_| std::array::from_fn(|_| r.random_range(-50.0..50.0))))
            .collect();
        let got = SegdistKernel::new(ctx()).run(ctx(), &pairs);
        let v = |p: [f32; 3]| V3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let bad: Vec<(usize, f32, f64)> = pairs
            .iter()
            .zip(&got)
            .enumerate()
            .filter_map(|(i, (p, &g))| {
                let w = segment_distance(v(p[0]), v(p[1]), v(p[2]), v(p[3]));
                (!close(g, w, 1e-3, 1e-5)).then_some((i, g, w))
            })
            .collect();
        assert_no_mismatch(&bad);
    }
    // Chunked launches: a 16 KiB binding holds ~100 fk items, so 2,000 take many launches.
    plan_with_max_binding(16 << 10);
    let robot = Robot::puma560();
    let q = random_configs(&mut rng(0xc4), 2_000);
    let out = FkKernel::new(ctx()).run(ctx(), &robot, &q);
    let bad: Vec<usize> = (0..q.len())
        .filter(|&i| {
            let want = robot.joint_points(&q[i].map(|x| x as f64));
            (0..7).any(|k| (0..3).any(|c| !close(out[i][k][c], want[k][c], 1e-3, 0.0)))
        })
        .collect();
    assert_no_mismatch(&bad);
    // Replay buffers under a 1 MiB binding: the members are kept in parts that fit one, and
    // a buffer whose single member does not fit is refused before anything is allocated, with
    // what it needs and what the adapter holds.
    plan_with_max_binding(1 << 20);
    let dir = std::env::temp_dir().join(format!("psac-bigreplay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let open = |buffer: usize, members: usize| {
        let set: Vec<String> = [
            // The learner alone (D-SAC): P-SAC's runs start from its pre-fill.
            "train.algo=dsac".to_string(),
            "env.num_envs=16".into(),
            "sac.hidden=[16,16]".into(),
            "sac.batch_size=32".into(),
            format!("sac.buffer_size={buffer}"),
            "run.env_steps=64000".into(),
            "run.epoch_env_steps=160".into(),
            "train.learning_starts=80".into(),
            "train.updates_per_step=1".into(),
            format!(
                "run.out_dir={:?}",
                dir.join(format!("{buffer}-{members}"))
                    .display()
                    .to_string()
            ),
        ]
        .to_vec();
        let config = psac::config::Config::load(None, &set).unwrap();
        open_on_device(config, members, false)
    };
    // 32 members × 2,000 rows × 30 floats × 4 B = 7.7 MB in all, 240 kB a member: parts of
    // 4 members (960 kB), and an epoch trains (after warm-up, one update per vector step).
    let mut t = open(2_000, 32).expect("a buffer in parts");
    assert_eq!(t.replay.parts(), 8);
    let rows = t.epoch().expect("an epoch on the device");
    assert_eq!(rows.len(), 32);
    assert_eq!(t.counters.env_steps, 160);
    assert_eq!(t.counters.updates, 5);
    assert!(
        rows.iter().all(|r| r.q_loss.is_some_and(f64::is_finite)),
        "{rows:?}"
    );
    // Every member's rows were written where its part keeps them.
    let filled = t.replay.rows(0..32, 0..t.replay.len);
    let obs: Vec<f32> = filled.obs.into_data().try_into_vec().unwrap();
    assert_eq!(obs.len(), 32 * 160 * 30);
    assert!(obs.iter().all(|x| x.is_finite()));
    for m in 0..32 {
        let mine = &obs[m * 160 * 30..(m + 1) * 160 * 30];
        assert!(
            mine.iter().any(|&x| x != 0.0),
            "member {m}'s rows are empty"
        );
    }
    // A checkpoint reads the parts back one by one, and a resume refills them the same way.
    t.checkpoint().expect("a checkpoint of the parts");
    let next_obs = |r: &psac::sac::replay::Replay| -> Vec<f32> {
        r.rows(0..32, 0..160)
            .next_obs
            .into_data()
            .try_into_vec()
            .unwrap()
    };
    let before = next_obs(&t.replay);
    let config = t.run.config.clone();
    drop(t);
    let back = open_on_device(config, 32, true).expect("resumed");
    assert_eq!((back.replay.parts(), back.replay.len), (8, 160));
    let after = next_obs(&back.replay);
    assert_eq!(before, after, "the parts come back row for row");
    drop(back);
    // 32 members × 10,000 rows: 1.2 MB a member, more than the binding: refused.
    let e = open(10_000, 32).map(|_| ()).expect_err("refused");
    let m = e.to_string();
    assert!(
        m.contains("10000 rows × 30 floats")
            && m.contains("1.2 MB")
            && m.contains("1.0 MB")
            && m.contains("of memory in all (32 member(s)"),
        "{m}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run of `members` learners (seeds 0, 1, ...) on the adapter, opened fresh or resumed.
fn open_on_device(
    config: psac::config::Config,
    members: usize,
    resume: bool,
) -> Result<psac::train::Trainer<'static>, psac::train::TrainError> {
    let ms = (0..members)
        .map(|i| {
            let mut m = psac::sac::config::member(&config);
            m.seed = i as u64;
            m
        })
        .collect();
    let run = psac::run::Run::resolve(config).unwrap();
    psac::train::Trainer::open_members(run, ms, kernels_tests::backend(), resume, None)
}
