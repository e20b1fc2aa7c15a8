"""The compiled ``singular-points`` kernel gives the very codes of the array version it replaced
(``tests/singular_points_reference.py``): every field, bit for bit, on views cast in the shipped
worlds from random poses, with and without range noise, with no-returns as ``inf`` or as the
max range, dropouts, spikes, NaN, zero ranges, lone beams and random ranges, over several
sensors and option sets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from singular_points_reference import ReferenceSingularPoints
from viewatlas.core.contracts import Code, CommandLimits, ComponentContext, View
from viewatlas.testing.samples import world_scene
from viewatlas.world.world import load_world
from viewatlas_plugins.singular_points import SingularPoints, SingularPointsOptions

CONTEXT = ComponentContext(CommandLimits(0.07, 3.0), np.random.default_rng(0))
OPTIONS = [
    {},
    {"short_face_gain": 1.5},
    {"min_face_beams": 1},
    {"min_face_beams": 3},
    {"outline_points": 32},
    {"split_tol_abs": 0.01, "split_tol_rel": 0.01},
    {"angle_min_deg": 10.0},
    {"step_abs": 0.1, "step_rel": 0.02, "step_spacing": 0.5},
]
SENSORS = [(181, 180.0), (361, 360.0), (91, 120.0), (64, 270.0), (5, 30.0), (4, 10.0)]
VIEWS_PER_WORLD = 150


def bearings_of(beams: int, fov_deg: float) -> NDArray[np.float64]:
    if fov_deg >= 360.0:
        bearings = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    else:
        bearings = np.radians(np.linspace(-fov_deg / 2, fov_deg / 2, beams))
    bearings.flags.writeable = False
    return bearings


def damaged(
    ranges: NDArray[np.float64], kind: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """``ranges`` with one kind of trouble a real scan has (kind 0: none)."""
    ranges = ranges.copy()
    beams = ranges.shape[0]
    if kind == 1:  # dropouts
        ranges[rng.random(beams) < 0.1] = np.inf
    elif kind == 2:  # spikes and NaN
        ranges[rng.random(beams) < 0.05] = np.nan
        spikes = rng.random(beams) < 0.05
        ranges[spikes] *= rng.uniform(0.1, 3.0, int(np.count_nonzero(spikes)))
    elif kind == 3:  # zero and tiny ranges
        ranges[rng.random(beams) < 0.05] = 0.0
        tiny = rng.random(beams) < 0.05
        ranges[tiny] = rng.uniform(0.0, 0.05, int(np.count_nonzero(tiny)))
    elif kind == 4:  # a comb of lone beams
        lo = int(rng.integers(0, beams))
        ranges[lo : lo + int(rng.integers(2, 30)) : 2] *= 0.3
    elif kind == 5:  # no return at all, or one
        ranges[:] = np.inf
        if rng.random() < 0.5:
            ranges[rng.integers(beams)] = 1.0
    elif kind == 6:  # noise without a world
        ranges = np.asarray(rng.uniform(0.0, 60.0, beams), dtype=np.float64)
    return ranges


def views(world_name: str, seed: int) -> list[View]:
    world = load_world(world_name)
    scene = world_scene(world)
    rng = np.random.default_rng(seed)
    result = []
    for _ in range(VIEWS_PER_WORLD):
        beams, fov = SENSORS[rng.integers(len(SENSORS))]
        bearings = bearings_of(beams, fov)
        x, y = rng.uniform(0.0, world.size, 2)
        angles = rng.uniform(-4.0, 7.0) + bearings
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        ranges = scene.cast(np.tile([x, y], (beams, 1)), directions).astype(np.float64)
        noise = (0.0, 0.01, 0.05)[rng.integers(3)]
        ranges = ranges * (1.0 + noise * rng.standard_normal(beams))
        full = float(world.size * math.sqrt(2.0))
        max_range = full if rng.random() < 0.6 else float(rng.uniform(3.0, 40.0))
        ranges = damaged(ranges, int(rng.integers(0, 7)), rng)
        compass = float(rng.uniform(-3.0, 3.0)) if rng.random() < 0.5 else None
        if rng.random() < 0.3:  # no-returns as the max range
            ranges = np.where(ranges < max_range, ranges, max_range)
            result.append(View(ranges, bearings, max_range, "max_range", compass))
        else:
            ranges = np.where(ranges < max_range, ranges, np.inf)
            result.append(View(ranges, bearings, max_range, "inf", compass))
    return result


def outcome(encoder: SingularPoints | ReferenceSingularPoints, view: View) -> Code | str:
    try:
        return encoder.encode(view)
    except Exception as error:
        return type(error).__name__


def identical(a: Code | str, b: Code | str) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    outlines = (a.outline is None) == (b.outline is None) and (
        a.outline is None
        or b.outline is None
        or (a.outline.dtype == b.outline.dtype and a.outline.tobytes() == b.outline.tobytes())
    )
    return (
        a.symbols == b.symbols
        and (a.fov, a.max_range, a.compass) == (b.fov, b.max_range, b.compass)
        and a.descriptors.dtype == b.descriptors.dtype
        and a.descriptors.shape == b.descriptors.shape
        and a.descriptors.tobytes() == b.descriptors.tobytes()
        and outlines
    )


@pytest.mark.parametrize("world_name", ["paper", "blobs", "maze", "office"])
def test_the_kernel_gives_the_reference_codes_bit_for_bit(world_name: str) -> None:
    pairs = [
        (
            SingularPoints(SingularPointsOptions(**o), CONTEXT),  # type: ignore[arg-type]
            ReferenceSingularPoints(SingularPointsOptions(**o), CONTEXT),  # type: ignore[arg-type]
        )
        for o in OPTIONS
    ]
    differ = []
    symbols = 0
    for i, view in enumerate(views(world_name, seed=len(world_name))):
        for fast, reference in pairs if i % 4 == 0 else pairs[:1]:
            a = outcome(fast, view)
            b = outcome(reference, view)
            symbols += 0 if isinstance(b, str) else len(b.symbols)
            if not identical(a, b):
                differ.append((i, fast.options, a, b))
    assert not differ, f"{len(differ)} codes differ, the first: {differ[0]}"
    assert symbols > 1000  # the views have something in them


def test_views_of_a_sensor_whose_ranges_do_not_match_its_bearings_are_an_error() -> None:
    bearings = bearings_of(181, 180.0)
    view = View(np.full(180, 5.0), bearings, 50.0)
    with pytest.raises(ValueError, match="181"):
        SingularPoints(SingularPointsOptions(), CONTEXT).encode(view)
