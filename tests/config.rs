//! Config loading, overrides and validation messages.

use psac::config::{Config, ConfigError};
use std::path::Path;

fn root(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn invalid(text: &str, sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let r = Config::from_toml_str(text, "test.toml", &sets).and_then(|c| c.validate().map(|_| c));
    match r {
        Ok(_) => panic!("config was accepted: {text} {sets:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn paper_toml_spells_out_the_defaults() {
    let file = Config::load(Some(&root("configs/paper.toml")), &[]).unwrap();
    assert_eq!(file, Config::default());
}

#[test]
fn printed_radii_are_rejected_naming_link_4() {
    let e = Config::load(Some(&root("configs/paper-printed-radii.toml")), &[]).unwrap_err();
    let m = e.to_string();
    assert!(matches!(e, ConfigError::Invalid(_)));
    assert!(m.contains("scenario.goal: link 4 is too close"), "{m}");
    assert!(m.contains("distance 12.36 < threshold 18.00 cm"), "{m}");
    // The start is fine with these radii: only the goal is named.
    assert!(!m.contains("scenario.start"), "{m}");
}

#[test]
fn resolved_config_round_trips() {
    let c = Config::load(
        None,
        &["scenario.safety_margin=1.5".into(), "run.seed=7".into()],
    )
    .unwrap();
    assert_eq!(c.scenario.safety_margin, 1.5);
    assert_eq!(c.run.seed, 7);
    let again = Config::from_toml_str(&c.to_toml(), "resolved", &[]).unwrap();
    assert_eq!(again, c);
}

#[test]
fn overrides_reach_array_elements_and_whole_arrays() {
    let c = Config::load(
        None,
        &[
            "robot.dh.2.a=2.5".into(),
            "scenario.wires.0.radius=1".into(),
            "sac.hidden=[64, 64]".into(),
        ],
    )
    .unwrap();
    assert_eq!(c.robot.dh[2].a, 2.5);
    assert_eq!(c.wires()[0].radius, 1.0);
    assert_eq!(c.sac.hidden, vec![64, 64]);
}

#[test]
fn partial_file_takes_defaults() {
    let c = Config::from_toml_str("[pso]\npopulation = 50\n", "t", &[]).unwrap();
    c.validate().unwrap();
    assert_eq!(c.pso.population, 50);
    assert_eq!(c.scenario, Config::default().scenario);
}

#[test]
fn unknown_keys_are_named() {
    let m = invalid("[scenario]\nsafety_margn = 1.0\n", &[]);
    assert!(
        m.contains("scenario.safety_margn") && m.contains("unknown field"),
        "{m}"
    );
    let m = invalid("[scenarios]\n", &[]);
    assert!(m.contains("scenarios"), "{m}");
    let m = invalid("", &["pso.populaton=3"]);
    assert!(m.contains("pso.populaton"), "{m}");
}

#[test]
fn wrong_types_are_named() {
    let m = invalid("[pso]\npopulation = 2.5\n", &[]);
    assert!(m.contains("pso.population"), "{m}");
    let m = invalid(
        "[[scenario.wires]]\nfrom = [1.0, 2.0]\nto = [0.0, 0.0, 0.0]\n",
        &[],
    );
    assert!(m.contains("scenario.wires[0].from"), "{m}");
    // An observation psac does not have: the key, the value and the two it has.
    let m = invalid("[env]\nobservation = \"full\"\n", &[]);
    assert!(
        m.contains("env.observation") && m.contains("full") && m.contains("extended"),
        "{m}"
    );
}

#[test]
fn dh_row_count() {
    let m = invalid("", &["robot.dh=[{alpha=0.0, d=0.0, a=1.0}]"]);
    assert!(
        m.contains("robot.dh = 1 rows: must be exactly 6 rows"),
        "{m}"
    );
}

#[test]
fn negative_radius_and_nan() {
    let m = invalid("", &["robot.link_radius=-1"]);
    assert!(
        m.contains("robot.link_radius = -1: must be a finite number >= 0"),
        "{m}"
    );
    let m = invalid("", &["scenario.wire_radius=nan"]);
    assert!(m.contains("scenario.wire_radius = NaN"), "{m}");
    let m = invalid("", &["scenario.wires.0.radius=-3"]);
    assert!(m.contains("scenario.wires[0].radius = -3"), "{m}");
    let m = invalid("", &["robot.dh.1.a=inf"]);
    assert!(
        m.contains("robot.dh[1].a = inf: must be a finite number"),
        "{m}"
    );
}

#[test]
fn start_and_goal_inside_limits() {
    let m = invalid("", &["scenario.start.2=7.0"]);
    assert!(
        m.contains("scenario.start[2] = 7: must be inside the joint limits"),
        "{m}"
    );
    let m = invalid("", &["scenario.goal=[1.0, 2.0]"]);
    assert!(m.contains("scenario.goal") && m.contains("6 values"), "{m}");
    let m = invalid("", &["robot.q_min.0=7.0"]);
    assert!(
        m.contains("robot.q_min[0] = 7: must be less than robot.q_max[0]"),
        "{m}"
    );
}

#[test]
fn every_problem_is_reported_at_once() {
    let m = invalid(
        "",
        &["pso.population=0", "env.step_size=0", "sac.gamma=1.0"],
    );
    assert!(m.contains("pso.population = 0: must be at least 1"), "{m}");
    assert!(
        m.contains("env.step_size = 0: must be a finite number > 0"),
        "{m}"
    );
    assert!(
        m.contains("sac.gamma = 1: must be a discount in [0, 1)"),
        "{m}"
    );
}

#[test]
fn bounds_and_ranges() {
    assert!(invalid("", &["trajectory.duration_min=6"])
        .contains("trajectory.duration_min = 6: must be less than"));
    assert!(invalid("", &["trajectory.a6_max=-1"]).contains("trajectory.a6_min = -0.0128"));
    assert!(invalid("", &["pso.velocity_clamp=0"]).contains("pso.velocity_clamp = 0"));
    assert!(invalid("", &["pso.samples=1"]).contains("pso.samples = 1: must be at least 2"));
    assert!(invalid("", &["sac.buffer_size=10"]).contains("sac.buffer_size = 10"));
    assert!(invalid("", &["reward.guide_clip_min=2"]).contains("reward.guide_clip_min = 2"));
    assert!(invalid(
        "",
        &["scenario.goal=[2.8369, 2.1575, 0.4422, 0.0, 0.5419, -0.3047]"]
    )
    .contains("different from scenario.start"));
}

#[test]
fn malformed_overrides() {
    for (arg, want) in [
        ("scenario", "expected section.key=value"),
        ("safety_margin=1", "must be section.key"),
        ("robot.dh.9.a=1", "index 9 is past"),
        ("robot.dh.x.a=1", "not an index"),
    ] {
        let m = invalid("", &[arg]);
        assert!(m.contains(want) && m.contains(arg), "{arg}: {m}");
    }
}

#[test]
fn syntax_errors_name_the_file() {
    let m = invalid("[scenario\n", &[]);
    assert!(m.starts_with("test.toml:"), "{m}");
}

#[test]
fn open_scenario_is_valid() {
    let c = Config::load(None, &["scenario.wires=[]".into()]).unwrap();
    assert!(c.wires().is_empty());
}

#[test]
fn p_sac_demonstration_settings_are_checked() {
    let has = |set: &[&str], want: &str| {
        let m = invalid("", set);
        assert!(m.contains(want), "{set:?}: {m}");
    };
    has(
        &["psac.demo_ratio=1.5"],
        "psac.demo_ratio = 1.5: must be a share in [0, 1)",
    );
    has(
        &["psac.demo_ratio=0.5", "psac.keep_dataset=false"],
        "psac.demo_ratio = 0.5: must be 0 unless psac.keep_dataset = true",
    );
    has(
        &["psac.demo_ratio=0.001"],
        "psac.demo_ratio = 0.001: must be 0, or large enough that demo_ratio · sac.batch_size = 0.256",
    );
    has(
        &["psac.demo_ratio=0"],
        "psac.demo_ratio = 0: must be > 0 when psac.bc_weight > 0, psac.pretrain_bc or psac.mc_floor",
    );
    has(
        &["psac.demo_action_max=0"],
        "psac.demo_action_max = 0: must be in (0, 1]",
    );
    has(&["psac.plans=0"], "psac.plans = 0: must be at least 1");
    has(
        &["psac.perturb_scale=-1"],
        "psac.perturb_scale = -1: must be a finite number >= 0",
    );
    has(
        &["psac.demo_reset=1"],
        "psac.demo_reset = 1: must be a share in [0, 1)",
    );
    has(
        &["psac.demo_reset=0.2", "psac.demo_reset_steps=0"],
        "psac.demo_reset_steps = 0: must be at least 1",
    );
    has(
        &["env.start_noise=-0.1"],
        "env.start_noise = -0.1: must be a finite number >= 0",
    );
    has(
        &["env.shield_margin=-1"],
        "env.shield_margin = -1: must be a finite number >= 0",
    );
    // The wire feature transforms the gradient observation's wire vectors too.
    let ok = Config::load(
        None,
        &[
            "env.observation=gradient".into(),
            "sac.wire_feature_range=10".into(),
        ],
    )
    .unwrap();
    ok.validate().unwrap();
    // The paper preset is valid on its own.
    let paper = Config::load(Some(&root("configs/psac-paper.toml")), &[]).unwrap();
    assert_eq!(paper.train.algo, psac::config::Algo::Psac);
    assert_eq!(
        (
            paper.psac.demo_ratio,
            paper.psac.perturb_count,
            paper.psac.plans
        ),
        (0.0, 0, 1)
    );
}

#[test]
fn narrowed_integers_are_range_checked() {
    // Each of these was cast `as u32` (or `as i32`) later and wrapped around silently.
    let m = invalid("", &["env.num_envs=4294967297"]);
    assert!(
        m.contains("env.num_envs = 4294967297: must be at most 4294967295 ("),
        "{m}"
    );
    let m = invalid("", &["env.max_episode_steps=4294967296"]);
    assert!(
        m.contains("env.max_episode_steps = 4294967296: must be at most 4294967295 ("),
        "{m}"
    );
    for key in [
        "pso.population",
        "pso.iterations",
        "pso.samples",
        "scenario.count",
    ] {
        let m = invalid("", &[&format!("{key}=4294967296")]);
        assert!(
            m.contains(&format!("{key} = 4294967296: must be at most 4294967295 (")),
            "{key}: {m}"
        );
    }
    // The product that indexes particles: population · count.
    let m = invalid("", &["pso.population=70000", "scenario.count=70000"]);
    assert!(
        m.contains("pso.population = 70000: must be at most 61356 with scenario.count = 70000")
            && m.contains("4900000000 particles"),
        "{m}"
    );
    // Every scenario's wires laid end to end with u32 offsets.
    let m = invalid(
        "",
        &[
            "scenario.distribution=\"random\"",
            "scenario.random.wires_max=2000000000",
            "scenario.count=3",
        ],
    );
    assert!(
        m.contains(
            "scenario.random.wires_max = 2000000000: must be at most 1431655765 wires per scenario"
        ),
        "{m}"
    );
    // Adam's step count is an i32 exponent.
    let m = invalid(
        "",
        &[
            "train.algo=dsac",
            "run.env_steps=4294967296",
            "env.num_envs=1",
            "train.updates_per_step=1",
        ],
    );
    assert!(
        m.contains(
            "train.updates_per_step = 1: must be small enough that the run's gradient steps"
        ) && m.contains("= 4294967296) stay at most 2147483647"),
        "{m}"
    );
    // At the bound itself nothing is said about the range.
    let m = invalid("", &["env.max_episode_steps=4294967295", "pso.samples=1"]);
    assert!(!m.contains("env.max_episode_steps"), "{m}");
}

/// The `--set` refusals from the memory estimate: each names the estimate and the key driving it.
#[test]
fn huge_sizes_are_refused_with_the_estimate() {
    let Some(avail) = psac::config::available_memory() else {
        eprintln!("no /proc/meminfo: the machine's memory is unknown, nothing to refuse");
        return;
    };
    for (sets, key) in [
        (&["env.num_envs=100000000"][..], "env.num_envs = 100000000"),
        (
            &["sac.hidden=[100000,100000]"][..],
            "sac.hidden = [100000, 100000]",
        ),
        (
            &["sac.batch_size=50000000", "sac.buffer_size=50000000"][..],
            "sac.batch_size = 50000000",
        ),
        (
            &["pso.population=1000000000"][..],
            "pso.population = 1000000000, scenario.count = 1",
        ),
        (
            &["scenario.count=100000000", "pso.population=40"][..],
            "pso.population = 40, scenario.count = 100000000",
        ),
        (
            &["scenario.count=1000000000", "pso.population=1"][..],
            "scenario.count = 1000000000",
        ),
    ] {
        let c = Config::from_toml_str(
            "",
            "test",
            &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        )
        .unwrap();
        let est = c.memory_estimate();
        assert!(est > 100_000_000_000, "{sets:?}: estimate {est} bytes");
        if est <= avail.bytes {
            eprintln!(
                "{sets:?}: this machine offers {} bytes, more than {est}",
                avail.bytes
            );
            continue;
        }
        let e = Config::load(
            None,
            &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        )
        .unwrap_err();
        assert!(matches!(e, ConfigError::Invalid(_)), "{e}");
        let m = e.to_string();
        assert!(
            m.contains(&format!(
                "{key}: must be small enough for this machine's memory"
            )),
            "{sets:?}: {m}"
        );
        let want = psac::config::format_bytes(est);
        assert!(
            m.contains(&format!("needs an estimated {want} (")),
            "{sets:?}: {m}"
        );
        assert!(
            m.contains("this machine offers") && m.contains("/proc/meminfo"),
            "{m}"
        );
    }
}

#[test]
fn memory_check_is_a_pure_function_of_the_config() {
    use psac::config::{memory_problem, Available};
    let eight_gb = Available {
        bytes: 8_000_000_000,
        source: "a test".into(),
    };
    // Every shipped config fits a 2-core 8 GB CI machine with room to spare.
    let mut configs = vec![Config::default()];
    for f in shipped_configs() {
        configs.push(Config::load(Some(&f), &[]).unwrap());
    }
    assert!(configs.len() > 30, "{} configs", configs.len());
    for c in &configs {
        let est = c.memory_estimate();
        assert!(est < 500_000_000, "{est} bytes");
        assert_eq!(c.memory_problem(1, &eight_gb), None);
        assert_eq!(c.memory_estimate_for(1).total(), est);
    }
    // The parts, by the documented formula, for D-SAC (no pre-fill in the buffer).
    let paper = Config::load(None, &["train.algo=dsac".into()]).unwrap();
    let e = paper.memory_estimate_for(1);
    let h = 128 + 256 + 128;
    assert_eq!(
        e.env,
        16 * (psac::config::env_instance_bytes(30) + 4 * (60 + h + 12))
    );
    assert_eq!(psac::config::env_instance_bytes(30), 1304);
    assert_eq!(psac::config::replay_row_floats(30), 68);
    // 64000 env steps + 16 + 0: the budget caps the 1e6-row buffer.
    assert_eq!(e.replay, 64016 * 4 * 68);
    // A checkpoint holds a host copy of the ring's rows while it writes them.
    assert_eq!(e.checkpoint, 64016 * 4 * 68);
    let mlp = |sizes: &[u64]| -> u64 { sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum() };
    let params = mlp(&[30, 128, 256, 128, 12]) + 2 * mlp(&[36, 128, 256, 128, 1]);
    assert_eq!(e.networks, 4 * 5 * params);
    assert_eq!(e.minibatch, 256 * 4 * (2 * 68 + 24 * (36 + h + 12)));
    assert_eq!(e.swarms, 200 * psac::config::PARTICLE_BYTES);
    // K learners: everything but the swarms and scenarios scales with K.
    let e8 = paper.memory_estimate_for(8);
    assert_eq!(e8.env, 8 * e.env);
    assert_eq!(e8.networks, 8 * e.networks);
    assert_eq!((e8.swarms, e8.scenarios), (e.swarms, e.scenarios));
    // The replay rows are those training allocates.
    for sets in [
        &[][..],
        &["sac.buffer_size=1000", "sac.batch_size=512"][..],
        &[
            "run.env_steps=100",
            "sac.batch_size=300",
            "sac.buffer_size=300",
        ][..],
    ] {
        let c = Config::load(
            None,
            &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        )
        .unwrap();
        for prefill in [0, 5000] {
            assert_eq!(
                c.replay_rows(prefill),
                psac::sac::config::replay_capacity(&c, prefill) as u128,
                "{sets:?}"
            );
        }
    }
    // A 64 MB machine refuses the paper config, naming the largest part.
    let tiny = Available {
        bytes: 64_000_000,
        source: "a test".into(),
    };
    let c = Config::from_toml_str("", "t", &["env.num_envs=100000".into()]).unwrap();
    let m = c.memory_problem(1, &tiny).expect("refused").to_string();
    assert!(
        m.starts_with("env.num_envs = 100000: must be small enough for this machine's memory: the run needs an estimated"),
        "{m}"
    );
    assert!(m.contains("env (env.num_envs × sac.hidden) "), "{m}");
    assert!(
        m.contains("replay (sac.buffer_size, run.env_steps) "),
        "{m}"
    );
    assert!(
        m.contains("more than the 64.0 MB this machine offers (a test)"),
        "{m}"
    );
    assert!(c
        .memory_problem(4, &tiny)
        .unwrap()
        .to_string()
        .contains("the run with 4 learners"));
    // A batched sweep's K learners: K · env.num_envs instances are indexed in u32.
    let c = Config::from_toml_str("", "t", &["env.num_envs=1000000".into()]).unwrap();
    let m = c.check_members(5000).unwrap_err().to_string();
    assert!(
        m.contains("env.num_envs = 1000000: must be at most 858993 with 5000 learners trained together: 5000 · env.num_envs = 5000000000 instances"),
        "{m}"
    );
    assert!(Config::default().check_members(4).is_ok());
    // Saturating arithmetic: absurd sizes give u64::MAX, not a panic.
    let c = Config::from_toml_str(
        "",
        "t",
        &[
            "sac.hidden=[9223372036854775807, 9223372036854775807]".into(),
            "env.num_envs=9223372036854775807".into(),
        ],
    )
    .unwrap();
    assert_eq!(c.memory_estimate(), u64::MAX);
    // The free helper for sizes that are not config keys (`psac pso --scenarios N` on the CLI).
    let m = memory_problem("--scenarios 1000000000", 140_000_000_000, &eight_gb)
        .unwrap()
        .to_string();
    assert_eq!(
        m,
        "--scenarios 1000000000: needs an estimated 140.0 GB of memory, more than the 8.0 GB this machine offers (a test)"
    );
    assert_eq!(memory_problem("x", 1000, &eight_gb), None);
    assert!(psac::config::check_memory("x", 1000).is_ok());
    assert!(
        psac::config::check_memory("x", u64::MAX).is_err()
            || psac::config::available_memory().is_none()
    );
}

/// Through the binary: exit 2 with the message, nothing on stdout.
#[test]
fn psac_check_refuses_wrapping_and_huge_sizes_with_exit_2() {
    let check = |set: &str| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_psac"))
            .args(["check", "--set", set])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(out.stdout.is_empty(), "{set}");
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, e) = check("env.num_envs=4294967297");
    assert_eq!(code, Some(2), "{e}");
    assert!(
        e.contains("env.num_envs = 4294967297: must be at most 4294967295 ("),
        "{e}"
    );
    let (code, e) = check("env.max_episode_steps=4294967296");
    assert_eq!(code, Some(2), "{e}");
    assert!(
        e.contains("env.max_episode_steps = 4294967296: must be at most 4294967295 ("),
        "{e}"
    );
    let big = Config::from_toml_str("", "t", &["env.num_envs=100000000".into()]).unwrap();
    if psac::config::available_memory().is_some_and(|a| a.bytes < big.memory_estimate()) {
        let (code, e) = check("env.num_envs=100000000");
        assert_eq!(code, Some(2), "{e}");
        assert!(
            e.contains("env.num_envs = 100000000: must be small enough for this machine's memory")
                && e.contains("needs an estimated 364.6 GB"),
            "{e}"
        );
    }
}

#[test]
fn reward_terms_are_their_own_section_and_the_old_place_says_where_they_went() {
    // The section deserialises into the model's type: every term, by its key.
    let c = Config::from_toml_str(
        "[reward]\nreward_collision = -7.5\nproximity_penalty = 0.25\n",
        "test.toml",
        &["reward.guide_gain=3".into()],
    )
    .unwrap();
    let p = c.reward_params();
    assert_eq!(p.terms.reward_collision, -7.5);
    assert_eq!(p.terms.proximity_penalty, 0.25);
    assert_eq!(p.terms.guide_gain, 3.0);
    assert_eq!(p.terms.reward_success, 200.0, "the rest are the defaults");
    // A term under [env], from a file or from --set, is refused naming its new key.
    let m = invalid("[env]\nreward_collision = -5.0\n", &[]);
    assert!(
        m.contains("env.reward_collision") && m.contains("reward.reward_collision"),
        "{m}"
    );
    let m = invalid("", &["env.proximity_range=2"]);
    assert!(m.contains("reward.proximity_range"), "{m}");
    // Unknown keys in [reward] are named; each term's rule names its key and value.
    let m = invalid("[reward]\nreward_sucess = 1.0\n", &[]);
    assert!(m.contains("reward_sucess"), "{m}");
    let m = invalid(
        "",
        &["reward.proximity_range=0", "reward.reward_success=nan"],
    );
    assert!(
        m.contains("reward.proximity_range = 0: must be a finite number > 0"),
        "{m}"
    );
    assert!(m.contains("reward.reward_success = NaN"), "{m}");
}

#[test]
fn every_reward_term_has_a_rule() {
    // The validation walks `rules()`: a term added to the section without a rule entry would
    // go unchecked, and the check for terms left under [env] would not know it.
    let terms = psac::model::RewardTerms::default();
    let section = toml::Table::try_from(&terms).unwrap();
    let mut keys: Vec<&str> = section.keys().map(String::as_str).collect();
    let mut ruled: Vec<&str> = terms.rules().iter().map(|r| r.0).collect();
    keys.sort_unstable();
    ruled.sort_unstable();
    assert_eq!(keys, ruled);
}

#[test]
fn the_shield_choice_is_named_and_needs_the_shield_on() {
    let c = Config::load(
        None,
        &["env.shield=all".into(), "env.shield_margin=1".into()],
    )
    .unwrap();
    assert_eq!(c.env.shield, psac::config::Shield::All);
    assert_eq!(
        Config::default().env.shield,
        psac::config::Shield::Tightest,
        "the committed studies' shield"
    );
    let m = invalid("", &["env.shield=every"]);
    assert!(
        m.contains("env.shield") && m.contains("`every`") && m.contains("`tightest` or `all`"),
        "{m}"
    );
    // Like the other shield settings, it waits for the shield: turning the shield off
    // (env.shield_margin = 0, to judge a policy alone) needs no other override.
    let off = [
        "env.shield=all",
        "reward.shield_penalty=4",
        "env.shield_margin=0",
    ];
    Config::load(None, &off.map(String::from)).unwrap();
    let m = invalid(
        "",
        &[
            "env.shield=all",
            "env.shield_margin=1",
            "env.cpu_engine=simd",
        ],
    );
    assert!(m.contains("env.shield_margin"), "{m}");
}

/// Every config file under `configs/` and `configs/ablation/` (read from the directories, so a
/// new one is checked without being listed here), less the one that is infeasible on purpose.
fn shipped_configs() -> Vec<std::path::PathBuf> {
    let mut files = Vec::new();
    for dir in ["configs", "configs/ablation"] {
        for entry in std::fs::read_dir(root(dir)).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if name.ends_with(".toml") && name != "paper-printed-radii.toml" {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn every_method_overlay_takes_effect_over_every_base_it_is_laid_on() {
    // The bases `psac compare --config` is given in docs/results/ (none: the defaults), and the
    // overlays: the files a `--method` names (they say so in their header) and the ablation's.
    let bases = [
        "",
        "configs/psac-paper.toml",
        "configs/generalise.toml",
        "configs/generalise-1024.toml",
        "configs/generalise-5wire.toml",
        "configs/ur5e-generalise.toml",
    ];
    let overlays: Vec<_> = shipped_configs()
        .into_iter()
        .map(|f| {
            let text = std::fs::read_to_string(&f).unwrap();
            (f, text)
        })
        .filter(|(f, text)| f.parent().unwrap().ends_with("ablation") || text.contains("--method"))
        .collect();
    assert!(overlays.len() >= 25, "{} overlays", overlays.len());
    for base in bases {
        let text = if base.is_empty() {
            String::new()
        } else {
            std::fs::read_to_string(root(base)).unwrap()
        };
        for (f, overlay) in &overlays {
            let origin = f.display().to_string();
            let laid = Config::from_toml_layers(&text, overlay, &origin, &[])
                .unwrap_or_else(|e| panic!("{origin} over {base:?}: {e}"));
            // Every key the overlay sets has the overlay's value in the result: the value the
            // overlay alone gives it (typed the same way, so `1` and `1.0` compare equal).
            let laid_t = toml::Table::try_from(&laid).unwrap();
            let alone_t =
                toml::Table::try_from(Config::from_toml_str(overlay, &origin, &[]).unwrap())
                    .unwrap();
            let overlay_t: toml::Table = overlay.parse().unwrap();
            for (section, keys) in &overlay_t {
                for key in keys.as_table().unwrap().keys() {
                    let (got, want) = (&laid_t[section][key], &alone_t[section][key]);
                    assert_eq!(got, want, "{origin} over {base:?}: {section}.{key}");
                }
            }
        }
    }
}
