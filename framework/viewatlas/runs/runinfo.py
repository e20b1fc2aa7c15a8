"""What every run records in its output folder: the resolved config, the seed, the plugins.

``config.toml`` is the fully resolved configuration, every selected plugin's options included
with their defaults, so ``--config OUT/config.toml`` repeats the run. ``run.json`` holds the
seed, the command, the world, and each slot's plugins with their distributions and versions.
"""

from __future__ import annotations

import dataclasses
import platform
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from viewatlas import __version__
from viewatlas.core.atomic import write_json, write_text
from viewatlas.core.config import Config, build_options
from viewatlas.core.slots import MULTI_SLOTS, SLOTS
from viewatlas.host import PluginHost
from viewatlas.world.world import World

RUN_FILE = "run.json"
CONFIG_FILE = "config.toml"
PLUGIN_DEFAULTS = "the defaults of the selected plugins"


def resolved_config(config: Config, host: PluginHost) -> Config:
    """``config`` with every selected plugin's options filled in with their defaults.

    Raises:
        ConfigError: an option the selected plugin does not have.
        PluginError: a selected plugin name that no plugin registers.
    """
    values: dict[str, Any] = {}
    for slot in SLOTS:
        for name in config.selected(slot):
            impl = host.implementation(slot, name)
            table = config.plugin_table(slot, name)
            options = build_options(impl.options, table, f"{slot} {name!r}")
            if options is None:
                continue
            for key, value in dataclasses.asdict(options).items():
                if key in table:
                    continue
                dotted = f"{slot}.{name}.{key}" if slot in MULTI_SLOTS else f"{slot}.{key}"
                values[dotted] = list(value) if isinstance(value, tuple) else value
    return config.with_values(values, source=PLUGIN_DEFAULTS) if values else config


def world_record(world: World) -> dict[str, Any]:
    """What ``run.json`` records of a run's world: its name and the file it came from."""
    return {"name": world.name, "source": str(world.source) if world.source else None}


def write_run_info(
    out_dir: Path,
    config: Config,
    host: PluginHost,
    *,
    command: Sequence[str],
    plugins: Mapping[str, Any],
    world: Mapping[str, Any],
) -> list[Path]:
    """Write ``config.toml`` and ``run.json`` into ``out_dir`` atomically; return their paths."""
    resolved = resolved_config(config, host)
    header = (
        "# The fully resolved configuration of this run, written by viewatlas "
        f"{__version__}.\n# Repeat the run with: --config {CONFIG_FILE}\n\n"
    )
    config_path = write_text(out_dir / CONFIG_FILE, header + resolved.to_toml())
    info = {
        "viewatlas": __version__,
        "command": list(command),
        "seed": config.seed,
        "world": dict(world),
        "plugins": dict(plugins),
        "config_sources": sorted(set(config.sources.values())),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
    run_path = write_json(out_dir / RUN_FILE, info)
    return [config_path, run_path]


def describe_plugins(host: PluginHost, names: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """The plugins of a run, per slot: for each chosen name its plugin, module, distribution
    and version (what ``run.json`` and model files record)."""
    described: dict[str, Any] = {}
    for slot, chosen in names.items():
        entries = []
        for name in chosen:
            impl = host.implementation(slot, name)
            entries.append(
                {
                    "name": name,
                    "plugin": impl.provenance.plugin,
                    "module": impl.module,
                    "distribution": impl.provenance.distribution,
                    "version": impl.provenance.version,
                }
            )
        described[slot] = entries
    return described
