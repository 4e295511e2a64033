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

mod params;
mod tensor;

pub use params::{scenarios_of, GpuEnvParams, GpuEnvScenario, GpuEpisodeState, GpuStepOut};

use crate::env::tensor::{EpisodeStats, StepTensors, TensorEnv};
use crate::env::{EnvSetup, EnvState, Episode, Outcome, Rows, StepBatch, VecEnv};
use crate::error::InputError;
use crate::gpu::bridge::{wgpu_view, WgpuView};
use crate::gpu::GpuContext;
use crate::kernels::shader::KernelSource;
use crate::kernels::{AsKernel, ComputeKernel};
use crate::model::{RewardKind, JOINTS};
use burn::tensor::{DType, Device, Tensor};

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
        let params = GpuEnvParams::of(&setup);
        let (scenarios, wires) = scenarios_of(&setup);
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
