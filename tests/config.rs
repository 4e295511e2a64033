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
    assert!(invalid("", &["env.guide_clip_min=2"]).contains("env.guide_clip_min = 2"));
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
