//! `psac rollout` on the paper scenario: the PSO plan replayed in the environment reaches the
//! goal without a collision, the straight joint-space path hits the wire (SPEC §2), on the
//! CPU twin and on the device env.

use serde_json::Value;
use std::process::Command;

fn rollout(policy: &str, device: &str) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_psac"))
        .args([
            "rollout", "--policy", policy, "--device", device, "--envs", "8", "--json",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn pso_plan_succeeds_and_straight_path_collides() {
    for device in ["cpu", "gpu"] {
        let pso = rollout("pso", device);
        assert!(pso["episodes"].as_u64().unwrap() >= 8, "{pso}");
        assert_eq!(pso["success_rate"], 1.0, "{device}: {pso}");
        assert_eq!(pso["collision_rate"], 0.0, "{device}: {pso}");
        // Every step made progress: the return is R_suc plus positive guidance terms.
        assert!(pso["mean_return"].as_f64().unwrap() > 200.0);
        let straight = rollout("straight", device);
        assert_eq!(straight["collision_rate"], 1.0, "{device}: {straight}");
        assert_eq!(straight["success_rate"], 0.0);
        let random = rollout("random", device);
        assert_eq!(random["success_rate"], 0.0, "{device}: {random}");
    }
}
