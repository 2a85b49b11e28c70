import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import pegq

SIDES = [
    {"pursuers_control": "agents", "evader": "m2"},
    {"pursuers_control": "agents", "evader": "agent"},
    {"pursuers_control": "relay", "evader": "agent"},
    {"pursuers_control": "agents", "evader": "seek", "action": "heading"},
]


# PettingZoo's checkers report some failures as warnings: here every warning is an error.
@pytest.mark.parametrize("sides", SIDES)
@pytest.mark.filterwarnings("error")
def test_pettingzoo_accepts_the_env(sides):
    parallel_api_test(pegq.PursuitEvasionEnv(pursuers=3, grid=3.0, **sides), num_cycles=400)
    parallel_seed_test(lambda: pegq.PursuitEvasionEnv(pursuers=3, grid=3.0, **sides))


def test_the_agents_are_the_sides_asked_for_and_their_spaces_stay():
    env = pegq.PursuitEvasionEnv(pursuers=3)
    assert env.possible_agents == ["pursuer_0", "pursuer_1", "pursuer_2"]
    assert env.observation_space("pursuer_1") is env.observation_space("pursuer_1")
    assert env.action_space("pursuer_0") is env.action_space("pursuer_0")
    both = pegq.PursuitEvasionEnv(pursuers=2, evader="agent")
    assert both.possible_agents == ["evader", "pursuer_0", "pursuer_1"]
    assert pegq.PursuitEvasionEnv(pursuers=2, evader="agent", pursuers_control="relay").possible_agents == ["evader"]
    with pytest.raises(ValueError, match="at least one side"):
        pegq.PursuitEvasionEnv(evader="m3", pursuers_control="relay")
    with pytest.raises(ValueError, match="evader"):
        pegq.PursuitEvasionEnv(evader="m9")
    with pytest.raises(ValueError, match="weights"):
        pegq.PursuitEvasionEnv(evader="m1")


def test_pursuers_heading_at_the_evader_catch_it_and_rewards_are_zero_sum():
    env = pegq.PursuitEvasionEnv(pursuers=3, evader="seek", pursuer_speed=1.5, evader_speed=1.0, grid=4.0)
    captured = 0
    for episode in range(20):
        observations, infos = env.reset(seed=9, options={"episode": episode})
        while env.agents:
            positions = env._core.positions()
            evader = np.array(positions["evader"])
            actions = {}
            for i, p in enumerate(positions["pursuers"]):
                d = evader - np.array(p)
                actions[f"pursuer_{i}"] = np.array([np.arctan2(d[1], d[0])], dtype=np.float32)
            observations, rewards, terminations, truncations, infos = env.step(actions)
        outcome = infos["pursuer_0"]["outcome"]
        captured += outcome == "captured"
        assert rewards["pursuer_0"] == {"captured": 1.0, "reached": -1.0, "timeout": 0.0}[outcome]
        assert len(set(rewards.values())) == 1
    assert captured > 10


def test_relay_pursuers_against_an_agent_evader_are_evader_env():
    env = pegq.PursuitEvasionEnv(pursuers=3, evader="agent", pursuers_control="relay")
    single = pegq.EvaderEnv(pursuers=3)
    for episode in range(5):
        observations, _ = env.reset(seed=4, options={"episode": episode})
        observation, info = single.reset(seed=4, options={"episode": episode})
        while env.agents:
            assert np.array_equal(observations["evader"], observation)
            observations, rewards, *_ = env.step({"evader": 1})
            observation, reward, _, _, info = single.step(1)
            assert rewards["evader"] == reward
