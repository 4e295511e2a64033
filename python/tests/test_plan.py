"""psac.plan: the paper scenario planned and certified, a given scenario, bad input."""

import numpy as np
import pytest

import psac

PAPER = "configs/paper.toml"
FAST = ["pso.iterations=60"]


def scenario(root):
    import tomllib

    with open(root / PAPER, "rb") as f:
        s = tomllib.load(f)["scenario"]
    return np.array(s["start"]), np.array(s["goal"])


def test_pso_plans_the_paper_scenario(root):
    p = psac.plan(PAPER, method="pso", overrides=FAST)
    assert p["planned"], p
    w = p["waypoints"]
    assert w.ndim == 2 and w.shape[1] == 6 and len(w) == len(p["times"])
    start, goal = scenario(root)
    assert np.allclose(w[0], start) and np.allclose(w[-1], goal)
    assert p["certificate"]["certified"]
    assert p["certificate"]["min_clearance"] > 0
    assert np.all(np.diff(p["times"]) > 0)


def test_hybrid_plans_with_the_paper_policy(root):
    p = psac.plan(PAPER, method="hybrid", policy=root / "docs/results/paper/psac.safetensors")
    assert p["planned"] and p["source"] == "policy", p["stages"]


def test_a_given_scenario_and_its_wires(root):
    start, goal = scenario(root)
    mid = (start + goal) / 2
    goal2 = mid + np.array([0.0, 0.0, 0.0, 0.0, 0.2, 0.0])
    p = psac.plan(PAPER, method="pso", start=start, goal=goal2, wires=[], overrides=FAST)
    assert p["planned"], p
    assert np.allclose(p["waypoints"][-1], goal2)
    assert p["certificate"]["min_clearance"] is None  # no wires: nothing to clear


def test_bad_scenarios_are_refused_by_name():
    with pytest.raises(ValueError, match=r"start\[0\]"):
        psac.plan(PAPER, method="pso", start=[9.0, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="policy"):
        psac.plan(PAPER, method="hybrid")
    with pytest.raises(ValueError, match="unknown keys"):
        psac.plan(PAPER, wires=[{"from": [0, 0, 0], "to": [1, 1, 1], "r": 1}])
