"""Counter-based random numbers, vectorised over environments.

Every environment owns a 64-bit key (derived from its seed) and an episode counter.  A draw is a
pure function ``hash(key, episode, stream, index)``, so

* env ``i`` of a batch seeded with ``s`` produces exactly what a single env seeded with ``s + i``
  produces, whatever the batch size (the equivalence that batched = single env rests on this);
* the draws for all resetting envs are one numpy expression, with no per-env Python.

The mixer is SplitMix64 (Steele, Lea, Flood 2014), the standard seed scrambler of Java's
``SplittableRandom`` and of NumPy's ``SeedSequence`` predecessors.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser on a uint64 array (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = x + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def seed_to_key(seeds: np.ndarray) -> np.ndarray:
    """Map integer seeds to well-mixed uint64 keys."""
    return splitmix64(np.asarray(seeds, dtype=np.uint64))


def uniform(keys: np.ndarray, episodes: np.ndarray, stream: int, num: int) -> np.ndarray:
    """``(n, num)`` floats in [0, 1) for ``n`` envs, for draw group ``stream`` of each episode."""
    keys = np.asarray(keys, dtype=np.uint64)[:, None]
    ep = np.asarray(episodes, dtype=np.uint64)[:, None]
    idx = np.arange(num, dtype=np.uint64)[None, :]
    with np.errstate(over="ignore"):
        base = splitmix64(keys ^ splitmix64(ep * _M1 + np.uint64(stream) * _M2))
        bits = splitmix64(base + idx * _GOLDEN)
    # Top 53 bits -> double in [0, 1).
    return (bits >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def uniform_range(
    keys: np.ndarray, episodes: np.ndarray, stream: int, low, high, num: int | None = None
) -> np.ndarray:
    """Uniform draws in ``[low, high)`` (broadcast over the last axis)."""
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    n = num if num is not None else int(np.broadcast(low, high).size)
    u = uniform(keys, episodes, stream, n)
    return low + (high - low) * u
