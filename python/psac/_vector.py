"""``psac.VecEnv``: the engine's batched env behind Gymnasium's ``VectorEnv`` API, and
``psac.Env``: one instance as a ``gymnasium.Env``."""

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from . import _native
from ._config import config_args, overrides_list

JOINTS = 6


def _observation_space(width):
    # Joint angles may pass their limits by one step (an episode that leaves the range ends
    # there) and clearances are negative in a collision: the observation is not boxed.
    return spaces.Box(-np.inf, np.inf, (width,), np.float32)


def _action_space():
    return spaces.Box(-1.0, 1.0, (JOINTS,), np.float32)


class VecEnv(gym.vector.VectorEnv):
    """N instances of psac's env (SPEC §5) stepping together in Rust.

    ``VecEnv(config=None, *, num_envs=None, device="cpu", adapter=None, overrides=())``:
    ``config`` a TOML path, a dict of its keys or None (the paper's defaults); ``num_envs``
    sets ``env.num_envs``; ``device`` is ``"cpu"`` (the engine of ``env.cpu_engine``),
    ``"gpu"`` (the WGSL env on a real GPU, else the software adapter) or ``"software"``;
    ``adapter`` names one (as ``--adapter``).

    Observations are float32 ``[N, w]`` (w = 30, 48 or 54 by ``env.observation``), actions
    float32 ``[N, 6]`` in [-1, 1] (clipped; non-finite ones are refused). Auto-reset happens
    in the same step (``metadata["autoreset_mode"]`` is ``SAME_STEP``): where an episode ends,
    ``obs`` is already the next episode's first observation, and ``info["final_obs"]`` (rows
    valid where ``info["_final_obs"]``) holds the true last one. ``terminated`` (success,
    collision, out of range) and ``truncated`` (the time limit) are kept apart;
    ``info["outcome"]`` is each instance's outcome code this step (``psac.OUTCOMES``:
    0 running, 1 success, 2 collision, 3 out_of_range, 4 timeout) and ``info["episode"]``
    the ended episodes' return ``r`` and length ``l`` (valid where ``info["_episode"]``).
    Every array is moved from Rust to NumPy without a copy.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
    render_mode = None

    def __init__(self, config=None, *, num_envs=None, device="cpu", adapter=None, overrides=()):
        path, js = config_args(config)
        ov = overrides_list(overrides)
        if num_envs is not None:
            if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
                raise TypeError(f"num_envs: {num_envs!r}; allowed: a positive integer")
            ov.append(f"env.num_envs={int(num_envs)}")
        self._env = _native.Env(path, js, ov, device, adapter)
        self.num_envs = self._env.num_envs
        self.single_observation_space = _observation_space(self._env.obs_width)
        self.single_action_space = _action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        step_size, max_steps, q_min, q_max, cap = self._env.limits()
        self.step_size = step_size
        self.max_episode_steps = max_steps
        self.q_min, self.q_max = np.asarray(q_min), np.asarray(q_max)
        self.distance_cap = cap

    @property
    def backend(self):
        """Where the env runs (engine, threads, adapter)."""
        return self._env.backend

    @property
    def config_toml(self):
        """The resolved config as TOML."""
        return self._env.config_toml

    def reset(self, *, seed=None, options=None):
        """Restarts every instance at its first scenario's start. ``seed`` (one int for the
        whole batch) seeds the start noise (``env.start_noise``; without noise the starts are
        the scenarios' own, whatever the seed). ``options`` is not used."""
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(
                f"seed: {seed!r}; allowed: one integer for the batch (instance i's noise is "
                "drawn from (seed, i, episode)) or None"
            )
        if seed is not None and not 0 <= int(seed) < 2**64:
            raise ValueError(f"seed: {seed}; allowed: 0 <= seed < 2**64")
        super().reset(seed=None if seed is None else int(seed))
        obs = self._env.reset(None if seed is None else int(seed))
        return obs, {}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float32)
        if a.ndim == 1 and a.shape[0] == JOINTS and self.num_envs == 1:
            a = a.reshape(1, JOINTS)
        if a.ndim != 2:
            raise ValueError(
                f"actions: shape {a.shape}; allowed: ({self.num_envs}, {JOINTS}), one row per "
                "instance"
            )
        obs, reward, terminated, truncated, final_obs, outcome, ret, length = self._env.step(a)
        done = terminated | truncated
        info = {"outcome": outcome, "_outcome": np.ones(self.num_envs, bool)}
        if done.any():
            info["final_obs"] = final_obs
            info["_final_obs"] = done
            info["episode"] = {"r": ret, "l": length, "_r": done, "_l": done}
            info["_episode"] = done
        return obs, reward, terminated, truncated, info

    def observations(self):
        """The current observations ``[N, w]`` (what the last step or reset returned)."""
        return self._env.observations()

    def rust_step_seconds(self, actions, steps):
        """Seconds for ``steps`` steps with ``actions`` in a Rust loop, Python out of it (the
        baseline of the binding's throughput)."""
        return self._env.time_rust_steps(np.ascontiguousarray(actions, np.float32), int(steps))

    def close_extras(self, **kwargs):
        self._env = None


class Env(gym.Env):
    """One instance of psac's env as a ``gymnasium.Env`` (no auto-reset: after
    ``terminated`` or ``truncated``, call ``reset``). Same arguments as ``VecEnv`` but
    ``num_envs``; ``info["outcome"]`` names how an episode ended."""

    metadata = {"render_modes": []}

    def __init__(self, config=None, *, device="cpu", adapter=None, overrides=()):
        self._vec = VecEnv(config, num_envs=1, device=device, adapter=adapter, overrides=overrides)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, _ = self._vec.reset(seed=seed)
        return obs[0], {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).reshape(1, JOINTS)
        obs, reward, terminated, truncated, info = self._vec.step(a)
        done = bool(terminated[0] or truncated[0])
        out = info["final_obs"][0] if done else obs[0]
        return (
            out,
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            {"outcome": _native.OUTCOMES[int(info["outcome"][0])]},
        )
