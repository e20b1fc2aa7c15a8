"""Broken memory: training draws from an unseeded generator, not context.rng."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from viewatlas.core.contracts import CommandPair
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Learn from a random nine tenths of the pairs, drawn unseeded: differs every run."""
        keep = np.random.default_rng().permutation(len(pairs))[: max(1, 9 * len(pairs) // 10)]
        super().train([pairs[i] for i in sorted(keep)])


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("unseeded", Broken, options=KohonenOptions)
