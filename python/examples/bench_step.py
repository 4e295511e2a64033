"""Throughput of psac.VecEnv.step from Python, beside the same env stepped in a Rust loop in
the same process and beside the numpy peer env (benches/peers/kernels_numpy.py, run by
`psac bench env --peer`).

    python python/examples/bench_step.py --psac target/debug/psac > docs/results/python/report.md

Each rate is env-steps/s (instances x vector steps / wall time), the best of --repeats timed
runs of --steps vector steps after a warm-up, with one fixed batch of random actions in
[-1, 1] (so the policy costs nothing in any of them). Rows: both CPU engines at N = 1024 and
16384.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

import psac


def python_rate(env, actions, steps, repeats):
    env.reset(seed=0)
    for _ in range(3):
        env.step(actions)
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        best = max(best, env.num_envs * steps / (time.perf_counter() - t))
    return best


def rust_rate(env, actions, steps, repeats):
    env.reset(seed=0)
    env.rust_step_seconds(actions, 3)
    return max(env.num_envs * steps / env.rust_step_seconds(actions, steps) for _ in range(repeats))


def numpy_peer(psac_bin, config):
    out = subprocess.run([psac_bin, "bench", "env", "--peer", "--json", "--config", config],
                         capture_output=True, text=True, check=True)
    report = json.loads(out.stdout)
    rows = {}
    for r in report["peers"]["rows"]:
        if r["what"] == "env":
            rows[int(r["n"])] = r
    return report, rows


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="configs/paper.toml")
    p.add_argument("--psac", default="target/debug/psac", help="the psac binary (for the numpy peer)")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    rng = np.random.default_rng(0)
    results = []
    for engine in ("f64", "simd"):
        for n in (1024, 16384):
            env = psac.VecEnv(a.config, num_envs=n, overrides=[f"env.cpu_engine={engine}"])
            actions = rng.uniform(-1, 1, (n, 6)).astype(np.float32)
            steps = max(20, a.steps * 1024 // n) if engine == "f64" else a.steps
            py = python_rate(env, actions, steps, a.repeats)
            rs = rust_rate(env, actions, steps, a.repeats)
            results.append({"engine": engine, "n": n, "python": py, "rust": rs, "backend": env.backend})
            print(f"{engine} n={n}: python {py:.4g}/s rust {rs:.4g}/s ({py / rs:.2f})", file=sys.stderr)
    report, peer = numpy_peer(a.psac, a.config)
    print("# psac.VecEnv.step from Python")
    print()
    print(f"Regenerate: `python python/examples/bench_step.py --psac {a.psac} > docs/results/python/report.md` "
          "(after `pip install ./python`).")
    print()
    print("No env transitions are learned from and no updates are made: throughput only. Each rate is "
          "env-steps/s, best of "
          f"{a.repeats} runs of {a.steps} vector steps (f64 engine at 16384: fewer), one fixed batch of "
          "random actions; `python` is `VecEnv.step` called from a Python loop (every output array "
          "moved to NumPy, the info dict built), `rust` the same env stepped in a Rust loop in the same "
          "process (`VecEnv.rust_step_seconds`, its output buffers reused), `numpy` the numpy peer env "
          "of `benches/peers/kernels_numpy.py` (float32, 1 thread) from `psac bench env --peer` run "
          "right after.")
    print()
    print("The vectorised engine (`env.cpu_engine = \"simd\"`, float32) is the fast one and the one the "
          "targets are about; the float64 engine (the default, the reference that also has the shield "
          "and the gradient observation) is shown for completeness.")
    print()
    print(f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"{psac.PROVENANCE}")
    print()
    print("| engine | N | python (steps/s) | rust (steps/s) | python / rust | numpy (steps/s) | python / numpy |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in results:
        np_rate = peer.get(r["n"], {}).get("numpy")
        ratio = f"{r['python'] / np_rate:.1f}" if np_rate else "-"
        np_txt = f"{np_rate:.3e}" if np_rate else "-"
        print(f"| {r['engine']} | {r['n']} | {r['python']:.3e} | {r['rust']:.3e} | "
              f"{r['python'] / r['rust']:.2f} | {np_txt} | {ratio} |")
    print()
    print("Backends: " + "; ".join(sorted({r["backend"] for r in results})))
    print()
    print("`psac bench env --peer` in the same session (its own Rust loop, vectorised engine): " + ", ".join(
        f"N = {n}: psac {row['psac']:.3e}, numpy {row['numpy']:.3e} env-steps/s" for n, row in sorted(peer.items())))
    print()
    print("```json")
    print(json.dumps({"results": results, "numpy_peer": {str(k): v for k, v in peer.items()},
                      "bench_provenance": report.get("provenance")}, indent=1, default=str))
    print("```")


if __name__ == "__main__":
    main()
