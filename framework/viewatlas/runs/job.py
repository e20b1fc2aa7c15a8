"""What the jobs share: ``learn``, ``replay`` and ``navigate`` each run as a :class:`Job`.

A job has a resolved configuration, a plugin host, an output folder and the command line
that started it. It runs as one sequence of named stages (:meth:`Job.stages`: for ``learn``,
training, learning, writing, evaluation and images), each timed into ``stage_seconds``, and
ends by writing the same records: ``report.json`` (what it measured, with ``stage_seconds``),
``config.toml`` and ``run.json`` (the resolved config, the seed, the plugins with their
versions, the world or log), all atomically.

While it runs, the job holds its output folder (:func:`viewatlas.core.folders.output_folder`):
a second process asking for the same folder is refused, and the temporary files of a run that
was killed there are removed first.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from viewatlas.core.atomic import write_json
from viewatlas.core.config import Config
from viewatlas.core.folders import output_folder
from viewatlas.host import PluginHost
from viewatlas.runs.runinfo import write_run_info

Stage = tuple[str, Callable[[], Sequence[Path] | None]]
"""A stage of a job: its name in ``stage_seconds``, and what runs it (returning the files it
wrote, if any)."""


class Job:
    """The skeleton of a job.

    Args:
        config: the resolved configuration.
        out_dir: where the outputs go.
        progress: show progress bars.
        command: the command line, recorded in ``run.json``.
    """

    def __init__(
        self, config: Config, out_dir: Path, *, progress: bool, command: Sequence[str]
    ) -> None:
        self.config = config
        self.out_dir = out_dir
        self.progress = progress
        self.command = list(command)
        self.host = PluginHost()
        self.stage_seconds: dict[str, float] = {}
        """The wall-clock seconds of each stage run so far, by name."""

    def stages(self) -> list[Stage]:
        """The job's stages, in the order they run."""
        raise NotImplementedError

    def report(self) -> dict[str, Any]:
        """What the job measured, for ``report.json``."""
        raise NotImplementedError

    def run(self) -> list[Path]:
        """Run every stage in order, timing each, then write the records (``report.json``
        with ``stage_seconds``, ``config.toml``, ``run.json``) and :meth:`finish`; return the
        files written.

        Raises:
            FolderBusyError: another process is writing into the output folder.
        """
        written: list[Path] = []
        with output_folder(self.out_dir):
            for name, stage in self.stages():
                started = time.perf_counter()
                written += stage() or ()
                seconds = time.perf_counter() - started
                self.stage_seconds[name] = self.stage_seconds.get(name, 0.0) + seconds
            report = self.report()
            report["stage_seconds"] = {k: round(v, 3) for k, v in self.stage_seconds.items()}
            written += self.write_records(report)
            return written + self.finish()

    def finish(self) -> list[Path]:
        """The last step of a run that succeeded, after the records; return the files it
        wrote. A job whose result replaces a file the user gave (``learn --resume``) writes it
        here, so that a run that fails earlier leaves that file as it was."""
        return []

    def plugins(self) -> dict[str, Any]:
        """Every plugin the job used, per slot, with its distribution and version."""
        raise NotImplementedError

    def ran_on(self) -> Mapping[str, Any]:
        """What ``run.json`` records of the world or log the job ran on."""
        raise NotImplementedError

    def write_records(self, report: Mapping[str, Any]) -> list[Path]:
        """Write ``report.json``, ``config.toml`` and ``run.json``; return their paths."""
        written = [write_json(self.out_dir / "report.json", dict(report))]
        return written + self.write_run_info()

    def write_run_info(self) -> list[Path]:
        """Write ``config.toml`` and ``run.json``; return their paths."""
        return write_run_info(
            self.out_dir,
            self.config,
            self.host,
            command=self.command,
            plugins=self.plugins(),
            world=self.ran_on(),
        )
