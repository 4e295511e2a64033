//! The vectorised engine behind the env interface: reset, step, state save and restore.

use super::*;

impl VecEnv for SimdEnv {
    fn num_envs(&self) -> usize {
        self.n
    }

    fn reset(&mut self) {
        let first = self.setup.scenario_of.clone();
        let episodes: Vec<u64> = self.inst.iter().map(|i| i.episode).collect();
        for i in 0..self.inst.len() {
            // Padding lanes copy the last instance.
            let src = i.min(self.n - 1);
            self.start_episode(i, first[src], episodes[src]);
        }
    }

    fn observations(&mut self) -> Rows<f32> {
        let w = self.width;
        let mut out = Rows::filled(self.n, w, 0.0);
        for i in 0..self.n {
            let (b, l) = (i / LANES, i % LANES);
            for f in 0..w {
                out[i][f] = self.obs[b * w + f].0[l];
            }
        }
        out
    }

    fn obs_width(&self) -> usize {
        self.width
    }

    fn step(&mut self, actions: &[[f32; JOINTS]]) -> StepBatch {
        let mut out = StepBatch::empty(self.width);
        SimdEnv::step_into(self, actions, &mut out);
        out
    }

    fn step_into(&mut self, actions: &[[f32; JOINTS]], out: &mut StepBatch) {
        SimdEnv::step_into(self, actions, out);
    }

    fn backend(&self) -> String {
        format!(
            "cpu (vectorised, {}, {} threads, float32)",
            self.isa.name(),
            rayon::current_num_threads()
        )
    }

    fn save_state(&mut self) -> EnvState {
        let obs = self.observations();
        let inst = &self.inst[..self.n];
        EnvState {
            obs: obs.as_flat().iter().map(|&x| x as f64).collect(),
            steps: inst.iter().map(|i| i.steps).collect(),
            returns: inst.iter().map(|i| i.ret as f64).collect(),
            episodes: inst.iter().map(|i| i.episode).collect(),
            demo_started: Vec::new(),
            scenarios: inst.iter().map(|i| i.scenario).collect(),
        }
    }

    fn restore_state(&mut self, state: &EnvState) -> Result<(), InputError> {
        state.check(self.n, self.setup.observation)?;
        let scenarios = state.scenarios_or(&self.setup)?;
        let w = self.width;
        for i in 0..self.inst.len() {
            let src = i.min(self.n - 1);
            let row: Vec<f32> = state.obs[src * w..(src + 1) * w]
                .iter()
                .map(|&x| x as f32)
                .collect();
            set_lane(&mut self.obs, w, i, &row);
            let s = scenarios[src];
            set_wires(
                &mut self.wires,
                self.wires_max,
                i,
                &self.scenario_wires[s as usize],
            );
            self.inst[i] = Inst {
                steps: state.steps[src],
                ret: state.returns[src] as f32,
                episode: state.episodes.get(src).copied().unwrap_or(0),
                scenario: s,
            };
        }
        Ok(())
    }

    fn start_from(&mut self, i: usize, obs: &[f64]) -> Result<(), InputError> {
        assert!(i < self.n, "instance {i} of {}", self.n);
        let row: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        set_lane(&mut self.obs, self.width, i, &row);
        self.inst[i].steps = 0;
        self.inst[i].ret = 0.0;
        Ok(())
    }
}
