"""Conformance checks of the ``sensor`` slot (:class:`viewatlas.world.protocols.Sensor`).

A sensor must give float64 ranges of a fixed shape, strictly increasing bearings inside its
field of view, no NaN, no-return beams as its :class:`~viewatlas.world.protocols.SensorInfo`
declares, the same views for the same seed, and must not change what it is given.

Every check is ``check_sensor_*(impl, kit)`` with a :class:`SensorKit`: it builds the sensor
in the kit's world (with a seeded virtual compass unless the kit says otherwise), and gives the
poses it is checked at: a few fixed collision-free poses of the world
(:func:`~viewatlas.testing.samples.sensor_poses`). A check raises
:class:`~viewatlas.testing.checks.ConformanceError` with what to fix.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar, get_args

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import NoReturn, View, ViewBatch
from viewatlas.core.seeding import rng_for
from viewatlas.testing.building import kit_options, source
from viewatlas.testing.checks import ConformanceError, SlotCheck
from viewatlas.testing.kit import Checked, Kit
from viewatlas.testing.samples import sensor_poses, world_scene
from viewatlas.world.compass import Compass
from viewatlas.world.pose import Pose
from viewatlas.world.protocols import Sensor, SensorContext, SensorInfo
from viewatlas.world.world import World

COMPASS_NOISE_DEG = 2.0
"""The noise of the virtual compass the kit gives sensors (degrees)."""
BATCH_TOLERANCE = 1e-9
"""How far a batch view may differ from the single view at the same pose."""
MISS_MARGIN = 1.05
"""A beam whose true distance exceeds ``MISS_MARGIN * max_range`` must be a no-return."""


@dataclass(frozen=True, eq=False)
class SensorKit(Kit):
    """Builds sensors in the kit's world, and the poses they are checked at.

    Attributes:
        compass: whether the sensors get a virtual compass (noise :data:`COMPASS_NOISE_DEG`,
            seeded with the sensor).
    """

    slot: ClassVar[str] = "sensor"
    needs: ClassVar[str] = "A sensor needs info, sense(pose) and sense_batch(poses)."

    compass: bool = True

    def context(self, seed: int) -> SensorContext:
        """The world, its scene, ``rng_for(seed, "sensor")`` and, with :attr:`compass`, a
        compass seeded with ``rng_for(seed, "compass")``."""
        world = self.scene_world
        return SensorContext(
            world=world,
            scene=world_scene(world),
            rng=rng_for(seed, "sensor"),
            compass=Compass(COMPASS_NOISE_DEG, rng_for(seed, "compass")) if self.compass else None,
            seed=seed,
        )

    @property
    def poses(self) -> NDArray[np.float64]:
        """The poses the checks sense at (:func:`~viewatlas.testing.samples.sensor_poses` of
        the world), rows ``[x, y, heading]``: a fresh writeable array each call."""
        return sensor_poses(self.scene_world)


# -- reading views ---------------------------------------------------------------------------


def _info(sensor: Sensor) -> SensorInfo:
    info = sensor.info
    if not isinstance(info, SensorInfo):
        raise ConformanceError(
            f"sensor.info is a {type(info).__name__}; return a "
            f"viewatlas.world.protocols.SensorInfo."
        )
    return info


def _sense_all(sensor: Sensor, poses: NDArray[np.float64], *, keep: bool = True) -> list[View]:
    """The views at ``poses``, one ``sense`` call each.

    With ``keep``, each view's ranges are copied as it comes, so that a sensor reusing a
    buffer fails only :func:`check_sensor_views_stay_unchanged`, not every check.
    """
    views = []
    for row in poses:
        pose = Pose(float(row[0]), float(row[1]), float(row[2]))
        try:
            view = sensor.sense(pose)
        except Exception as exc:
            raise ConformanceError(
                f"sense({pose}) raised {type(exc).__name__}: {exc}; a sensor must see from any "
                f"collision-free pose."
            ) from None
        if not isinstance(view, View):
            raise ConformanceError(
                f"sense() returned a {type(view).__name__}; return a viewatlas.core.contracts.View."
            )
        if keep and isinstance(view.ranges, np.ndarray):
            view = View(
                view.ranges.copy(), view.bearings, view.max_range, view.no_return, view.compass
            )
        views.append(view)
    return views


def _sense_batch(sensor: Sensor, poses: NDArray[np.float64]) -> ViewBatch:
    try:
        batch = sensor.sense_batch(poses)
    except Exception as exc:
        raise ConformanceError(
            f"sense_batch() of {poses.shape[0]} poses raised {type(exc).__name__}: {exc}; it "
            f"takes a float64 array of rows [x, y, heading]."
        ) from None
    if not isinstance(batch, ViewBatch):
        raise ConformanceError(
            f"sense_batch() returned a {type(batch).__name__}; return a "
            f"viewatlas.core.contracts.ViewBatch."
        )
    return batch


def _first_difference(a: View, b: View, *, compass: bool = True) -> str:
    if compass and a.compass != b.compass:
        return f"compass {a.compass!r} vs {b.compass!r}"
    if a.ranges.shape == b.ranges.shape:
        same = np.isclose(a.ranges, b.ranges, rtol=0.0, atol=0.0, equal_nan=True)
        diff = np.flatnonzero(~same)
        if diff.size:
            j = int(diff[0])
            return f"beam {j}: {float(a.ranges[j])!r} vs {float(b.ranges[j])!r}"
    return "bearings, shapes or declared values"


# -- the checks ------------------------------------------------------------------------------


def check_sensor_builds(impl: Checked, kit: SensorKit) -> None:
    """Check that the sensor builds from the kit's options, with and without a compass, into
    something with ``info``, ``sense`` and ``sense_batch``."""
    for compass in (True, False):
        dataclasses.replace(kit, compass=compass).build(impl)


def check_sensor_info(impl: Checked, kit: SensorKit) -> None:
    """Check that ``sensor.info`` is a :class:`SensorInfo` of sane types and values, the same
    at every read."""
    sensor = kit.build(impl)
    info = _info(sensor)
    if not isinstance(info.beams, int) or isinstance(info.beams, bool) or info.beams < 1:
        raise ConformanceError(f"info.beams is {info.beams!r}; it must be an int >= 1.")
    if not isinstance(info.fov, float) or not 0.0 < info.fov <= 2.0 * math.pi + 1e-12:
        raise ConformanceError(
            f"info.fov is {info.fov!r}; it must be a float in radians in (0, 2 pi]."
        )
    if not isinstance(info.max_range, float) or not (
        math.isfinite(info.max_range) and info.max_range > 0.0
    ):
        raise ConformanceError(
            f"info.max_range is {info.max_range!r}; it must be a finite float > 0."
        )
    if info.no_return not in get_args(NoReturn):
        raise ConformanceError(
            f"info.no_return is {info.no_return!r}; it must be 'inf' or 'max_range'."
        )
    if not isinstance(info.compass, bool):
        raise ConformanceError(f"info.compass is {info.compass!r}; it must be True or False.")
    if sensor.info != info:
        raise ConformanceError("info changes between two reads; a sensor's info is fixed.")


def check_sensor_view_shape_and_dtype(impl: Checked, kit: SensorKit) -> None:
    """Check shapes and dtypes: float64 ranges and bearings of ``info.beams`` each.

    Bearings must lie in ``[-fov/2, fov/2]`` and be the same for every view; single views and
    batches must agree with :attr:`info` on the beam count, the max range and ``no_return``.
    """
    sensor = kit.build(impl)
    poses = kit.poses
    info = _info(sensor)
    views = _sense_all(sensor, poses)
    first = views[0]
    for i, view in enumerate(views):
        at = f"the view at pose {i}"
        _check_array(f"{at}: ranges", view.ranges, (info.beams,))
        _check_array(f"{at}: bearings", view.bearings, (info.beams,))
        half = 0.5 * info.fov + 1e-9
        bearings = view.bearings
        if not np.all(np.isfinite(bearings)) or bearings.min() < -half or bearings.max() > half:
            raise ConformanceError(
                f"{at}: bearings span [{bearings.min():.6g}, {bearings.max():.6g}] rad, outside "
                f"[-fov/2, fov/2] = [{-info.fov / 2:.6g}, {info.fov / 2:.6g}]; give bearings "
                f"relative to the heading, inside the declared field of view."
            )
        if not np.array_equal(bearings, first.bearings):
            raise ConformanceError(
                f"{at}: bearings differ from those of the view at pose 0; a sensor's beams "
                f"are fixed."
            )
        _check_declared(at, view.max_range, view.no_return, info)
    batch = _sense_batch(sensor, poses)
    n = poses.shape[0]
    _check_array("sense_batch(): ranges", batch.ranges, (n, info.beams))
    _check_array("sense_batch(): bearings", batch.bearings, (info.beams,))
    if len(batch) != n:
        raise ConformanceError(f"sense_batch() of {n} poses has len {len(batch)}.")
    if not np.array_equal(batch.bearings, first.bearings):
        raise ConformanceError(
            "sense_batch(): bearings differ from those of sense(); a sensor's beams are fixed."
        )
    _check_declared("sense_batch()", batch.max_range, batch.no_return, info)


def _check_array(what: str, array: object, shape: tuple[int, ...]) -> None:
    if not isinstance(array, np.ndarray):
        raise ConformanceError(f"{what} is a {type(array).__name__}; return a numpy array.")
    if array.dtype != np.float64:
        raise ConformanceError(
            f"{what} have dtype {array.dtype}; return float64 (np.asarray(x, dtype=np.float64))."
        )
    if array.shape != shape:
        raise ConformanceError(
            f"{what} have shape {array.shape}, expected {shape} (info.beams = {shape[-1]})."
        )


def _check_declared(at: str, max_range: float, no_return: str, info: SensorInfo) -> None:
    for field, value, declared in (
        ("max_range", max_range, info.max_range),
        ("no_return", no_return, info.no_return),
    ):
        if value != declared:
            raise ConformanceError(
                f"{at}: {field} is {value!r} but info.{field} is {declared!r}; they must be equal."
            )


def check_sensor_bearings_increasing(impl: Checked, kit: SensorKit) -> None:
    """Check that the bearings of every view, single or batch, are strictly increasing
    (counter-clockwise)."""
    sensor = kit.build(impl)
    poses = kit.poses
    bearings = [v.bearings for v in _sense_all(sensor, poses[:1])]
    bearings.append(_sense_batch(sensor, poses[:2]).bearings)
    for b in bearings:
        step = np.diff(np.asarray(b, dtype=np.float64))
        bad = np.flatnonzero(~(step > 0.0))
        if bad.size:
            j = int(bad[0])
            raise ConformanceError(
                f"bearings are not strictly increasing: beam {j} is at {b[j]:.6g} rad and beam "
                f"{j + 1} at {b[j + 1]:.6g} rad; order beams counter-clockwise, from -fov/2 to "
                f"fov/2 (reverse both bearings and ranges if you scan clockwise)."
            )


def check_sensor_no_nan(impl: Checked, kit: SensorKit) -> None:
    """Check that no view holds NaN, single or batch; the message names the pose and beams."""
    sensor = kit.build(impl)
    poses = kit.poses
    views = _sense_all(sensor, poses)
    batch = _sense_batch(sensor, poses)
    rows = [(f"the view at pose {i}", v.ranges) for i, v in enumerate(views)]
    rows += [(f"sense_batch() row {i}", r) for i, r in enumerate(np.asarray(batch.ranges))]
    rows += [("bearings", views[0].bearings), ("sense_batch() bearings", batch.bearings)]
    for at, values in rows:
        nan = np.flatnonzero(np.isnan(np.asarray(values, dtype=np.float64)))
        if nan.size:
            raise ConformanceError(
                f"{at} holds NaN at beams {nan[:8].tolist()}; report a beam with no return as "
                f"inf or max_range, as info.no_return declares, never NaN."
            )


def check_sensor_no_return_declared(impl: Checked, kit: SensorKit) -> None:
    """Check that beams with no return read as ``info.no_return`` declares, never negative.

    Every reading must be >= 0; with ``"inf"`` no finite reading exceeds max range; with
    ``"max_range"`` no reading is ``inf`` or exceeds max range. When the sensor declares the
    capability ``"pose"`` (it sees the world from the pose it is given), the kit also casts the
    sensor's beams into the world itself and requires every beam whose obstacle is clearly
    beyond max range to read exactly ``inf`` or exactly ``max_range``. If the sensor has an
    option ``max_range``, it is set small so that some beams cannot hit.
    """
    world = kit.scene_world
    poses = kit.poses
    sensor = kit.build(impl)
    views = _sense_all(sensor, poses)
    _check_conventions(sensor, views, "with its default options")
    if "pose" not in source(impl, "sensor").capabilities:
        return
    true = _true_distances(world, poses, views[0].bearings)
    small = _small_options(impl, kit.options, true)
    if small is not None:
        sensor = kit.build(impl, options=small)
        views = _sense_all(sensor, poses)
        true = _true_distances(world, poses, views[0].bearings)
        _check_conventions(sensor, views, f"with max_range = {small.max_range:.6g}")
    info = _info(sensor)
    expected = math.inf if info.no_return == "inf" else info.max_range
    for i, view in enumerate(views):
        miss = np.flatnonzero(true[i] > MISS_MARGIN * info.max_range)
        wrong = miss[view.ranges[miss] != expected]
        if wrong.size:
            j = int(wrong[0])
            raise ConformanceError(
                f"at pose {i} beam {j} has nothing within max_range {info.max_range:.6g} (the "
                f"nearest obstacle is at {true[i, j]:.6g}) but reads {float(view.ranges[j])!r}; "
                f"info.no_return is {info.no_return!r}, so it must read exactly {expected!r}."
            )


def _check_conventions(sensor: Sensor, views: list[View], how: str) -> None:
    info = _info(sensor)
    for i, view in enumerate(views):
        r = np.asarray(view.ranges, dtype=np.float64)
        at = f"{how}, the view at pose {i}"
        negative = np.flatnonzero(r < 0.0)
        if negative.size:
            j = int(negative[0])
            raise ConformanceError(
                f"{at} reads {float(r[j])!r} at beam {j}; a range is never negative."
            )
        if info.no_return == "inf":
            over = np.flatnonzero(np.isfinite(r) & (r > info.max_range))
            if over.size:
                j = int(over[0])
                raise ConformanceError(
                    f"{at} reads {float(r[j])!r} at beam {j}, beyond max_range {info.max_range!r}; "
                    f"info.no_return is 'inf', so a beam with no return must read inf."
                )
        else:
            over = np.flatnonzero(~(r <= info.max_range))
            if over.size:
                j = int(over[0])
                raise ConformanceError(
                    f"{at} reads {float(r[j])!r} at beam {j}; info.no_return is 'max_range', "
                    f"so a beam with no return must read exactly max_range "
                    f"({info.max_range!r}), never more or inf."
                )


def _true_distances(
    world: World, poses: NDArray[np.float64], bearings: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distances to the first obstacle along each beam, cast by the kit itself."""
    angles = poses[:, 2:3] + np.asarray(bearings, dtype=np.float64)[None, :]
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
    origins = np.repeat(poses[:, :2], angles.shape[1], axis=0)
    distances: NDArray[np.float64] = world_scene(world).cast(origins, directions)
    return distances.reshape(angles.shape)


def _small_options(impl: Checked, options: object, true: NDArray[np.float64]) -> Any:
    """The sensor's options with ``max_range`` set so that about half the beams miss."""
    src = source(impl, "sensor")
    base = kit_options(src.options, options, src.where)
    if base is None or not dataclasses.is_dataclass(base) or isinstance(base, type):
        return None
    names = {f.name for f in dataclasses.fields(base)}
    finite = true[np.isfinite(true)]
    if (
        "max_range" not in names
        or not isinstance(getattr(base, "max_range", None), float)
        or not finite.size
    ):
        return None
    return dataclasses.replace(base, max_range=float(np.median(finite)))


def check_sensor_compass(impl: Checked, kit: SensorKit) -> None:
    """Check that views carry a compass reading exactly when ``info.compass`` is set: a
    finite float in ``[-pi, pi]`` per view, a float64 array of one per pose per batch."""
    sensor = kit.build(impl)
    poses = kit.poses
    info = _info(sensor)
    views = _sense_all(sensor, poses)
    batch = _sense_batch(sensor, poses)
    if not info.compass:
        for i, view in enumerate(views):
            if view.compass is not None:
                raise ConformanceError(
                    f"the view at pose {i} has compass {view.compass!r} but info.compass is "
                    f"False; set compass=None, or declare info.compass=True."
                )
        if batch.compass is not None:
            raise ConformanceError(
                "sense_batch() has compass readings but info.compass is False; set "
                "compass=None, or declare info.compass=True."
            )
        return
    for i, view in enumerate(views):
        c = view.compass
        if not isinstance(c, float) or not (math.isfinite(c) and abs(c) <= math.pi + 1e-12):
            raise ConformanceError(
                f"the view at pose {i} has compass {c!r} but info.compass is True; give the "
                f"heading reading as a float in [-pi, pi] (context.compass.read(heading))."
            )
    readings = batch.compass
    n = poses.shape[0]
    if (
        not isinstance(readings, np.ndarray)
        or readings.dtype != np.float64
        or readings.shape != (n,)
        or not np.all(np.isfinite(readings))
        or np.abs(readings).max() > math.pi + 1e-12
    ):
        raise ConformanceError(
            f"sense_batch() compass is {readings!r} but info.compass is True; give one float64 "
            f"reading in [-pi, pi] per pose, shape ({n},) (context.compass.read_many)."
        )


def check_sensor_deterministic(impl: Checked, kit: SensorKit) -> None:
    """Check that two sensors built with the same seed give identical views, sensing the same
    poses one at a time and then as a batch (a sensor drawing random numbers from anywhere
    but ``context.rng`` fails)."""
    poses = kit.poses
    a, b = kit.build(impl, seed=7), kit.build(impl, seed=7)
    pairs = list(zip(_sense_all(a, poses), _sense_all(b, poses), strict=True))
    batch_a, batch_b = _sense_batch(a, poses), _sense_batch(b, poses)
    pairs += [(batch_a[i], batch_b[i]) for i in range(poses.shape[0])]
    for i, (va, vb) in enumerate(pairs):
        if not va.equals(vb, nan_equal=True):
            at = f"pose {i}" if i < poses.shape[0] else f"batch row {i - poses.shape[0]}"
            raise ConformanceError(
                f"two sensors built with the same seed give different views at {at} "
                f"({_first_difference(va, vb)}); draw every random number from context.rng "
                f"(never random.random or an unseeded np.random.default_rng())."
            )


def check_sensor_seed_independent(impl: Checked, kit: SensorKit) -> None:
    """Check that a sensor declaring ``"deterministic"`` (a noise-free measurement model with
    the default options) gives the same ranges when built with seeds 1 and 2; compass
    readings, noisy by design, are not compared."""
    poses = kit.poses
    a = _sense_all(kit.build(impl, seed=1), poses)
    b = _sense_all(kit.build(impl, seed=2), poses)
    for i, (va, vb) in enumerate(zip(a, b, strict=True)):
        if not np.array_equal(va.ranges, vb.ranges, equal_nan=True):
            raise ConformanceError(
                f"sensors built with seeds 1 and 2 give different ranges at pose {i} "
                f"({_first_difference(va, vb, compass=False)}) but the sensor declares "
                f"'deterministic'; make the default options noise-free, or do not declare "
                f"'deterministic'."
            )


def check_sensor_does_not_mutate_input(impl: Checked, kit: SensorKit) -> None:
    """Check that ``sense_batch`` leaves the pose array it is given unchanged and writeable."""
    sensor = kit.build(impl)
    given = kit.poses
    before = given.copy()
    _sense_batch(sensor, given)
    if not np.array_equal(given, before):
        rows = np.flatnonzero(np.any(given != before, axis=1))
        raise ConformanceError(
            f"sense_batch() changed the poses it was given (rows {rows[:8].tolist()}, e.g. "
            f"{before[rows[0]].tolist()} became {given[rows[0]].tolist()}); work on a copy "
            f"(wrap headings into a new array, never in place)."
        )
    if not given.flags.writeable:
        raise ConformanceError(
            "sense_batch() made the pose array it was given read-only; leave the caller's "
            "array as it was."
        )


def check_sensor_views_stay_unchanged(impl: Checked, kit: SensorKit) -> None:
    """Check that a view, or a batch, does not change when the sensor senses again (as it
    does when a sensor fills a reused buffer and hands it out)."""
    sensor = kit.build(impl)
    poses = kit.poses
    views = _sense_all(sensor, poses[:1], keep=False)
    kept = np.array(views[0].ranges, copy=True)
    batch = _sense_batch(sensor, poses[1:3])
    kept_batch = np.array(batch.ranges, copy=True)
    _sense_all(sensor, poses[1:])
    _sense_batch(sensor, poses[::-1])
    for what, ranges, before in (
        ("view", views[0].ranges, kept),
        ("batch", batch.ranges, kept_batch),
    ):
        if not np.array_equal(ranges, before, equal_nan=True):
            raise ConformanceError(
                f"a {what}'s ranges changed when the sensor sensed again; return a fresh array "
                f"for every {what}, never a buffer the sensor reuses."
            )


def check_sensor_batch_matches_single(impl: Checked, kit: SensorKit) -> None:
    """Check that ``sense_batch`` gives what ``sense`` gives pose by pose (within
    :data:`BATCH_TOLERANCE`): two sensors built with the same seed sense the poses, one at a
    time and as one batch. A noisy sensor passes when it draws its noise in pose order."""
    poses = kit.poses
    single = _sense_all(kit.build(impl, seed=3), poses)
    batch = _sense_batch(kit.build(impl, seed=3), poses)
    for i, view in enumerate(single):
        row = batch[i]
        close = view.ranges.shape == row.ranges.shape and np.allclose(
            view.ranges, row.ranges, rtol=0.0, atol=BATCH_TOLERANCE, equal_nan=True
        )
        if not close:
            raise ConformanceError(
                f"sense_batch() row {i} differs from sense() at the same pose "
                f"({_first_difference(view, row)}); a batch must give the views a loop of "
                f"sense() gives (draw noise in pose order), or do not declare 'batch'."
            )
        if (view.compass is None) != (row.compass is None) or (
            view.compass is not None
            and row.compass is not None
            and abs(view.compass - row.compass) > BATCH_TOLERANCE
        ):
            raise ConformanceError(
                f"sense_batch() row {i} has compass {row.compass!r} but sense() gives "
                f"{view.compass!r}; read the compass in pose order (context.compass.read_many)."
            )


# -- the catalogue ---------------------------------------------------------------------------

KIT = SensorKit
"""The kit the ``sensor`` checks take."""

CHECKS: tuple[SlotCheck, ...] = tuple(
    SlotCheck.of("sensor", check, **how)
    for check, how in (
        (check_sensor_builds, {"gate": True}),
        (check_sensor_info, {"gate": True}),
        (check_sensor_view_shape_and_dtype, {}),
        (check_sensor_bearings_increasing, {}),
        (check_sensor_no_nan, {}),
        (check_sensor_no_return_declared, {}),
        (check_sensor_compass, {}),
        (check_sensor_deterministic, {}),
        (check_sensor_seed_independent, {"requires": ("deterministic",)}),
        (check_sensor_does_not_mutate_input, {}),
        (check_sensor_views_stay_unchanged, {}),
        (check_sensor_batch_matches_single, {"requires": ("batch",)}),
    )
)
"""The checks of the ``sensor`` slot, in the order they run."""


__all__ = [
    "BATCH_TOLERANCE",
    "CHECKS",
    "COMPASS_NOISE_DEG",
    "KIT",
    "MISS_MARGIN",
    "SensorKit",
    "check_sensor_batch_matches_single",
    "check_sensor_builds",
    "check_sensor_compass",
    "check_sensor_deterministic",
    "check_sensor_does_not_mutate_input",
    "check_sensor_info",
    "check_sensor_no_nan",
    "check_sensor_no_return_declared",
    "check_sensor_seed_independent",
    "check_sensor_view_shape_and_dtype",
    "check_sensor_views_stay_unchanged",
]
