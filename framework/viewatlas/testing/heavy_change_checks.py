"""Conformance checks of the ``heavy_change`` slot
(:class:`viewatlas.core.contracts.HeavyChangeTest`).

A heavy-change test (THC) compares two codes and returns a
:class:`~viewatlas.core.contracts.HeavyChange`: the decision, the score it thresholds and the
editorial prescription (EP) it used. It must never call a code heavy against itself, be
symmetric when it declares the capability ``"symmetric"``, give in :meth:`compare_many` the
decisions of :meth:`compare`, decide from what the EP edits (not only from how many edits there
are), leave its inputs unchanged, and give results of the right types.

Checks of one built test take ``(test, codes=None)``; checks that build tests themselves take
``(impl_or_factory, options=None)``. The codes default to :func:`heavy_change_codes`: hand-built
codes in the layout of the default encoder ``singular-points`` (columns bearing, range, near,
far, vertex angle, left face, right face), as a flow of views one small command apart, plus an
empty code, a code of one symbol and a full-circle code. Each carries an outline (its symbols'
points in the robot frame, and a step's far point: :func:`outline_of`), so that a test comparing
views by their geometry is checked too. Build a test for your own checks with
:func:`make_heavy_change`; pass codes of your own encoder when your test needs its columns.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rapidfuzz.distance import Levenshtein

from viewatlas.core.contracts import (
    BEARING,
    RANGE,
    Code,
    ComponentContext,
    HeavyChange,
)
from viewatlas.core.registry import Implementation
from viewatlas.testing.building import build, component_context
from viewatlas.testing.checks import CheckKind, ConformanceError, SlotCheck
from viewatlas.world.world import World

HeavyChangeSource = Implementation | Callable[..., Any]
"""A registered heavy-change implementation, or a bare factory ``factory(options, context)``."""

BATCH = 120
"""How many codes :func:`check_heavy_change_many_matches_single` passes to ``compare_many``."""
SCORE_TOLERANCE = 1e-9
"""How far (relative) two scores that must be equal may differ."""
OPS = frozenset({"replace", "insert", "delete"})
"""The operations of a prescription."""
_FAR = 3
"""The descriptor column of a step's far range in the ``singular-points`` layout."""


# -- codes ---------------------------------------------------------------------------------------


def code_of(
    symbols: str,
    points: Sequence[Sequence[float]],
    *,
    fov: float = math.pi,
    max_range: float = 141.4,
) -> Code:
    """A code in the ``singular-points`` layout from ``(bearing_deg, range[, far])`` points.

    A step (U, D) gets its near range and far range (``far`` or twice the range); a vertex
    (T, O) a vertex angle of 90 degrees and faces of 10 units. The code's outline, for tests
    that compare views by their geometry, is :func:`outline_of` its symbols and rows.
    """
    rows = np.zeros((len(symbols), 7), dtype=np.float64)
    for k, (letter, point) in enumerate(zip(symbols, points, strict=True)):
        bearing, r = float(point[0]), float(point[1])
        rows[k, BEARING] = math.radians(bearing)
        rows[k, RANGE] = r
        rows[k, 2] = r
        if letter in "UD":
            rows[k, _FAR] = float(point[2]) if len(point) > 2 else 2.0 * r
        else:
            rows[k, _FAR] = r
            rows[k, 4] = math.radians(90.0)
            rows[k, 5:7] = 10.0
    descriptors = rows.astype(np.float32)
    return Code(symbols, descriptors, fov, max_range, None, outline_of(symbols, descriptors))


def outline_of(symbols: str, rows: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    """The outline of a code in the ``singular-points`` layout: each symbol's point
    ``x = r cos b, y = r sin b`` in the robot frame (bearing ``b``, range ``r``), and for a
    step (U, D) also its far point, at the far range on the same bearing; in scan order, as
    an ``(m, 2)`` float32 array.
    """
    points: list[tuple[float, float]] = []
    for letter, row in zip(symbols, rows, strict=True):
        bearing = float(row[BEARING])
        c, s = math.cos(bearing), math.sin(bearing)
        points.append((float(row[RANGE]) * c, float(row[RANGE]) * s))
        if letter in "UD":
            points.append((float(row[_FAR]) * c, float(row[_FAR]) * s))
    return np.array(points, dtype=np.float32).reshape(-1, 2)


def heavy_change_codes() -> list[Code]:
    """The kit's codes: a short flow of views one small command apart, and special cases.

    The flow: a room corner far to the right, a near block ahead whose right edge slides and
    whose far side changes, a far vertex, then a near object appearing from behind the block
    (a heavy change for any sensible test); then an empty code, a code of one symbol at the
    edge of the field of view, and a full-circle code.
    """
    flow = [
        code_of("ODUT", [(-40, 45), (-8, 9, 30), (12, 9, 40), (50, 70)]),
        code_of("ODUT", [(-41, 44), (-8.5, 8.7, 30), (12.5, 8.7, 41), (50.5, 69)]),
        code_of("ODTT", [(-42, 43), (-9, 8.4, 30), (13, 8.4), (51, 68)]),
        code_of(
            "ODUDUT",
            [(-43, 42), (-9.5, 8.1, 30), (13.5, 8.1, 14), (20, 10, 30), (28, 10.5, 42), (52, 67)],
        ),
        code_of(
            "ODUDUT",
            [(-44, 41), (-10, 7.8, 29), (14, 7.8, 14), (21, 9.6, 29), (29, 10, 41), (53, 66)],
        ),
    ]
    special = [
        code_of("", []),
        code_of("T", [(87, 20)]),
        code_of("UDTO", [(-170, 5, 9), (-60, 5, 9), (30, 12), (120, 30)], fov=2 * math.pi),
    ]
    return flow + special


def perturbed_codes(codes: Sequence[Code], count: int, seed: int = 0) -> list[Code]:
    """``count`` variants of ``codes``: bearings and ranges jittered, symbols dropped, seeded.

    A variant of a code with an outline gets the outline of its jittered rows
    (:func:`outline_of`).
    """
    rng = np.random.default_rng(seed)
    variants = []
    for k in range(count):
        base = codes[k % len(codes)]
        rows = np.array(base.descriptors, dtype=np.float64)
        keep = np.ones(len(base), dtype=bool)
        if len(base) > 1 and rng.random() < 0.3:
            keep[rng.integers(len(base))] = False
        rows[:, BEARING] += rng.normal(0.0, math.radians(1.0), len(base))
        rows[:, RANGE:4] *= rng.uniform(0.97, 1.03, (len(base), 1))
        symbols = "".join(c for c, k2 in zip(base.symbols, keep, strict=True) if k2)
        kept = rows[keep].astype(np.float32)
        variants.append(
            Code(
                symbols,
                kept,
                base.fov,
                base.max_range,
                base.compass,
                None if base.outline is None else outline_of(symbols, kept),
            )
        )
    return variants


def _codes(codes: Sequence[Code] | None) -> list[Code]:
    return heavy_change_codes() if codes is None else list(codes)


def _copy(code: Code) -> Code:
    """An equal code that is a different object."""
    return Code(
        code.symbols,
        np.array(code.descriptors, copy=True),
        code.fov,
        code.max_range,
        code.compass,
        None if code.outline is None else np.array(code.outline, copy=True),
    )


def _describe(code: Code, index: int) -> str:
    return f"code {index} ({code.symbols!r})"


# -- building tests --------------------------------------------------------------------------------


def make_context(*, seed: int = 0) -> ComponentContext:
    """The context the kit builds with (:func:`~viewatlas.testing.building.component_context`)."""
    return component_context("heavy_change", seed=seed)


def make_heavy_change(
    impl_or_factory: HeavyChangeSource, options: object = None, *, seed: int = 0
) -> Any:
    """Build a heavy-change test the way a run would, for checking it.

    Args:
        impl_or_factory: a registered :class:`~viewatlas.core.registry.Implementation`, or a bare
            factory ``factory(options, context)`` (its ``Options`` attribute, if any, gives the
            default options).
        options: an options instance, a mapping of option values (checked like a config
            table), or ``None`` for the defaults.
        seed: the seed of the test's generator.

    Raises:
        ConformanceError: the factory raised, or built something without ``compare`` and
            ``compare_many``.
    """
    built = build(
        impl_or_factory,
        "heavy_change",
        make_context(seed=seed),
        options,
        needs="A heavy-change test needs compare(a, b) and compare_many(a, others).",
    )
    return built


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


def check_heavy_change_result_types(test: Any, codes: Sequence[Code] | None = None) -> None:
    """Check the form of the results of ``compare`` and ``compare_many``.

    ``heavy`` must be a ``bool``, ``score`` a finite ``float`` >= 0 (``compare_many`` may give
    ``inf`` for a pair a bound proves heavy), ``prescription`` a tuple of ``(op, i, j)`` tuples
    with ``op`` in ``replace``, ``insert``, ``delete`` and ``i``, ``j`` ints that index the two
    codes (a deleted or replaced ``i`` is a symbol of the first code, an inserted or replaced
    ``j`` one of the second; the other index is a position, at most the length).

    Raises:
        ConformanceError: a field has the wrong type or an impossible value.
    """
    codes = _codes(codes)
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


def check_heavy_change_self_is_not_heavy(test: Any, codes: Sequence[Code] | None = None) -> None:
    """Check that a code against itself, or an equal copy, is never a heavy change.

    The result must be ``HeavyChange(False, 0.0, ())``: no heavy change, score 0, an empty
    prescription (the paper: "If ... EP is empty then the strings are equivalent and there is
    no HC"), from ``compare`` and from ``compare_many``.

    Raises:
        ConformanceError: a code is heavy, scores above 0 or has edits against itself.
    """
    codes = _codes(codes)
    for i, code in enumerate(codes):
        copy = _copy(code)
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


def check_heavy_change_symmetric(test: Any, codes: Sequence[Code] | None = None) -> None:
    """Check that a test declaring ``"symmetric"`` gives the same decision and score both ways.

    Every pair of the kit's codes and of perturbed variants of them is compared as ``(a, b)``
    and ``(b, a)``.

    Raises:
        ConformanceError: the decisions or the scores (within 1e-9, relative) differ.
    """
    codes = _codes(codes)
    pool = codes + perturbed_codes(codes, 2 * len(codes), seed=1)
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


def check_heavy_change_many_matches_single(test: Any, codes: Sequence[Code] | None = None) -> None:
    """Check that ``compare_many`` gives the decisions ``compare`` gives, pair by pair.

    Each kit code is compared with a batch of :data:`BATCH` codes (the kit's codes and
    perturbed variants), and with an empty batch. The decisions must be equal; a pair that is
    not heavy must also get the same score and prescription (only pairs a bound proves heavy
    may skip the full analysis).

    Raises:
        ConformanceError: a decision, or the result of a pair that is not heavy, differs.
    """
    codes = _codes(codes)
    batch = codes + perturbed_codes(codes, max(0, BATCH - len(codes)), seed=2)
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


def check_heavy_change_uses_the_prescription(
    test: Any, codes: Sequence[Code] | None = None
) -> None:
    """Check that the decision weighs what the EP edits, not only how many edits it has.

    Two pairs with the same Levenshtein distance (2): a near block ahead (range 5) that
    vanishes, and the same block far away (range 120) that vanishes. A near object vanishing
    must score more than a far one (``docs/heavy_change.md``: far objects cost little, near
    objects appearing or vanishing cost most).

    Raises:
        ConformanceError: the far pair scores as much as the near one, or more.
    """
    del codes
    empty = code_of("", [])
    near = code_of("DU", [(-12, 5, 40), (12, 5, 40)])
    far = code_of("DU", [(-12, 120, 140), (12, 120, 140)])
    distance = Levenshtein.distance(near.symbols, empty.symbols)
    for a, b, how in ((near, empty, "vanishes"), (empty, near, "appears")):
        f_a, f_b = (far, empty) if a is near else (empty, far)
        near_score = _compare(test, a, b, f"a near block that {how}").score
        far_score = _compare(test, f_a, f_b, f"a far block that {how}").score
        if not near_score > far_score:
            raise ConformanceError(
                f"a near block (range 5) that {how} scores {near_score!r} and the same block far "
                f"away (range 120) scores {far_score!r}, with the same Levenshtein distance "
                f"({distance}); "
                f"weigh the edits of the prescription (near objects appearing or vanishing cost "
                f"most, far ones little), not only their number."
            )


def check_heavy_change_does_not_mutate(test: Any, codes: Sequence[Code] | None = None) -> None:
    """Check that ``compare`` and ``compare_many`` leave the codes and the batch unchanged.

    Raises:
        ConformanceError: a code's symbols, descriptors, outline or read-only flags changed, or
            the batch list was reordered or resized.
    """
    codes = _codes(codes)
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


def check_heavy_change_decision_follows_score(
    test: Any, codes: Sequence[Code] | None = None
) -> None:
    """Check that the decision is a threshold on the score: every heavy pair scores more than
    every pair that is not heavy.

    Raises:
        ConformanceError: a pair that is not heavy scores at least as much as a heavy one.
    """
    codes = _codes(codes)
    pool = codes + perturbed_codes(codes, len(codes), seed=3)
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


def check_heavy_change_builds(impl_or_factory: HeavyChangeSource, options: object = None) -> None:
    """Check that the test builds from its default options.

    Raises:
        ConformanceError: the factory raised, or built something without ``compare`` and
            ``compare_many``.
    """
    make_heavy_change(impl_or_factory, options)


def check_heavy_change_deterministic(
    impl_or_factory: HeavyChangeSource, options: object = None
) -> None:
    """Check that results depend only on the codes: two tests built with the same seed agree,
    and a test gives the same result again after other comparisons (no state leaks through
    caches).

    Raises:
        ConformanceError: a result differs.
    """
    codes = heavy_change_codes()
    pool = codes + perturbed_codes(codes, len(codes), seed=4)
    first = make_heavy_change(impl_or_factory, options, seed=5)
    second = make_heavy_change(impl_or_factory, options, seed=5)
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

_OneTestCheck = Callable[[Any, Sequence[Code] | None], None]


def _built(
    check: _OneTestCheck, *, requires: tuple[str, ...] = (), kind: CheckKind = "contract"
) -> SlotCheck:
    def run(impl: Implementation, world: World | None) -> None:
        check(make_heavy_change(impl), None)

    return SlotCheck("heavy_change", check.__name__, run, requires=frozenset(requires), kind=kind)


def _building(check: Callable[..., None], *, gate: bool = False) -> SlotCheck:
    def run(impl: Implementation, world: World | None) -> None:
        check(impl)

    return SlotCheck("heavy_change", check.__name__, run, gate=gate)


CHECKS: tuple[SlotCheck, ...] = (
    _building(check_heavy_change_builds, gate=True),
    _built(check_heavy_change_result_types),
    _built(check_heavy_change_self_is_not_heavy),
    _built(check_heavy_change_symmetric, requires=("symmetric",)),
    _built(check_heavy_change_many_matches_single),
    _built(check_heavy_change_uses_the_prescription, kind="quality"),
    _built(check_heavy_change_decision_follows_score),
    _built(check_heavy_change_does_not_mutate),
    _building(check_heavy_change_deterministic),
)
"""The checks of the ``heavy_change`` slot, in the order they run."""


__all__ = [
    "BATCH",
    "CHECKS",
    "OPS",
    "SCORE_TOLERANCE",
    "check_heavy_change_builds",
    "check_heavy_change_decision_follows_score",
    "check_heavy_change_deterministic",
    "check_heavy_change_does_not_mutate",
    "check_heavy_change_many_matches_single",
    "check_heavy_change_result_types",
    "check_heavy_change_self_is_not_heavy",
    "check_heavy_change_symmetric",
    "check_heavy_change_uses_the_prescription",
    "code_of",
    "heavy_change_codes",
    "make_context",
    "make_heavy_change",
    "outline_of",
    "perturbed_codes",
]
