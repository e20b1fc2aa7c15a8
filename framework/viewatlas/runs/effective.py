"""The options in effect for every slot, where each came from, written as TOML.

This is what ``viewatlas plugins`` prints: for each slot (in the order of a step's data flow)
its contract and its implementations, then the table a run uses, in the order the
implementations apply (a list slot's in its ``use`` order). Every value is the one a run
builds the component with: the config's, or else the plugin's own default; a comment says
which (``plugin default``, ``default config``, ``--config FILE``, ``--set``). Everything that
is not a value is a comment, so the text is a config file that ``--config`` reads back.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import tomli_w

from viewatlas.core.config import Config, build_options
from viewatlas.core.errors import UserError
from viewatlas.core.registry import unknown_name_message
from viewatlas.core.slot_tables import ANCHOR_SLOT, ANCHOR_TABLE, DEFAULT_SOURCE, SET_SOURCE
from viewatlas.core.slots import SLOT_SPECS, SlotSpec
from viewatlas.host import PluginHost

PLUGIN_DEFAULT = "plugin default"
"""The origin of a value the config does not give: the plugin's options dataclass default."""

_COLUMN = 32
"""The column the origin comments start at, when the value leaves room."""


@dataclass(frozen=True)
class Setting:
    """One option in effect: its key, its value and where it came from."""

    key: str
    value: Any
    origin: str


def origin_label(source: str) -> str:
    """How the listing names where a value came from."""
    if source == DEFAULT_SOURCE:
        return "default config"
    if source == SET_SOURCE:
        return "--set"
    if source.startswith("named config "):
        return source
    return f"--config {source}"


def toml_value(value: Any) -> str:
    """``value`` as an inline TOML value (lists on one line)."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def toml_key(key: str) -> str:
    """``key`` as a TOML key: bare when it can be, else quoted."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else tomli_w.dumps({key: 0}).split(" =")[0]


def _line(key: str, value: Any, comment: str) -> str:
    text = f"{toml_key(key)} = {toml_value(value)}"
    return f"{text:<{_COLUMN}} # {comment}" if comment else text


def options_in_effect(
    config: Config, host: PluginHost, slot: str, name: str, *, anchor: bool = False
) -> list[Setting]:
    """The options implementation ``name`` of ``slot`` is built with, each with its origin
    (the anchor instance's with ``anchor``).

    Raises:
        ConfigError: the config gives an option the implementation does not have, or a value
            of the wrong type.
        PluginError: no plugin registers ``name``.
    """
    impl = host.implementation(slot, name)
    table = config.anchor_options() if anchor else config.plugin_table(slot, name)
    options = build_options(impl.options, table, f"{slot} {name!r}")
    if options is None:
        return []
    own = config.anchor_table() if anchor else table
    settings = []
    for key, value in dataclasses.asdict(options).items():
        if key in own:
            origin = origin_label(config.source(_dotted(config, slot, name, key, anchor)))
        else:
            origin = PLUGIN_DEFAULT
        settings.append(Setting(key, value, origin))
    return settings


def _dotted(config: Config, slot: str, name: str, key: str, anchor: bool) -> str:
    spec = next(s for s in SLOT_SPECS if s.name == slot)
    if anchor:
        return f"{slot}.{ANCHOR_TABLE}.{key}"
    if spec.many or config.data[slot].get("use") != name:
        return f"{slot}.{name}.{key}"
    return f"{slot}.{key}"


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def describe_slot(config: Config, host: PluginHost, spec: SlotSpec) -> list[str]:
    """The lines of one slot: its contract and implementations as comments, then its table."""
    slot = spec.name
    registry = host.registry(slot)
    selected = config.selected(slot)
    kind = "an ordered list, applied in order" if spec.many else "one implementation"
    lines = [
        f"# {slot}: {spec.summary} ({kind})",
        f"#   contract {spec.protocol_ref}; a factory gets (options, {spec.context_ref})",
    ]
    if not len(registry):
        lines.append("#   (no implementation registered)")
    for impl in registry:
        mark = "*" if impl.name in selected else " "
        prov = impl.provenance
        dist = f"{prov.distribution} {prov.version}" if prov.distribution else "no distribution"
        summary = f": {impl.summary}" if impl.summary else ""
        lines.append(f"#   {mark} {impl.name:<18} {impl.module} [{dist}]{summary}")
    lines.append(f"[{slot}]")
    use: Any = selected if spec.many else (selected[0] if selected else "")
    lines.append(_line("use", use, origin_label(config.source(f"{slot}.use"))))
    for position, name in enumerate(selected, start=1):
        if spec.many:
            lines += ["", f"[{slot}.{toml_key(name)}]  # applied {_ordinal(position)}"]
        lines += _settings_lines(config, host, slot, name, registry.names())
        if slot == ANCHOR_SLOT and config.anchor_table():
            lines += [
                "",
                f"[{slot}.{ANCHOR_TABLE}]  # the second instance, against a neighbourhood's "
                "anchor: these over the options above",
            ]
            lines += _settings_lines(config, host, slot, name, registry.names(), anchor=True)
    lines += _kept_lines(config, spec)
    return lines


def _settings_lines(
    config: Config,
    host: PluginHost,
    slot: str,
    name: str,
    available: list[str],
    *,
    anchor: bool = False,
) -> list[str]:
    if ":" not in name and name not in available:
        return [f"# ! {unknown_name_message(slot, name, available)}"]
    try:
        settings = options_in_effect(config, host, slot, name, anchor=anchor)
    except UserError as exc:
        return [f"# ! {exc}"]
    if anchor:
        own = config.anchor_table()
        settings = [s for s in settings if s.key in own]
    return [_line(s.key, s.value, s.origin) for s in settings]


def _kept_lines(config: Config, spec: SlotSpec) -> list[str]:
    """The options kept for implementations that are not selected, commented out."""
    table = config.data.get(spec.name, {})
    selected = config.selected(spec.name)
    lines = []
    for name, sub in table.items():
        if name == "use" or name in selected or not isinstance(sub, Mapping):
            continue
        if not spec.many and name == ANCHOR_TABLE:
            continue
        kept = _flatten(sub)
        if not kept:
            continue
        lines.append(f"# not in effect: kept for {name!r} until it is selected")
        for key, value in kept.items():
            dotted = f"{spec.name}.{name}.{key}"
            comment = origin_label(config.source(dotted))
            lines.append(f"#   {dotted} = {toml_value(value)}  # {comment}")
    return lines


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def describe_effective(config: Config, host: PluginHost) -> str:
    """The whole listing of ``viewatlas plugins``: every slot, as TOML with comments."""
    lines = [
        "# Every slot, its implementations (* selected) and the options in effect, as TOML.",
        "# Each value's comment says where it came from: plugin default, default config,",
        "# --config FILE or --set. Read back with --config, this text gives the same run.",
    ]
    for spec in SLOT_SPECS:
        lines += ["", *describe_slot(config, host, spec)]
    return "\n".join(lines) + "\n"


__all__ = [
    "PLUGIN_DEFAULT",
    "Setting",
    "describe_effective",
    "describe_slot",
    "options_in_effect",
    "origin_label",
    "toml_key",
    "toml_value",
]
