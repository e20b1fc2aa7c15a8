"""Conformance checks of the ``heavy_change`` slot
(:class:`viewatlas.core.contracts.HeavyChangeTest`).

A heavy-change test (THC) compares two codes and returns a
:class:`~viewatlas.core.contracts.HeavyChange`: the decision, the score it thresholds and the
editorial prescription (EP) it used. It must never call a code heavy against itself, be
symmetric when it declares the capability ``"symmetric"``, give in :meth:`compare_many` the
decisions of :meth:`compare`, decide from what the EP edits (not only from how many edits there
are), leave its inputs unchanged, and give results of the right types.

Every check is ``check_heavy_change_*(impl, kit)`` with a :class:`HeavyChangeKit`: it builds
the test, and gives the codes it is checked on. The codes are what a view encoder (the default
``singular-points`` unless the kit names another) makes of views cast in the world: a flow of
views one small command apart, views of nearly the same places, a view with no returns, one of
three beams, a full-circle one, and a block seen near and far. So a test is checked on the codes
it will meet, whatever columns its encoder gives them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np
from numpy.typing import NDArray
from rapidfuzz.distance import Levenshtein

from viewatlas.core.contracts import Code, HeavyChange, View
from viewatlas.testing.building import build, component_context
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.kit import Checked, Kit, paper_world
from viewatlas.testing.samples import bearings_of, copy_code, range_views

if TYPE_CHECKING:
    from viewatlas.world.world import World

BATCH = 120
"""How many codes :func:`check_heavy_change_many_matches_single` passes to ``compare_many``."""
SCORE_TOLERANCE = 1e-9
"""How far (relative) two scores that must be equal may differ."""
OPS = frozenset({"replace", "insert", "delete"})
"""The operations of a prescription."""
DEFAULT_ENCODER = "singular-points"
"""The encoder whose codes the kit compares, unless :attr:`HeavyChangeKit.encoder` says."""
DEFAULT_ENCODER_OPTIONS: Mapping[str, object] = MappingProxyType({"outline_points": 96})
"""Its options: it keeps each view's outline, so that tests comparing views by their
geometry (as ``overlap`` does) are checked too, on the laser-log configuration's outline."""
STEP = (0.4, math.radians(1.5))
"""A small command of the kit's flow: forward distance (world units) and turn (radians)."""
NEARBY = 120
"""How many views of nearly the flow's places are cast once (:meth:`HeavyChangeKit.perturbed`
draws from them): at the flow's poses jittered by 0.3 units and 1 degree."""
PAPER_SAMPLES = "data/paper_views.npz"
"""The ranges of the paper world's flow and nearby views, cast once with the real ray caster
and shipped (:func:`write_paper_samples`), so that checking a heavy-change test on the
default world loads no ray caster."""


def flow_poses(world: World) -> NDArray[np.float64]:
    """Five poses from the robot's start in ``world``, one small command (:data:`STEP`)
    apart."""
    start = world.robot.start
    headings = start.heading + STEP[1] * np.arange(5)
    steps = np.zeros((5, 2))
    steps[1:] = STEP[0] * np.column_stack([np.cos(headings[:-1]), np.sin(headings[:-1])])
    xy = np.array([start.x, start.y]) + np.cumsum(steps, axis=0)
    return np.column_stack([xy, headings])


def cast_samples(world: World) -> dict[str, NDArray[np.float64]]:
    """The ranges of the kit's views in ``world``, cast with the real ray caster: ``flow``
    at :func:`flow_poses`, and ``nearby`` (:data:`NEARBY` views at the flow's poses jittered
    by a fixed draw)."""
    flow = flow_poses(world)
    rng = np.random.default_rng(2024)
    nearby = flow[np.arange(NEARBY) % len(flow)].copy()
    nearby[:, :2] += rng.normal(0.0, 0.3, (NEARBY, 2))
    nearby[:, 2] += rng.normal(0.0, math.radians(1.0), NEARBY)
    return {
        name: np.stack([v.ranges for v in range_views(world, poses)])
        for name, poses in (("flow", flow), ("nearby", nearby))
    }


def write_paper_samples(path: Path) -> Path:
    """Write :func:`cast_samples` of the paper world to ``path`` (the shipped
    :data:`PAPER_SAMPLES`; a test checks that it still equals a fresh cast)."""
    samples = cast_samples(paper_world())
    np.savez_compressed(path, flow=samples["flow"], nearby=samples["nearby"])
    return path


# -- the kit ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class HeavyChangeKit(Kit):
    """Builds heavy-change tests, and the codes they are checked on.

    Every code is what an encoder makes of a view cast in the world, so the checks assume
    nothing of a code's descriptor columns: a test is checked on the codes of the encoder it
    is meant to run with (:attr:`encoder`).

    Attributes:
        encoder: the view encoder whose codes the tests compare: a registered name, an
            :class:`~viewatlas.core.registry.Implementation` or a bare factory.
        encoder_options: the options it is built with (as :attr:`Kit.options` are given).
    """

    slot: ClassVar[str] = "heavy_change"
    needs: ClassVar[str] = "A heavy-change test needs compare(a, b) and compare_many(a, others)."

    encoder: Checked | str = DEFAULT_ENCODER
    encoder_options: object = field(default_factory=lambda: DEFAULT_ENCODER_OPTIONS)

    @functools.cached_property
    def encode(self) -> Callable[[View], Code]:
        """The encoder's ``encode``, built with its default options."""
        encoder = self.encoder
        if isinstance(encoder, str):
            from viewatlas.host import PluginHost

            encoder = PluginHost().implementation("view_encoder", encoder)
        built = build(
            encoder,
            "view_encoder",
            component_context("view_encoder", seed=self.seed),
            self.encoder_options,
            needs="The heavy-change kit needs a view encoder with encode(view).",
        )
        return cast("Callable[[View], Code]", built.encode)

    @functools.cached_property
    def _ranges(self) -> dict[str, NDArray[np.float64]]:
        if self.world is not None:
            return cast_samples(self.world)
        shipped = resources.files("viewatlas.testing").joinpath(PAPER_SAMPLES)
        with shipped.open("rb") as stream, np.load(stream) as arrays:
            return {name: np.array(arrays[name]) for name in ("flow", "nearby")}

    def _views(self, name: str, *, compass: bool) -> list[View]:
        bearings, max_range = bearings_of(), self._blank.max_range
        return [
            View(np.array(row), bearings, max_range, "inf", compass=0.1 * i if compass else None)
            for i, row in enumerate(self._ranges[name])
        ]

    @property
    def codes(self) -> tuple[Code, ...]:
        """The kit's codes: a flow of views one small command apart, then special cases.

        The flow is cast at :func:`flow_poses`. Then: a view where every beam is a no-return,
        a view of three beams, a full-circle view of a square room, and the near and far
        blocks of :attr:`blocks`. Each call gives fresh copies, so that a test that changes
        the codes it compares cannot change what the next check is given.
        """
        return tuple(copy_code(code) for code in self._codes)

    @property
    def blocks(self) -> tuple[Code, Code, Code]:
        """Three codes of views with nothing in sight but a block ahead: none, a near one
        (range 5, 24 degrees wide) and the same block far away (range 120); fresh copies."""
        empty, near, far = (copy_code(code) for code in self._blocks)
        return empty, near, far

    @functools.cached_property
    def _codes(self) -> tuple[Code, ...]:
        views = self._views("flow", compass=True)
        three = View(np.array([3.0, 7.0, 3.5]), bearings_of(3, 60.0), 10.0)
        full = np.linspace(-math.pi, math.pi, 360, endpoint=False)
        full.flags.writeable = False
        ring = 5.0 / np.maximum(np.abs(np.cos(full)), np.abs(np.sin(full)))
        special = [self._blank, three, View(ring, full, 20.0)]
        return tuple(self._encoded(views + special)) + self._blocks[1:]

    @functools.cached_property
    def _blocks(self) -> tuple[Code, Code, Code]:
        bearings = bearings_of()
        ahead = np.abs(bearings) <= math.radians(12.0)
        views = [self._blank]
        for distance in (5.0, 120.0):
            ranges = np.where(ahead, distance, np.inf)
            views.append(View(ranges, bearings, self._blank.max_range))
        empty, near, far = self._encoded(views)
        return empty, near, far

    def perturbed(self, count: int, seed: int) -> list[Code]:
        """``count`` codes of views from nearly the flow's places (drawn, seeded, from the
        :data:`NEARBY` views), their ranges scaled by up to 3 %: what a test sees from nearly
        the same place."""
        rng = np.random.default_rng(seed)
        nearby = self._views("nearby", compass=False)
        picks = rng.choice(len(nearby), size=count, replace=count > len(nearby))
        scaled = [
            View(
                nearby[k].ranges * rng.uniform(0.97, 1.03), nearby[k].bearings, nearby[k].max_range
            )
            for k in picks
        ]
        return self._encoded(scaled)

    @functools.cached_property
    def _blank(self) -> View:
        bearings = bearings_of()
        return View(np.full(bearings.size, np.inf), bearings, self.scene_world.size * math.sqrt(2))

    def _encoded(self, views: Sequence[View]) -> list[Code]:
        codes = []
        for k, view in enumerate(views):
            try:
                codes.append(self.encode(view))
            except Exception as exc:
                raise ConformanceError(
                    f"the kit's encoder {self.encoder!r} fails on sample view {k} "
                    f"({type(exc).__name__}: {exc}); check it with the view-encoder checks first."
                ) from None
        return codes


def _describe(code: Code, index: int) -> str:
    return f"code {index} ({code.symbols!r})"


def _compare(test: Any, a: Code, b: Code, what: str) -> HeavyChange:
    try:
        result = test.compare(a, b)
    except Exception as exc:
        raise ConformanceError(
            f"compare() of {what} raised {type(exc).__name__}: {exc}; a heavy-change test must "
            f"take any two codes, including empty ones."
        ) from None
    if not isinstance(result, HeavyChange):
        raise ConformanceError(
            f"compare() of {what} returned a {type(result).__name__}; return a "
            f"viewatlas.core.contracts.HeavyChange."
        )
    return result


def _compare_many(test: Any, a: Code, others: Sequence[Code], what: str) -> list[HeavyChange]:
    try:
        results = test.compare_many(a, others)
    except Exception as exc:
        raise ConformanceError(
            f"compare_many() of {what} raised {type(exc).__name__}: {exc}; it must take any "
            f"sequence of codes, including an empty one."
        ) from None
    if not isinstance(results, list):
        raise ConformanceError(
            f"compare_many() of {what} returned a {type(results).__name__}; return a list with "
            f"one HeavyChange per code."
        )
    if len(results) != len(others):
        raise ConformanceError(
            f"compare_many() of {what} returned {len(results)} results for {len(others)} codes; "
            f"return one HeavyChange per code, in order."
        )
    return results


def _type_name(value: object) -> str:
    kind = type(value)
    return (
        kind.__qualname__
        if kind.__module__ == "builtins"
        else f"{kind.__module__}.{kind.__qualname__}"
    )


def _same_score(x: float, y: float) -> bool:
    return x == y or abs(x - y) <= SCORE_TOLERANCE * max(1.0, abs(x), abs(y))


# -- checks of one built test ----------------------------------------------------------------------


def check_heavy_change_result_types(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check the form of the results of ``compare`` and ``compare_many``.

    ``heavy`` must be a ``bool``, ``score`` a finite ``float`` >= 0 (``compare_many`` may give
    ``inf`` for a pair a bound proves heavy), ``prescription`` a tuple of ``(op, i, j)`` tuples
    with ``op`` in ``replace``, ``insert``, ``delete`` and ``i``, ``j`` ints that index the two
    codes (a deleted or replaced ``i`` is a symbol of the first code, an inserted or replaced
    ``j`` one of the second; the other index is a position, at most the length).

    Raises:
        ConformanceError: a field has the wrong type or an impossible value.
    """
    test = kit.build(impl)
    codes = list(kit.codes)
    for i, a in enumerate(codes):
        for j, b in enumerate(codes):
            what = f"{_describe(a, i)} and {_describe(b, j)}"
            _check_result(_compare(test, a, b, what), a, b, f"compare() of {what}", True)
    many = _compare_many(test, codes[0], codes, f"{_describe(codes[0], 0)} against the kit's codes")
    for j, (b, result) in enumerate(zip(codes, many, strict=True)):
        if not isinstance(result, HeavyChange):
            raise ConformanceError(
                f"compare_many() result {j} is a {type(result).__name__}; return HeavyChange "
                f"objects."
            )
        _check_result(result, codes[0], b, f"compare_many() result {j}", False)


def _check_result(result: HeavyChange, a: Code, b: Code, where: str, finite: bool) -> None:
    if not isinstance(result.heavy, bool):
        raise ConformanceError(
            f"{where}: heavy is a {_type_name(result.heavy)}; give a Python bool (bool(x))."
        )
    score = result.score
    if not isinstance(score, float) or isinstance(score, np.floating):
        raise ConformanceError(
            f"{where}: score is a {_type_name(score)}; give a Python float (float(x))."
        )
    if not score >= 0.0 or (finite and not math.isfinite(score)):
        raise ConformanceError(
            f"{where}: score is {score!r}; a score is a finite cost >= 0"
            + ("." if finite else " (or inf for a pair a bound proves heavy).")
        )
    prescription = result.prescription
    if not isinstance(prescription, tuple):
        raise ConformanceError(
            f"{where}: prescription is a {type(prescription).__name__}; give a tuple of "
            f"(op, i, j) tuples."
        )
    n, m = len(a), len(b)
    for edit in prescription:
        ok = isinstance(edit, tuple) and len(edit) == 3
        if ok:
            op, i, j = edit
            ok = (
                op in OPS
                and all(isinstance(x, int) and not isinstance(x, bool) for x in (i, j))
                and 0 <= i <= n
                and 0 <= j <= m
                and (op == "insert" or i < n)
                and (op == "delete" or j < m)
            )
        if not ok:
            raise ConformanceError(
                f"{where}: prescription holds {edit!r}; each edit is (op, i, j) with op in "
                f"'replace', 'insert', 'delete' and int indices into the codes of {n} and {m} "
                f"symbols."
            )


def check_heavy_change_self_is_not_heavy(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that a code against itself, or an equal copy, is never a heavy change.

    The result must be ``HeavyChange(False, 0.0, ())``: no heavy change, score 0, an empty
    prescription (the paper: "If ... EP is empty then the strings are equivalent and there is
    no HC"), from ``compare`` and from ``compare_many``.

    Raises:
        ConformanceError: a code is heavy, scores above 0 or has edits against itself.
    """
    test = kit.build(impl)
    codes = list(kit.codes)
    for i, code in enumerate(codes):
        copy = copy_code(code)
        for other, how in ((code, "itself"), (copy, "an equal copy")):
            what = f"{_describe(code, i)} against {how}"
            _expect_self(_compare(test, code, other, what), f"compare() of {what}")
        many = _compare_many(test, code, [code, copy], f"{_describe(code, i)} against itself")
        for result, how in zip(many, ("itself", "an equal copy"), strict=True):
            _expect_self(result, f"compare_many() of {_describe(code, i)} against {how}")


def _expect_self(result: HeavyChange, where: str) -> None:
    if result.heavy or result.score != 0.0 or result.prescription != ():
        raise ConformanceError(
            f"{where} gives heavy={result.heavy!r}, score={result.score!r}, prescription="
            f"{result.prescription!r}; a code against itself is never a heavy change: return "
            f"HeavyChange(False, 0.0, ())."
        )


def check_heavy_change_symmetric(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that a test declaring ``"symmetric"`` gives the same decision and score both ways.

    Every pair of the kit's codes and of perturbed variants of them is compared as ``(a, b)``
    and ``(b, a)``.

    Raises:
        ConformanceError: the decisions or the scores (within 1e-9, relative) differ.
    """
    test = kit.build(impl)
    codes = list(kit.codes)
    pool = codes + kit.perturbed(2 * len(codes), 1)
    for i, a in enumerate(pool):
        for j in range(i + 1, len(pool)):
            b = pool[j]
            ab = _compare(test, a, b, f"pool codes {i} and {j}")
            ba = _compare(test, b, a, f"pool codes {j} and {i}")
            if ab.heavy != ba.heavy or not _same_score(ab.score, ba.score):
                raise ConformanceError(
                    f"compare(a, b) gives heavy={ab.heavy!r}, score={ab.score!r} but compare(b, a) "
                    f"gives heavy={ba.heavy!r}, score={ba.score!r} for a = {a.symbols!r}, b = "
                    f"{b.symbols!r}; the test declares 'symmetric': analyse each pair in one "
                    f"canonical order (and mirror the prescription), or do not declare it."
                )


def check_heavy_change_many_matches_single(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that ``compare_many`` gives the decisions ``compare`` gives, pair by pair.

    Each kit code is compared with a batch of :data:`BATCH` codes (the kit's codes and
    perturbed variants), and with an empty batch. The decisions must be equal; a pair that is
    not heavy must also get the same score and prescription (only pairs a bound proves heavy
    may skip the full analysis).

    Raises:
        ConformanceError: a decision, or the result of a pair that is not heavy, differs.
    """
    test = kit.build(impl)
    codes = list(kit.codes)
    batch = codes + kit.perturbed(max(0, BATCH - len(codes)), 2)
    for i, a in enumerate(codes):
        if _compare_many(test, a, [], f"{_describe(a, i)} against no codes") != []:
            raise ConformanceError("compare_many() of an empty batch must return [].")
        many = _compare_many(test, a, batch, f"{_describe(a, i)} against {len(batch)} codes")
        for k, b in enumerate(batch):
            single = _compare(test, a, b, f"{_describe(a, i)} and batch code {k}")
            got = many[k]
            if (
                not isinstance(got, HeavyChange)
                or got.heavy != single.heavy
                or (
                    not single.heavy
                    and (
                        not _same_score(got.score, single.score)
                        or got.prescription != single.prescription
                    )
                )
            ):
                raise ConformanceError(
                    f"compare_many() of {_describe(a, i)} gives {got!r} for batch code {k} "
                    f"({b.symbols!r}) but compare() gives {single!r}; compare_many must give the "
                    f"decisions of compare (skip only pairs a proven bound puts above the "
                    f"threshold)."
                )


def check_heavy_change_uses_the_prescription(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that the decision weighs what the EP edits, not only how many edits it has.

    The kit's blocks (:attr:`HeavyChangeKit.blocks`): a block ahead at range 5 that vanishes
    from an empty view (or appears in it), and the same block at range 120. Their codes have
    the same symbols, so the same Levenshtein distance to the empty code, but a near object
    vanishing must score more than a far one (``docs/heavy_change.md``: far objects cost
    little, near objects appearing or vanishing cost most).

    Raises:
        ConformanceError: the far pair scores as much as the near one, or more.
    """
    test = kit.build(impl)
    empty, near, far = kit.blocks
    distance = Levenshtein.distance(near.symbols, empty.symbols)
    for how in ("vanishes", "appears"):
        pairs = [(near, empty), (far, empty)]
        if how == "appears":
            pairs = [(b, a) for a, b in pairs]
        near_score = _compare(test, *pairs[0], f"a near block that {how}").score
        far_score = _compare(test, *pairs[1], f"a far block that {how}").score
        if not near_score > far_score:
            raise ConformanceError(
                f"a near block (range 5) that {how} scores {near_score!r} and the same block far "
                f"away (range 120) scores {far_score!r}, with the same Levenshtein distance "
                f"({distance}); weigh the edits of the prescription (near objects appearing or "
                f"vanishing cost most, far ones little), not only their number."
            )


def check_heavy_change_does_not_mutate(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that ``compare`` and ``compare_many`` leave the codes and the batch unchanged.

    Raises:
        ConformanceError: a code's symbols, descriptors, outline or read-only flags changed, or
            the batch list was reordered or resized.
    """
    test = kit.build(impl)
    codes = list(kit.codes)
    kept = [
        (
            c.symbols,
            np.array(c.descriptors, copy=True),
            c.fov,
            c.max_range,
            None if c.outline is None else np.array(c.outline, copy=True),
        )
        for c in codes
    ]
    batch = list(codes)
    for i, a in enumerate(codes):
        for j, b in enumerate(codes):
            _compare(test, a, b, f"{_describe(a, i)} and {_describe(b, j)}")
        _compare_many(test, a, batch, f"{_describe(a, i)} against the kit's codes")
    for i, (code, (symbols, rows, fov, max_range, points)) in enumerate(
        zip(codes, kept, strict=True)
    ):
        same = (
            code.symbols == symbols
            and code.fov == fov
            and code.max_range == max_range
            and np.array_equal(code.descriptors, rows, equal_nan=True)
            and (
                code.outline is None
                if points is None
                else code.outline is not None
                and np.array_equal(code.outline, points, equal_nan=True)
                and not code.outline.flags.writeable
            )
        )
        if not same or code.descriptors.flags.writeable:
            raise ConformanceError(
                f"{_describe(code, i)} changed while being compared (its symbols, descriptors, "
                f"outline or read-only flags); a heavy-change test must not change the codes it "
                f"compares: work on copies."
            )
    if len(batch) != len(codes) or any(x is not y for x, y in zip(batch, codes, strict=True)):
        raise ConformanceError(
            "compare_many() changed the list of codes it was given (reordered or resized it); "
            "leave the caller's sequence as it was."
        )


def check_heavy_change_decision_follows_score(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that the decision is a threshold on the score: every heavy pair scores more than
    every pair that is not heavy.

    Raises:
        ConformanceError: a pair that is not heavy scores at least as much as a heavy one.
    """
    test = kit.build(impl)
    codes = list(kit.codes)
    pool = codes + kit.perturbed(len(codes), 3)
    heavy: list[tuple[float, str]] = []
    calm: list[tuple[float, str]] = []
    for i, a in enumerate(pool):
        for j, b in enumerate(pool):
            result = _compare(test, a, b, f"pool codes {i} and {j}")
            (heavy if result.heavy else calm).append(
                (result.score, f"({a.symbols!r}, {b.symbols!r})")
            )
    if heavy and calm:
        low = min(heavy)
        high = max(calm)
        if not low[0] > high[0]:
            raise ConformanceError(
                f"the pair {high[1]} is not heavy with score {high[0]!r} but the pair {low[1]} is "
                f"heavy with score {low[0]!r}; a heavy change is a score above a threshold."
            )


# -- checks that build tests -----------------------------------------------------------------------


def check_heavy_change_builds(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that the test builds from the kit's options (its defaults unless given).

    Raises:
        ConformanceError: the factory raised, or built something without ``compare`` and
            ``compare_many``.
    """
    kit.build(impl)


def check_heavy_change_deterministic(impl: Checked, kit: HeavyChangeKit) -> None:
    """Check that results depend only on the codes: two tests built with the same seed agree,
    and a test gives the same result again after other comparisons (no state leaks through
    caches).

    Raises:
        ConformanceError: a result differs.
    """
    codes = list(kit.codes)
    pool = codes + kit.perturbed(len(codes), 4)
    first = kit.build(impl, seed=5)
    second = kit.build(impl, seed=5)
    pairs = [(a, b) for a in pool for b in pool]
    before = [_compare(first, a, b, "a pair") for a, b in pairs]
    for a in pool[:3]:
        first.compare_many(a, pool * 3)
    again = [_compare(first, a, b, "a pair") for a, b in pairs]
    other = [_compare(second, a, b, "a pair") for a, b in reversed(pairs)][::-1]
    for k, (x, y, z) in enumerate(zip(before, again, other, strict=True)):
        a, b = pairs[k]
        if x != y:
            raise ConformanceError(
                f"compare({a.symbols!r}, {b.symbols!r}) gives {x!r}, then {y!r} after other "
                f"comparisons; a result must depend only on the two codes (check what your "
                f"caches are keyed on)."
            )
        if x != z:
            raise ConformanceError(
                f"two tests built with the same seed give {x!r} and {z!r} for "
                f"compare({a.symbols!r}, {b.symbols!r}) when the pairs come in another order; a "
                f"result must depend only on the two codes: draw every random number from "
                f"context.rng and keep no state between comparisons (hysteresis belongs to the "
                f"learner)."
            )


# -- the catalogue ---------------------------------------------------------------------------------

KIT = HeavyChangeKit
"""The kit the ``heavy_change`` checks take."""

CHECKS: tuple[SlotCheck, ...] = tuple(
    SlotCheck.of("heavy_change", check, **how)
    for check, how in (
        (check_heavy_change_builds, {"gate": True}),
        (check_heavy_change_result_types, {}),
        (check_heavy_change_self_is_not_heavy, {}),
        (check_heavy_change_symmetric, {"requires": ("symmetric",)}),
        (check_heavy_change_many_matches_single, {}),
        (check_heavy_change_uses_the_prescription, {"kind": "quality"}),
        (check_heavy_change_decision_follows_score, {}),
        (check_heavy_change_does_not_mutate, {}),
        (check_heavy_change_deterministic, {}),
    )
)
"""The checks of the ``heavy_change`` slot, in the order they run."""


__all__ = [
    "BATCH",
    "CHECKS",
    "DEFAULT_ENCODER",
    "DEFAULT_ENCODER_OPTIONS",
    "KIT",
    "NEARBY",
    "OPS",
    "PAPER_SAMPLES",
    "SCORE_TOLERANCE",
    "HeavyChangeKit",
    "cast_samples",
    "check_heavy_change_builds",
    "check_heavy_change_decision_follows_score",
    "check_heavy_change_deterministic",
    "check_heavy_change_does_not_mutate",
    "check_heavy_change_many_matches_single",
    "check_heavy_change_result_types",
    "check_heavy_change_self_is_not_heavy",
    "check_heavy_change_symmetric",
    "check_heavy_change_uses_the_prescription",
    "flow_poses",
    "write_paper_samples",
]
