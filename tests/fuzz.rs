//! Fuzzing (proptest, a bounded number of cases each) of the two parsers that read untrusted
//! text: the config loader (TOML files, layered files and `--set key=value` overrides, then
//! validation and the memory estimate). It may not panic: a config is accepted or refused
//! with a `ConfigError`. (The JSON-lines reader of `psac model`, part of the binary, is fuzzed
//! in `src/app/jsonl/fuzz.rs`; the checkpoint loader's in tests/robust.rs.)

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

/// Every key path of the config as `--set` addresses it (`robot.dh.2.a`, `scenario.start.0`,
/// `scenario.wires.0.from.1`, whole tables and arrays too), with its default value.
fn config_keys() -> Vec<(String, toml::Value)> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
        if prefix.contains('.') {
            out.push((prefix.to_string(), v.clone()));
        }
        let child = |k: &str| {
            if prefix.is_empty() {
                k.to_string()
            } else {
                format!("{prefix}.{k}")
            }
        };
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    walk(&child(k), v, out);
                }
            }
            toml::Value::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    walk(&child(&i.to_string()), v, out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(
        "",
        &toml::Value::try_from(Config::default()).expect("the defaults serialise"),
        &mut out,
    );
    assert!(out.len() > 100, "{} keys", out.len());
    out
}

/// Odd numbers: at and beyond every range a config integer is narrowed to.
fn odd_int() -> impl Strategy<Value = i64> {
    prop_oneof![
        any::<i64>(),
        Just(i64::MAX),
        Just(i64::MIN),
        Just(-1),
        Just(0),
        Just(u32::MAX as i64),
        Just(u32::MAX as i64 + 1),
        Just(i32::MAX as i64 + 1),
        (0u32..63).prop_map(|s| 1i64 << s),
    ]
}

fn odd_float() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|x| format!("{x:?}")),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("-0.0".to_string()),
        Just("5e-324".to_string()),
        Just("0.0".to_string()),
    ]
}

/// Any TOML value, or text that is not TOML at all.
fn any_value() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        odd_int().prop_map(|i| i.to_string()),
        odd_float(),
        any::<bool>().prop_map(|b| b.to_string()),
        "[a-z]{0,8}".prop_map(|s| format!("\"{s}\"")),
        ".{0,12}",
    ];
    leaf.prop_recursive(2, 16, 5, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(|v| format!("[{}]", v.join(", "))),
            prop::collection::vec(("[a-z_]{1,8}", inner), 0..3).prop_map(|v| {
                let kv: Vec<String> = v.into_iter().map(|(k, x)| format!("{k} = {x}")).collect();
                format!("{{ {} }}", kv.join(", "))
            }),
        ]
    })
}

/// A value of the same type as `default` (so that most cases get past the parser to
/// validation): near the default, at the edges of its range, or far beyond; sometimes any
/// value at all.
fn typed_value(default: &toml::Value) -> BoxedStrategy<String> {
    let near = match default.clone() {
        toml::Value::Integer(d) => prop_oneof![
            4 => (0..=2 * d.max(1) + 2).prop_map(|i| i.to_string()),
            2 => odd_int().prop_map(|i| i.to_string()),
        ]
        .boxed(),
        toml::Value::Float(d) => prop_oneof![
            4 => (0.5f64..1.5).prop_map(move |f| format!("{:?}", d * f)),
            2 => (-10.0f64..10.0).prop_map(|x| format!("{x:?}")),
            2 => odd_float(),
        ]
        .boxed(),
        toml::Value::Boolean(_) => any::<bool>().prop_map(|b| b.to_string()).boxed(),
        toml::Value::String(d) => prop::sample::select(vec![
            d,
            "fixed".into(),
            "random".into(),
            "around".into(),
            "uniform".into(),
            "dsac".into(),
            "psac".into(),
            "".into(),
            "runs/x".into(),
        ])
        .prop_map(|s| format!("{s:?}"))
        .boxed(),
        toml::Value::Array(a) if !a.is_empty() => {
            let elem = typed_value(&a[0]);
            let n = a.len();
            prop_oneof![
                4 => prop::collection::vec(elem.clone(), n..=n),
                1 => prop::collection::vec(elem, 0..n + 3),
            ]
            .prop_map(|v| format!("[{}]", v.join(", ")))
            .boxed()
        }
        toml::Value::Table(t) if !t.is_empty() => {
            let fields: Vec<BoxedStrategy<String>> = t
                .iter()
                .map(|(k, v)| {
                    let k = k.clone();
                    typed_value(v)
                        .prop_map(move |x| format!("{k} = {x}"))
                        .boxed()
                })
                .collect();
            fields
                .prop_map(|kv| format!("{{ {} }}", kv.join(", ")))
                .boxed()
        }
        _ => any_value().boxed(),
    };
    prop_oneof![9 => near, 1 => any_value()].boxed()
}

/// A `--set` argument: a real key = a value of its type (or any value), a mangled key, or no
/// `=` at all.
fn override_arg(keys: &[(String, toml::Value)]) -> BoxedStrategy<String> {
    let real: Vec<BoxedStrategy<String>> = keys
        .iter()
        .map(|(k, d)| {
            let k = k.clone();
            typed_value(d).prop_map(move |v| format!("{k}={v}")).boxed()
        })
        .collect();
    prop_oneof![
        20 => prop::strategy::Union::new(real),
        1 => ("[a-z._0-9]{0,16}", any_value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => ".{0,20}",
    ]
    .boxed()
}

/// A config file: `[table]` sections holding real keys with values of their type (or any
/// value), or text that is not TOML.
fn config_text(keys: &[(String, toml::Value)]) -> BoxedStrategy<String> {
    // Keys a file can spell as `[table]` + `leaf = value` (no array indices on the way).
    let entries: Vec<BoxedStrategy<(String, String, String)>> = keys
        .iter()
        .filter(|(k, _)| !k.split('.').any(|p| p.parse::<usize>().is_ok()))
        .map(|(k, d)| {
            let (table, leaf) = k.rsplit_once('.').expect("section.key");
            let (table, leaf) = (table.to_string(), leaf.to_string());
            typed_value(d)
                .prop_map(move |v| (table.clone(), leaf.clone(), v))
                .boxed()
        })
        .collect();
    let file = prop::collection::vec(prop::strategy::Union::new(entries), 0..10).prop_map(|e| {
        let mut tables: std::collections::BTreeMap<String, Vec<String>> = Default::default();
        for (table, leaf, v) in e {
            tables
                .entry(table)
                .or_default()
                .push(format!("{leaf} = {v}"));
        }
        tables
            .into_iter()
            .map(|(t, lines)| format!("[{t}]\n{}\n", lines.join("\n")))
            .collect::<String>()
    });
    prop_oneof![
        8 => file,
        1 => ".{0,200}",
        1 => prop::collection::vec(any::<u8>(), 0..200)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
    ]
    .boxed()
}

/// Loads (as `Config::load` does: parse, overrides, validate) and uses whatever is accepted.
fn load(text: &str, sets: &[String]) -> Result<(), TestCaseError> {
    match Config::from_toml_str(text, "fuzz.toml", sets) {
        Ok(c) => {
            let _ = c.memory_estimate_for(3);
            if c.validate().is_ok() {
                // A valid config round-trips through its resolved TOML.
                let again = Config::from_toml_str(&c.to_toml(), "resolved", &[])
                    .map_err(|e| TestCaseError::fail(format!("resolved config: {e}")))?;
                prop_assert_eq!(&again, &c);
                let _ = (c.fitness_params(), c.reward_params(), c.memory_estimate());
            }
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
    Ok(())
}

#[test]
fn config_loader_never_panics() {
    let keys = config_keys();
    // Overrides alone on the defaults (`psac check --set ...`).
    runner(CASES)
        .run(&prop::collection::vec(override_arg(&keys), 0..5), |sets| {
            load("", &sets)?;
            let _ = Config::load(None, &sets);
            Ok(())
        })
        .unwrap();
    // Files, and files with overrides.
    runner(CASES)
        .run(
            &(
                config_text(&keys),
                prop::collection::vec(override_arg(&keys), 0..3),
            ),
            |(text, sets)| load(&text, &sets),
        )
        .unwrap();
    // A method file laid over a base (`psac compare --method`).
    runner(CASES / 2)
        .run(
            &(
                config_text(&keys),
                config_text(&keys),
                prop::collection::vec(override_arg(&keys), 0..3),
            ),
            |(base, overlay, sets)| {
                let _ = Config::from_toml_layers(&base, &overlay, "fuzz.toml", &sets)
                    .map(|c| c.memory_estimate());
                Ok(())
            },
        )
        .unwrap();
}
