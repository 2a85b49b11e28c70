"""The evader's vector environment: every game stepped in Rust, in one call."""

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from ._checks import whole
from .envs import action_space, observation_space


class EvaderVectorEnv(VectorEnv):
    """``num_envs`` games of ``EvaderEnv`` stepped together on rayon, with the GIL released.

    ``reset(seed=s)`` starts game k of seed s in slot k; each slot then plays games k,
    k + num_envs, k + 2 num_envs, ... of that seed (``reset()`` with no seed starts the last
    seed's games over, seed 0 at first), so the games are those of ``pegq eval --seed s`` and
    the results are bit-identical for any ``threads``. Autoreset is ``NEXT_STEP``: the step
    after a game ends starts that slot's next game (reward 0) and ignores its action.

    ``infos`` holds arrays of one entry per game: ``outcome`` (-1 while the game goes on, else
    an index of ``pegq.OUTCOMES``), ``episode`` (the game's index under the seed) and ``time``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs, *, action="paper", reward="outcome", threads=None, **game):
        num_envs = whole("num_envs", num_envs, low=1)
        if threads is not None:
            threads = whole("threads", threads, low=1)
        self._core = _core.VectorCore(num_envs, action=action, reward=reward, threads=threads, **game)
        self.num_envs = num_envs
        self.game = self._core.game
        self.single_observation_space = observation_space(self.game)
        self.single_action_space = action_space(action)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._dtype = np.int64 if action == "paper" else np.float64
        self._seed = 0

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._seed = whole("seed", seed)
            super().reset(seed=self._seed)
        if options:
            raise ValueError(f"options: this vector environment takes none, got {sorted(options)}")
        return self._core.reset(self._seed), {}

    def step(self, actions):
        actions = np.asarray(actions, dtype=self._dtype).reshape(self.num_envs)
        observations, rewards, terminated, truncated, outcome, episode, time = self._core.step(actions)
        infos = {"outcome": outcome, "episode": episode, "time": time}
        return observations, rewards, terminated, truncated, infos
