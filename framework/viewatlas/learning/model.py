"""The model file, ``model.json``: VIEWS, ATLAS, the trained memory, the config, the plugins.

It is written atomically (a reader sees the old file or the new one), and reading checks the
format version; a corrupt, truncated or foreign file is one clear :class:`ModelError`, and
nothing is ever written over it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from viewatlas import __version__
from viewatlas.core.atomic import write_text
from viewatlas.core.config import Config, config_over_defaults
from viewatlas.core.errors import ConfigError, UserError
from viewatlas.core.files import read_text
from viewatlas.core.limits import MAX_MODEL_BYTES, parse_guarded

MODEL_FORMAT = "viewatlas-model"
MODEL_VERSION = 1
MODEL_FILE = "model.json"
CHECKPOINT_FILE = "checkpoint.json"
"""A model of a run still in progress: ``learn`` writes one at every lap (and at the end of
training), in the format of ``model.json``, and renames it onto ``model.json`` when the run
ends well. A run that was killed leaves it behind for ``--resume``."""


class ModelError(UserError):
    """A model file is missing, corrupt, truncated, or of another format version."""


CORRUPT_CONTENT = (KeyError, TypeError, ValueError, IndexError, OverflowError)
"""What restoring a model's content (an atlas, a memory, a learner's state) raises when the
file was changed by hand or corrupted: a reader turns each into a :class:`ModelError`."""


@dataclass(frozen=True)
class Model:
    """The content of a model file.

    Attributes:
        learner: the learner's state (VIEWS, ATLAS, localisation), see ``Learner.state``.
        memory: the inverse memory's state.
        config: the resolved configuration the model was learnt with.
        plugins: the plugins used, per slot.
        run: the driving state needed to resume (steps done, laps done, statistics).
        extra: anything else a later part stores (regions of the GT-model, ...).
    """

    learner: dict[str, Any]
    memory: dict[str, Any]
    config: dict[str, Any]
    plugins: dict[str, Any]
    run: dict[str, Any]
    extra: dict[str, Any]


def save_model(path: Path | str, model: Model) -> Path:
    """Write ``model`` to ``path`` atomically; return the path."""
    data = {
        "format": MODEL_FORMAT,
        "version": MODEL_VERSION,
        "viewatlas": __version__,
        "config": model.config,
        "plugins": model.plugins,
        "run": model.run,
        "memory": model.memory,
        "learner": model.learner,
        "extra": model.extra,
    }
    return write_text(path, json.dumps(data, separators=(",", ":")) + "\n")


def load_model(path: Path | str) -> Model:
    """Read the model file at ``path`` (a file, or a run folder holding ``model.json``).

    Raises:
        ModelError: the file is missing, not JSON, truncated, or of another format version.
    """
    path = Path(path)
    if path.is_dir():
        path = path / MODEL_FILE
    text = read_text(path, "model file", ModelError, limit=MAX_MODEL_BYTES)
    try:
        data = parse_guarded(lambda: json.loads(text), f"model file {path}", ModelError)
    except json.JSONDecodeError as exc:
        raise ModelError(
            f"model file {path} is corrupt or truncated (not valid JSON at line {exc.lineno})."
        ) from None
    if not isinstance(data, Mapping) or data.get("format") != MODEL_FORMAT:
        raise ModelError(f"{path} is not a viewatlas model file.")
    if data.get("version") != MODEL_VERSION:
        raise ModelError(
            f"model file {path} has format version {data.get('version')!r}; this viewatlas "
            f"reads version {MODEL_VERSION}."
        )
    try:
        return Model(
            learner=dict(data["learner"]),
            memory=dict(data["memory"]),
            config=dict(data["config"]),
            plugins=dict(data["plugins"]),
            run=dict(data["run"]),
            extra=dict(data.get("extra", {})),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"model file {path} is incomplete: missing {exc}.") from None


def recorded_config(data: Mapping[str, Any], what: str = "the model to resume") -> Config:
    """The configuration a model (or a run's ``config.toml``) recorded, over the defaults.

    Raises:
        ModelError: ``what`` has a configuration this viewatlas cannot read.
    """
    try:
        return config_over_defaults(data, "the model's config")
    except ConfigError as exc:
        raise ModelError(f"{what} has a configuration this viewatlas cannot read: {exc}") from None


def promote_checkpoint(folder: Path) -> Path:
    """Make ``folder``'s ``checkpoint.json`` its ``model.json`` by one rename (a reader sees
    the old model or the new one); return the model's path."""
    model = folder / MODEL_FILE
    os.replace(folder / CHECKPOINT_FILE, model)
    return model


def latest_model(path: Path | str) -> tuple[Model, Path]:
    """The model to resume from ``path`` and the file it was read from.

    ``path`` is a model file, or a run folder: then the one of ``model.json`` and
    ``checkpoint.json`` that has driven further (``run.steps``; ``model.json`` on a tie), so
    that a run killed while continuing a finished one resumes from its last checkpoint.

    Raises:
        ModelError: neither file exists, or the one chosen cannot be read.
    """
    path = Path(path)
    if not path.is_dir():
        return load_model(path), path
    found = [f for f in (path / MODEL_FILE, path / CHECKPOINT_FILE) if f.is_file()]
    if not found:
        raise ModelError(f"{path} holds no {MODEL_FILE} and no {CHECKPOINT_FILE} to resume.")
    models = [(load_model(f), f) for f in found]

    def steps(model: Model) -> int:
        value = model.run.get("steps")
        return value if isinstance(value, int) and not isinstance(value, bool) else -1

    return max(models, key=lambda pair: steps(pair[0]))
