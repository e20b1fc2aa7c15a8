"""Worlds: a walled square workspace with polygonal obstacles, a robot and routes.

A world is a TOML file (see ``worlds/paper.toml`` and ``docs/worlds.md``) or a black-and-white
PNG (black = obstacle) with a TOML sidecar giving the scale, the robot and the routes.
:func:`load_world` reads either (or an embedded world by name) and validates it: every mistake
is a :class:`~viewatlas.core.errors.WorldError` whose one sentence names the file and the field.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Annotated, Any, ClassVar, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from viewatlas.core.errors import WorldError
from viewatlas.core.geometry import polygon_distance, signed_area
from viewatlas.core.limits import (
    MAX_IMAGE_PIXELS,
    MAX_IMAGE_SIDE,
    MAX_OBSTACLES,
    MAX_POLYGON_VERTICES,
    MAX_ROUTE_POINTS,
    MAX_ROUTES,
    MAX_TEXT_BYTES,
    MAX_WORLD_SIZE,
    MAX_WORLD_VERTICES,
    MIN_WORLD_SIZE,
    check_size,
    parse_guarded,
)
from viewatlas.core.validation import (
    Flag,
    Name,
    Number,
    Points,
    Positive,
    Table,
    first_problem,
    numbers,
    tables,
)
from viewatlas.world.pose import Pose


@dataclass(frozen=True, slots=True)
class Route:
    """Leading points in driving order; a closed route returns to its first point."""

    name: str
    points: tuple[tuple[float, float], ...]
    closed: bool = True


@dataclass(frozen=True, slots=True)
class Robot:
    """The robot's start pose (simulator only) and its radius (for collisions)."""

    start: Pose
    radius: float


@dataclass(frozen=True, eq=False)
class World:
    """A static 2D world: the walled square ``[0, size] x [0, size]`` and its obstacles.

    ``obstacles`` are simple polygons as read-only ``(n, 2)`` float64 arrays of vertices.
    ``wall_height`` is the height walls and obstacles are extruded to in 3D.
    """

    name: str
    size: float
    robot: Robot
    obstacles: tuple[NDArray[np.float64], ...]
    routes: tuple[Route, ...] = ()
    wall_height: float = 0.0
    source: Path | None = None

    def __post_init__(self) -> None:
        if self.wall_height <= 0.0:
            object.__setattr__(self, "wall_height", 0.1 * self.size)

    def route(self, name: str) -> Route:
        """The route called ``name``.

        Raises:
            WorldError: the world has no such route (the message lists the routes it has).
        """
        from viewatlas.core.errors import WorldError

        for route in self.routes:
            if route.name == name:
                return route
        have = ", ".join(repr(r.name) for r in self.routes) or "none"
        raise WorldError(f"world {self.name!r} has no route {name!r}; its routes: {have}.")

    def segments(self) -> NDArray[np.float64]:
        """Every edge of the walls and obstacles as rows ``[x0, y0, x1, y1]``."""
        s = self.size
        corners = np.array([[0.0, 0.0], [s, 0.0], [s, s], [0.0, s]])
        rings = [corners, *self.obstacles]
        parts = [np.hstack([ring, np.roll(ring, -1, axis=0)]) for ring in rings]
        return np.vstack(parts)

    def same_as(self, other: World, *, tol: float = 1e-9) -> bool:
        """Whether ``other`` describes the same world (its ``source`` is not compared).

        Lengths are compared to within ``tol * size`` and the start heading to within ``tol``
        radians, so a world written to TOML (headings in degrees) and read back is the same.

        Args:
            other: the world to compare with.
            tol: the relative tolerance.
        """
        atol = tol * max(self.size, 1.0)
        if (self.name, len(self.obstacles), len(self.routes)) != (
            other.name,
            len(other.obstacles),
            len(other.routes),
        ):
            return False
        lengths = [
            (self.size, other.size),
            (self.wall_height, other.wall_height),
            (self.robot.radius, other.robot.radius),
            (self.robot.start.x, other.robot.start.x),
            (self.robot.start.y, other.robot.start.y),
        ]
        if any(abs(a - b) > atol for a, b in lengths):
            return False
        if self.robot.start.heading_difference(other.robot.start) > tol:
            return False
        for mine, theirs in zip(self.obstacles, other.obstacles, strict=True):
            if mine.shape != theirs.shape or not np.allclose(mine, theirs, rtol=0.0, atol=atol):
                return False
        for a, b in zip(self.routes, other.routes, strict=True):
            if (a.name, a.closed, len(a.points)) != (b.name, b.closed, len(b.points)):
                return False
            if not np.allclose(np.array(a.points), np.array(b.points), rtol=0.0, atol=atol):
                return False
        return True


# --------------------------------------------------------------------------------- loading

_NEEDS = "a world needs name, size, robot.start and robot.radius"
_T = TypeVar("_T", bound=Table)


class RobotTable(Table):
    """``[robot]``: where the robot starts and how large it is."""

    what: ClassVar[str] = "the robot table"
    needs: ClassVar[str] = _NEEDS
    start: numbers(3, "[x, y, heading_deg]")  # type: ignore[valid-type]
    radius: Positive


class ObstacleTable(Table):
    """One ``[[obstacles]]`` table: a polygon."""

    what: ClassVar[str] = ""  # named by its place: obstacles[i]
    needs: ClassVar[str] = "an obstacle is a polygon"
    polygon: Points


class RouteTable(Table):
    """One ``[[routes]]`` table: leading points the loop driver follows."""

    what: ClassVar[str] = ""  # named by its place: routes[j]
    needs: ClassVar[str] = "a route needs name and points"
    name: Name
    points: Points
    closed: Flag = True


class WorldFile(Table):
    """A TOML world file, declared: :func:`load_world` validates a file against it."""

    what: ClassVar[str] = "a world file"
    needs: ClassVar[str] = _NEEDS
    name: Name
    size: Positive
    wall_height: Positive | None = None
    robot: RobotTable
    obstacles: Annotated[list[ObstacleTable], tables("obstacles")] = Field(default_factory=list)
    routes: Annotated[list[RouteTable], tables("routes")] = Field(default_factory=list)


class SidecarFile(Table):
    """A PNG world's TOML sidecar: a world file whose obstacles come from the image."""

    what: ClassVar[str] = "a PNG world's sidecar"
    needs: ClassVar[str] = "a PNG world's sidecar needs image, size, robot.start and robot.radius"
    refused: ClassVar[dict[str, str]] = {"obstacles": "its obstacles come from the image"}
    image: Name | None = None
    simplify: Number | None = None
    name: Name | None = None
    size: Positive
    wall_height: Positive | None = None
    robot: RobotTable
    routes: Annotated[list[RouteTable], tables("routes")] = Field(default_factory=list)


ZERO_AREA = 1e-12
"""An obstacle whose area is at most this share of the workspace's has zero area (an error)."""
DEFAULT_SIMPLIFY = 0.005
"""A PNG world's default contour tolerance, as a fraction of the size (0.5 %)."""
BLACK_BELOW = 128
"""Grey levels below this are black (obstacle) in a PNG world's image."""


def embedded_world_names() -> list[str]:
    """The names of the worlds shipped inside the package, for example ``"paper"``."""
    return sorted(
        item.name.removesuffix(".toml")
        for item in _embedded_folder().iterdir()
        if item.name.endswith(".toml") and item.is_file()
    )


def load_world(spec: str | Path) -> World:
    """Load and validate a world.

    Args:
        spec: an embedded world's name (see :func:`embedded_world_names`), or the path of a
            ``.toml`` world, of a ``.toml`` sidecar naming its image with ``image = "..."``, or
            of a ``.png`` image whose sidecar ``.toml`` has the same stem.

    Returns:
        The world, its obstacles as polygons (a PNG's black regions traced by OpenCV).

    Raises:
        WorldError: the file is missing or unreadable, or describes an invalid world; the
            message names the file and the field.

    >>> world = load_world("paper")
    >>> world.name, world.size, [route.name for route in world.routes]
    ('paper', 100.0, ['loop'])
    """
    if isinstance(spec, str) and not any(c in spec for c in "./\\"):
        names = embedded_world_names()
        if spec not in names:
            close = difflib.get_close_matches(spec, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise WorldError(
                f"{spec!r} is neither an embedded world ({', '.join(names)}) nor a world "
                f"file{hint}."
            )
        folder = _embedded_folder()
        return _load_document(folder / f"{spec}.toml", f"worlds/{spec}.toml", folder, None)
    path = Path(spec)
    label = str(spec)
    if not path.is_file():
        raise WorldError(f"{label}: no such world file.")
    suffix = path.suffix.lower()
    if suffix == ".png":
        sidecar = path.with_suffix(".toml")
        if not sidecar.is_file():
            raise WorldError(
                f"{label}: a PNG world needs a sidecar {sidecar.name} beside it giving size, "
                "robot and routes."
            )
        return _load_document(sidecar, str(sidecar), path.parent, path)
    if suffix != ".toml":
        raise WorldError(f"{label}: a world file must be a .toml file or a .png with a sidecar.")
    return _load_document(path, label, path.parent, None)


def describe_world(world: World) -> str:
    """A one-line summary of ``world``: its name, size, obstacles and routes.

    >>> describe_world(load_world("paper"))  # doctest: +ELLIPSIS
    "paper: size 100, 7 obstacles, 1 route ('loop', closed, ... points), robot radius 1.5"
    """
    routes = ", ".join(
        f"{r.name!r}, {'closed' if r.closed else 'open'}, {len(r.points)} points"
        for r in world.routes
    )
    n_routes = len(world.routes)
    return (
        f"{world.name}: size {world.size:g}, {len(world.obstacles)} obstacles, "
        f"{n_routes} route{'' if n_routes == 1 else 's'}{f' ({routes})' if routes else ''}, "
        f"robot radius {world.robot.radius:g}"
    )


def _embedded_folder() -> Traversable:
    return resources.files("viewatlas") / "worlds"


def _load_document(
    file: Traversable, label: str, folder: Traversable, image: Traversable | None
) -> World:
    """Read, parse and validate a TOML world or a PNG world's sidecar."""
    try:
        if isinstance(file, Path):
            check_size(file.stat().st_size, MAX_TEXT_BYTES, label, WorldError)
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise WorldError(f"{label}: not UTF-8 text, so not a TOML world.") from None
    except OSError as exc:
        raise WorldError(f"{label}: cannot be read ({exc.strerror or exc}).") from None
    try:
        data = parse_guarded(lambda: tomllib.loads(text), label, WorldError)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{label}: not valid TOML: {exc}.") from None
    _check_counts(data, label)
    source = file if isinstance(file, Path) else None
    if image is not None or "image" in data:
        return _load_png_world(data, label, folder, image, source)
    document = _declared(WorldFile, data, label)
    obstacles = [_polygon(o.polygon) for o in document.obstacles]
    return _assemble(document, document.name, obstacles, label, source, None)


def _check_counts(data: dict[str, Any], label: str) -> None:
    """The limits of :mod:`viewatlas.core.limits` on a world file's lists, checked on the
    parsed document before anything is built from it."""
    obstacles = data.get("obstacles")
    if isinstance(obstacles, list):
        _at_most(len(obstacles), MAX_OBSTACLES, label, "obstacles", "obstacles")
        total = 0
        for i, obstacle in enumerate(obstacles):
            polygon = obstacle.get("polygon") if isinstance(obstacle, dict) else None
            if isinstance(polygon, list):
                where = f"obstacles[{i}].polygon"
                _at_most(len(polygon), MAX_POLYGON_VERTICES, label, where, "vertices")
                total += len(polygon)
        _at_most(total, MAX_WORLD_VERTICES, label, "the obstacles", "vertices in all")
    routes = data.get("routes")
    if isinstance(routes, list):
        _at_most(len(routes), MAX_ROUTES, label, "routes", "routes")
        for j, route in enumerate(routes):
            points = route.get("points") if isinstance(route, dict) else None
            if isinstance(points, list):
                _at_most(len(points), MAX_ROUTE_POINTS, label, f"routes[{j}].points", "points")


def _at_most(count: int, limit: int, label: str, where: str, things: str) -> None:
    if count > limit:
        raise WorldError(f"{label}: {where} has {count} {things}; the limit is {limit}.")


def _declared(model: type[_T], data: object, label: str) -> _T:
    """``data`` validated against ``model``, or a WorldError naming the first problem."""
    document, problem = first_problem(model, data)
    if problem is not None:
        raise WorldError(f"{label}: {problem}")
    assert isinstance(document, model)
    return document


def _polygon(points: Sequence[tuple[float, float]] | NDArray[np.float64]) -> NDArray[np.float64]:
    """The vertices as a read-only contiguous ``(n, 2)`` float64 array."""
    polygon = np.array(points, dtype=np.float64).reshape(-1, 2)
    polygon.flags.writeable = False
    return polygon


def _assemble(
    document: WorldFile | SidecarFile,
    name: str,
    obstacles: list[NDArray[np.float64]],
    label: str,
    source: Path | None,
    obstacle_labels: list[str] | None,
) -> World:
    """Build the world from the validated document and validate its geometry."""
    seen: dict[str, int] = {}
    for j, route in enumerate(document.routes):
        if route.name in seen:
            raise WorldError(
                f"{label}: routes[{j}].name {route.name!r} repeats "
                f"routes[{seen[route.name]}].name; route names must be unique."
            )
        seen[route.name] = j
    robot = document.robot
    world = World(
        name=name,
        size=document.size,
        robot=Robot(Pose.from_degrees(*robot.start), robot.radius),
        obstacles=tuple(obstacles),
        routes=tuple(Route(r.name, tuple(r.points), r.closed) for r in document.routes),
        wall_height=document.wall_height or 0.0,
        source=source,
    )
    _validate(world, label, obstacle_labels)
    return world


def _load_png_world(
    data: dict[str, Any],
    label: str,
    folder: Traversable,
    image: Traversable | None,
    source: Path | None,
) -> World:
    """A PNG world: obstacles from the image's black regions, the rest from the sidecar."""
    document = _declared(SidecarFile, data, label)
    if document.image is not None:
        image_name = document.image
        if image is not None and Path(image_name).name != image.name:
            raise WorldError(
                f"{label}: image names {image_name!r}, but the world was loaded from "
                f"{image.name!r}."
            )
    elif image is not None:
        image_name = image.name
    else:  # pragma: no cover - _load_document only comes here with an image or the key
        raise WorldError(f"{label}: image is missing.")
    image_file = image if image is not None else _beside(folder, image_name)
    if not image_file.is_file():
        raise WorldError(f"{label}: image {image_name!r} does not exist.")
    if isinstance(image_file, Path):
        check_size(image_file.stat().st_size, MAX_TEXT_BYTES, f"{label}: image", WorldError)
    content = image_file.read_bytes()
    _check_png_header(content, f"{label}: image {image_name!r}")
    raw = np.frombuffer(content, dtype=np.uint8)
    try:
        grey = cv2.imdecode(raw, cv2.IMREAD_GRAYSCALE) if raw.size else None
    except cv2.error:
        grey = None
    if grey is None:
        raise WorldError(f"{label}: image {image_name!r} is not a readable image.")
    size = document.size
    simplify = DEFAULT_SIMPLIFY * size if document.simplify is None else document.simplify
    if simplify < 0.0:
        raise WorldError(f"{label}: simplify is {simplify:g}; it must be 0 or more.")
    name = Path(label).stem if document.name is None else document.name
    where = f"{label}: image {image_name!r}"
    obstacles = obstacles_from_image(grey, size, simplify=simplify, where=where)
    labels = [f"obstacles[{i}] (a contour of {image_name})" for i in range(len(obstacles))]
    return _assemble(document, name, obstacles, label, source, labels)


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_png_header(content: bytes, where: str) -> None:
    """A PNG world's image must be a PNG whose header's width and height are within
    :data:`~viewatlas.core.limits.MAX_IMAGE_SIDE` and
    :data:`~viewatlas.core.limits.MAX_IMAGE_PIXELS`: checked before it is decoded."""
    if not content.startswith(_PNG_SIGNATURE) or content[12:16] != b"IHDR":
        raise WorldError(f"{where} is not a readable image: a PNG world's image is a PNG.")
    width = int.from_bytes(content[16:20], "big")
    height = int.from_bytes(content[20:24], "big")
    if max(width, height) > MAX_IMAGE_SIDE or width * height > MAX_IMAGE_PIXELS:
        raise WorldError(
            f"{where} is {width} x {height} pixels; the limit is {MAX_IMAGE_SIDE} pixels a "
            f"side and {MAX_IMAGE_PIXELS} pixels in all."
        )


def _beside(folder: Traversable, name: str) -> Traversable:
    """``name`` relative to ``folder`` (an absolute path stays as it is)."""
    path = Path(name)
    if path.is_absolute():
        return path
    item = folder
    for part in path.parts:
        item = item / part
    return item


# --------------------------------------------------------------------------------- PNG worlds


def obstacles_from_image(
    grey: NDArray[Any],
    size: float,
    *,
    simplify: float | None = None,
    where: str = "image",
) -> list[NDArray[np.float64]]:
    """Trace the black regions of a square image as obstacle polygons in world units.

    The image's width maps to ``size`` and its rows are flipped so that world ``y`` points up;
    pixel ``(col, row)`` has its centre at ``((col + 0.5) s, size - (row + 0.5) s)`` with
    ``s = size / width``. Each outer contour (``cv2.RETR_EXTERNAL``) is simplified with
    ``cv2.approxPolyDP`` to within ``simplify`` world units (halved until the polygon is simple)
    and oriented counter-clockwise. Fully black rows and columns at the image's border are an
    outer frame and dropped, since the workspace walls already exist; a black region touching
    the border is kept, its border vertices snapped onto the wall. Specks of at most 2 x 2
    pixels are dropped as noise.

    Args:
        grey: the image as 8-bit grey levels; below 128 is black.
        size: the workspace size the image's width maps to.
        simplify: the contour tolerance in world units; 0.5 % of ``size`` when ``None``.
        where: how error messages name the image.

    Returns:
        The obstacle polygons as read-only ``(n, 2)`` arrays.

    Raises:
        WorldError: the image is not square, has no white pixel, or has an outer frame that is
            not made of full rows and columns (its inside could not be traced).
    """
    height, width = grey.shape[:2]
    if height != width:
        raise WorldError(f"{where} is {width} x {height} pixels; a PNG world must be square.")
    black = (grey < BLACK_BELOW).astype(np.uint8)
    if black.all():
        raise WorldError(f"{where} has no white (free) pixel.")
    top, bottom, left, right = _frame_widths(black)
    inner = black[top : height - bottom, left : width - right].copy()
    black[:top] = 0
    black[height - bottom :] = 0
    black[:, :left] = 0
    black[:, width - right :] = 0
    scale = size / width
    eps = DEFAULT_SIMPLIFY * size if simplify is None else simplify
    contours, _ = cv2.findContours(black, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    kept = [c for c in contours if max(cv2.boundingRect(c)[2:]) > 2]
    if len(kept) > MAX_OBSTACLES:
        raise WorldError(
            f"{where} has {len(kept)} black regions; the limit is {MAX_OBSTACLES} obstacles."
        )
    polygons: list[NDArray[np.float64]] = []
    for contour in contours:
        x, y, w, h = cv2.boundingRect(contour)
        if x == 0 and y == 0 and w == width and h == height:
            raise WorldError(
                f"{where} has a black outer frame that is not made of full rows and columns, so "
                "the obstacles inside it cannot be traced; remove the frame (the workspace walls "
                "already exist)."
            )
        if w <= 2 and h <= 2:
            continue
        pixels = contour.reshape(-1, 2)
        xs = (pixels[:, 0] + 0.5) * scale
        ys = size - (pixels[:, 1] + 0.5) * scale
        xs = np.where(
            pixels[:, 0] <= left, 0.0, np.where(pixels[:, 0] >= width - 1 - right, size, xs)
        )
        ys = np.where(
            pixels[:, 1] <= top, size, np.where(pixels[:, 1] >= height - 1 - bottom, 0.0, ys)
        )
        outline = _simple_outline(np.column_stack([xs, ys]), eps, scale)
        polygon = np.clip(outline, 0.0, size)
        if signed_area(polygon) < 0.0:
            polygon = polygon[::-1]
        polygons.append(_polygon(polygon))
    _check_frame_gaps(inner, where)
    return polygons


FRAME_GAP_SHARE = 0.9
"""A border line of a PNG world's image that is black over at least this share of its length,
but not all of it, is a frame with a gap (an error), not an obstacle against the wall."""


def _check_frame_gaps(inner: NDArray[Any], where: str) -> None:
    """Raise when a border line of ``inner`` (the black pixels inside the full frame rows and
    columns) is nearly all black."""
    if inner.size == 0:
        return
    sides = {
        "top": inner[0],
        "bottom": inner[-1],
        "left": inner[:, 0],
        "right": inner[:, -1],
    }
    for side, line in sides.items():
        share = float(line.mean())
        if FRAME_GAP_SHARE <= share < 1.0:
            raise WorldError(
                f"{where} has a black frame with a gap on its {side} side ({share:.0%} of the "
                "border line is black), which cannot be told from the obstacles inside it; "
                "close the gap or remove the frame (the workspace walls already exist)."
            )


def _frame_widths(black: NDArray[Any]) -> tuple[int, int, int, int]:
    """How many fully black rows and columns the image has at its top, bottom, left, right."""
    rows: NDArray[np.bool_] = np.asarray(black.all(axis=1))
    cols: NDArray[np.bool_] = np.asarray(black.all(axis=0))
    return (
        int(np.argmin(rows)),
        int(np.argmin(rows[::-1])),
        int(np.argmin(cols)),
        int(np.argmin(cols[::-1])),
    )


def _simple_outline(points: NDArray[np.float64], eps: float, pixel: float) -> NDArray[np.float64]:
    """A traced contour simplified to within ``eps``, as a simple polygon of 3+ vertices.

    ``points`` and ``eps`` are in world units, ``pixel`` is one pixel's width. The tolerance
    is halved until the simplified polygon is simple; below a quarter pixel the traced contour
    itself is used.
    """
    curve = points.astype(np.float32).reshape(-1, 1, 2)
    while eps >= 0.25 * pixel:
        approx = cv2.approxPolyDP(curve, eps, True).reshape(-1, 2).astype(np.float64)
        if len(approx) >= 3 and crossing_edges(approx) is None:
            return approx
        eps *= 0.5
    if len(points) >= 3:
        return points
    # A straight line one pixel wide: the thin rectangle of its pixels.
    (cx, cy), (rw, rh), angle = cv2.minAreaRect(curve)
    box = cv2.boxPoints(((cx, cy), (max(rw, pixel), max(rh, pixel)), angle))
    return np.asarray(box, dtype=np.float64)


# --------------------------------------------------------------------------------- validation


def validate_world(world: World, where: str = "world") -> None:
    """Check the geometry of a world built in code, as :func:`load_world` checks a file's.

    Args:
        world: the world to check.
        where: how the messages name the world (a file name, for example).

    Raises:
        WorldError: a polygon has fewer than 3 vertices or crosses itself, an obstacle leaves
            the workspace, the robot's start or a route point is inside an obstacle or closer
            than the robot's radius to an edge, a route segment passes closer than the radius
            to an obstacle, or two routes share a name.
    """
    _validate(world, where, None)


def _validate(world: World, label: str, obstacle_labels: list[str] | None) -> None:
    size = world.size
    radius = world.robot.radius
    if not (math.isfinite(size) and size > 0.0):
        raise WorldError(f"{label}: size is {size:g}; it must be greater than 0.")
    if not MIN_WORLD_SIZE <= size <= MAX_WORLD_SIZE:
        raise WorldError(
            f"{label}: size is {size:g}; it must be from {MIN_WORLD_SIZE:g} to {MAX_WORLD_SIZE:g}."
        )
    if not (math.isfinite(radius) and 0.0 < radius < 0.5 * size):
        raise WorldError(
            f"{label}: robot.radius is {radius:g}; it must be greater than 0 and less than half "
            f"the size {size:g}."
        )
    names = obstacle_labels or [f"obstacles[{i}]" for i in range(len(world.obstacles))]
    traced = obstacle_labels is not None  # a PNG's traced contours may be one pixel wide
    for name, polygon in zip(names, world.obstacles, strict=True):
        _check_polygon(polygon, size, label, name, outline=not traced)
    start = world.robot.start
    _check_point((start.x, start.y), world, label, "robot.start", names)
    seen: dict[str, int] = {}
    for j, route in enumerate(world.routes):
        field = f"routes[{j}]"
        if route.name in seen:
            raise WorldError(
                f"{label}: {field}.name {route.name!r} repeats routes[{seen[route.name]}].name; "
                "route names must be unique."
            )
        seen[route.name] = j
        _check_route(route, world, label, field, names)


def _check_polygon(
    polygon: NDArray[np.float64], size: float, label: str, name: str, *, outline: bool = True
) -> None:
    if polygon.ndim != 2 or polygon.shape[1] != 2:
        raise WorldError(
            f"{label}: {name}.polygon has shape {polygon.shape}; it must be (n, 2) vertices."
        )
    n = len(polygon)
    if n < 3:
        raise WorldError(f"{label}: {name}.polygon has {n} vertices; a polygon needs at least 3.")
    outside = np.flatnonzero(((polygon < 0.0) | (polygon > size)).any(axis=1))
    if outside.size:
        k = int(outside[0])
        x, y = polygon[k]
        raise WorldError(
            f"{label}: {name}.polygon vertex {k} ({x:g}, {y:g}) is outside the workspace "
            f"[0, {size:g}] x [0, {size:g}]."
        )
    crossing = crossing_edges(polygon)
    if crossing is not None:
        a, b = crossing
        raise WorldError(
            f"{label}: {name}.polygon is self-intersecting: its edges {a} and {b} cross; an "
            "obstacle must be a simple polygon."
        )
    if not outline:
        return
    area = abs(signed_area(polygon))
    if not area > ZERO_AREA * size * size:
        raise WorldError(
            f"{label}: {name}.polygon has zero area ({area:.3g}); an obstacle must enclose "
            "some of the workspace."
        )
    retraced = retraced_edges(polygon)
    if retraced is not None:
        a, b = retraced
        raise WorldError(
            f"{label}: {name}.polygon goes back over itself along its edges {a} and {b}; an "
            "obstacle must be a simple polygon."
        )


def _check_point(
    point: tuple[float, float], world: World, label: str, field: str, names: list[str]
) -> None:
    """A robot position must be inside the workspace and the radius clear of every edge."""
    x, y = point
    size = world.size
    radius = world.robot.radius
    wall = min(x, y, size - x, size - y)
    if wall <= 0.0:
        raise WorldError(
            f"{label}: {field} ({x:g}, {y:g}) is outside the workspace [0, {size:g}] x "
            f"[0, {size:g}]."
        )
    if wall < radius:
        raise WorldError(
            f"{label}: {field} ({x:g}, {y:g}) is {wall:.3g} from a wall, closer than "
            f"robot.radius {radius:g}."
        )
    for name, polygon in zip(names, world.obstacles, strict=True):
        signed = polygon_distance(polygon, (x, y))
        if signed >= 0.0:
            raise WorldError(f"{label}: {field} ({x:g}, {y:g}) is inside {name}.")
        if -signed < radius:
            raise WorldError(
                f"{label}: {field} ({x:g}, {y:g}) is {-signed:.3g} from {name}, closer than "
                f"robot.radius {radius:g}."
            )


def _check_route(route: Route, world: World, label: str, field: str, names: list[str]) -> None:
    points = np.array(route.points, dtype=np.float64).reshape(-1, 2)
    least = 3 if route.closed else 2
    if len(points) < least:
        kind = "a closed" if route.closed else "an open"
        raise WorldError(
            f"{label}: {field}.points of route {route.name!r} has {len(points)} points; "
            f"{kind} route needs at least {least}."
        )
    for k, point in enumerate(points):
        _check_point(
            (float(point[0]), float(point[1])), world, label, f"{field}.points[{k}]", names
        )
    ends = np.roll(points, -1, axis=0)
    count = len(points) if route.closed else len(points) - 1
    starts, ends = points[:count], ends[:count]
    repeated = np.flatnonzero(np.all(starts == ends, axis=1))
    if repeated.size:
        k = int(repeated[0])
        raise WorldError(
            f"{label}: {field}.points[{(k + 1) % len(points)}] of route {route.name!r} repeats "
            f"points[{k}]; consecutive leading points must differ."
        )
    if not world.obstacles:
        return
    edges, owner = _obstacle_edges(world)
    nearest = np.empty(count, dtype=np.intp)
    gap = np.empty(count, dtype=np.float64)
    rows = max(1, PAIRS_PER_CHUNK // len(edges))  # bounded memory for long routes
    for first in range(0, count, rows):
        chunk = slice(first, min(first + rows, count))
        distance = segment_distances(starts[chunk], ends[chunk], edges[:, 0:2], edges[:, 2:4])
        nearest[chunk] = distance.argmin(axis=1)
        gap[chunk] = distance.min(axis=1)
    radius = world.robot.radius
    too_close = np.flatnonzero(gap < radius)
    if too_close.size:
        s = int(too_close[0])
        name = names[int(owner[nearest[s]])]
        how = (
            f"crosses {name}"
            if gap[s] == 0.0
            else f"passes {gap[s]:.3g} from {name}, closer than robot.radius {radius:g}"
        )
        raise WorldError(
            f"{label}: {field} ({route.name!r}) segment {s}, from points[{s}] to "
            f"points[{(s + 1) % len(points)}], {how}, so the loop driver would hit it."
        )


def route_clearance(world: World, route: Route) -> NDArray[np.float64]:
    """The distance from each straight segment of ``route`` to the nearest wall or obstacle edge.

    Segment ``i`` runs from leading point ``i`` to point ``i + 1`` (a closed route's last
    segment returns to point 0).

    >>> world = load_world("paper")
    >>> bool(route_clearance(world, world.route("loop")).min() >= 3 * world.robot.radius)
    True
    """
    points = np.array(route.points, dtype=np.float64).reshape(-1, 2)
    count = len(points) if route.closed else len(points) - 1
    ends = np.roll(points, -1, axis=0)
    seg = world.segments()
    distance = segment_distances(points[:count], ends[:count], seg[:, 0:2], seg[:, 2:4])
    result: NDArray[np.float64] = distance.min(axis=1)
    return result


def _obstacle_edges(world: World) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Every obstacle edge as ``[x0, y0, x1, y1]`` and the index of the obstacle it belongs to."""
    edges = np.vstack([np.hstack([p, np.roll(p, -1, axis=0)]) for p in world.obstacles])
    owner = np.concatenate(
        [np.full(len(p), i, dtype=np.intp) for i, p in enumerate(world.obstacles)]
    )
    return edges, owner


# --------------------------------------------------------------------------------- geometry


def _cross(
    o: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The z component of ``(a - o) x (b - o)``, broadcast over leading axes."""
    result: NDArray[np.float64] = (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (
        a[..., 1] - o[..., 1]
    ) * (b[..., 0] - o[..., 0])
    return result


PAIRS_PER_CHUNK = 1 << 20
"""How many pairs of edges (or of segments) one vectorised test holds at most, so that a large
polygon or route is tested in bounded memory."""


def _edge_pairs(
    a: NDArray[np.float64], b: NDArray[np.float64]
) -> Iterator[tuple[NDArray[np.intp], NDArray[np.intp]]]:
    """The pairs ``i < j`` of non-adjacent edges ``a[k]-b[k]`` of a closed ring whose bounding
    boxes overlap, in chunks of at most :data:`PAIRS_PER_CHUNK` (a sweep over the boxes sorted
    by their least ``x``, so a polygon of many small edges costs about ``n log n``)."""
    n = len(a)
    low = np.minimum(a, b)
    high = np.maximum(a, b)
    start = np.arange(1, n + 1)
    sweeps = []
    for axis in (0, 1):  # sweep along the axis where fewer boxes overlap
        order = np.argsort(low[:, axis], kind="stable")
        end = np.searchsorted(low[order, axis], high[order, axis], side="right")
        counts = np.maximum(end - start, 0)
        sweeps.append((int(counts.sum()), axis, order, counts))
    _, axis, order, counts = min(sweeps, key=lambda sweep: sweep[0])
    other = 1 - axis
    cumulative = np.cumsum(counts)
    first = 0
    while first < n:
        base = cumulative[first - 1] if first else 0
        last = int(np.searchsorted(cumulative, base + PAIRS_PER_CHUNK, side="right"))
        last = max(last, first + 1)
        rows = np.arange(first, min(last, n))
        total = int(counts[rows].sum())
        first = int(rows[-1]) + 1
        if total == 0:
            continue
        p = np.repeat(rows, counts[rows])
        offsets = np.arange(total) - np.repeat(np.cumsum(counts[rows]) - counts[rows], counts[rows])
        q = start[p] + offsets
        i, j = order[p], order[q]
        i, j = np.minimum(i, j), np.maximum(i, j)
        keep = (
            (j - i > 1)
            & ~((i == 0) & (j == n - 1))
            & (low[i, other] <= high[j, other])
            & (low[j, other] <= high[i, other])
        )
        if keep.any():
            yield i[keep], j[keep]


def crossing_edges(polygon: NDArray[np.float64]) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges that properly cross, or ``None`` for a simple one.

    Edge ``i`` runs from vertex ``i`` to vertex ``i + 1``; "first" is the least ``(i, j)`` of
    the first chunk of pairs that has one (the least of all for a polygon of one chunk). Only
    pairs whose bounding boxes overlap are tested, in chunks (:func:`_edge_pairs`).
    """
    n = len(polygon)
    if n < 4:
        return None
    a = np.asarray(polygon, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    for i, j in _edge_pairs(a, b):
        d1 = _cross(a[i], b[i], a[j])
        d2 = _cross(a[i], b[i], b[j])
        d3 = _cross(a[j], b[j], a[i])
        d4 = _cross(a[j], b[j], b[i])
        proper = np.flatnonzero((d1 * d2 < 0.0) & (d3 * d4 < 0.0))
        if proper.size:
            k = proper[np.lexsort((j[proper], i[proper]))[0]]
            return int(i[k]), int(j[k])
    return None


def retraced_edges(polygon: NDArray[np.float64]) -> tuple[int, int] | None:
    """The first pair of edges along which the ring goes back over itself, or ``None``.

    That is two consecutive edges that turn back by half a turn (a spike), or two non-adjacent
    edges that lie on one line and overlap over a length: an outline of zero width there, which
    the crossing test (:func:`crossing_edges`) does not see.
    """
    n = len(polygon)
    if n < 3:
        return None
    a = np.asarray(polygon, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    edge = b - a
    after = np.roll(edge, -1, axis=0)
    turn = edge[:, 0] * after[:, 1] - edge[:, 1] * after[:, 0]
    dot = np.einsum("ij,ij->i", edge, after)
    spikes = np.flatnonzero((turn == 0.0) & (dot < 0.0))
    best: tuple[int, int] | None = None
    if spikes.size:
        k = int(spikes[0])
        best = (k, (k + 1) % n) if k + 1 < n else (0, k)
    if n < 4:
        return best
    for i, j in _edge_pairs(a, b):
        collinear = (_cross(a[i], b[i], a[j]) == 0.0) & (_cross(a[i], b[i], b[j]) == 0.0)
        if not collinear.any():
            continue
        i, j = i[collinear], j[collinear]
        d = edge[i]
        length2 = np.einsum("ij,ij->i", d, d)
        t0 = np.einsum("ij,ij->i", a[j] - a[i], d)
        t1 = np.einsum("ij,ij->i", b[j] - a[i], d)
        overlap = np.minimum(np.maximum(t0, t1), length2) - np.maximum(np.minimum(t0, t1), 0.0)
        hits = np.flatnonzero((length2 > 0.0) & (overlap > 0.0))
        if hits.size:
            k = hits[np.lexsort((j[hits], i[hits]))[0]]
            found = (int(i[k]), int(j[k]))
            return found if best is None else min(best, found)
    return best


def _point_segment_distance(
    p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance from points ``p`` to segments ``a``-``b``, broadcast over leading axes."""
    d = b - a
    length2 = np.einsum("...i,...i->...", d, d)
    w = p - a
    t = np.clip(np.einsum("...i,...i->...", w, d) / np.where(length2 > 0.0, length2, 1.0), 0, 1)
    closest = a + t[..., None] * d
    result: NDArray[np.float64] = np.linalg.norm(p - closest, axis=-1)
    return result


def segment_distances(
    a1: NDArray[np.float64],
    b1: NDArray[np.float64],
    a2: NDArray[np.float64],
    b2: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The ``(m, k)`` distances between ``m`` segments ``a1-b1`` and ``k`` segments ``a2-b2``.

    All pairs at once: 0 where two segments cross, else the least of the four end-point to
    segment distances.

    Args:
        a1: ``(m, 2)`` first ends of the first set.
        b1: ``(m, 2)`` second ends of the first set.
        a2: ``(k, 2)`` first ends of the second set.
        b2: ``(k, 2)`` second ends of the second set.

    >>> a1, b1 = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    >>> a2, b2 = np.array([[0.5, 2.0], [0.5, -1.0]]), np.array([[3.0, 2.0], [0.5, 1.0]])
    >>> segment_distances(a1, b1, a2, b2)
    array([[2., 0.]])
    """
    p1, q1 = a1[:, None, :], b1[:, None, :]
    p2, q2 = a2[None, :, :], b2[None, :, :]
    p1, q1, p2, q2 = np.broadcast_arrays(p1, q1, p2, q2)
    ends = np.minimum.reduce(
        [
            _point_segment_distance(p1, p2, q2),
            _point_segment_distance(q1, p2, q2),
            _point_segment_distance(p2, p1, q1),
            _point_segment_distance(q2, p1, q1),
        ]
    )
    d1 = _cross(p1, q1, p2)
    d2 = _cross(p1, q1, q2)
    d3 = _cross(p2, q2, p1)
    d4 = _cross(p2, q2, q1)
    crossing = (d1 * d2 < 0.0) & (d3 * d4 < 0.0)
    result: NDArray[np.float64] = np.where(crossing, 0.0, ends)
    return result
