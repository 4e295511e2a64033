//! The problem file both peers read: the config's scenario, sizes and psac's own outputs
//! on fixed inputs for the peers to check themselves against.

use super::*;

/// The problem file the peers read, with float64 check values.
pub(super) fn problem_file(
    config: &Config,
    problem: &psac::problem::Problem,
    seconds: f64,
    fk_n: usize,
    fit_n: usize,
    env_ns: &[usize],
) -> Result<Value, String> {
    let robot = config.robot_model();
    let p = config.fitness_params();
    let spec = PsoSpec::from_config(config);
    let wires = |w: &[psac::model::Wire]| -> Value {
        w.iter()
            .map(|w| json!({"from": w.from, "to": w.to, "radius": w.radius}))
            .collect()
    };
    let mut seed = 0xC0FFEE;
    // Checks: kinematics and fitness of random inputs, one env step from rest at random q.
    let qs: Vec<[f64; JOINTS]> = (0..64)
        .map(|_| std::array::from_fn(|_| uniform(&mut seed, -3.0, 3.0)))
        .collect();
    let points: Vec<Value> = qs
        .iter()
        .map(|q| {
            let p = robot.joint_points(q);
            p.iter().map(|v| json!([v.x, v.y, v.z])).collect()
        })
        .collect();
    let xs: Vec<[f64; psac::model::DIMS]> = particles(&spec, 64, &mut seed)
        .iter()
        .map(|x| x.map(f64::from))
        .collect();
    let fits: Vec<_> = xs.iter().map(|x| evaluate_fitness(&p, x)).collect();
    let n_env = 64;
    let setup = EnvSetup::new(config, problem, n_env);
    let sc = &problem.scenarios[0];
    let mut env = CpuEnv::new(setup.clone());
    let mut env_q = Vec::new();
    for i in 0..n_env {
        let q: [f64; JOINTS] = std::array::from_fn(|j| sc.start[j] + uniform(&mut seed, -0.6, 0.6));
        let d = setup.distances(sc, &q);
        let mut obs = vec![0.0; setup.obs_width()];
        setup.observe(sc, &q, &q, &d, &d, &mut obs);
        env.start_from(i, &obs).map_err(|e| e.to_string())?;
        env_q.push(q);
    }
    let acts: Vec<[f32; JOINTS]> = (0..n_env)
        .map(|_| std::array::from_fn(|_| uniform(&mut seed, -1.0, 1.0) as f32))
        .collect();
    let step = env.step(&acts);
    let r = &setup.reward;
    let e = &config.env;
    let mut v = json!({
        "seconds": seconds,
        "robot": {"dh": robot.dh.iter().map(|r| json!({"alpha": r.alpha, "d": r.d, "a": r.a, "offset": r.offset})).collect::<Vec<_>>()},
        "fitness": {
            "link_radius": p.link_radius, "safety_margin": p.safety_margin,
            "start": p.start, "goal": p.goal, "end_derivatives": p.end_derivatives,
            "wires": wires(&p.wires), "samples": p.samples,
            "eta_joint": p.eta_joint, "eta_path": p.eta_path, "penalty": p.penalty,
        },
        "pso": {
            "population": spec.population, "iterations": spec.iterations,
            "inertia": spec.inertia, "c1": spec.c1, "c2": spec.c2,
            "lo": spec.lo, "hi": spec.hi, "vmax": spec.vmax,
        },
        "env": {
            "step_size": e.step_size, "action_limit": setup.action_limit,
            "max_steps": e.max_episode_steps, "distance_cap": e.distance_cap,
            "q_min": r.q_min, "q_max": r.q_max, "success_tolerance": r.success_tolerance,
            "link_radius": r.link_radius,
            "safety_margin": r.safety_margin, "start": sc.start, "goal": sc.goal,
            "wires": wires(&sc.wires),
        },
        "sizes": {"fk": [fk_n], "fitness": [fit_n], "env": env_ns},
        "checks": {
            "fk": {"q": qs, "points": points},
            "fitness": {
                "x": xs,
                "f": fits.iter().map(|f| f.f).collect::<Vec<_>>(),
                "min_clearance": fits.iter().map(|f| if f.min_clearance.is_finite() { json!(f.min_clearance) } else { Value::Null }).collect::<Vec<_>>(),
            },
            "env": {
                "q": env_q,
                "action": acts,
                "next_obs": (0..n_env).map(|i| step.next_obs[i][..psac::model::OBS].to_vec()).collect::<Vec<_>>(),
                "reward": step.reward,
                "kind": step.kind.iter().map(|k| k.code()).collect::<Vec<_>>(),
            },
        },
    });
    // The reward's terms by their config keys, whatever they are.
    let terms = serde_json::to_value(&r.terms).expect("plain data");
    if let (Some(env), Value::Object(t)) = (v["env"].as_object_mut(), terms) {
        env.extend(t);
    }
    Ok(v)
}
