"""Stable-Baselines3's SAC on psac's batched env (D-SAC in SB3's hands).

    pip install './python[sb3]'
    python python/examples/sb3_sac.py --envs 16 --steps 20000 --log runs/sb3-sac

Logs go to --log (progress.csv, and TensorBoard where it is installed); the policy is saved
there as sac.zip. The success rate at the end is measured with the deterministic policy on
--eval-envs fresh instances (one episode each).
"""

import argparse
import os

import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure

import psac
from psac.sb3 import SB3VecEnv


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="configs/paper.toml")
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=20_000, help="total env transitions")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log", default="runs/sb3-sac")
    p.add_argument("--eval-envs", type=int, default=64)
    a = p.parse_args()
    env = SB3VecEnv(psac.VecEnv(a.config, num_envs=a.envs))
    os.makedirs(a.log, exist_ok=True)
    formats = ["stdout", "csv"]
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ImportError:
        pass
    model = SAC("MlpPolicy", env, seed=a.seed, verbose=0)
    model.set_logger(configure(a.log, formats))
    model.learn(total_timesteps=a.steps, log_interval=4)
    model.save(os.path.join(a.log, "sac.zip"))

    judge = psac.VecEnv(a.config, num_envs=a.eval_envs)
    obs, _ = judge.reset(seed=a.seed + 1)
    outcome = np.zeros(a.eval_envs, np.int8)
    for _ in range(judge.max_episode_steps):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, term, trunc, info = judge.step(action)
        first = (outcome == 0) & (term | trunc)
        outcome[first] = info["outcome"][first]
        if (outcome > 0).all():
            break
    rate = float(np.mean(outcome == 1))
    print(f"success {rate:.1%} over {a.eval_envs} episodes after {a.steps} transitions")


if __name__ == "__main__":
    main()
