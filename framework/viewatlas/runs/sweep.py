"""Experiment sweeps: one job over many worlds, seeds, drivers, logs and plugin configs, on Dask.

A sweep spec (a TOML file, :class:`Spec`) names a job (``learn``, ``replay`` or ``navigate``),
its fixed arguments as on its command line, and axes; the **cells** are the product of the
axes, or the cells the spec lists. Each cell is one command line of the job, run exactly as a
user would run it (``python -m viewatlas JOB ... --out DIR --quiet`` in a subprocess of a Dask
worker), so a cell's outputs are those of the single command with the same config and seed.

Where things run and what is assumed:

- the cells run on a ``dask.distributed`` cluster: a :class:`~distributed.LocalCluster` of one
  single-threaded worker process per core by default, or a running cluster given by its
  scheduler's address (started with ``dask scheduler`` and ``dask worker``);
- a worker needs viewatlas installed, and the files the spec names by path (worlds, configs,
  logs, references, models) readable at the same paths; random worlds are generated where the
  sweep runs and sent to the workers, and every cell's outputs are sent back, so the output
  folder need only exist where the sweep runs.

Nothing is lost and nothing repeated: each cell's outputs, then its record ``cell.json`` (with
a fingerprint of its command line and of every file it reads), are written atomically as it
finishes, and ``results.csv`` and ``summary.csv`` are rewritten atomically after each cell.
Running the same sweep again skips every cell whose folder records the same fingerprint, so a
killed sweep goes on where it stopped and a changed spec reruns only the cells it changed.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Annotated, Any, ClassVar, Literal, TypeVar

import tomli_w
from pydantic import BeforeValidator, Field
from pydantic_core import PydanticCustomError
from tqdm import tqdm

import viewatlas
from viewatlas.core.atomic import write_bytes, write_json, write_with
from viewatlas.core.config import parse_override
from viewatlas.core.errors import ConfigError, UserError
from viewatlas.core.files import read_text
from viewatlas.core.validation import Name, Table, first_problem, kind, rule

if TYPE_CHECKING:
    from distributed import Client

CELL_RECORD = "cell.json"
"""The record of a finished cell in its folder: fingerprint, status, seconds, error."""

TIMING_COLUMNS = re.compile(r"^(seconds|steps_per_second|scans_per_second|stage_seconds\..*)$")
"""The columns of ``results.csv`` that are wall-clock timings (they differ between runs)."""

HEADLINE_METRICS: dict[str, tuple[str, ...]] = {
    "learn": (
        "loop_closure_precision",
        "merge_precision",
        "stabilized_at_lap",
        "localization_accuracy",
        "neighbourhoods_active",
        "steps_per_second",
    ),
    "replay": (
        "loop_closure_precision",
        "merge_precision",
        "revisit_recall",
        "views_per_neighbourhood",
        "scans_per_second",
    ),
    "navigate": ("success_rate", "spl", "mean_steps", "no_route"),
}
"""The metrics ``sweep.png`` shows, one panel each, per job."""

POOLED_AXES = ("world", "log", "model")
"""The axes a configuration is pooled over in the summary's ``*`` rows and in ``sweep.png``."""

Status = Literal["done", "failed"]
_V = TypeVar("_V")


# -- the spec ------------------------------------------------------------------------------------


def _bounds(value: object) -> bool:
    return (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        and 0 <= value[0] <= value[1]
    )


SEED_BOUNDS = rule("[FIRST, LAST] with 0 <= FIRST <= LAST", _bounds)


class RandomWorlds(Table):
    """``random = { seeds = [FIRST, LAST] }``: one random world per seed, FIRST to LAST."""

    what: ClassVar[str] = "a random worlds table"
    needs: ClassVar[str] = "write random = { seeds = [FIRST, LAST] }"

    seeds: Annotated[tuple[int, int], SEED_BOUNDS]
    size: float = 100.0
    obstacles: int = 7


class GeneratedWorlds(Table):
    """An entry of ``worlds`` that generates worlds instead of naming one."""

    what: ClassVar[str] = "a worlds entry"
    needs: ClassVar[str] = "write random = { seeds = [FIRST, LAST] }"

    random: RandomWorlds


class Log(Table):
    """An entry of ``logs``: a log, and the reference trajectory of its scans if any."""

    what: ClassVar[str] = "a logs entry"
    needs: ClassVar[str] = "a logs entry needs path"

    path: str
    reference: str | None = None


class Grid(Table):
    """A ``[[grid]]`` entry: a named configuration, as ``--set`` overrides."""

    what: ClassVar[str] = "a [[grid]] entry"
    needs: ClassVar[str] = "each [[grid]] entry needs a name"

    name: Name
    set: dict[str, Any] = Field(default_factory=dict)


class ExplicitCell(Table):
    """A ``[[cells]]`` entry: one cell, with the axis values it takes."""

    what: ClassVar[str] = "a [[cells]] entry"

    world: str | None = None
    seed: int | None = None
    driver: str | None = None
    log: str | Log | None = None
    model: str | None = None
    grid: str | None = None
    set: dict[str, Any] = Field(default_factory=dict)
    args: dict[str, Any] = Field(default_factory=dict)


def names_or(model: type[Table]) -> BeforeValidator:
    """A list whose entries are names (strings) or tables of ``model``: each table is checked
    on its own, so that its message names what is wrong in it."""

    def problem(text: str) -> PydanticCustomError:
        return PydanticCustomError("problem", "{text}", {"text": text})

    def check(value: Any) -> Any:
        if not isinstance(value, list):
            raise PydanticCustomError(
                "problem", "{text}", {"text": f"must be a list, not {kind(value)}"}
            )
        for k, entry in enumerate(value):
            if isinstance(entry, str):
                continue
            if not isinstance(entry, dict):
                raise PydanticCustomError(
                    "problem",
                    "{text}",
                    {"text": f"entry {k} must be a name or a table, not {kind(entry)}"},
                )
            _, problem = first_problem(model, entry)
            if problem is not None:
                raise PydanticCustomError(
                    "problem", "{text}", {"text": f"entry {k}: {problem.rstrip('.')}"}
                )
        return value

    return BeforeValidator(check)


class Spec(Table):
    """A sweep spec. Paths in it are relative to the spec's folder."""

    what: ClassVar[str] = "the sweep spec"
    needs: ClassVar[str] = 'a sweep spec needs job = "learn", "replay" or "navigate"'

    job: Literal["learn", "replay", "navigate"]
    args: dict[str, Any] = Field(default_factory=dict)
    worlds: Annotated[list[str | GeneratedWorlds], names_or(GeneratedWorlds)] = Field(
        default_factory=list
    )
    seeds: list[int] = Field(default_factory=list)
    drivers: list[str] = Field(default_factory=list)
    logs: Annotated[list[str | Log], names_or(Log)] = Field(default_factory=list)
    models: list[str] = Field(default_factory=list)
    grid: list[Grid] = Field(default_factory=list)
    cells: list[ExplicitCell] = Field(default_factory=list)


def load_spec(path: Path) -> Spec:
    """Read and check a sweep spec.

    Raises:
        UserError: the file cannot be read, is not TOML, or breaks a rule of :class:`Spec`.
    """
    import tomllib

    text = read_text(path, "sweep spec", UserError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"sweep spec {path} is not valid TOML: {exc}.") from None
    spec, problem = first_problem(Spec, data)
    if problem is not None:
        raise UserError(f"sweep spec {path}: {problem}")
    assert isinstance(spec, Spec)
    names = [g.name for g in spec.grid]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise UserError(f"sweep spec {path}: grid name {twice[0]!r} is used twice.")
    return spec


# -- cells ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    """One run of the sweep: a command line of the job.

    Attributes:
        name: the cell's folder name under ``cells/``, unique in the sweep.
        axes: the axis values that make the cell (``world``, ``seed``, ``grid``, ...).
        argv: the command line after ``viewatlas``, without ``--out`` and ``--quiet``.
        inputs: files the worker writes before running it (a generated world), by name; the
            command line names them as ``{inputs}/NAME``.
        reads: the files the command line names, whose content the fingerprint covers.
    """

    name: str
    axes: dict[str, Any]
    argv: tuple[str, ...]
    inputs: dict[str, str] = field(default_factory=dict)
    reads: tuple[Path, ...] = ()

    def fingerprint(self, digests: FileDigests) -> str:
        """What decides the cell's result: the viewatlas version, its command line, the
        files it is given and the content of the files it reads."""
        data = {
            "viewatlas": viewatlas.__version__,
            "argv": list(self.argv),
            "inputs": self.inputs,
            "reads": {str(p): digests.of(p) for p in self.reads},
        }
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


class FileDigests:
    """SHA-256 digests of files, each read once per sweep."""

    def __init__(self) -> None:
        self._known: dict[Path, str] = {}

    def of(self, path: Path) -> str:
        """The digest of ``path``'s content, or ``"missing"``."""
        if path not in self._known:
            if not path.exists():
                return "missing"
            digest = hashlib.sha256()
            for child in sorted(path.rglob("*")) if path.is_dir() else [path]:
                if child.is_file():
                    digest.update(child.name.encode())
                    with child.open("rb") as stream:
                        while block := stream.read(1 << 20):
                            digest.update(block)
            self._known[path] = digest.hexdigest()
        return self._known[path]


def _set_value(value: Any) -> str:
    """A value as ``--set`` reads it back (a TOML value)."""
    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def _argument(key: str, value: Any) -> list[str]:
    """One fixed argument of a job as on its command line: ``laps = 1`` is ``--laps 1``, a
    true flag ``quiet = true`` is ``--quiet``, a list repeats the option."""
    option = "--" + key.replace("_", "-")
    if isinstance(value, bool):
        return [option] if value else []
    if isinstance(value, list):
        return [part for item in value for part in _argument(key, item)]
    if isinstance(value, Mapping):
        raise UserError(f"sweep spec: args.{key} must be a value or a list, not a table.")
    return [option, str(value)]


_RESERVED = {"out", "quiet", "resume"}


class _Planner:
    """Turns a spec into its cells."""

    def __init__(self, spec: Spec, base: Path) -> None:
        self.spec = spec
        self.base = base
        for key in spec.args:
            if key.replace("-", "_") in _RESERVED:
                raise UserError(
                    f"sweep spec: args.{key} is set by the sweep itself (each cell writes "
                    f"into its own folder, quietly); remove it."
                )
            if key in self._axis_names():
                raise UserError(f"sweep spec: args.{key} is also an axis; keep one of them.")

    def _axis_names(self) -> set[str]:
        spec = self.spec
        names = {"seed"} if spec.seeds else set()
        names |= {"world"} if spec.worlds else set()
        names |= {"driver"} if spec.drivers else set()
        return names

    def path(self, text: str) -> Path:
        """A path of the spec, relative to its folder."""
        path = Path(text).expanduser()
        return path if path.is_absolute() else (self.base / path).resolve()

    def worlds(
        self, entries: Sequence[str | GeneratedWorlds]
    ) -> list[tuple[str, str | None, str | None]]:
        """``(label, world argument, generated TOML text)`` per world of ``entries``."""
        from viewatlas.world.world import embedded_world_names
        from viewatlas.world.worldgen import random_world, world_to_toml

        embedded = embedded_world_names()

        found: list[tuple[str, str | None, str | None]] = []
        for entry in entries:
            if isinstance(entry, GeneratedWorlds):
                r = entry.random
                for seed in range(r.seeds[0], r.seeds[1] + 1):
                    try:
                        world = random_world(seed, size=r.size, obstacles=r.obstacles)
                    except UserError as exc:
                        raise UserError(f"sweep spec: random world {seed}: {exc}") from None
                    text = world_to_toml(world, f"random world {seed}, made by viewatlas sweep")
                    found.append((world.name, f"{{inputs}}/{world.name}.toml", text))
            elif entry in embedded:
                found.append((entry, entry, None))
            else:
                path = self.path(entry)
                if not path.is_file():
                    raise UserError(
                        f"sweep spec: world {entry!r} is neither an embedded world "
                        f"({', '.join(embedded)}) nor a file."
                    )
                found.append((path.stem, str(path), None))
        return found or [("", None, None)]

    def logs(self, entries: Sequence[str | Log]) -> list[tuple[str, Path | None, Path | None]]:
        """``(label, log, reference)`` per log of ``entries``."""
        found: list[tuple[str, Path | None, Path | None]] = []
        for entry in entries:
            log = entry if isinstance(entry, Log) else Log(path=entry)
            path = self.path(log.path)
            if not path.exists():
                raise UserError(f"sweep spec: log {log.path!r} does not exist ({path}).")
            reference = None if log.reference is None else self.path(log.reference)
            if reference is not None and not reference.is_file():
                raise UserError(f"sweep spec: reference {log.reference!r} is not a file.")
            found.append((path.name.split(".")[0], path, reference))
        return found or [("", None, None)]

    def models(self, entries: Sequence[str]) -> list[tuple[str, Path | None]]:
        """``(label, model)`` per model of ``entries`` (run folders or model files)."""
        found: list[tuple[str, Path | None]] = []
        for entry in entries:
            path = self.path(entry)
            if not path.exists():
                raise UserError(f"sweep spec: model {entry!r} does not exist ({path}).")
            label = path.name if path.is_dir() else path.parent.name
            found.append((label, path))
        return found or [("", None)]

    def cells(self) -> list[Cell]:
        """Every cell: the product of the axes, or the listed cells."""
        spec = self.spec
        grids = spec.grid or [Grid(name="default")]
        cells: list[Cell] = []
        if spec.cells:
            by_name = {g.name: g for g in grids}
            for k, entry in enumerate(spec.cells):
                grid = None if entry.grid is None else by_name.get(entry.grid)
                if entry.grid is not None and grid is None:
                    raise UserError(
                        f"sweep spec: cells[{k}].grid {entry.grid!r} names no [[grid]] entry."
                    )
                cells.append(self._explicit(entry, grid))
        else:
            for world in self.worlds(spec.worlds):
                for log in self.logs(spec.logs):
                    for model in self.models(spec.models):
                        for driver in _or_none(spec.drivers):
                            for seed in _or_none(spec.seeds):
                                for grid in grids:
                                    cells.append(self._cell(world, log, model, driver, seed, grid))
        names = [c.name for c in cells]
        for name in names:
            if names.count(name) > 1:
                raise UserError(f"sweep spec: two cells would both be named {name!r}.")
        if not cells:
            raise UserError("sweep spec: it makes no cell.")
        return cells

    def _explicit(self, entry: ExplicitCell, grid: Grid | None) -> Cell:
        world = self.worlds([] if entry.world is None else [entry.world])[0]
        log = self.logs([] if entry.log is None else [entry.log])[0]
        model = self.models([] if entry.model is None else [entry.model])[0]
        sets = {**(grid.set if grid is not None else {}), **entry.set}
        name = grid.name if grid is not None else ("custom" if entry.set else "default")
        return self._cell(
            world, log, model, entry.driver, entry.seed, Grid(name=name, set=sets), entry.args
        )

    def _cell(
        self,
        world: tuple[str, str | None, str | None],
        log: tuple[str, Path | None, Path | None],
        model: tuple[str, Path | None],
        driver: str | None,
        seed: int | None,
        grid: Grid,
        args: Mapping[str, Any] | None = None,
    ) -> Cell:
        job = self.spec.job
        axes: dict[str, Any] = {}
        argv: list[str] = [job]
        reads: list[Path] = []
        inputs: dict[str, str] = {}
        label, world_arg, generated = world
        if job == "replay":
            log_label, log_path, reference = log
            if log_path is None:
                raise UserError("sweep spec: a replay sweep needs logs (a list of log files).")
            axes["log"] = log_label
            argv.append(str(log_path))
            reads.append(log_path)
            if reference is not None:
                argv += ["--reference", str(reference)]
                reads.append(reference)
        elif job == "navigate":
            model_label, model_path = model
            if model_path is None:
                raise UserError("sweep spec: a navigate sweep needs models (run folders).")
            axes["model"] = model_label
            argv.append(str(model_path))
            reads.append(model_path / "model.json" if model_path.is_dir() else model_path)
        if world_arg is not None:
            if job != "learn":
                raise UserError(f"sweep spec: worlds are an axis of learn, not of {job}.")
            axes["world"] = label
            argv += ["--world", world_arg]
            if generated is not None:
                inputs[f"{label}.toml"] = generated
            elif Path(world_arg).is_file():
                reads.append(Path(world_arg))
        if driver is not None:
            if job != "learn":
                raise UserError(f"sweep spec: drivers are an axis of learn, not of {job}.")
            axes["driver"] = driver
            argv += ["--driver", driver]
        if seed is not None:
            axes["seed"] = seed
            argv += ["--set", f"seed={seed}"] if job == "replay" else ["--seed", str(seed)]
        axes["grid"] = grid.name
        for key, value in {**self.spec.args, **(args or {})}.items():
            if key == "config":
                path = self.path(str(value))
                argv += ["--config", str(path)]
                reads.append(path)
            else:
                argv += _argument(key, value)
        for key, value in grid.set.items():
            item = f"{key}={_set_value(value)}"
            try:
                parse_override(item)
            except ConfigError as exc:
                raise UserError(f"sweep spec: grid {grid.name!r}: {exc}") from None
            argv += ["--set", item]
        name = "-".join(_safe(str(v)) for v in axes.values())
        return Cell(name, axes, tuple(argv), inputs, tuple(reads))


def _or_none(axis: Sequence[_V]) -> list[_V | None]:
    """The values of an axis, or ``[None]`` for an axis the spec does not give."""
    return [*axis] if axis else [None]


def _safe(text: str) -> str:
    """``text`` as a folder name: letters, digits, ``.``, ``_`` and ``-``."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"


def plan(spec: Spec, spec_path: Path) -> list[Cell]:
    """The cells of ``spec``, read from ``spec_path`` (its paths are relative to its folder).

    Raises:
        UserError: an axis names a file that does not exist, a world that is neither embedded
            nor a file, or the spec makes no cell or two cells of the same name.
    """
    return _Planner(spec, spec_path.resolve().parent).cells()


# -- one cell, on a worker -----------------------------------------------------------------------


def run_cell(argv: Sequence[str], inputs: Mapping[str, str]) -> dict[str, Any]:
    """Run one cell's command line in a subprocess, in a temporary folder (on a worker).

    Returns:
        ``status`` (``"done"`` or ``"failed"``), ``exit`` (the exit status), ``seconds`` (the
        subprocess's wall time), ``error`` (the error sentence, or ``""``), ``stderr``, and
        ``files``: every file the command wrote, by path relative to its output folder, as
        bytes.
    """
    with tempfile.TemporaryDirectory(prefix="viewatlas-cell-") as tmp:
        folder = Path(tmp)
        for name, text in inputs.items():
            (folder / name).write_text(text, encoding="utf-8")
        out = folder / "out"
        command = [a.replace("{inputs}", str(folder)) for a in argv]
        started = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "viewatlas", *command, "--out", str(out), "--quiet"],
            capture_output=True,
            text=True,
            check=False,
        )
        seconds = time.perf_counter() - started
        files = {
            str(p.relative_to(out)): p.read_bytes()
            for p in sorted(out.rglob("*"))
            if p.is_file() and not p.name.startswith(".")
        }
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    error = ""
    if proc.returncode != 0:
        # "viewatlas: error: SENTENCE" (or argparse's "viewatlas learn: error: ...")
        said = [line.split("error:", 1)[1].strip() for line in lines if "error:" in line]
        error = said[-1] if said else (lines[-1] if lines else f"exit {proc.returncode}")
    return {
        "status": "done" if proc.returncode == 0 else "failed",
        "exit": proc.returncode,
        "seconds": seconds,
        "error": error,
        "stderr": proc.stderr[-4000:],
        "files": files,
    }


# -- the sweep -----------------------------------------------------------------------------------


@dataclass
class Outcome:
    """What a cell gave: its record and its report."""

    cell: Cell
    status: Status
    seconds: float
    error: str
    report: dict[str, Any]


class Sweep:
    """One ``viewatlas sweep``.

    Args:
        spec_path: the sweep spec.
        out: the output folder: ``results.csv``, ``summary.csv``, ``sweep.png``,
            ``sweep.json``, and one folder per cell under ``cells/``.
        workers: worker processes of the local cluster (default: one per core).
        scheduler: the address of a running Dask scheduler to use instead.
        progress: show a progress bar over cells.
        command: the command line, recorded in ``sweep.json``.
    """

    def __init__(
        self,
        spec_path: Path,
        out: Path,
        *,
        workers: int | None = None,
        scheduler: str | None = None,
        progress: bool = True,
        command: Sequence[str] = (),
    ) -> None:
        if workers is not None and workers < 1:
            raise UserError(f"--workers must be at least 1, not {workers}.")
        self.spec_path = spec_path
        self.spec = load_spec(spec_path)
        self.out = out
        self.cells = plan(self.spec, spec_path)
        self.workers = workers or os.cpu_count() or 1
        self.scheduler = scheduler
        self.progress = progress
        self.command = list(command)
        self.digests = FileDigests()
        self.outcomes: dict[str, Outcome] = {}
        self.skipped = 0
        self.cluster_seconds = 0.0
        """The seconds it took to start (or reach) the cluster, this run."""

    def cell_dir(self, cell: Cell) -> Path:
        """The folder of ``cell``'s outputs."""
        return self.out / "cells" / cell.name

    def finished(self, cell: Cell) -> Outcome | None:
        """The recorded outcome of ``cell`` if it finished with the same fingerprint."""
        record_path = self.cell_dir(cell) / CELL_RECORD
        try:
            record = json.loads(record_path.read_text(encoding="utf-8"))
            if record.get("fingerprint") != cell.fingerprint(self.digests):
                return None
            report: dict[str, Any] = {}
            if record["status"] == "done":
                report = json.loads((self.cell_dir(cell) / "report.json").read_text("utf-8"))
            return Outcome(
                cell, record["status"], float(record["seconds"]), record["error"], report
            )
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def run(self) -> list[Path]:
        """Run every cell not finished yet; write the tables and the figure."""
        self.out.mkdir(parents=True, exist_ok=True)
        todo: list[Cell] = []
        for cell in self.cells:
            outcome = self.finished(cell)
            if outcome is None:
                todo.append(cell)
            else:
                self.outcomes[cell.name] = outcome
        self.skipped = len(self.cells) - len(todo)
        written = [self._write_info()]
        if todo:
            started = time.perf_counter()
            with self._client() as client:
                self.cluster_seconds = time.perf_counter() - started
                self._run_on(client, todo)
        written += self.write_tables()
        written.append(self.draw())
        return written

    @contextlib.contextmanager
    def _client(self) -> Iterator[Client]:
        import logging

        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            try:
                client = Client(self.scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise UserError(
                    f"cannot reach the Dask scheduler at {self.scheduler}: {exc}."
                ) from None
            with client:
                yield client
            return
        with (
            LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            yield client

    def _run_on(self, client: Client, todo: list[Cell]) -> None:
        from distributed import as_completed

        futures = {
            client.submit(
                run_cell, list(c.argv), dict(c.inputs), key=f"cell-{c.name}-{k}", pure=False
            ): c
            for k, c in enumerate(todo)
        }
        done = failed = 0
        with tqdm(
            total=len(self.cells),
            initial=self.skipped,
            unit="cell",
            desc="sweep",
            disable=not self.progress,
        ) as bar:
            bar.set_postfix(running=min(len(todo), self.workers), done=self.skipped, failed=0)
            for future in as_completed(futures):
                cell = futures[future]
                try:
                    result = future.result()
                except Exception as exc:  # the worker died or the task could not run
                    result = {
                        "status": "failed",
                        "seconds": 0.0,
                        "error": f"the cell did not run: {type(exc).__name__}: {exc}",
                        "stderr": "",
                        "files": {},
                        "exit": None,
                    }
                outcome = self._record(cell, result)
                done += outcome.status == "done"
                failed += outcome.status == "failed"
                self.write_tables()
                left = len(todo) - done - failed
                bar.set_postfix(
                    running=min(left, self.workers),
                    done=self.skipped + done,
                    failed=failed,
                    refresh=False,
                )
                bar.update(1)

    def _record(self, cell: Cell, result: Mapping[str, Any]) -> Outcome:
        """Write a finished cell's files, then its record, atomically."""
        folder = self.cell_dir(cell)
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        for relative, data in result["files"].items():
            target = folder / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            write_bytes(target, data)
        report: dict[str, Any] = {}
        status: Status = result["status"]
        error = str(result["error"])
        if status == "done":
            try:
                report = json.loads((folder / "report.json").read_text("utf-8"))
            except (OSError, ValueError):
                status, error = "failed", "the cell wrote no readable report.json"
        write_json(
            folder / CELL_RECORD,
            {
                "fingerprint": cell.fingerprint(self.digests),
                "status": status,
                "exit": result.get("exit"),
                "seconds": round(float(result["seconds"]), 3),
                "error": error,
                "argv": ["viewatlas", *cell.argv],
                "axes": cell.axes,
                "stderr": result.get("stderr", ""),
            },
        )
        outcome = Outcome(cell, status, float(result["seconds"]), error, report)
        self.outcomes[cell.name] = outcome
        return outcome

    def _write_info(self) -> Path:
        spec_text = read_text(self.spec_path, "sweep spec", UserError)
        return write_json(
            self.out / "sweep.json",
            {
                "viewatlas": viewatlas.__version__,
                "command": self.command,
                "spec": str(self.spec_path),
                "spec_text": spec_text,
                "job": self.spec.job,
                "cells": len(self.cells),
                "cluster": self.scheduler or f"LocalCluster({self.workers} workers)",
            },
        )

    # -- results -------------------------------------------------------------------------------

    def rows(self) -> list[dict[str, Any]]:
        """One row per finished cell, in the spec's order: its axes, status, seconds, error,
        and every key of its ``report.json`` (nested tables flattened with dots, lists as
        JSON)."""
        rows = []
        for cell in self.cells:
            outcome = self.outcomes.get(cell.name)
            if outcome is None:
                continue
            row: dict[str, Any] = {"cell": cell.name, "job": self.spec.job, **cell.axes}
            row.update(status=outcome.status, seconds=round(outcome.seconds, 3))
            row["error"] = outcome.error
            row.update(flatten(outcome.report))
            rows.append(row)
        return rows

    def write_tables(self) -> list[Path]:
        """Write ``results.csv`` and ``summary.csv`` atomically."""
        rows = self.rows()
        columns: list[str] = []
        for row in rows:
            columns += [k for k in row if k not in columns]
        results = write_with(self.out / "results.csv", lambda s: _write_csv(s, columns, rows))
        summary_rows = summarise(rows, self.group_axes())
        summary_columns = [*self.group_axes(), "metric", "n", "mean", "std", "min", "max"]
        summary = write_with(
            self.out / "summary.csv", lambda s: _write_csv(s, summary_columns, summary_rows)
        )
        return [results, summary]

    def group_axes(self) -> list[str]:
        """The axes a configuration is made of: every axis but the seed."""
        axes: list[str] = []
        for cell in self.cells:
            axes += [k for k in cell.axes if k != "seed" and k not in axes]
        return axes

    def draw(self) -> Path:
        """Write ``sweep.png``."""
        from viewatlas.drawing import save_figure, sweep_figure

        rows = [r for r in self.rows() if r["status"] == "done"]
        metrics = [m for m in HEADLINE_METRICS[self.spec.job] if any(m in r for r in rows)]
        title = f"{self.spec_path.name}: {len(rows)} of {len(self.cells)} cells done"
        axes = self.group_axes()
        configuration = [a for a in axes if a not in POOLED_AXES]
        pooled = next((a for a in axes if a in POOLED_AXES), None)
        fig = sweep_figure(rows, metrics, configuration, pooled=pooled, title=title)
        return save_figure(fig, self.out / "sweep.png")


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` as ``{"a.b": 1}``; lists become JSON text."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        elif isinstance(value, list | tuple):
            flat[name] = json.dumps(value)
        else:
            flat[name] = value
    return flat


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int | float) and math.isfinite(value):
        return float(value)
    return None


def summarise(rows: Iterable[Mapping[str, Any]], axes: Sequence[str]) -> list[dict[str, Any]]:
    """Mean, sample standard deviation, min and max of every numeric metric over the seeds
    of each configuration (the cells that share every axis in ``axes``), and, when the
    configurations differ by their world, log or model too, over all of them (that axis
    ``*``)."""
    done = [r for r in rows if r.get("status") == "done"]
    skip = {"cell", "job", "status", "error", "seed", *axes}
    metrics: list[str] = []
    for row in done:
        metrics += [
            k
            for k, v in row.items()
            if k not in skip and k not in metrics and _number(v) is not None
        ]
    groupings = [tuple(axes)]
    pooled = [a for a in POOLED_AXES if a in axes]
    if pooled:
        groupings.append(tuple(a for a in axes if a not in pooled))
    summary: list[dict[str, Any]] = []
    for grouping in groupings:
        groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
        for row in done:
            groups.setdefault(tuple(row.get(a) for a in grouping), []).append(row)
        for key, members in groups.items():
            head = {a: "*" for a in axes} | dict(zip(grouping, key, strict=True))
            for metric in metrics:
                values = [v for r in members if (v := _number(r.get(metric))) is not None]
                if not values:
                    continue
                mean = sum(values) / len(values)
                var = (
                    sum((v - mean) ** 2 for v in values) / (len(values) - 1)
                    if len(values) > 1
                    else 0.0
                )
                summary.append(
                    {
                        **head,
                        "metric": metric,
                        "n": len(values),
                        "mean": mean,
                        "std": math.sqrt(var),
                        "min": min(values),
                        "max": max(values),
                    }
                )
    return summary


def _write_csv(stream: IO[str], columns: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    writer = csv.DictWriter(
        stream, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n"
    )
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})


def read_results(path: Path, *, timing: bool = True) -> list[dict[str, str]]:
    """The rows of a ``results.csv``; without the timing columns when ``timing`` is false."""
    with path.open(newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    if timing:
        return rows
    return [{k: v for k, v in r.items() if not TIMING_COLUMNS.match(k)} for r in rows]


__all__ = [
    "CELL_RECORD",
    "HEADLINE_METRICS",
    "TIMING_COLUMNS",
    "Cell",
    "Outcome",
    "Spec",
    "Sweep",
    "flatten",
    "load_spec",
    "plan",
    "read_results",
    "run_cell",
    "summarise",
]
