//! The device env as the learner sees it: observations, actions and rewards as tensors on
//! the same wgpu device, episode statistics summed there.

use super::*;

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
