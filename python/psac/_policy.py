"""``psac.load_policy``: an exported policy (``psac export``) as a callable on observations."""

import os

import numpy as np

from . import _native


class Policy:
    """The mean action ``tanh(mu)`` of an exported actor, computed by the engine with the
    observation features it trained on (the input map, and the clearance and wire features
    where the file says so). ``policy(obs)`` takes one observation ``[w]`` or a batch
    ``[N, w]`` (any float dtype) and returns float32 actions ``[6]`` or ``[N, 6]``."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self._p = _native.Policy(self.path)
        self.obs_width = self._p.obs_width
        self.observation = self._p.observation
        self.metadata = dict(self._p.metadata)

    def __call__(self, obs):
        x = np.ascontiguousarray(obs, dtype=np.float32)
        if x.ndim == 1:
            return self._p.act(x.reshape(1, -1))[0]
        if x.ndim != 2:
            raise ValueError(f"observations: shape {x.shape}; allowed: ({self.obs_width},) or (N, {self.obs_width})")
        return self._p.act(x)

    def parts(self):
        """``(input_map, clearance, wire_range, layers)``: the input map ``[w, w]``, the
        clearance feature's ``(threshold, cap)`` or None, the wire features' range or None,
        and the layers ``[(W [in, out], b [out]), ...]`` (ReLU between them, the first 6
        outputs of the last are mu)."""
        return self._p.parts()

    def to_onnx(self, path, opset=17):
        """Writes the policy as an ONNX graph (input ``obs`` ``[N, w]`` float32, output
        ``action`` ``[N, 6]``), features included; needs the ``onnx`` package."""
        from ._onnx import policy_graph

        import onnx

        model = policy_graph(self, opset)
        onnx.checker.check_model(model)
        onnx.save(model, os.fspath(path))
        return path

    def __repr__(self):
        return f"psac.Policy({self.path!r}, observation={self.observation!r})"


def load_policy(path):
    """Loads an exported policy file (``psac export``, ``format = psac-actor-1``)."""
    return Policy(path)
