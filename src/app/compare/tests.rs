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
