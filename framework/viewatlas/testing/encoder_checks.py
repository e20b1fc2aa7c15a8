"""Conformance checks of the ``view_encoder`` slot (:class:`viewatlas.core.contracts.ViewEncoder`).

An encoder turns a view into a :class:`~viewatlas.core.contracts.Code`: symbols in scan order
with one float32 descriptor row each (bearing in column
:data:`~viewatlas.core.contracts.BEARING`, range in column
:data:`~viewatlas.core.contracts.RANGE`). It must give equal codes for the same view, keep its
symbols under tiny noise, handle no-return beams and the field-of-view edges, and leave the view
as it was.

Every check is ``check_encoder_*(impl, kit)`` with an :class:`EncoderKit`: it builds the
encoder, and gives the views it is checked on (:attr:`EncoderKit.views`): range images cast in
the world from the kit's fixed poses, and synthetic views with no-return beams. A check raises
:class:`~viewatlas.testing.checks.ConformanceError` with what to fix.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from viewatlas.core.contracts import BEARING, RANGE, Code, View
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.kit import Checked, Kit
from viewatlas.testing.samples import bearings_of, range_views, sensor_poses

TINY_NOISE = 1e-6
"""The relative range noise an encoder's symbols must not notice."""
TINY_TOLERANCE = 1e-3
"""How far (relative, and radians for bearings) descriptors may move under :data:`TINY_NOISE`."""


@dataclass(frozen=True, eq=False)
class EncoderKit(Kit):
    """Builds view encoders, and the views they are checked on."""

    slot: ClassVar[str] = "view_encoder"
    needs: ClassVar[str] = "A view encoder needs encode(view)."

    @property
    def views(self) -> list[View]:
        """The kit's views: what an encoder must handle; fresh copies at each call, so that an
        encoder that changes a view cannot change what the next check is given.

        The first ones are noise-free range images
        (:func:`~viewatlas.testing.samples.range_views`) cast in the world from
        :func:`~viewatlas.testing.samples.sensor_poses`, with a compass reading. Then: a view
        whose max range is so short that half its beams are no-returns (``inf``), the same with
        no-returns reported as ``max_range``, a view with ``inf`` beams at both FOV edges, one
        where every beam is a no-return, a view of three beams, and a full-circle view.
        """
        return [_copy(view) for view in self._views]

    @functools.cached_property
    def _views(self) -> tuple[View, ...]:
        views = range_views(self.scene_world, sensor_poses(self.scene_world))
        first, bearings, max_range = views[0].ranges, views[0].bearings, views[0].max_range
        short = float(np.median(first[np.isfinite(first)]))
        edges = first.copy()
        edges[:4] = edges[-4:] = np.inf
        full = np.linspace(-math.pi, math.pi, 360, endpoint=False)
        full.flags.writeable = False
        ring = 5.0 / np.maximum(np.abs(np.cos(full)), np.abs(np.sin(full)))  # a square room
        return (
            *views,
            View(np.where(first < short, first, np.inf), bearings, short),
            View(np.minimum(first, short), bearings, short, "max_range"),
            View(edges, bearings, max_range),
            View(np.full(bearings.size, np.inf), bearings, max_range),
            View(np.array([3.0, 7.0, 3.5]), bearings_of(3, 60.0), 10.0),
            View(ring, full, 20.0),
        )


def _copy(view: View) -> View:
    """An equal view with arrays of its own."""
    return View(
        np.array(view.ranges, copy=True),
        np.array(view.bearings, copy=True),
        view.max_range,
        view.no_return,
        view.compass,
    )


def _describe(view: View, index: int) -> str:
    returns = int(np.count_nonzero(np.isfinite(view.ranges) & (view.ranges < view.max_range)))
    return f"view {index} ({view.beams} beams, {returns} returns, no_return {view.no_return!r})"


def _encode(encoder: Any, view: View, index: int) -> Code:
    try:
        code = encoder.encode(view)
    except Exception as exc:
        raise ConformanceError(
            f"encode() of {_describe(view, index)} raised {type(exc).__name__}: {exc}; an "
            f"encoder must take any view, including no-return beams (inf or max_range) and "
            f"views where nothing returns."
        ) from None
    if not isinstance(code, Code):
        raise ConformanceError(
            f"encode() returned a {type(code).__name__}; return a viewatlas.core.contracts.Code."
        )
    return code


def _first_difference(a: Code, b: Code) -> str:
    if a.symbols != b.symbols:
        return f"symbols {a.symbols!r} vs {b.symbols!r}"
    if a.descriptors.shape != b.descriptors.shape:
        return f"descriptor shapes {a.descriptors.shape} vs {b.descriptors.shape}"
    diff = np.argwhere(~(a.descriptors == b.descriptors))
    if diff.size:
        i, j = (int(v) for v in diff[0])
        return (
            f"descriptor row {i} column {j}: {float(a.descriptors[i, j])!r} vs "
            f"{float(b.descriptors[i, j])!r}"
        )
    return f"fov, max_range or compass ({a.fov!r}, {a.max_range!r}, {a.compass!r}) vs " + (
        f"({b.fov!r}, {b.max_range!r}, {b.compass!r})"
    )


# -- the checks ------------------------------------------------------------------------------


def check_encoder_builds(impl: Checked, kit: EncoderKit) -> None:
    """Check that the encoder builds from the kit's options, into something with ``encode``,
    and encodes a view."""
    _encode(kit.build(impl), kit.views[0], 0)


def check_encoder_code_shape_and_dtype(impl: Checked, kit: EncoderKit) -> None:
    """Check the code's form: one float32 descriptor row of at least 2 columns per symbol.

    ``symbols`` must be a ``str``; ``descriptors`` a read-only float32 ndarray of shape
    ``(len(symbols), k)`` with ``k >= 2`` and the same ``k`` for every code, all finite; the
    code's ``max_range`` and ``compass`` those of the view, its ``fov`` the span of the view's
    bearings (within 1e-6 rad) or, for a full circle, 2 pi.
    """
    encoder = kit.build(impl)
    columns: int | None = None
    for i, view in enumerate(kit.views):
        code = _encode(encoder, view, i)
        at = f"the code of {_describe(view, i)}"
        if not isinstance(code.symbols, str):
            raise ConformanceError(
                f"{at}: symbols is a {type(code.symbols).__name__}; make it a str, one "
                f"character per singular point."
            )
        d = code.descriptors
        if not isinstance(d, np.ndarray):
            raise ConformanceError(
                f"{at}: descriptors is a {type(d).__name__}; make it a float32 numpy array."
            )
        if d.dtype != np.float32:
            raise ConformanceError(
                f"{at}: descriptors have dtype {d.dtype}; return float32 (codes are stored per "
                f"reference view, and float32 halves their size)."
            )
        if d.ndim != 2 or d.shape[0] != len(code.symbols) or d.shape[1] < 2:
            raise ConformanceError(
                f"{at}: descriptors have shape {d.shape} for {len(code.symbols)} symbols; "
                f"give one row per symbol, with at least the bearing (column {BEARING}) and "
                f"the range (column {RANGE})."
            )
        if columns is None:
            columns = d.shape[1]
        elif d.shape[1] != columns and d.shape[0] > 0:
            raise ConformanceError(
                f"{at}: descriptors have {d.shape[1]} columns, other codes {columns}; give "
                f"every code the same columns."
            )
        if d.flags.writeable:
            raise ConformanceError(
                f"{at}: descriptors are writeable; a code is shared, make them read-only."
            )
        if not np.all(np.isfinite(d)):
            row = int(np.argwhere(~np.isfinite(d))[0][0])
            raise ConformanceError(
                f"{at}: descriptor row {row} holds {d[row].tolist()}; descriptors must be "
                f"finite (give a no-return's range as max_range, never inf or NaN)."
            )
        if code.max_range != view.max_range or code.compass != view.compass:
            raise ConformanceError(
                f"{at} has max_range {code.max_range!r} and compass {code.compass!r}, but the "
                f"view has {view.max_range!r} and {view.compass!r}; copy them from the view."
            )
        span = float(view.bearings[-1] - view.bearings[0])
        full = view.beams * (span / max(view.beams - 1, 1))
        if not (abs(code.fov - span) <= 1e-6 or abs(code.fov - full) <= 1e-6):
            raise ConformanceError(
                f"{at} has fov {code.fov!r}, but the view's bearings span {span!r} rad; give "
                f"the field of view of the view the code was made from."
            )


def check_encoder_scan_order(impl: Checked, kit: EncoderKit) -> None:
    """Check that symbols come in scan order, inside the field of view, at positive ranges.

    Bearings (column :data:`~viewatlas.core.contracts.BEARING`) must not decrease along the code and
    must lie within the view's first and last bearing (float32 rounding allowed); ranges
    (column :data:`~viewatlas.core.contracts.RANGE`) must be positive and at most the max range.
    """
    encoder = kit.build(impl)
    for i, view in enumerate(kit.views):
        code = _encode(encoder, view, i)
        d = np.asarray(code.descriptors)
        if d.ndim != 2 or d.shape[1] < 2 or d.shape[0] == 0:
            continue
        at = f"the code {code.symbols!r} of {_describe(view, i)}"
        b = d[:, BEARING].astype(np.float64)
        back = np.flatnonzero(np.diff(b) < 0)
        if back.size:
            j = int(back[0])
            raise ConformanceError(
                f"{at} is not in scan order: symbol {j} is at bearing {b[j]:.6g} rad and symbol "
                f"{j + 1} at {b[j + 1]:.6g} rad; emit symbols by increasing bearing."
            )
        lo = float(view.bearings[0]) - 1e-5
        hi = float(view.bearings[-1]) + 1e-5
        out = np.flatnonzero((b < lo) | (b > hi))
        if out.size:
            j = int(out[0])
            raise ConformanceError(
                f"{at}: symbol {j} is at bearing {b[j]:.6g} rad, outside the view's bearings "
                f"[{lo:.6g}, {hi:.6g}]; give bearings in the robot frame, as the view does."
            )
        r = d[:, RANGE].astype(np.float64)
        bad = np.flatnonzero(~((r > 0) & (r <= view.max_range * (1 + 1e-6))))
        if bad.size:
            j = int(bad[0])
            raise ConformanceError(
                f"{at}: symbol {j} is at range {r[j]!r}; a range is positive and at most "
                f"max_range ({view.max_range!r})."
            )


def check_encoder_repeatable(impl: Checked, kit: EncoderKit) -> None:
    """Check that encoding the same view twice gives equal codes (:meth:`Code.equals`): each
    view is encoded, then all views again, then the first again, so that an encoder keeping
    state between views (a cache that goes stale) fails."""
    encoder = kit.build(impl)
    views = kit.views
    first = [_encode(encoder, _copy(v), i) for i, v in enumerate(views)]
    again = [_encode(encoder, _copy(v), i) for i, v in enumerate(views)]
    again[0] = _encode(encoder, _copy(views[0]), 0)
    for i, (a, b) in enumerate(zip(first, again, strict=True)):
        if not a.equals(b):
            raise ConformanceError(
                f"encoding {_describe(views[i], i)} twice gives different codes "
                f"({_first_difference(a, b)}); encode() must depend on the view only (draw "
                f"no random numbers, keep no state that changes the result)."
            )


def check_encoder_stable_under_tiny_noise(impl: Checked, kit: EncoderKit) -> None:
    """Check that relative range noise of :data:`TINY_NOISE` changes no symbol.

    The returned beams of each view are multiplied by ``1 + 1e-6 * N(0, 1)`` (a fixed seed);
    the symbols must be the same and the descriptors move by at most :data:`TINY_TOLERANCE`
    (relative; radians for bearings).
    """
    encoder = kit.build(impl)
    rng = np.random.default_rng(12345)
    for i, view in enumerate(kit.views):
        ranges = np.array(view.ranges, copy=True)
        hit = np.isfinite(ranges) & (ranges < view.max_range)
        ranges[hit] *= 1.0 + TINY_NOISE * rng.standard_normal(int(hit.sum()))
        ranges[hit] = np.minimum(ranges[hit], np.nextafter(view.max_range, 0.0))
        noisy = View(ranges, view.bearings, view.max_range, view.no_return, view.compass)
        a = _encode(encoder, _copy(view), i)
        b = _encode(encoder, noisy, i)
        at = f"{_describe(view, i)} with relative range noise of {TINY_NOISE:g}"
        if a.symbols != b.symbols:
            raise ConformanceError(
                f"{at} encodes as {b.symbols!r} instead of {a.symbols!r}; make the thresholds "
                f"tolerant (relative to the range), so that noise far below the sensor's cannot "
                f"create or remove singular points."
            )
        da = np.asarray(a.descriptors, dtype=np.float64)
        db = np.asarray(b.descriptors, dtype=np.float64)
        if da.shape != db.shape:
            raise ConformanceError(
                f"{at} gives descriptors of shape {db.shape} instead of {da.shape}."
            )
        scale = np.maximum(np.abs(da), 1.0)
        with np.errstate(invalid="ignore"):
            jump = np.abs(da - db) > TINY_TOLERANCE * scale
        if jump.any():
            row, col = (int(v) for v in np.argwhere(jump)[0])
            raise ConformanceError(
                f"{at}: descriptor row {row} column {col} moves from {da[row, col]:.6g} to "
                f"{db[row, col]:.6g}; descriptors must depend smoothly on the ranges."
            )


def check_encoder_handles_no_returns(impl: Checked, kit: EncoderKit) -> None:
    """Check no-return beams: a view where nothing returns, and no-returns at the FOV edges.

    A view where every beam is a no-return (``inf``, or ``max_range`` with
    ``no_return = "max_range"``) has no singular point: the code is empty, with a descriptor
    array of shape ``(0, k)``. A view whose edge beams are ``inf`` encodes, and a view that
    reports no-returns as ``max_range`` gives the same symbols as the same view reporting them
    as ``inf``.
    """
    encoder = kit.build(impl)
    base = kit.views[0]
    bearings = base.bearings
    empty_inf = View(np.full(bearings.size, np.inf), bearings, base.max_range)
    empty_max = View(np.full(bearings.size, base.max_range), bearings, base.max_range, "max_range")
    for label, view in (("inf", empty_inf), ("max_range", empty_max)):
        code = _encode(encoder, view, 0)
        if code.symbols or np.asarray(code.descriptors).shape[0]:
            raise ConformanceError(
                f"a view where every beam is a no-return ({label}) encodes as "
                f"{code.symbols!r}; where nothing returns there is no singular point, give "
                f"an empty code."
            )
    ranges = np.array(base.ranges, copy=True)
    cut = float(np.median(ranges[np.isfinite(ranges)]))
    a = _encode(encoder, View(np.where(ranges < cut, ranges, np.inf), bearings, cut), 0)
    b = _encode(encoder, View(np.minimum(ranges, cut), bearings, cut, "max_range"), 0)
    if a.symbols != b.symbols:
        raise ConformanceError(
            f"the same view encodes as {a.symbols!r} with no-returns as inf and as "
            f"{b.symbols!r} with no-returns as max_range; treat a beam at or beyond max_range "
            f"as a no-return (View.returns), whatever View.no_return says."
        )
    edges = np.array(base.ranges, copy=True)
    edges[:3] = edges[-3:] = np.inf
    _encode(encoder, View(edges, bearings, base.max_range), 0)


def check_encoder_does_not_mutate_view(impl: Checked, kit: EncoderKit) -> None:
    """Check that encoding leaves the view's ranges, bearings and read-only flags as they
    were."""
    encoder = kit.build(impl)
    views = kit.views
    for i, view in enumerate(views):
        ranges = np.array(view.ranges, copy=True)
        bearings = np.array(view.bearings, copy=True)
        _encode(encoder, view, i)
        if not (
            np.array_equal(view.ranges, ranges, equal_nan=True)
            and np.array_equal(view.bearings, bearings)
        ):
            raise ConformanceError(
                f"encode() changed the ranges or bearings of {_describe(view, i)}; a view is "
                f"shared by the learner and the observers, work on a copy."
            )
    for i, view in enumerate(views):
        if view.ranges.flags.writeable or view.bearings.flags.writeable:
            raise ConformanceError(
                f"encode() made the arrays of {_describe(view, i)} writeable; leave views "
                f"read-only."
            )


def _same_codes(impl: Checked, kit: EncoderKit, seeds: tuple[int, int], advice: str) -> None:
    """Check that encoders built with ``seeds`` give equal codes for every view."""
    a, b = (kit.build(impl, seed=seed) for seed in seeds)
    for i, view in enumerate(kit.views):
        ca = _encode(a, _copy(view), i)
        cb = _encode(b, _copy(view), i)
        if not ca.equals(cb):
            raise ConformanceError(
                advice.format(view=_describe(view, i), diff=_first_difference(ca, cb))
            )


def check_encoder_deterministic(impl: Checked, kit: EncoderKit) -> None:
    """Check that two encoders built with the same seed give equal codes for every view (an
    encoder drawing random numbers from anywhere but ``context.rng`` fails)."""
    _same_codes(
        impl,
        kit,
        (7, 7),
        "two encoders built with the same seed give different codes for {view} ({diff}); draw "
        "every random number from context.rng (never random.random or an unseeded "
        "np.random.default_rng()).",
    )


def check_encoder_seed_independent(impl: Checked, kit: EncoderKit) -> None:
    """Check that an encoder declaring ``"deterministic"`` gives codes that ignore the seed:
    encoders built with seeds 1 and 2 give equal codes."""
    _same_codes(
        impl,
        kit,
        (1, 2),
        "encoders built with seeds 1 and 2 give different codes for {view} ({diff}) but the "
        "encoder declares 'deterministic'; use no randomness, or do not declare "
        "'deterministic'.",
    )


# -- the catalogue ---------------------------------------------------------------------------

KIT = EncoderKit
"""The kit the ``view_encoder`` checks take."""

CHECKS: tuple[SlotCheck, ...] = tuple(
    SlotCheck.of("view_encoder", check, **how)
    for check, how in (
        (check_encoder_builds, {"gate": True}),
        (check_encoder_code_shape_and_dtype, {}),
        (check_encoder_scan_order, {}),
        (check_encoder_repeatable, {}),
        (check_encoder_stable_under_tiny_noise, {"kind": "quality"}),
        (check_encoder_handles_no_returns, {}),
        (check_encoder_does_not_mutate_view, {}),
        (check_encoder_deterministic, {}),
        (check_encoder_seed_independent, {"requires": ("deterministic",)}),
    )
)
"""The checks of the ``view_encoder`` slot, in the order they run."""


__all__ = [
    "CHECKS",
    "KIT",
    "TINY_NOISE",
    "TINY_TOLERANCE",
    "EncoderKit",
    "check_encoder_builds",
    "check_encoder_code_shape_and_dtype",
    "check_encoder_deterministic",
    "check_encoder_does_not_mutate_view",
    "check_encoder_handles_no_returns",
    "check_encoder_repeatable",
    "check_encoder_scan_order",
    "check_encoder_seed_independent",
    "check_encoder_stable_under_tiny_noise",
]
