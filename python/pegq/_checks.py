"""The checks of the arguments the Python side takes itself (seeds, counts), so that a bad
one is a ValueError naming it, as the engine's game parameters are."""

import numpy as np


def whole(name, value, low=0, high=2**64):
    """`value` as an int in [low, high): a Python or NumPy integer, not a bool."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not low <= value < high:
        raise ValueError(f"{name}: must be an integer in [{low}, {high if high < 2**64 else '2^64'}), got {value!r}")
    return int(value)
