"""Run-time contract checks at the slot boundary, for the learning-side slots.

The host (:meth:`viewatlas.host.PluginHost.build`) hands every run a component wrapped in a
guard of its slot. The guard calls the plugin and checks what it returns where the host
receives it: its type, and the shape and dtype of its arrays. A value that breaks the contract
ends the command with one sentence naming the plugin and the rule (a :class:`ContractError`,
exit status 2), instead of a traceback deep inside the learner or the drawings.

The checks are the cheap part of the contract, a few comparisons per call and never a copy,
so they run on every step; the conformance kit (:mod:`viewatlas.testing`) checks the rest
(determinism, no NaN, idempotence) once, before a plugin is published. Every other attribute
of a guard is the component's own (``guard.component`` is the component itself).

The guards of the pose-side slots (sensor, observers, replay) are in
:mod:`viewatlas.world.boundary`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import (
    Candidates,
    Code,
    Command,
    CommandPair,
    HeavyChange,
    Reachability,
    View,
)
from viewatlas.core.errors import PluginError

_F32 = np.dtype(np.float32)


class ContractError(PluginError):
    """A plugin's component returned a value that breaks its slot's contract."""


def kind(value: object) -> str:
    """The name of ``value``'s type for messages (``numpy.bool`` apart from ``bool``)."""
    t = type(value)
    return f"numpy.{t.__name__}" if t.__module__ == "numpy" else t.__name__


class Guard:
    """What every guard shares: the component, how messages name it, attribute forwarding.

    Args:
        component: what the plugin's factory built.
        where: how messages name it, such as ``"heavy_change 'levenshtein' (plugin 'x')"``.
    """

    __slots__ = ("component", "where")
    contract = ""

    def __init__(self, component: Any, where: str) -> None:
        self.component = component
        self.where = where

    def __getattr__(self, name: str) -> Any:
        if name in Guard.__slots__:  # not set yet (while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.component, name)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.component!r})"

    def broken(self, rule: str) -> NoReturn:
        """Raise the :class:`ContractError` saying that ``rule`` is broken."""
        raise ContractError(f"{self.where} broke the {self.contract} contract: {rule}.")


def code_problem(code: object) -> str | None:
    """What is wrong with ``code`` as a :class:`Code`, or ``None``."""
    if not isinstance(code, Code):
        return f"it must return a Code, not {kind(code)}"
    d = code.descriptors
    if not isinstance(d, np.ndarray) or d.dtype != _F32 or d.ndim != 2:
        shape = getattr(d, "shape", "?")
        return (
            f"a Code's descriptors must be a 2-D float32 array, not {kind(d)} "
            f"{getattr(d, 'dtype', '')} of shape {shape}"
        )
    if type(code.symbols) is not str or d.shape[0] != len(code.symbols) or d.shape[1] < 2:
        return (
            f"a Code's descriptors must have one row per symbol and at least 2 columns "
            f"(bearing, range), not shape {d.shape} for {len(code.symbols)} symbols"
        )
    outline = code.outline
    if outline is not None and (
        not isinstance(outline, np.ndarray)
        or outline.dtype != _F32
        or outline.ndim != 2
        or outline.shape[1] != 2
    ):
        return "a Code's outline must be None or an (m, 2) float32 array"
    return None


class GuardedEncoder(Guard):
    """A view encoder whose codes are checked."""

    __slots__ = ()
    contract = "ViewEncoder"

    def encode(self, view: View) -> Code:
        """The component's code of ``view``, checked."""
        code = self.component.encode(view)
        problem = code_problem(code)
        if problem is not None:
            self.broken(f"encode(view): {problem}")
        return code  # type: ignore[no-any-return]


def heavy_change_problem(result: object) -> str | None:
    """What is wrong with ``result`` as a :class:`HeavyChange`, or ``None``."""
    if not isinstance(result, HeavyChange):
        return f"it must return a HeavyChange, not {kind(result)}"
    if type(result.heavy) is not bool:
        return f"HeavyChange.heavy must be a bool, not {kind(result.heavy)}"
    if type(result.score) is not float:
        return f"HeavyChange.score must be a float, not {kind(result.score)}"
    return None


class GuardedHeavyChange(Guard):
    """A heavy-change test whose decisions are checked."""

    __slots__ = ()
    contract = "HeavyChangeTest"

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """The component's decision on ``a`` and ``b``, checked."""
        result = self.component.compare(a, b)
        problem = heavy_change_problem(result)
        if problem is not None:
            self.broken(f"compare(a, b): {problem}")
        return result  # type: ignore[no-any-return]

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """The component's decisions on ``a`` and each of ``others``, checked (their number,
        and the first and last)."""
        results = self.component.compare_many(a, others)
        if not isinstance(results, Sequence) or len(results) != len(others):
            count = len(results) if isinstance(results, Sequence) else kind(results)
            self.broken(
                f"compare_many(a, others) must return a list of one HeavyChange per code, "
                f"{len(others)} here, not {count}"
            )
        for result in (results[0], results[-1]) if results else ():
            problem = heavy_change_problem(result)
            if problem is not None:
                self.broken(f"compare_many(a, others): {problem}")
        return list(results) if type(results) is not list else results


def command_problem(command: object, *, optional: bool) -> str | None:
    """What is wrong with ``command`` as a :class:`Command` (or ``None`` when ``optional``)."""
    if command is None and optional:
        return None
    if not isinstance(command, Command):
        also = " or None" if optional else ""
        return f"the command must be a Command{also}, not {kind(command)}"
    return None


class GuardedMemory(Guard):
    """An inverse memory whose estimates and reachability tests are checked."""

    __slots__ = ()
    contract = "InverseMemory"

    def train(self, pairs: Sequence[CommandPair]) -> None:
        """Train the component."""
        self.component.train(pairs)

    def estimate(self, a: Code, b: Code) -> Command | None:
        """The component's estimate, checked."""
        command = self.component.estimate(a, b)
        problem = command_problem(command, optional=True)
        if problem is not None:
            self.broken(f"estimate(a, b): {problem}")
        return command  # type: ignore[no-any-return]

    def reachable(self, a: Code, b: Code) -> Reachability:
        """The component's test on reachability, checked."""
        answer = self.component.reachable(a, b)
        if not isinstance(answer, Reachability):
            self.broken(f"reachable(a, b) must return a Reachability, not {kind(answer)}")
        if type(answer.reachable) is not bool:
            self.broken(
                f"reachable(a, b): Reachability.reachable must be a bool, not "
                f"{kind(answer.reachable)}"
            )
        problem = command_problem(answer.command, optional=True)
        if problem is not None:
            self.broken(f"reachable(a, b): {problem}")
        return answer

    def state(self) -> dict[str, Any]:
        """The component's state, checked to be a mapping."""
        state = self.component.state()
        if not isinstance(state, Mapping):
            self.broken(f"state() must return a dict, not {kind(state)}")
        return state  # type: ignore[return-value]

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore the component's state."""
        self.component.load_state(state)


class GuardedFilter(Guard):
    """A loop-closure filter whose selections are checked."""

    __slots__ = ()
    contract = "LoopFilter"

    def select(self, current: Code, current_step: int, candidates: Candidates) -> NDArray[np.intp]:
        """The component's selection, checked: a 1-D integer array of positions into
        ``candidates``, strictly increasing."""
        positions = self.component.select(current, current_step, candidates)
        if not isinstance(positions, np.ndarray) or positions.ndim != 1:
            shape = getattr(positions, "shape", "")
            self.broken(
                f"select() must return a 1-D array of positions, not {kind(positions)} {shape}"
            )
        if positions.dtype.kind not in "iu":
            self.broken(f"select() must return integer positions, not {positions.dtype}")
        n = len(candidates)
        if positions.size and (
            positions[0] < 0 or positions[-1] >= n or (np.diff(positions) <= 0).any()
        ):
            self.broken(
                f"select() must return positions into the {n} candidates in increasing order, "
                f"each once"
            )
        return positions


__all__ = [
    "ContractError",
    "Guard",
    "GuardedEncoder",
    "GuardedFilter",
    "GuardedHeavyChange",
    "GuardedMemory",
    "code_problem",
    "command_problem",
    "heavy_change_problem",
    "kind",
]
