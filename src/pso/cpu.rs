//! The CPU twin of `shaders/pso.wgsl`: the same swarm algorithm, the same random numbers
//! (`crate::pso::rng`), the same order of operations; the fitness on the vectorised CPU engine
//! ([`crate::simd::fitness`], float32, a particle's samples in the lanes, stopping at its first
//! colliding block), rayon over particles.

use super::{PsoSpec, SwarmBest, Swarms};
use crate::model::FitnessParams;
use crate::model::DIMS;
use crate::pso::rng::rand_unit;
use crate::simd::{FitnessBatch, FitnessScenario, Isa};
use rayon::prelude::*;

/// Swarms on the CPU: particle i belongs to swarm i / population.
pub struct CpuSwarms {
    spec: PsoSpec,
    scenarios: Vec<FitnessParams>,
    fast: Vec<FitnessScenario>,
    isa: Isa,
    x: Vec<[f32; DIMS]>,
    v: Vec<[f32; DIMS]>,
    pbest_x: Vec<[f32; DIMS]>,
    pbest_f: Vec<f32>,
    gbest: Vec<SwarmBest>,
    fitness: Vec<f32>,
    iteration: u32,
    /// Particles whose initial position is given ([`CpuSwarms::plant`]): (index, position).
    planted: Vec<(usize, [f32; DIMS])>,
}

impl CpuSwarms {
    /// One swarm per scenario (fitness parameters as the swarms should see them).
    pub fn new(spec: &PsoSpec, scenarios: Vec<FitnessParams>) -> CpuSwarms {
        CpuSwarms::on(spec, scenarios, Isa::detect())
    }

    /// The same, the fitness on instruction set `isa`.
    pub fn on(spec: &PsoSpec, scenarios: Vec<FitnessParams>, isa: Isa) -> CpuSwarms {
        let n = spec.population * scenarios.len();
        CpuSwarms {
            fast: scenarios.iter().map(FitnessScenario::new).collect(),
            isa,
            spec: spec.clone(),
            x: vec![[0.0; DIMS]; n],
            v: vec![[0.0; DIMS]; n],
            pbest_x: vec![[0.0; DIMS]; n],
            pbest_f: vec![f32::MAX; n],
            gbest: vec![
                SwarmBest {
                    x: [0.0; DIMS],
                    f: f32::MAX
                };
                scenarios.len()
            ],
            fitness: vec![f32::NAN; n],
            scenarios,
            iteration: 0,
            planted: Vec::new(),
        }
    }

    /// Starts the first particles of swarm `swarm` at `positions` (clamped to the box, at
    /// rest) instead of random ones, from the next [`Swarms::init`] on: a guess seeds the
    /// search. The other particles and the random numbers are unchanged.
    pub fn plant(&mut self, swarm: usize, positions: Vec<[f32; DIMS]>) {
        assert!(swarm < self.scenarios.len(), "no swarm {swarm}");
        assert!(
            positions.len() <= self.spec.population,
            "more positions than particles"
        );
        let pop = self.spec.population;
        let (lo, hi) = (self.spec.lo, self.spec.hi);
        self.planted
            .extend(positions.into_iter().enumerate().map(|(k, x)| {
                (
                    swarm * pop + k,
                    std::array::from_fn(|d| x[d].clamp(lo[d], hi[d])),
                )
            }));
    }

    fn evaluate(&mut self) {
        let batch = FitnessBatch {
            scenarios: &self.fast,
            population: self.spec.population,
        };
        batch.evaluate(self.isa, &self.x, &mut self.fitness);
    }

    fn update_bests(&mut self) {
        let pop = self.spec.population;
        for s in 0..self.scenarios.len() {
            let mut best_f = f32::MAX;
            let mut best_i = s * pop;
            for i in s * pop..(s + 1) * pop {
                if self.fitness[i] < self.pbest_f[i] {
                    self.pbest_f[i] = self.fitness[i];
                    self.pbest_x[i] = self.x[i];
                }
                if self.pbest_f[i] < best_f {
                    best_f = self.pbest_f[i];
                    best_i = i;
                }
            }
            self.gbest[s] = SwarmBest {
                x: self.pbest_x[best_i],
                f: best_f,
            };
        }
        self.iteration += 1;
    }

    fn move_particles(&mut self) {
        let (spec, t, pop) = (&self.spec, self.iteration, self.spec.population);
        let gbest = &self.gbest;
        let pbest_x = &self.pbest_x;
        self.x
            .par_iter_mut()
            .zip(self.v.par_iter_mut())
            .enumerate()
            .for_each(|(i, (x, v))| {
                let g = &gbest[i / pop].x;
                for d in 0..DIMS {
                    let r1 = rand_unit(spec.seed, t, i as u32, 2 * d as u32);
                    let r2 = rand_unit(spec.seed, t, i as u32, 2 * d as u32 + 1);
                    let vi = (spec.inertia * v[d]
                        + spec.c1 * r1 * (pbest_x[i][d] - x[d])
                        + spec.c2 * r2 * (g[d] - x[d]))
                        .clamp(-spec.vmax[d], spec.vmax[d]);
                    v[d] = vi;
                    x[d] = (x[d] + vi).clamp(spec.lo[d], spec.hi[d]);
                }
            });
    }
}

impl Swarms for CpuSwarms {
    fn swarms(&self) -> usize {
        self.scenarios.len()
    }

    fn init(&mut self) {
        let spec = &self.spec;
        for (i, (x, v)) in self.x.iter_mut().zip(self.v.iter_mut()).enumerate() {
            for d in 0..DIMS {
                x[d] = spec.lo[d]
                    + rand_unit(spec.seed, 0, i as u32, 2 * d as u32) * (spec.hi[d] - spec.lo[d]);
                v[d] = (2.0 * rand_unit(spec.seed, 0, i as u32, 2 * d as u32 + 1) - 1.0)
                    * spec.vmax[d];
            }
        }
        for &(i, x) in &self.planted {
            self.x[i] = x;
            self.v[i] = [0.0; DIMS];
        }
        self.pbest_x.clone_from(&self.x);
        self.pbest_f.fill(f32::MAX);
        self.iteration = 0;
        self.evaluate();
        self.update_bests();
    }

    fn step(&mut self, iterations: usize) {
        for _ in 0..iterations {
            self.move_particles();
            self.evaluate();
            self.update_bests();
        }
    }

    fn bests(&mut self) -> Vec<SwarmBest> {
        self.gbest.clone()
    }

    fn positions(&mut self) -> Vec<[f32; DIMS]> {
        self.x.clone()
    }

    fn personal_best_f(&mut self) -> Vec<f32> {
        self.pbest_f.clone()
    }

    fn backend(&self) -> String {
        format!(
            "cpu (vectorised, {}, {} threads, float32)",
            self.isa.name(),
            rayon::current_num_threads()
        )
    }
}
