"""psac.load_policy: the committed policies' metadata, the paper policy reaching the goal,
and the ONNX graph against the engine's actor."""

import glob

import numpy as np
import pytest

import psac

PAPER = "configs/paper.toml"


def test_committed_policies_carry_what_a_loader_needs(root):
    files = sorted(glob.glob(str(root / "docs/results/**/*.safetensors"), recursive=True))
    assert len(files) >= 3
    import json
    import struct

    for f in files:
        with open(f, "rb") as fh:
            n = struct.unpack("<Q", fh.read(8))[0]
            meta = json.loads(fh.read(n))["__metadata__"]
        for key in ("format", "observation", "hidden", "log_std_min", "log_std_max"):
            assert key in meta, f"{f}: metadata {key} missing"
        p = psac.load_policy(f)
        assert p.observation == meta["observation"]
        assert p.obs_width == {"paper": 30, "extended": 48, "gradient": 54}[meta["observation"]]
        hidden = [int(h) for h in meta["hidden"].split(",")]
        _, _, _, layers = p.parts()
        assert [w.shape[1] for w, _ in layers[:-1]] == hidden


def test_the_paper_policy_reaches_the_goal(root):
    policy = psac.load_policy(root / "docs/results/paper/psac.safetensors")
    env = psac.VecEnv(PAPER, num_envs=1)
    obs, _ = env.reset(seed=0)
    for _ in range(env.max_episode_steps):
        obs, r, term, trunc, info = env.step(policy(obs))
        if term[0] or trunc[0]:
            break
    assert psac.OUTCOMES[info["outcome"][0]] == "success"


def test_a_batch_is_each_row_alone(root, seed):
    policy = psac.load_policy(root / "docs/results/paper/psac.safetensors")
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-2, 2, (64, 30)).astype(np.float32)
    batch = policy(obs)
    assert batch.shape == (64, 6) and batch.dtype == np.float32
    for i in (0, 17, 63):
        assert np.array_equal(policy(obs[i]), batch[i])
    assert np.abs(batch).max() <= 1.0


def test_bad_policy_input_is_refused(root, tmp_path):
    policy = psac.load_policy(root / "docs/results/paper/psac.safetensors")
    with pytest.raises(ValueError, match=r"observations: shape \(2, 31\)"):
        policy(np.zeros((2, 31)))
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a policy")
    with pytest.raises(ValueError, match="bad.safetensors"):
        psac.load_policy(bad)
    with pytest.raises(ValueError, match="missing.safetensors"):
        psac.load_policy(tmp_path / "missing.safetensors")


def observations(rng, width, n=1000):
    """Random observations over the ranges the env produces (joint angles, distances within
    the cap, wire vectors, margin gradients), some distances at 0 and at the cap."""
    q = rng.uniform(-3, 3, (n, 18))
    d = rng.uniform(-1, 12, (n, 12))
    d[: n // 10] = 0.0
    d[n // 10 : n // 5] = 10.0
    parts = [q, d]
    if width > 30:
        v = rng.normal(0, 6, (n, 18))
        v[: n // 20] = 0.0  # zero-length vectors
        parts.append(v)
    if width > 48:
        parts.append(rng.normal(0, 1, (n, 6)))
    return np.concatenate(parts, axis=1).astype(np.float32)


@pytest.mark.parametrize(
    "file",
    [
        "docs/results/paper/psac.safetensors",  # paper observation
        "docs/results/generalise/psac-extended.safetensors",  # wire features
        "docs/results/generalise-shield/psac.safetensors",  # margin gradient features
    ],
)
def test_onnx_graph_matches_the_rust_actor(root, tmp_path, seed, file):
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime is not installed (pip install './python[test]')")
    policy = psac.load_policy(root / file)
    path = policy.to_onnx(tmp_path / "policy.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    obs = observations(np.random.default_rng(seed), policy.obs_width)
    (onnx_out,) = sess.run(["action"], {"obs": obs})
    rust_out = policy(obs)
    err = np.abs(onnx_out - rust_out).max()
    assert err <= 1e-5, f"{file}: max |onnx - rust| = {err}"
    assert np.abs(rust_out).max() > 0.1, "the actions are not all near 0"
