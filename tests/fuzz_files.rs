//! Fuzzing (proptest, a bounded number of cases each) of the untrusted files a run reads
//! besides configs and `psac model`'s lines (those are in tests/fuzz.rs): policy files
//! (safetensors and their metadata), sweep files, checkpoint headers forged with a valid
//! checksum, and metrics rows. None may panic or hang: each is loaded, or refused with an
//! error (exit 2 from the command line), within a bounded time.

mod common;

use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, TestRunner};
use psac::config::Config;
use psac::sac::Sac;
use std::process::Output;

/// A runner of `cases` cases from this run's seed (printed; `PSAC_TEST_SEED` replays it).
fn runner(cases: u32) -> TestRunner {
    use proptest::test_runner::{RngAlgorithm, TestRng};
    let seed = common::seed().to_le_bytes();
    let bytes: Vec<u8> = (0..32).map(|i| seed[i % 8] ^ i as u8).collect();
    TestRunner::new_with_rng(
        ProptestConfig {
            cases,
            failure_persistence: None,
            ..ProptestConfig::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &bytes),
    )
}

/// Numbers and strings that break parsers and arithmetic.
fn hostile_text() -> BoxedStrategy<String> {
    prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e400".to_string()),
        Just("1.7e308".to_string()),
        Just("18446744073709551615".to_string()),
        Just("4294967296".to_string()),
        Just("1000000,1000000".to_string()),
        Just("0,0".to_string()),
        Just("".to_string()),
        Just(",".to_string()),
        Just("1\n2".to_string()),
        (1u64..100_000).prop_map(|n| n.to_string()),
        any::<f64>().prop_map(|x| x.to_string()),
        "[ -~]{0,12}",
    ]
    .boxed()
}

/// A command's end: success or a named refusal, never a panic; counted in `seen`, so that a
/// test can check that both verdicts occur.
fn no_panic(o: &Output, what: &str, seen: &Seen) -> Result<(), TestCaseError> {
    let err = String::from_utf8_lossy(&o.stderr);
    prop_assert!(!err.contains("panicked"), "{what}: {err}");
    let code = o.status.code();
    prop_assert!(matches!(code, Some(0..=2)), "{what}: {:?} {err}", o.status);
    seen.add(code == Some(0));
    Ok(())
}

/// How many cases were accepted and refused.
#[derive(Default)]
struct Seen(std::cell::Cell<(u32, u32)>);

impl Seen {
    fn add(&self, ok: bool) {
        let (a, r) = self.0.get();
        self.0.set(if ok { (a + 1, r) } else { (a, r + 1) });
    }

    /// Both verdicts occurred: the fuzz reached past the first check.
    fn both(&self, what: &str) {
        let (a, r) = self.0.get();
        assert!(a > 0 && r > 0, "{what}: {a} accepted, {r} refused");
    }
}

#[test]
fn policy_files_never_panic_the_loader() {
    let dir = common::fresh_dir("fuzz-policy");
    let config = Config::default();
    let device = burn::tensor::Device::flex();
    let sac = Sac::new(
        psac::sac::config::sac_shape(&config),
        vec![psac::sac::config::member(&config)],
        &device,
    );
    let good = dir.join("good.safetensors");
    psac::train::policy::export(&sac, &good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let keys = [
        "format",
        "hidden",
        "log_std_min",
        "log_std_max",
        "clearance_threshold",
        "clearance_cap",
        "wire_feature_range",
    ];
    let file = dir.join("p.safetensors");
    let seen = Seen::default();
    let edit = (
        proptest::collection::vec((0..keys.len(), hostile_text()), 0..4),
        proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4),
        any::<bool>(),
    );
    runner(300)
        .run(&edit, |(meta_edits, byte_edits, truncate)| {
            let mut b = bytes.clone();
            if !meta_edits.is_empty() {
                let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
                let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
                let mut meta = header.metadata().clone().unwrap_or_default();
                for (k, v) in &meta_edits {
                    meta.insert(keys[*k].to_string(), v.clone());
                }
                let views: Vec<(String, safetensors::tensor::TensorView)> = st
                    .names()
                    .into_iter()
                    .map(|n| (n.to_string(), st.tensor(n).unwrap()))
                    .collect();
                b = safetensors::serialize(views, Some(meta)).unwrap();
            }
            for (at, byte) in &byte_edits {
                let i = at.index(b.len());
                b[i] = *byte;
            }
            if truncate {
                b.truncate(b.len() / 2);
            }
            std::fs::write(&file, &b).unwrap();
            // Loaded or refused; a loaded one acts.
            let loaded = psac::train::policy::load(&file, &config);
            seen.add(loaded.is_ok());
            if let Ok(p) = loaded {
                let o = burn::tensor::Tensor::<3>::zeros([1, 1, p.shape.obs_width], &device);
                let _ = p.act(o, None);
            }
            Ok(())
        })
        .unwrap();
    seen.both("policies");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A sweep file: the tiny base, seeds, and a [grid], [random] or [[list]] of fuzzed keys and
/// values.
fn sweep_text() -> BoxedStrategy<String> {
    let key = prop_oneof![
        Just("sac.actor_lr".to_string()),
        Just("sac.tau".to_string()),
        Just("sac.hidden".to_string()),
        Just("env.num_envs".to_string()),
        Just("run.seed".to_string()),
        Just("run.out_dir".to_string()),
        Just("nosuch.key".to_string()),
        Just("sac".to_string()),
        Just("sac.actor_lr\\nsac.tau".to_string()),
    ];
    let value = prop_oneof![
        hostile_text().prop_map(|t| format!("{t:?}")),
        any::<f64>()
            .prop_filter("finite", |x| x.is_finite())
            .prop_map(|x| format!("{x:e}")),
        any::<i64>().prop_map(|x| x.to_string()),
        Just("[16, 16]".to_string()),
        Just("true".to_string()),
    ];
    let draw = prop_oneof![
        (any::<f64>(), any::<f64>())
            .prop_filter("finite", |(a, b)| a.is_finite() && b.is_finite())
            .prop_map(|(a, b)| format!("{{ uniform = [{a:e}, {b:e}] }}")),
        (any::<f64>(), any::<f64>())
            .prop_filter("finite", |(a, b)| a.is_finite() && b.is_finite())
            .prop_map(|(a, b)| format!("{{ log_uniform = [{a:e}, {b:e}] }}")),
        (any::<i64>(), any::<i64>()).prop_map(|(a, b)| format!("{{ int = [{a}, {b}] }}")),
        Just("{ choice = [] }".to_string()),
        Just("{ choice = [1, 2] }".to_string()),
    ];
    let samples = prop_oneof![
        Just(0u64),
        1u64..4,
        Just(u64::MAX / 2),
        Just(1_000_000_000_000)
    ];
    let section = prop_oneof![
        proptest::collection::vec(
            (key.clone(), proptest::collection::vec(value.clone(), 0..3)),
            1..3
        )
        .prop_map(|kv| {
            let body: String = kv
                .iter()
                .map(|(k, vs)| format!("\"{k}\" = [{}]\n", vs.join(", ")))
                .collect();
            format!("[grid]\n{body}")
        }),
        (
            samples,
            proptest::collection::vec((key.clone(), draw), 1..3)
        )
            .prop_map(|(n, kv)| {
                let body: String = kv.iter().map(|(k, d)| format!("\"{k}\" = {d}\n")).collect();
                format!("samples = {n}\n[random]\n{body}")
            }),
        proptest::collection::vec((key, value), 0..3).prop_map(|kv| {
            let body: String = kv.iter().map(|(k, v)| format!("\"{k}\" = {v}\n")).collect();
            format!("[[list]]\n{body}")
        }),
    ];
    // Sane sections too, so that some files pass every check and reach the trials' configs.
    let sane = (0.0001f64..0.01, 1usize..4).prop_map(|(lr, n)| {
        let values: Vec<String> = (0..n)
            .map(|k| format!("{:e}", lr * (k + 1) as f64))
            .collect();
        format!("[grid]\n\"sac.actor_lr\" = [{}]\n", values.join(", "))
    });
    let section = prop_oneof![2 => sane, 3 => section];
    let seeds = prop_oneof![
        3 => Just("seeds = [0]".to_string()),
        1 => Just("seeds = []".to_string()),
        1 => Just("seeds = [0, 1]".to_string()),
    ];
    (seeds, section)
        .prop_map(|(seeds, section)| format!("{}\n{seeds}\n{section}", common::TINY_SWEEP_SET))
        .boxed()
}

#[test]
fn sweep_files_never_panic_the_planner() {
    let dir = common::fresh_dir("fuzz-sweep");
    let file = dir.join("s.toml");
    let case = std::cell::Cell::new(0);
    let seen = Seen::default();
    runner(150)
        .run(&sweep_text(), |text| {
            case.set(case.get() + 1);
            std::fs::write(&file, &text).unwrap();
            let out = dir.join(format!("out-{}", case.get()));
            let o = common::psac(
                &[
                    "sweep",
                    "plan",
                    "--config",
                    file.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                ],
                "",
            );
            let _ = std::fs::remove_dir_all(&out);
            no_panic(&o, &text, &seen)
        })
        .unwrap();
    seen.both("sweep files");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A number that breaks counters, sizes and offsets.
fn hostile_u64() -> BoxedStrategy<u64> {
    prop_oneof![
        Just(0u64),
        Just(1),
        Just(u32::MAX as u64),
        Just(u32::MAX as u64 + 1),
        Just(i32::MAX as u64 + 1),
        Just(1 << 53),
        Just((1 << 53) + 1),
        Just(u64::MAX),
        Just(u64::MAX / 4),
        0u64..100_000,
    ]
    .boxed()
}

#[test]
fn forged_checkpoint_headers_never_panic_the_loader() {
    let dir = common::fresh_dir("fuzz-ckpt");
    let run = dir.join("run");
    let mut a = vec!["train", "--device", "cpu", "--out", run.to_str().unwrap()];
    a.extend_from_slice(common::SMALL_TRAIN);
    a.extend_from_slice(&["--set", "run.env_steps=320"]);
    let o = common::psac(&a, "");
    assert!(o.status.success(), "{}", common::text(&o.stderr));
    let b = std::fs::read(run.join("checkpoint.bin")).unwrap();
    let (header, _) = common::checkpoint_header(&b);
    // `b` with the header's numbers at `edits` replaced, its checksum recomputed.
    let forge = |edits: &[(usize, u64)], pointers: &[String]| {
        let mut h = header.clone();
        for (p, v) in edits {
            *h.pointer_mut(&pointers[*p]).unwrap() = (*v).into();
        }
        common::with_header(&b, &h)
    };
    let config = Config::load(Some(&run.join("config.toml")), &[]).unwrap();
    let device = burn::tensor::Device::flex();
    // Every number in the header, by its JSON pointer.
    fn numbers(v: &serde_json::Value, at: String, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Number(_) => out.push(at),
            serde_json::Value::Array(a) => {
                for (i, x) in a.iter().enumerate().take(8) {
                    numbers(x, format!("{at}/{i}"), out);
                }
            }
            serde_json::Value::Object(o) => {
                for (k, x) in o {
                    numbers(x, format!("{at}/{k}"), out);
                }
            }
            _ => {}
        }
    }
    let mut pointers = Vec::new();
    numbers(&header, String::new(), &mut pointers);
    assert!(pointers.len() > 30, "{} numbers", pointers.len());
    let file = dir.join("forged.bin");
    let seen = Seen::default();
    let edits = proptest::collection::vec((0..pointers.len(), hostile_u64()), 1..4);
    runner(300)
        .run(&edits, |edits| {
            let out = forge(&edits, &pointers);
            std::fs::write(&file, &out).unwrap();
            let mut sac = Sac::new(
                psac::sac::config::sac_shape(&config),
                vec![psac::sac::config::member(&config)],
                &device,
            );
            seen.add(psac::train::checkpoint::load(&file, &mut sac, None, None, &device).is_ok());
            Ok(())
        })
        .unwrap();
    seen.both("checkpoint headers");
    let seen = Seen::default();
    // Through the command line too, a few of them: resumed or refused, never a panic.
    let forged = dir.join("forged");
    std::fs::create_dir_all(&forged).unwrap();
    std::fs::copy(run.join("config.toml"), forged.join("config.toml")).unwrap();
    runner(12)
        .run(&edits, |edits| {
            let out = forge(&edits, &pointers);
            std::fs::write(forged.join("checkpoint.bin"), &out).unwrap();
            let o = common::psac(
                &[
                    "train",
                    "--resume",
                    forged.to_str().unwrap(),
                    "--env-steps",
                    "320",
                ],
                "",
            );
            no_panic(&o, &format!("{edits:?}"), &seen)
        })
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// A metrics row: a real one's fields, some replaced by hostile values.
fn metrics_rows() -> BoxedStrategy<String> {
    let fields = [
        "epoch",
        "member",
        "env_steps",
        "updates",
        "episodes",
        "success_rate",
        "avg_ep_ret",
        "q_loss",
        "alpha",
        "wall_s",
    ];
    let value = prop_oneof![
        hostile_u64().prop_map(|v| v.to_string()),
        Just("1e308".to_string()),
        Just("-1.7976931348623157e308".to_string()),
        Just("null".to_string()),
        Just("\"x\"".to_string()),
        Just("-1".to_string()),
        (0.0f64..1.0).prop_map(|x| x.to_string()),
    ];
    let row = move |edits: Vec<(usize, String)>| {
        let mut v: Vec<(String, String)> = fields
            .iter()
            .map(|f| (f.to_string(), "1".to_string()))
            .collect();
        v.extend(
            [
                "collision_rate",
                "out_of_range_rate",
                "timeout_rate",
                "pi_loss",
                "entropy",
                "updates_per_s",
                "env_steps_per_s",
            ]
            .iter()
            .map(|f| (f.to_string(), "0.5".to_string())),
        );
        for (i, x) in edits {
            v[i].1 = x;
        }
        let body: Vec<String> = v.iter().map(|(k, x)| format!("\"{k}\":{x}")).collect();
        format!("{{{}}}", body.join(","))
    };
    let fuzzed = proptest::collection::vec((0..fields.len(), value), 0..4).prop_map(row);
    // A third of the files are left clean (every row as written), so that the accepted verdict
    // occurs whatever the seed; the rest have up to 3 hostile fields a row.
    let clean = Just(Vec::new()).prop_map(row);
    prop_oneof![
        1 => proptest::collection::vec(clean, 1..6),
        2 => proptest::collection::vec(fuzzed, 1..6),
    ]
    .prop_map(|rows| rows.join("\n") + "\n")
    .boxed()
}

#[test]
fn metrics_files_never_panic_or_hang_plot_and_score() {
    let dir = common::fresh_dir("fuzz-metrics");
    let (plots, scores) = (Seen::default(), Seen::default());
    runner(40)
        .run(&metrics_rows(), |text| {
            std::fs::write(dir.join("metrics.jsonl"), &text).unwrap();
            let d = dir.to_str().unwrap();
            no_panic(&common::psac(&["plot", d], ""), &text, &plots)?;
            no_panic(&common::psac(&["sweep", "score", d], ""), &text, &scores)
        })
        .unwrap();
    plots.both("psac plot");
    scores.both("psac sweep score");
    let _ = std::fs::remove_dir_all(&dir);
}
