#!/usr/bin/env python3
"""The numpy peer of `psac bench kernels`: psac's model kernels as vectorised numpy, float32.

    python3 benches/peers/kernels_numpy.py --problem PROBLEM.json --what fk,fitness,env,pso --threads N

PROBLEM.json is written by psac (robot, fitness scenario, swarm, env, sizes, float64 check
values). The kernels are the model of `src/model/` (SPEC.md §1-5), batched over arrays, with
no Python loop over items (only over joints, links, wires and, for the swarm, iterations):

- fk: standard DH, A_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha), joint origins p_0..p_6;
- fitness: the sextic of `Sextic::new` per joint, K samples t_k = T k/(K-1), the exact
  segment-segment distance of every link p_i -> p_{i+1} to every wire (the four end-point
  candidates and the interior critical point, as `segment_distance`), eq. 10 and the
  optional graded penalty;
- env: one batched step (eq. 12, the reward of `step_reward`, the 30-value observation,
  truncation at max_steps, same-step auto-reset to the scenario start);
- pso: the swarm of `src/pso/cpu.rs` (random numbers from numpy's Generator, not psac's).

Each rate is measured for at least `seconds` after an untimed warm-up call. Progress goes to
stderr; the last line of stdout is one JSON object. numpy's elementwise kernels run on one
thread whatever --threads says (the thread count only reaches BLAS/OpenMP, which this does
not use); the label says so.
"""

import argparse
import json
import math
import os
import sys
import time

CHUNK = 16384  # fk configurations per numpy pass: the working set of temporaries stays in cache
FIT_CHUNK = 32768  # fitness configurations (particles x samples) per pass


def log(*a):
    print(*a, file=sys.stderr, flush=True)


def parse():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--problem", required=True, help="PROBLEM.json written by psac")
    p.add_argument("--what", default="fk,fitness,env,pso", help="comma-separated subset")
    p.add_argument("--threads", type=int, default=1)
    return p.parse_args()


args = parse()
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[var] = str(max(1, args.threads))
try:
    import numpy as np
except ImportError:
    print("numpy is not installed: pip install numpy", file=sys.stderr)
    sys.exit(3)

F = np.float32


def f32(x):
    return np.asarray(x, dtype=F)


# ---------------------------------------------------------------------------------------------
# Model (float32, structure of arrays: a point is a tuple of three arrays of the batch shape).


class Robot:
    def __init__(self, dh):
        if len(dh) != 6:
            raise ValueError(f"robot.dh has {len(dh)} rows, want 6")
        self.rows = [
            (F(math.sin(r["alpha"])), F(math.cos(r["alpha"])), F(r["d"]), F(r["a"]), F(r.get("offset", 0.0)))
            for r in dh
        ]

    def points(self, q):
        """Joint origins p_0..p_6 of configurations q (a sequence of 6 arrays of one shape)."""
        zero = np.zeros_like(q[0])
        pts = [(zero, zero, zero)]
        rot = None
        ox = oy = oz = None
        for i, (sa, ca, d, a, off) in enumerate(self.rows):
            th = q[i] + off if off != 0 else q[i]
            ct, st = np.cos(th), np.sin(th)
            if rot is None:
                # T_1 = A_1: columns x = (ct, st, 0), y = (-st ca, ct ca, sa), z = (st sa, -ct sa, ca).
                ux, uy, uz = ct, st, zero
                vx, vy = -st * ca, ct * ca
                vz = np.full_like(ct, sa)
                wx, wy = st * sa, -ct * sa
                wz = np.full_like(ct, ca)
                ox, oy, oz = a * ct, a * st, np.full_like(ct, d)
                rot = (ux, uy, uz, vx, vy, vz, wx, wy, wz)
            else:
                r0x, r0y, r0z, r1x, r1y, r1z, r2x, r2y, r2z = rot
                # New x axis u = ct r0 + st r1; v = ct r1 - st r0; y = ca v + sa r2; z = ca r2 - sa v.
                ux, uy, uz = ct * r0x + st * r1x, ct * r0y + st * r1y, ct * r0z + st * r1z
                # origin += R (a ct, a st, d) = a u + d r2
                ox = ox + a * ux + d * r2x
                oy = oy + a * uy + d * r2y
                oz = oz + a * uz + d * r2z
                if i < 5:
                    vx, vy, vz = ct * r1x - st * r0x, ct * r1y - st * r0y, ct * r1z - st * r0z
                    rot = (
                        ux, uy, uz,
                        ca * vx + sa * r2x, ca * vy + sa * r2y, ca * vz + sa * r2z,
                        ca * r2x - sa * vx, ca * r2y - sa * vy, ca * r2z - sa * vz,
                    )
            pts.append((ox, oy, oz))
        return pts


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


class Wires:
    def __init__(self, wires, link_radius, safety):
        self.w = []
        for w in wires:
            o1 = tuple(F(c) for c in w["from"])
            o2 = tuple(F(c) for c in w["to"])
            d2 = sub(o2, o1)
            len2 = dot(d2, d2)
            thr = F(link_radius + w["radius"] + safety)
            self.w.append((o1, o2, d2, len2, thr))


def point_seg_d2_const(p, o1, d2, len2):
    """Squared distance from points p to the constant segment o1 -> o1 + d2."""
    if len2 > 0:
        t = np.clip(dot(sub(p, o1), d2) / len2, F(0), F(1))
        e = (o1[0] + d2[0] * t - p[0], o1[1] + d2[1] * t - p[1], o1[2] + d2[2] * t - p[2])
    else:
        e = sub(o1, p)
    return dot(e, e)


def point_seg_d2(o, p, d1, len1, nz1):
    """Squared distance from the constant point o to segments p -> p + d1 (len1 = |d1|^2)."""
    t = np.clip(dot(sub(o, p), d1) / np.where(nz1, len1, F(1)), F(0), F(1))
    e = (p[0] + d1[0] * t - o[0], p[1] + d1[1] * t - o[1], p[2] + d1[2] * t - o[2])
    return dot(e, e)


def segment_distance(p, q, wire):
    """Exact distance of segments p -> q to a wire: the smallest of the end-point candidates and,
    where it lies strictly inside both, the lines' critical point (`segment_distance`)."""
    o1, o2, d2, len2, _ = wire
    d1 = sub(q, p)
    len1 = dot(d1, d1)
    nz1 = len1 > 0
    best = np.minimum(
        np.minimum(point_seg_d2_const(p, o1, d2, len2), point_seg_d2_const(q, o1, d2, len2)),
        np.minimum(point_seg_d2(o1, p, d1, len1, nz1), point_seg_d2(o2, p, d1, len1, nz1)),
    )
    n = cross(d1, d2)
    nn = dot(n, n)
    w = sub(o1, p)
    safe = np.where(nn > 0, nn, F(1))
    s = dot(cross(w, d2), n) / safe
    t = dot(cross(w, d1), n) / safe
    inside = (nn > 0) & (s > 0) & (s < 1) & (t > 0) & (t < 1)
    e = tuple(p[c] + d1[c] * s - o1[c] - d2[c] * t for c in range(3))
    best = np.where(inside, np.minimum(best, dot(e, e)), best)
    return np.sqrt(best)


def link_distances(pts, wires):
    """Per link: (min over wires of the distance, min over wires of distance - threshold)."""
    shape = pts[0][0].shape
    dist, margin = [], []
    for i in range(6):
        d_i = np.full(shape, np.inf, dtype=F)
        m_i = np.full(shape, np.inf, dtype=F)
        for w in wires.w:
            d = segment_distance(pts[i], pts[i + 1], w)
            d_i = np.minimum(d_i, d)
            m_i = np.minimum(m_i, d - w[4])
        dist.append(d_i)
        margin.append(m_i)
    return dist, margin


def min_margin(pts, wires):
    """Smallest distance - threshold over links and wires (+inf with no wires)."""
    m = np.full(pts[0][0].shape, np.inf, dtype=F)
    for i in range(6):
        for w in wires.w:
            m = np.minimum(m, segment_distance(pts[i], pts[i + 1], w) - w[4])
    return m


class Fitness:
    def __init__(self, robot, fp):
        self.robot = robot
        self.wires = Wires(fp["wires"], fp["link_radius"], fp["safety_margin"])
        self.K = int(fp["samples"])
        if self.K < 2:
            raise ValueError("fitness.samples must be at least 2")
        self.bc = [
            (fp["start"][i], *fp["end_derivatives"][i][:2], fp["goal"][i], *fp["end_derivatives"][i][2:])
            for i in range(6)
        ]
        self.eta_joint, self.eta_path, self.penalty = F(fp["eta_joint"]), F(fp["eta_path"]), F(fp["penalty"])
        self.kk = f32(np.arange(self.K))[:, None]
        self.km1 = F(self.K - 1)

    def coeffs(self, bc, a6, tt):
        """`Sextic::new` in float32: a_0..a_6 of one joint for arrays a6, tt."""
        th0, v0, acc0, tht, vt, acct = (F(v) for v in bc)
        t2 = tt * tt
        t3 = t2 * tt
        t4, t5, t6 = t2 * t2, t2 * t3, t3 * t3
        a0, a1, a2 = th0, v0, acc0 * F(0.5)
        h = tht - (a0 + a1 * tt + a2 * t2 + a6 * t6)
        hv = (vt - (a1 + F(2) * a2 * tt + F(6) * a6 * t5)) * tt
        ha = (acct - (F(2) * a2 + F(30) * a6 * t4)) * t2
        b3 = F(10) * h - F(4) * hv + F(0.5) * ha
        b4 = F(-15) * h + F(7) * hv - ha
        b5 = F(6) * h - F(3) * hv + F(0.5) * ha
        return (a0, a1, a2, b3 / t3, b4 / t4, b5 / t5, a6)

    def evaluate(self, x):
        """f and min_clearance of particles x [n, 7] (float32), chunked."""
        n = x.shape[0]
        f = np.empty(n, F)
        mc = np.empty(n, F)
        step = max(1, FIT_CHUNK // self.K)
        for s in range(0, n, step):
            f[s:s + step], mc[s:s + step] = self._evaluate(x[s:s + step])
        return f, mc

    def _evaluate(self, x):
        tt = x[:, 6]
        t = tt[None, :] * self.kk / self.km1  # [K, n]: t_k = T k / (K-1)
        q = []
        for j in range(6):
            c = self.coeffs(self.bc[j], x[:, j], tt)
            acc = c[6][None, :]
            for k in range(5, -1, -1):
                acc = acc * t + (c[k][None, :] if np.ndim(c[k]) else c[k])
            q.append(acc)
        pts = self.robot.points(q)
        m = min_margin(pts, self.wires).min(axis=0)
        sum_dtheta = sum(np.abs(qj[1:] - qj[:-1]).sum(axis=0) for qj in q)
        p6 = pts[6]
        e = [c[1:] - c[:-1] for c in p6]
        path = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sum(axis=0)
        cost = self.eta_joint * sum_dtheta + self.eta_path * path
        f = np.where(m >= 0, F(-1) / cost, F(0))  # f_ob = 1 exactly when no margin is negative
        if self.penalty > 0:
            f = f + self.penalty * np.maximum(F(0), -m)
        return f, m


class Env:
    """N instances; state (q, previous capped d, steps) as arrays, observations [N, 30] rows."""

    def __init__(self, robot, e):
        self.robot = robot
        self.wires = Wires(e["wires"], e["link_radius"], e["safety_margin"])
        self.e = e
        self.step_size, self.limit = F(e["step_size"]), F(e["action_limit"])
        self.cap = F(e["distance_cap"])
        self.max_steps = int(e["max_steps"])
        self.goal = f32(e["goal"])
        self.start = f32(e["start"])
        self.q_min, self.q_max = f32(e["q_min"]), f32(e["q_max"])
        self.tol = F(e["success_tolerance"])
        d0 = self.distances(self.start[:, None])
        self.start_d = np.array([d[0] for d in d0], F)
        self.reset_obs = np.concatenate([self.start, self.start, self.goal, self.start_d, self.start_d]).astype(F)
        self.r = {k: F(e[k]) for k in (
            "reward_success", "reward_out_of_range", "reward_collision", "reward_no_progress",
            "guide_gain", "guide_clip_min", "guide_clip_max", "proximity_penalty", "proximity_range")}
        self.inv_pi = F(1 / math.pi)

    def distances(self, q):
        """Capped per-link distances at q [6, n]."""
        pts = self.robot.points([q[j] for j in range(6)])
        dist, _ = link_distances(pts, self.wires)
        return [np.minimum(d, self.cap) for d in dist]

    def new_state(self, n):
        return {"obs": np.tile(self.reset_obs, (n, 1)), "steps": np.zeros(n, np.int32)}

    def step(self, state, action):
        """One step of every instance: action [N, 6]. Returns (next_obs, reward, kind,
        terminated, truncated) and updates state (obs after auto-reset, steps)."""
        obs = state["obs"]
        r = self.r
        q_l = obs[:, 0:6].T
        q = q_l + self.step_size * np.clip(action.T, -self.limit, self.limit)
        pts = self.robot.points([q[j] for j in range(6)])
        dist, margin = link_distances(pts, self.wires)
        m = margin[0]
        for mi in margin[1:]:
            m = np.minimum(m, mi)
        err = q - self.goal[:, None]
        err_l = q_l - self.goal[:, None]
        success = np.sqrt((err * err).sum(axis=0)) < self.tol
        out = ((q <= self.q_min[:, None]) | (q >= self.q_max[:, None])).any(axis=0)
        collision = ~(m >= 0)
        alpha = r["guide_gain"] / np.clip(np.abs(err) * self.inv_pi, r["guide_clip_min"], r["guide_clip_max"])
        r_q = (alpha * (err_l * err_l - err * err)).sum(axis=0)
        r_o = np.where(r_q <= 0, r_q + r["reward_no_progress"], r_q)
        if r["proximity_penalty"] > 0:
            r_o = r_o - r["proximity_penalty"] * (F(1) - np.clip(m / r["proximity_range"], F(0), F(1)))
        kind = np.where(success, 1, np.where(out, 2, np.where(collision, 3, 0))).astype(np.int32)
        reward = np.where(success, r["reward_success"], np.where(
            out, r["reward_out_of_range"], np.where(collision, r["reward_collision"], r_o))).astype(F)
        n = obs.shape[0]
        next_obs = np.empty((n, 30), F)
        next_obs[:, 0:6] = q.T
        next_obs[:, 6:12] = obs[:, 0:6]
        next_obs[:, 12:18] = self.goal
        next_obs[:, 18:24] = np.stack(dist, axis=1)
        np.minimum(next_obs[:, 18:24], self.cap, out=next_obs[:, 18:24])
        next_obs[:, 24:30] = obs[:, 18:24]
        steps = state["steps"] + 1
        terminated = kind != 0
        truncated = ~terminated & (steps >= self.max_steps)
        done = terminated | truncated
        new_obs = np.where(done[:, None], self.reset_obs, next_obs)
        state["obs"] = new_obs
        state["steps"] = np.where(done, 0, steps).astype(np.int32)
        return next_obs, reward, kind, terminated, truncated


class Swarm:
    def __init__(self, fitness, ps):
        self.fit = fitness
        self.pop, self.iters = int(ps["population"]), int(ps["iterations"])
        self.w, self.c1, self.c2 = F(ps["inertia"]), F(ps["c1"]), F(ps["c2"])
        self.lo, self.hi, self.vmax = f32(ps["lo"]), f32(ps["hi"]), f32(ps["vmax"])

    def run(self, rng):
        """One plan: init, evaluate, bests; then per iteration move, evaluate, update bests."""
        n, dims = self.pop, 7
        x = self.lo + rng.random((n, dims), dtype=F) * (self.hi - self.lo)
        v = (F(2) * rng.random((n, dims), dtype=F) - F(1)) * self.vmax
        pbest_x = x.copy()
        pbest_f = np.full(n, np.finfo(F).max, F)
        f, _ = self.fit.evaluate(x)
        better = f < pbest_f
        pbest_f = np.where(better, f, pbest_f)
        pbest_x = np.where(better[:, None], x, pbest_x)
        g = int(np.argmin(pbest_f))
        gbest_x, gbest_f = pbest_x[g].copy(), pbest_f[g]
        for _ in range(self.iters):
            r1 = rng.random((n, dims), dtype=F)
            r2 = rng.random((n, dims), dtype=F)
            v = np.clip(self.w * v + self.c1 * r1 * (pbest_x - x) + self.c2 * r2 * (gbest_x - x), -self.vmax, self.vmax)
            x = np.clip(x + v, self.lo, self.hi)
            f, _ = self.fit.evaluate(x)
            better = f < pbest_f
            pbest_f = np.where(better, f, pbest_f)
            pbest_x = np.where(better[:, None], x, pbest_x)
            g = int(np.argmin(pbest_f))
            gbest_x, gbest_f = pbest_x[g].copy(), pbest_f[g]
        return gbest_x, float(gbest_f)


# ---------------------------------------------------------------------------------------------
# Measurements.


def timed(fn, seconds):
    """Calls fn() once untimed, then until `seconds` have passed; returns (calls, elapsed)."""
    fn()
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        el = time.perf_counter() - t0
        if el >= seconds:
            return calls, el


def finite(v):
    """v with every non-finite float as None (JSON has no inf or NaN)."""
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def max_abs(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def bench_fk(P, robot, seconds, rng):
    chk = P["checks"]["fk"]
    qc = f32(chk["q"]).T
    pts = robot.points([qc[j] for j in range(6)])
    got = np.stack([np.stack(p, axis=-1) for p in pts], axis=1)  # [m, 7, 3]
    err = max_abs(got, chk["points"])
    out = []
    for n in (int(v) for v in P["sizes"]["fk"]):
        q = rng.uniform(-math.pi, math.pi, (6, n)).astype(F)
        res = np.empty((7, 3, n), F)

        def run():
            for s in range(0, n, CHUNK):
                p = robot.points([q[j, s:s + CHUNK] for j in range(6)])
                for i in range(7):
                    for c in range(3):
                        res[i, c, s:s + CHUNK] = p[i][c]

        calls, el = timed(run, seconds)
        out.append({"n": n, "per_s": n * calls / el, "max_abs_err_cm": err})
        log(f"numpy fk n={n}: {n * calls / el:.4g} configs/s, max err {err:.3g} cm")
    return out


def fitness_check(P, fit):
    chk = P["checks"]["fitness"]
    f, mc = fit.evaluate(f32(chk["x"]))
    ef = max_abs(f, chk["f"])
    pairs = [(a, b) for a, b in zip(mc, chk["min_clearance"]) if b is not None and math.isfinite(b)]
    ec = max(abs(float(a) - b) for a, b in pairs) if pairs else 0.0
    bad_inf = sum(1 for a, b in zip(mc, chk["min_clearance"]) if (b is None) != (not np.isfinite(a)))
    mism = int(sum((float(a) < 0) != (b < 0) for a, b in zip(f, chk["f"])))
    if bad_inf:
        ec = float("inf")
    return ef, ec, mism


def bench_fitness(P, fit, seconds, rng):
    ef, ec, mism = fitness_check(P, fit)
    ps = P["pso"]
    out = []
    for n in (int(v) for v in P["sizes"]["fitness"]):
        x = rng.uniform(ps["lo"], ps["hi"], (n, 7)).astype(F)
        calls, el = timed(lambda: fit.evaluate(x), seconds)
        out.append({"n": n, "per_s": n * calls / el, "max_abs_err_f": ef,
                    "max_abs_err_clearance": ec, "f_ob_mismatches": mism})
        log(f"numpy fitness n={n}: {n * calls / el:.4g} evals/s, err f {ef:.3g}, "
            f"clearance {ec:.3g}, f_ob mismatches {mism}")
    return out


def env_check(env, chk):
    q = f32(chk["q"])
    m = q.shape[0]
    d = np.stack(env.distances(q.T), axis=1)
    obs = np.concatenate([q, q, np.tile(env.goal, (m, 1)), d, d], axis=1).astype(F)
    state = {"obs": obs, "steps": np.zeros(m, np.int32)}
    nxt, rew, kind, _, _ = env.step(state, f32(chk["action"]))
    return max_abs(nxt, chk["next_obs"]), max_abs(rew, chk["reward"]), int(np.sum(kind != np.asarray(chk["kind"])))


def bench_env(P, env, seconds, rng):
    eo, er, ek = env_check(env, P["checks"]["env"])
    out = []
    block = 32
    for n in (int(v) for v in P["sizes"]["env"]):
        actions = rng.uniform(-1, 1, (block, n, 6)).astype(F)
        state = env.new_state(n)

        def run():
            for k in range(block):
                env.step(state, actions[k])

        calls, el = timed(run, seconds)
        rate = n * block * calls / el
        out.append({"n": n, "per_s": rate, "max_abs_err_obs": eo, "max_abs_err_reward": er, "kind_mismatches": ek})
        log(f"numpy env n={n}: {rate:.4g} steps/s, err obs {eo:.3g}, reward {er:.3g}, kind mismatches {ek}")
    return out


def bench_pso(P, swarm, seconds, rng):
    swarm.run(rng)  # warm-up
    times, bests = [], []
    t_all = time.perf_counter()
    while len(times) < 3 or time.perf_counter() - t_all < seconds:
        t0 = time.perf_counter()
        _, bf = swarm.run(rng)
        times.append(time.perf_counter() - t0)
        bests.append(bf)
    p50 = float(np.median(times))
    log(f"numpy pso {swarm.pop}x{swarm.iters}: p50 {p50:.4g} s over {len(times)} plans, best f {min(bests):.6g}")
    return {"population": swarm.pop, "iterations": swarm.iters, "evaluations": swarm.pop * (swarm.iters + 1),
            "wall_s_p50": p50, "wall_s": times, "best_f": min(bests)}


def main():
    what = [w.strip() for w in args.what.split(",") if w.strip()]
    unknown = set(what) - {"fk", "fitness", "env", "pso"}
    if unknown:
        raise ValueError(f"--what: unknown {sorted(unknown)} (fk, fitness, env, pso)")
    with open(args.problem) as fh:
        P = json.load(fh)
    seconds = float(P.get("seconds", 1.0))
    robot = Robot(P["robot"]["dh"])
    rng = np.random.default_rng(0)
    res = {"peer": f"numpy {np.__version__} (float32, 1 thread: elementwise numpy is single-threaded)"}
    fit = Fitness(robot, P["fitness"]) if ("fitness" in what or "pso" in what) else None
    if "fk" in what:
        res["fk"] = bench_fk(P, robot, seconds, rng)
    if "fitness" in what:
        res["fitness"] = bench_fitness(P, fit, seconds, rng)
    if "env" in what:
        res["env"] = bench_env(P, Env(robot, P["env"]), seconds, rng)
    if "pso" in what:
        res["pso"] = bench_pso(P, Swarm(fit, P["pso"]), seconds, rng)
    print(json.dumps(finite(res), allow_nan=False))


if __name__ == "__main__":
    try:
        with np.errstate(all="ignore"):
            main()
    except Exception as e:  # noqa: BLE001
        print(f"kernels_numpy.py: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
