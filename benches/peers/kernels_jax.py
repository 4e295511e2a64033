#!/usr/bin/env python3
"""The JAX peer of `psac bench kernels`: psac's model kernels in JAX (jit, float32, CPU).

    python3 benches/peers/kernels_jax.py --problem PROBLEM.json --what fk,fitness,env,pso --threads N

PROBLEM.json is written by psac (robot, fitness scenario, swarm, env, sizes, float64 check
values). The kernels are the model of `src/model/` (SPEC.md §1-5) as batched array maths
(structure of arrays: a point is [3, ...batch], the batch in the last axes), jitted:

- fk: standard DH, A_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha), joint origins p_0..p_6;
- fitness: the sextic of `Sextic::new` per joint, K samples t_k = T k/(K-1), the exact
  segment-segment distance of every link p_i -> p_{i+1} to every wire (the four end-point
  candidates and the interior critical point, as `segment_distance`), eq. 10 and the
  optional graded penalty;
- env: the batched step (eq. 12, the reward of `step_reward`, the 30-value observation,
  truncation at max_steps, same-step auto-reset to the scenario start), --env-block steps in
  one jitted `lax.scan` so that dispatch does not dominate; each step's next_obs, reward, kind
  and flags are scan outputs (nothing the step computes can be optimised away);
- pso: one whole plan of the swarm of `src/pso/cpu.rs` in one jitted `lax.fori_loop`
  (random numbers from jax.random, not psac's).

How it is written for XLA's CPU backend (each choice measured on this model): the joint
angles' cos and sin are computed in one op per chain, and inside the fitness and the env step
the chain is a `lax.scan` over the joints. XLA's CPU sin/cos are libm calls (~10x a joint's
arithmetic), and with the chain unrolled its fusion pass recomputes the frames, sin and cos
included, in every fusion that reads a point (optimization_barrier is expanded away on CPU);
the scan materialises the points, which doubles the fitness and env rates. The fk kernel alone
is fastest unrolled (one fusion). For the same reason (intermediates are materialised, so the
working set should fit in cache) big fk and fitness batches go in chunks of FK_CHUNK
configurations and FIT_CHUNK particles per device, dispatched asynchronously back to back.

Each rate is measured for at least `seconds` after an untimed warm-up (compile) call, with
`block_until_ready`. Progress goes to stderr; the last line of stdout is one JSON object.

Threads: XLA's CPU client sizes its thread pool from the CPUs the process may run on and has
no flag for the count in this jax version, so --threads N pins the process to N CPUs
(sched_setaffinity) before jax is imported (--xla_cpu_multi_thread_eigen only concerns Eigen's
matmuls and convolutions, which these kernels do not use, and is left alone). The
batch of fk, fitness and env is also split over N host devices
(--xla_force_host_platform_device_count=N, the batch axis sharded; no collectives), so that N
threads share every kernel whatever XLA's own loop partitioning does; --devices 1 leaves that
to XLA alone. The swarm runs on one device (its bests couple all particles every iteration).
"""

import argparse
import json
import math
import os
import sys
import time


def log(*a):
    print(*a, file=sys.stderr, flush=True)


def parse():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--problem", required=True, help="PROBLEM.json written by psac")
    p.add_argument("--what", default="fk,fitness,env,pso", help="comma-separated subset")
    p.add_argument("--threads", type=int, default=0, help="CPU threads (0: all the process may use)")
    p.add_argument("--devices", type=int, default=0,
                   help="host devices the batch is split over (0: as many as threads)")
    p.add_argument("--env-block", type=int, default=32, help="env steps per jitted lax.scan call")
    return p.parse_args()


args = parse()
allowed = sorted(os.sched_getaffinity(0))
threads = args.threads if args.threads > 0 else len(allowed)
if threads < len(allowed):
    os.sched_setaffinity(0, allowed[:threads])
threads = min(threads, len(allowed))
devices = args.devices if args.devices > 0 else threads
# (An unknown flag in XLA_FLAGS aborts the process, so only this long-standing one is set.)
flags = os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}"
os.environ["XLA_FLAGS"] = flags.strip()
os.environ.setdefault("JAX_PLATFORMS", "cpu")
try:
    import numpy as np
    import jax
    import jax.numpy as jnp
    from jax import lax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec
except ImportError as e:
    print(f"jax cannot be imported ({e}): pip install 'jax[cpu]'", file=sys.stderr)
    sys.exit(3)

F = jnp.float32
MESH = Mesh(np.array(jax.devices()[:devices]), ("b",))
devices = MESH.devices.size


def batch_sharding(ndim, axis=0):
    """The batch axis `axis` of an `ndim`-array split over the host devices."""
    spec = [None] * ndim
    spec[axis] = "b"
    return NamedSharding(MESH, PartitionSpec(*spec))


FK_CHUNK = 32768  # configurations per device per fk call (XLA materialises intermediates: cache)
FIT_CHUNK = 512  # particles (x K samples) per device per fitness call


def split(x, per_device):
    """The host batch x [n, ...] as device arrays of at most per_device * devices rows each:
    big batches are dispatched in chunks (asynchronously, so the calls overlap)."""
    step = per_device * devices
    return [put(x[s:s + step]) for s in range(0, x.shape[0], step)]


def put(x, axis=0):
    """The host array x on the devices, split along its batch axis where that divides evenly."""
    if devices > 1 and x.shape[axis] % devices == 0:
        return jax.device_put(x, batch_sharding(x.ndim, axis))
    return jax.device_put(x, jax.devices()[0])


# ---------------------------------------------------------------------------------------------
# Model: batched array maths, float32; 3-vectors are tuples or [3, ...] arrays.


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


class Robot:
    """The DH chain. Points come back component-major: [7, 3, ...batch]."""

    def __init__(self, dh):
        if len(dh) != 6:
            raise ValueError(f"robot.dh has {len(dh)} rows, want 6")
        # (sin alpha, cos alpha, d, a, offset) per joint, float32
        self.rows = np.array(
            [(math.sin(r["alpha"]), math.cos(r["alpha"]), r["d"], r["a"], r.get("offset", 0.0)) for r in dh],
            np.float32,
        )

    def trig(self, q):
        """cos and sin of theta = q + offset, joint axis first: [6, ...] each."""
        th = jnp.moveaxis(q, -1, 0) + self.rows[:, 4].reshape((6,) + (1,) * (q.ndim - 1))
        return jnp.cos(th), jnp.sin(th)

    @staticmethod
    def joint(rot, o, c, s, sa, ca, d, a):
        """T_i = T_{i-1} A_i on the rotation columns rot = (x, y, z) and the origin o (3-vectors
        of arrays): x' = c x + s y, v = c y - s x, y' = ca v + sa z, z' = ca z - sa v, and
        o' = o + R (a c, a s, d) = o + a x' + d z."""
        x, y, z = rot
        u = c * x + s * y
        v = c * y - s * x
        o = o + a * u + d * z
        return (u, ca * v + sa * z, ca * z - sa * v), o

    def points_unrolled(self, q):
        """Joint origins [7, 3, ...] of q [..., 6], the chain unrolled (the fk kernel: XLA
        fuses it into one loop)."""
        ct, st = self.trig(q)
        shape = ct.shape[1:]
        eye = jnp.broadcast_to(jnp.eye(3, dtype=F).reshape((3, 3) + (1,) * len(shape)), (3, 3) + shape)
        rot, o = (eye[0], eye[1], eye[2]), jnp.zeros((3,) + shape, F)
        pts = [o]
        for i in range(6):
            sa, ca, d, a, _ = self.rows[i]
            rot, o = self.joint(rot, o, ct[i], st[i], sa, ca, d, a)
            pts.append(o)
        return jnp.stack(pts)

    def points(self, q):
        """Joint origins [7, 3, ...] of q [..., 6]: a lax.scan over the joints. Inside the
        fitness and the env step this is what keeps XLA's CPU fusion from recomputing every
        joint frame (and its sin/cos, libm calls there) in each fusion that reads a point:
        the scan's carry and outputs are materialised. 2x the rate of the unrolled chain."""
        ct, st = self.trig(q)
        shape = ct.shape[1:]
        eye = jnp.broadcast_to(jnp.eye(3, dtype=F).reshape((3, 3) + (1,) * len(shape)), (3, 3) + shape)
        o0 = jnp.zeros((3,) + shape, F)

        def body(carry, xs):
            rot, o = carry  # rot [column, component, ...]
            c, s, row = xs
            cols, o = self.joint((rot[0], rot[1], rot[2]), o, c, s, row[0], row[1], row[2], row[3])
            return (jnp.stack(cols), o), o

        _, ps = lax.scan(body, (eye, o0), (ct, st, jnp.asarray(self.rows)))
        return jnp.concatenate([o0[None], ps])


class Wires:
    def __init__(self, wires, link_radius, safety):
        self.w = []
        for w in wires:
            o1 = tuple(np.float32(c) for c in w["from"])
            o2 = tuple(np.float32(c) for c in w["to"])
            d2 = tuple(np.float32(b - a) for a, b in zip(o1, o2))
            len2 = np.float32(dot(d2, d2))
            thr = np.float32(link_radius + w["radius"] + safety)
            self.w.append((o1, o2, d2, len2, thr))


def point_seg_d2_const(p, o1, d2, len2):
    """Squared distance from points p to the constant segment o1 -> o1 + d2."""
    if len2 > 0:
        t = jnp.clip(dot(sub(p, o1), d2) / len2, 0.0, 1.0)
        e = (o1[0] + d2[0] * t - p[0], o1[1] + d2[1] * t - p[1], o1[2] + d2[2] * t - p[2])
    else:
        e = sub(o1, p)
    return dot(e, e)


def point_seg_d2(o, p, d1, len1, nz1):
    """Squared distance from the constant point o to segments p -> p + d1 (len1 = |d1|^2)."""
    t = jnp.clip(dot(sub(o, p), d1) / jnp.where(nz1, len1, 1.0), 0.0, 1.0)
    e = (p[0] + d1[0] * t - o[0], p[1] + d1[1] * t - o[1], p[2] + d1[2] * t - o[2])
    return dot(e, e)


def segment_distance(p, q, wire):
    """Exact distance of segments p -> q to a wire: the smallest of the end-point candidates
    and, where it lies strictly inside both, the lines' critical point (`segment_distance`)."""
    o1, o2, d2, len2, _ = wire
    d1 = sub(q, p)
    len1 = dot(d1, d1)
    nz1 = len1 > 0
    best = jnp.minimum(
        jnp.minimum(point_seg_d2_const(p, o1, d2, len2), point_seg_d2_const(q, o1, d2, len2)),
        jnp.minimum(point_seg_d2(o1, p, d1, len1, nz1), point_seg_d2(o2, p, d1, len1, nz1)),
    )
    n = cross(d1, d2)
    nn = dot(n, n)
    w = sub(o1, p)
    safe = jnp.where(nn > 0, nn, 1.0)
    s = dot(cross(w, d2), n) / safe
    t = dot(cross(w, d1), n) / safe
    inside = (nn > 0) & (s > 0) & (s < 1) & (t > 0) & (t < 1)
    e = tuple(p[c] + d1[c] * s - o1[c] - d2[c] * t for c in range(3))
    best = jnp.where(inside, jnp.minimum(best, dot(e, e)), best)
    return jnp.sqrt(best)


def link_distances(pts, wires):
    """Per link p_i -> p_{i+1} of points [7, 3, ...]: the min over wires of the distance and of
    distance - threshold, [6, ...] each (+inf without wires)."""
    p = [tuple(pts[i, c] for c in range(3)) for i in range(7)]
    inf = jnp.full(pts.shape[2:], jnp.inf, F)
    dist, margin = [], []
    for i in range(6):
        d_i, m_i = inf, inf
        for w in wires.w:
            d = segment_distance(p[i], p[i + 1], w)
            d_i = jnp.minimum(d_i, d)
            m_i = jnp.minimum(m_i, d - w[4])
        dist.append(d_i)
        margin.append(m_i)
    return jnp.stack(dist), jnp.stack(margin)


class Fitness:
    def __init__(self, robot, fp):
        self.robot = robot
        self.wires = Wires(fp["wires"], fp["link_radius"], fp["safety_margin"])
        self.K = int(fp["samples"])
        if self.K < 2:
            raise ValueError("fitness.samples must be at least 2")
        self.bc = [
            tuple(np.float32(v) for v in (fp["start"][i], *fp["end_derivatives"][i][:2], fp["goal"][i],
                                          *fp["end_derivatives"][i][2:]))
            for i in range(6)
        ]
        self.eta_joint, self.eta_path = np.float32(fp["eta_joint"]), np.float32(fp["eta_path"])
        self.penalty = np.float32(fp["penalty"])
        self.batch = jax.jit(self.evaluate)

    @staticmethod
    def coeffs(bc, a6, tt):
        """`Sextic::new` in float32: a_0..a_6 of one joint (arrays a6, tt)."""
        th0, v0, acc0, tht, vt, acct = bc
        t2 = tt * tt
        t3 = t2 * tt
        t4, t5, t6 = t2 * t2, t2 * t3, t3 * t3
        a0, a1, a2 = th0, v0, acc0 * np.float32(0.5)
        h = tht - (a0 + a1 * tt + a2 * t2 + a6 * t6)
        hv = (vt - (a1 + 2.0 * a2 * tt + 6.0 * a6 * t5)) * tt
        ha = (acct - (2.0 * a2 + 30.0 * a6 * t4)) * t2
        b3 = 10.0 * h - 4.0 * hv + 0.5 * ha
        b4 = -15.0 * h + 7.0 * hv - ha
        b5 = 6.0 * h - 3.0 * hv + 0.5 * ha
        return (a0, a1, a2, b3 / t3, b4 / t4, b5 / t5, a6)

    def evaluate(self, x):
        """(f, min_clearance) of decision vectors x [n, 7] = (a6_1..a6_6, T)."""
        tt = x[:, 6]
        t = tt[:, None] * jnp.arange(self.K, dtype=F) / np.float32(self.K - 1)  # [n, K]
        q = []
        for j in range(6):
            c = [ck[:, None] if jnp.ndim(ck) else ck for ck in self.coeffs(self.bc[j], x[:, j], tt)]
            acc = c[6] + jnp.zeros_like(t)  # Horner, a_6 first
            for k in range(5, -1, -1):
                acc = acc * t + c[k]
            q.append(acc)
        q = jnp.stack(q, axis=-1)  # [n, K, 6]
        pts = self.robot.points(q)  # [7, 3, n, K]
        _, m = link_distances(pts, self.wires)
        mc = jnp.min(m, axis=(0, 2))
        sum_dtheta = jnp.sum(jnp.abs(q[:, 1:] - q[:, :-1]), axis=(1, 2))
        e = pts[6][:, :, 1:] - pts[6][:, :, :-1]
        path = jnp.sum(jnp.sqrt(jnp.sum(e * e, axis=0)), axis=-1)
        cost = self.eta_joint * sum_dtheta + self.eta_path * path
        f = jnp.where(mc >= 0, -1.0 / cost, 0.0)  # f_ob = 1 exactly when no margin is negative
        if self.penalty > 0:
            f = f + self.penalty * jnp.maximum(0.0, -mc)
        return f, mc


class Env:
    """N instances: obs [N, 30] (q, q_l, q_g, d, d_l) and the episode's step count [N]."""

    def __init__(self, robot, e):
        self.robot = robot
        self.wires = Wires(e["wires"], e["link_radius"], e["safety_margin"])
        self.step_size, self.limit = np.float32(e["step_size"]), np.float32(e["action_limit"])
        self.cap = np.float32(e["distance_cap"])
        self.max_steps = int(e["max_steps"])
        self.goal = np.asarray(e["goal"], np.float32)
        self.start = np.asarray(e["start"], np.float32)
        self.q_min, self.q_max = np.asarray(e["q_min"], np.float32), np.asarray(e["q_max"], np.float32)
        self.tol = np.float32(e["success_tolerance"])
        self.r = {k: np.float32(e[k]) for k in (
            "reward_success", "reward_out_of_range", "reward_collision", "reward_no_progress",
            "guide_gain", "guide_clip_min", "guide_clip_max", "proximity_penalty", "proximity_range")}
        self.distances = jax.jit(self.capped_distances)
        d0 = np.asarray(self.distances(jnp.asarray(self.start[None])))[0]
        self.reset_obs = np.concatenate([self.start, self.start, self.goal, d0, d0]).astype(np.float32)
        self.step_batch = jax.jit(self.step)
        self.scan = jax.jit(self.run_block)

    def capped_distances(self, q):
        """Capped per-link distances [N, 6] at q [N, 6]."""
        d, _ = link_distances(self.robot.points(q), self.wires)
        return jnp.minimum(d, self.cap).T

    def step(self, obs, steps, action):
        """One step of every instance: (obs after auto-reset, steps, next_obs, reward, kind,
        terminated, truncated)."""
        r = self.r
        n = obs.shape[0]
        q_l = obs[:, 0:6]
        q = q_l + self.step_size * jnp.clip(action, -self.limit, self.limit)
        dist, margin = link_distances(self.robot.points(q), self.wires)  # [6, N]
        m = jnp.min(margin, axis=0)
        err = q - self.goal
        err_l = q_l - self.goal
        success = jnp.sqrt(jnp.sum(err * err, axis=1)) < self.tol
        out = jnp.any((q <= self.q_min) | (q >= self.q_max), axis=1)
        collision = ~(m >= 0)
        alpha = r["guide_gain"] / jnp.clip(jnp.abs(err) / np.float32(math.pi), r["guide_clip_min"], r["guide_clip_max"])
        r_q = jnp.sum(alpha * (err_l * err_l - err * err), axis=1)
        r_o = jnp.where(r_q <= 0, r_q + r["reward_no_progress"], r_q)
        if r["proximity_penalty"] > 0:
            r_o = r_o - r["proximity_penalty"] * (1.0 - jnp.clip(m / r["proximity_range"], 0.0, 1.0))
        kind = jnp.where(success, 1, jnp.where(out, 2, jnp.where(collision, 3, 0))).astype(jnp.int32)
        reward = jnp.where(success, r["reward_success"], jnp.where(
            out, r["reward_out_of_range"], jnp.where(collision, r["reward_collision"], r_o)))
        next_obs = jnp.concatenate(
            [q, q_l, jnp.broadcast_to(self.goal, (n, 6)), jnp.minimum(dist, self.cap).T, obs[:, 18:24]], axis=1)
        steps = steps + 1
        terminated = kind != 0
        truncated = ~terminated & (steps >= self.max_steps)
        done = terminated | truncated
        new_obs = jnp.where(done[:, None], self.reset_obs, next_obs)
        return new_obs, jnp.where(done, 0, steps), next_obs, reward, kind, terminated, truncated

    def run_block(self, obs, steps, actions):
        """len(actions) steps of every instance in one scan; each step's outputs are stacked."""
        def body(carry, a):
            o, s = carry
            o, s, nxt, rew, kind, term, trunc = self.step(o, s, a)
            return (o, s), (nxt, rew, kind, term, trunc)

        (obs, steps), ys = lax.scan(body, (obs, steps), actions)
        return obs, steps, ys


class Swarm:
    def __init__(self, fitness, ps):
        self.fit = fitness
        self.pop, self.iters = int(ps["population"]), int(ps["iterations"])
        self.w, self.c1, self.c2 = np.float32(ps["inertia"]), np.float32(ps["c1"]), np.float32(ps["c2"])
        self.lo, self.hi = np.asarray(ps["lo"], np.float32), np.asarray(ps["hi"], np.float32)
        self.vmax = np.asarray(ps["vmax"], np.float32)
        self.plan = jax.jit(self.run)

    @staticmethod
    def bests(x, f, pbest_x, pbest_f):
        better = f < pbest_f
        pbest_f = jnp.where(better, f, pbest_f)
        pbest_x = jnp.where(better[:, None], x, pbest_x)
        g = jnp.argmin(pbest_f)  # the first of equal ones
        return pbest_x, pbest_f, pbest_x[g], pbest_f[g]

    def run(self, seed):
        """One plan: init, evaluate, bests; then per iteration move, evaluate, update bests."""
        n, dims = self.pop, 7
        k0, k1, key = jax.random.split(jax.random.key(seed), 3)
        x = self.lo + jax.random.uniform(k0, (n, dims), F) * (self.hi - self.lo)
        v = (2.0 * jax.random.uniform(k1, (n, dims), F) - 1.0) * self.vmax
        pbest_f = jnp.full((n,), jnp.finfo(F).max, F)
        pbest_x, pbest_f, gx, gf = self.bests(x, self.fit.evaluate(x)[0], x, pbest_f)

        def body(it, s):
            x, v, pbest_x, pbest_f, gx, gf = s
            r1, r2 = jax.random.uniform(jax.random.fold_in(key, it), (2, n, dims), F)
            v = jnp.clip(self.w * v + self.c1 * r1 * (pbest_x - x) + self.c2 * r2 * (gx - x), -self.vmax, self.vmax)
            x = jnp.clip(x + v, self.lo, self.hi)
            pbest_x, pbest_f, gx, gf = self.bests(x, self.fit.evaluate(x)[0], pbest_x, pbest_f)
            return x, v, pbest_x, pbest_f, gx, gf

        s = lax.fori_loop(0, self.iters, body, (x, v, pbest_x, pbest_f, gx, gf))
        return s[4], s[5]


# ---------------------------------------------------------------------------------------------
# Measurements.


def block(x):
    return jax.block_until_ready(x)


def timed(fn, seconds):
    """Calls fn() once untimed (compiles), then until `seconds` have passed: (calls, elapsed)."""
    block(fn())
    calls, t0 = 0, time.perf_counter()
    while True:
        block(fn())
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
    fk = jax.jit(robot.points_unrolled)
    chk = P["checks"]["fk"]
    err = max_abs(np.moveaxis(np.asarray(fk(jnp.asarray(chk["q"], F))), -1, 0), chk["points"])
    out = []
    for n in (int(v) for v in P["sizes"]["fk"]):
        qs = split(rng.uniform(-math.pi, math.pi, (n, 6)).astype(np.float32), FK_CHUNK)
        calls, el = timed(lambda: [fk(q) for q in qs], seconds)
        out.append({"n": n, "per_s": n * calls / el, "max_abs_err_cm": err})
        log(f"jax fk n={n}: {n * calls / el:.4g} configs/s, max err {err:.3g} cm")
    return out


def bench_fitness(P, fit, seconds, rng):
    chk = P["checks"]["fitness"]
    f, mc = (np.asarray(a) for a in fit.batch(jnp.asarray(chk["x"], F)))
    ef = max_abs(f, chk["f"])
    pairs = [(a, b) for a, b in zip(mc, chk["min_clearance"]) if b is not None and math.isfinite(b)]
    ec = max(abs(float(a) - b) for a, b in pairs) if pairs else 0.0
    if any((b is None) != (not np.isfinite(a)) for a, b in zip(mc, chk["min_clearance"])):
        ec = float("inf")
    mism = int(sum((float(a) < 0) != (b < 0) for a, b in zip(f, chk["f"])))
    ps = P["pso"]
    out = []
    for n in (int(v) for v in P["sizes"]["fitness"]):
        xs = split(rng.uniform(ps["lo"], ps["hi"], (n, 7)).astype(np.float32), FIT_CHUNK)
        calls, el = timed(lambda: [fit.batch(x) for x in xs], seconds)
        out.append({"n": n, "per_s": n * calls / el, "max_abs_err_f": ef,
                    "max_abs_err_clearance": ec, "f_ob_mismatches": mism})
        log(f"jax fitness n={n}: {n * calls / el:.4g} evals/s, err f {ef:.3g}, "
            f"clearance {ec:.3g}, f_ob mismatches {mism}")
    return out


def bench_env(P, env, seconds, rng):
    chk = P["checks"]["env"]
    q = jnp.asarray(chk["q"], F)
    m = q.shape[0]
    d = env.distances(q)
    obs = jnp.concatenate([q, q, jnp.tile(jnp.asarray(env.goal), (m, 1)), d, d], axis=1)
    res = env.step_batch(obs, jnp.zeros(m, jnp.int32), jnp.asarray(chk["action"], F))
    eo = max_abs(res[2], chk["next_obs"])
    er = max_abs(res[3], chk["reward"])
    ek = int(np.sum(np.asarray(res[4]) != np.asarray(chk["kind"])))
    blk = args.env_block
    out = []
    for n in (int(v) for v in P["sizes"]["env"]):
        actions = put(rng.uniform(-1, 1, (blk, n, 6)).astype(np.float32), axis=1)
        state = [put(np.tile(env.reset_obs, (n, 1))), put(np.zeros(n, np.int32))]

        def run():
            o, s, ys = env.scan(state[0], state[1], actions)
            state[0], state[1] = o, s
            return ys

        calls, el = timed(run, seconds)
        rate = n * blk * calls / el
        out.append({"n": n, "per_s": rate, "max_abs_err_obs": eo, "max_abs_err_reward": er, "kind_mismatches": ek})
        log(f"jax env n={n}: {rate:.4g} steps/s ({blk} steps per scan), err obs {eo:.3g}, "
            f"reward {er:.3g}, kind mismatches {ek}")
    return out


def bench_pso(P, swarm, seconds):
    block(swarm.plan(np.int32(0)))  # compile
    times, bests = [], []
    t_all = time.perf_counter()
    i = 1
    while len(times) < 3 or time.perf_counter() - t_all < seconds:
        t0 = time.perf_counter()
        _, gf = block(swarm.plan(np.int32(i)))
        times.append(time.perf_counter() - t0)
        bests.append(float(gf))
        i += 1
    p50 = float(np.median(times))
    log(f"jax pso {swarm.pop}x{swarm.iters}: p50 {p50:.4g} s over {len(times)} plans, best f {min(bests):.6g}")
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
    split = f", batch over {devices} host devices" if devices > 1 else ""
    res = {"peer": f"JAX {jax.__version__} ({jax.default_backend()}, float32, {threads} thread{'s' if threads != 1 else ''}{split})"}
    fit = Fitness(robot, P["fitness"]) if ("fitness" in what or "pso" in what) else None
    if "fk" in what:
        res["fk"] = bench_fk(P, robot, seconds, rng)
    if "fitness" in what:
        res["fitness"] = bench_fitness(P, fit, seconds, rng)
    if "env" in what:
        res["env"] = bench_env(P, Env(robot, P["env"]), seconds, rng)
    if "pso" in what:
        res["pso"] = bench_pso(P, Swarm(fit, P["pso"]), seconds)
    print(json.dumps(finite(res), allow_nan=False))


if __name__ == "__main__":
    try:
        main()
    except Exception as e:  # noqa: BLE001
        print(f"kernels_jax.py: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)
