//! Every output says what made it: psac's version and git commit, the compiler, the CPU, the
//! adapter and the threads (`psac --version`; a run's `config.toml` head and its
//! `provenance.json`, a session per start or resume; `psac pso`'s `config.toml`; a sweep
//! trial's `result.json`). `compare.json` / `report.md` and `psac bench --json` are checked in
//! their own tests (train_cli.rs, bench_cli.rs) with [`common::assert_provenance`].

mod common;

use common::{assert_provenance, psac, text, SMALL_TRAIN};
use psac::files::provenance::{GIT_COMMIT, VERSION};
use serde_json::Value;

/// The head of a `config.toml`: the provenance comment, then the config.
fn assert_config_head(path: &std::path::Path, adapter: &str, threads: Option<usize>) {
    let t = std::fs::read_to_string(path).unwrap();
    let head = t.lines().next().unwrap();
    assert!(
        head.starts_with(&format!(
            "# Written by psac {VERSION} (commit {GIT_COMMIT}, rustc "
        )),
        "{}: {head}",
        path.display()
    );
    assert!(
        head.contains(&psac::files::provenance::cpu_model()),
        "{head}"
    );
    assert!(head.contains(&format!("adapter {adapter}")), "{head}");
    if let Some(n) = threads {
        assert!(head.contains(&format!(", {n} threads,")), "{head}");
    }
    // It still loads as the config it heads.
    psac::config::Config::load(Some(path), &[]).unwrap();
}

#[test]
fn every_output_names_the_build_the_machine_the_adapter_and_the_threads() {
    let v = psac(&["--version"], "");
    assert!(v.status.success());
    assert_eq!(
        text(&v.stdout).trim(),
        format!("psac {}", psac::files::provenance::VERSION_LINE)
    );
    assert_ne!(
        GIT_COMMIT, "unknown",
        "built in a git checkout: the commit is known"
    );

    // A run on one thread: its config.toml and provenance.json say so; a resume adds a
    // session.
    let dir = common::fresh_dir("provenance");
    let run = dir.join("run");
    let r = run.to_str().unwrap();
    let mut args = vec!["train", "--device", "cpu", "--out", r, "--threads", "1"];
    args.extend_from_slice(SMALL_TRAIN);
    args.extend_from_slice(&["--set", "run.env_steps=320"]);
    let o = psac(&args, "");
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_config_head(&run.join("config.toml"), "cpu", Some(1));
    let cfg = psac::config::Config::load(Some(&run.join("config.toml")), &[]).unwrap();
    assert_eq!(cfg.run.threads, 1, "--threads is run.threads");
    let sessions = |run: &std::path::Path| -> Vec<Value> {
        let p: Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("provenance.json")).unwrap())
                .unwrap();
        p["sessions"].as_array().unwrap().clone()
    };
    let s = sessions(&run);
    assert_eq!(s.len(), 1);
    assert_provenance(&s[0], Some("cpu"));
    assert_eq!(s[0]["threads"], 1, "the pool has the threads asked for");
    let o = psac(
        &[
            "train",
            "--resume",
            r,
            "--device",
            "cpu",
            "--threads",
            "2",
            "--set",
            "run.env_steps=640",
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = sessions(&run);
    assert_eq!(s.len(), 2, "a resume is a second session");
    assert_eq!(s[1]["threads"], 2);
    assert!(s[1]["unix_time"].as_u64() >= s[0]["unix_time"].as_u64());
    assert_config_head(&run.join("config.toml"), "cpu", Some(2));

    // psac pso --out: its config.toml.
    let pso = dir.join("pso");
    let o = psac(
        &[
            "pso",
            "--device",
            "cpu",
            "--out",
            pso.to_str().unwrap(),
            "--set",
            "pso.iterations=2",
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_config_head(&pso.join("config.toml"), "cpu", None);

    // A sweep trial run alone: its result.json (and the planned config's head).
    let file = dir.join("sweep.toml");
    std::fs::write(&file, format!("{}\nseeds = [0]\n", common::TINY_SWEEP_SET)).unwrap();
    let sw = dir.join("sweep");
    let s = sw.to_str().unwrap();
    let o = psac(
        &[
            "sweep",
            "plan",
            "--config",
            file.to_str().unwrap(),
            "--out",
            s,
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_config_head(
        &sw.join("trials/0000/config.toml"),
        "none yet (planned by psac sweep plan)",
        None,
    );
    let o = psac(
        &[
            "sweep",
            "run",
            "--out",
            s,
            "--trial",
            "0",
            "--device",
            "cpu",
            "--threads",
            "1",
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let result: Value =
        serde_json::from_str(&std::fs::read_to_string(sw.join("trials/0000/result.json")).unwrap())
            .unwrap();
    assert_provenance(&result["provenance"], Some("cpu"));
    assert_eq!(result["provenance"]["threads"], 1);
    // --threads beyond the bound is refused by name.
    let o = psac(
        &[
            "sweep",
            "run",
            "--out",
            s,
            "--trial",
            "0",
            "--threads",
            "5000",
        ],
        "",
    );
    common::refused(&o, "--threads = 5000: must be at most 1024");
    let _ = std::fs::remove_dir_all(&dir);
}
