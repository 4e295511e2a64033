//! `psac bench sac`: SAC agent-updates/s at the config's sizes for K batched members, on burn
//! flex and on the adapter; with `--peer`, the CPU learner beside the PyTorch peer
//! (`benches/peers/sac_torch.py`, a CleanRL-style update at the same sizes) run in the same
//! invocation with the same number of threads.

use burn::tensor::Device;
use psac::config::Config;
use psac::gpu::GpuContext;
pub use psac::sac::bench_learner;
use serde::Serialize;
use std::time::Instant;

/// One row of `psac bench sac`.
#[derive(Debug, Clone, Serialize)]
pub struct SacRow {
    /// Where the learner ran.
    pub backend: String,
    /// Members updated together.
    pub k: usize,
    /// Median wall time of one batched update (s), results on the host.
    pub update_s: f64,
    /// Aggregate agent-updates/s (k / update_s).
    pub agent_updates_per_s: f64,
    /// Over the same backend's K = 1 rate.
    pub over_k1: f64,
    /// Aggregate agent-updates/s when only the last of a run of updates is read back, as a
    /// loop that reads its statistics once an epoch does: on a GPU the updates then queue
    /// behind one another instead of waiting for each read-back (on flex, the same work).
    pub pipelined_agent_updates_per_s: f64,
}

/// Updates per pipelined run (statistics read back once, after the last).
const PIPELINED: usize = 10;

/// `psac bench sac`: SAC updates/s at the config's sizes (batch, hidden) for each K.
#[derive(Debug, Clone, Serialize)]
pub struct SacBench {
    /// The adapter, when one was measured.
    pub adapter: Option<String>,
    /// Its backend, type, limits, subgroup sizes and features.
    pub adapter_details: Option<psac::gpu::AdapterSummary>,
    /// Whether this build has burn's autotune (the `autotune` cargo feature).
    pub autotune: bool,
    /// Minibatch size.
    pub batch_size: usize,
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Rows: every K on the CPU backend, then on the adapter.
    pub learners: Vec<SacRow>,
    /// The CPU learner beside the PyTorch peer (`--peer`).
    pub peer: Option<PeerBench>,
}

/// Median time of `reps` runs of `f` after `warm` warm-up runs.
fn median_time(warm: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..warm {
        f();
    }
    median(
        (0..reps)
            .map(|_| {
                let s = Instant::now();
                f();
                s.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// Times batched SAC updates (random data on the device, statistics read back each update, as
/// a training loop's synchronisation point) on flex and, if given, on `ctx`'s adapter.
pub fn bench_sac(
    config: &Config,
    ks: &[usize],
    ctx: Option<&GpuContext>,
    reps: usize,
) -> Result<SacBench, String> {
    let b = config.sac.batch_size;
    let mut learners = Vec::new();
    // flex first, then the adapter: burn's wgpu device is opened only once the CPU rows are
    // done (from then on cubecl's device-server threads wake every 150 µs, a tax on the CPU).
    for gpu in [false, true] {
        let (name, d) = match (gpu, ctx) {
            (false, _) => ("cpu (burn flex)".to_string(), Device::flex()),
            (true, Some(c)) => (format!("{} (burn wgpu)", c.summary), c.burn_device()?),
            (true, None) => break,
        };
        let d = &d;
        let mut k1 = f64::NAN;
        for &k in ks {
            let (mut sac, batch, noise) = bench_learner(config, k, b, d);
            // The first few tens of updates are slower (the allocator's arenas fill, caches
            // warm): about WARMUP member-updates untimed. Large K are slow on a CPU or a
            // software adapter: one warm-up, fewer repetitions.
            let (warm, reps) = if k >= 32 {
                (1, 1)
            } else {
                ((WARMUP / k).max(2), reps)
            };
            let t = median_time(warm, reps.max(1), || {
                let _ = sac.update(&batch, &noise).into_data();
            });
            let rate = k as f64 / t;
            if k == ks[0] {
                k1 = rate / k as f64;
            }
            let run = if k >= 32 { 2 } else { PIPELINED };
            let tp = median_time(0, reps.max(1), || {
                let mut last = None;
                for _ in 0..run {
                    last = Some(sac.update(&batch, &noise));
                }
                let _ = last.expect("a run of updates").into_data();
            });
            learners.push(SacRow {
                backend: name.clone(),
                k,
                update_s: t,
                agent_updates_per_s: rate,
                over_k1: rate / k1,
                pipelined_agent_updates_per_s: (k * run) as f64 / tp,
            });
        }
    }
    Ok(SacBench {
        adapter: ctx.map(|c| c.summary.to_string()),
        adapter_details: ctx.map(|c| c.summary.clone()),
        autotune: cfg!(feature = "autotune"),
        batch_size: b,
        hidden: config.sac.hidden.clone(),
        learners,
        peer: None,
    })
}

impl SacBench {
    /// As a text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "SAC updates at batch {} and hidden {:?} (median of repeated updates; statistics read back each update, or once per {PIPELINED} when pipelined)\n{:<48} {:>5} {:>12} {:>20} {:>8} {:>14}\n",
            self.batch_size, self.hidden, "backend", "K", "update (ms)", "agent-updates/s", "vs K=1", "pipelined"
        );
        for r in &self.learners {
            s += &format!(
                "{:<48} {:>5} {:>12.2} {:>20.1} {:>8.2} {:>14.1}\n",
                r.backend,
                r.k,
                1e3 * r.update_s,
                r.agent_updates_per_s,
                r.over_k1,
                r.pipelined_agent_updates_per_s
            );
        }
        if let Some(p) = &self.peer {
            s += "\n";
            s += &p.table();
        }
        s
    }
}

/// The PyTorch peer, embedded so that `psac bench --peer` works from any directory.
pub const TORCH_PEER: &str = include_str!("../../../benches/peers/sac_torch.py");

/// One batch size of `--peer`: psac's CPU learner (K = 1) beside the PyTorch peer.
#[derive(Debug, Clone, Serialize)]
pub struct PeerRow {
    /// Minibatch size.
    pub batch: usize,
    /// psac's agent-updates/s on burn flex (K = 1, statistics read back each update): the
    /// median round.
    pub psac_updates_per_s: f64,
    /// The peer's updates/s (the median round), when it ran.
    pub peer_updates_per_s: Option<f64>,
    /// psac over the peer: the median of the rounds' ratios.
    pub psac_over_peer: Option<f64>,
    /// psac's rate in each round.
    pub psac_rounds: Vec<f64>,
    /// The peer's rate in each round (empty when it did not run).
    pub peer_rounds: Vec<f64>,
}

/// `--peer`: the CPU learner beside the PyTorch peer, same sizes, same threads, one invocation.
#[derive(Debug, Clone, Serialize)]
pub struct PeerBench {
    /// The peer ("PyTorch 2.x on cpu"), or `None` when no python with torch was found.
    pub peer: Option<String>,
    /// Why the peer did not run, and how to get it.
    pub note: Option<String>,
    /// Threads on both sides: the learner's parts ([`psac::sac::MAX_PARTS`], one thread
    /// each) and `torch.set_num_threads`.
    pub threads: usize,
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Timed updates per round (after a warm-up); psac's and the peer's rounds alternate.
    pub updates: usize,
    /// One row per batch size.
    pub rows: Vec<PeerRow>,
}

/// The python that runs the peer: `PSAC_PYTHON`, else `python3`.
fn peer_python() -> String {
    std::env::var("PSAC_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// The peer in `--serve` mode for one batch size: started and warmed up once, then timed
/// round by round on request, so that its rounds interleave with psac's.
struct Peer {
    child: std::process::Child,
    stdin: Option<std::process::ChildStdin>,
    lines: std::io::Lines<std::io::BufReader<std::process::ChildStdout>>,
    /// "PyTorch 2.x on cpu (2 threads)".
    label: String,
}

impl Peer {
    /// Starts the peer script and waits for its ready line.
    fn start(
        script: &std::path::Path,
        batch: usize,
        hidden: &[usize],
        threads: usize,
    ) -> Result<Peer, String> {
        use std::io::BufRead;
        use std::process::{Command, Stdio};
        let hidden: Vec<String> = hidden.iter().map(|h| h.to_string()).collect();
        let mut child = Command::new(peer_python())
            .arg(script)
            .args(["--serve", "--batch", &batch.to_string()])
            .args(["--hidden", &hidden.join(",")])
            .args(["--threads", &threads.to_string()])
            .args(["--warmup", &WARMUP.to_string()])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("could not start {}: {e}", peer_python()))?;
        let stdin = child.stdin.take();
        let lines = std::io::BufReader::new(child.stdout.take().expect("piped")).lines();
        let mut peer = Peer {
            child,
            stdin,
            lines,
            label: String::new(),
        };
        let ready = peer.answer()?;
        peer.label = format!(
            "PyTorch {} on {} ({} threads)",
            ready["torch"].as_str().unwrap_or("?"),
            ready["device"].as_str().unwrap_or("?"),
            ready["threads"]
        );
        Ok(peer)
    }

    /// The next JSON line, or why there is none (the peer's last line on stderr).
    fn answer(&mut self) -> Result<serde_json::Value, String> {
        match self.lines.next() {
            Some(Ok(line)) => serde_json::from_str(&line)
                .map_err(|e| format!("the peer printed {line:?}, not a JSON line: {e}")),
            _ => {
                let _ = self.child.kill();
                let mut err = String::new();
                if let Some(mut e) = self.child.stderr.take() {
                    use std::io::Read;
                    let _ = e.read_to_string(&mut err);
                }
                Err(err.lines().last().unwrap_or("it exited").to_string())
            }
        }
    }

    /// Times `updates` updates of the peer: its updates/s.
    fn round(&mut self, updates: usize) -> Result<f64, String> {
        use std::io::Write;
        let stdin = self.stdin.as_mut().ok_or("the peer's input is closed")?;
        writeln!(stdin, "{updates}")
            .and_then(|_| stdin.flush())
            .map_err(|e| format!("could not talk to the peer: {e}"))?;
        self.answer()?["updates_per_s"]
            .as_f64()
            .ok_or_else(|| "the peer's answer has no updates_per_s".to_string())
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        // End of input ends the peer.
        self.stdin = None;
        let _ = self.child.wait();
    }
}

/// Untimed updates before the timed ones, on both sides (the allocator's arenas and the
/// caches settle over the first few tens).
const WARMUP: usize = 30;

/// Timed rounds on both sides, alternating psac's and the peer's.
const ROUNDS: usize = 3;

/// The pause before each timed round.
const SETTLE: std::time::Duration = std::time::Duration::from_millis(500);

/// The median of `v` (odd lengths; the upper middle otherwise).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `--peer`: for each batch size, `ROUNDS` rounds of `updates` updates of psac's CPU
/// learner (K = 1, statistics read back after each update, as the peer reads its loss) and of
/// the PyTorch peer (when a python with torch is found), alternating, after `WARMUP`
/// untimed updates on both sides, with the same number of threads. Each rate is the
/// median round; the ratio is the median of the rounds' ratios (each pair ran back to back,
/// so a machine that drifts between rounds does not tilt it).
pub fn bench_peer(config: &Config, batches: &[usize], updates: usize) -> PeerBench {
    // psac's update runs its parts on one thread each: the peer gets as many.
    let threads = psac::sac::MAX_PARTS;
    let hidden = config.sac.hidden.clone();
    let script = std::env::temp_dir().join(format!("psac-sac-torch-{}.py", std::process::id()));
    let mut note = std::fs::write(&script, TORCH_PEER).err().map(|e| {
        format!(
            "could not write the peer script to {}: {e}",
            script.display()
        )
    });
    let failed = |e: String| {
        format!(
            "the PyTorch peer did not run with `{}` ({e}); install it with `pip install torch` \
             or point PSAC_PYTHON at a python that has torch. psac is measured alone.",
            peer_python()
        )
    };
    let mut label = None;
    let mut rows = Vec::new();
    for &batch in batches {
        let (mut sac, data, noise) = bench_learner(config, 1, batch, &Device::flex());
        for _ in 0..WARMUP {
            let _ = sac.update(&data, &noise).into_data();
        }
        let mut peer = match note {
            None => Peer::start(&script, batch, &hidden, threads)
                .map_err(|e| note = Some(failed(e)))
                .ok(),
            Some(_) => None,
        };
        let (mut ours, mut theirs) = (Vec::new(), Vec::new());
        for _ in 0..ROUNDS {
            // The other side's idle threads may still spin for a while after its round
            // (OpenMP's and rayon's wait policies): each round starts after a pause.
            std::thread::sleep(SETTLE);
            let start = Instant::now();
            for _ in 0..updates {
                let _ = sac.update(&data, &noise).into_data();
            }
            ours.push(updates as f64 / start.elapsed().as_secs_f64());
            if let Some(p) = peer.as_mut() {
                std::thread::sleep(SETTLE);
                match p.round(updates) {
                    Ok(r) => theirs.push(r),
                    Err(e) => {
                        note = Some(failed(e));
                        peer = None;
                    }
                }
            }
        }
        let done = peer.is_some();
        if let Some(p) = peer {
            label = Some(p.label.clone());
        }
        let ratios: Vec<f64> = ours.iter().zip(&theirs).map(|(a, b)| a / b).collect();
        rows.push(PeerRow {
            batch,
            psac_updates_per_s: median(ours.clone()),
            peer_updates_per_s: done.then(|| median(theirs.clone())),
            psac_over_peer: done.then(|| median(ratios)),
            psac_rounds: ours,
            peer_rounds: if done { theirs } else { Vec::new() },
        });
    }
    let _ = std::fs::remove_file(&script);
    PeerBench {
        peer: label,
        note,
        threads,
        hidden,
        updates,
        rows,
    }
}

impl PeerBench {
    /// As a text table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "CPU learner beside the PyTorch peer (CleanRL-style SAC update, hidden {:?}, {} threads each, median of {ROUNDS} alternating rounds of {} updates)\n",
            self.hidden, self.threads, self.updates
        );
        if let Some(p) = &self.peer {
            s += &format!("peer: {p}\n");
        }
        s += &format!(
            "{:>6} {:>22} {:>22} {:>14}\n",
            "batch", "psac (flex) updates/s", "PyTorch updates/s", "psac/PyTorch"
        );
        let opt = |v: Option<f64>, p: usize| v.map_or("-".into(), |x| format!("{x:.p$}"));
        for r in &self.rows {
            s += &format!(
                "{:>6} {:>22.1} {:>22} {:>14}\n",
                r.batch,
                r.psac_updates_per_s,
                opt(r.peer_updates_per_s, 1),
                opt(r.psac_over_peer, 2)
            );
        }
        if let Some(n) = &self.note {
            s += &format!("note: {n}\n");
        }
        s
    }
}
