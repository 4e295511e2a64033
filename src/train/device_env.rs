//! The device environment as the learner sees it: `shaders/env.wgsl` and burn's wgpu backend
//! on one wgpu device. Actions go from the policy's tensor to the env's actions buffer, and
//! observations, rewards and terminal flags from the env's buffers into fresh burn tensors, by
//! `copy_buffer_to_buffer` in the same command encoder as the env step: no host round trip.
//! Episode statistics are summed on the device and read back once per epoch.

use super::tensor_env::{EpisodeStats, StepTensors, TensorEnv};
use crate::env::{EnvSetup, EnvState, VecEnv, OBS};
use crate::gpu::GpuContext;
use crate::kernels::env::{outcome, GpuEnv, GpuStepOut};
use crate::model::JOINTS;
use burn::backend::wgpu::{CubeBackend, CubeTensor};
use burn::backend::Cube;
use burn::cubecl::wgpu::{AutoCompiler, WgpuServer};
use burn::tensor::{DType, Device, Tensor};

/// Words of one `StepOut`.
const STEP_OUT_WORDS: usize = std::mem::size_of::<GpuStepOut>() / 4;

/// A burn tensor's storage as a wgpu buffer range. Keep it alive until the work that uses
/// the range has been submitted (it pins the range and holds the tensor).
pub struct WgpuView {
    /// The buffer (a pool page: only `[offset, offset + size)` belongs to the tensor).
    pub buffer: wgpu::Buffer,
    /// Byte offset of the tensor.
    pub offset: u64,
    /// Bytes of the tensor.
    pub size: u64,
    _pin: Box<dyn std::any::Any>,
    _tensor: CubeTensor,
}

/// The wgpu buffer behind a contiguous float32 tensor on a burn wgpu device, after burn's
/// pending work on it has been submitted. `None` when the tensor lives elsewhere.
pub fn wgpu_view(t: &Tensor<2>) -> Option<WgpuView> {
    let [n, c] = t.dims();
    let fusion = t
        .clone()
        .without_autodiff()
        .try_into_primitive::<Cube>()
        .ok()?;
    let client = fusion.client.clone();
    let cube: CubeTensor = client.resolve_tensor_float::<CubeBackend>(fusion);
    if cube.dtype != DType::F32 || !cube.is_contiguous() {
        return None;
    }
    let managed = cube
        .client
        .get_resource::<WgpuServer<AutoCompiler>>(cube.handle.clone())
        .ok()?;
    cube.client.flush().ok()?;
    let r = managed.resource();
    let (buffer, offset) = (r.buffer.clone(), r.offset);
    Some(WgpuView {
        buffer,
        offset,
        size: (n * c * 4) as u64,
        _pin: Box::new(managed),
        _tensor: cube,
    })
}

/// burn's device on `ctx`.
pub fn burn_device(ctx: &GpuContext) -> Result<Device, String> {
    ctx.burn_device()
}

/// The env kernels feeding a learner on the same wgpu device.
pub struct DeviceEnv<'a> {
    ctx: &'a GpuContext,
    env: GpuEnv<'a>,
    device: Device,
    /// Per instance `[N, 5]` sums: episodes, success, collision, out of range, time-out
    /// counts and returns are reduced per member at read time.
    stats: Tensor<2>,
}

impl<'a> DeviceEnv<'a> {
    /// The env on `ctx` for a learner on `device` (which must be `ctx`'s burn device).
    pub fn new(
        ctx: &'a GpuContext,
        setup: EnvSetup,
        device: &Device,
    ) -> Result<DeviceEnv<'a>, String> {
        let n = setup.num_envs();
        let env = GpuEnv::new(ctx, setup)?;
        Ok(DeviceEnv {
            ctx,
            env,
            device: device.clone(),
            stats: Tensor::zeros([n, 6], device),
        })
    }

    /// A fresh `[n, c]` tensor filled from `src` (bytes from offset 0) by the encoder.
    fn copy_in(
        &self,
        enc: &mut wgpu::CommandEncoder,
        src: &wgpu::Buffer,
        n: usize,
        c: usize,
        keep: &mut Vec<WgpuView>,
    ) -> Tensor<2> {
        let t = Tensor::<2>::empty([n, c], (&self.device, DType::F32));
        let v = wgpu_view(&t).expect("a tensor on the learner's wgpu device");
        enc.copy_buffer_to_buffer(src, 0, &v.buffer, v.offset, v.size);
        keep.push(v);
        t
    }
}

impl TensorEnv for DeviceEnv<'_> {
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }

    fn observations(&mut self) -> Tensor<2> {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let mut keep = Vec::new();
        let obs = self.copy_in(
            &mut enc,
            self.env.obs_buffer(),
            self.num_envs(),
            OBS,
            &mut keep,
        );
        self.ctx.queue.submit([enc.finish()]);
        drop(keep);
        obs
    }

    fn step(&mut self, actions: Tensor<2>) -> StepTensors {
        let n = self.num_envs();
        let act = wgpu_view(&actions).expect("actions on the learner's wgpu device");
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(
            &act.buffer,
            act.offset,
            self.env.actions_buffer(),
            0,
            (n * JOINTS * 4) as u64,
        );
        self.env.encode_step(&mut enc);
        let mut keep = vec![act];
        let next_obs = self.copy_in(&mut enc, self.env.next_obs_buffer(), n, OBS, &mut keep);
        let obs = self.copy_in(&mut enc, self.env.obs_buffer(), n, OBS, &mut keep);
        let out = self.copy_in(
            &mut enc,
            self.env.step_out_buffer(),
            n,
            STEP_OUT_WORDS,
            &mut keep,
        );
        self.ctx.queue.submit([enc.finish()]);
        drop(keep);
        // Float columns of StepOut: 0 reward, 4 episode_return, 6 terminal, 7 outcome.
        let col = |j: usize| out.clone().slice([0..n, j..j + 1]);
        let outcome_col = col(7);
        let ended = outcome_col.clone().greater_elem(outcome::NONE).float();
        let is = |code: f32| outcome_col.clone().equal_elem(code).float();
        let sums = Tensor::cat(
            vec![
                ended.clone(),
                is(outcome::SUCCESS),
                is(outcome::COLLISION),
                is(outcome::OUT_OF_RANGE),
                is(outcome::TIMEOUT),
                col(4) * ended,
            ],
            1,
        );
        self.stats = self.stats.clone() + sums;
        StepTensors {
            obs,
            next_obs,
            reward: col(0),
            terminated: col(6),
        }
    }

    fn take_episode_stats(&mut self, members: usize) -> Vec<EpisodeStats> {
        let n = self.num_envs();
        let per = n / members;
        let sums = self
            .stats
            .clone()
            .reshape([members, per, 6])
            .sum_dim(1)
            .reshape([members, 6]);
        let v: Vec<f32> = sums.into_data().try_into_vec().expect("float32");
        self.stats = Tensor::zeros([n, 6], &self.device);
        v.chunks_exact(6)
            .map(|r| EpisodeStats {
                episodes: r[0] as u64,
                success: r[1] as u64,
                collision: r[2] as u64,
                out_of_range: r[3] as u64,
                timeout: r[4] as u64,
                return_sum: r[5] as f64,
            })
            .collect()
    }

    fn save_state(&mut self) -> EnvState {
        self.env.save_state()
    }

    fn restore_state(&mut self, state: &EnvState) -> Result<(), String> {
        self.env.restore_state(state)
    }

    fn backend(&self) -> String {
        format!("env and learner on {} (one wgpu device)", self.ctx.summary)
    }
}
