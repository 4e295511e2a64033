use super::*;
use psac::train::metrics::EpochRow;

#[test]
fn the_bar_says_each_thing_once_fits_80_columns_and_waits_for_an_eta() {
    let r = EpochRow {
        epoch: 20,
        env_steps: 3200,
        success_rate: Some(1.0),
        collision_rate: Some(0.0),
        avg_ep_ret: Some(-12345.678),
        ..EpochRow::default()
    };
    let line = bar_line(&r, Some(3723.0));
    assert_eq!(line, "ep 20 ok 100% hit 0% ret -12346 ETA 1h02m03s");
    // The bar's own part (what, a 12-wide bar, 7-digit counts) plus the message.
    assert!(
        6 + 13 + "6400000/6400000 ".len() + line.len() <= 80,
        "{line}"
    );
    assert!(
        !line.contains("3200"),
        "the env steps are the bar's, not the message's"
    );
    let first = bar_line(&r, None);
    assert!(!first.contains("ETA"), "{first}");
    assert!(progress_line(&r, 6400, false, None).ends_with("ETA -"));
    assert!(progress_line(&r, 6400, false, Some(7.0)).ends_with("ETA 7s"));
}
