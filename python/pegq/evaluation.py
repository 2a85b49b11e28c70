"""Evaluation on the server's paired games, and the server's exact paired test."""

import json

from . import _core
from ._checks import whole
from .envs import EvaderEnv
from .policies import Policy


def evaluate(policy, *, episodes, seed, action="paper", **game):
    """Play ``policy`` on games (seed, 0), ..., (seed, episodes - 1) of the game ``game`` (the
    server's parameters and defaults) and return the server's evaluation of it.

    ``policy`` is a built-in policy (``pegq.policies.M2()``, ...: played by the engine's own
    evaluator, as ``pegq eval`` plays it) or any callable from an observation to an action of
    an ``EvaderEnv`` with ``action`` (``"paper"`` or ``"heading"``).

    Returns ``{"method", "episodes", "captured", "reached", "timeout"`` (each ``{"count",
    "rate", "ci95"}``, a 95% Wilson interval), ``"mean_stages", "mean_time_to_target",
    "games"}``, where ``games`` has the ``outcome``, ``stages`` and ``final_time`` of every
    game in order.
    """
    episodes, seed = whole("episodes", episodes, low=1), whole("seed", seed)
    if isinstance(policy, Policy):
        report = json.loads(_core.evaluate_builtin([policy._core], episodes, seed, **game))
        result = report["methods"][policy.name]
        return {"method": policy.name, **result}
    if not callable(policy):
        raise ValueError(f"policy: give a pegq policy or a callable observation -> action, got {policy!r}")
    env = EvaderEnv(action=action, **game)
    outcomes, stages, times = [], [], []
    for episode in range(episodes):
        observation, info = env.reset(seed=seed, options={"episode": episode})
        while info["outcome"] is None:
            observation, _, _, _, info = env.step(policy(observation))
        outcomes.append(info["outcome"])
        stages.append(info["stage"])
        times.append(info["time"])
    result = json.loads(_core.summarize(outcomes, stages, times))
    return {"method": getattr(policy, "__name__", "python"), **result,
            "games": {"outcome": outcomes, "stages": stages, "final_time": times}}


def mcnemar(a, b, outcome="captured"):
    """The server's exact paired test of two evaluations of the same games: ``a_only`` games
    ended in ``outcome`` under ``a`` and not under ``b``, ``b_only`` the reverse, and the
    two-sided exact McNemar p-value of those discordant counts."""
    if outcome not in _core.OUTCOMES:
        raise ValueError(f"outcome: must be one of {', '.join(_core.OUTCOMES)}, got {outcome!r}")
    games_a, games_b = a["games"]["outcome"], b["games"]["outcome"]
    if len(games_a) != len(games_b):
        raise ValueError(f"a and b played {len(games_a)} and {len(games_b)} games: a paired test needs the same games")
    a_only = sum(x == outcome and y != outcome for x, y in zip(games_a, games_b))
    b_only = sum(y == outcome and x != outcome for x, y in zip(games_a, games_b))
    return {"outcome": outcome, "a_only": a_only, "b_only": b_only, "p_value": _core.mcnemar(a_only, b_only)}
