"""pegq: multi-player pursuit-evasion games from "Min-Max Q-Learning for Multi-Player
Pursuit-Evasion Games" (Selvakumar and Bakolas), with the engine of the pegq server.

- ``EvaderEnv``: a Gymnasium environment of the evader against the pursuers' law.
- ``PursuitEvasionEnv``: a PettingZoo parallel environment of the evader and the pursuers.
- ``EvaderVectorEnv``: a Gymnasium vector environment stepping all of its games in Rust.
- ``policies``: the paper's methods (``M1``, ``M2``, ``M3``) and ``Seek``.
- ``evaluate`` and ``mcnemar``: the server's evaluation and exact paired test, on the games
  (seed, 0..episodes) that ``pegq eval --seed`` plays.
"""

import gymnasium

from . import policies
from ._core import GAME_PARAMETERS, OUTCOMES, observation_fields
from .envs import EvaderEnv
from .evaluation import evaluate, mcnemar
from .parallel import PursuitEvasionEnv
from .vector import EvaderVectorEnv

__all__ = [
    "EvaderEnv",
    "EvaderVectorEnv",
    "GAME_PARAMETERS",
    "OUTCOMES",
    "PursuitEvasionEnv",
    "evaluate",
    "mcnemar",
    "observation_fields",
    "policies",
]

if "pegq/Evader-v0" not in gymnasium.registry:
    gymnasium.register(id="pegq/Evader-v0", entry_point="pegq.envs:EvaderEnv")
