"""A slot's config table: which options belong to which implementation.

A slot's table names its implementation with ``use`` and holds that implementation's options.
Options belong to the implementation they were given for, and move with it: selecting another
implementation keeps them aside, under the implementation's name, and never hands them to the
newly selected one.

- A **single slot** (``sensor``, ``heavy_change``, ...) holds the selected implementation's
  options beside ``use`` (``[sensor] beams = 360``), and the heavy-change test's second
  instance, against a neighbourhood's anchor, in ``[heavy_change.anchor]``. The options of an
  implementation that is not selected sit in a sub-table of its name
  (``[heavy_change.overlap]``, and ``[heavy_change.overlap.anchor]``); one can be written so in
  a file too, to prepare options for an implementation another layer selects.
- A **list slot** (``loop_filters``, ``observers``) holds each implementation's options in a
  sub-table of its name (``[loop_filters.compass]``), whether it is listed or not.

The layers of a configuration are applied in order (:mod:`viewatlas.core.config`). Within one
layer, ``use`` comes first: options written beside it belong to the implementation it names,
and options a layer gives without ``use`` belong to the implementation selected so far. An
**empty table** clears what earlier layers set there: an empty ``[heavy_change.anchor]``
removes the anchor instance's own options, an empty ``[loop_filters.uniformity]`` gives that
filter its plugin's defaults again.

Options are never tables (a TOML default is a bool, int, float, str or list), so a table in a
single slot's table is the anchor table or an implementation's.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from viewatlas.core.errors import ConfigError
from viewatlas.core.slots import MULTI_SLOTS

ANCHOR_TABLE = "anchor"
"""The sub-table of ``[heavy_change]`` with the options of the anchor test's instance."""

ANCHOR_SLOT = "heavy_change"
"""The slot whose selected implementation may have a second, anchor instance."""

DEFAULT_SOURCE = "the embedded default config"
SET_SOURCE = "--set"


class OptionsTable(dict[str, Any]):
    """An implementation's options as a config gives them, and where each was set.

    ``origins[key]`` says where the value came from, for messages (``"[heavy_change.anchor]
    in the embedded default config"``, ``"--set sensor.beams"``).
    """

    origins: dict[str, str]

    def __init__(
        self, values: Mapping[str, Any] | None = None, origins: Mapping[str, str] | None = None
    ) -> None:
        super().__init__(values or {})
        self.origins = dict(origins or {})

    def __or__(self, other: Mapping[str, Any]) -> OptionsTable:  # type: ignore[override]
        merged = OptionsTable(self, self.origins)
        merged.update(other)
        merged.origins.update(getattr(other, "origins", {}))
        return merged


def where_phrase(source: str) -> str:
    """How a message says where a value was set: ``"given with --set"`` or ``"in FILE"``."""
    return "given with --set" if source == SET_SOURCE else f"in {source}"


def _origin(table: str, dotted: str, source: str) -> str:
    if source == SET_SOURCE:
        return f"--set {dotted}"
    return f"[{table}] in {source}"


def is_flat_option(key: str, value: Any) -> bool:
    """Whether ``key`` of a single slot's table is an option of the selected implementation
    (not ``use``, the anchor table or another implementation's table)."""
    return key != "use" and not isinstance(value, Mapping)


def selected_options(
    table: Mapping[str, Any], slot: str, sources: Mapping[str, str], *, anchor: bool = False
) -> OptionsTable:
    """The options the config gives the implementation selected in a single slot's ``table``
    (its anchor instance's own options with ``anchor``), with where each was set."""
    if anchor:
        sub = table.get(ANCHOR_TABLE, {})
        values = dict(sub) if isinstance(sub, Mapping) else {}
        prefix, name = f"{slot}.{ANCHOR_TABLE}", f"{slot}.{ANCHOR_TABLE}"
    else:
        values = {k: v for k, v in table.items() if is_flat_option(k, v)}
        prefix, name = slot, slot
    origins = {
        k: _origin(name, f"{prefix}.{k}", source_of(sources, f"{prefix}.{k}")) for k in values
    }
    return OptionsTable(values, origins)


def kept_options(
    table: Mapping[str, Any], slot: str, name: str, sources: Mapping[str, str]
) -> OptionsTable:
    """The options kept under ``name`` in ``table``: a list slot's sub-table, or the options of
    a single slot's implementation that is not selected."""
    sub = table.get(name, {})
    values = {
        k: v
        for k, v in (sub.items() if isinstance(sub, Mapping) else ())
        if slot in MULTI_SLOTS or k != ANCHOR_TABLE
    }
    prefix = f"{slot}.{name}"
    origins = {
        k: _origin(prefix, f"{prefix}.{k}", source_of(sources, f"{prefix}.{k}")) for k in values
    }
    return OptionsTable(values, origins)


def source_of(sources: Mapping[str, str], dotted: str) -> str:
    """Where the value at ``dotted`` came from: its own source or its nearest table's."""
    parts = dotted.split(".")
    while parts:
        key = ".".join(parts)
        if key in sources:
            return sources[key]
        parts.pop()
    return DEFAULT_SOURCE


def merge_slot_table(
    base: dict[str, Any],
    update: Mapping[str, Any],
    slot: str,
    source: str,
    sources: dict[str, str],
) -> None:
    """Apply one layer's table ``update`` of ``slot`` onto the resolved table ``base``.

    ``use`` is applied first; the options of a single slot's previous implementation are kept
    under its name, and those kept for the newly selected one come back beside ``use``.

    Raises:
        ConfigError: a list slot's table holds an option that is not in an implementation's
            sub-table.
    """
    if "use" in update:
        use = update["use"]
        if slot not in MULTI_SLOTS and isinstance(use, str) and use != base.get("use"):
            _select(base, slot, use, sources)
        base["use"] = copy.deepcopy(use)
        sources[f"{slot}.use"] = source
    for key, value in update.items():
        if key == "use":
            continue
        dotted = f"{slot}.{key}"
        if slot in MULTI_SLOTS:
            if not isinstance(value, Mapping):
                raise ConfigError(
                    f"config key {dotted!r} {where_phrase(source)} is not a table: the options "
                    f"of a {slot} implementation go in its own table, [{slot}.NAME]."
                )
            _merge_options(base, key, value, dotted, source, sources)
        elif not isinstance(value, Mapping):
            base[key] = copy.deepcopy(value)
            sources[dotted] = source
        elif key in base and not isinstance(base[key], Mapping):
            raise ConfigError(
                f"config key {dotted!r} {where_phrase(source)} is an option, not a table."
            )
        elif key == base.get("use"):  # the selected implementation's table, written by name
            if not value:
                _clear_selected(base, slot, sources)
                sources[slot] = source
            _merge_into(base, value, slot, source, sources)
        else:  # the anchor table, or the options kept for another implementation
            _merge_options(base, key, value, dotted, source, sources)


def _merge_options(
    base: dict[str, Any],
    key: str,
    value: Mapping[str, Any],
    dotted: str,
    source: str,
    sources: dict[str, str],
) -> None:
    """Merge an options table into ``base[key]``; an empty one clears it."""
    current = base.get(key)
    if not value or not isinstance(current, dict):
        _drop_sources(sources, dotted)
        current = base[key] = {}
        sources[dotted] = source
    _merge_into(current, value, dotted, source, sources)


def _merge_into(
    node: dict[str, Any],
    value: Mapping[str, Any],
    dotted: str,
    source: str,
    sources: dict[str, str],
) -> None:
    """Merge the keys of ``value`` into ``node``, whose dotted key is ``dotted``."""
    for k, v in value.items():
        if isinstance(v, Mapping):
            _merge_options(node, k, v, f"{dotted}.{k}", source, sources)
        else:
            node[k] = copy.deepcopy(v)
            sources[f"{dotted}.{k}"] = source


def _select(base: dict[str, Any], slot: str, name: str, sources: dict[str, str]) -> None:
    """Keep the options of the implementation selected so far under its name, and bring back
    those kept for ``name``."""
    old = base.get("use")
    flat = {k: v for k, v in base.items() if k == ANCHOR_TABLE or is_flat_option(k, v)}
    if isinstance(old, str) and old and flat:
        kept = base.setdefault(old, {})
        kept.update(flat)
        for k in flat:
            _move_sources(sources, f"{slot}.{k}", f"{slot}.{old}.{k}")
    for k in flat:
        del base[k]
    restored = base.pop(name, None)
    if isinstance(restored, Mapping):
        for k, v in restored.items():
            base[k] = v
            _move_sources(sources, f"{slot}.{name}.{k}", f"{slot}.{k}")
        sources.pop(f"{slot}.{name}", None)


def _clear_selected(base: dict[str, Any], slot: str, sources: dict[str, str]) -> None:
    for k in [k for k, v in base.items() if k == ANCHOR_TABLE or is_flat_option(k, v)]:
        del base[k]
        _drop_sources(sources, f"{slot}.{k}")


def _drop_sources(sources: dict[str, str], dotted: str) -> None:
    for key in [k for k in sources if k == dotted or k.startswith(f"{dotted}.")]:
        del sources[key]


def _move_sources(sources: dict[str, str], old: str, new: str) -> None:
    for key in [k for k in sources if k == old or k.startswith(f"{old}.")]:
        sources[new + key[len(old) :]] = sources.pop(key)


__all__ = [
    "ANCHOR_SLOT",
    "ANCHOR_TABLE",
    "DEFAULT_SOURCE",
    "SET_SOURCE",
    "OptionsTable",
    "kept_options",
    "merge_slot_table",
    "selected_options",
    "source_of",
    "where_phrase",
]
