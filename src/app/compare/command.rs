//! `psac compare` on the command line: checks the flags, builds the methods (D-SAC, P-SAC and
//! every `--method NAME=FILE`), runs the comparison and prints the report's summary.

use crate::app::args::Device;
use crate::app::args::{ConfigArgs, DeviceArgs};
use crate::app::error::{Error, InputError};
use psac::config::Config;
use std::path::PathBuf;

/// The flags of `psac compare`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompareFlags {
    /// Seeds per method (run.seed, run.seed + 1, ...).
    #[arg(long, default_value_t = 5)]
    pub seeds: usize,
    /// Output directory.
    #[arg(long, value_name = "DIR", default_value = "runs/compare")]
    pub out: PathBuf,
    /// Also evaluate every final policy on held-out scenarios drawn with this
    /// scenario.random.seed (for a randomised scenario distribution).
    #[arg(long, value_name = "SEED")]
    pub heldout_seed: Option<u64>,
    /// Scenarios of the held-out set (one episode each; with --heldout-seed).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 256,
        requires = "heldout_seed"
    )]
    pub heldout_scenarios: usize,
    /// The scenario seed of the selection draw (with --heldout-seed; default: the held-out
    /// seed + 1): every learner seed's policy also runs on this draw of --heldout-scenarios
    /// scenarios, and the best one there is exported, so that the held-out figures reported
    /// for it are not the ones it was chosen on.
    #[arg(long, value_name = "SEED", requires = "heldout_seed")]
    pub select_seed: Option<u64>,
    /// Further draws of the training distribution (with --heldout-seed: the scenario seeds
    /// after the held-out one, less the selection and training draws' seeds) that every
    /// exported policy is evaluated on: how far another draw's figures lie from the
    /// held-out ones.
    #[arg(long, value_name = "M", default_value_t = 8)]
    pub recheck_draws: usize,
    /// An override of the out-of-distribution set (repeatable; with --heldout-seed): the
    /// held-out draw from a distribution these change, e.g. scenario.random.wires_max=5.
    #[arg(long = "ood", value_name = "KEY=VALUE", requires = "heldout_seed")]
    pub ood: Vec<String>,
    /// Another learning method: NAME=FILE, a config file laid over the --config (the same
    /// --set overrides after it), e.g. psac-paper=configs/psac-paper.toml (repeatable).
    #[arg(long = "method", value_name = "NAME=FILE")]
    pub methods: Vec<String>,
    /// Start noise (rad) of the noisy-start evaluation of every final policy (0 = none).
    #[arg(long, default_value_t = 0.05)]
    pub noise_eval: f64,
    /// Episodes per seed of the noisy-start evaluation.
    #[arg(long, default_value_t = 100)]
    pub noise_eval_episodes: usize,
    /// The figures' sizes: screen, or paper (3.5 in panels at 300 dpi, text of 8 pt and more).
    #[arg(long, value_enum, default_value_t = psac::plot::Preset::Screen)]
    pub preset: psac::plot::Preset,
    /// Only draw the figures again (learning_curves and joints) from the runs already in
    /// --out: each seed's metrics.jsonl and seed 0's evaluated trajectory.csv. Nothing is
    /// trained or evaluated, and the report is left as it is.
    #[arg(long)]
    pub figures_only: bool,
}

/// `config` with train.algo = `algo`.
fn with_algo(config: &Config, algo: psac::train::Algo) -> Config {
    let mut c = config.clone();
    c.train.algo = algo;
    c
}

/// The methods of the comparison: D-SAC and P-SAC on the loaded config, then each
/// `--method NAME=FILE` (the file over the base config, under the same `--set` overrides).
fn methods_of(config: &ConfigArgs, methods: &[String]) -> Result<Vec<super::Method>, Error> {
    let cfg = config.load()?;
    let mut list = vec![
        super::Method {
            name: "dsac".into(),
            label: "D-SAC".into(),
            config: with_algo(&cfg, psac::train::Algo::Dsac),
        },
        super::Method {
            name: "psac".into(),
            label: "P-SAC".into(),
            config: with_algo(&cfg, psac::train::Algo::Psac),
        },
    ];
    for m in methods {
        let Some((name, file)) = m.split_once('=') else {
            return Err(InputError::new(
                "--method",
                m,
                "must be NAME=FILE (e.g. psac-paper=configs/psac-paper.toml)",
            )
            .into());
        };
        let ok = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            && !["dsac", "psac", "pso"].contains(&name);
        if !ok || list.iter().any(|x| x.name == name) {
            return Err(InputError::new(
                "--method",
                m,
                "NAME must be new, not dsac/psac/pso, and only letters, digits, - and _",
            )
            .into());
        }
        let text = match &config.config {
            Some(base) => psac::files::read_text(base, psac::files::TEXT_MAX)?,
            None => String::new(),
        };
        let overlay = psac::files::read_text(std::path::Path::new(file), psac::files::TEXT_MAX)
            .map_err(|e| InputError::new("--method", m, format!("cannot read {file}: {e}")))?;
        // The method's file over the base file: its tables replace the base's keys.
        let merged =
            psac::config::Config::from_toml_layers(&text, &overlay, file, &config.overrides())?;
        list.push(super::Method {
            name: name.into(),
            label: name.into(),
            config: merged,
        });
    }
    Ok(list)
}

/// The selection draw's seed (`--select-seed`, else the held-out seed + 1), refused when it
/// is the held-out or the training draw; the held-out seed and `--ood` checked likewise.
fn check_draws(
    cfg: &Config,
    heldout_seed: Option<u64>,
    select_seed: Option<u64>,
    ood: &[String],
) -> Result<Option<u64>, Error> {
    let select_seed = heldout_seed.map(|h| select_seed.unwrap_or(h.wrapping_add(1)));
    if let (Some(h), Some(v)) = (heldout_seed, select_seed) {
        let train = cfg.scenario.random.seed;
        if v == h {
            return Err(InputError::new(
                "--select-seed",
                v,
                "must differ from --heldout-seed (the exported seed is chosen on another draw \
                 than the one its figures are reported on)",
            )
            .into());
        }
        if v == train {
            return Err(InputError::new(
                "--select-seed",
                v,
                format!("must differ from the training draw's scenario.random.seed ({train})"),
            )
            .into());
        }
    }
    if let Some(h) = heldout_seed {
        crate::app::heldout::check_heldout(cfg, "--heldout-seed", h)?;
        // Bad overrides are refused before anything runs.
        if !ood.is_empty() {
            Config::from_toml_str(&cfg.to_toml(), "--ood", ood)?.validate()?;
        }
    }
    Ok(select_seed)
}

/// `psac compare`: every method and PSO over the seeds, then the report's summary on stdout.
pub fn run(flags: CompareFlags, device: &DeviceArgs, config: &ConfigArgs) -> Result<(), Error> {
    let CompareFlags {
        seeds,
        out,
        heldout_seed,
        heldout_scenarios,
        select_seed,
        recheck_draws,
        ood,
        methods,
        noise_eval,
        noise_eval_episodes,
        preset,
        figures_only,
    } = flags;
    if heldout_scenarios == 0 {
        return Err(InputError::new("--heldout-scenarios", 0, "must be at least 1").into());
    }
    if seeds == 0 {
        return Err(InputError::new("--seeds", 0, "must be at least 1").into());
    }
    if !(noise_eval.is_finite() && noise_eval >= 0.0) {
        return Err(
            InputError::new("--noise-eval", noise_eval, "must be a finite number >= 0").into(),
        );
    }
    if noise_eval_episodes == 0 {
        return Err(InputError::new("--noise-eval-episodes", 0, "must be at least 1").into());
    }
    let list = methods_of(config, &methods)?;
    if figures_only {
        let names: Vec<(String, String)> = list
            .iter()
            .map(|m| (m.name.clone(), m.label.clone()))
            .collect();
        let curves = super::figures::committed(&out, seeds, &names).map_err(Error::failed)?;
        super::figures::figures(&out, preset, &curves).map_err(Error::failed)?;
        println!(
            "wrote {0}/learning_curves.png and {0}/joints.png (and their SVGs) from the runs there",
            out.display()
        );
        return Ok(());
    }
    let cfg = list[0].config.clone();
    psac::train::threads::use_threads(&cfg);
    let select_seed = check_draws(&cfg, heldout_seed, select_seed, &ood)?;
    let backend = device.backend_for(Device::Auto, list.iter().map(|m| &m.config))?;
    psac::train::stop_on_signals();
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
        heldout_scenarios,
        select_seed,
        recheck_draws,
        ood,
        methods: list,
        noise_eval,
        noise_eval_episodes,
        preset,
        backend: &backend,
        command,
        log: &|m| eprintln!("{m}"),
    })?;
    print!(
        "{}",
        std::fs::read_to_string(out.join("report.md"))?
            .split("## Config")
            .next()
            .unwrap_or("")
    );
    Ok(())
}
