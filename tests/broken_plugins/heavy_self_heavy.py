"""Broken heavy-change test: ``>=`` instead of ``>`` with a threshold of 0, so every pair,
a code against itself included, is a heavy change."""

from __future__ import annotations

from dataclasses import dataclass

from viewatlas.core.contracts import Code, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions


@dataclass(frozen=True, slots=True)
class EagerOptions(LevenshteinOptions):
    """The default test's options with a threshold of 0."""

    threshold: float = 0.0


class Broken(Levenshtein):
    """The default test with one defect."""

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """Heavy when the score reaches the threshold (it should exceed it)."""
        result = super().compare(a, b)
        return HeavyChange(result.score >= self.threshold, result.score, result.prescription)


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the broken test."""
    registry.add("eager", Broken, options=EagerOptions, capabilities=("symmetric",))
