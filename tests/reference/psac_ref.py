#!/usr/bin/env python3
"""Independent float64 reference for the P-SAC model (SPEC.md sections 1-5).

Written from /work/shared/spec/SPEC.md and the config file only, without reading the Rust
sources, so that it can cross-check them. Pure standard library (math, json, sys, tomllib,
argparse, random, copy, os); every number is a Python float (IEEE-754 double).

Usage
    python3 tests/reference/psac_ref.py OP --config configs/paper.toml < in.jsonl > out.jsonl
    python3 tests/reference/psac_ref.py selftest [--config configs/paper.toml]

OP is one of fk | segdist | sextic | fitness | reward. One JSON object per input line, one JSON
output line per input line, in order. A line that cannot be parsed or evaluated gives
{"error": "..."}. Floats are printed by json.dumps (shortest round-trip repr).

Conventions
    Units: cm, rad, s.
    fk       {"q":[6]} -> {"points":[p_0..p_6]}; p_0 = base origin. Standard DH:
             A_i = Rz(q_i + offset_i) . Tz(d_i) . Tx(a_i) . Rx(alpha_i), T_0 = I, T_i = T_{i-1} A_i,
             p_i = T_i[0:3, 3]; every product is an explicit 4x4 matrix product.
    segdist  {"p1","q1","p2","q2"} -> {"distance"}: exact minimum distance between the closed
             segments p1->q1 and p2->q2 (closest-point routine after Ericsson, Real-Time Collision
             Detection 5.1.9, clamped, degenerate and parallel cases handled; the line-line
             parameter is computed from the cross product n = d1 x d2 for accuracy).
    sextic   theta(t) = sum_k a_k t^k, k = 0..6; a6 and T given; a0..a5 from the six boundary
             conditions (position, velocity, acceleration at t = 0 and t = T), solved by Gaussian
             elimination with partial pivoting (no closed form).
    fitness  x = (a6_1..a6_6, T). K = pso.samples samples t_k = T*k/(K-1), k = 0..K-1.
             Link i is the segment p_{i-1} -> p_i (i = 1..6). Threshold per wire
             r_L + r_w + r_safe; link touches wire when segdist < threshold.
             f_ob = 1 collision-free, 0 collision (any sample, link, wire).
             f = -f_ob / (eta1 * sum_i dtheta_i + eta2 * dL); f = +0.0 when f_ob = 0;
             if pso.penalty > 0 and min_clearance < 0: f += penalty * (-min_clearance).
             min_clearance = min over samples, links, wires of (segdist - threshold); null if
             there are no wires. A zero denominator (no motion at all) is reported as an error.
    reward   SPEC section 5, checked in order success, out_of_range, collision, none.
             d[i] = min over wires of segdist(link_i, wire) at q (raw distance, not minus the
             threshold); null entries when there are no wires.
    Wires    Override "wires": [[[x,y,z],[x,y,z]], ...] use scenario.wire_radius. Config wires
             ([[scenario.wires]] from/to) use their own "radius" when present, else
             scenario.wire_radius.
"""

import argparse
import copy
import json
import math
import os
import random
import sys
import tomllib

# ----------------------------------------------------------------------------------------------
# Small vector helpers (3-vectors as Python lists)
# ----------------------------------------------------------------------------------------------


def vsub(u, v):
    return [u[0] - v[0], u[1] - v[1], u[2] - v[2]]


def vadd_scaled(p, d, s):
    return [p[0] + s * d[0], p[1] + s * d[1], p[2] + s * d[2]]


def vdot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def vcross(u, v):
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def vnorm(u):
    return math.sqrt(vdot(u, u))


def clamp01(x):
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


# ----------------------------------------------------------------------------------------------
# Forward kinematics (SPEC section 1)
# ----------------------------------------------------------------------------------------------


def mat4_mul(A, B):
    """Explicit 4x4 product A.B."""
    return [[sum(A[i][k] * B[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def mat_rz(th):
    c, s = math.cos(th), math.sin(th)
    return [[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]


def mat_rx(al):
    c, s = math.cos(al), math.sin(al)
    return [[1.0, 0.0, 0.0, 0.0], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]]


def mat_tz(d):
    return [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, d], [0.0, 0.0, 0.0, 1.0]]


def mat_tx(a):
    return [[1.0, 0.0, 0.0, a], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]


def fk_points(q, dh):
    """Joint origins p_0..p_n for joint vector q and DH rows dh (list of dicts)."""
    if len(q) != len(dh):
        raise ValueError("q has %d entries, the DH table %d rows" % (len(q), len(dh)))
    T = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
    pts = [[T[0][3], T[1][3], T[2][3]]]
    for qi, row in zip(q, dh):
        A = mat4_mul(mat4_mul(mat4_mul(mat_rz(qi + row["offset"]), mat_tz(row["d"])),
                              mat_tx(row["a"])), mat_rx(row["alpha"]))
        T = mat4_mul(T, A)
        pts.append([T[0][3], T[1][3], T[2][3]])
    return pts


# ----------------------------------------------------------------------------------------------
# Segment-segment distance (SPEC section 2)
# ----------------------------------------------------------------------------------------------

# A segment with squared length at or below this (cm^2) is treated as a point.
ZERO_LEN2 = 1e-24
# Segments with |d1 x d2|^2 <= PARALLEL_REL * |d1|^2 |d2|^2 (sin^2 of the angle) are parallel.
PARALLEL_REL = 1e-26


def closest_points_segments(p1, q1, p2, q2):
    """Closest points c1 = p1 + s d1, c2 = p2 + t d2 and (s, t), after Ericsson 5.1.9.

    Minimises |p1 + s d1 - p2 - t d2|^2 over s, t in [0, 1]. The unclamped line-line s is
    computed as ((n x d2) . r) / (n . n), n = d1 x d2, which equals Ericsson's
    (b f - c e) / (a e - b^2) (Lagrange identity) without its cancellation for small angles.
    """
    d1 = vsub(q1, p1)
    d2 = vsub(q2, p2)
    r = vsub(p1, p2)
    a = vdot(d1, d1)
    e = vdot(d2, d2)
    f = vdot(d2, r)
    if a <= ZERO_LEN2 and e <= ZERO_LEN2:
        s = t = 0.0
    elif a <= ZERO_LEN2:
        s = 0.0
        t = clamp01(f / e)
    else:
        c = vdot(d1, r)
        if e <= ZERO_LEN2:
            t = 0.0
            s = clamp01(-c / a)
        else:
            b = vdot(d1, d2)
            n = vcross(d1, d2)
            denom = vdot(n, n)
            if denom > PARALLEL_REL * a * e:
                s = clamp01(vdot(vcross(n, d2), r) / denom)
            else:
                s = 0.0  # parallel: any start works, the clamping below fixes it up
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = clamp01((b - c) / a)
    c1 = vadd_scaled(p1, d1, s)
    c2 = vadd_scaled(p2, d2, t)
    return c1, c2, s, t


def segdist(p1, q1, p2, q2):
    c1, c2, _, _ = closest_points_segments(p1, q1, p2, q2)
    return vnorm(vsub(c1, c2))


# ----------------------------------------------------------------------------------------------
# Sextic trajectory (SPEC section 3)
# ----------------------------------------------------------------------------------------------


def solve_linear(M, rhs):
    """Gaussian elimination with partial pivoting; M is n x n (list of lists), returns x."""
    n = len(M)
    A = [list(map(float, M[i])) + [float(rhs[i])] for i in range(n)]
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(A[r][col]))
        if A[piv][col] == 0.0:
            raise ValueError("singular linear system")
        if piv != col:
            A[col], A[piv] = A[piv], A[col]
        for r in range(col + 1, n):
            m = A[r][col] / A[col][col]
            if m != 0.0:
                for k in range(col, n + 1):
                    A[r][k] -= m * A[col][k]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        acc = A[i][n]
        for k in range(i + 1, n):
            acc -= A[i][k] * x[k]
        x[i] = acc / A[i][i]
    return x


def sextic_coeffs(th0, dth0, ddth0, thT, dthT, ddthT, a6, T):
    """[a0..a6] of the sextic with the given end conditions, a6 and duration T."""
    if not (T > 0.0) or not math.isfinite(T):
        raise ValueError("T must be positive and finite, got %r" % (T,))
    T2, T3, T4, T5, T6 = T ** 2, T ** 3, T ** 4, T ** 5, T ** 6
    M = [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],                   # theta(0)
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],                   # theta'(0)
        [0.0, 0.0, 2.0, 0.0, 0.0, 0.0],                   # theta''(0)
        [1.0, T, T2, T3, T4, T5],                         # theta(T)
        [0.0, 1.0, 2.0 * T, 3.0 * T2, 4.0 * T3, 5.0 * T4],  # theta'(T)
        [0.0, 0.0, 2.0, 6.0 * T, 12.0 * T2, 20.0 * T3],     # theta''(T)
    ]
    rhs = [th0, dth0, ddth0,
           thT - a6 * T6,
           dthT - 6.0 * a6 * T5,
           ddthT - 30.0 * a6 * T4]
    return solve_linear(M, rhs) + [float(a6)]


def poly_eval(c, t):
    acc = 0.0
    for ck in reversed(c):
        acc = acc * t + ck
    return acc


def poly_deriv(c):
    return [k * c[k] for k in range(1, len(c))]


# ----------------------------------------------------------------------------------------------
# Config and scenario
# ----------------------------------------------------------------------------------------------


def vec(x, n, name):
    if not isinstance(x, list) or len(x) != n:
        raise ValueError("%s must be a list of %d numbers" % (name, n))
    out = []
    for v in x:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError("%s must contain numbers" % name)
        out.append(float(v))
    return out


class Model:
    def __init__(self, cfg):
        rob, scen, traj = cfg["robot"], cfg["scenario"], cfg["trajectory"]
        self.dh = [{"alpha": float(r["alpha"]), "d": float(r["d"]), "a": float(r["a"]),
                    "offset": float(r.get("offset", 0.0))} for r in rob["dh"]]
        self.n = len(self.dh)
        self.q_min = vec(rob["q_min"], self.n, "robot.q_min")
        self.q_max = vec(rob["q_max"], self.n, "robot.q_max")
        self.r_link = float(rob["link_radius"])
        self.q_s = vec(scen["start"], self.n, "scenario.start")
        self.q_g = vec(scen["goal"], self.n, "scenario.goal")
        self.r_wire = float(scen["wire_radius"])
        self.r_safe = float(scen["safety_margin"])
        self.wires = [(vec(w["from"], 3, "wire.from"), vec(w["to"], 3, "wire.to"),
                       float(w.get("radius", self.r_wire))) for w in scen.get("wires", [])]
        self.v0 = vec(traj["start_velocity"], self.n, "trajectory.start_velocity")
        self.acc0 = vec(traj["start_acceleration"], self.n, "trajectory.start_acceleration")
        self.vT = vec(traj["goal_velocity"], self.n, "trajectory.goal_velocity")
        self.accT = vec(traj["goal_acceleration"], self.n, "trajectory.goal_acceleration")
        pso, env = cfg["pso"], cfg["env"]
        self.K = int(pso["samples"])
        self.eta1 = float(pso["eta1"])
        self.eta2 = float(pso["eta2"])
        self.penalty = float(pso.get("penalty", 0.0))
        reward = cfg["reward"]
        self.env = {"success_tolerance": float(env["success_tolerance"])}
        self.env.update({k: float(reward[k]) for k in (
            "reward_success", "reward_out_of_range", "reward_collision",
            "reward_no_progress", "guide_gain", "guide_clip_min", "guide_clip_max")})

    def wires_from(self, obj):
        """Wires of a request: the override in obj["wires"] or the config's."""
        if "wires" not in obj or obj["wires"] is None:
            return self.wires
        ws = obj["wires"]
        if not isinstance(ws, list):
            raise ValueError("wires must be a list of [[x,y,z],[x,y,z]]")
        out = []
        for w in ws:
            if not isinstance(w, list) or len(w) != 2:
                raise ValueError("each wire must be [[x,y,z],[x,y,z]]")
            out.append((vec(w[0], 3, "wire start"), vec(w[1], 3, "wire end"), self.r_wire))
        return out

    def link_wire_distances(self, pts, wires):
        """dist[i][w] = segdist(link i+1, wire w)."""
        return [[segdist(pts[i], pts[i + 1], w[0], w[1]) for w in wires]
                for i in range(len(pts) - 1)]


# ----------------------------------------------------------------------------------------------
# Operations
# ----------------------------------------------------------------------------------------------


def op_fk(m, obj):
    q = vec(obj["q"], m.n, "q")
    return {"points": fk_points(q, m.dh)}


def op_segdist(m, obj):
    p1, q1 = vec(obj["p1"], 3, "p1"), vec(obj["q1"], 3, "q1")
    p2, q2 = vec(obj["p2"], 3, "p2"), vec(obj["q2"], 3, "q2")
    return {"distance": segdist(p1, q1, p2, q2)}


def op_sextic(m, obj):
    keys = ("theta0", "dtheta0", "ddtheta0", "thetaT", "dthetaT", "ddthetaT", "a6", "T")
    args = [vec([obj[k]], 1, k)[0] for k in keys]
    ts = obj.get("t", [])
    ts = vec(ts, len(ts) if isinstance(ts, list) else -1, "t")
    c = sextic_coeffs(*args)
    c1 = poly_deriv(c)
    c2 = poly_deriv(c1)
    return {"coeffs": c,
            "theta": [poly_eval(c, t) for t in ts],
            "dtheta": [poly_eval(c1, t) for t in ts],
            "ddtheta": [poly_eval(c2, t) for t in ts]}


def op_fitness(m, obj):
    x = vec(obj["x"], m.n + 1, "x")
    q_s = vec(obj["q_s"], m.n, "q_s") if "q_s" in obj else m.q_s
    q_g = vec(obj["q_g"], m.n, "q_g") if "q_g" in obj else m.q_g
    wires = m.wires_from(obj)
    T = x[m.n]
    K = m.K
    if K < 2:
        raise ValueError("pso.samples must be at least 2")
    coeffs = [sextic_coeffs(q_s[i], m.v0[i], m.acc0[i], q_g[i], m.vT[i], m.accT[i], x[i], T)
              for i in range(m.n)]
    f_ob = 1
    min_clear = None
    dtheta = [0.0] * m.n
    dL = 0.0
    prev_q = prev_p6 = None
    for k in range(K):
        t = T * k / (K - 1)
        q = [poly_eval(coeffs[i], t) for i in range(m.n)]
        pts = fk_points(q, m.dh)
        for i in range(m.n):
            for (a, b, rw) in wires:
                clear = segdist(pts[i], pts[i + 1], a, b) - (m.r_link + rw + m.r_safe)
                if clear < 0.0:
                    f_ob = 0
                if min_clear is None or clear < min_clear:
                    min_clear = clear
        if prev_q is not None:
            for i in range(m.n):
                dtheta[i] += abs(q[i] - prev_q[i])
            dL += vnorm(vsub(pts[-1], prev_p6))
        prev_q, prev_p6 = q, pts[-1]
    s = sum(dtheta)
    denom = m.eta1 * s + m.eta2 * dL
    if f_ob == 0:
        f = 0.0
    else:
        if denom == 0.0:
            raise ValueError("zero path length: eta1*sum_dtheta + eta2*dL = 0")
        f = -1.0 / denom
    if m.penalty > 0.0 and min_clear is not None and min_clear < 0.0:
        f += m.penalty * (-min_clear)
    return {"f_ob": f_ob, "dtheta": dtheta, "sum_dtheta": s, "dL": dL, "f": f,
            "min_clearance": min_clear}


def op_reward(m, obj):
    q_l = vec(obj["q_l"], m.n, "q_l")
    q = vec(obj["q"], m.n, "q")
    q_g = vec(obj["q_g"], m.n, "q_g") if "q_g" in obj else m.q_g
    wires = m.wires_from(obj)
    env = m.env
    pts = fk_points(q, m.dh)
    dist = m.link_wire_distances(pts, wires)
    d = [min(row) if row else None for row in dist]
    collide = any(dist[i][w] < m.r_link + wires[w][2] + m.r_safe
                  for i in range(m.n) for w in range(len(wires)))
    if math.sqrt(sum((q[i] - q_g[i]) ** 2 for i in range(m.n))) < env["success_tolerance"]:
        kind, r = "success", env["reward_success"]
    elif any(q[i] <= m.q_min[i] or q[i] >= m.q_max[i] for i in range(m.n)):
        kind, r = "out_of_range", env["reward_out_of_range"]
    elif collide:
        kind, r = "collision", env["reward_collision"]
    else:
        kind = "none"
        r_q = 0.0
        for i in range(m.n):
            x = abs(q[i] - q_g[i]) / math.pi
            x = min(max(x, env["guide_clip_min"]), env["guide_clip_max"])
            alpha = env["guide_gain"] / x
            r_q += alpha * ((q_l[i] - q_g[i]) ** 2 - (q[i] - q_g[i]) ** 2)
        r = r_q + (env["reward_no_progress"] if r_q <= 0.0 else 0.0)
    return {"reward": r, "kind": kind, "terminated": kind != "none", "d": d}


OPS = {"fk": op_fk, "segdist": op_segdist, "sextic": op_sextic,
       "fitness": op_fitness, "reward": op_reward}


# ----------------------------------------------------------------------------------------------
# Self-test
# ----------------------------------------------------------------------------------------------


def point_seg_dist(p, a, b):
    """Distance from point p to segment a->b (used only by the brute-force checker)."""
    d = vsub(b, a)
    dd = vdot(d, d)
    t = 0.0 if dd == 0.0 else clamp01(vdot(vsub(p, a), d) / dd)
    return vnorm(vsub(p, vadd_scaled(a, d, t)))


def brute_segdist(p1, q1, p2, q2, grid=40):
    """Independent checks of the segment distance.

    Returns (grid_min, golden_min):
      grid_min   min of |P(s_i) - Q(t_j)| over a (grid+1)^2 grid, an upper bound on the true
                 minimum, within (L1 + L2) / (2 grid) of it;
      golden_min golden-section minimum over s of g(s) = dist(P(s), segment 2); g is convex
                 (partial minimum of a jointly convex function), so this converges to the
                 true minimum.
    """
    d1, d2 = vsub(q1, p1), vsub(q2, p2)
    P = [vadd_scaled(p1, d1, i / grid) for i in range(grid + 1)]
    Q = [vadd_scaled(p2, d2, j / grid) for j in range(grid + 1)]
    gmin = min(vnorm(vsub(a, b)) for a in P for b in Q)

    def g(s):
        return point_seg_dist(vadd_scaled(p1, d1, s), p2, q2)

    lo, hi = 0.0, 1.0
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - phi * (hi - lo), lo + phi * (hi - lo)
    f1, f2 = g(x1), g(x2)
    for _ in range(90):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - phi * (hi - lo)
            f1 = g(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + phi * (hi - lo)
            f2 = g(x2)
    golden = min(f1, f2, g(0.0), g(1.0), g(lo), g(hi))
    return gmin, golden


def _segdist_cases(rng, n):
    """n test cases (name, p1, q1, p2, q2): random and each degenerate family."""
    def rp(scale=10.0):
        return [rng.uniform(-scale, scale) for _ in range(3)]

    def rint(scale=5):
        return [float(rng.randint(-scale, scale)) for _ in range(3)]

    def unit():
        while True:
            v = rp(1.0)
            nv = vnorm(v)
            if 0.1 < nv <= 1.0:
                return [c / nv for c in v]

    def perp(u):
        w = vcross(u, unit())
        nw = vnorm(w)
        return [c / nw for c in w]

    families = ["random", "random_int", "parallel", "parallel_int", "collinear_overlap",
                "collinear_disjoint", "zero_one", "zero_both", "crossing", "near_parallel",
                "shared_endpoint", "touching_T"]
    cases = []
    for k in range(n):
        fam = families[k % len(families)]
        if fam == "random":
            c = (rp(), rp(), rp(), rp())
        elif fam == "random_int":
            c = (rint(), rint(), rint(), rint())
        elif fam == "parallel":
            u = unit()
            a = rp()
            off = vadd_scaled(vadd_scaled(a, perp(u), rng.uniform(0, 5)), u, rng.uniform(-8, 8))
            l1, l2 = rng.uniform(0.5, 8), rng.uniform(0.5, 8)
            sgn = rng.choice([1.0, -1.0])
            c = (a, vadd_scaled(a, u, l1), off, vadd_scaled(off, u, sgn * l2))
        elif fam == "parallel_int":
            a = rint()
            axis = rng.randrange(3)
            q1 = list(a)
            q1[axis] += float(rng.randint(1, 6))
            o = [a[i] + float(rng.randint(-3, 3)) for i in range(3)]
            q2 = list(o)
            q2[axis] += float(rng.choice([-1, 1]) * rng.randint(1, 6))
            c = (a, q1, o, q2)
        elif fam == "collinear_overlap":
            u, a = unit(), rp()
            s0, s1 = sorted([rng.uniform(-5, 5), rng.uniform(-5, 5)])
            t0 = rng.uniform(s0, s1)
            t1 = rng.uniform(t0, t0 + 6)
            c = (vadd_scaled(a, u, s0), vadd_scaled(a, u, s1),
                 vadd_scaled(a, u, t1), vadd_scaled(a, u, t0))
        elif fam == "collinear_disjoint":
            u, a = unit(), rp()
            s1 = rng.uniform(0.5, 5)
            gap = rng.uniform(0.1, 5)
            t1 = rng.uniform(0.5, 5)
            c = (a, vadd_scaled(a, u, s1), vadd_scaled(a, u, s1 + gap + t1),
                 vadd_scaled(a, u, s1 + gap))
        elif fam == "zero_one":
            a, p, q = rp(), rp(), rp()
            c = (a, list(a), p, q) if rng.random() < 0.5 else (p, q, a, list(a))
        elif fam == "zero_both":
            a, b = rp(), rp()
            c = (a, list(a), b, list(b))
        elif fam == "crossing":
            x = rp()
            u, v = unit(), unit()
            c = (vadd_scaled(x, u, -rng.uniform(0.1, 5)), vadd_scaled(x, u, rng.uniform(0.1, 5)),
                 vadd_scaled(x, v, -rng.uniform(0.1, 5)), vadd_scaled(x, v, rng.uniform(0.1, 5)))
        elif fam == "near_parallel":
            u = unit()
            w = perp(u)
            a = rp()
            eps = 10.0 ** rng.uniform(-12, -3)
            v = [u[i] + eps * w[i] for i in range(3)]
            off = vadd_scaled(a, perp(u), rng.uniform(0, 3))
            c = (a, vadd_scaled(a, u, rng.uniform(1, 8)), off, vadd_scaled(off, v, rng.uniform(1, 8)))
        elif fam == "shared_endpoint":
            a = rp()
            c = (a, rp(), list(a), rp())
        else:  # touching_T: an endpoint of segment 2 lies inside segment 1
            a, b = rp(), rp()
            x = vadd_scaled(a, vsub(b, a), rng.uniform(0, 1))
            c = (a, b, x, rp())
        cases.append((fam,) + c)
    return cases


def selftest(m):
    failures = []
    rng = random.Random(20240611)

    # 1. segment distance against brute force
    n_cases = 2000
    worst_golden = 0.0
    worst_grid_gap = 0.0
    fam_count = {}
    for fam, p1, q1, p2, q2 in _segdist_cases(rng, n_cases):
        fam_count[fam] = fam_count.get(fam, 0) + 1
        d = segdist(p1, q1, p2, q2)
        d_sym = segdist(p2, q2, p1, q1)
        d_rev = segdist(q1, p1, q2, p2)
        gmin, golden = brute_segdist(p1, q1, p2, q2)
        L = vnorm(vsub(q1, p1)) + vnorm(vsub(q2, p2))
        scale = 1.0 + max(vnorm(p) for p in (p1, q1, p2, q2))
        tol = 1e-9 * scale
        bad = []
        if not d <= gmin + tol:
            bad.append("above grid min %r" % gmin)
        if not gmin - d <= L / 80.0 + tol:
            bad.append("grid min %r too far above" % gmin)
        if not abs(d - golden) <= tol:
            bad.append("golden %r" % golden)
        if not (abs(d - d_sym) <= tol and abs(d - d_rev) <= tol):
            bad.append("not symmetric %r %r" % (d_sym, d_rev))
        if fam in ("collinear_overlap", "crossing", "shared_endpoint", "touching_T") and d > tol:
            bad.append("should be 0")
        worst_golden = max(worst_golden, abs(d - golden) / scale)
        worst_grid_gap = max(worst_grid_gap, d - gmin)
        if bad:
            failures.append("segdist %s %r: d=%r: %s" % (fam, (p1, q1, p2, q2), d, "; ".join(bad)))
    # hand cases with known answers
    known = [
        (([0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]), 1.0),        # parallel, overlapping
        (([0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 1, 0]), math.sqrt(2)),  # parallel, disjoint
        (([0, 0, 0], [1, 0, 0], [3, 0, 0], [2, 0, 0]), 1.0),        # collinear disjoint
        (([0, 0, 0], [2, 0, 0], [1, 0, 0], [3, 0, 0]), 0.0),        # collinear overlap
        (([0, 0, 0], [0, 0, 0], [1, 1, 1], [1, 1, 1]), math.sqrt(3)),  # two points
        (([0, 0, 5], [0, 0, 5], [-1, 0, 0], [1, 0, 0]), 5.0),       # point over segment
        (([-1, 0, 0], [1, 0, 0], [0, -1, 2], [0, 1, 2]), 2.0),      # skew crossing
        (([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]), 0.0),      # crossing
        (([0, 0, 0], [1, 0, 0], [2, -1, 0], [2, 1, 0]), 1.0),       # T, no contact
    ]
    for (p1, q1, p2, q2), want in known:
        fl = [list(map(float, v)) for v in (p1, q1, p2, q2)]
        got = segdist(*fl)
        if abs(got - want) > 1e-12:
            failures.append("segdist known %r: got %r want %r" % ((p1, q1, p2, q2), got, want))
    print("segdist: %d brute-force cases (%s), %d known cases; max |d - golden|/scale = %.3g, "
          "max (d - grid min) = %.3g"
          % (n_cases, ", ".join("%s %d" % kv for kv in sorted(fam_count.items())), len(known),
             worst_golden, worst_grid_gap))

    # 2. sextic boundary conditions substituted back
    worst_bc = 0.0
    worst_closed = 0.0
    n_sext = 500
    for k in range(n_sext):
        zero_ends = k % 2 == 1
        th0, thT = rng.uniform(-4, 4), rng.uniform(-4, 4)
        if zero_ends:
            dth0 = ddth0 = dthT = ddthT = 0.0
        else:
            dth0, ddth0 = rng.uniform(-2, 2), rng.uniform(-3, 3)
            dthT, ddthT = rng.uniform(-2, 2), rng.uniform(-3, 3)
        T = rng.uniform(0.5, 6.0)
        a6 = rng.uniform(-1, 1) * 3.0 / T ** 6
        c = sextic_coeffs(th0, dth0, ddth0, thT, dthT, ddthT, a6, T)
        c1 = poly_deriv(c)
        c2 = poly_deriv(c1)
        got = [poly_eval(c, 0.0), poly_eval(c1, 0.0), poly_eval(c2, 0.0),
               poly_eval(c, T), poly_eval(c1, T), poly_eval(c2, T)]
        want = [th0, dth0, ddth0, thT, dthT, ddthT]
        scale = 1.0 + max(abs(v) for v in want)
        err = max(abs(g - w) for g, w in zip(got, want)) / scale
        worst_bc = max(worst_bc, err)
        if err > 1e-9:
            failures.append("sextic bc %r: got %r want %r" % ((th0, dth0, ddth0, thT, dthT, ddthT,
                                                               a6, T), got, want))
        if zero_ends:  # SPEC section 3 reduced form, as a cross-check only
            for j in range(11):
                t = T * j / 10
                s = t / T
                ref = th0 + (thT - th0) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5) \
                    + a6 * t ** 3 * (t - T) ** 3
                e = abs(poly_eval(c, t) - ref) / scale
                worst_closed = max(worst_closed, e)
                if e > 1e-9:
                    failures.append("sextic reduced form at t=%r: %r vs %r"
                                    % (t, poly_eval(c, t), ref))
    print("sextic: %d cases; max boundary-condition error (relative) = %.3g; "
          "max deviation from SPEC reduced form = %.3g" % (n_sext, worst_bc, worst_closed))

    # 3. paper check (SPEC section 1) and spec-derived scenario facts (SPEC section 2)
    p_s = fk_points(m.q_s, m.dh)[-1]
    p_g = fk_points(m.q_g, m.dh)[-1]
    es = vnorm(vsub(p_s, [50.0, 0.0, 0.0]))
    eg = vnorm(vsub(p_g, [0.0, 50.0, 0.0]))
    if es > 0.01:
        failures.append("fk(q_s) = %r, not [50,0,0] within 0.01" % p_s)
    if eg > 0.01:
        failures.append("fk(q_g) = %r, not [0,50,0] within 0.01" % p_g)
    print("paper fk: p6(q_s) = %r (err %.4g), p6(q_g) = %r (err %.4g)" % (p_s, es, p_g, eg))
    if m.wires:
        dg = m.link_wire_distances(fk_points(m.q_g, m.dh), m.wires)
        d4 = min(dg[3])
        print("goal link-4 distance to wire: %.4f (SPEC: 12.36)" % d4)
        if abs(d4 - 12.36) > 0.01:
            failures.append("goal link 4 distance %r, SPEC says 12.36" % d4)
        # densely sampled (2001 samples), since SPEC's 0.2 is about the continuous path
        dense = copy.copy(m)
        dense.K = 2001
        straight = op_fitness(dense, {"x": [0.0] * m.n + [5.0]})
        worst = straight["min_clearance"] + m.r_link + m.r_wire + m.r_safe
        print("straight path (a6 = 0, 2001 samples): f_ob = %d, closest link-wire distance "
              "%.4f (SPEC: < 0.2)" % (straight["f_ob"], worst))
        if straight["f_ob"] != 0 or not worst < 0.2:
            failures.append("straight path should pass within 0.2 of the wire: %r" % straight)

    if failures:
        print("SELFTEST FAILED: %d failure(s)" % len(failures))
        for f in failures[:50]:
            print("  " + f)
        return 1
    print("SELFTEST PASSED")
    return 0


# ----------------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------------


def main(argv):
    default_cfg = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                               "..", "..", "configs", "paper.toml")
    ap = argparse.ArgumentParser(description="P-SAC float64 reference (SPEC.md sections 1-5)")
    ap.add_argument("op", choices=sorted(OPS) + ["selftest"])
    ap.add_argument("--config", default=default_cfg)
    args = ap.parse_args(argv)
    with open(args.config, "rb") as fh:
        model = Model(tomllib.load(fh))
    if args.op == "selftest":
        return selftest(model)
    fn = OPS[args.op]
    out = sys.stdout
    for line in sys.stdin:
        try:
            obj = json.loads(line)
            if not isinstance(obj, dict):
                raise ValueError("input line is not a JSON object")
            res = fn(model, obj)
        except KeyError as exc:
            res = {"error": "missing key %s" % exc}
        except Exception as exc:  # noqa: BLE001 - every failure becomes an error line
            res = {"error": "%s: %s" % (type(exc).__name__, exc)}
        try:
            text = json.dumps(res, allow_nan=False)
        except ValueError as exc:
            text = json.dumps({"error": "non-finite result: %s" % exc})
        out.write(text + "\n")
    out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
