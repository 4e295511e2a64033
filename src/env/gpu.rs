//! Launcher of `shaders/env.wgsl`: N environment instances stepping on the device, state
//! (observations, episode counters) resident there. CPU twin: [`crate::env::cpu::CpuEnv`].
//!
//! [`GpuEnv`] is the one device env: host actions and read-backs through [`VecEnv`] (tests,
//! rollouts, benches), and, opened with [`GpuEnv::with_learner`], the learner's view through
//! [`TensorEnv`], where burn's wgpu backend shares the device: actions go from the policy's
//! tensor to the env's actions buffer, and observations, rewards and terminal flags from the
//! env's buffers into fresh burn tensors, by `copy_buffer_to_buffer` in the same command
//! encoder as the env step (no host round trip). Episode statistics are summed on the device
//! and read back once per epoch.

use crate::env::tensor::{EpisodeStats, StepTensors, TensorEnv};
use crate::env::{EnvSetup, EnvState, Episode, Outcome, Rows, StepBatch, VecEnv};
use crate::error::InputError;
use crate::gpu::bridge::{wgpu_view, WgpuView};
use crate::gpu::GpuContext;
use crate::kernels::shader::KernelSource;
use crate::kernels::{AsKernel, ComputeKernel, GpuDhRow, GpuWire};
use crate::model::{RewardKind, JOINTS, MARGIN_GRADIENT, OBS, WIRE_VECTORS};
use burn::tensor::{DType, Device, Tensor};
use bytemuck::{Pod, Zeroable};

/// `EnvParams` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuEnvParams {
    /// DH table.
    pub dh: [GpuDhRow; JOINTS],
    /// Lower joint limits (6 of 8 used).
    pub q_min: [f32; 8],
    /// Upper joint limits.
    pub q_max: [f32; 8],
    /// Instances.
    pub n: u32,
    /// Episode limit.
    pub max_steps: u32,
    /// Scenarios (`EnvSetup::scenarios`).
    pub scenario_count: u32,
    /// `EnvSetup::scenario_stride`: how far an instance moves on after an episode (0: not).
    pub scenario_stride: u32,
    /// α_s.
    pub step_size: f32,
    /// Action clip.
    pub action_limit: f32,
    /// ε.
    pub success_tolerance: f32,
    /// Observation cap of distances.
    pub distance_cap: f32,
    /// R_suc.
    pub reward_success: f32,
    /// R_out.
    pub reward_out_of_range: f32,
    /// R_ob.
    pub reward_collision: f32,
    /// r⁻.
    pub reward_no_progress: f32,
    /// Guidance gain.
    pub guide_gain: f32,
    /// Guidance clip, low.
    pub guide_clip_min: f32,
    /// Guidance clip, high.
    pub guide_clip_max: f32,
    /// Values per observation (`EnvSetup::obs_width`: 30, 48 extended or 54 gradient).
    pub obs_width: u32,
    /// p of the proximity cost (0 = none).
    pub proximity_penalty: f32,
    /// c of the proximity cost (cm).
    pub proximity_range: f32,
    /// The safety shield's margin (cm; 0 = off).
    pub shield_margin: f32,
    /// Padding.
    pub _pad1: u32,
}

/// `EnvScenario` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuEnvScenario {
    /// q_s.
    pub start: [f32; JOINTS],
    /// q_g.
    pub goal: [f32; JOINTS],
    /// Capped per-link distances at q_s (float64 on the host).
    pub start_distance: [f32; JOINTS],
    /// The extended observation's capped wire vectors at q_s (float64 on the host; zero with
    /// the paper's observation).
    pub start_vectors: [f32; WIRE_VECTORS],
    /// The gradient observation's margin gradient at q_s (float64 on the host; zero with the
    /// others).
    pub start_gradient: [f32; MARGIN_GRADIENT],
    /// First wire.
    pub wire_offset: u32,
    /// Wires.
    pub wire_count: u32,
}

/// `EpisodeState` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuEpisodeState {
    /// Steps so far.
    pub steps: u32,
    /// Return so far.
    pub ret: f32,
}

/// `StepOut` of shaders/env.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GpuStepOut {
    /// Reward.
    pub reward: f32,
    /// `RewardKind::code`.
    pub kind: u32,
    /// 1 when terminated.
    pub terminated: u32,
    /// 1 when truncated.
    pub truncated: u32,
    /// The episode's return including this step.
    pub episode_return: f32,
    /// The episode's length including this step.
    pub episode_length: u32,
    /// 1.0 when terminated, else 0.0.
    pub terminal: f32,
    /// [`Outcome::ONGOING_CODE`] while the episode goes on, else [`Outcome::code`].
    pub outcome: f32,
}

impl GpuStepOut {
    /// 32-bit words of one `StepOut`: the columns of the step-out buffer seen as `[N, WORDS]`.
    pub const WORDS: usize = std::mem::size_of::<GpuStepOut>() / 4;
    /// Column of `reward`.
    pub const REWARD: usize = std::mem::offset_of!(GpuStepOut, reward) / 4;
    /// Column of `episode_return`.
    pub const EPISODE_RETURN: usize = std::mem::offset_of!(GpuStepOut, episode_return) / 4;
    /// Column of `terminal`.
    pub const TERMINAL: usize = std::mem::offset_of!(GpuStepOut, terminal) / 4;
    /// Column of `outcome`.
    pub const OUTCOME: usize = std::mem::offset_of!(GpuStepOut, outcome) / 4;

    /// How the episode ended at this step, if it did.
    pub fn ended(&self) -> Option<Outcome> {
        Outcome::ALL.into_iter().find(|o| o.code() == self.outcome)
    }
}

/// Environment instances on the device.
pub struct GpuEnv<'a> {
    ctx: &'a GpuContext,
    kernel: ComputeKernel,
    setup: EnvSetup,
    bind_group: wgpu::BindGroup,
    actions: wgpu::Buffer,
    obs: wgpu::Buffer,
    episodes: wgpu::Buffer,
    next_obs: wgpu::Buffer,
    /// The scenario of each instance's episode in flight (`[N]` u32).
    scenario: wgpu::Buffer,
    step_out: wgpu::Buffer,
    _keep: Vec<wgpu::Buffer>,
    /// The learner's side, when opened with [`GpuEnv::with_learner`].
    learner: Option<Learner>,
}

/// What the tensor view needs: the learner's burn device (on this env's wgpu device) and the
/// per-instance episode sums `[N, 6]`: episodes, success, collision, out of range, time-out
/// counts and returns, reduced per member at read time.
struct Learner {
    device: Device,
    stats: Tensor<2>,
}

/// Columns of [`Learner::stats`].
const STATS: usize = 6;

fn pad8(v: &[f64; JOINTS]) -> [f32; 8] {
    std::array::from_fn(|j| if j < JOINTS { v[j] as f32 } else { 0.0 })
}

impl<'a> GpuEnv<'a> {
    /// Uploads the scenarios and puts every instance at its start. Fails when the instances do
    /// not fit one storage binding of this device.
    pub fn new(ctx: &'a GpuContext, setup: EnvSetup) -> Result<GpuEnv<'a>, InputError> {
        if setup.start_noise != 0.0 {
            return Err(InputError::new(
                "env.start_noise",
                setup.start_noise,
                "the device env starts every episode at the exact start; use 0 there, or the CPU \
                 env (--device cpu) for noisy starts",
            ));
        }
        let r = &setup.reward;
        let n = setup.num_envs();
        let width = setup.obs_width();
        let per_instance = (width * 4) as u64;
        if n as u64 * per_instance > ctx.max_binding() {
            return Err(InputError::new(
                "env.num_envs",
                n,
                format!(
                    "the observations need {} bytes, more than this device's {}-byte storage \
                     binding; at most {} instances fit",
                    n as u64 * per_instance,
                    ctx.max_binding(),
                    ctx.max_binding() / per_instance
                ),
            ));
        }
        let params = GpuEnvParams {
            dh: GpuDhRow::table(&r.robot),
            q_min: pad8(&r.q_min),
            q_max: pad8(&r.q_max),
            n: n as u32,
            max_steps: setup.max_steps,
            scenario_count: setup.scenarios.len() as u32,
            scenario_stride: setup.scenario_stride,
            step_size: setup.step_size as f32,
            action_limit: setup.action_limit as f32,
            success_tolerance: r.success_tolerance as f32,
            distance_cap: setup.distance_cap as f32,
            reward_success: r.reward_success as f32,
            reward_out_of_range: r.reward_out_of_range as f32,
            reward_collision: r.reward_collision as f32,
            reward_no_progress: r.reward_no_progress as f32,
            guide_gain: r.guide_gain as f32,
            guide_clip_min: r.guide_clip_min as f32,
            guide_clip_max: r.guide_clip_max as f32,
            obs_width: width as u32,
            proximity_penalty: r.proximity_penalty as f32,
            proximity_range: r.proximity_range as f32,
            shield_margin: setup.shield_margin as f32,
            _pad1: 0,
        };
        let mut wires = Vec::new();
        let scenarios: Vec<GpuEnvScenario> = setup
            .scenarios
            .iter()
            .map(|s| {
                let offset = wires.len() as u32;
                wires.extend(
                    s.wires
                        .iter()
                        .map(|w| GpuWire::new(w, r.link_radius, r.safety_margin)),
                );
                // The twin's first observation gives the start's distances and (extended) vectors
                // and (gradient) margin gradient; those it does not observe are 0.
                let first = setup.reset_obs(s);
                let value = |k: usize| first.get(k).map_or(0.0, |&x| x as f32);
                GpuEnvScenario {
                    start: s.start.map(|x| x as f32),
                    goal: s.goal.map(|x| x as f32),
                    start_distance: std::array::from_fn(|j| value(3 * JOINTS + j)),
                    start_vectors: std::array::from_fn(|k| value(OBS + k)),
                    start_gradient: std::array::from_fn(|j| value(OBS + WIRE_VECTORS + j)),
                    wire_offset: offset,
                    wire_count: s.wires.len() as u32,
                }
            })
            .collect();
        let kernel = ComputeKernel::new(ctx, KernelSource::Env);
        let uniform = ctx.uniform_from("env params", &params);
        let sc = ctx.storage_from("env scenarios", &scenarios);
        let wire_buf = ctx.storage_from("env wires", &wires);
        // The scenario of each instance's episode in flight, moved on by the kernel (written
        // by `reset`).
        let scenario = ctx.poisoned_output("env scenario", n);
        let actions = ctx.poisoned_output("env actions", n * JOINTS);
        let obs = ctx.poisoned_output("env obs", n * width);
        let episodes = ctx.poisoned_output("env episodes", n * 2);
        let next_obs = ctx.poisoned_output("env next obs", n * width);
        let step_out =
            ctx.poisoned_output("env step out", n * std::mem::size_of::<GpuStepOut>() / 4);
        let bind_group = kernel.bind(
            ctx,
            &[
                &uniform, &sc, &wire_buf, &scenario, &actions, &obs, &episodes, &next_obs,
                &step_out,
            ],
        );
        let mut env = GpuEnv {
            ctx,
            kernel,
            setup,
            bind_group,
            actions,
            obs,
            episodes,
            next_obs,
            step_out,
            scenario,
            _keep: vec![uniform, sc, wire_buf],
            learner: None,
        };
        env.reset();
        Ok(env)
    }

    /// The env on `ctx` for a learner on `device` (`ctx`'s burn device), seen through
    /// [`TensorEnv`].
    pub fn with_learner(
        ctx: &'a GpuContext,
        setup: EnvSetup,
        device: &Device,
    ) -> Result<GpuEnv<'a>, InputError> {
        let n = setup.num_envs();
        let mut env = GpuEnv::new(ctx, setup)?;
        env.learner = Some(Learner {
            device: device.clone(),
            stats: Tensor::zeros([n, STATS], device),
        });
        Ok(env)
    }

    fn learner(&mut self) -> &mut Learner {
        self.learner
            .as_mut()
            .expect("the tensor view of GpuEnv needs GpuEnv::with_learner")
    }

    /// A fresh `[n, c]` tensor on the learner's device filled from `src` (bytes from offset 0)
    /// by the encoder.
    fn copy_in(
        &mut self,
        enc: &mut wgpu::CommandEncoder,
        src: Buffer,
        c: usize,
        keep: &mut Vec<WgpuView>,
    ) -> Tensor<2> {
        let n = self.setup.num_envs();
        let t = Tensor::<2>::empty([n, c], (&self.learner().device, DType::F32));
        let v = wgpu_view(&t).expect("a tensor on the learner's wgpu device");
        let src = match src {
            Buffer::Obs => &self.obs,
            Buffer::NextObs => &self.next_obs,
            Buffer::StepOut => &self.step_out,
        };
        enc.copy_buffer_to_buffer(src, 0, &v.buffer, v.offset, v.size);
        keep.push(v);
        t
    }

    /// Uploads host actions for the next step.
    pub fn write_actions(&self, actions: &[[f32; JOINTS]]) {
        assert_eq!(
            actions.len(),
            self.setup.num_envs(),
            "one action per instance"
        );
        self.ctx
            .queue
            .write_buffer(&self.actions, 0, bytemuck::cast_slice(actions));
    }

    /// Records one step of every instance (actions from the actions buffer).
    pub fn encode_step(&self, enc: &mut wgpu::CommandEncoder) {
        self.kernel
            .encode(enc, &self.bind_group, self.setup.num_envs() as u32);
    }

    /// Submits `steps` steps with the actions already on the device (no read-back).
    pub fn step_resident(&self, steps: usize) -> wgpu::SubmissionIndex {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        for _ in 0..steps {
            self.encode_step(&mut enc);
        }
        self.ctx.queue.submit([enc.finish()])
    }
}

/// The env's buffers a tensor is copied from.
#[derive(Clone, Copy)]
enum Buffer {
    Obs,
    NextObs,
    StepOut,
}

impl AsKernel for GpuEnv<'_> {
    fn kernel(&self) -> &ComputeKernel {
        &self.kernel
    }
}

impl VecEnv for GpuEnv<'_> {
    fn num_envs(&self) -> usize {
        self.setup.num_envs()
    }

    fn reset(&mut self) {
        let s = &self.setup;
        let obs: Vec<f32> = s
            .scenario_of
            .iter()
            .flat_map(|&k| s.reset_obs(&s.scenarios[k as usize]))
            .map(|x| x as f32)
            .collect();
        self.ctx
            .queue
            .write_buffer(&self.obs, 0, bytemuck::cast_slice(&obs));
        let zero = vec![GpuEpisodeState { steps: 0, ret: 0.0 }; s.num_envs()];
        self.ctx
            .queue
            .write_buffer(&self.episodes, 0, bytemuck::cast_slice(&zero));
        self.ctx
            .queue
            .write_buffer(&self.scenario, 0, bytemuck::cast_slice(&s.scenario_of));
    }

    fn observations(&mut self) -> Rows<f32> {
        let w = self.setup.obs_width();
        Rows::from_flat(
            w,
            self.ctx
                .read_back(&self.obs, (self.setup.num_envs() * w * 4) as u64),
        )
    }

    fn obs_width(&self) -> usize {
        self.setup.obs_width()
    }

    fn step(&mut self, actions: &[[f32; JOINTS]]) -> StepBatch {
        self.write_actions(actions);
        self.step_resident(1);
        let n = self.setup.num_envs();
        let w = self.setup.obs_width();
        let obs_bytes = (n * w * 4) as u64;
        let out_bytes = (n * std::mem::size_of::<GpuStepOut>()) as u64;
        // One copy, one wait for all three.
        let words: Vec<Vec<u32>> = self.ctx.read_back_many(&[
            (&self.next_obs, obs_bytes),
            (&self.step_out, out_bytes),
            (&self.obs, obs_bytes),
        ]);
        let next_obs = Rows::from_flat(w, bytemuck::cast_slice::<u32, f32>(&words[0]).to_vec());
        let out: Vec<GpuStepOut> = bytemuck::cast_slice(&words[1]).to_vec();
        let obs = Rows::from_flat(w, bytemuck::cast_slice::<u32, f32>(&words[2]).to_vec());
        let kind: Vec<RewardKind> = out
            .iter()
            .map(|o| {
                RewardKind::from_code(o.kind)
                    .unwrap_or_else(|| panic!("env kernel wrote kind {:#x}", o.kind))
            })
            .collect();
        let ended = |o: &GpuStepOut| {
            let done = o.terminated == 1 || o.truncated == 1;
            let outcome = o.ended();
            assert_eq!(
                done,
                outcome.is_some(),
                "env kernel wrote outcome {} (terminated {}, truncated {})",
                o.outcome,
                o.terminated,
                o.truncated
            );
            outcome
        };
        StepBatch {
            next_obs,
            obs,
            reward: out.iter().map(|o| o.reward).collect(),
            terminated: out.iter().map(|o| o.terminated == 1).collect(),
            truncated: out.iter().map(|o| o.truncated == 1).collect(),
            episode: out
                .iter()
                .map(|o| {
                    ended(o).map(|outcome| Episode {
                        ret: o.episode_return,
                        length: o.episode_length,
                        outcome,
                    })
                })
                .collect(),
            kind,
        }
    }

    fn backend(&self) -> String {
        self.ctx.summary.to_string()
    }

    fn save_state(&mut self) -> EnvState {
        let n = self.setup.num_envs();
        let words = self.ctx.read_back_many::<u32>(&[
            (&self.obs, (n * self.setup.obs_width() * 4) as u64),
            (&self.episodes, (n * 8) as u64),
            (&self.scenario, (n * 4) as u64),
        ]);
        let obs: &[f32] = bytemuck::cast_slice(&words[0]);
        let ep: &[GpuEpisodeState] = bytemuck::cast_slice(&words[1]);
        EnvState {
            obs: obs.iter().map(|&x| x as f64).collect(),
            steps: ep.iter().map(|e| e.steps).collect(),
            returns: ep.iter().map(|e| e.ret as f64).collect(),
            episodes: Vec::new(),
            demo_started: Vec::new(),
            scenarios: words[2].clone(),
        }
    }

    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError> {
        state.check(self.setup.num_envs(), self.setup.observation)?;
        let scenario = state.scenarios_or(&self.setup)?;
        let obs: Vec<f32> = state.obs.iter().map(|&x| x as f32).collect();
        let ep: Vec<GpuEpisodeState> = state
            .steps
            .iter()
            .zip(&state.returns)
            .map(|(&steps, &ret)| GpuEpisodeState {
                steps,
                ret: ret as f32,
            })
            .collect();
        self.ctx
            .queue
            .write_buffer(&self.obs, 0, bytemuck::cast_slice(&obs));
        self.ctx
            .queue
            .write_buffer(&self.episodes, 0, bytemuck::cast_slice(&ep));
        self.ctx
            .queue
            .write_buffer(&self.scenario, 0, bytemuck::cast_slice(&scenario));
        Ok(())
    }
}

impl TensorEnv for GpuEnv<'_> {
    fn num_envs(&self) -> usize {
        self.setup.num_envs()
    }

    fn observations(&mut self) -> Tensor<2> {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let mut keep = Vec::new();
        let w = self.setup.obs_width();
        let obs = self.copy_in(&mut enc, Buffer::Obs, w, &mut keep);
        self.ctx.queue.submit([enc.finish()]);
        drop(keep);
        obs
    }

    fn obs_width(&self) -> usize {
        self.setup.obs_width()
    }

    fn step(&mut self, actions: Tensor<2>) -> StepTensors {
        let n = self.setup.num_envs();
        let act = wgpu_view(&actions).expect("actions on the learner's wgpu device");
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(
            &act.buffer,
            act.offset,
            &self.actions,
            0,
            (n * JOINTS * 4) as u64,
        );
        self.encode_step(&mut enc);
        let mut keep = vec![act];
        let w = self.setup.obs_width();
        let next_obs = self.copy_in(&mut enc, Buffer::NextObs, w, &mut keep);
        let obs = self.copy_in(&mut enc, Buffer::Obs, w, &mut keep);
        let out = self.copy_in(&mut enc, Buffer::StepOut, GpuStepOut::WORDS, &mut keep);
        self.ctx.queue.submit([enc.finish()]);
        drop(keep);
        // The float columns of StepOut.
        let col = |j: usize| out.clone().slice([0..n, j..j + 1]);
        let outcome_col = col(GpuStepOut::OUTCOME);
        let ended = outcome_col
            .clone()
            .greater_elem(Outcome::ONGOING_CODE)
            .float();
        let is = |o: Outcome| outcome_col.clone().equal_elem(o.code()).float();
        let mut sums = vec![ended.clone()];
        sums.extend(Outcome::ALL.map(is));
        sums.push(col(GpuStepOut::EPISODE_RETURN) * ended);
        let learner = self.learner();
        learner.stats = learner.stats.clone() + Tensor::cat(sums, 1);
        StepTensors {
            obs,
            next_obs,
            reward: col(GpuStepOut::REWARD),
            terminated: col(GpuStepOut::TERMINAL),
        }
    }

    fn take_episode_stats(&mut self, members: usize) -> Vec<EpisodeStats> {
        let n = self.setup.num_envs();
        let per = n / members;
        let learner = self.learner();
        let sums = learner
            .stats
            .clone()
            .reshape([members, per, STATS])
            .sum_dim(1)
            .reshape([members, STATS]);
        let v: Vec<f32> = sums.into_data().try_into_vec().expect("float32");
        learner.stats = Tensor::zeros([n, STATS], &learner.device);
        v.chunks_exact(STATS)
            .map(|r| {
                let mut s = EpisodeStats {
                    episodes: r[0] as u64,
                    return_sum: r[STATS - 1] as f64,
                    ..EpisodeStats::default()
                };
                for (k, o) in Outcome::ALL.into_iter().enumerate() {
                    *s.count_of(o) = r[1 + k] as u64;
                }
                s
            })
            .collect()
    }

    fn save_state(&mut self) -> EnvState {
        VecEnv::save_state(self)
    }

    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError> {
        VecEnv::restore_state(self, state)
    }

    fn backend(&self) -> String {
        format!("env and learner on {} (one wgpu device)", self.ctx.summary)
    }
}
