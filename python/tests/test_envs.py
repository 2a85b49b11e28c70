import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pegq


# Gymnasium's checker reports an observation outside its space, a wrong dtype or a NaN reward
# as a warning: here every warning is an error. The one named exception: the heading action's
# Box is in radians, not the [-1, 1] the checker recommends (a change of the action's meaning,
# left to the outside-learners issue).
HEADING_BOX = "ignore:.*symmetric and normalized"


@pytest.mark.parametrize("action", ["paper", pytest.param("heading", marks=pytest.mark.filterwarnings(HEADING_BOX))])
@pytest.mark.parametrize("reward", ["outcome", "paper"])
@pytest.mark.filterwarnings("error")
def test_gymnasium_accepts_the_env(action, reward):
    check_env(pegq.EvaderEnv(action=action, reward=reward, pursuers=3, grid=4.0), skip_render_check=True)
    made = gymnasium.make("pegq/Evader-v0", action=action, reward=reward, pursuers=2)
    check_env(made.unwrapped, skip_render_check=True)
    observation, info = made.reset(seed=3)
    assert observation in made.observation_space and info["episode"] == 0


def test_resets_walk_through_the_games_of_a_seed():
    env = pegq.EvaderEnv(pursuers=4)
    first, info = env.reset(seed=7)
    assert (info["seed"], info["episode"]) == (7, 0)
    second, info = env.reset()
    assert info["episode"] == 1
    jumped, info = env.reset(options={"episode": 0})
    assert np.array_equal(jumped, first) and info["episode"] == 0
    again, info = env.reset(seed=7, options={"episode": 1})
    assert np.array_equal(again, second)
    other, _ = env.reset(seed=8)
    assert not np.array_equal(other, first)
    fresh = pegq.EvaderEnv(pursuers=4)
    assert np.array_equal(fresh.reset()[0], pegq.EvaderEnv(pursuers=4).reset(seed=0)[0])


def test_the_observation_is_the_documented_layout():
    env = pegq.EvaderEnv(pursuers=3, pursuer_speeds=[1.0, 1.5, 2.0], evader_speed=0.9)
    observation, _ = env.reset(seed=1)
    fields = env.observation_fields
    assert fields == pegq.observation_fields(3) and len(fields) == observation.shape[0] == 17
    at = dict(zip(fields, observation.tolist()))
    positions = env.positions()
    evader, target = positions["evader"], positions["target"]
    assert at["target_dx"] == pytest.approx(target[0] - evader[0], abs=1e-5)
    assert at["pursuer_2_dy"] == pytest.approx(positions["pursuers"][2][1] - evader[1], abs=1e-5)
    assert (at["evader_speed"], at["pursuer_1_speed"]) == (pytest.approx(0.9), 1.5)
    assert at["time_left"] == pytest.approx(env.game["max_time"])
    assert at["psi_t"] == pytest.approx(math.dist(evader, target) / 0.9, rel=1e-6)
    assert all(0.0 <= at[k] <= 1.0 for k in ("psi_c", "psi_a", "psi_s"))
    assert observation.dtype == np.float32 and observation in env.observation_space


def test_steps_end_by_the_rules_and_report_them():
    env = pegq.EvaderEnv(pursuers=2, grid=2.0)
    outcomes = set()
    for episode in range(30):
        _, info = env.reset(seed=5, options={"episode": episode})
        total = 0.0
        while True:
            _, reward, terminated, truncated, info = env.step(2)
            total += reward
            if terminated or truncated:
                break
        outcomes.add(info["outcome"])
        assert terminated == (info["outcome"] in ("captured", "reached"))
        assert truncated == (info["outcome"] == "timeout")
        assert total == {"captured": -1.0, "reached": 1.0, "timeout": 0.0}[info["outcome"]]
        assert 0 < info["time"] <= info["stage"] * env.game["dt"] + 1e-12
        assert 0 <= info["active_pursuer"] < 2
    assert {"captured", "reached"} <= outcomes


def test_a_walled_arena_keeps_every_player_inside_and_the_open_one_does_not():
    def farthest(arena):
        # Slow pursuers, so the evader runs east for the whole game: off the square, or
        # along its wall.
        game = {"pursuers": 2, "pursuer_speed": 0.2, "evader_speed": 1.0, "grid": 1.0, "max_time": 4.0}
        env = pegq.EvaderEnv(action="heading", arena=arena, **game)
        assert env.game["arena"] == arena
        env.reset(seed=2)
        reach = 0.0
        while True:
            _, _, terminated, truncated, _ = env.step(np.array([0.0], dtype=np.float32))
            positions = env.positions()
            for x, y in [positions["evader"], *positions["pursuers"]]:
                reach = max(reach, abs(x - 0.5), abs(y - 0.5))
            if terminated or truncated:
                return reach

    assert farthest("walled") <= 0.5 + 1e-12
    assert farthest("open") > 0.5


def test_the_paper_reward_is_algorithm_2s_stage_reward():
    env = pegq.EvaderEnv(reward="paper", pursuers=3)
    observation, _ = env.reset(seed=2)
    psi_s = observation[-2]
    before = env.positions()
    observation, reward, terminated, truncated, info = env.step(2)
    assert info["outcome"] is None
    # Heading straight at the target: H = 1, so R = 1 + psi'_s - psi_s.
    assert reward == pytest.approx(1.0 + observation[-2] - psi_s, abs=1e-6)
    heading = np.array(before["target"]) - np.array(before["evader"])
    env2 = pegq.EvaderEnv(reward="paper", pursuers=3, action="heading")
    env2.reset(seed=2)
    _, reward2, *_ = env2.step(np.array([math.atan2(heading[1], heading[0])], dtype=np.float32))
    assert reward2 == pytest.approx(reward, abs=1e-6)


@pytest.mark.parametrize(
    "game, named",
    [
        ({"pursuers": 0}, "pursuers"),
        ({"pursuers": -1}, "pursuers"),
        ({"pursuers": 2.5}, "pursuers"),
        ({"pursuers": True}, "pursuers"),
        ({"evader_speed": float("nan")}, "evader_speed"),
        ({"pursuer_speed": -1.0}, "pursuer_speed"),
        ({"pursuer_speeds": [1.0]}, "pursuer_speeds"),
        ({"pursuer_speeds": "fast"}, "pursuer_speeds"),
        ({"grid": "ten"}, "grid"),
        ({"grid": float("inf")}, "grid"),
        ({"dt": 0.0}, "dt"),
        ({"dt": 10.0, "max_time": 1.0}, "dt"),
        ({"capture_radius": 1e300}, "capture_radius"),
        ({"target_radius": None}, "target_radius"),
        ({"max_time": 1e12}, "max_time"),
        ({"capture_check": "sometimes"}, "capture_check"),
        ({"arena": "round"}, "arena"),
        ({"pursuit": "p9"}, "pursuit"),
        ({"pursuers": 10**30}, "pursuers"),
        ({"speed": 1.0}, "speed"),
    ],
)
def test_bad_game_parameters_raise_value_error_naming_them(game, named):
    with pytest.raises(ValueError, match=named):
        pegq.EvaderEnv(**game)
    with pytest.raises(ValueError, match=named):
        pegq.EvaderVectorEnv(2, **game)


@pytest.mark.parametrize("num_envs, threads, named", [(-1, None, "num_envs"), (2.0, None, "num_envs"), (2, -1, "threads")])
def test_bad_vector_sizes_raise_value_error(num_envs, threads, named):
    with pytest.raises(ValueError, match=named):
        pegq.EvaderVectorEnv(num_envs, threads=threads)


def test_bad_actions_seeds_and_options_raise_value_error():
    env = pegq.EvaderEnv(pursuers=2)
    env.reset(seed=1)
    for action in (4, -1, 1.5, "e1", None):
        with pytest.raises(ValueError, match="action"):
            env.step(action)
    heading = pegq.EvaderEnv(pursuers=2, action="heading")
    heading.reset(seed=1)
    for action in (float("nan"), [1.0, 2.0], "north", np.array([np.inf])):
        with pytest.raises(ValueError, match="action"):
            heading.step(action)
    for seed in (-1, 2**64, 1.5, "7"):
        with pytest.raises(ValueError, match="seed"):
            env.reset(seed=seed)
        with pytest.raises(ValueError, match="seed"):
            pegq.evaluate(pegq.policies.M2(), episodes=3, seed=seed)
        with pytest.raises(ValueError, match="seed"):
            pegq.EvaderVectorEnv(2).reset(seed=seed)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"episodes": 3})
    with pytest.raises(ValueError, match="action"):
        pegq.EvaderEnv(action="north")
    with pytest.raises(ValueError, match="reward"):
        pegq.EvaderEnv(reward="money")
    # After the errors the env still plays.
    env.reset(seed=1)
    assert env.step(2)[4]["stage"] == 1


def test_an_ended_game_stays_ended():
    env = pegq.EvaderEnv(pursuers=1, grid=1.0)
    env.reset(seed=4)
    while True:
        _, _, terminated, truncated, info = env.step(2)
        if terminated or truncated:
            break
    stage = info["stage"]
    _, reward, terminated, truncated, info = env.step(2)
    assert (reward, terminated, truncated, info["stage"]) == (0.0, False, False, stage)
