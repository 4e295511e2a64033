//! `psac bench kernels|env|pso --peer`: the vectorised CPU engine beside a JAX peer
//! (`benches/peers/kernels_jax.py`: jit + vmap, float32) and a numpy peer
//! (`benches/peers/kernels_numpy.py`, float32), on the same problem, sizes and threads, in the
//! same invocation. psac writes the problem (the config's robot, paper scenario, swarm and
//! env) with float64 check values from `psac::model`; each peer validates its results
//! against them and reports its errors beside its rates.

mod problem;
use problem::problem_file;

use psac::config::Config;
use psac::env::{cpu::CpuEnv, EnvSetup, StepBatch, VecEnv};
use psac::model::{evaluate_fitness, JOINTS};
use psac::pso::{cpu::CpuSwarms, optimise, PsoSpec, SwarmProblem};
use psac::simd::{self, FitnessBatch, FitnessScenario, FkBatch, Isa};
use serde::Serialize;
use serde_json::{json, Value};
use std::time::Instant;

/// The JAX peer, embedded so that `--peer` works from any directory.
pub const JAX_PEER: &str = include_str!("../../../benches/peers/kernels_jax.py");

/// The numpy peer.
pub const NUMPY_PEER: &str = include_str!("../../../benches/peers/kernels_numpy.py");

/// One figure on both sides.
#[derive(Debug, Clone, Serialize)]
pub struct PeerRow {
    /// `fk`, `fitness`, `env` or `pso plan`.
    pub what: String,
    /// Batch size (configurations, particles, instances; the population for a plan).
    pub n: usize,
    /// What the rates count (per second), or `s per plan` for the plan's wall time.
    pub unit: &'static str,
    /// psac's vectorised engine.
    pub psac: f64,
    /// The JAX peer, when it ran.
    pub jax: Option<f64>,
    /// The numpy peer, when it ran.
    pub numpy: Option<f64>,
    /// psac over JAX (for a plan: JAX's time over psac's).
    pub psac_over_jax: Option<f64>,
    /// psac over numpy (likewise).
    pub psac_over_numpy: Option<f64>,
    /// The peers' largest errors against the float64 model, as they report them.
    pub checks: String,
}

/// The peers' side of a bench.
#[derive(Debug, Clone, Serialize)]
pub struct PeerReport {
    /// "JAX 0.x (cpu, float32, N threads)", when it ran.
    pub jax: Option<String>,
    /// "numpy 2.x (float32)", when it ran.
    pub numpy: Option<String>,
    /// Why a peer did not run, and how to get it.
    pub notes: Vec<String>,
    /// Threads on every side.
    pub threads: usize,
    /// One row per figure.
    pub rows: Vec<PeerRow>,
}

impl PeerReport {
    /// As a text table.
    pub fn table(&self) -> String {
        let name = |s: &Option<String>| s.clone().unwrap_or_else(|| "did not run".into());
        let mut s = format!(
            "\npeers ({} threads each): JAX: {}; numpy: {}\n{:<10} {:>7} {:<18} {:>11} {:>11} {:>11} {:>8} {:>8}  checks (max |error| vs float64)\n",
            self.threads, name(&self.jax), name(&self.numpy),
            "what", "n", "unit", "psac", "JAX", "numpy", "psac/JAX", "psac/np"
        );
        let opt = |x: Option<f64>, prec: usize| {
            x.map_or("-".to_string(), |v| {
                if prec == 0 {
                    format!("{v:.3e}")
                } else {
                    format!("{v:.1}")
                }
            })
        };
        for r in &self.rows {
            s += &format!(
                "{:<10} {:>7} {:<18} {:>11.3e} {:>11} {:>11} {:>8} {:>8}  {}\n",
                r.what,
                r.n,
                r.unit,
                r.psac,
                opt(r.jax, 0),
                opt(r.numpy, 0),
                opt(r.psac_over_jax, 1),
                opt(r.psac_over_numpy, 1),
                r.checks
            );
        }
        for n in &self.notes {
            s += &format!("note: {n}\n");
        }
        s
    }
}

/// Which figures to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerPart {
    /// FK and the fitness.
    Kernels,
    /// The env step.
    Env,
    /// A whole plan.
    Pso,
}

/// The python that runs the peers: `PSAC_PYTHON`, else `python3`.
pub fn python() -> String {
    std::env::var("PSAC_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Deterministic inputs (splitmix64).
fn uniform(seed: &mut u64, lo: f64, hi: f64) -> f64 {
    super::uniform(seed, lo, hi)
}

/// What the peers reported (`None`: the peer did not run).
struct Peers {
    jax: Option<Value>,
    numpy: Option<Value>,
}

impl Peers {
    /// Runs both peer scripts on `problem_path` for the parts `what`; a peer that does not run
    /// leaves a note saying how to get it.
    fn run(
        problem_path: &std::path::Path,
        what: &[&str],
        threads: usize,
        notes: &mut Vec<String>,
    ) -> Peers {
        let dir = problem_path
            .parent()
            .expect("a file in the peers' directory");
        let mut got = [None, None];
        for (slot, (name, script, install)) in got.iter_mut().zip([
            ("jax", JAX_PEER, "pip install 'jax[cpu]'"),
            ("numpy", NUMPY_PEER, "pip install numpy"),
        ]) {
            eprintln!("running the {name} peer ({}) ...", what.join(", "));
            match run_peer(dir, name, script, problem_path, what, threads) {
                Ok(v) => *slot = Some(v),
                Err(e) => notes.push(format!(
                    "the {name} peer did not run: {e} (to get it: {install}; PSAC_PYTHON picks the python)"
                )),
            }
        }
        let [jax, numpy] = got;
        Peers { jax, numpy }
    }

    /// A peer's rate for `key` at size `n`.
    fn rate_of(v: &Option<Value>, key: &str, n: usize) -> Option<f64> {
        v.as_ref()?[key]
            .as_array()?
            .iter()
            .find(|r| r["n"].as_u64() == Some(n as u64))?["per_s"]
            .as_f64()
    }

    /// A peer's own check figures for `key` at size `n`.
    fn check_of(v: &Option<Value>, key: &str, n: usize, fields: &[&str]) -> String {
        let Some(r) = v.as_ref().and_then(|v| {
            v[key]
                .as_array()?
                .iter()
                .find(|r| r["n"].as_u64() == Some(n as u64))
                .cloned()
        }) else {
            return String::new();
        };
        fields
            .iter()
            .map(|f| format!("{f} {}", r[*f]))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// psac's rate `psac` for `key` beside both peers' rates and checks.
    fn row(&self, key: &str, n: usize, unit: &'static str, psac: f64, fields: &[&str]) -> PeerRow {
        let (j, p) = (
            Peers::rate_of(&self.jax, key, n),
            Peers::rate_of(&self.numpy, key, n),
        );
        let checks = format!(
            "JAX: {}; numpy: {}",
            Peers::check_of(&self.jax, key, n, fields),
            Peers::check_of(&self.numpy, key, n, fields)
        );
        PeerRow {
            what: key.into(),
            n,
            unit,
            psac,
            jax: j,
            numpy: p,
            psac_over_jax: j.map(|j| psac / j),
            psac_over_numpy: p.map(|p| psac / p),
            checks,
        }
    }
}

/// Kinematics and the fitness on the vectorised engine, beside the peers.
fn kernel_rows(
    config: &Config,
    peers: &Peers,
    seconds: f64,
    (fk_n, fit_n): (usize, usize),
    seed: &mut u64,
) -> Vec<PeerRow> {
    let robot = config.robot_model();
    let dh = simd::DhLanes::new(&robot);
    let q: Vec<[f32; JOINTS]> = (0..fk_n)
        .map(|_| {
            std::array::from_fn(|_| {
                uniform(seed, -std::f64::consts::PI, std::f64::consts::PI) as f32
            })
        })
        .collect();
    let mut batch = FkBatch::pack(&q);
    let fk_isa = Isa::for_kinematics();
    let t = rate(seconds, || simd::fk::fk(fk_isa, &dh, &mut batch));
    let fk = peers.row(
        "fk",
        fk_n,
        "configs/s",
        fk_n as f64 / t,
        &["max_abs_err_cm"],
    );
    let params = config.fitness_params();
    let spec = PsoSpec::from_config(config);
    let x = particles(&spec, fit_n, seed);
    let fast = [FitnessScenario::new(&params)];
    let fb = FitnessBatch {
        scenarios: &fast,
        population: fit_n,
    };
    let mut f = vec![0.0; fit_n];
    let isa = Isa::detect();
    let t = rate(seconds, || fb.evaluate(isa, &x, &mut f));
    let fitness = peers.row(
        "fitness",
        fit_n,
        "evaluations/s",
        fit_n as f64 / t,
        &["max_abs_err_f", "max_abs_err_clearance", "f_ob_mismatches"],
    );
    vec![fk, fitness]
}

/// The vectorised env at each size of `env_ns`, beside the peers.
fn env_rows(
    config: &Config,
    problem: &psac::problem::Problem,
    peers: &Peers,
    seconds: f64,
    env_ns: &[usize],
    seed: &mut u64,
) -> Result<Vec<PeerRow>, String> {
    let mut rows = Vec::new();
    for &n in env_ns {
        let setup = EnvSetup::new(config, problem, n);
        let mut env = psac::env::simd::SimdEnv::new(setup).map_err(|e| e.to_string())?;
        let actions: Vec<[f32; JOINTS]> = (0..n)
            .map(|_| std::array::from_fn(|_| uniform(seed, -1.0, 1.0) as f32))
            .collect();
        let mut out = StepBatch::empty(env.obs_width());
        let t = rate(seconds, || env.step_into(&actions, &mut out));
        rows.push(peers.row(
            "env",
            n,
            "env-steps/s",
            n as f64 / t,
            &["max_abs_err_obs", "max_abs_err_reward", "kind_mismatches"],
        ));
    }
    Ok(rows)
}

/// One swarm's plan on the CPU (median of repeats), beside the peers' plans.
fn pso_row(
    config: &Config,
    problem: &psac::problem::Problem,
    peers: &Peers,
    quick: bool,
) -> PeerRow {
    let sp = SwarmProblem::of(config, problem);
    let spec = sp.spec.clone();
    let one = vec![sp.swarm_params[0].clone()];
    let mut times = Vec::new();
    for k in 0..(if quick { 5 } else { 21 }) {
        let spec = PsoSpec {
            seed: spec.seed.wrapping_add(k),
            ..spec.clone()
        };
        let mut s = CpuSwarms::new(&spec, one.clone());
        times.push(optimise(&mut s, &spec, |_| {}).wall_s);
    }
    times.sort_by(f64::total_cmp);
    let p50 = times[times.len() / 2];
    let peer_t = |v: &Option<Value>| v.as_ref()?["pso"]["wall_s_p50"].as_f64();
    let (j, p) = (peer_t(&peers.jax), peer_t(&peers.numpy));
    let best = |v: &Option<Value>| {
        v.as_ref()
            .map_or("-".to_string(), |v| format!("{}", v["pso"]["best_f"]))
    };
    PeerRow {
        what: "pso plan".into(),
        n: spec.population,
        unit: "s per plan (p50)",
        psac: p50,
        jax: j,
        numpy: p,
        psac_over_jax: j.map(|j| j / p50),
        psac_over_numpy: p.map(|p| p / p50),
        checks: format!(
            "best f: JAX {}, numpy {}",
            best(&peers.jax),
            best(&peers.numpy)
        ),
    }
}

/// Measures psac's side and runs both peers on `part`, on the config's paper scenario.
pub fn bench_peers(config: &Config, part: PeerPart, quick: bool) -> Result<PeerReport, String> {
    let problem = psac::problem::Problem::resolve(config)?;
    let threads = rayon::current_num_threads();
    let seconds = if quick { 0.3 } else { 1.0 };
    let (fk_n, fit_n, env_ns): (usize, usize, Vec<usize>) = if quick {
        (100_000, 2_048, vec![16_384])
    } else {
        (1_000_000, 8_192, vec![1_024, 16_384])
    };
    let what: &[&str] = match part {
        PeerPart::Kernels => &["fk", "fitness"],
        PeerPart::Env => &["env"],
        PeerPart::Pso => &["pso"],
    };
    let problem_json = problem_file(config, &problem, seconds, fk_n, fit_n, &env_ns)?;
    let dir = std::env::temp_dir().join(format!("psac-peers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let problem_path = dir.join("problem.json");
    std::fs::write(&problem_path, problem_json.to_string())
        .map_err(|e| format!("{}: {e}", problem_path.display()))?;
    let mut notes = Vec::new();
    let peers = Peers::run(&problem_path, what, threads, &mut notes);
    let _ = std::fs::remove_dir_all(&dir);
    let label = |v: &Option<Value>| {
        v.as_ref()
            .and_then(|v| v["peer"].as_str().map(String::from))
    };
    eprintln!("measuring psac's vectorised engine ...");
    let mut seed = config.run.seed ^ 0x5EED;
    let rows = match part {
        PeerPart::Kernels => kernel_rows(config, &peers, seconds, (fk_n, fit_n), &mut seed),
        PeerPart::Env => env_rows(config, &problem, &peers, seconds, &env_ns, &mut seed)?,
        PeerPart::Pso => vec![pso_row(config, &problem, &peers, quick)],
    };
    Ok(PeerReport {
        jax: label(&peers.jax),
        numpy: label(&peers.numpy),
        notes,
        threads,
        rows,
    })
}

/// Median seconds of `f` over repeats filling about `seconds` (after one warm-up).
fn rate(seconds: f64, mut f: impl FnMut()) -> f64 {
    f();
    let start = Instant::now();
    let mut samples = Vec::new();
    while samples.len() < 3 || start.elapsed().as_secs_f64() < seconds {
        let t = Instant::now();
        f();
        samples.push(t.elapsed().as_secs_f64());
    }
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn particles(spec: &PsoSpec, n: usize, seed: &mut u64) -> Vec<[f32; psac::model::DIMS]> {
    (0..n)
        .map(|_| {
            std::array::from_fn(|d| uniform(seed, spec.lo[d] as f64, spec.hi[d] as f64) as f32)
        })
        .collect()
}

/// Runs one peer script; its JSON line, or why there is none.
fn run_peer(
    dir: &std::path::Path,
    name: &str,
    script: &str,
    problem: &std::path::Path,
    what: &[&str],
    threads: usize,
) -> Result<Value, String> {
    let path = dir.join(format!("kernels_{name}.py"));
    std::fs::write(&path, script).map_err(|e| format!("{}: {e}", path.display()))?;
    let out = std::process::Command::new(python())
        .arg(&path)
        .arg("--problem")
        .arg(problem)
        .args(["--what", &what.join(",")])
        .args(["--threads", &threads.to_string()])
        .output()
        .map_err(|e| format!("could not start {}: {e}", python()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(err.lines().last().unwrap_or("it failed").to_string());
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or("");
    serde_json::from_str(line).map_err(|e| format!("it printed {line:?}, not JSON: {e}"))
}
