"""``psac.VecEnv`` as a Stable-Baselines3 ``VecEnv`` (SB3 keeps its own vector API):

    from stable_baselines3 import SAC
    from psac.sb3 import SB3VecEnv
    env = SB3VecEnv(psac.VecEnv("configs/paper.toml", num_envs=16))
    SAC("MlpPolicy", env).learn(10_000)

An ended episode's last observation is ``infos[i]["terminal_observation"]``, a time-limit end
is marked ``infos[i]["TimeLimit.truncated"]``, and ``infos[i]["episode"]`` carries its return
``r``, length ``l`` and ``outcome`` (what SB3's logger reads for ``rollout/ep_rew_mean``).
"""

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _SB3VecEnv

from . import _native


class SB3VecEnv(_SB3VecEnv):
    def __init__(self, env):
        self.env = env
        self._actions = None
        self._seed = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self):
        seed = self._seeds[0] if getattr(self, "_seeds", None) and self._seeds[0] is not None else None
        obs, _ = self.env.reset(seed=seed)
        if hasattr(self, "_reset_seeds"):
            self._reset_seeds()
        return obs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        done = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        if done.any():
            ep = info["episode"]
            for i in np.flatnonzero(done):
                infos[i] = {
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "episode": {"r": float(ep["r"][i]), "l": int(ep["l"][i]),
                                "outcome": _native.OUTCOMES[int(info["outcome"][i])]},
                    "is_success": bool(info["outcome"][i] == 1),
                }
        return obs, reward, done, infos

    def close(self):
        self.env.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.env, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise NotImplementedError(f"{method_name}: psac's instances are one batch, without per-instance methods")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
