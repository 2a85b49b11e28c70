"""ONNX evaders on the server, checked against an independent runtime: models built with the
`onnx` package's helpers from NumPy weights (a linear softmax policy, a two-layer MLP, a
heading regressor) are uploaded to a real `pegq serve`; the server's outputs on 1000
observations of real games agree with onnxruntime's, and the server's per-game outcomes are
those of the Python environment playing the same model through onnxruntime on the same games."""

import base64
import json
import math
import subprocess
import time
import urllib.request

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

import pegq

PURSUERS = 2
OBSERVATION = 3 * PURSUERS + 8
SEED = 3
GAMES = 60


def gemm(name, x, w, b):
    return helper.make_node("Gemm", [x, f"{name}_w", f"{name}_b"], [name]), [
        numpy_helper.from_array(w.astype(np.float32), f"{name}_w"),
        numpy_helper.from_array(b.astype(np.float32), f"{name}_b"),
    ]


def model(nodes, initializers, outputs):
    graph = helper.make_graph(
        nodes,
        "evader",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", OBSERVATION])],
        [helper.make_tensor_value_info("out", TensorProto.FLOAT, ["batch", outputs])],
        initializers,
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    onnx.checker.check_model(m)
    return m.SerializeToString()


def linear_softmax(rng):
    # Over the target's and the pursuers' relative positions (the observation's first 2N + 2
    # numbers), as a policy of the geometry alone.
    weights = rng.normal(size=(OBSERVATION, 4))
    weights[2 * PURSUERS + 2:] = 0.0
    layer, init = gemm("z", "obs", weights, rng.normal(size=4) * 0.1)
    return model([layer, helper.make_node("Softmax", ["z"], ["out"], axis=1)], init, 4)


def two_layer_mlp(rng):
    nodes, init = [], []
    x = "obs"
    for name, (n_in, n_out) in zip(["h1", "h2"], [(OBSERVATION, 32), (32, 32)]):
        layer, weights = gemm(name, x, rng.normal(size=(n_in, n_out)) / math.sqrt(n_in), rng.normal(size=n_out) * 0.1)
        nodes += [layer, helper.make_node("Relu", [name], [f"{name}_a"])]
        init += weights
        x = f"{name}_a"
    layer, weights = gemm("z", x, rng.normal(size=(32, 4)) / math.sqrt(32), np.zeros(4))
    return model(nodes + [layer, helper.make_node("Identity", ["z"], ["out"])], init + weights, 4)


def heading_regressor(rng):
    hidden, init = gemm("h", "obs", rng.normal(size=(OBSERVATION, 16)) / math.sqrt(OBSERVATION), np.zeros(16))
    out, weights = gemm("z", "h_a", rng.normal(size=(16, 1)), np.zeros(1))
    scale = numpy_helper.from_array(np.array([3.0], dtype=np.float32), "scale")
    nodes = [hidden, helper.make_node("Tanh", ["h"], ["h_a"]), out,
             helper.make_node("Tanh", ["z"], ["t"]), helper.make_node("Mul", ["t", "scale"], ["out"])]
    return model(nodes, init + weights + [scale], 1)


MODELS = {"linear-softmax": (linear_softmax, "argmax"), "mlp": (two_layer_mlp, "argmax"),
          "heading": (heading_regressor, "heading")}


def call(url, body=None):
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, headers={"content-type": "application/json"})
    with urllib.request.urlopen(request, timeout=120) as response:
        return json.loads(response.read())


@pytest.fixture(scope="module")
def server(pegq_bin, tmp_path_factory):
    db = tmp_path_factory.mktemp("onnx-server") / "pegq.db"
    process = subprocess.Popen([pegq_bin, "serve", "--database", str(db), "--addr", "127.0.0.1:0"],
                               stdout=subprocess.PIPE, stderr=open(db.parent / "server.log", "w"), text=True)
    line = process.stdout.readline()
    assert line.startswith("pegq listening on "), line
    yield line.split()[-1]
    process.terminate()
    process.wait(timeout=30)


@pytest.fixture(scope="module")
def uploaded(server):
    rng = np.random.default_rng(2026)
    policies = {}
    for name, (build, decode) in MODELS.items():
        data = build(rng)
        stored = call(f"{server}/v1/policies",
                      {"name": name, "decode": decode, "model": base64.b64encode(data).decode()})
        assert stored["pursuers"] == PURSUERS and stored["decode"] == decode
        policies[name] = (stored["id"], ort.InferenceSession(data, providers=["CPUExecutionProvider"]), decode)
    return policies


def observations(count):
    """Observations of real games (the evader taking the paper's actions in turn)."""
    env = pegq.EvaderEnv(pursuers=PURSUERS)
    seen, episode = [], 0
    observation, info = env.reset(seed=11)
    while len(seen) < count:
        seen.append(observation)
        observation, _, terminated, truncated, info = env.step(len(seen) % 4)
        if terminated or truncated:
            episode += 1
            observation, info = env.reset(options={"episode": episode})
    return np.stack(seen).astype(np.float32)


def test_the_servers_outputs_are_onnxruntimes_on_1000_observations(server, uploaded):
    obs = observations(1000)
    for name, (policy_id, session, decode) in uploaded.items():
        served = call(f"{server}/v1/policies/{policy_id}/outputs", {"observations": obs.tolist()})
        theirs = session.run(None, {"obs": obs})[0]
        ours = np.array(served["outputs"], dtype=np.float32)
        assert ours.shape == theirs.shape, name
        # tract's tanh is a rational approximation: within 3e-6 of onnxruntime's here.
        np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=1e-5, err_msg=name)
        if decode == "argmax":
            assert served["decisions"] == theirs.argmax(axis=1).tolist(), name
            assert len(set(served["decisions"])) > 1, f"{name} always takes the same action"
        else:
            np.testing.assert_allclose(served["decisions"], theirs[:, 0], rtol=1e-5, atol=1e-5)


def played_through_onnxruntime(session, decode):
    env = pegq.EvaderEnv(pursuers=PURSUERS, action="paper" if decode == "argmax" else "heading")
    outcomes = []
    for episode in range(GAMES):
        observation, info = env.reset(seed=SEED, options={"episode": episode})
        while info["outcome"] is None:
            out = session.run(None, {"obs": observation[None, :].astype(np.float32)})[0][0]
            action = int(np.argmax(out)) if decode == "argmax" else np.array([out[0]], dtype=np.float32)
            observation, _, _, _, info = env.step(action)
        outcomes.append(info["outcome"])
    return outcomes


def test_the_servers_games_are_the_environments_through_onnxruntime(server, uploaded):
    ids = [policy_id for policy_id, _, _ in uploaded.values()]
    params = {"methods": ["m2"], "policies": ids, "pursuers": PURSUERS, "episodes": GAMES, "seed": SEED}
    job = call(f"{server}/v1/jobs", {"kind": "evaluate", "params": params})
    deadline = time.time() + 300
    while job["status"] not in ("succeeded", "failed", "cancelled"):
        assert time.time() < deadline, job
        time.sleep(0.2)
        job = call(f"{server}/v1/jobs/{job['id']}")
    assert job["status"] == "succeeded", job
    listing = call(f"{server}/v1/evaluations?limit=100")["evaluations"]
    for name, (policy_id, session, decode) in uploaded.items():
        of_policy = next(e for e in listing if e["policy_id"] == policy_id and e["job_id"] == job["id"])
        games = call(f"{server}/v1/evaluations/{of_policy['id']}/episodes?limit=1000")["episodes"]
        served = [g["outcome"] for g in sorted(games, key=lambda g: g["index"])]
        assert served == played_through_onnxruntime(session, decode), name
        assert len(set(served)) > 1 or name == "heading", f"{name}: every game ended {served[0]}"
    own = call(f"{server}/v1/evaluations/{job['result']['evaluation_id']}")
    assert {f"policy:{name}" for name in MODELS} <= set(own["methods"])
    assert len(own["paired"]) == 2 * 6
    # pegq.mcnemar on the served games gives each of the server's paired tests, to the bit.
    def games_of(evaluation_id, method):
        episodes = call(f"{server}/v1/evaluations/{evaluation_id}/episodes?method={method}&limit=1000")["episodes"]
        return {"games": {"outcome": [g["outcome"] for g in sorted(episodes, key=lambda g: g["index"])]}}

    played = {"m2": games_of(own["id"], "m2")}
    for name, (policy_id, _, _) in uploaded.items():
        of_policy = next(e for e in listing if e["policy_id"] == policy_id and e["job_id"] == job["id"])
        played[f"policy:{name}"] = games_of(of_policy["id"], "policy")
    for test in own["paired"]:
        mine = pegq.mcnemar(played[test["a"]], played[test["b"]], test["outcome"])
        assert (mine["a_only"], mine["b_only"]) == (test["a_only"], test["b_only"]), test
        assert mine["p_value"] == test["p_value"], test
