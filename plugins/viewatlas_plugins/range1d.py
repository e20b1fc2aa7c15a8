"""The default sensor ``range1d``: a 1D range image cast into the world with open3d.

The robot's sensor "scans all directions in a 1D field of view and measures the distance to
the first obstacle along each direction" (the paper, Fig. 1c). Here ``beams`` rays are spread
over ``fov_deg`` degrees centred on the heading and cast in the plane ``z = scene.z`` of the
world extruded into 3D (:class:`viewatlas.world.scene.WorldScene`), with open3d's
``RaycastingScene``. A batch of poses is one ``cast_rays`` call.

The measurement model, explicit and seeded:

* the true range ``r`` of a beam is the distance to the first wall or obstacle edge; a beam
  that hits nothing nearer than ``max_range`` is a no-return and reads ``inf``;
* with noise, a returned range reads ``r + N(0, sigma^2)`` with
  ``sigma = noise_std + noise_rel * r``, clipped at 0; a noisy reading at or beyond
  ``max_range`` is a no-return too (``inf``), as a real scanner reports it. The noise comes
  from the sensor's own generator (``context.rng``, one draw per beam), so a seed fixes every
  view;
* with ``depth = "zbuffer"`` the range is passed through the depth-buffer transform of OpenGL
  (the paper's "distances ... somehow transformed due to technological reasons related to
  OpenGL"), see :func:`zbuffer_depth`.

Example:
    >>> from viewatlas.world.pose import Pose, pose_rows
    >>> from viewatlas.world.world import Robot, World
    >>> from viewatlas.world.scene import WorldScene
    >>> from viewatlas.world.protocols import SensorContext
    >>> import numpy as np
    >>> world = World("box", 10.0, Robot(Pose(5.0, 5.0, 0.0), 0.5), ())
    >>> context = SensorContext(world, WorldScene(world), np.random.default_rng(0), None, 0)
    >>> sensor = Range1D(Range1DOptions(beams=3, fov_deg=90.0), context)
    >>> view = sensor.sense(Pose(5.0, 5.0, 0.0))
    >>> [round(float(r), 3) for r in view.ranges]
    [7.071, 5.0, 7.071]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from numpy.typing import NDArray

from viewatlas.core.contracts import View, ViewBatch
from viewatlas.core.errors import ConfigError
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.limits import MAX_BEAMS
from viewatlas.core.registry import Registry
from viewatlas.core.validation import at_most, finite, integer, rule, validate_options
from viewatlas.world.pose import Pose, pose_rows
from viewatlas.world.protocols import SensorContext, SensorInfo

if TYPE_CHECKING:
    import open3d as o3d

Depth = Literal["linear", "zbuffer"]
"""How ranges are reported: as distances, or through the OpenGL depth-buffer transform."""

_WHERE = "sensor 'range1d'"


# The rules of the options (module constants: an annotation is evaluated in its class's
# namespace, where a lambda would not see this module's names).
_FOV = rule("in (0, 360] degrees", lambda v: finite(v) and 0.0 < v <= 360.0)
_MAX_RANGE = rule(
    "a finite number >= 0 (0 means the world's diagonal)", lambda v: finite(v) and v >= 0
)
_NOISE = rule("a finite number >= 0", lambda v: finite(v) and v >= 0)
_DEPTH = rule("'linear' or 'zbuffer'", lambda v: v in ("linear", "zbuffer"))
_NEAR = rule("a finite number >= 0 (0 means 1 % of the world size)", lambda v: finite(v) and v >= 0)


@dataclass(frozen=True, slots=True)
class Range1DOptions:
    """The options of ``range1d`` (the ``[sensor]`` table of the config).

    Attributes:
        beams: the number of beams of a view (at least 2).
        fov_deg: the field of view in degrees, centred on the heading, in ``(0, 360]``.
        max_range: the largest range reported, in world units; ``0`` means the world's
            diagonal, ``size * sqrt(2)``.
        noise_std: the constant part of the Gaussian range noise, world units.
        noise_rel: the part of the noise proportional to the range (a fraction of it).
        depth: ``"linear"`` (distances) or ``"zbuffer"`` (the OpenGL depth-buffer transform).
        near: the near plane of the ``zbuffer`` transform, world units; ``0`` means 1 % of the
            world's size.
    """

    beams: Annotated[int, at_most(MAX_BEAMS), integer(2)] = 181
    fov_deg: Annotated[float, _FOV] = 180.0
    max_range: Annotated[float, _MAX_RANGE] = 0.0
    noise_std: Annotated[float, _NOISE] = 0.0
    noise_rel: Annotated[float, _NOISE] = 0.0
    depth: Annotated[Depth, _DEPTH] = "linear"
    near: Annotated[float, _NEAR] = 0.0


def beam_bearings(beams: int, fov: float) -> NDArray[np.float64]:
    """The bearings of ``beams`` beams over ``fov`` radians, centred on the heading.

    They increase strictly (counter-clockwise) from ``-fov / 2`` to ``+fov / 2`` inclusive; for a
    full circle the end that would repeat the start is left out.

    >>> [round(math.degrees(b)) for b in beam_bearings(5, math.pi)]
    [-90, -45, 0, 45, 90]
    >>> [round(math.degrees(b)) for b in beam_bearings(4, 2 * math.pi)]
    [-180, -90, 0, 90]
    """
    full = math.isclose(fov, 2.0 * math.pi)
    bearings = np.linspace(-0.5 * fov, 0.5 * fov, beams, endpoint=not full, dtype=np.float64)
    bearings.flags.writeable = False
    return bearings


def zbuffer_depth(ranges: NDArray[np.float64], near: float, far: float) -> NDArray[np.float64]:
    """The OpenGL depth-buffer transform of ``ranges``, scaled back to world units.

    A depth buffer stores the hyperbolic ``d = (1/near - 1/r) / (1/near - 1/far)``, which is 0 at
    the near plane and 1 at the far plane. The sensor reports ``far * d``: it is monotone in
    ``r``, keeps ``far`` at ``far``, and compresses far ranges (most of the resolution goes to
    near objects). Ranges nearer than ``near`` are clipped to 0 and no-returns (``inf``) stay
    ``inf``. The input is transformed in place and returned.

    >>> zbuffer_depth(np.array([1.0, 2.0, 10.0, np.inf]), 1.0, 10.0).round(3).tolist()
    [0.0, 5.556, 10.0, inf]
    """
    scale = far / (1.0 / near - 1.0 / far)
    finite = np.isfinite(ranges)
    r = ranges[finite]
    np.maximum(r, near, out=r)
    ranges[finite] = scale * (1.0 / near - 1.0 / r)
    return ranges


class Range1D:
    """A 1D range sensor: ``beams`` rays over ``fov`` cast into the world with open3d.

    Args:
        options: the sensor's options.
        context: the world, its ray-casting scene, the sensor's seeded generator and the
            virtual compass (or ``None``).

    Raises:
        ConfigError: an option is out of range; the message names it.
    """

    def __init__(self, options: Range1DOptions, context: SensorContext) -> None:
        size = float(context.world.size)
        max_range = options.max_range if options.max_range > 0 else size * math.sqrt(2.0)
        near = options.near if options.near > 0 else 0.01 * size
        _validate(options, max_range, near)
        self.options = options
        self.context = context
        fov = math.radians(options.fov_deg)
        self._info = SensorInfo(
            beams=options.beams,
            fov=fov,
            max_range=float(max_range),
            no_return="inf",
            compass=context.compass is not None,
        )
        self.bearings = beam_bearings(options.beams, fov)
        self.max_range = float(max_range)
        self.near = float(near)
        self._cos = np.cos(self.bearings)
        self._sin = np.sin(self.bearings)
        self._scene = context.scene.scene
        self._z = float(context.scene.z)
        self._rng = context.rng
        self._compass = context.compass
        self._noisy = options.noise_std > 0 or options.noise_rel > 0
        self._zbuffer = options.depth == "zbuffer"
        # The ray buffer of one scan, shared with open3d without a copy: sense() only
        # rewrites its origin and direction columns.
        self._rays, self._tensor = self._ray_buffer(options.beams)
        self._batch_rays, self._batch_tensor = self._ray_buffer(0)

    @property
    def info(self) -> SensorInfo:
        """What the sensor declares: beams, fov, max range, ``no_return = "inf"``, compass."""
        return self._info

    def sense(self, pose: Pose) -> View:
        """The view at ``pose``: one ``cast_rays`` call of ``beams`` rays.

        Args:
            pose: the true pose (not changed).

        Returns:
            The view, with the compass reading when the compass is on.
        """
        heading = float(pose.heading)
        c = math.cos(heading)
        s = math.sin(heading)
        rays = self._rays
        rays[:, 0] = pose.x
        rays[:, 1] = pose.y
        rays[:, 3] = c * self._cos - s * self._sin
        rays[:, 4] = s * self._cos + c * self._sin
        t_hit = self._scene.cast_rays(self._tensor)["t_hit"].numpy()
        ranges = self._measure(t_hit)
        compass = None if self._compass is None else self._compass.read(heading)
        return View(ranges, self.bearings, self.max_range, "inf", compass)

    def sense_batch(self, poses: NDArray[np.float64]) -> ViewBatch:
        """The views at many poses in one ``cast_rays`` call.

        Args:
            poses: ``(n, 3)`` rows ``[x, y, heading]`` (not changed).

        Returns:
            A batch whose row ``i`` is the view at ``poses[i]``.

        Raises:
            ValueError: ``poses`` is not an ``(n, 3)`` array.
        """
        poses = pose_rows(poses)
        n = poses.shape[0]
        beams = self._info.beams
        if n == 0:
            empty = np.empty((0, beams), dtype=np.float64)
            compass0 = None if self._compass is None else np.empty(0, dtype=np.float64)
            return ViewBatch(empty, self.bearings, self.max_range, "inf", compass0)
        if self._batch_rays.shape[0] != n * beams:
            self._batch_rays, self._batch_tensor = self._ray_buffer(n * beams)
        rays = self._batch_rays.reshape(n, beams, 6)
        headings = poses[:, 2]
        c = np.cos(headings)[:, None]
        s = np.sin(headings)[:, None]
        rays[:, :, 0] = poses[:, 0:1]
        rays[:, :, 1] = poses[:, 1:2]
        rays[:, :, 3] = c * self._cos - s * self._sin
        rays[:, :, 4] = s * self._cos + c * self._sin
        t_hit = self._scene.cast_rays(self._batch_tensor)["t_hit"].numpy()
        ranges = self._measure(t_hit).reshape(n, beams)
        compass = None if self._compass is None else self._compass.read_many(headings)
        return ViewBatch(ranges, self.bearings, self.max_range, "inf", compass)

    # -- the measurement model -------------------------------------------------------------

    def _ray_buffer(self, rows: int) -> tuple[NDArray[np.float32], o3d.core.Tensor]:
        """A float32 ``(rows, 6)`` ray buffer in the sensor's plane, and its open3d tensor."""
        rays = np.zeros((rows, 6), dtype=np.float32)
        rays[:, 2] = self._z
        import open3d as o3d

        return rays, o3d.core.Tensor.from_numpy(rays)

    def _measure(self, t_hit: NDArray[np.float32]) -> NDArray[np.float64]:
        """Turn open3d's hit distances into the sensor's ranges (a new float64 array)."""
        ranges = t_hit.astype(np.float64)
        ranges[ranges >= self.max_range] = np.inf
        if self._noisy:
            self._add_noise(ranges)
        if self._zbuffer:
            zbuffer_depth(ranges, self.near, self.max_range)
        return ranges

    def _add_noise(self, ranges: NDArray[np.float64]) -> None:
        """Add the seeded Gaussian noise to the returned beams of ``ranges``, in place.

        One normal draw per beam, returned or not, so the noise of a beam does not depend on
        which other beams hit something. Readings are clipped at 0, and a reading at or beyond
        the max range becomes a no-return.
        """
        eps = self._rng.standard_normal(ranges.shape)
        hit = np.isfinite(ranges)
        r = ranges[hit]
        noisy = r + eps[hit] * (self.options.noise_std + self.options.noise_rel * r)
        np.maximum(noisy, 0.0, out=noisy)
        noisy[noisy >= self.max_range] = np.inf
        ranges[hit] = noisy


def _validate(options: Range1DOptions, max_range: float, near: float) -> None:
    """Raise :class:`ConfigError` with one sentence for the first option out of range: the
    rules its fields declare, then ``near`` against the max range."""
    validate_options(options, _WHERE)
    if options.depth == "zbuffer" and near >= max_range:
        raise ConfigError(
            f"{_WHERE}: option 'near' ({near:g}) must be smaller than the max range "
            f"({max_range:g}) for depth = 'zbuffer'."
        )


@hookimpl
def viewatlas_register_sensor(registry: Registry) -> None:
    """Register the default sensor ``range1d``."""
    registry.add(
        "range1d",
        Range1D,
        options=Range1DOptions,
        summary="1D range image: beams over a field of view, ray cast with open3d",
        capabilities=("pose", "batch", "deterministic"),
    )


__all__ = ["Depth", "Range1D", "Range1DOptions", "beam_bearings", "zbuffer_depth"]
