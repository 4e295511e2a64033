use super::run::recheck_seeds;

#[test]
fn recheck_draws_skip_the_heldout_selection_and_training_seeds() {
    // The default selection draw is the held-out seed + 1.
    assert_eq!(recheck_seeds(1000, Some(1001), 0, 3), [1002, 1003, 1004]);
    // A selection or training seed among them is skipped; none is the held-out seed.
    assert_eq!(recheck_seeds(10, Some(12), 13, 3), [11, 14, 15]);
    assert_eq!(recheck_seeds(u64::MAX - 1, None, 0, 3), [u64::MAX, 1, 2]);
    assert!(recheck_seeds(5, None, 0, 0).is_empty());
}

#[test]
fn a_prefill_report_from_before_the_count_gives_a_lower_bound_and_says_so() {
    let dir = std::env::temp_dir().join(format!("psac-budget-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let old = r#"{"plans": [{"transitions": 40}, {"transitions": 42}],
        "corrective_rows": 1000, "random": 2048, "pretrain_steps": 3000}"#;
    std::fs::write(dir.join("psac.json"), old).unwrap();
    let b = super::Budget::of_run(&dir, None);
    assert_eq!(b.env_transitions_prefill, Some(3130.0));
    assert!(b.prefill_lower_bound);
    assert_eq!(
        (b.updates_pretrain, b.pso_evaluations),
        (Some(3000.0), None)
    );
    let new = r#"{"env_transitions": 5000, "plans": [{"transitions": 40}],
        "corrective_rows": 1000, "random": 2048, "pretrain_steps": 3000, "pso_evaluations": 7}"#;
    std::fs::write(dir.join("psac.json"), new).unwrap();
    let b = super::Budget::of_run(&dir, None);
    assert_eq!(b.env_transitions_prefill, Some(5000.0));
    assert!(!b.prefill_lower_bound);
    // One lower bound among the seeds makes the mean one.
    let m = super::Budget::mean(&[b, super::Budget::of_run(&dir, None)]);
    assert!(!m.prefill_lower_bound);
    std::fs::write(dir.join("psac.json"), old).unwrap();
    let m = super::Budget::mean(&[m, super::Budget::of_run(&dir, None)]);
    assert!(m.prefill_lower_bound);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_verdict_says_higher_only_where_the_intervals_part() {
    let h = super::report::higher;
    assert!(h((288.2, 5.0), (-42.1, 5.0), 3).starts_with("yes: "));
    assert!(h((-42.1, 5.0), (288.2, 5.0), 3).starts_with("no: D-SAC ends higher"));
    assert!(h((10.0, 6.0), (0.0, 6.0), 3).starts_with("not shown: the 95% intervals overlap"));
    // One seed: no interval, so no verdict either way (not "D-SAC ends higher").
    let one = h((288.2, f64::NAN), (-42.1, f64::NAN), 1);
    assert!(
        one.starts_with("not shown: 1 seed gives no 95% interval"),
        "{one}"
    );
}
