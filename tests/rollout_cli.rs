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

/// `--device gpu` where the only adapter is a software rasteriser says so once, with the
/// adapter's name and the way to the fast path; `--device software` (asked for) and `auto`
/// (which then picks the CPU) do not warn.
#[test]
fn device_gpu_on_a_software_adapter_warns_once() {
    let run = |device: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_psac"))
            .args([
                "rollout", "--device", device, "--envs", "2", "--steps", "2", "--json",
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let gpu = run("gpu");
    let adapter = gpu
        .lines()
        .find(|l| l.starts_with("adapter: "))
        .expect("the adapter line");
    if adapter.contains("Cpu") {
        assert_eq!(gpu.matches("warning: --device gpu").count(), 1, "{gpu}");
        assert!(
            gpu.contains("--device cpu") && gpu.contains("software adapter"),
            "{gpu}"
        );
        let name = adapter
            .trim_start_matches("adapter: ")
            .split(" (")
            .next()
            .unwrap();
        assert!(gpu.contains(name), "the warning names `{name}`: {gpu}");
    } else {
        assert!(!gpu.contains("warning: --device gpu"), "a real GPU: {gpu}");
    }
    for quiet in ["software", "auto", "cpu"] {
        assert!(!run(quiet).contains("warning: --device gpu"), "{quiet}");
    }
}

/// The `.npy` file at `path`: its header's dict and its data bytes.
fn npy(path: &std::path::Path) -> (String, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00", "{}", path.display());
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + len) % 64, 0, "the data starts 64-byte aligned");
    let header = String::from_utf8(bytes[10..10 + len].to_vec()).unwrap();
    assert!(header.ends_with('\n'));
    (header, bytes[10 + len..].to_vec())
}

/// `--trace DIR` writes every step as NumPy arrays of the shapes it states; the same seed
/// writes the same bytes; an existing DIR is refused by name.
#[test]
fn rollout_trace_writes_every_step_as_npy() {
    let dir = std::env::temp_dir().join(format!("psac-trace-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let run = |name: &str| {
        Command::new(env!("CARGO_BIN_EXE_psac"))
            .args([
                "rollout", "--policy", "random", "--envs", "5", "--steps", "230",
            ])
            .args([
                "--device",
                "cpu",
                "--json",
                "--set",
                "run.seed=11",
                "--trace",
            ])
            .arg(dir.join(name))
            .output()
            .unwrap()
    };
    for name in ["a", "b"] {
        let out = run(name);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let specs = [
        ("obs0", "<f4", "(5, 30)", 5 * 30 * 4),
        ("actions", "<f4", "(230, 5, 6)", 230 * 5 * 6 * 4),
        ("next_obs", "<f4", "(230, 5, 30)", 230 * 5 * 30 * 4),
        ("obs", "<f4", "(230, 5, 30)", 230 * 5 * 30 * 4),
        ("reward", "<f4", "(230, 5)", 230 * 5 * 4),
        ("terminated", "|b1", "(230, 5)", 230 * 5),
        ("truncated", "|b1", "(230, 5)", 230 * 5),
    ];
    for (name, descr, shape, size) in specs {
        let (header, data) = npy(&dir.join("a").join(format!("{name}.npy")));
        assert!(
            header.contains(&format!("'descr': '{descr}'")),
            "{name}: {header}"
        );
        assert!(
            header.contains(&format!("'shape': {shape}")),
            "{name}: {header}"
        );
        assert_eq!(data.len(), size, "{name}");
        assert_eq!(
            data,
            npy(&dir.join("b").join(format!("{name}.npy"))).1,
            "{name}"
        );
    }
    // 230 steps of at most 200 each: every instance's episode ended at least once.
    let (_, term) = npy(&dir.join("a/terminated.npy"));
    let (_, trunc) = npy(&dir.join("a/truncated.npy"));
    for i in 0..5 {
        assert!(
            (0..230).any(|k| term[k * 5 + i] == 1 || trunc[k * 5 + i] == 1),
            "instance {i}"
        );
    }
    let again = run("a");
    assert_eq!(again.status.code(), Some(2));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("--trace") && err.contains("exists"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
