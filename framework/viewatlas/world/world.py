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
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from viewatlas.core.errors import WorldError
from viewatlas.core.geometry import polygon_distance, signed_area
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

WORLD_KEYS = ("name", "size", "wall_height", "robot", "obstacles", "routes")
"""The top-level keys of a TOML world."""
SIDECAR_KEYS = ("image", "simplify", "name", "size", "wall_height", "robot", "routes")
"""The top-level keys of a PNG world's TOML sidecar."""
ROBOT_KEYS = ("start", "radius")
OBSTACLE_KEYS = ("polygon",)
ROUTE_KEYS = ("name", "points", "closed")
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
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise WorldError(f"{label}: not UTF-8 text, so not a TOML world.") from None
    except OSError as exc:
        raise WorldError(f"{label}: cannot be read ({exc.strerror or exc}).") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{label}: not valid TOML: {exc}.") from None
    source = file if isinstance(file, Path) else None
    if image is not None or "image" in data:
        return _load_png_world(data, label, folder, image, source)
    _check_keys(data, WORLD_KEYS, label, "", "a world file")
    name = _string(_require(data, "name", label), label, "name")
    obstacles = _parse_obstacles(data.get("obstacles", []), label)
    return _assemble(data, name, obstacles, label, source, None)


def _assemble(
    data: dict[str, Any],
    name: str,
    obstacles: list[NDArray[np.float64]],
    label: str,
    source: Path | None,
    obstacle_labels: list[str] | None,
) -> World:
    """Build the world from the parsed fields and validate its geometry."""
    size = _positive(_require(data, "size", label), label, "size")
    wall_height = (
        _positive(data["wall_height"], label, "wall_height") if "wall_height" in data else 0.0
    )
    robot = _parse_robot(_require(data, "robot", label), label)
    routes = _parse_routes(data.get("routes", []), label)
    world = World(
        name=name,
        size=size,
        robot=robot,
        obstacles=tuple(obstacles),
        routes=routes,
        wall_height=wall_height,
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
    _check_keys(data, SIDECAR_KEYS, label, "", "a PNG world's sidecar")
    if "image" in data:
        image_name = _string(data["image"], label, "image")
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
    raw = np.frombuffer(image_file.read_bytes(), dtype=np.uint8)
    grey = cv2.imdecode(raw, cv2.IMREAD_GRAYSCALE) if raw.size else None
    if grey is None:
        raise WorldError(f"{label}: image {image_name!r} is not a readable image.")
    size = _positive(_require(data, "size", label), label, "size")
    simplify = (
        _number(data["simplify"], label, "simplify")
        if "simplify" in data
        else DEFAULT_SIMPLIFY * size
    )
    if simplify < 0.0:
        raise WorldError(f"{label}: simplify is {simplify:g}; it must be 0 or more.")
    default_name = Path(label).stem
    name = _string(data["name"], label, "name") if "name" in data else default_name
    where = f"{label}: image {image_name!r}"
    obstacles = obstacles_from_image(grey, size, simplify=simplify, where=where)
    labels = [f"obstacles[{i}] (a contour of {image_name})" for i in range(len(obstacles))]
    return _assemble(data, name, obstacles, label, source, labels)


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
    black[:top] = 0
    black[height - bottom :] = 0
    black[:, :left] = 0
    black[:, width - right :] = 0
    scale = size / width
    eps = DEFAULT_SIMPLIFY * size if simplify is None else simplify
    contours, _ = cv2.findContours(black, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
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
        polygons.append(_read_only(np.ascontiguousarray(polygon)))
    return polygons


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
        if len(approx) >= 3 and _crossing_edges(approx) is None:
            return approx
        eps *= 0.5
    if len(points) >= 3:
        return points
    # A straight line one pixel wide: the thin rectangle of its pixels.
    (cx, cy), (rw, rh), angle = cv2.minAreaRect(curve)
    box = cv2.boxPoints(((cx, cy), (max(rw, pixel), max(rh, pixel)), angle))
    return np.asarray(box, dtype=np.float64)


# --------------------------------------------------------------------------------- parsing


def _kind(value: object) -> str:
    """The TOML type of ``value``, with its article, for messages."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"


def _check_keys(
    table: dict[str, Any], allowed: tuple[str, ...], label: str, prefix: str, what: str
) -> None:
    for key in table:
        if key == "obstacles" and "image" in allowed:
            raise WorldError(
                f"{label}: obstacles is not allowed in {what}; its obstacles come from the image."
            )
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"it takes {', '.join(allowed)}."
            raise WorldError(f"{label}: unknown key {prefix + key!r} in {what}; {hint}")


def _require(table: dict[str, Any], key: str, label: str, prefix: str = "") -> Any:
    if key not in table:
        needs = (
            "a PNG world's sidecar needs image, size, robot.start and robot.radius"
            if "image" in table
            else "a world needs name, size, robot.start and robot.radius"
        )
        raise WorldError(f"{label}: {prefix}{key} is missing; {needs}.")
    return table[key]


def _string(value: object, label: str, field: str) -> str:
    if not isinstance(value, str):
        raise WorldError(f"{label}: {field} must be a string, not {_kind(value)}.")
    if not value.strip():
        raise WorldError(f"{label}: {field} is empty; it must be a non-empty string.")
    return value


def _number(value: object, label: str, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise WorldError(f"{label}: {field} must be a number, not {_kind(value)}.")
    number = float(value)
    if not math.isfinite(number):
        raise WorldError(f"{label}: {field} is {number}; it must be a finite number.")
    return number


def _positive(value: object, label: str, field: str) -> float:
    number = _number(value, label, field)
    if number <= 0.0:
        raise WorldError(f"{label}: {field} is {number:g}; it must be greater than 0.")
    return number


def _table(value: object, label: str, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise WorldError(f"{label}: {field} must be a table, not {_kind(value)}.")
    return value


def _tables(value: object, label: str, field: str) -> list[dict[str, Any]]:
    if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
        raise WorldError(
            f"{label}: {field} must be an array of tables (write each as [[{field}]]), "
            f"not {_kind(value)}."
        )
    return value


def _numbers(value: object, count: int, label: str, field: str, shape: str) -> list[float]:
    if not isinstance(value, list) or len(value) != count:
        got = f"{len(value)} items" if isinstance(value, list) else _kind(value)
        raise WorldError(f"{label}: {field} must be an array {shape}, not {got}.")
    return [_number(item, label, f"{field}[{i}]") for i, item in enumerate(value)]


def _point_list(value: object, label: str, field: str) -> NDArray[np.float64]:
    if not isinstance(value, list):
        raise WorldError(f"{label}: {field} must be an array of [x, y] points, not {_kind(value)}.")
    points = [_numbers(item, 2, label, f"{field}[{i}]", "[x, y]") for i, item in enumerate(value)]
    return np.array(points, dtype=np.float64).reshape(-1, 2)


def _parse_robot(value: object, label: str) -> Robot:
    robot = _table(value, label, "robot")
    _check_keys(robot, ROBOT_KEYS, label, "robot.", "the robot table")
    start = _numbers(
        _require(robot, "start", label, "robot."), 3, label, "robot.start", "[x, y, heading_deg]"
    )
    radius = _positive(_require(robot, "radius", label, "robot."), label, "robot.radius")
    return Robot(Pose.from_degrees(*start), radius)


def _parse_obstacles(value: object, label: str) -> list[NDArray[np.float64]]:
    polygons = []
    for i, table in enumerate(_tables(value, label, "obstacles")):
        field = f"obstacles[{i}]"
        _check_keys(table, OBSTACLE_KEYS, label, f"{field}.", f"{field}")
        if "polygon" not in table:
            raise WorldError(f"{label}: {field}.polygon is missing; an obstacle is a polygon.")
        polygon = _point_list(table["polygon"], label, f"{field}.polygon")
        polygons.append(_read_only(polygon))
    return polygons


def _parse_routes(value: object, label: str) -> tuple[Route, ...]:
    routes: list[Route] = []
    seen: dict[str, int] = {}
    for j, table in enumerate(_tables(value, label, "routes")):
        field = f"routes[{j}]"
        _check_keys(table, ROUTE_KEYS, label, f"{field}.", field)
        for key in ("name", "points"):
            if key not in table:
                raise WorldError(
                    f"{label}: {field}.{key} is missing; a route needs name and points."
                )
        name = _string(table["name"], label, f"{field}.name")
        if name in seen:
            raise WorldError(
                f"{label}: {field}.name {name!r} repeats routes[{seen[name]}].name; route names "
                "must be unique."
            )
        seen[name] = j
        closed = table.get("closed", True)
        if not isinstance(closed, bool):
            raise WorldError(f"{label}: {field}.closed must be true or false, not {_kind(closed)}.")
        points = _point_list(table["points"], label, f"{field}.points")
        routes.append(Route(name, tuple((float(x), float(y)) for x, y in points), closed))
    return tuple(routes)


def _read_only(array: NDArray[np.float64]) -> NDArray[np.float64]:
    array.flags.writeable = False
    return array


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
    if not (math.isfinite(radius) and 0.0 < radius < 0.5 * size):
        raise WorldError(
            f"{label}: robot.radius is {radius:g}; it must be greater than 0 and less than half "
            f"the size {size:g}."
        )
    names = obstacle_labels or [f"obstacles[{i}]" for i in range(len(world.obstacles))]
    for name, polygon in zip(names, world.obstacles, strict=True):
        _check_polygon(polygon, size, label, name)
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


def _check_polygon(polygon: NDArray[np.float64], size: float, label: str, name: str) -> None:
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
    crossing = _crossing_edges(polygon)
    if crossing is not None:
        a, b = crossing
        raise WorldError(
            f"{label}: {name}.polygon is self-intersecting: its edges {a} and {b} cross; an "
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
    distance = segment_distances(starts, ends, edges[:, 0:2], edges[:, 2:4])
    nearest = distance.argmin(axis=1)
    gap = distance[np.arange(count), nearest]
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


def _crossing_edges(polygon: NDArray[np.float64]) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges that properly cross, or ``None`` for a simple one.

    Edge ``i`` runs from vertex ``i`` to vertex ``i + 1``. Every pair is tested at once.
    """
    n = len(polygon)
    if n < 4:
        return None
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]
    d1 = _cross(a[i], b[i], a[j])
    d2 = _cross(a[i], b[i], b[j])
    d3 = _cross(a[j], b[j], a[i])
    d4 = _cross(a[j], b[j], b[i])
    proper = np.flatnonzero((d1 * d2 < 0.0) & (d3 * d4 < 0.0))
    if proper.size == 0:
        return None
    k = int(proper[0])
    return int(i[k]), int(j[k])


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
