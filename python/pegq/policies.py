"""The paper's methods as policies an environment can play: each is the engine's own
policy, deciding from the game's state and the game's random stream, so it makes bit for bit
the decisions the server makes on the same games.

    env = pegq.EvaderEnv(action="heading", seed=...)
    policy = pegq.policies.M2()
    observation, info = env.reset(seed=7)
    observation, reward, terminated, truncated, info = env.step(policy.act(env))
"""

import json
import os

from . import _core


class Policy:
    """A built-in method. ``act(env)`` is its decision in ``env``'s current game, as an
    action of that env."""

    def __init__(self, method, weights=None):
        self._core = _core.BuiltinPolicy(method, weights)

    @property
    def name(self):
        """The API's name: ``m1``, ``m2``, ``m3`` or ``seek``."""
        return self._core.name

    @property
    def label(self):
        """The paper's label: ``M-1``, ``M-2``, ``M-3`` or ``Seek``."""
        return self._core.label

    def act(self, env):
        """The decision at ``env``'s current state (an ``EvaderEnv``, wrapped or not). With
        ``action="heading"`` the env moves along the method's exact direction."""
        return env.unwrapped._core.decide(self._core)

    def __repr__(self):
        return repr(self._core)


def _weights_text(weights):
    if isinstance(weights, (str, os.PathLike)):
        path = os.fspath(weights)
        if not os.path.isfile(path):
            raise ValueError(f"weights: no such file {path!r} (give a path, or the weights as a dict or list)")
        with open(path, encoding="utf-8") as f:
            return f.read()
    if isinstance(weights, (dict, list, tuple)):
        try:
            return json.dumps(weights, allow_nan=False)
        except ValueError as e:
            raise ValueError(f"weights: every number must be finite ({e})") from None
    raise ValueError(f"weights: give a path, a dict or a list, got {type(weights).__name__}")


class M1(Policy):
    """M-1: the 2 x 4 game of a learned Q-function. ``weights`` is a ``pegq train --out``
    file (its path), a weights resource of the server (``GET /v1/weights/{id}``, as a dict),
    a bare model, or the paper's four weights as a list; linear or network."""

    def __init__(self, weights):
        super().__init__("m1", _weights_text(weights))


class M2(Policy):
    """M-2: the N x (N+1) game of time to capture and target heading (Algorithm 1). It
    chooses among N + 1 directions, so it plays in an env with ``action="heading"``."""

    def __init__(self):
        super().__init__("m2")


class M3(Policy):
    """M-3: the fixed 2 x 4 game of heading reward plus the least next-state learning
    variable."""

    def __init__(self):
        super().__init__("m3")


class Seek(Policy):
    """The baseline: straight at the target (e3)."""

    def __init__(self):
        super().__init__("seek")
