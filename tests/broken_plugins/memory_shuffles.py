"""Broken memory: train() shuffles the caller's list of pairs in place."""

from __future__ import annotations

from collections.abc import Sequence

from viewatlas.core.contracts import CommandPair
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Shuffle the pairs (seeded, in place: the caller's list changes), then learn."""
        if isinstance(pairs, list):
            self.rng.shuffle(pairs)
        super().train(pairs)


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("shuffles", Broken, options=KohonenOptions)
