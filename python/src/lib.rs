//! `psac._native`: the Rust half of the Python package (`python/psac/`). The Python half
//! wraps these in Gymnasium's API; this half holds the engine: the batched env on the CPU
//! (either engine of `env.cpu_engine`) or on a wgpu device, the planner, exported policies.
//!
//! Configs arrive as a TOML file path or as a TOML text (the Python side writes a dict as
//! JSON, which is turned into TOML here), plus `section.key=value` overrides, and go through
//! the CLI's own parsing and validation: the same errors, naming the same fields.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use psac::config::{Config, ConfigError};
use psac::env::{EnvSetup, Outcome, VecEnv};
use psac::gpu::device::Backend;
use psac::model::JOINTS;
use psac::plan::actor::HostActor;
use psac::plan::Planner;
use psac::run::Run;
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::Path;
use std::sync::{Mutex, OnceLock};

#[global_allocator]
static ALLOCATOR: psac::Allocator = psac::Allocator {};

/// A shape as Python prints it: `(2, 31)`.
fn shape(s: &[usize]) -> String {
    match s {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            s.iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The values of a C-contiguous float32 array `name` of `rows` (any number where `None`)
/// rows of `width`, or the error naming its shape and what is `allowed`.
fn rows_of<'a>(
    a: &'a PyReadonlyArray2<'_, f32>,
    name: &str,
    rows: Option<usize>,
    width: usize,
    allowed: &str,
) -> PyResult<&'a [f32]> {
    let s = a.shape();
    if s[1] != width || rows.is_some_and(|r| r != s[0]) {
        return Err(value_error(format!(
            "{name}: shape {}; allowed: {allowed}",
            shape(s)
        )));
    }
    a.as_slice()
        .map_err(|_| value_error(format!("{name}: a C-contiguous float32 array")))
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn config_error(e: ConfigError) -> PyErr {
    match e {
        ConfigError::Io { .. } => PyOSError::new_err(e.to_string()),
        e => value_error(e),
    }
}

fn train_error(e: psac::train::TrainError) -> PyErr {
    match e {
        psac::train::TrainError::Input(e) => value_error(e),
        e => PyRuntimeError::new_err(e.to_string()),
    }
}

/// The config from a file (`path`), a dict written as JSON (`json`) or the built-in paper
/// defaults (neither), with `overrides`, validated as the CLI validates it.
fn load_config(path: Option<&str>, json: Option<&str>, overrides: &[String]) -> PyResult<Config> {
    match (path, json) {
        (Some(_), Some(_)) => Err(value_error("config: a path or a dict, not both")),
        (path, None) => Config::load(path.map(Path::new), overrides).map_err(config_error),
        (None, Some(j)) => {
            let table: toml::Table =
                serde_json::from_str(j).map_err(|e| value_error(format!("config dict: {e}")))?;
            let text =
                toml::to_string(&table).map_err(|e| value_error(format!("config dict: {e}")))?;
            let config =
                Config::from_toml_str(&text, "the config dict", overrides).map_err(config_error)?;
            config.validate().map_err(config_error)?;
            Ok(config)
        }
    }
}

/// The devices opened so far (one per adapter choice, for the life of the process: the device
/// env borrows its context).
static DEVICES: OnceLock<Mutex<Vec<(String, &'static Backend)>>> = OnceLock::new();

/// The CPU backend.
static CPU: Backend = Backend::Cpu;

fn backend(device: &str, adapter: Option<&str>) -> PyResult<&'static Backend> {
    let open: fn(Option<&str>) -> Result<Backend, psac::gpu::DeviceError> = match device {
        "cpu" => return Ok(&CPU),
        "gpu" => Backend::gpu,
        "software" => |_| Backend::software(),
        other => {
            return Err(value_error(format!(
                "device: `{other}`; allowed: \"cpu\", \"gpu\" (a real GPU, else the software \
                 adapter) or \"software\""
            )))
        }
    };
    let key = format!("{device}/{}", adapter.unwrap_or(""));
    let mut devices = DEVICES
        .get_or_init(|| Mutex::new(Vec::new()))
        .lock()
        .expect("device list");
    if let Some((_, b)) = devices.iter().find(|(k, _)| *k == key) {
        return Ok(b);
    }
    let b = open(adapter).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let b: &'static Backend = Box::leak(Box::new(b));
    devices.push((key, b));
    Ok(b)
}

/// How an instance's episode ended at a step: 0 running, else the env kernel's code of its
/// outcome (`Outcome::code`: 1 success, 2 collision, 3 out of range, 4 timeout).
fn outcome_code(o: Option<Outcome>) -> i8 {
    o.map_or(0, |o| o.code() as i8)
}

/// The names of the outcome codes, `running` first.
fn outcome_names() -> Vec<&'static str> {
    let mut names = vec![""; Outcome::ALL.len() + 1];
    names[0] = "running";
    for o in Outcome::ALL {
        names[o.code() as usize] = o.name();
    }
    names
}

type StepOut<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<i8>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<i32>>,
);

/// N env instances stepping together (`psac.VecEnv` holds one).
#[pyclass(module = "psac._native")]
struct Env {
    /// Behind a lock: a Python object may be reached from several threads (its methods take
    /// it in turn; none holds the interpreter while the env steps).
    env: Mutex<Box<dyn VecEnv + Send + 'static>>,
    setup: EnvSetup,
    config: Config,
    backend: &'static Backend,
    n: usize,
    width: usize,
}

fn rows<'py>(py: Python<'py>, v: Vec<f32>, n: usize, w: usize) -> Bound<'py, PyArray2<f32>> {
    Array2::from_shape_vec((n, w), v)
        .expect("n rows of w values")
        .into_pyarray(py)
}

impl Env {
    fn lock(&self) -> std::sync::MutexGuard<'_, Box<dyn VecEnv + Send + 'static>> {
        // A panic while stepping leaves the env as it was mid-step; it is still memory-safe
        // to use, so the poison is passed over.
        self.env.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn actions<'a>(&self, a: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [[f32; JOINTS]]> {
        let flat = rows_of(
            a,
            "actions",
            Some(self.n),
            JOINTS,
            &format!("({}, {JOINTS}), one row per instance", self.n),
        )?;
        // Chunks checked without an early exit (vectorised), the first bad one searched.
        let finite = |c: &[f32]| c.iter().fold(true, |ok, x| ok & x.is_finite());
        let bad = flat.chunks(256).position(|c| !finite(c));
        if let Some(k) = bad.and_then(|c| {
            let base = c * 256;
            flat[base..]
                .iter()
                .position(|x| !x.is_finite())
                .map(|k| base + k)
        }) {
            return Err(value_error(format!(
                "actions[{}, {}] = {}: actions must be finite (they are clipped to [-1, 1])",
                k / JOINTS,
                k % JOINTS,
                flat[k]
            )));
        }
        Ok(bytemuck::cast_slice(flat))
    }
}

#[pymethods]
impl Env {
    /// `Env(path, json, overrides, device, adapter)`: see `psac.VecEnv`.
    #[new]
    #[pyo3(signature = (path=None, json=None, overrides=Vec::new(), device="cpu", adapter=None))]
    fn new(
        path: Option<&str>,
        json: Option<&str>,
        overrides: Vec<String>,
        device: &str,
        adapter: Option<&str>,
    ) -> PyResult<Env> {
        let config = load_config(path, json, &overrides)?;
        let backend = backend(device, adapter)?;
        let setup = Run::resolve(config.clone()).map_err(value_error)?.env;
        let env =
            psac::env::open(setup.clone(), config.env.cpu_engine, backend).map_err(value_error)?;
        Ok(Env {
            n: env.num_envs(),
            width: env.obs_width(),
            env: Mutex::new(env),
            setup,
            config,
            backend,
        })
    }

    /// Instances.
    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    /// Values per observation.
    #[getter]
    fn obs_width(&self) -> usize {
        self.width
    }

    /// The resolved config as TOML.
    #[getter]
    fn config_toml(&self) -> String {
        self.config.to_toml()
    }

    /// Where it runs.
    #[getter]
    fn backend(&self) -> String {
        self.lock().backend()
    }

    /// Restarts every instance at its first scenario's start; with `seed`, the start noise
    /// (`env.start_noise`) is drawn from it from now on. The observations `[N, w]`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        if let Some(s) = seed {
            self.setup.noise_seed = s;
            let env = psac::env::open(self.setup.clone(), self.config.env.cpu_engine, self.backend)
                .map_err(value_error)?;
            *self.lock() = env;
        } else {
            self.lock().reset();
        }
        Ok(self.observations(py))
    }

    /// The current observations `[N, w]`.
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let o = self.lock().observations();
        rows(py, o.into_flat(), self.n, self.width)
    }

    /// One step of every instance: `(obs, reward, terminated, truncated, final_obs, outcome,
    /// episode_return, episode_length)`, each array moved to NumPy without a copy. `obs` is
    /// after the same-step auto-reset, `final_obs` before it; `outcome` is 0 for an episode
    /// still running, else the index of how it ended in `OUTCOMES`; the episode's return and
    /// length where one ended (0 elsewhere).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<StepOut<'py>> {
        let a = self.actions(&actions)?;
        let mut guard = self.lock();
        let env = &mut *guard;
        let s = py.detach(|| env.step(a));
        drop(guard);
        let (n, w) = (self.n, self.width);
        let mut outcome = Vec::with_capacity(n);
        let mut ret = Vec::with_capacity(n);
        let mut len = Vec::with_capacity(n);
        for e in &s.episode {
            outcome.push(outcome_code(e.map(|e| e.outcome)));
            ret.push(e.map_or(0.0, |e| e.ret));
            len.push(e.map_or(0, |e| e.length as i32));
        }
        Ok((
            rows(py, s.obs.into_flat(), n, w),
            s.reward.into_pyarray(py),
            s.terminated.into_pyarray(py),
            s.truncated.into_pyarray(py),
            rows(py, s.next_obs.into_flat(), n, w),
            outcome.into_pyarray(py),
            ret.into_pyarray(py),
            len.into_pyarray(py),
        ))
    }

    /// Steps the env `steps` times in Rust with the same actions each time, the Python
    /// interpreter out of the loop: the rate the binding is measured against (seconds).
    fn time_rust_steps(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        steps: usize,
    ) -> PyResult<f64> {
        let a = self.actions(&actions)?;
        let width = self.width;
        let mut guard = self.lock();
        let env = &mut *guard;
        Ok(py.detach(|| {
            let mut out = psac::env::StepBatch::empty(width);
            let t = std::time::Instant::now();
            for _ in 0..steps {
                env.step_into(a, &mut out);
            }
            t.elapsed().as_secs_f64()
        }))
    }

    /// `(env.step_size, env.max_episode_steps, q_min, q_max, distance_cap)`.
    fn limits(&self) -> (f64, usize, Vec<f64>, Vec<f64>, f64) {
        let c = &self.config;
        (
            c.env.step_size,
            c.env.max_episode_steps,
            c.robot.q_min.clone(),
            c.robot.q_max.clone(),
            c.env.distance_cap,
        )
    }
}

/// An exported policy (`psac export`): its mean action on observations.
#[pyclass(module = "psac._native")]
struct Policy {
    actor: HostActor,
    meta: Vec<(String, String)>,
}

#[pymethods]
impl Policy {
    /// Loads `path` (a `psac-actor-1` safetensors file).
    #[new]
    fn new(path: &str) -> PyResult<Policy> {
        let sac =
            psac::train::policy::load(Path::new(path), &Config::default()).map_err(train_error)?;
        let mut meta: Vec<(String, String)> =
            psac::train::policy::metadata(&sac).into_iter().collect();
        meta.sort();
        Ok(Policy {
            actor: HostActor::of(&sac),
            meta,
        })
    }

    /// Values per observation.
    #[getter]
    fn obs_width(&self) -> usize {
        self.actor.obs_width()
    }

    /// The observation it takes (`env.observation`).
    #[getter]
    fn observation(&self) -> &'static str {
        psac::model::Observation::of_width(self.actor.obs_width())
            .expect("a loaded policy's observation")
            .name()
    }

    /// The file's metadata that a loader needs, as pairs.
    #[getter]
    fn metadata(&self) -> Vec<(String, String)> {
        self.meta.clone()
    }

    /// The mean action `tanh(μ)` `[rows, 6]` of observations `[rows, w]`.
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let w = self.actor.obs_width();
        let allowed = format!("(rows, {w}) ({} observation)", self.observation());
        let flat = rows_of(&obs, "observations", None, w, &allowed)?;
        let rows_n = obs.shape()[0];
        let mut out = vec![0.0f32; rows_n * JOINTS];
        py.detach(|| self.actor.act_rows(flat, &mut out));
        Ok(rows(py, out, rows_n, JOINTS))
    }

    /// `(input_map [w, w], clearance (threshold, cap) or None, wire_range or None, layers
    /// [(W [in, out], b [out])])`: everything its ONNX graph is made of.
    #[allow(clippy::type_complexity)]
    fn parts<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyArray2<f32>>,
        Option<(f32, f32)>,
        Option<f32>,
        Vec<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>)>,
    ) {
        let w = self.actor.obs_width();
        let layers = self
            .actor
            .layers()
            .map(|(i, o, wt, b)| (rows(py, wt.to_vec(), i, o), b.to_vec().into_pyarray(py)))
            .collect();
        (
            rows(py, self.actor.input_map().to_vec(), w, w),
            self.actor.clearance(),
            self.actor.wire_range(),
            layers,
        )
    }
}

/// Plans one scenario: `request` is the JSON of `psac plan --serve`'s lines (start, goal,
/// wires, method; each optional), the answer its JSON (`"planned"`, `"waypoints"`, ...).
#[pyfunction]
#[pyo3(signature = (request, path=None, json=None, overrides=Vec::new(), policy=None))]
fn plan(
    py: Python<'_>,
    request: &str,
    path: Option<&str>,
    json: Option<&str>,
    overrides: Vec<String>,
    policy: Option<&str>,
) -> PyResult<String> {
    let config = load_config(path, json, &overrides)?;
    let planner: Planner =
        psac::plan::request::planner_for(&config, policy.map(Path::new)).map_err(train_error)?;
    let answer = py.detach(|| psac::plan::request::serve_line(&planner, request));
    if let Some(e) = answer.get("error").and_then(|e| e.as_str()) {
        return Err(value_error(e));
    }
    Ok(answer.to_string())
}

/// The resolved config of `path` / `json` / `overrides` as TOML (what a run saves).
#[pyfunction]
#[pyo3(signature = (path=None, json=None, overrides=Vec::new()))]
fn resolve_config(
    path: Option<&str>,
    json: Option<&str>,
    overrides: Vec<String>,
) -> PyResult<String> {
    Ok(load_config(path, json, &overrides)?.to_toml())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    psac::keep_freed_memory();
    m.add_class::<Env>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(resolve_config, m)?)?;
    m.add("OUTCOMES", outcome_names())?;
    m.add(
        "PROVENANCE",
        psac::files::provenance::Provenance::here("cpu")
            .json()
            .to_string(),
    )?;
    Ok(())
}
