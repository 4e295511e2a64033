"""psac from Python: the batched P-SAC environment as a Gymnasium ``VectorEnv``, the PSO and
certified planners, and exported policies (with their ONNX graphs).

    import psac
    env = psac.VecEnv("configs/paper.toml", num_envs=1024)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Configs are a TOML path, a dict with the TOML's keys (``{"env": {"num_envs": 64}}``) or
``None`` (the paper's defaults), plus ``overrides`` in the CLI's ``section.key=value`` form;
they are parsed and validated by the engine itself, so a bad value fails with the CLI's
message naming the field, the value and what is allowed (``ValueError``).
"""

from ._config import config_args, resolve_config
from ._native import OUTCOMES, PROVENANCE
from ._plan import plan
from ._policy import Policy, load_policy
from ._vector import Env, VecEnv

__all__ = [
    "Env",
    "OUTCOMES",
    "PROVENANCE",
    "Policy",
    "VecEnv",
    "config_args",
    "load_policy",
    "plan",
    "resolve_config",
]
