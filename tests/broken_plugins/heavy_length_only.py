"""Broken heavy-change test: the score is the Levenshtein distance of the symbol strings, so a
far object vanishing weighs as much as a near one."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rapidfuzz.distance import Levenshtein

from viewatlas.core.contracts import Code, ComponentContext, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry


@dataclass(frozen=True)
class CountOptions:
    """Heavy change when more than ``edits`` edits turn one string into the other."""

    edits: int = 2


class Broken:
    """A heavy-change test that counts the edits of the prescription."""

    def __init__(self, options: CountOptions, context: ComponentContext) -> None:
        self.options = options

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """The edit count of ``a`` into ``b``."""
        if a.symbols == b.symbols:
            return HeavyChange(False, 0.0, ())
        ops = Levenshtein.editops(a.symbols, b.symbols)
        edits = tuple((str(e.tag), int(e.src_pos), int(e.dest_pos)) for e in ops)
        return HeavyChange(len(edits) > self.options.edits, float(len(edits)), edits)

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """One :meth:`compare` per code."""
        return [self.compare(a, b) for b in others]


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the broken test."""
    registry.add("edit-count", Broken, options=CountOptions, capabilities=("symmetric",))
