"""The model of docs/performance.md's runtime comparison: a [64, 64] ReLU evader at N = 5 (23
inputs, 4 scores) written with the onnx package's helpers and NumPy weights, 1000 random
observations, and onnxruntime's outputs on them, all under /tmp/onnx (which the probes in
tract/ and candle/ read). Needs numpy, onnx and onnxruntime."""
import os
os.makedirs("/tmp/onnx", exist_ok=True)
import numpy as np, onnx, sys
from onnx import helper, TensorProto, numpy_helper
rng = np.random.default_rng(0)
def mlp(obs_dim, hidden, out, path, batch="batch", opset=17):
    nodes, inits = [], []
    prev, dim = "obs", obs_dim
    for i, h in enumerate(hidden + [out]):
        w = (rng.standard_normal((dim, h)) / np.sqrt(dim)).astype(np.float32)
        b = (0.1 * rng.standard_normal(h)).astype(np.float32)
        inits += [numpy_helper.from_array(w, f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes.append(helper.make_node("Gemm", [prev, f"w{i}", f"b{i}"], [f"z{i}"]))
        prev, dim = f"z{i}", h
        if i < len(hidden):
            nodes.append(helper.make_node("Relu", [prev], [f"a{i}"])); prev = f"a{i}"
    nodes.append(helper.make_node("Identity", [prev], ["scores"]))
    g = helper.make_graph(nodes, "policy", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [batch, obs_dim])],
        [helper.make_tensor_value_info("scores", TensorProto.FLOAT, [batch, out])], inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)])
    onnx.checker.check_model(m)
    onnx.save(m, path)
mlp(23, [64, 64], 4, "/tmp/onnx/mlp64x5.onnx")
x = rng.standard_normal((1000, 23)).astype(np.float32)
np.save("/tmp/onnx/x.npy", x)
import onnxruntime as ort
s = ort.InferenceSession("/tmp/onnx/mlp64x5.onnx")
y = s.run(None, {"obs": x})[0]
np.save("/tmp/onnx/y.npy", y)
x.tofile("/tmp/onnx/x.f32"); y.tofile("/tmp/onnx/y.f32")
print(y[:2])
