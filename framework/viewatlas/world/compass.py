"""The virtual compass: a noisy, seeded reading of the true heading."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.geometry import wrap_angle


class Compass:
    """Reads the heading with Gaussian noise of ``noise_deg`` degrees (standard deviation).

    The reading is wrapped into [-pi, pi). The random generator is the compass's own, so a
    fixed seed gives the same sequence of readings.
    """

    def __init__(self, noise_deg: float, rng: np.random.Generator) -> None:
        if not math.isfinite(noise_deg) or noise_deg < 0:
            raise ValueError(f"compass noise must be a non-negative number, not {noise_deg}")
        self.noise = math.radians(noise_deg)
        self.rng = rng

    def read(self, heading: float) -> float:
        """One reading of ``heading`` (radians)."""
        noisy = heading + (self.rng.normal(0.0, self.noise) if self.noise > 0 else 0.0)
        return float(wrap_angle(noisy))

    def read_many(self, headings: NDArray[np.float64]) -> NDArray[np.float64]:
        """One reading per heading, in one call."""
        noisy = np.asarray(headings, dtype=np.float64)
        if self.noise > 0:
            noisy = noisy + self.rng.normal(0.0, self.noise, size=noisy.shape)
        return wrap_angle(noisy)
