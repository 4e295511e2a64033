//! What made an output: psac's version and git commit and the compiler (from the build), the
//! CPU, the adapter and the threads (from the run). Every `config.toml` starts with it as a
//! comment, a run directory keeps one entry per session in `provenance.json`, and the JSON
//! outputs (`result.json`, `compare.json`, `psac bench --json`) carry it as `"provenance"`.

use serde::{Deserialize, Serialize};

/// psac's version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
/// The git commit psac was built from ("unknown" outside a git checkout).
pub const GIT_COMMIT: &str = env!("PSAC_GIT_COMMIT");
/// The compiler that built psac (`rustc --version`).
pub const RUSTC: &str = env!("PSAC_RUSTC");
/// `psac --version`'s text after the name: the version and the commit.
pub const VERSION_LINE: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("PSAC_GIT_COMMIT"),
    ", ",
    env!("PSAC_RUSTC"),
    ")"
);

/// The provenance of an output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// psac's version ([`VERSION`]).
    pub psac_version: String,
    /// The git commit ([`GIT_COMMIT`]).
    pub git_commit: String,
    /// The compiler ([`RUSTC`]).
    pub rustc: String,
    /// The CPU's model name (`/proc/cpuinfo`; "unknown" where it cannot be read).
    pub cpu: String,
    /// Where the work ran: "cpu", or the adapter's description.
    pub adapter: String,
    /// CPU threads in rayon's pool.
    pub threads: usize,
    /// When (seconds since the Unix epoch).
    pub unix_time: u64,
}

impl Provenance {
    /// This build on this machine, now, with work on `adapter`.
    pub fn here(adapter: &str) -> Provenance {
        Provenance {
            psac_version: VERSION.into(),
            git_commit: GIT_COMMIT.into(),
            rustc: RUSTC.into(),
            cpu: cpu_model(),
            adapter: adapter.into(),
            threads: rayon::current_num_threads(),
            unix_time: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
        }
    }

    /// As TOML comment lines, for the head of a `config.toml`.
    pub fn toml_comment(&self) -> String {
        format!(
            "# Written by psac {} (commit {}, {}) on {}, adapter {}, {} threads, at Unix time {}.\n",
            self.psac_version,
            self.git_commit,
            self.rustc,
            self.cpu,
            self.adapter,
            self.threads,
            self.unix_time
        )
    }

    /// As a JSON value.
    pub fn json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("plain fields")
    }
}

/// The CPU's model name, from `/proc/cpuinfo` ("unknown" where it cannot be read).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines().find_map(|l| {
                let (k, v) = l.split_once(':')?;
                (k.trim() == "model name").then(|| v.trim().to_string())
            })
        })
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// `DIR/provenance.json`: one entry per session that wrote the run (its start, then each
/// resume), appended.
pub const RUN_FILE: &str = "provenance.json";

/// The sessions recorded in a run's `provenance.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sessions {
    /// Oldest first.
    pub sessions: Vec<Provenance>,
}

/// Appends this session ([`Provenance::here`] on `adapter`) to `dir/provenance.json`; a file
/// that does not parse (or is missing) starts a new list.
pub fn record_session(dir: &std::path::Path, adapter: &str) -> std::io::Result<()> {
    let path = dir.join(RUN_FILE);
    let mut s: Sessions = crate::files::read_text(&path, 1 << 20)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    s.sessions.push(Provenance::here(adapter));
    let text = serde_json::to_string_pretty(&s).expect("plain fields") + "\n";
    crate::files::write_atomic(&path, text.as_bytes())
}
