"""The ONNX graph of an exported policy: its observation features and MLP, as the engine
computes them (``src/plan/actor.rs``). The graph takes and returns float32 and computes in
float64, as the engine's host actor sums its layers: float32 sums of a layer's 128-256 terms
differ from the exact ones by up to ~4e-5 in the action, so two float32 evaluations in
different orders would not agree to 1e-5, and two exact ones do."""

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OBS = 30  # the paper observation's values
JOINTS = 6
WIRE_VECTORS = 18


class _Graph:
    def __init__(self):
        self.nodes, self.inits, self.k = [], [], 0

    def name(self, base):
        self.k += 1
        return f"{base}_{self.k}"

    def const(self, value, base="c"):
        n = self.name(base)
        arr = np.asarray(value)
        if arr.dtype.kind == "f":
            arr = arr.astype(np.float64)
        self.inits.append(numpy_helper.from_array(arr, n))
        return n

    def op(self, kind, *inputs, **attrs):
        out = self.name(kind.lower())
        self.nodes.append(helper.make_node(kind, list(inputs), [out], **attrs))
        return out

    def cols(self, x, lo, hi):
        return self.op("Slice", x, self.const(np.array([lo], np.int64)), self.const(np.array([hi], np.int64)),
                       self.const(np.array([1], np.int64)))

    def norm(self, x, axis):
        sq = self.op("Mul", x, x)
        s = self.op("ReduceSum", sq, self.const(np.array([axis], np.int64)), keepdims=1)
        return self.op("Sqrt", s)

    def near(self, length, rng):
        # clamp(1 - len / range, 0, 1)
        r = self.op("Sub", self.const(1.0), self.op("Div", length, self.const(rng)))
        return self.op("Clip", r, self.const(0.0), self.const(1.0))


def policy_graph(policy, opset=17):
    input_map, clearance, wire_range, layers = policy.parts()
    w = input_map.shape[0]
    g = _Graph()
    obs = g.op("Cast", "obs", to=TensorProto.DOUBLE)
    x = g.op("MatMul", obs, g.const(input_map, "input_map"))
    pieces = [g.cols(x, 0, 3 * JOINTS)]
    if clearance is not None:
        threshold, cap = clearance
        d = g.op("Sub", g.cols(obs, 3 * JOINTS, OBS), g.const(threshold))
        d = g.op("Clip", d, g.const(0.0), g.const(cap))
        pieces.append(g.op("Div", d, g.const(cap)))
    else:
        pieces.append(g.cols(x, 3 * JOINTS, OBS))
    if w > OBS:
        if wire_range is not None:
            v = g.op("Reshape", g.cols(obs, OBS, OBS + WIRE_VECTORS), g.const(np.array([-1, JOINTS, 3], np.int64)))
            length = g.norm(v, 2)  # [N, 6, 1]
            scale = g.op("Div", g.near(length, wire_range), g.op("Add", length, g.const(1e-6)))
            feat = g.op("Mul", v, scale)
            pieces.append(g.op("Reshape", feat, g.const(np.array([-1, WIRE_VECTORS], np.int64))))
            if w > OBS + WIRE_VECTORS:
                grad = g.cols(obs, OBS + WIRE_VECTORS, w)
                glen = g.norm(grad, 1)  # [N, 1]
                shortest = g.op("ReduceMin", g.op("Reshape", length, g.const(np.array([-1, JOINTS], np.int64))),
                                g.const(np.array([1], np.int64)), keepdims=1) if opset >= 18 else \
                    g.op("ReduceMin", g.op("Reshape", length, g.const(np.array([-1, JOINTS], np.int64))),
                         axes=[1], keepdims=1)
                scale = g.op("Div", g.near(shortest, wire_range), g.op("Add", glen, g.const(1e-6)))
                pieces.append(g.op("Mul", grad, scale))
        else:
            pieces.append(g.cols(x, OBS, w))
    h = g.op("Concat", *pieces, axis=1)
    for k, (wt, b) in enumerate(layers):
        h = g.op("Add", g.op("MatMul", h, g.const(wt, f"weight{k}")), g.const(b, f"bias{k}"))
        if k + 1 < len(layers):
            h = g.op("Relu", h)
    mu = g.cols(h, 0, JOINTS)
    out = g.op("Tanh", mu)
    g.nodes.append(helper.make_node("Cast", [out], ["action"], to=TensorProto.FLOAT))
    graph = helper.make_graph(
        g.nodes,
        "psac_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", w])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", JOINTS])],
        g.inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)],
                              producer_name="psac")
    model.ir_version = min(model.ir_version, 9)
    model.doc_string = f"psac policy {policy.path} ({policy.observation} observation)"
    return model
