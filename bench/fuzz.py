"""Fuzz every kind of input viewatlas reads, and count how each case ends.

Six families of inputs, each made by hypothesis strategies that mutate valid files:

- ``worlds``: the shipped TOML worlds and the PNG world ``blobs`` (its sidecar and its image),
  loaded and checked as ``viewatlas world check FILE`` does;
- ``configs``: config files (the default config, with plugin tables and other selections),
  loaded and run as a short ``viewatlas learn``;
- ``set``: ``--set KEY=VALUE`` overrides, the same short run;
- ``models``: a small learnt ``model.json``, read by ``viewatlas atlas --json``,
  ``region auto`` (which writes the file when it succeeds) and ``navigate --trials 1``;
- ``logs``: CARMEN logs (``FLASER`` and ``ROBOTLASER1``), read, trained on and learnt from as
  ``viewatlas replay`` does;
- ``bags``: ROS 2 bags written with mutated messages, and with corrupted bytes.

A case is **accepted** (the command succeeds), **clean** (a ``UserError``: one sentence, exit
status 2) or **unclean** (any other exception: a traceback). A failing case must also leave its
input files as they were (their hashes before and after); one that changes them is unclean.
The short runs clamp only the work of valid input (training pairs, steps), after the config was
checked with the values the case gave.

``tests/unit/test_fuzz.py`` runs a small fixed-seed corpus of each family in the test suite.
This script runs a longer one on demand, each case in a worker process whose address space is
limited (``RLIMIT_AS``: what the worker holds after its imports plus 2 GiB) and that gets
``--timeout`` seconds per case: a case past it is a **hang** (the worker is killed and a new one
started), one that runs out of memory is **over 2 GiB**, and a worker that dies is a **crash**.

Usage::

    .venv/bin/python bench/fuzz.py [--cases N] [--seed S] [--families worlds,logs] [--json]
        [--timeout 30] [--keep DIR] [--quiet]
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing
import resource
import shutil
import sys
import tempfile
import time
import tomllib
import traceback
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import tomli_w
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

from viewatlas.core.errors import UserError

ROOT = Path(__file__).resolve().parent.parent
WORLDS = ROOT / "worlds"
DEFAULTS = ROOT / "framework" / "viewatlas" / "defaults"
FAMILIES = ("worlds", "configs", "set", "models", "logs", "bags")
"""The input families, in the order they are reported."""
GIB = 1 << 30


@dataclasses.dataclass(frozen=True)
class Case:
    """One generated input: its family, the files to write (path relative to the case's
    folder, bytes), the file the command reads, ``--set`` overrides, and for a bag the recipe
    the worker writes it from (:func:`write_bag`)."""

    family: str
    files: dict[str, bytes]
    target: str = ""
    overrides: tuple[str, ...] = ()
    bag: dict[str, Any] | None = None


# -- values that break things ------------------------------------------------------------------

HUGE_INT = "9" * 5000
DEEP = "[" * 3000 + "]" * 3000
TOKENS = (
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e150",
    "1e16",
    "0",
    "0.0",
    "-1",
    "-5",
    "1e-320",
    "320000000000",
    "18446744073709551617",
    HUGE_INT,
    "-" + "9" * 400,
    DEEP,
    "[" * 40 + "1" + "]" * 40,
    "[]",
    "{}",
    '""',
    '"x"',
    "true",
    "[1, 2]",
    "[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]",
    "{a = 1}",
)
"""Raw TOML values (JSON reads those it can) that a mutation puts in place of a value."""

JSON_TOKENS = tuple(t.replace("{a = 1}", '{"a": 1}').replace("inf", "Infinity") for t in TOKENS)
"""The same for JSON (``NaN`` and ``Infinity`` as Python's ``json`` writes them)."""

PLACEHOLDER = "FUZZTOKEN{}"


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every place in a parsed document, parents before children."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield (*prefix, key)
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield (*prefix, i)
            yield from _paths(value, (*prefix, i))


def _parent(doc: Any, path: tuple[Any, ...]) -> Any:
    node = doc
    for part in path[:-1]:
        node = node[part]
    return node


@st.composite
def tree_mutation(draw: st.DrawFn, doc: Any, tokens: tuple[str, ...]) -> tuple[Any, list[str]]:
    """One to three changes to a parsed document: a value replaced by a token (raw text put in
    later), scaled, negated, a key or list item deleted or doubled. Returns the document and
    the raw tokens its placeholders stand for."""
    doc = copy.deepcopy(doc)
    raw: list[str] = []
    for _ in range(draw(st.integers(1, 3))):
        places = list(_paths(doc))
        if not places:
            break
        path = places[draw(st.integers(0, len(places) - 1))]
        parent = _parent(doc, path)
        key = path[-1]
        value = parent[key]
        op = draw(st.sampled_from(("token", "token", "scale", "delete", "double", "string")))
        if op == "token":
            parent[key] = PLACEHOLDER.format(len(raw))
            raw.append(draw(st.sampled_from(tokens)))
        elif op == "scale" and isinstance(value, int | float) and not isinstance(value, bool):
            factor = draw(st.sampled_from((0.5, 2.0, 0.9, -1.0, 0.0, 1e-9, 1e3, 1e9, 1e20, 1e200)))
            parent[key] = value * factor if isinstance(value, float) else int(value * factor)
        elif op == "delete":
            del parent[key]
        elif op == "double" and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(value))
        elif op == "double" and isinstance(value, list) and value:
            parent[key] = value * draw(st.sampled_from((2, 50, 3000)))
        else:
            parent[key] = draw(st.sampled_from(("", "x", "../nowhere", "paper", "-1")))
    return doc, raw


def _fill(text: str, raw: list[str], quote: str = '"') -> str:
    for i, token in enumerate(raw):
        text = text.replace(f"{quote}{PLACEHOLDER.format(i)}{quote}", token)
    return text


@st.composite
def text_mutation(draw: st.DrawFn, text: str) -> str:
    """A change to the text itself: truncated, a line deleted or doubled, a character changed,
    or a token put in at some place."""
    op = draw(st.sampled_from(("truncate", "line", "double", "char", "insert")))
    if not text:
        return text
    at = draw(st.integers(0, len(text) - 1))
    if op == "truncate":
        return text[:at]
    lines = text.split("\n")
    k = draw(st.integers(0, len(lines) - 1))
    if op == "line":
        return "\n".join(lines[:k] + lines[k + 1 :])
    if op == "double":
        return "\n".join(lines[: k + 1] + lines[k:])
    if op == "char":
        return text[:at] + draw(st.sampled_from("[]{}=\"'#.,-0\n\x00é")) + text[at + 1 :]
    return text[:at] + draw(st.sampled_from(TOKENS)) + text[at:]


@st.composite
def toml_variant(draw: st.DrawFn, doc: dict[str, Any]) -> str:
    """A mutated TOML document: its tree, its text, or both."""
    if draw(st.integers(0, 4)) == 0:
        return str(draw(text_mutation(tomli_w.dumps(doc))))
    mutated, raw = draw(tree_mutation(doc, TOKENS))
    try:
        text = _fill(tomli_w.dumps(mutated), raw)
    except (TypeError, ValueError):
        text = tomli_w.dumps(doc)
    if draw(st.integers(0, 5)) == 0:
        text = draw(text_mutation(text))
    return text


# -- worlds ----------------------------------------------------------------------------------


def _polygon(kind: str, n: int, seed: int, size: float) -> list[list[float]]:
    """A generated polygon of ``n`` vertices in a world of ``size``."""
    rng = np.random.default_rng(seed)
    centre = size / 2
    angles = np.sort(rng.uniform(0, 2 * math.pi, n))
    if kind == "star":
        radii = rng.uniform(0.05, 0.3, n) * size
    elif kind == "chords":
        angles = rng.uniform(0, 2 * math.pi, n)
        radii = np.full(n, 0.3 * size)
    elif kind == "line":
        xs = np.linspace(0.2, 0.8, n) * size
        return [[float(x), centre] for x in xs]
    elif kind == "spike":
        base = [[0.4 * size, 0.4 * size], [0.6 * size, 0.4 * size], [0.6 * size, 0.6 * size]]
        return [*base, [0.8 * size, 0.6 * size], [0.6 * size, 0.6 * size], [0.4 * size, 0.6 * size]]
    else:  # a circle
        radii = np.full(n, 0.1 * size)
    points = np.column_stack([centre + radii * np.cos(angles), centre + radii * np.sin(angles)])
    return [[float(x), float(y)] for x, y in points]


@st.composite
def world_case(draw: st.DrawFn) -> Case:
    """A mutated TOML world, or a PNG world with a mutated sidecar or image."""
    if draw(st.integers(0, 3)) == 0:
        return draw(png_world_case())
    name = draw(st.sampled_from(("paper", "office", "maze")))
    doc = tomllib.loads((WORLDS / f"{name}.toml").read_text("utf-8"))
    if draw(st.integers(0, 3)) == 0 and doc.get("obstacles"):
        k = draw(st.integers(0, len(doc["obstacles"]) - 1))
        kind = draw(st.sampled_from(("star", "chords", "line", "spike", "circle")))
        n = draw(st.sampled_from((3, 4, 50, 1000, 4000, 6000)))
        doc["obstacles"][k]["polygon"] = _polygon(kind, n, draw(st.integers(0, 99)), doc["size"])
        text = tomli_w.dumps(doc)
    else:
        text = draw(toml_variant(doc))
    return Case("worlds", {"world.toml": text.encode()}, "world.toml")


@st.composite
def png_world_case(draw: st.DrawFn) -> Case:
    """The PNG world ``blobs``: its sidecar mutated, its image replaced by a drawn one, or
    its bytes corrupted."""
    sidecar = tomllib.loads((WORLDS / "blobs.toml").read_text("utf-8"))
    sidecar.pop("image", None)
    image = (WORLDS / "blobs.png").read_bytes()
    op = draw(st.sampled_from(("sidecar", "drawn", "drawn", "bytes")))
    text = tomli_w.dumps(sidecar)
    if op == "sidecar":
        text = draw(toml_variant(sidecar))
    elif op == "drawn":
        side = draw(st.sampled_from((1, 3, 16, 64, 200)))
        other = side if draw(st.booleans()) else draw(st.sampled_from((1, 16, 201)))
        rng = np.random.default_rng(draw(st.integers(0, 999)))
        kind = draw(st.sampled_from(("noise", "rects", "frame-gap", "black", "white")))
        grey = np.full((other, side), 255, np.uint8)
        if kind == "noise":
            grey = np.where(rng.random((other, side)) < rng.uniform(0.05, 0.95), 0, 255)
        elif kind == "rects":
            for _ in range(int(rng.integers(1, 30))):
                x, y = (int(v) for v in rng.integers(0, side, 2))
                w, h = (int(v) for v in rng.integers(1, max(2, side // 2), 2))
                cv2.rectangle(grey, (x, y), (x + w, y + h), 0, -1)
        elif kind == "frame-gap":
            cv2.rectangle(grey, (0, 0), (side - 1, other - 1), 0, int(rng.integers(1, 4)))
            grey[0, side // 2] = 255
        elif kind == "black":
            grey[:] = 0
        ok, encoded = cv2.imencode(".png", grey.astype(np.uint8))
        image = encoded.tobytes() if ok else image
    else:
        data = bytearray(image)
        for _ in range(draw(st.integers(1, 4))):
            at = draw(st.integers(0, min(len(data) - 1, 64)))
            data[at] = draw(st.integers(0, 255))
        if draw(st.booleans()):
            data = data[: draw(st.integers(0, len(data)))]
        image = bytes(data)
    return Case("worlds", {"w.toml": text.encode(), "w.png": image}, "w.png")


def run_world(case: Case, folder: Path) -> None:
    """``viewatlas world check``: load the world, then drive its routes once each way."""
    from viewatlas.core.config import load_config
    from viewatlas.core.contracts import CommandLimits
    from viewatlas.world.drivers import check_drivable
    from viewatlas.world.scene import WorldScene
    from viewatlas.world.world import load_world

    world = load_world(folder / case.target)
    robot = load_config().data["robot"]
    limits = CommandLimits.for_world(world.size, robot["max_turn_deg"], robot["max_move_fraction"])
    check_drivable(world, limits, where=case.target)
    WorldScene(world)


# -- configs and --set -----------------------------------------------------------------------

PLUGIN_OPTIONS: dict[str, dict[str, Any]] = {
    "sensor": {"use": "range1d", "beams": 181, "fov_deg": 180.0, "max_range": 0.0},
    "view_encoder": {"use": "singular-points", "min_face_beams": 2},
    "heavy_change": {"use": "levenshtein", "anchor": {"motion_commands": 3.0}},
    "inverse_memory": {"use": "kohonen", "min_matches": 2, "robust_rounds": 2},
}
"""Tables a mutated config starts from, besides the default's (some keys may be unknown to a
plugin: that is a clean error too)."""

ALTERNATIVES = (
    "sensor.use=camera-cv",
    "view_encoder.use=signature",
    "inverse_memory.use=scan-match",
    "heavy_change.use=overlap",
    "driver.use=random",
    "driver.use=coverage",
    'loop_filters.use=["uniformity", "compass", "supervisor"]',
    "world=office",
    "world=blobs",
)


def _config_base() -> dict[str, Any]:
    doc = tomllib.loads((DEFAULTS / "default.toml").read_text("utf-8"))
    for slot, table in PLUGIN_OPTIONS.items():
        doc[slot] = {**doc.get(slot, {}), **copy.deepcopy(table)}
    return doc


@st.composite
def config_case(draw: st.DrawFn) -> Case:
    """A mutated config file (the default config with plugin tables)."""
    doc = _config_base()
    if draw(st.booleans()):
        slot, _, value = draw(st.sampled_from(ALTERNATIVES)).partition("=")
        part, _, key = slot.partition(".")
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value
        if key:
            doc[part] = {"use": parsed}
        else:
            doc[part] = parsed
    text = draw(toml_variant(doc))
    return Case("configs", {"config.toml": text.encode()}, "config.toml")


def _dotted(node: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _dotted(value, f"{prefix}{key}.")
    else:
        yield prefix[:-1], node


DEFAULTS_BY_KEY = dict(_dotted(_config_base()))

SET_KEYS = (
    *(key for key, _ in _dotted(_config_base())),
    "sensor.noise_rel",
    "sensor.width",
    "sensor.height",
    "sensor.supersample",
    "sensor.hfov_deg",
    "inverse_memory.iterations",
    "view_encoder.keep",
    "view_encoder.bins",
    "loop_filters.supervisor.max_calls_per_search",
    "observers.images.dpi",
    "observers.images.beams",
    "replay.max_range",
    "replay.flaser_convention",
    "replay.scan_topic",
)
"""The keys a ``--set`` case sets: every key of the base config, and options of the
alternative plugins."""


def _near(default: float) -> tuple[str, ...]:
    """Values near a default: half, the same, twice, ten times."""
    return tuple(repr(type(default)(default * f)) for f in (0.5, 1.0, 2.0, 10.0))


@st.composite
def set_case(draw: st.DrawFn) -> Case:
    """One to four ``--set`` overrides, the values tokens or changed defaults."""
    items: list[str] = []
    if draw(st.booleans()):
        items.append(draw(st.sampled_from(ALTERNATIVES)))
    for _ in range(draw(st.integers(1, 4))):
        key = draw(st.sampled_from(SET_KEYS))
        default = DEFAULTS_BY_KEY.get(key)
        near = (
            st.sampled_from(_near(default))
            if isinstance(default, int | float) and not isinstance(default, bool)
            else st.sampled_from(("true", "false", '"x"'))
        )
        value = draw(
            st.one_of(
                near,
                near,
                st.sampled_from(TOKENS),
                st.integers(-(10**12), 10**12).map(str),
                st.floats(allow_nan=True, allow_infinity=True).map(repr),
                st.text(max_size=12),
            )
        )
        items.append(f"{key}={value}")
    if draw(st.integers(0, 9)) == 0:
        items.append(draw(st.sampled_from(("=", "x", "seed", ".=1", "a..b=1", "=1"))))
    return Case("set", {}, "", tuple(items))


SHORT_RUN = {"evaluation.localisation_lap": False}


def _short(config: Any) -> Any:
    """The config with only the work of a valid case cut down (checked values stay)."""
    table = config.data
    values: dict[str, Any] = dict(SHORT_RUN)
    values["training.pairs"] = min(int(table["training"]["pairs"]), 40)
    values["training.held_out"] = min(int(table["training"]["held_out"]), 10)
    steps = int(table["driver"]["steps"])
    values["driver.steps"] = 25 if steps == 0 else min(steps, 25)
    return config.with_values(values, "fuzz")


def run_config(case: Case, folder: Path) -> None:
    """Load the config (a file, or ``--set`` overrides), then a short ``viewatlas learn``."""
    from viewatlas.core.config import load_config
    from viewatlas.runs.learn import LearnRun

    path = folder / case.target if case.target else None
    config = load_config(path, case.overrides)
    default = load_config().data
    if any(config.data[t] != default[t] for t in ("recorded", "replay")):
        _replay_config(config, folder)
    run = LearnRun(_short(config), folder / "out", progress=False)
    # drawing takes seconds: only a case that changes the observers' table draws
    draws = config.data["observers"] != default["observers"]
    for name, stage in run.stages():
        if name != "images" or draws:
            stage()


def _replay_config(config: Any, folder: Path) -> None:
    """A replay of ``carmen``'s sample log with the ``[recorded]`` and ``[replay]`` tables of
    ``config`` (those only ``viewatlas replay`` reads)."""
    from viewatlas.runs.replay import ReplayRun
    from viewatlas_plugins.carmen import CarmenLog
    from viewatlas_plugins.rosbag import RosBag

    logs = folder / "out" / "logs"
    logs.mkdir(parents=True)
    uses_bag = config.selected("replay") == ["rosbag"]
    log = RosBag.write_sample(logs) if uses_bag else CarmenLog.write_sample(logs)
    quiet = config.with_values({"observers.use": []}, "fuzz")
    run = ReplayRun(quiet, log, folder / "out" / "replay", progress=False)
    with contextlib.redirect_stderr(io.StringIO()):
        run.read_log()
        run.prepare()
        run.learn()


# -- models ----------------------------------------------------------------------------------

MODEL_RUN = (
    "--set",
    "driver.steps=60",
    "--set",
    "training.pairs=200",
    "--set",
    "training.held_out=20",
    "--set",
    "evaluation.localisation_lap=false",
    "--set",
    "observers.use=[]",
)
"""How the base model of the ``models`` family is learnt: 60 commands in the paper world."""


def base_model(folder: Path) -> Path:
    """Learn the small model that ``models`` cases mutate, once, into ``folder``."""
    path = folder / "model" / "model.json"
    if not path.is_file():
        from viewatlas.cli import main

        with contextlib.redirect_stderr(io.StringIO()):
            status = main(["learn", "--out", str(path.parent), "--quiet", *MODEL_RUN])
        if status != 0:
            raise RuntimeError("the base model could not be learnt")
    return path


@st.composite
def model_case(draw: st.DrawFn, model: bytes) -> Case:
    """A mutated model file."""
    doc = json.loads(model)
    if draw(st.integers(0, 4)) == 0:
        text = draw(text_mutation(model.decode()))
    else:
        mutated, raw = draw(tree_mutation(doc, JSON_TOKENS))
        text = _fill(json.dumps(mutated), raw)
    return Case("models", {"model.json": text.encode()}, "model.json")


def run_model(case: Case, folder: Path) -> None:
    """``viewatlas atlas --json``, ``region auto`` and ``navigate --trials 1`` on the model."""
    model = str(folder / case.target)
    out = folder / "out"
    out.mkdir()
    copy_ = out / "region.json"  # region auto writes its model when it succeeds
    shutil.copyfile(model, copy_)
    failed: UserError | None = None
    for argv in (
        ["atlas", "--json", model],
        ["region", "auto", str(copy_)],
        ["navigate", model, "--trials", "1", "--out", str(out / "nav"), "--quiet"],
    ):
        before = copy_.read_bytes()
        try:
            _cli(argv)
        except UserError as exc:
            if copy_.read_bytes() != before:
                raise InputChanged(f"a failing {argv[0]} changed its model") from None
            failed = failed or exc
    if failed is not None:
        raise failed


def _cli(argv: list[str]) -> None:
    """Run the command line: a UserError's exit status 2 is raised again as that error."""
    from viewatlas.cli import main

    stderr = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
        status = main(argv)
    if status == 2:
        raise UserError(stderr.getvalue().strip())
    if status != 0:
        raise RuntimeError(f"{' '.join(argv[:2])} exited {status}: {stderr.getvalue()}")


# -- logs ------------------------------------------------------------------------------------


def base_logs() -> dict[str, str]:
    """The sample log of ``carmen`` (FLASER), and the same drive as ROBOTLASER1 lines."""
    from viewatlas_plugins.carmen import sample_drive, write_drive

    with tempfile.TemporaryDirectory() as tmp:
        flaser = write_drive(Path(tmp) / "f.log", sample_drive()).read_text("utf-8")
    lines = []
    for truth, odometry, readings, stamp in sample_drive():
        n = len(readings)
        values = " ".join("nan" if math.isnan(r) else f"{r:.3f}" for r in readings)
        pose = " ".join(f"{v:.6f}" for v in odometry)
        ref = " ".join(f"{v:.6f}" for v in truth)
        lines.append(f"ODOM {pose} 0 0 0 {stamp:.3f} s {stamp:.3f}")
        lines.append(
            f"ROBOTLASER1 0 {-math.pi / 2:.6f} {math.pi:.6f} {math.pi / n:.6f} 81.9 0.01 0 "
            f"{n} {values} 0 {ref} {ref} 0 0 0.5 0.5 0 {stamp:.3f} s {stamp:.3f}"
        )
    return {"flaser": flaser, "robotlaser": "\n".join(lines) + "\n"}


LOG_TOKENS = (*TOKENS[:14], "abc", "", "1e400", "-0", "0x10", "1_000")


@st.composite
def log_case(draw: st.DrawFn, logs: dict[str, str]) -> Case:
    """A mutated CARMEN log: fields of some lines replaced, deleted or added, lines deleted or
    doubled, or the text cut."""
    kind = draw(st.sampled_from(sorted(logs)))
    lines = logs[kind].split("\n")
    for _ in range(draw(st.integers(1, 4))):
        k = draw(st.integers(0, len(lines) - 1))
        fields = lines[k].split(" ")
        op = draw(st.sampled_from(("field", "field", "field", "drop", "add", "line")))
        at = draw(st.integers(0, max(0, min(len(fields) - 1, 12))))
        if draw(st.booleans()):
            at = draw(st.integers(0, max(0, len(fields) - 1)))
        if op == "field" and fields:
            fields[at] = draw(st.sampled_from(LOG_TOKENS))
        elif op == "drop" and fields:
            del fields[at]
        elif op == "add":
            fields.insert(at, draw(st.sampled_from(LOG_TOKENS)))
        elif op == "line":
            lines.insert(k, lines[k] if draw(st.booleans()) else "")
        lines[k] = " ".join(fields)
    text = "\n".join(lines)
    if draw(st.integers(0, 9)) == 0:
        text = draw(text_mutation(text))
    return Case("logs", {"log.clf": text.encode()}, "log.clf")


def run_log(case: Case, folder: Path) -> None:
    """Replay the log (reading, training, learning) with the ``laser-logs`` config."""
    _replay(case, folder, [])


def _replay(case: Case, folder: Path, overrides: list[str]) -> None:
    from viewatlas.core.config import load_config
    from viewatlas.runs.replay import NAMED_CONFIG, ReplayRun

    config = load_config(None, [*overrides, "observers.use=[]"], named=NAMED_CONFIG)
    run = ReplayRun(config, folder / case.target, folder / "out", progress=False)
    with contextlib.redirect_stderr(io.StringIO()):
        run.read_log()
        run.prepare()
        run.learn()


# -- bags ------------------------------------------------------------------------------------

SCAN_FIELDS = {
    "angle_min": (-math.pi / 2, (math.nan, math.inf, -3e38, 1e10, 0.0)),
    "angle_increment": (math.pi / 180, (0.0, math.nan, -math.inf, 1e-44, -0.01, 1e6, 10.0)),
    "range_min": (0.0, (math.nan, -1.0, 1e30, 50.0)),
    "range_max": (81.9, (math.nan, 0.0, -5.0, math.inf, 1e-6)),
    "beams": (180, (0, 1, 2, 181, 90_000, 150_000)),
    "reading": (1.0, (math.nan, math.inf, -1.0, 0.0, 3.4e38)),
}
ODOM_FIELDS = {
    "x": (0.0, (math.nan, math.inf, 1e300, -1e18)),
    "qw": (1.0, (0.0, math.nan, 1e-300, 1e300)),
    "stamp": (0, (-1, 0, 1 << 62)),
}


@st.composite
def bag_case(draw: st.DrawFn) -> Case:
    """A recipe for a ROS 2 bag: the sample drive with some messages' fields changed, some
    topics left out, and its files' bytes changed after writing."""
    changes: list[tuple[str, int, str, Any]] = []
    for _ in range(draw(st.integers(0, 3))):
        topic = draw(st.sampled_from(("scan", "odom")))
        fields = SCAN_FIELDS if topic == "scan" else ODOM_FIELDS
        name = draw(st.sampled_from(sorted(fields)))
        value = draw(st.sampled_from(fields[name][1]))
        changes.append((topic, draw(st.integers(0, 19)), name, value))
    recipe = {
        "changes": changes,
        "drop": draw(st.sampled_from(((),) * 6 + (("odom",), ("scan",), ("truth",)))),
        "flips": [
            (
                draw(st.sampled_from(("db3", "yaml"))),
                draw(st.integers(0, 1 << 16)),
                draw(st.integers(0, 255)),
            )
            for _ in range(draw(st.sampled_from((0, 0, 0, 0, 0, 1, 3))))
        ],
        "truncate": draw(st.sampled_from((None,) * 6 + (0.5, 0.9))),
    }
    return Case("bags", {}, "bag", (), recipe)


def write_bag(recipe: dict[str, Any], path: Path) -> None:
    """Write the bag a :func:`bag_case` recipe describes at ``path`` (a directory)."""
    from rosbags import rosbag2
    from rosbags.typesys import Stores, get_typestore

    from viewatlas_plugins import rosbag as rb
    from viewatlas_plugins.carmen import sample_drive

    store = get_typestore(Stores.ROS2_HUMBLE)
    changes: dict[tuple[str, int], dict[str, Any]] = {}
    for topic, index, name, value in recipe["changes"]:
        changes.setdefault((topic, index), {})[name] = value
    with rosbag2.Writer(path, version=9) as writer:
        topics = {
            "scan": ("/scan", rb.LASER_SCAN),
            "odom": ("/odom", rb.ODOMETRY),
            "truth": ("/ground_truth", rb.POSE_STAMPED),
        }
        conns = {
            key: writer.add_connection(name, kind, typestore=store)
            for key, (name, kind) in topics.items()
            if key not in recipe["drop"]
        }
        for k, (truth, odometry, readings, seconds) in enumerate(sample_drive()):
            stamp = round(seconds * 1e9)
            odom = {n: v[0] for n, v in ODOM_FIELDS.items()} | changes.get(("odom", k), {})
            scan = {n: v[0] for n, v in SCAN_FIELDS.items()} | changes.get(("scan", k), {})
            received = max(0, int(odom["stamp"]) or stamp)
            header = rb._sample_header(store, max(0, min(stamp, (1 << 62))))
            if "odom" in conns:
                message = rb._sample_odometry(store, header, odometry)
                message.pose.pose.position.x = float(odom["x"]) + odometry[0]
                message.pose.pose.orientation.w = float(odom["qw"])
                writer.write(conns["odom"], received, store.serialize_cdr(message, rb.ODOMETRY))
            if "truth" in conns:
                pose = store.types[rb.POSE_STAMPED](
                    header=header, pose=rb._sample_pose(store, truth)
                )
                writer.write(conns["truth"], stamp, store.serialize_cdr(pose, rb.POSE_STAMPED))
            if "scan" in conns:
                beams = int(scan["beams"])
                ranges = np.resize(np.asarray(readings, dtype=np.float32), beams)
                if ("scan", k) in changes and "reading" in changes[("scan", k)]:
                    ranges[: max(1, beams // 3)] = scan["reading"]
                message = store.types[rb.LASER_SCAN](
                    header=header,
                    angle_min=float(scan["angle_min"]),
                    angle_max=0.0,
                    angle_increment=float(scan["angle_increment"]),
                    time_increment=0.0,
                    scan_time=0.0,
                    range_min=float(scan["range_min"]),
                    range_max=float(scan["range_max"]),
                    ranges=ranges,
                    intensities=np.zeros(0, dtype=np.float32),
                )
                writer.write(conns["scan"], stamp, store.serialize_cdr(message, rb.LASER_SCAN))
    files = {"db3": next(path.glob("*.db3"), None), "yaml": path / "metadata.yaml"}
    for which, at, byte in recipe["flips"]:
        file = files[which]
        if file is not None and file.is_file():
            data = bytearray(file.read_bytes())
            if data:
                data[at % len(data)] = byte
                file.write_bytes(bytes(data))
    if recipe["truncate"] is not None and files["db3"] is not None:
        content = files["db3"].read_bytes()
        files["db3"].write_bytes(content[: int(len(content) * recipe["truncate"])])


def run_bag(case: Case, folder: Path) -> None:
    """Replay the bag as ``viewatlas replay`` does (the ``rosbag`` reader)."""
    _replay(case, folder, ["replay.use=rosbag"])


RUNNERS: dict[str, Callable[[Case, Path], None]] = {
    "worlds": run_world,
    "configs": run_config,
    "set": run_config,
    "models": run_model,
    "logs": run_log,
    "bags": run_bag,
}


# -- one case --------------------------------------------------------------------------------


class InputChanged(AssertionError):
    """A command that failed changed the file it was given."""


def _hashes(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "out" not in p.relative_to(folder).parts
    }


def run_case(case: Case, folder: Path) -> str:
    """Write the case's input into ``folder`` (empty), run its family's command.

    Returns:
        ``"accepted"`` or ``"clean"`` (a UserError, the input unchanged).

    Raises:
        InputChanged: the command failed and changed its input.
        Exception: anything else the command raised (an unclean case).
    """
    for name, content in case.files.items():
        (folder / name).write_bytes(content)
    if case.bag is not None:
        write_bag(case.bag, folder / case.target)
    before = _hashes(folder)
    try:
        RUNNERS[case.family](case, folder)
    except UserError:
        if _hashes(folder) != before:
            raise InputChanged(f"a failing {case.family} case changed its input") from None
        return "clean"
    return "accepted"


def strategy(family: str, corpus: Path) -> st.SearchStrategy[Case]:
    """The strategy of ``family``'s cases; ``corpus`` holds the base model once learnt."""
    if family == "worlds":
        return world_case()
    if family == "configs":
        return config_case()
    if family == "set":
        return set_case()
    if family == "models":
        return model_case(base_model(corpus).read_bytes())
    if family == "logs":
        return log_case(base_logs())
    return bag_case()


def generate(family: str, count: int, number: int, corpus: Path) -> list[Case]:
    """``count`` cases of ``family``, the same for the same seed."""
    cases: list[Case] = []

    @seed(number)
    @settings(
        max_examples=count,
        database=None,
        phases=[Phase.generate],
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(strategy(family, corpus))
    def collect(case: Case) -> None:
        cases.append(case)

    collect()
    return cases[:count]


# -- the worker ------------------------------------------------------------------------------


def _vm_bytes() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    return 0


def _worker(conn: Connection, scratch: str) -> None:
    """Run cases sent through ``conn`` under an address-space limit; answer each outcome."""
    import viewatlas.cli
    import viewatlas.runs.learn
    import viewatlas.runs.replay
    import viewatlas.world.scene  # noqa: F401

    limit = _vm_bytes() + 2 * GIB
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    conn.send(("ready", limit))
    while True:
        message = conn.recv()
        if message is None:
            return
        index, case = message
        folder = Path(tempfile.mkdtemp(dir=scratch))
        try:
            outcome, detail = run_case(case, folder), ""
        except MemoryError:
            outcome, detail = "memory", "MemoryError"
        except BaseException as exc:
            outcome = "unclean"
            detail = "".join(traceback.format_exception(exc)[-3:])[-1500:]
        shutil.rmtree(folder, ignore_errors=True)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        conn.send((index, outcome, detail, peak))


class Pool:
    """One worker process at a time, replaced when a case hangs or kills it."""

    def __init__(self, scratch: Path, timeout: float) -> None:
        self.scratch = scratch
        self.timeout = timeout
        self.process: multiprocessing.process.BaseProcess | None = None
        self.conn: Connection | None = None
        self.peak = 0

    def _start(self) -> Connection:
        context = multiprocessing.get_context("spawn")
        parent, child = context.Pipe()
        self.process = context.Process(target=_worker, args=(child, str(self.scratch)))
        self.process.start()
        if not parent.poll(120):
            raise RuntimeError("the fuzz worker did not start")
        parent.recv()
        self.conn = parent
        return parent

    def run(self, index: int, case: Case) -> tuple[str, str]:
        """The outcome of one case: accepted, clean, unclean, memory, hang or crash."""
        conn = self.conn or self._start()
        conn.send((index, case))
        try:
            ready = conn.poll(self.timeout)
        except (EOFError, OSError):
            ready = True
        if not ready:
            self._stop()
            return "hang", f"over {self.timeout:g} s"
        try:
            _, outcome, detail, peak = conn.recv()
        except (EOFError, OSError):
            code = self.process.exitcode if self.process is not None else None
            self._stop()
            return "crash", f"the worker died (exit code {code})"
        self.peak = max(self.peak, int(peak))
        return str(outcome), str(detail)

    def _stop(self) -> None:
        if self.process is not None:
            self.process.kill()
            self.process.join()
        self.process, self.conn = None, None

    def close(self) -> None:
        """Stop the worker."""
        if self.conn is not None:
            with contextlib.suppress(OSError):
                self.conn.send(None)
        if self.process is not None:
            self.process.join(10)
        self._stop()


# -- main ------------------------------------------------------------------------------------

OUTCOMES = ("accepted", "clean", "unclean", "hang", "memory", "crash")


def main(argv: list[str] | None = None) -> int:
    """Generate the cases, run them in the worker, print the figures; exit 1 on any case that
    was not accepted or clean."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=600, help="cases over all families")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--families", default=",".join(FAMILIES))
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds a case may take")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--keep", type=Path, help="write each failing case's files here")
    args = parser.parse_args(argv)
    families = [f for f in args.families.split(",") if f]
    unknown = sorted(set(families) - set(FAMILIES))
    if unknown:
        parser.error(f"unknown families {unknown}; they are {', '.join(FAMILIES)}")
    started = time.perf_counter()
    scratch = Path(tempfile.mkdtemp(prefix="viewatlas-fuzz-"))
    per_family = {f: args.cases // len(families) for f in families}
    for f in families[: args.cases % len(families)]:
        per_family[f] += 1
    results: dict[str, Any] = {}
    failures: list[dict[str, Any]] = []
    pool = Pool(scratch, args.timeout)
    try:
        for f_index, family in enumerate(families):
            cases = generate(family, per_family[family], args.seed + f_index, scratch)
            counts = dict.fromkeys(OUTCOMES, 0)
            seconds = time.perf_counter()
            for i, case in enumerate(cases):
                outcome, detail = pool.run(i, case)
                counts[outcome] += 1
                if outcome not in ("accepted", "clean"):
                    failures.append(
                        {"family": family, "case": i, "outcome": outcome, "detail": detail}
                    )
                    if args.keep is not None:
                        _keep(args.keep / family / str(i), case)
                if not args.quiet:
                    done = sum(counts.values())
                    print(f"\r{family}: {done}/{len(cases)} {counts}", end="", file=sys.stderr)
            if not args.quiet:
                print(file=sys.stderr)
            results[family] = {
                "cases": len(cases),
                **{k: counts[k] for k in ("accepted", "clean", "unclean", "hang", "crash")},
                "over_2gib": counts["memory"],
                "seconds": round(time.perf_counter() - seconds, 1),
            }
    finally:
        pool.close()
        shutil.rmtree(scratch, ignore_errors=True)
    total = {
        k: sum(r[k] for r in results.values())
        for k in ("cases", "accepted", "clean", "unclean", "hang", "crash", "over_2gib")
    }
    report = {
        "seed": args.seed,
        "timeout_seconds": args.timeout,
        "families": results,
        "total": total,
        "worker_peak_rss_mib": round(pool.peak / 2**20),
        "seconds": round(time.perf_counter() - started, 1),
        "failures": failures[:50],
    }
    if args.json:
        print(json.dumps(report))
    else:
        print(f"{'family':<9}" + "".join(f"{k:>10}" for k in total))
        for family, r in [*results.items(), ("total", total)]:
            print(f"{family:<9}" + "".join(f"{r[k]:>10}" for k in total))
        for failure in failures[:20]:
            print(f"\n{failure['family']} case {failure['case']}: {failure['outcome']}")
            print(failure["detail"])
    bad = total["unclean"] + total["hang"] + total["crash"] + total["over_2gib"]
    return 1 if bad else 0


def _keep(folder: Path, case: Case) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in case.files.items():
        (folder / name).write_bytes(content)
    meta: dict[str, Any] = {
        "family": case.family,
        "target": case.target,
        "overrides": list(case.overrides),
    }
    if case.bag is not None:
        meta["bag"] = case.bag
    (folder / "case.json").write_text(json.dumps(meta, default=repr, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main())
