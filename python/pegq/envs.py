"""The evader's Gymnasium environment: one game at a time, against the pursuers' law."""

import math

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _core
from ._checks import whole


def observation_space(game):
    """The Box of the engine's observation layout (``pegq.observation_fields``) for a game's
    resolved parameters. Every bound is finite: a player starts in the arena and moves at most
    its speed times ``max_time``, so no relative coordinate exceeds ``grid + (v_e + max v_i)
    max_time``; the speeds lie in [0, speed], the time left in [0, max_time], psi_c, psi_a and
    psi_s in [0, 1], and psi_t (the time to the target) in [0, that reach / v_e]."""
    n, t = game["pursuers"], game["max_time"]
    reach = game["grid"] + (game["evader_speed"] + max(game["pursuer_speeds"])) * t
    low = np.full(3 * n + 8, -reach, dtype=np.float32)
    high = np.full(3 * n + 8, reach, dtype=np.float32)
    low[2 * n + 2 : 3 * n + 3] = 0.0
    high[2 * n + 2 : 3 * n + 3] = [game["evader_speed"], *game["pursuer_speeds"]]
    low[3 * n + 3 :], high[3 * n + 3] = 0.0, t
    high[3 * n + 4 : 3 * n + 7] = 1.0
    high[3 * n + 7] = reach / game["evader_speed"]
    return spaces.Box(low, high, dtype=np.float32)


def action_space(action):
    """``Discrete(4)`` for the paper's e1..e4, a heading in radians for ``"heading"``."""
    if action == "paper":
        return spaces.Discrete(4)
    return spaces.Box(-math.pi, math.pi, shape=(1,), dtype=np.float32)


def game_sequence(seed, options, current_seed, next_episode, strict=True):
    """The (seed, episode) a reset starts: a new seed starts at its game 0, else the next
    game; ``options={"episode": i}`` jumps to game i. Other options are refused when
    ``strict`` (a misspelt option is an error, not a silent new game)."""
    if seed is not None:
        current_seed, next_episode = whole("seed", seed), 0
    options = options or {}
    unknown = set(options) - {"episode"}
    if unknown and strict:
        raise ValueError(f"options: unknown option(s) {sorted(unknown)} (expected 'episode')")
    if "episode" in options:
        next_episode = whole("options: episode", options["episode"])
    return current_seed, next_episode


class EvaderEnv(gymnasium.Env):
    """The evader against the pursuers of the chosen ``pursuit`` law.

    Game parameters are the server's, with the evaluation's defaults (the paper's Table I
    setting). ``reset(seed=s)`` starts the games an evaluation with seed ``s`` plays: game
    (s, 0), then (s, 1), ... on later resets; ``options={"episode": i}`` jumps to game i. With
    no seed ever given, the games are those of seed 0.

    Actions: ``action="paper"`` is ``Discrete(4)``, the paper's e1 (flee the nearest pursuer),
    e2 (the largest gap), e3 (the target), e4 (normal to e1, toward the target);
    ``"heading"`` a direction in radians. Rewards: ``reward="outcome"`` is +1 on reaching the
    target, -1 on capture, 0 otherwise; ``"paper"`` Algorithm 2's stage reward R.
    ``terminated`` on capture or arrival, ``truncated`` at ``max_time``; ``info`` has the
    ``outcome`` (None while the game goes on), the ``time``, the ``stage``, the
    ``active_pursuer`` (the one relay pursuit moves next), the ``seed`` and the ``episode``.
    """

    metadata = {"render_modes": []}

    def __init__(self, *, action="paper", reward="outcome", render_mode=None, **game):
        if render_mode is not None:
            raise ValueError(f"render_mode: this environment draws nothing, got {render_mode!r}")
        self._core = _core.EvaderCore(action=action, reward=reward, **game)
        self.game = self._core.game
        self.observation_space = observation_space(self.game)
        self.action_space = action_space(action)
        self.observation_fields = self._core.observation_fields
        self._seed, self._next = 0, 0

    def reset(self, *, seed=None, options=None):
        self._seed, episode = game_sequence(seed, options, self._seed, self._next)
        super().reset(seed=seed)
        observation = self._core.reset(self._seed, episode)
        self._next = episode + 1
        return observation, self._core.info()

    def step(self, action):
        return self._core.step(action)

    def positions(self):
        """The players' and the target's positions now."""
        return self._core.positions()
