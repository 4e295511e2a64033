//! One epoch of the training loop: act in the env and learn, close the episodes that
//! ended, stop members whose statistics went non-finite.

use super::*;

impl<'e> Trainer<'e> {
    /// One epoch: vector steps until `run.epoch_env_steps` more env steps per member (or the
    /// budget). Returns one row per member still running; a member whose statistics went
    /// non-finite is stopped (recorded in [`Trainer::stopped`]) and the others go on. When no
    /// member is left the run fails with [`TrainError::NonFinite`].
    pub fn epoch(&mut self) -> Result<Vec<EpochRow>, TrainError> {
        let start = Instant::now();
        let (steps0, updates0) = (self.counters.env_steps, self.counters.updates);
        let stats = self.act_and_learn()?;
        // The epoch's statistics: one read-back.
        let wall = start.elapsed().as_secs_f64();
        self.counters.wall_s += wall;
        self.counters.epoch += 1;
        let episodes = self.close_episodes()?;
        let (means, bad) = stats.finish();
        self.stop_non_finite(&bad)?;
        let k = self.sac.k;
        let steps = self.counters.env_steps - steps0;
        let updates = self.counters.updates - updates0;
        let mut rows: Vec<EpochRow> = (0..k)
            .filter(|&m| self.stopped[m].is_none())
            .map(|m| {
                EpochRow::new(
                    m,
                    &self.counters,
                    &episodes[m],
                    means.as_ref().map(|v| v[m]),
                    updates,
                    steps,
                    wall,
                )
            })
            .collect();
        self.counters.episodes += episodes.iter().map(|e| e.episodes).sum::<u64>();
        let every = self.run.config.train.eval_every as u64;
        let end = self.counters.env_steps >= self.run.config.run.env_steps as u64;
        if every > 0 && (end || self.counters.env_steps / every > steps0 / every) {
            self.evaluate_rows(&mut rows)?;
        }
        for r in &rows {
            self.log.append(r).map_err(file_err)?;
        }
        Ok(rows)
    }

    /// The epoch's env steps: act (uniform random actions while warming up, then a sample of
    /// π), step, store, restart from D1 states (P-SAC), learn; the updates' statistics.
    fn act_and_learn(&mut self) -> Result<StatsAccum, TrainError> {
        let c = &self.run.config;
        let (k, batch) = (self.sac.k, c.sac.batch_size);
        let n = self.env.num_envs() / k;
        let epoch = self.counters.epoch;
        let target =
            (self.counters.env_steps + c.run.epoch_env_steps as u64).min(c.run.env_steps as u64);
        // P-SAC's buffer starts filled (D1 and random transitions): no random warm-up.
        let learning_starts = match c.train.algo {
            Algo::Dsac => c.train.learning_starts as u64,
            Algo::Psac => 0,
        };
        let updates_per_step = c.train.updates_per_step;
        crate::sac::draw::reseed(&self.device, epoch_seed(c.run.seed, epoch));
        let mut stats = StatsAccum::new(k, &self.device);
        let w = self.env.obs_width();
        let mut obs = self.env.observations().reshape([k, n, w]);
        // Stopped members hold still (their weights may be non-finite).
        let dead: Vec<bool> = self.stopped.iter().map(Option::is_some).collect();
        let hold = dead.iter().any(|&d| d).then(|| {
            let flags: Vec<bool> = dead.iter().flat_map(|&d| vec![d; n * ACT]).collect();
            Tensor::<3, burn::tensor::Bool>::from_data(
                burn::tensor::TensorData::new(flags, [k, n, ACT]),
                &self.device,
            )
        });
        // P-SAC's restarts from D1 states (the protected rows' observations, member 0's).
        let demo_states: Rows<f32> =
            if c.train.algo == Algo::Psac && c.psac.demo_reset > 0.0 && self.replay.protected > 0 {
                let p = self.replay.protected;
                let v: Vec<f32> = self
                    .replay
                    .rows(0..1, 0..p)
                    .obs
                    .into_data()
                    .try_into_vec()
                    .expect("float32");
                Rows::from_flat(w, v)
            } else {
                Rows::new(w)
            };
        let mut reset_rng = {
            use rand::SeedableRng;
            rand_chacha::ChaCha8Rng::seed_from_u64(epoch_seed(c.run.seed, epoch) ^ 0xD1_5E7)
        };
        while self.counters.env_steps < target {
            // Act: uniform random actions while warming up, then a sample of π.
            let mut action = if self.counters.env_steps < learning_starts {
                crate::sac::draw::random(
                    [k, n, ACT],
                    Distribution::Uniform(-1.0, 1.0),
                    &self.device,
                )
            } else {
                let eps = crate::sac::draw::random(
                    [k, n, ACT],
                    Distribution::Normal(0.0, 1.0),
                    &self.device,
                );
                self.sac.act(obs.clone(), Some(eps))
            };
            if let Some(h) = &hold {
                action = action.mask_fill(h.clone(), 0.0);
            }
            let step = self.env.step(action.clone().reshape([k * n, ACT]));
            self.replay.insert(&Batch {
                obs,
                action,
                reward: step.reward.reshape([k, n, 1]),
                next_obs: step.next_obs.reshape([k, n, w]),
                terminated: step.terminated.reshape([k, n, 1]),
            });
            obs = step.obs.reshape([k, n, w]);
            if !demo_states.is_empty() {
                let fade = 1.0 - self.counters.env_steps as f64 / c.psac.demo_reset_steps as f64;
                let share = c.psac.demo_reset * fade.max(0.0);
                if share > 0.0 {
                    let restarted = self.env.demo_reset(share, &demo_states, &mut reset_rng)?;
                    if restarted > 0 {
                        obs = self.env.observations().reshape([k, n, w]);
                    }
                }
            }
            // Env steps per member: each member's budget is the config's, whatever K is.
            self.counters.env_steps += n as u64;
            self.counters.vector_steps += 1;
            // Learn: a few gradient steps on uniform minibatches of the ring.
            if self.counters.env_steps > learning_starts && self.replay.len >= batch {
                for _ in 0..updates_per_step {
                    let s = match c.train.algo {
                        Algo::Psac => self.sac.learn_guided(
                            &self.replay,
                            self.run.online_guide(self.counters.env_steps),
                            c.psac.mc_floor,
                        ),
                        Algo::Dsac => self.sac.learn_from(&self.replay),
                    };
                    self.counters.updates += 1;
                    stats.add(s, self.counters.updates);
                }
            }
        }
        Ok(stats)
    }

    /// The epoch's ended episodes, per member: one by one where the env gives them (a row
    /// each in episodes.csv), else their statistics alone.
    fn close_episodes(&mut self) -> Result<Vec<EpisodeStats>, TrainError> {
        let k = self.sac.k;
        let n = self.env.num_envs();
        Ok(match self.env.take_episodes() {
            Some(ended) => {
                let per = (n / k).max(1);
                let rows: Vec<metrics::EpisodeRow> = ended
                    .iter()
                    .map(|(i, e, ago)| metrics::EpisodeRow {
                        r: e.ret as f64,
                        l: e.length,
                        t: self.counters.wall_s,
                        env_step: self.counters.env_steps.saturating_sub(ago * n as u64),
                        member: i / per,
                        instance: i % per,
                        outcome: e.outcome.name().into(),
                    })
                    .collect();
                metrics::append_episodes(&self.dir, &rows).map_err(file_err)?;
                EpisodeStats::per_member(ended.iter().map(|(i, e, _)| (*i, e)), n, k)
            }
            None => self.env.take_episode_stats(k),
        })
    }

    /// Stops the members whose update statistics went non-finite this epoch (`bad`); fails
    /// when none is left (the last good checkpoint stays).
    fn stop_non_finite(&mut self, bad: &[Option<NonFinite>]) -> Result<(), TrainError> {
        let mut first_new: Option<(usize, &'static str, u64)> = None;
        for (m, b) in bad.iter().enumerate() {
            if let (Some((quantity, update)), None) = (b, &self.stopped[m]) {
                self.stopped[m] = Some(Stopped {
                    quantity: quantity.to_string(),
                    update: *update,
                    epoch: self.counters.epoch,
                });
                if first_new.is_none_or(|(_, _, u)| *update < u) {
                    first_new = Some((m, quantity, *update));
                }
            }
        }
        if let Some((member, quantity, update)) = first_new {
            if self.stopped.iter().all(Option::is_some) {
                // Nobody left: the run stops, its last good checkpoint stays.
                return Err(TrainError::NonFinite {
                    quantity,
                    member,
                    update,
                    epoch: self.counters.epoch,
                    dir: self.dir.display().to_string(),
                });
            }
            let alive: Vec<bool> = self.stopped.iter().map(Option::is_none).collect();
            self.sac.stop_members(&alive);
        }
        Ok(())
    }
}
