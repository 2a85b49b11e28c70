import numpy as np
import pytest

import pegq


def play(env, steps, seed=11):
    """Observations, rewards and episode ends of `steps` steps of fixed actions."""
    observations, _ = env.reset(seed=seed)
    trace = [observations.copy()]
    actions = np.arange(env.num_envs) % 4
    for _ in range(steps):
        observations, rewards, terminated, truncated, infos = env.step(actions)
        trace += [observations.copy(), rewards.copy(), terminated.copy(), truncated.copy(), infos["episode"].copy()]
    return trace


def test_bit_identical_for_any_number_of_threads():
    runs = [play(pegq.EvaderVectorEnv(97, pursuers=3, grid=2.0, threads=t), 300) for t in (1, 2, 3)]
    for other in runs[1:]:
        assert all(np.array_equal(a, b) for a, b in zip(runs[0], other))
    default = play(pegq.EvaderVectorEnv(97, pursuers=3, grid=2.0), 300)
    assert all(np.array_equal(a, b) for a, b in zip(runs[0], default))


def test_slot_k_plays_the_games_k_k_plus_n_of_the_seed_with_next_step_autoreset():
    n = 5
    vector = pegq.EvaderVectorEnv(n, pursuers=2, grid=2.0)
    single = pegq.EvaderEnv(pursuers=2, grid=2.0)
    observations, _ = vector.reset(seed=3)
    for k in range(n):
        assert np.array_equal(observations[k], single.reset(seed=3, options={"episode": k})[0])
    # Follow slot 1 through three games, stepping a single env beside it.
    slot, games = 1, []
    single.reset(seed=3, options={"episode": slot})
    ended, reset_seen = False, 0
    while len(games) < 3:
        observations, rewards, terminated, truncated, infos = vector.step(np.full(n, 2))
        if ended:
            # NEXT_STEP: the step after an end starts the slot's next game, reward 0.
            assert rewards[slot] == 0.0 and not terminated[slot] and not truncated[slot]
            episode = slot + n * len(games)
            assert infos["episode"][slot] == episode and infos["outcome"][slot] == -1
            assert np.array_equal(observations[slot], single.reset(seed=3, options={"episode": episode})[0])
            ended, reset_seen = False, reset_seen + 1
            continue
        observation, reward, term, trunc, info = single.step(2)
        assert np.array_equal(observations[slot], observation) and rewards[slot] == reward
        assert (terminated[slot], truncated[slot]) == (term, trunc)
        if term or trunc:
            assert pegq.OUTCOMES[infos["outcome"][slot]] == info["outcome"]
            assert infos["time"][slot] == info["time"]
            games.append(info["outcome"])
            ended = True
    assert reset_seen == 2


def test_spaces_are_batched_and_bad_actions_refused():
    env = pegq.EvaderVectorEnv(4, action="heading", pursuers=2)
    assert env.observation_space.shape == (4, 14) and env.single_observation_space.shape == (14,)
    observations, _ = env.reset(seed=0)
    assert observations in env.observation_space
    observations, *_ = env.step(env.action_space.sample())
    assert observations.dtype == np.float32
    with pytest.raises(ValueError, match="actions"):
        env.step(np.full(4, np.nan))
    with pytest.raises(ValueError):
        env.step(np.zeros(3))
    paper = pegq.EvaderVectorEnv(4, pursuers=2)
    paper.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        paper.step(np.array([0, 1, 2, 7]))
    for num_envs in (0, 2**21):
        with pytest.raises(ValueError, match="num_envs"):
            pegq.EvaderVectorEnv(num_envs)
    with pytest.raises(ValueError, match="threads"):
        pegq.EvaderVectorEnv(2, threads=0)
