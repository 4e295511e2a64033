//! `psac bench` (the whole engine) on the software adapter: every part is reported, the
//! adapter is named, and every rate is a measured positive number. Timings are never
//! asserted against thresholds.

mod common;

use common::{psac, text};
use serde_json::Value;

fn rate(v: &Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"));
    assert!(x.is_finite() && x > 0.0, "{what} = {x}");
    x
}

#[test]
fn bench_measures_kernels_env_learners_and_the_training_loop() {
    let out = psac(
        &[
            "bench",
            "--quick",
            "--json",
            "--adapter",
            "software",
            "--set",
            "sac.hidden=[16,16]",
            "--set",
            "sac.batch_size=32",
            "--set",
            "env.num_envs=8",
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let adapter = j["adapter"].as_str().unwrap();
    assert!(adapter.to_lowercase().contains("llvmpipe"), "{adapter}");
    let learners = j["learners"].as_array().unwrap();
    let ks: Vec<u64> = learners.iter().map(|l| l["k"].as_u64().unwrap()).collect();
    assert_eq!(ks, vec![1, 8, 32]);
    for l in learners {
        rate(&l["agent_updates_per_s"], "agent_updates_per_s");
        rate(&l["cpu_agent_updates_per_s"], "cpu_agent_updates_per_s");
    }
    let k1 = learners[0]["agent_updates_per_s"].as_f64().unwrap();
    let k32 = learners[2]["agent_updates_per_s"].as_f64().unwrap();
    let ratio = rate(&j["k32_over_k1"], "k32_over_k1");
    assert!(
        (ratio - k32 / k1).abs() <= 1e-9 * ratio,
        "{ratio} vs {}",
        k32 / k1
    );
    assert!(!j["kernels"]["rows"].as_array().unwrap().is_empty());
    for r in j["env"]["rows"].as_array().unwrap() {
        rate(&r["gpu_resident_steps_per_s"], "env gpu");
        rate(&r["cpu_steps_per_s"], "env cpu");
    }
    let training = j["training"].as_array().unwrap();
    assert_eq!(training.len(), 2, "CPU and adapter");
    for r in training {
        rate(&r["env_steps_per_s"], "loop env steps/s");
        rate(&r["updates_per_s"], "loop updates/s");
    }
    assert!(training[1]["backend"]
        .as_str()
        .unwrap()
        .contains("llvmpipe"));
}
