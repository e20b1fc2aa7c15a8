"""One seed drives every random choice: each component gets its own generator from it.

A component's generator depends only on the run's seed and the component's name, so adding a
component, or changing the order components are built in, does not change the others' numbers.
"""

from __future__ import annotations

import zlib

import numpy as np


def rng_for(seed: int, *names: str) -> np.random.Generator:
    """The random generator of the component called ``names`` in a run seeded with ``seed``.

    >>> bool(rng_for(1, "sensor").random() == rng_for(1, "sensor").random())
    True
    """
    key = tuple(zlib.crc32(name.encode("utf-8")) for name in names)
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=key))
