"""Stable-Baselines3's SAC trains on psac.VecEnv (through psac.sb3.SB3VecEnv) and logs.

Needs stable-baselines3 (and with it PyTorch): `pip install './python[sb3]'`. Without it the
test is reported as skipped (pytest -rs, set in pyproject.toml), and fails instead where
PSAC_REQUIRE_SB3=1."""

import csv
import os

import numpy as np
import pytest

import psac

if os.environ.get("PSAC_REQUIRE_SB3") == "1":
    import stable_baselines3  # noqa: F401
else:
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed: pip install './python[sb3]'")

from stable_baselines3 import SAC  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402

from psac.sb3 import SB3VecEnv  # noqa: E402


def test_sb3_sac_trains_and_logs(tmp_path):
    env = SB3VecEnv(psac.VecEnv("configs/paper.toml", num_envs=8))
    model = SAC("MlpPolicy", env, learning_starts=200, batch_size=64, train_freq=1,
                gradient_steps=1, policy_kwargs={"net_arch": [64, 64]}, seed=0, verbose=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(total_timesteps=3000, log_interval=2)
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert rows, "SB3 wrote no log rows"
    last = rows[-1]
    assert model.num_timesteps >= 3000
    assert int(last["time/total_timesteps"]) > 1000, "rows logged late in the run"
    assert np.isfinite(float(last["rollout/ep_rew_mean"]))
    assert np.isfinite(float(last["train/actor_loss"])) and np.isfinite(float(last["train/critic_loss"]))
    obs = env.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (8, 6) and np.abs(action).max() <= 1.0
