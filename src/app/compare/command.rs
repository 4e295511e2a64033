//! `psac compare` on the command line: checks the flags, builds the methods (D-SAC, P-SAC and
//! every `--method NAME=FILE`), runs the comparison and prints the report's summary.

use crate::cli::{CliError, ConfigArgs, DeviceArgs};
use crate::config::Config;
use crate::device::Device;
use std::path::PathBuf;

/// The flags of `psac compare` (see [`crate::cli::Command::Compare`]).
#[derive(Debug, Clone)]
pub struct CompareFlags {
    /// `--seeds`.
    pub seeds: usize,
    /// `--out`.
    pub out: PathBuf,
    /// `--heldout-seed`.
    pub heldout_seed: Option<u64>,
    /// `--method NAME=FILE`, in order.
    pub methods: Vec<String>,
    /// `--noise-eval`.
    pub noise_eval: f64,
    /// `--noise-eval-episodes`.
    pub noise_eval_episodes: usize,
}

/// `config` with train.algo = `algo`.
fn with_algo(config: &Config, algo: crate::train::Algo) -> Config {
    let mut c = config.clone();
    c.train.algo = algo;
    c
}

/// `psac compare`: every method and PSO over the seeds, then the report's summary on stdout.
pub fn run(flags: CompareFlags, device: &DeviceArgs, config: &ConfigArgs) -> Result<(), CliError> {
    let CompareFlags {
        seeds,
        out,
        heldout_seed,
        methods,
        noise_eval,
        noise_eval_episodes,
    } = flags;
    if seeds == 0 {
        return Err(CliError::Invalid("--seeds = 0: must be at least 1".into()));
    }
    if !(noise_eval.is_finite() && noise_eval >= 0.0) {
        return Err(CliError::Invalid(format!(
            "--noise-eval = {noise_eval}: must be a finite number >= 0"
        )));
    }
    if noise_eval_episodes == 0 {
        return Err(CliError::Invalid(
            "--noise-eval-episodes = 0: must be at least 1".into(),
        ));
    }
    let cfg = config.load()?;
    let mut list = vec![
        super::Method {
            name: "dsac".into(),
            label: "D-SAC".into(),
            config: with_algo(&cfg, crate::train::Algo::Dsac),
        },
        super::Method {
            name: "psac".into(),
            label: "P-SAC".into(),
            config: with_algo(&cfg, crate::train::Algo::Psac),
        },
    ];
    for m in &methods {
        let Some((name, file)) = m.split_once('=') else {
            return Err(CliError::Invalid(format!(
                "--method {m}: must be NAME=FILE (e.g. psac-paper=configs/psac-paper.toml)"
            )));
        };
        let ok = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            && !["dsac", "psac", "pso"].contains(&name);
        if !ok || list.iter().any(|x| x.name == name) {
            return Err(CliError::Invalid(format!(
                "--method {m}: NAME must be new, not dsac/psac/pso, and only letters, digits, - and _"
            )));
        }
        let text = match &config.config {
            Some(base) => std::fs::read_to_string(base)?,
            None => String::new(),
        };
        let overlay = std::fs::read_to_string(file)
            .map_err(|e| CliError::Invalid(format!("--method {m}: cannot read {file}: {e}")))?;
        // The method's file over the base file: its tables replace the base's keys.
        let merged = crate::config::Config::from_toml_layers(&text, &overlay, file, &config.set)?;
        list.push(super::Method {
            name: name.into(),
            label: name.into(),
            config: merged,
        });
    }
    let cfg = list[0].config.clone();
    if heldout_seed.is_some() && cfg.scenario.distribution != crate::config::Distribution::Random {
        return Err(CliError::Invalid(
            "--heldout-seed needs scenario.distribution = \"random\" (a fixed scenario has no held-out set)".into(),
        ));
    }
    let backend = device.backend(Device::Auto)?;
    crate::train::stop_on_signals();
    // The command as a user types it (psac, not the binary's path).
    let command = std::iter::once("psac".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    super::compare(&super::CompareArgs {
        config: cfg,
        seeds,
        out: out.clone(),
        heldout_seed,
        methods: list,
        noise_eval,
        noise_eval_episodes,
        backend: &backend,
        command,
        log: &|m| eprintln!("{m}"),
    })
    .map_err(|e| CliError::Failed(anyhow::anyhow!(e)))?;
    print!(
        "{}",
        std::fs::read_to_string(out.join("report.md"))?
            .split("## Config")
            .next()
            .unwrap_or("")
    );
    Ok(())
}
