"""The same games as the server: methods played through the environments, and through
pegq.evaluate, give the per-game outcomes of `pegq eval` with the same seed and game."""

import json

import pytest
from conftest import eval_games, run

import pegq

GAME = {"pursuers": 4, "evader_speed": 1.0, "grid": 10.0}
FLAGS = ["--pursuers", "4", "--evader-speed", "1", "--grid", "10", "--seed", "7"]
EPISODES = 200


def stepped(policy, action, episodes=EPISODES, **game):
    env = pegq.EvaderEnv(action=action, **game)
    games = []
    for episode in range(episodes):
        _, info = env.reset(seed=7, options={"episode": episode})
        while info["outcome"] is None:
            _, _, _, _, info = env.step(policy.act(env))
        games.append((info["outcome"], info["stage"], info["time"]))
    return games


def evaluated(result):
    g = result["games"]
    return list(zip(g["outcome"], g["stages"], g["final_time"]))


def test_m2_step_by_step_and_evaluated_is_pegq_eval(pegq_bin, tmp_path):
    server = eval_games(pegq_bin, tmp_path, "m2", *FLAGS, "--episodes", str(EPISODES))
    assert len(server) == EPISODES
    assert stepped(pegq.policies.M2(), "heading", **GAME) == server
    assert evaluated(pegq.evaluate(pegq.policies.M2(), episodes=EPISODES, seed=7, **GAME)) == server
    # Outcomes differ between games, so the comparison could fail.
    assert len({o for o, _, _ in server}) > 1


@pytest.mark.parametrize("method", ["m3", "seek"])
def test_m3_and_seek_play_the_papers_actions_exactly(pegq_bin, tmp_path, method):
    server = eval_games(pegq_bin, tmp_path, method, *FLAGS, "--episodes", "100")
    policy = {"m3": pegq.policies.M3, "seek": pegq.policies.Seek}[method]()
    assert stepped(policy, "paper", episodes=100, **GAME) == server
    assert stepped(policy, "heading", episodes=100, **GAME) == server


def test_m1_with_trained_weights_is_pegq_eval(pegq_bin, tmp_path):
    weights = tmp_path / "weights.json"
    run(pegq_bin, "train", "--episodes", "30", "--seed", "3", "--quiet", "--out", str(weights))
    server = eval_games(pegq_bin, tmp_path, "m1", *FLAGS, "--episodes", "100", "--weights", str(weights))
    m1 = pegq.policies.M1(weights)
    assert stepped(m1, "paper", episodes=100, **GAME) == server
    assert evaluated(pegq.evaluate(m1, episodes=100, seed=7, **GAME)) == server
    # The same weights given as the document's dict, and as the paper's four numbers.
    document = json.loads(weights.read_text())
    assert stepped(pegq.policies.M1(document), "paper", episodes=20, **GAME) == server[:20]
    assert stepped(pegq.policies.M1(document["w"]), "paper", episodes=20, **GAME) == server[:20]
    # A weights resource of the server (GET /v1/weights/{id}) has the same "w" among its fields.
    resource = {"id": 3, "job_id": 5, "w": document["w"], "model": {"kind": "linear", "parameters": 4},
                "converged": False, "partial": False, "episodes": 30, "created_at": "2026-12-21T00:00:00Z"}
    assert stepped(pegq.policies.M1(resource), "paper", episodes=20, **GAME) == server[:20]


def test_a_network_m1_plays_as_the_server_plays_it(pegq_bin, tmp_path):
    weights = tmp_path / "mlp.json"
    run(pegq_bin, "train", "--episodes", "5", "--seed", "2", "--q", "mlp", "--quiet", "--out", str(weights))
    server = eval_games(pegq_bin, tmp_path, "m1", *FLAGS, "--episodes", "30", "--weights", str(weights))
    assert stepped(pegq.policies.M1(weights), "paper", episodes=30, **GAME) == server


def test_evaluate_gives_the_servers_statistics(pegq_bin):
    stats = json.loads(run(pegq_bin, "eval", "--methods", "m2,m3", "--json", "--quiet", *FLAGS, "--episodes", "300"))
    for policy in (pegq.policies.M2(), pegq.policies.M3()):
        ours = pegq.evaluate(policy, episodes=300, seed=7, **GAME)
        theirs = stats["methods"][policy.name]
        for key in ("episodes", "captured", "reached", "timeout", "mean_stages", "mean_time_to_target"):
            assert ours[key] == theirs[key], key


def test_a_python_callable_is_judged_on_the_same_games():
    seek = pegq.evaluate(lambda observation: 2, episodes=150, seed=7, **GAME)
    builtin = pegq.evaluate(pegq.policies.Seek(), episodes=150, seed=7, **GAME)
    assert evaluated(seek) == evaluated(builtin)
    assert {k: seek[k] for k in ("captured", "reached", "timeout")} == {
        k: builtin[k] for k in ("captured", "reached", "timeout")
    }
    m2 = pegq.evaluate(pegq.policies.M2(), episodes=150, seed=7, **GAME)
    test = pegq.mcnemar(m2, seek, "captured")
    by_hand = sum(a == "captured" and b != "captured" for a, b in zip(m2["games"]["outcome"], seek["games"]["outcome"]))
    assert test["a_only"] == by_hand and 0.0 <= test["p_value"] <= 1.0
    assert pegq.mcnemar(m2, m2)["p_value"] == 1.0


def test_m2_cannot_pretend_to_choose_among_the_papers_actions():
    env = pegq.EvaderEnv(action="paper", **GAME)
    env.reset(seed=7)
    with pytest.raises(ValueError, match="heading"):
        pegq.policies.M2().act(env)


def test_bad_policies_and_weights_raise_value_error(tmp_path):
    with pytest.raises(ValueError, match="weights"):
        pegq.policies.M1(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="weights"):
        pegq.policies.M1([1.0, 2.0])
    with pytest.raises(ValueError, match="weights"):
        pegq.policies.M1([1.0, float("nan"), 0.0, 0.0])
    with pytest.raises(ValueError, match="episodes"):
        pegq.evaluate(pegq.policies.M2(), episodes=0, seed=1)
    with pytest.raises(ValueError, match="policy"):
        pegq.evaluate("m2", episodes=1, seed=1)
    with pytest.raises(ValueError, match="outcome"):
        pegq.mcnemar({"games": {"outcome": []}}, {"games": {"outcome": []}}, "won")
