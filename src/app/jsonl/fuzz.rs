//! Fuzzing (proptest, a bounded number of cases) of the JSON-lines reader of `psac model`:
//! arbitrary byte lines through every op. It may not panic, and every input line gets exactly
//! one JSON output line.

use super::{self as jsonl, Op};
use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, TestRunner};
use psac::config::Config;

/// Cases per property.
const CASES: u32 = 8000;

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    })
}

/// The input's lines as `psac model` counts them (a last line need not end in `\n`).
fn line_count(input: &[u8]) -> usize {
    let n = input.iter().filter(|&&b| b == b'\n').count();
    n + usize::from(!input.is_empty() && input.last() != Some(&b'\n'))
}

const OPS: [Op; 5] = [Op::Fk, Op::Segdist, Op::Sextic, Op::Fitness, Op::Reward];

/// A JSON number as it may come: mostly ordinary, sometimes huge, tiny, out of float64's
/// range, or not a number at all.
fn num(lo: f64, hi: f64) -> BoxedStrategy<String> {
    prop_oneof![
        40 => (lo..hi).prop_map(|x| format!("{x}")),
        1 => any::<f64>().prop_filter("finite", |x| x.is_finite()).prop_map(|x| format!("{x:?}")),
        1 => (-400i32..400).prop_map(|e| format!("1e{e}")),
        1 => prop::sample::select(vec!["-0", "0", "null", "\"1\"", "NaN", "1e400"])
            .prop_map(String::from),
    ]
    .boxed()
}

fn arr(lo: f64, hi: f64, len: usize) -> BoxedStrategy<String> {
    prop_oneof![
        12 => prop::collection::vec(num(lo, hi), len..=len),
        1 => prop::collection::vec(num(lo, hi), 0..len + 2),
    ]
    .prop_map(|v| format!("[{}]", v.join(",")))
    .boxed()
}

fn wires() -> BoxedStrategy<String> {
    prop::collection::vec(
        (arr(-120.0, 120.0, 3), arr(-120.0, 120.0, 3)).prop_map(|(a, b)| format!("[{a},{b}]")),
        0..3,
    )
    .prop_map(|w| format!("[{}]", w.join(",")))
    .boxed()
}

/// A JSON object from `fields` (each kept with probability 9/10, so that some lines miss a
/// required field), sometimes with an unknown field.
fn object(fields: Vec<(&'static str, BoxedStrategy<String>)>) -> BoxedStrategy<String> {
    let parts: Vec<BoxedStrategy<Option<String>>> = fields
        .into_iter()
        .map(|(k, v)| {
            prop::option::weighted(0.9, v)
                .prop_map(move |v| v.map(|v| format!("\"{k}\":{v}")))
                .boxed()
        })
        .collect();
    (parts, prop::option::weighted(0.05, num(0.0, 1.0)))
        .prop_map(|(parts, extra)| {
            let mut kv: Vec<String> = parts.into_iter().flatten().collect();
            if let Some(x) = extra {
                kv.push(format!("\"bogus\":{x}"));
            }
            format!("{{{}}}", kv.join(","))
        })
        .boxed()
}

/// An input line of `op` with its real fields (values mostly in range, sometimes not), a
/// mutated one (one byte replaced: often not UTF-8) or random bytes.
fn model_line(op: Op) -> BoxedStrategy<Vec<u8>> {
    let q = || arr(-7.0, 7.0, 6);
    let line = match op {
        Op::Fk => object(vec![("q", q())]),
        Op::Segdist => object(vec![
            ("p1", arr(-50.0, 50.0, 3)),
            ("q1", arr(-50.0, 50.0, 3)),
            ("p2", arr(-50.0, 50.0, 3)),
            ("q2", arr(-50.0, 50.0, 3)),
        ]),
        Op::Sextic => object(vec![
            ("theta0", num(-3.0, 3.0)),
            ("dtheta0", num(-1.0, 1.0)),
            ("ddtheta0", num(-1.0, 1.0)),
            ("thetaT", num(-3.0, 3.0)),
            ("dthetaT", num(-1.0, 1.0)),
            ("ddthetaT", num(-1.0, 1.0)),
            ("a6", num(-0.02, 0.02)),
            ("T", num(-1.0, 8.0)),
            (
                "t",
                prop::collection::vec(num(-1.0, 8.0), 0..8)
                    .prop_map(|v| format!("[{}]", v.join(",")))
                    .boxed(),
            ),
        ]),
        Op::Fitness => {
            let x = (prop::collection::vec(num(-0.02, 0.02), 6), num(-1.0, 8.0))
                .prop_map(|(a, t)| format!("[{},{t}]", a.join(",")))
                .boxed();
            object(vec![
                ("x", prop_oneof![9 => x, 1 => arr(-1.0, 1.0, 7)].boxed()),
                ("q_s", q()),
                ("q_g", q()),
                ("wires", wires()),
            ])
        }
        Op::Reward => object(vec![
            ("q_l", q()),
            ("q", q()),
            ("q_g", q()),
            ("wires", wires()),
        ]),
    };
    prop_oneof![
        8 => line.clone().prop_map(String::into_bytes),
        1 => (line, any::<prop::sample::Index>(), any::<u8>()).prop_map(|(l, at, v)| {
            let mut b = l.into_bytes();
            let i = at.index(b.len());
            b[i] = if v == b'\n' { 0xff } else { v };
            b
        }),
        1 => prop::collection::vec(any::<u8>(), 0..80).prop_map(|mut b| {
            b.retain(|&c| c != b'\n');
            b
        }),
    ]
    .boxed()
}

/// Up to 6 lines of `op`, `\n` or `\r\n` ended, the last one maybe unterminated.
fn model_input(op: Op) -> BoxedStrategy<Vec<u8>> {
    (
        prop::collection::vec(model_line(op), 0..6),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(lines, crlf, last_newline)| {
            let mut b = Vec::new();
            for (i, l) in lines.iter().enumerate() {
                b.extend_from_slice(l);
                if i + 1 < lines.len() || last_newline {
                    b.extend_from_slice(if crlf { b"\r\n" } else { b"\n" });
                }
            }
            b
        })
        .boxed()
}

#[test]
fn model_reader_never_panics() {
    let configs = [
        Config::load(None, &[]).unwrap(),
        Config::load(
            None,
            &[
                "scenario.wires=[]".into(),
                "pso.penalty=0.5".into(),
                "pso.samples=8".into(),
            ],
        )
        .unwrap(),
    ];
    runner(CASES)
        .run(
            &(0..OPS.len(), 0..configs.len())
                .prop_flat_map(|(op, config)| (Just(op), Just(config), model_input(OPS[op]))),
            |(op, config, input)| {
                let mut out = Vec::new();
                jsonl::run(OPS[op], &configs[config], &input[..], &mut out)
                    .map_err(|e| TestCaseError::fail(format!("I/O error on a byte slice: {e}")))?;
                let text = String::from_utf8(out)
                    .map_err(|e| TestCaseError::fail(format!("output not UTF-8: {e}")))?;
                let lines: Vec<&str> = text.lines().collect();
                prop_assert_eq!(lines.len(), line_count(&input), "{}", text);
                for l in lines {
                    let v: serde_json::Value = serde_json::from_str(l)
                        .map_err(|e| TestCaseError::fail(format!("{l}: {e}")))?;
                    prop_assert!(v.is_object(), "{}", l);
                    // No silent nulls: a null is only an infinite distance with no wires.
                    if v.get("error").is_none() {
                        for (k, x) in v.as_object().unwrap() {
                            if x.is_null() {
                                prop_assert_eq!(k.as_str(), "min_clearance", "{}", l);
                            }
                        }
                    }
                }
                Ok(())
            },
        )
        .unwrap();
    // Single lines straight into the per-line handler, as text.
    runner(CASES)
        .run(
            &(0..OPS.len()).prop_flat_map(|op| (Just(op), model_line(OPS[op]))),
            |(op, line)| {
                let _ = jsonl::eval_line(OPS[op], &configs[0], &String::from_utf8_lossy(&line));
                Ok(())
            },
        )
        .unwrap();
}
