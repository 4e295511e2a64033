"""psac.VecEnv against the Rust env (`psac rollout --trace`, bit for bit), against Gymnasium's
own same-step auto-reset (SyncVectorEnv over psac.Env), Gymnasium's env checker, and the
errors a bad input gets."""

import numpy as np
import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import psac

PAPER = "configs/paper.toml"


def bits(a):
    """An array's exact bits (NaNs and signed zeros compared exactly too)."""
    a = np.ascontiguousarray(a)
    return a.view(np.uint32) if a.dtype == np.float32 else a


def same(a, b, what):
    assert a.shape == b.shape, f"{what}: shape {a.shape} vs {b.shape}"
    diff = np.flatnonzero(bits(a).ravel() != bits(b).ravel())
    assert diff.size == 0, f"{what}: {diff.size} values differ, first at {np.unravel_index(diff[0], a.shape)}: {a.ravel()[diff[0]]} vs {b.ravel()[diff[0]]}"


@pytest.mark.parametrize(
    "device,sets",
    [
        ("cpu", []),  # env.cpu_engine = "f64", the default
        ("cpu", ["env.cpu_engine=simd"]),
        ("cpu", ["env.start_noise=0.05"]),
        ("software", []),
    ],
)
def test_trajectories_match_the_rust_env_bit_for_bit(tmp_path, psac_cli, seed, device, sets):
    n, steps = 48, 450  # random actions: episodes end by collision, range and time limit
    trace = tmp_path / "trace"
    args = ["rollout", "--config", PAPER, "--policy", "random", "--envs", n, "--steps", steps,
            "--device", device, "--trace", trace, "--set", f"run.seed={seed}"]
    for s in sets:
        args += ["--set", s]
    psac_cli(*args)
    t = {k: np.load(trace / f"{k}.npy") for k in
         ("obs0", "actions", "next_obs", "obs", "reward", "terminated", "truncated")}
    assert t["actions"].shape == (steps, n, 6)
    env = psac.VecEnv(PAPER, num_envs=n, device=device, overrides=sets + [f"run.seed={seed}"])
    obs, info = env.reset()
    same(obs, t["obs0"], "reset observations")
    ended = 0
    for k in range(steps):
        obs, reward, terminated, truncated, info = env.step(t["actions"][k])
        same(obs, t["obs"][k], f"step {k}: obs")
        same(reward, t["reward"][k], f"step {k}: reward")
        same(terminated, t["terminated"][k], f"step {k}: terminated")
        same(truncated, t["truncated"][k], f"step {k}: truncated")
        done = terminated | truncated
        if done.any():
            ended += int(done.sum())
            same(info["final_obs"][done], t["next_obs"][k][done], f"step {k}: final_obs")
            assert (info["outcome"][done] > 0).all() and (info["outcome"][~done] == 0).all()
            assert np.array_equal(info["outcome"][done] == 4, truncated[done])
        else:
            same(obs, t["next_obs"][k], f"step {k}: obs without an ended episode")
    assert ended > n, f"only {ended} episodes ended: the trace must cover auto-resets"
    assert t["truncated"].any() and t["terminated"].any(), "both kinds of episode end"


def test_same_step_autoreset_matches_gymnasiums_own(seed):
    """Gymnasium's SyncVectorEnv over single psac.Env instances (its own same-step auto-reset)
    gives the batched env's trajectories exactly (the paper config's one scenario)."""
    n = 4
    vec = psac.VecEnv(PAPER, num_envs=n)
    ref = gym.vector.SyncVectorEnv([lambda: psac.Env(PAPER) for _ in range(n)],
                                   autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    assert vec.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"]
    o1, _ = vec.reset(seed=seed)
    o2, _ = ref.reset(seed=seed)
    same(o1, o2.astype(np.float32), "reset")
    rng = np.random.default_rng(seed)
    ends = 0
    for k in range(600):
        a = rng.uniform(-1, 1, (n, 6)).astype(np.float32)
        if k % 3 == 0:  # head for the goal now and then, so that some episodes succeed
            a = np.clip((o1[:, 12:18] - o1[:, 0:6]) / vec.step_size, -1, 1).astype(np.float32)
        o1, r1, te1, tr1, i1 = vec.step(a)
        o2, r2, te2, tr2, i2 = ref.step(a)
        same(o1, o2.astype(np.float32), f"step {k}: obs")
        same(r1, r2.astype(np.float32), f"step {k}: reward")
        assert np.array_equal(te1, te2) and np.array_equal(tr1, tr2), f"step {k}: flags"
        done = te1 | tr1
        if done.any():
            ends += int(done.sum())
            for i in np.flatnonzero(done):
                same(i1["final_obs"][i], i2["final_obs"][i].astype(np.float32), f"step {k}: final_obs {i}")
                assert psac.OUTCOMES[i1["outcome"][i]] == i2["final_info"]["outcome"][i]
    assert ends >= n


def test_gymnasium_env_checker_passes():
    check_env(psac.Env(PAPER), skip_render_check=True)
    check_env(psac.Env(PAPER, overrides=["env.observation=extended", "env.start_noise=0.1"]),
              skip_render_check=True)


def test_spaces_dtypes_and_layout():
    env = psac.VecEnv(PAPER, num_envs=32, overrides=["env.observation=extended"])
    assert env.num_envs == 32
    assert env.single_observation_space.shape == (48,)
    assert env.observation_space.shape == (32, 48) and env.action_space.shape == (32, 6)
    obs, info = env.reset(seed=1)
    assert obs.dtype == np.float32 and obs.shape == (32, 48) and obs.flags["C_CONTIGUOUS"]
    assert env.observation_space.contains(obs)
    obs, r, te, tr, info = env.step(env.action_space.sample())
    assert r.dtype == np.float32 and r.shape == (32,)
    assert te.dtype == np.bool_ and tr.dtype == np.bool_
    # Moved, not copied: NumPy does not own the memory (Rust's vector does).
    assert not obs.flags["OWNDATA"] and obs.base is not None
    # float64 and non-contiguous actions are taken (converted).
    a = np.asfortranarray(np.zeros((32, 6)))
    env.step(a)


def test_start_noise_follows_the_reset_seed():
    env = psac.VecEnv(PAPER, num_envs=8, overrides=["env.start_noise=0.1"])
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    c, _ = env.reset(seed=6)
    same(a, b, "same seed")
    assert not np.array_equal(a, c)
    assert np.abs(a[:, 0:6] - c[:, 0:6]).max() <= 0.2 + 1e-6


def test_config_as_dict_equals_the_file(root):
    import tomllib

    with open(root / PAPER, "rb") as f:
        d = tomllib.load(f)
    d["env"]["num_envs"] = 8
    assert psac.resolve_config(d) == psac.resolve_config(PAPER, ["env.num_envs=8"])
    env = psac.VecEnv(d)
    assert env.num_envs == 8


@pytest.mark.parametrize(
    "kwargs,error,needle",
    [
        (dict(config={"env": {"step_size": -1.0}}), ValueError, "env.step_size"),
        (dict(config={"env": {"stepsize": 0.1}}), ValueError, "stepsize"),
        (dict(config=PAPER, overrides=["env.num_envs=0"]), ValueError, "env.num_envs"),
        (dict(config=PAPER, num_envs=0), ValueError, "env.num_envs"),
        (dict(config="no/such.toml"), OSError, "no/such.toml"),
        (dict(config=PAPER, device="tpu"), ValueError, "device"),
        (dict(config=PAPER, overrides=["env.shield_margin=1", "env.cpu_engine=simd"]), ValueError, "shield"),
        (dict(config=3), TypeError, "config"),
        (dict(config=PAPER, num_envs=2.5), TypeError, "num_envs"),
    ],
)
def test_bad_configs_are_refused_by_name(kwargs, error, needle):
    with pytest.raises(error, match=needle.replace(".", r"\.")):
        psac.VecEnv(**kwargs)


def test_bad_actions_are_refused_by_name():
    env = psac.VecEnv(PAPER, num_envs=4)
    env.reset()
    with pytest.raises(ValueError, match=r"actions: shape \(3, 6\)"):
        env.step(np.zeros((3, 6)))
    with pytest.raises(ValueError, match=r"actions: shape"):
        env.step(np.zeros(24))
    a = np.zeros((4, 6), np.float32)
    a[2, 5] = np.nan
    with pytest.raises(ValueError, match=r"actions\[2, 5\] = NaN"):
        env.step(a)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2, 3, 4])
    # A refused step changes nothing.
    before = env.observations()
    with pytest.raises(ValueError):
        env.step(np.full((4, 6), np.inf))
    same(env.observations(), before, "after a refused step")
