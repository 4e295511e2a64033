"""``psac.plan``: one scenario planned by the engine (``psac plan``'s planner)."""

import json
import os

import numpy as np

from . import _native
from ._config import config_args, overrides_list


def _wire(w):
    if isinstance(w, dict):
        out = {"from": np.asarray(w["from"], float).tolist(), "to": np.asarray(w["to"], float).tolist()}
        if w.get("radius") is not None:
            out["radius"] = float(w["radius"])
        extra = set(w) - {"from", "to", "radius"}
        if extra:
            raise ValueError(f"wires: unknown keys {sorted(extra)}; allowed: from, to, radius")
        return out
    return np.asarray(w, float).reshape(2, 3).tolist()


def plan(config=None, *, start=None, goal=None, wires=None, method=None, policy=None, overrides=()):
    """Plans one scenario and returns the answer of ``psac plan`` as a dict.

    ``start``, ``goal`` (6 joint angles, rad) and ``wires`` (a list of ``{"from": [x, y, z],
    "to": [x, y, z], "radius": r}`` or ``[[x, y, z], [x, y, z]]``, cm) default to the
    config's scenario; ``method`` is ``"pso"``, ``"policy"`` or ``"hybrid"`` (default
    ``planner.method``; the last two need ``policy``, an exported policy file).

    A certified plan has ``"planned": True``, ``"waypoints"`` ``[K, 6]`` and ``"times"``
    ``[K]`` (NumPy arrays; linear motion between waypoints), its ``"certificate"`` and
    ``"stages"``; without one, ``"planned": False`` with ``"reason"`` and
    ``"best_clearance"``. A bad scenario raises ``ValueError`` naming the field.
    """
    request = {}
    if start is not None:
        request["start"] = np.asarray(start, float).tolist()
    if goal is not None:
        request["goal"] = np.asarray(goal, float).tolist()
    if wires is not None:
        request["wires"] = [_wire(w) for w in wires]
    if method is not None:
        request["method"] = str(method)
    path, js = config_args(config)
    pol = None if policy is None else os.fspath(policy)
    answer = json.loads(_native.plan(json.dumps(request), path, js, overrides_list(overrides), pol))
    for key in ("waypoints", "times"):
        if key in answer:
            answer[key] = np.asarray(answer[key], float)
    return answer
