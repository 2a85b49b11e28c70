"""The two-sided game as a PettingZoo parallel environment."""

import math

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _core
from .envs import action_space, game_sequence, observation_space
from .policies import M1, M2, M3, Seek

_EVADERS = {"m1": M1, "m2": M2, "m3": M3, "seek": Seek}


class PursuitEvasionEnv(ParallelEnv):
    """The evader and N pursuers, with agents ``evader`` and ``pursuer_0``..``pursuer_{N-1}``.

    ``pursuers_control="agents"`` makes every pursuer an agent (its action a heading in
    radians; it moves at its full speed); ``"relay"`` has them play the game's ``pursuit``
    law. ``evader="agent"`` makes the evader an agent (actions as ``EvaderEnv``'s ``action``);
    ``"m1"`` (with ``weights``), ``"m2"``, ``"m3"`` or ``"seek"`` has the env play that method
    for it, exactly as the server does. So pursuers can be trained against M-2, or an evader
    against learning pursuers; at least one side must be agents.

    Every agent observes the whole state in the engine's layout (``pegq.observation_fields``).
    Rewards are zero-sum: the evader's as ``EvaderEnv``'s ``reward``, every pursuer's its
    negative. Seeds and games are those of ``EvaderEnv``.
    """

    metadata = {"name": "pegq_pursuit_evasion_v0", "render_modes": []}

    def __init__(self, *, pursuers_control="agents", evader="m2", action="paper", reward="outcome", weights=None,
                 **game):
        if pursuers_control not in ("agents", "relay"):
            raise ValueError(f"pursuers_control: must be 'agents' or 'relay', got {pursuers_control!r}")
        if evader != "agent" and evader not in _EVADERS:
            raise ValueError(f"evader: must be 'agent', 'm1', 'm2', 'm3' or 'seek', got {evader!r}")
        if evader != "agent" and pursuers_control != "agents":
            raise ValueError("evader and pursuers_control: at least one side must be agents")
        if weights is not None and evader != "m1":
            raise ValueError("weights: only evader='m1' takes weights")
        builtin = None
        if evader != "agent":
            builtin = (M1(weights) if evader == "m1" else _EVADERS[evader]())._core
        self._core = _core.EvaderCore(action=action, reward=reward, evader=builtin, **game)
        self.game = self._core.game
        n = self.game["pursuers"]
        self._pursuers_are_agents = pursuers_control == "agents"
        self._evader_is_agent = evader == "agent"
        pursuers = [f"pursuer_{i}" for i in range(n)] if self._pursuers_are_agents else []
        self.possible_agents = (["evader"] if self._evader_is_agent else []) + pursuers
        self.agents = []
        observation = observation_space(self.game)
        heading = spaces.Box(-math.pi, math.pi, shape=(1,), dtype=np.float32)
        self._observation_spaces = {a: observation for a in self.possible_agents}
        self._action_spaces = {a: (action_space(action) if a == "evader" else heading) for a in self.possible_agents}
        self._seed, self._next = 0, 0

    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    def reset(self, seed=None, options=None):
        # PettingZoo's API test resets with options of its own, so others are let through.
        self._seed, episode = game_sequence(seed, options, self._seed, self._next, strict=False)
        observation = self._core.reset(self._seed, episode)
        self._next = episode + 1
        self.agents = list(self.possible_agents)
        info = self._core.info()
        return {a: observation for a in self.agents}, {a: dict(info) for a in self.agents}

    def step(self, actions):
        if not self.agents:
            raise ValueError("step: the game has ended; call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: missing for {missing}")
        evader = actions["evader"] if self._evader_is_agent else None
        headings = None
        if self._pursuers_are_agents:
            headings = np.array(
                [np.asarray(actions[f"pursuer_{i}"], dtype=np.float64).reshape(-1)[0] for i in range(self.game["pursuers"])],
                dtype=np.float64,
            )
        observation, reward, terminated, truncated, info = self._core.step_joint(evader, headings)
        agents = self.agents
        rewards = {a: (reward if a == "evader" else -reward) for a in agents}
        if terminated or truncated:
            self.agents = []
        return (
            {a: observation for a in agents},
            rewards,
            {a: terminated for a in agents},
            {a: truncated for a in agents},
            {a: dict(info) for a in agents},
        )
