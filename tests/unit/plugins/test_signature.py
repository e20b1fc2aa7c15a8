"""The loop filter ``signature``: rotation-invariant outline signatures keep the ``keep``
candidates most like the current view (views of a synthetic room, ``rooms.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rooms import code, outline
from viewatlas.core.contracts import Candidates, Code, CommandLimits, LoopFilterContext
from viewatlas.core.errors import ConfigError
from viewatlas_plugins.signature import Signature, SignatureOptions

FULL = 2.0 * math.pi
PLACES = [(0.0, 0.0), (1.0, 1.0), (-2.0, 3.0), (4.5, 3.5), (0.0, -3.0), (1.2, 1.2)]
"""Robot positions in the room; (1.2, 1.2) is near (1.0, 1.0)."""


def ring(x: float, y: float, heading: float, *, keep: int = 360) -> Code:
    """The full-circle view from a pose: 360 beams a degree apart."""
    return code(outline(x, y, heading, fov=FULL, beams=360, keep=keep), fov=FULL)


def signature(**options: object) -> Signature:
    context = LoopFilterContext(CommandLimits(0.2, 0.5), np.random.default_rng(0))
    return Signature(SignatureOptions(**options), context)  # type: ignore[arg-type]


def candidates(codes: list[Code], ids: list[int] | None = None) -> Candidates:
    n = len(codes)
    return Candidates(
        np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64),
        codes,
        np.full(n, np.nan),
        np.arange(n, dtype=np.int64),
    )


def distance(f: Signature, a: Code, b: Code) -> float:
    """The L1 distance of the two codes' histograms, as the selection compares them."""
    width = 2 * f.options.bins
    return float(np.abs(f.signature(a)[:width] - f.signature(b)[:width]).sum())


def test_a_turn_keeps_the_signature_of_a_full_circle_view() -> None:
    f = signature()
    base = ring(0.0, 0.0, 0.0)
    # turned by whole beams, the view holds the same returns: the same signature
    for turn_deg in (1.0, 37.0, 90.0, 180.0, -123.0):
        assert distance(f, base, ring(0.0, 0.0, math.radians(turn_deg))) < 1e-3
    # turned between beams, other points of the same walls: nearly the same
    turned = max(distance(f, base, ring(0.0, 0.0, t)) for t in (0.3, 1.234, -2.5))
    assert turned < 0.05
    # one step aside already differs more, other places much more
    assert distance(f, base, ring(0.3, 0.0, 0.0)) > 3.0 * turned
    assert min(distance(f, base, ring(x, y, 0.0)) for x, y in PLACES[1:]) > 5.0 * turned


def test_the_signature_is_two_normalised_histograms() -> None:
    f = signature(bins=12)
    s = f.signature(ring(1.0, 1.0, 0.0))
    assert s.shape[0] >= 24 and s.dtype == np.float32
    assert s[:12].sum() == pytest.approx(1.0) and s[12:24].sum() == pytest.approx(1.0)
    assert (s[:24] >= 0).all()
    assert np.isnan(f.signature(code(None))).all()
    assert np.isnan(f.signature(code(np.zeros((1, 2))))).all()  # one point has no D2


def test_it_keeps_the_nearest_signatures_in_position_order() -> None:
    f = signature(keep=2)
    codes = [ring(x, y, 0.7 * k) for k, (x, y) in enumerate(PLACES)]
    current = ring(1.0, 1.0, 2.0)  # place 1, turned
    kept = f.select(current, 100, candidates(codes))
    assert kept.dtype == np.intp
    assert kept.tolist() == [1, 5]  # itself, and the place 0.3 units away
    assert f.select(current, 100, candidates(codes)).tolist() == [1, 5]  # cached, the same
    assert signature(keep=1).select(current, 100, candidates(codes)).tolist() == [1]
    assert len(signature(keep=50).select(current, 100, candidates(codes))) == len(codes)


def test_it_is_idempotent() -> None:
    f = signature(keep=3)
    codes = [ring(x, y, 0.3 * k) for k, (x, y) in enumerate(PLACES)]
    found = candidates(codes, [10 * k + 3 for k in range(len(codes))])
    current = ring(-2.0, 3.0, 1.0)
    kept = f.select(current, 100, found)
    assert len(kept) == 3 and 2 in kept.tolist()
    again = f.select(current, 100, found.take(kept))
    assert again.tolist() == list(range(3))


def test_no_outline_keeps_nothing() -> None:
    f = signature()
    codes = [ring(x, y, 0.0) for x, y in PLACES]
    assert len(f.select(code(None), 100, candidates(codes))) == 0
    mixed = [*codes[:2], code(None), codes[3]]
    assert f.select(ring(0.0, 0.0, 1.0), 100, candidates(mixed)).tolist() == [0, 1, 3]
    empty = Candidates(np.empty(0, np.int64), [], np.empty(0), np.empty(0, np.int64))
    assert len(f.select(ring(0.0, 0.0, 0.0), 100, empty)) == 0


def test_ids_outside_the_cache_are_computed_each_time() -> None:
    codes = [ring(x, y, 0.0) for x, y in PLACES[:3]]
    current = ring(0.0, 0.0, 0.5)
    dense = signature(keep=2).select(current, 100, candidates(codes))
    for ids in ([-1, 5, 7], [1 << 30, 2, 3]):
        assert signature(keep=2).select(current, 100, candidates(codes, ids)).tolist() == (
            dense.tolist()
        )


def test_invalid_options_name_the_option() -> None:
    with pytest.raises(ConfigError, match="'keep'"):
        signature(keep=0)
    with pytest.raises(ConfigError, match="'min_range'"):
        signature(min_range=0.0)
