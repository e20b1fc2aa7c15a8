"""The default view encoder ``singular-points``: the symbols a user expects from scenes whose
geometry is known, its descriptors, its options, its stability under noise, and the encoder
checks of the conformance kit (which must pass it and reject broken encoders)."""

from __future__ import annotations

import importlib
import math
import re
import subprocess
import sys
import types

import numpy as np
import pytest
from numpy.typing import NDArray
from rapidfuzz.distance import Levenshtein

import viewatlas.testing as kit
import viewatlas_plugins.singular_points as sp
from viewatlas.core.contracts import (
    ALPHABET,
    BEARING,
    RANGE,
    CommandLimits,
    ComponentContext,
    View,
)
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas.host import PluginHost
from viewatlas.testing import ConformanceError, check_plugin, parametrize_with_checks
from viewatlas.testing.encoder_checks import EncoderKit
from viewatlas.world.pose import Pose
from viewatlas.world.scene import WorldScene
from viewatlas.world.world import Robot, World, load_world
from viewatlas_plugins.singular_points import (
    COLUMNS,
    FAR,
    LEFT_LEN,
    NEAR,
    RIGHT_LEN,
    VERTEX_ANGLE,
    SingularPoints,
    SingularPointsOptions,
)

CONTEXT = ComponentContext(CommandLimits.for_world(100.0, 4.0, 0.03), np.random.default_rng(0))
DIAMOND = [[12.0, 8.0], [14.0, 10.0], [12.0, 12.0], [10.0, 10.0]]  # a corner points at x = 4
SQUARE = [[10.0, 8.0], [14.0, 8.0], [14.0, 12.0], [10.0, 12.0]]  # a face x = 10 toward x = 4


def encoder(**options: float) -> SingularPoints:
    """The encoder with the default options, or with some changed."""
    return SingularPoints(SingularPointsOptions(**options), CONTEXT)  # type: ignore[arg-type]


def room(size: float, *obstacles: list[list[float]]) -> World:
    """A walled square room with polygonal obstacles."""
    polygons = tuple(np.array(p, dtype=np.float64) for p in obstacles)
    return World("room", size, Robot(Pose(1.0, 1.0, 0.0), 0.3), polygons)


def view_in(
    world: World,
    pose: Pose,
    *,
    beams: int = 181,
    fov_deg: float = 180.0,
    noise: float = 0.0,
    seed: int = 0,
) -> View:
    """The range image at ``pose`` (1 % noise is ``noise=0.01``), no-returns as ``inf``."""
    bearings = np.radians(np.linspace(-fov_deg / 2, fov_deg / 2, beams))
    angles = pose.heading + bearings
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    origins = np.tile([pose.x, pose.y], (beams, 1))
    ranges = WorldScene(world).cast(origins, directions)
    if noise:
        ranges = ranges * (1.0 + noise * np.random.default_rng(seed).standard_normal(beams))
    max_range = world.size * math.sqrt(2.0)
    return View(np.where(ranges < max_range, ranges, np.inf), bearings, max_range)


def cast(
    segments: list[tuple[float, float, float, float]], bearings: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Ranges from the origin along ``bearings`` to the nearest of ``segments`` (inf: none)."""
    dx = np.cos(bearings)
    dy = np.sin(bearings)
    best = np.full(bearings.size, np.inf)
    for x0, y0, x1, y1 in segments:
        ex, ey = x1 - x0, y1 - y0
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (x0 * ey - y0 * ex) / den
            u = (x0 * dy - y0 * dx) / den
        hit = (t > 0) & (u >= 0) & (u <= 1) & (t < best)
        best = np.where(hit, t, best)
    return best


def polar(r: float, deg: float) -> tuple[float, float]:
    """The point at range ``r`` and bearing ``deg`` degrees."""
    return r * math.cos(math.radians(deg)), r * math.sin(math.radians(deg))


def degrees(code_column: NDArray[np.float32]) -> list[float]:
    """A descriptor column of bearings, in degrees rounded to 0.1."""
    return [round(math.degrees(float(b)), 1) for b in code_column]


# -- scenes whose code is known -----------------------------------------------------------------


def test_a_square_corner_seen_head_on_is_step_down_angle_toward_step_up() -> None:
    # From (4, 10) facing +x in a 20 x 20 room: the room corners (20, 0) and (20, 20) at
    # -32 and +32 degrees are concave (O); the diamond's silhouette corners (12, 8) and
    # (12, 12) at -14 and +14 degrees are steps onto it (D) and off it (U); its nearest
    # corner (10, 10) straight ahead is convex (T), its far corner (14, 10) is hidden.
    code = encoder().encode(view_in(room(20.0, DIAMOND), Pose(4.0, 10.0, 0.0)))
    assert code.symbols == "ODTUO"
    d = code.descriptors
    assert degrees(d[:, BEARING]) == pytest.approx([-32.0, -14.5, 0.0, 14.5, 32.0], abs=0.2)
    corner, step = d[2], d[1]
    assert corner[RANGE] == pytest.approx(6.0, rel=1e-3)
    assert corner[NEAR] == corner[FAR] == corner[RANGE]
    assert math.degrees(corner[VERTEX_ANGLE]) == pytest.approx(90.0, abs=0.5)
    assert corner[LEFT_LEN] == pytest.approx(math.sqrt(8.0), rel=0.05)  # the face to (12, 8)
    assert step[NEAR] == pytest.approx(math.hypot(8.0, 2.0), rel=0.01)  # (12, 8)
    assert step[FAR] == pytest.approx(16.0 / math.cos(math.radians(14.5)), rel=0.02)
    assert step[VERTEX_ANGLE] == 0.0
    assert d[0, RANGE] == pytest.approx(math.hypot(16.0, 10.0), rel=1e-3)
    assert math.degrees(d[0, VERTEX_ANGLE]) == pytest.approx(90.0, abs=0.5)


def test_a_square_seen_face_on_is_one_step_down_and_one_step_up() -> None:
    code = encoder().encode(view_in(room(20.0, SQUARE), Pose(4.0, 10.0, 0.0)))
    assert code.symbols == "ODUO"
    down, up = code.descriptors[1], code.descriptors[2]
    # Each step's face toward the other is the square's face x = 10, 4 long.
    assert down[RIGHT_LEN] == up[LEFT_LEN] == pytest.approx(4.0, abs=0.3)
    assert down[NEAR] == pytest.approx(math.hypot(6.0, 2.0), rel=0.02)


def test_a_room_corner_seen_from_inside_is_one_angle_outward() -> None:
    code = encoder().encode(view_in(room(10.0), Pose(5.0, 5.0, math.pi / 4), fov_deg=170.0))
    assert code.symbols == "O"
    assert code.descriptors[0, RANGE] == pytest.approx(math.hypot(5.0, 5.0), rel=1e-3)
    assert code.descriptors[0, BEARING] == pytest.approx(0.0, abs=1e-3)


def oblique_wall() -> View:
    """A straight wall 5 away whose normal is at 25 degrees, seen from -60 to 60 degrees:
    at -60 degrees the beams meet it at 85 degrees of incidence, 11 units apart."""
    bearings = np.radians(np.arange(-60.0, 61.0))
    return View(5.0 / np.cos(bearings - math.radians(25.0)), bearings, 100.0)


def test_a_straight_wall_seen_obliquely_gives_no_symbol() -> None:
    assert encoder().encode(oblique_wall()).symbols == ""


def test_steps_on_a_wall_at_a_grazing_angle_are_rejected_by_collinearity() -> None:
    # Without the collinearity test the grazing end of the same wall is a staircase.
    staircase = encoder(graze_tol_abs=0.0, graze_tol_rel=0.0).encode(oblique_wall())
    assert staircase.symbols and set(staircase.symbols) <= {"U", "D"}


def test_a_corner_between_two_beams_is_one_vertex_not_lost() -> None:
    # The room corner (100, 100) seen from (86.6, 46.6) at heading 82 degrees falls between
    # two beams; line splitting marks both, and a face of one beam interval joins them.
    world = load_world("paper")
    pose = Pose(86.61614154, 46.59153784, 1.43365401)
    code = encoder().encode(view_in(world, pose))
    bearing = math.degrees(math.atan2(100.0 - pose.y, 100.0 - pose.x) - pose.heading)
    corners = [
        (s, b)
        for s, b in zip(code.symbols, degrees(code.descriptors[:, BEARING]), strict=True)
        if s == "O" and abs(b - bearing) < 2.0
    ]
    assert len(corners) == 1
    assert corners[0][1] == pytest.approx(bearing, abs=0.3)


def short_face_view() -> View:
    """A face ending in a vertex whose other face holds a single beam before a step:
    face A from 20 degrees right to the vertex V at -0.5 degrees, range 10; face B from V to
    11.6 at +0.5 degrees (only the beam at 0 degrees hits it); a wall at x = 40 behind."""
    a0, v, b1 = polar(10.0, -20.0), polar(10.0, -0.5), polar(11.6, 0.5)
    segments = [(*a0, *v), (*v, *b1), (40.0, -100.0, 40.0, 100.0)]
    bearings = np.radians(np.arange(-60.0, 61.0))
    return View(cast(segments, bearings), bearings, 100.0)


def test_a_vertex_whose_face_toward_a_step_has_one_beam_follows_short_face_gain() -> None:
    assert encoder().encode(short_face_view()).symbols == "DU"
    kept = encoder(short_face_gain=1.0).encode(short_face_view())
    assert kept.symbols == "DTU"
    assert degrees(kept.descriptors[1:2, BEARING]) == pytest.approx([-0.5], abs=0.5)


def wall_with(ranges: dict[int, float], *, beams: int = 61) -> View:
    """A wall 20 away straight ahead, over 60 degrees, with some beams' ranges replaced."""
    bearings = np.radians(np.linspace(-30.0, 30.0, beams))
    r = 20.0 / np.cos(bearings)
    for beam, value in ranges.items():
        r[beam] = value
    return View(r, bearings, 50.0)


def test_a_gap_of_no_returns_is_a_step_up_then_a_step_down_to_the_max_range() -> None:
    code = encoder().encode(wall_with({b: math.inf for b in range(25, 35)}))
    assert code.symbols == "UD"
    assert code.descriptors[:, FAR].tolist() == [50.0, 50.0]
    assert code.descriptors[:, NEAR] == pytest.approx(
        [20.0 / math.cos(math.radians(6.0)), 20.0 / math.cos(math.radians(5.0))], rel=1e-5
    )
    as_max_range = wall_with({b: 50.0 for b in range(25, 35)})
    assert encoder().encode(as_max_range).symbols == "UD"


def test_nothing_is_emitted_at_the_first_or_last_beam() -> None:
    assert encoder().encode(wall_with({0: math.inf, 60: 5.0})).symbols == ""


def test_an_object_seen_by_one_beam_is_ignored_and_a_staircase_is_one_step() -> None:
    assert encoder().encode(wall_with({30: 8.0})).symbols == ""
    assert encoder().encode(wall_with({30: 8.0, 31: 8.0})).symbols == "DU"
    # Near object | one beam on something at 14 | the wall: one step up, not two.
    stair = encoder().encode(wall_with({b: 8.0 for b in range(20, 30)} | {30: 14.0}))
    assert stair.symbols == "DU"
    assert stair.descriptors[1, FAR] == pytest.approx(20.0 / math.cos(math.radians(1.0)))


def test_every_beam_a_no_return_gives_an_empty_code_of_seven_columns() -> None:
    bearings = np.radians(np.linspace(-90.0, 90.0, 181))
    code = encoder().encode(View(np.full(181, np.inf), bearings, 10.0, compass=0.5))
    assert code.symbols == ""
    assert code.descriptors.shape == (0, COLUMNS)
    assert code.compass == 0.5 and code.max_range == 10.0


# -- the code's form ----------------------------------------------------------------------------


def test_codes_are_in_scan_order_float32_with_seven_columns_and_the_view_fields() -> None:
    for view in EncoderKit().views:
        code = encoder().encode(view)
        assert set(code.symbols) <= set(ALPHABET)
        assert code.descriptors.dtype == np.float32
        assert code.descriptors.shape == (len(code.symbols), COLUMNS)
        assert (np.diff(code.descriptors[:, BEARING]) > 0).all()
        assert code.fov == pytest.approx(float(view.bearings[-1] - view.bearings[0]))
        assert code.max_range == view.max_range and code.compass == view.compass
    assert tuple(range(7)) == (BEARING, RANGE, NEAR, FAR, VERTEX_ANGLE, LEFT_LEN, RIGHT_LEN)


def test_a_code_is_compact() -> None:
    code = encoder().encode(view_in(room(20.0, DIAMOND), Pose(4.0, 10.0, 0.0)))
    assert code.descriptors.nbytes + len(code.symbols) == 5 * (7 * 4 + 1)


# -- noise --------------------------------------------------------------------------------------


def test_one_percent_noise_keeps_the_code_of_the_square_corner() -> None:
    world = room(20.0, DIAMOND)
    codes = [
        encoder().encode(view_in(world, Pose(4.0, 10.0, 0.0), noise=0.01, seed=s)).symbols
        for s in range(30)
    ]
    assert sum(c == "ODTUO" for c in codes) >= 27, codes


def test_two_noise_draws_at_the_same_pose_agree_along_the_paper_loop() -> None:
    from viewatlas.core.contracts import CommandLimits as Limits
    from viewatlas.world.protocols import SensorContext
    from viewatlas_plugins.range1d import Range1D, Range1DOptions

    world = load_world("paper")
    route = np.array(world.route("loop").points)
    # Poses along the route's legs, heading along them.
    poses = []
    for p, q in zip(route, np.roll(route, -1, axis=0), strict=True):
        heading = math.atan2(q[1] - p[1], q[0] - p[0])
        for t in np.linspace(0.0, 1.0, 8, endpoint=False):
            x, y = p + t * (q - p)
            poses.append([x, y, heading])
    context = SensorContext(world, WorldScene(world), np.random.default_rng(5), None, 5)
    sensor = Range1D(Range1DOptions(noise_rel=0.01), context)
    first = sensor.sense_batch(np.array(poses))
    second = sensor.sense_batch(np.array(poses))
    enc = SingularPoints(SingularPointsOptions(), ComponentContext(Limits(0.07, 3.0), context.rng))
    agree = [
        Levenshtein.distance(enc.encode(first[i]).symbols, enc.encode(second[i]).symbols) <= 1
        for i in range(len(poses))
    ]
    assert np.mean(agree) >= 0.9


# -- options, registration, the firewall --------------------------------------------------------


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"step_rel": -0.1}, "option 'step_rel' must be >= 0, not -0.1"),
        ({"split_tol_rel": math.nan}, "option 'split_tol_rel' must be a finite number"),
        (
            {"min_face_beams": 0},
            "option 'min_face_beams' must be an integer from 1 to 65536, not 0",
        ),
        ({"angle_min_deg": 180.0}, "option 'angle_min_deg' must be below 180"),
        (
            {"split_tol_abs": 0.0, "split_tol_rel": 0.0},
            "options 'split_tol_abs' and 'split_tol_rel' must not both be 0",
        ),
    ],
)
def test_an_option_out_of_range_is_a_config_error_naming_it(
    table: dict[str, float], message: str
) -> None:
    with pytest.raises(ConfigError, match=re.escape(f"view_encoder 'singular-points': {message}")):
        PluginHost().build("view_encoder", "singular-points", table, CONTEXT)


def test_the_host_builds_it_by_name_and_it_declares_deterministic() -> None:
    host = PluginHost()
    built = host.build("view_encoder", "singular-points", {"angle_min_deg": 40.0}, CONTEXT)
    encoder = getattr(built, "component", built)  # out of the guard the host wraps it in
    assert isinstance(encoder, SingularPoints) and encoder.options.angle_min_deg == 40.0
    impl = host.implementation("view_encoder", "singular-points")
    assert impl.capabilities == frozenset({"deterministic"})


def test_the_encoder_never_imports_the_simulator() -> None:
    code = (
        "POSE_SIDE = tuple('viewatlas.' + p for p in ('world', 'truth', 'runs', 'drawing'))\n"
        "import sys, viewatlas_plugins.singular_points; "
        "print([m for m in sys.modules if m.startswith(POSE_SIDE)])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# -- the conformance kit ------------------------------------------------------------------------


@parametrize_with_checks([sp])
def test_conformance(plugin: object, check: kit.PluginCheck) -> None:
    check(plugin)


def broken(name: str) -> types.ModuleType:
    """A module of tests/broken_plugins."""
    return importlib.import_module(f"broken_plugins.{name}")


# module of tests/broken_plugins -> {the encoder checks that must fail: a pattern of the message}
BROKEN: dict[str, dict[str, str]] = {
    "encoder_unsorted": {
        "check_encoder_scan_order": r"is not in scan order: symbol 0 is at bearing [\d.]+ rad "
        r"and symbol 1 at [\d.]+ rad; emit symbols by increasing bearing",
    },
    "encoder_float64": {
        "check_encoder_code_shape_and_dtype": r"descriptors have dtype float64; return float32",
    },
    "encoder_nondeterministic": {
        "check_encoder_repeatable": r"encoding view 0 .* twice gives different codes "
        r"\(descriptor row \d+ column 0: .*\); encode\(\) must depend on the view only",
        "check_encoder_deterministic": r"two encoders built with the same seed give different "
        r"codes .*draw every random number from context.rng",
        "check_encoder_seed_independent": r"encoders built with seeds 1 and 2 give different "
        r"codes .* but the encoder declares 'deterministic'",
    },
    "encoder_mutates_view": {
        "check_encoder_does_not_mutate_view": r"encode\(\) changed the ranges or bearings of "
        r"view \d+ .*work on a copy",
    },
    "encoder_infinite_far": {
        "check_encoder_code_shape_and_dtype": r"descriptor row 0 holds \[.*inf\]; descriptors "
        r"must be finite \(give a no-return's range as max_range",
    },
}


def test_the_reference_encoder_passes_every_encoder_check() -> None:
    report = check_plugin(broken("encoder_correct"))
    assert report.ok, report.failed
    names = [r.check for r in report if r.subject == "view_encoder:steps"]
    assert names == [c.name for c in kit.slot_checks("view_encoder")]


@pytest.mark.parametrize("module", sorted(BROKEN))
def test_check_plugin_fails_exactly_the_encoder_checks_the_defect_breaks(module: str) -> None:
    report = check_plugin(broken(module))
    failed = {r.check: r.message for r in report.failed}
    assert set(failed) == set(BROKEN[module]), failed
    for check, pattern in BROKEN[module].items():
        assert re.search(pattern, failed[check]), failed[check]


@pytest.mark.parametrize(
    ("module", "check"),
    [(m, c) for m, checks in sorted(BROKEN.items()) for c in checks],
    ids=str,
)
def test_plain_encoder_check_raises_conformance_error_with_the_message(
    module: str, check: str
) -> None:
    from viewatlas.testing import encoder_checks

    (impl,) = list(kit.registered_implementations(broken(module))["view_encoder"])
    function = getattr(encoder_checks, check)
    with pytest.raises(ConformanceError, match=BROKEN[module][check]):
        function(impl, EncoderKit())


def test_a_factory_that_raises_fails_the_build_check_and_skips_the_rest() -> None:
    def viewatlas_register_view_encoder(registry: Registry) -> None:
        def factory(options: object, context: ComponentContext) -> None:
            raise RuntimeError("no model file")

        registry.add("raises", factory)

    plugin = types.ModuleType("raising_encoder")
    plugin.viewatlas_register_view_encoder = hookimpl(viewatlas_register_view_encoder)  # type: ignore[attr-defined]
    report = check_plugin(plugin)
    result = report.result("check_encoder_builds")
    assert result.status == "failed"
    assert "factory(options, context) raised RuntimeError: no model file" in result.message
    later = {r.check: r.message for r in report if r.subject == "view_encoder:raises"}
    del later["check_encoder_builds"]
    assert later.pop("check_encoder_seed_independent").endswith(
        "does not declare capability 'deterministic' (it declares: none)"
    )
    assert later and set(later.values()) == {"check_encoder_builds failed"}
