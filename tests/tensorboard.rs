//! psac's TensorBoard files read back by the real TensorBoard (the `tensorboard` package from
//! PyPI, started in-process on 127.0.0.1 and asked over its HTTP API, as its web page asks):
//! a sweep's HParams tab lists every trial with its varied values, seed, status and final
//! figures as `sweep.csv` has them, and the scalars' wall-time axis is Unix time (today).
//! Needs `pip install tensorboard` (scripts/test.sh installs it); the interpreter is
//! `PSAC_PYTHON` or `python3`. Without the package the test fails, saying so.

mod common;

use common::{psac, text};
use serde_json::Value;

/// Starts TensorBoard on `logdir` and prints one JSON object: the HParams experiment, its
/// session groups, the runs, and the `rollout/ep_rew_mean` scalars of every run that has them.
const READER: &str = r#"
import json, sys, urllib.request
try:
    from tensorboard import program
except ImportError as e:
    sys.exit(f"the tensorboard package is missing ({e}): pip install tensorboard")
tb = program.TensorBoard()
tb.configure(argv=[None, "--logdir", sys.argv[1], "--host", "127.0.0.1", "--port", "0",
                   "--reload_interval", "0", "--load_fast", "false"])
url = tb.launch()
def post(path, body):
    r = urllib.request.Request(url + path, data=json.dumps(body).encode(),
                               headers={"Content-Type": "application/json"})
    return json.load(urllib.request.urlopen(r, timeout=60))
def get(path):
    return json.load(urllib.request.urlopen(url + path, timeout=60))
out = {"experiment": post("data/plugin/hparams/experiment", {"experimentName": ""})}
out["groups"] = post("data/plugin/hparams/session_groups", {
    "experimentName": "",
    "allowedStatuses": ["STATUS_UNKNOWN", "STATUS_SUCCESS", "STATUS_FAILURE", "STATUS_RUNNING"],
    "colParams": [], "startIndex": 0, "sliceSize": 1000})["sessionGroups"]
tags = get("data/plugin/scalars/tags")
out["scalars"] = {run: get("data/plugin/scalars/scalars?" + urllib.parse.urlencode(
    {"run": run, "tag": "rollout/ep_rew_mean"})) for run, t in tags.items() if "rollout/ep_rew_mean" in t}
print(json.dumps(out))
"#;

fn python() -> String {
    std::env::var("PSAC_PYTHON").unwrap_or_else(|_| "python3".into())
}

#[test]
fn tensorboard_lists_a_sweeps_trials_in_its_hparams_tab_at_unix_wall_times() {
    let dir = common::fresh_dir("tensorboard");
    let file = dir.join("sweep.toml");
    std::fs::write(
        &file,
        format!(
            "{}\nseeds = [0, 1]\n[grid]\n\"sac.actor_lr\" = [0.001, 0.0003]\n",
            common::TINY_SWEEP_SET
        ),
    )
    .unwrap();
    let out = dir.join("sweep");
    let before = psac::train::metrics::unix_now();
    let o = psac(
        &[
            "sweep",
            "--config",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--device",
            "cpu",
        ],
        "",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let read = std::process::Command::new(python())
        .args(["-c", READER, out.to_str().unwrap()])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python()));
    assert!(
        read.status.success(),
        "TensorBoard could not read the sweep: {}",
        text(&read.stderr)
    );
    let got: Value = serde_json::from_str(text(&read.stdout).trim()).unwrap();

    // The experiment: the varied key and the seed, and the four figures of sweep.csv.
    let names: Vec<&str> = got["experiment"]["hparamInfos"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["sac.actor_lr", "seed"]);
    let metrics: Vec<&str> = got["experiment"]["metricInfos"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"]["tag"].as_str().unwrap())
        .collect();
    assert_eq!(metrics, psac::sweep::HPARAMS_METRICS);

    // One session group per trial, with its values and figures as sweep.csv has them.
    let results = psac::sweep::collect(&out).unwrap();
    let groups = got["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 4, "{groups:?}");
    for r in &results {
        let name = format!("trials/{:04}", r.trial);
        let g = groups
            .iter()
            .find(|g| g["name"] == name.as_str())
            .unwrap_or_else(|| panic!("no session group {name}: {groups:?}"));
        let lr = r.params["sac.actor_lr"].as_float().unwrap();
        assert_eq!(g["hparams"]["sac.actor_lr"].as_f64().unwrap(), lr);
        assert_eq!(g["hparams"]["seed"].as_f64().unwrap(), r.seed as f64);
        assert_eq!(g["sessions"][0]["status"], "STATUS_SUCCESS");
        let value = |tag: &str| {
            g["metricValues"]
                .as_array()
                .unwrap()
                .iter()
                .find(|m| m["name"]["tag"] == tag)
                .and_then(|m| m["value"].as_f64())
        };
        let want = r.final_avg_ep_ret.unwrap();
        let have = value("hparams/final_avg_ep_ret").unwrap();
        assert!(
            (have - want).abs() <= 1e-6 * want.abs().max(1.0),
            "{name}: {have} vs {want}"
        );
        assert_eq!(
            value("hparams/final_success_rate"),
            r.final_success_rate.map(|s| s as f32 as f64)
        );
    }

    // The learning curves' wall-time axis: Unix seconds of this run, not seconds since it
    // started (which TensorBoard draws in January 1970).
    let scalars = got["scalars"].as_object().unwrap();
    assert!(!scalars.is_empty(), "no run with rollout/ep_rew_mean");
    let after = psac::train::metrics::unix_now();
    for (run, points) in scalars {
        for p in points.as_array().unwrap() {
            let wall = p[0].as_f64().unwrap();
            assert!(
                wall >= before - 1.0 && wall <= after + 1.0,
                "{run}: wall time {wall} is not between {before} and {after}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
