"""The TOML configuration: an embedded default, a user file, and ``--set`` overrides.

Layers are applied in order: the embedded ``defaults/default.toml``, then the file given with
``--config`` (only the keys it names), then each ``--set KEY=VALUE``. Every key must exist in
the default, except a component slot's options, which are checked against the options of the
selected plugin once the plugin host knows them (:func:`build_options`). Each error names the
key and where it came from.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import tomli_w
from pydantic import BaseModel, ConfigDict, create_model

from viewatlas.core.errors import ConfigError
from viewatlas.core.files import read_text
from viewatlas.core.limits import MAX_TRAINING_PAIRS, parse_guarded
from viewatlas.core.slot_tables import (
    ANCHOR_SLOT,
    OptionsTable,
    kept_options,
    merge_slot_table,
    selected_options,
    source_of,
)
from viewatlas.core.slot_tables import ANCHOR_TABLE as ANCHOR_TABLE
from viewatlas.core.slot_tables import DEFAULT_SOURCE as DEFAULT_SOURCE
from viewatlas.core.slot_tables import SET_SOURCE as SET_SOURCE
from viewatlas.core.slots import MULTI_SLOTS, SLOT_SPECS, SLOTS
from viewatlas.core.validation import (
    FINITE,
    Fraction,
    NonNegative,
    PositiveOption,
    at_most,
    first_rule_broken,
    integer,
    one_of,
    rule,
    validate_options,
)


def default_text() -> str:
    """The text of the embedded default configuration."""
    return resources.files("viewatlas").joinpath("defaults/default.toml").read_text("utf-8")


@dataclass(frozen=True)
class Config:
    """A resolved configuration: nested tables, and where each value came from."""

    data: dict[str, Any]
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def seed(self) -> int:
        """The one seed that drives every random choice."""
        return int(self.data["seed"])

    def get(self, dotted: str) -> Any:
        """The value at a dotted key such as ``"robot.max_turn_deg"``."""
        node: Any = self.data
        for part in dotted.split("."):
            node = node[part]
        return node

    def source(self, dotted: str) -> str:
        """Where the value at ``dotted`` came from (a file, ``--set`` or the default)."""
        return source_of(self.sources, dotted)

    def selected(self, slot: str) -> list[str]:
        """The implementation names selected for ``slot`` (one, or a list for multi-slots)."""
        use = self.data[slot].get("use", [] if slot in MULTI_SLOTS else "")
        if slot in MULTI_SLOTS:
            return list(use)
        return [use] if use else []

    def plugin_table(self, slot: str, name: str) -> OptionsTable:
        """The options table the config gives implementation ``name`` of ``slot``, with where
        each option was set (:class:`~viewatlas.core.slot_tables.OptionsTable`).

        For a single slot, the options of an implementation that is not selected are those
        kept under its name (:mod:`viewatlas.core.slot_tables`).
        """
        table = self.data.get(slot, {})
        if slot in MULTI_SLOTS or name != table.get("use"):
            return kept_options(table, slot, name, self.sources)
        return selected_options(table, slot, self.sources)

    def anchor_table(self) -> OptionsTable:
        """The options that differ for the heavy-change test against a neighbourhood's anchor
        (``[heavy_change.anchor]``), which compares views several commands apart; they belong
        to the selected heavy-change test."""
        table = self.data.get(ANCHOR_SLOT, {})
        return selected_options(table, ANCHOR_SLOT, self.sources, anchor=True)

    def anchor_options(self) -> OptionsTable:
        """The whole options table of the anchor instance: the selected heavy-change test's
        options with :meth:`anchor_table` over them."""
        name = str(self.data.get(ANCHOR_SLOT, {}).get("use", ""))
        return self.plugin_table(ANCHOR_SLOT, name) | self.anchor_table()

    def with_values(self, values: Mapping[str, Any], source: str = SET_SOURCE) -> Config:
        """A copy with dotted keys set (checked like ``--set``)."""
        data = copy.deepcopy(self.data)
        sources = dict(self.sources)
        for key, value in values.items():
            _set_dotted(data, key, value, source, sources)
        _check_framework_values(data, sources)
        return Config(data, sources)

    def to_toml(self) -> str:
        """The configuration as TOML text (comments are not kept)."""
        return tomli_w.dumps(self.data)


def named_config_text(name: str) -> str:
    """The text of the named configuration ``name`` shipped in the package
    (``viewatlas/defaults/<name>.toml``).

    Raises:
        ConfigError: the package ships no such configuration.
    """
    folder = resources.files("viewatlas").joinpath("defaults")
    names = sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".toml"))
    if name == "default" or name not in names:
        raise ConfigError(
            f"there is no named config {name!r}; the package ships: "
            f"{', '.join(n for n in names if n != 'default')}."
        )
    return folder.joinpath(f"{name}.toml").read_text("utf-8")


def load_config(
    path: Path | str | None = None, overrides: Sequence[str] = (), named: str | None = None
) -> Config:
    """Load the default config, then the named config ``named`` shipped in the package, then
    the file at ``path``, then each ``KEY=VALUE`` override.

    Raises:
        ConfigError: an unreadable or malformed file, an unknown key, a value of the wrong type.
    """
    data = tomllib.loads(default_text())
    sources: dict[str, str] = {}
    if named is not None:
        _merge(
            data,
            tomllib.loads(named_config_text(named)),
            f"named config {named}",
            sources,
            prefix="",
        )
    if path is not None:
        path = Path(path)
        user = _read_toml(path)
        _merge(data, user, str(path), sources, prefix="")
    parsed = [parse_override(item) for item in overrides]
    # The --set values are one layer: a slot's `use` comes first, so that the options given
    # beside it belong to the implementation it selects (viewatlas.core.slot_tables).
    parsed.sort(key=lambda kv: not _is_selection(kv[0]))
    for key, value in parsed:
        _set_dotted(data, key, value, SET_SOURCE, sources)
    _check_framework_values(data, sources)
    return Config(data, sources)


def config_over_defaults(data: Mapping[str, Any], source: str) -> Config:
    """The default config with ``data`` (a resolved config, such as a model file's) over it.

    A config written by an older viewatlas lacks the tables added since; they get their
    defaults here.

    Raises:
        ConfigError: ``data`` holds a key this viewatlas does not know, or a wrong type.
    """
    merged = tomllib.loads(default_text())
    sources: dict[str, str] = {}
    _merge(merged, data, source, sources, prefix="")
    return Config(merged, sources)


def _read_toml(path: Path) -> dict[str, Any]:
    text = read_text(path, "config file", ConfigError)
    try:
        return parse_guarded(lambda: tomllib.loads(text), f"config file {path}", ConfigError)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}.") from None


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``KEY=VALUE``; the value is read as a TOML value, or else kept as a string."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {item!r} is not of the form KEY=VALUE.")
    raw = raw.strip()
    what = f"--set {key}"
    try:
        value = parse_guarded(lambda: tomllib.loads(f"v = {raw}"), what, ConfigError)["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _is_selection(key: str) -> bool:
    """Whether a dotted key is a slot's ``use``."""
    slot, _, rest = key.partition(".")
    return slot in SLOTS and rest == "use"


def _is_plugin_area(parts: Sequence[str]) -> bool:
    """Whether a dotted key lies in a slot's plugin options (checked later, by the host)."""
    return len(parts) >= 2 and parts[0] in SLOTS and parts[1] != "use"


def _merge(
    base: dict[str, Any],
    update: Mapping[str, Any],
    source: str,
    sources: dict[str, str],
    prefix: str,
) -> None:
    for key, value in update.items():
        dotted = f"{prefix}{key}"
        parts = dotted.split(".")
        if key not in base and not _is_plugin_area(parts):
            raise ConfigError(_unknown_key(dotted, source))
        if not prefix and key in SLOTS and isinstance(value, Mapping):
            merge_slot_table(base[key], value, key, source, sources)
            continue
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _merge(base[key], value, source, sources, prefix=f"{dotted}.")
            continue
        if key in base and not _is_plugin_area(parts):
            base[key] = _coerce_like(base[key], value, dotted, source)
        else:
            base[key] = copy.deepcopy(value)
        sources[dotted] = source


def _set_dotted(
    data: dict[str, Any], key: str, value: Any, source: str, sources: dict[str, str]
) -> None:
    parts = key.split(".")
    if len(parts) >= 2 and parts[0] in SLOTS and isinstance(data.get(parts[0]), dict):
        nested: Any = value
        for part in reversed(parts[1:]):
            nested = {part: nested}
        merge_slot_table(data[parts[0]], nested, parts[0], source, sources)
        return
    node = data
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None and _is_plugin_area(parts[: i + 2]):
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(_unknown_key(key, source))
        node = child
    last = parts[-1]
    if last not in node and not _is_plugin_area(parts):
        raise ConfigError(_unknown_key(key, source))
    if last in node and not _is_plugin_area(parts):
        node[last] = _coerce_like(node[last], value, key, source)
    else:
        node[last] = value
    sources[key] = source


def _unknown_key(dotted: str, source: str) -> str:
    where = "given with --set" if source == SET_SOURCE else f"in {source}"
    return f"unknown config key {dotted!r} {where}."


def _coerce_like(default: Any, value: Any, dotted: str, source: str) -> Any:
    """Check ``value`` against the type of ``default`` (ints are accepted for floats)."""
    where = "given with --set" if source == SET_SOURCE else f"in {source}"
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, str):
        if isinstance(value, str):
            return value
    elif isinstance(default, list | tuple):
        if isinstance(value, list | tuple):
            return list(value)
    elif isinstance(default, dict):
        if isinstance(value, dict):
            return value
    else:
        return value
    raise ConfigError(
        f"config key {dotted!r} {where} must be {_type_word(default)}, not {value!r}."
    )


def _type_word(value: Any) -> str:
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list | tuple):
        return "a list"
    return "a table"


DRIVERS = ("loop", "coverage", "random", "script")
"""The drivers ``driver.use`` may name."""

DIRECTIONS = ("forward", "reverse", "both")
"""The ways ``driver.direction`` lets the loop driver go round a route."""


class _Rules(BaseModel):
    """The rules a framework table's values follow (their types are the defaults')."""

    model_config = ConfigDict(extra="ignore")


class _RobotRules(_Rules):
    # A command turns less than half round and moves less than the world's size: larger
    # limits mean nothing, and made the collision checks of training run for minutes.
    max_turn_deg: Annotated[float, at_most(180.0), rule("> 0", lambda v: v > 0), FINITE]
    max_move_fraction: Annotated[float, at_most(1.0), rule("> 0", lambda v: v > 0), FINITE]


class _CompassRules(_Rules):
    noise_deg: NonNegative


class _DriverRules(_Rules):
    use: Annotated[str, one_of(DRIVERS)]
    direction: Annotated[str, one_of(DIRECTIONS)]
    spacing: Annotated[float, rule("in (0, 0.5]", lambda v: 0 < v <= 0.5), FINITE]
    laps: Annotated[int, integer(0)]
    steps: Annotated[int, integer(0)]


class _RecordedRules(_Rules):
    limit_quantile: Fraction
    limit_margin: PositiveOption
    min_turn_deg: NonNegative
    min_move: NonNegative
    held_out_every: Annotated[int, integer(0)]
    lap_scans: Annotated[int, integer(1)]
    checkpoint_scans: Annotated[int, integer(1)]
    match_distance: NonNegative
    match_heading_deg: NonNegative
    revisit_gap: Annotated[int, integer(0)]


class _TrainingRules(_Rules):
    pairs: Annotated[int, integer(1, MAX_TRAINING_PAIRS)]
    held_out: Annotated[int, integer(0, MAX_TRAINING_PAIRS)]


_NAME = rule("a name", lambda v: isinstance(v, str))
_NAMES = rule(
    "a list of names, none twice",
    lambda v: (
        isinstance(v, list) and all(isinstance(u, str) and u for u in v) and len(set(v)) == len(v)
    ),
)


class _OneUse(_Rules):
    use: Annotated[str, _NAME]


class _ManyUse(_Rules):
    use: Annotated[list[str], _NAMES]


_FrameworkRules: type[BaseModel] = create_model(
    "_FrameworkRules",
    __base__=_Rules,
    seed=(Annotated[int, integer(0)], ...),
    robot=(_RobotRules, ...),
    compass=(_CompassRules, ...),
    driver=(_DriverRules, ...),
    training=(_TrainingRules, ...),
    recorded=(_RecordedRules, ...),
    **{s.name: (_ManyUse if s.many else _OneUse, ...) for s in SLOT_SPECS},  # type: ignore[call-overload]
)


def _check_framework_values(data: Mapping[str, Any], sources: Mapping[str, str]) -> None:
    """Check the framework's tables against their declared rules (the slots' ``use``, the
    robot's limits, the compass's noise, the driver); the first broken one is a ConfigError
    naming the key and where it was set."""
    broken = first_rule_broken(_FrameworkRules, data)
    if broken is None:
        return
    key, problem = broken
    source = sources.get(key, DEFAULT_SOURCE)
    where = "given with --set" if source == SET_SOURCE else f"in {source}"
    raise ConfigError(f"config key {key!r} {where} {problem}.")


def build_options(options_type: type | None, table: Mapping[str, Any], where: str) -> Any:
    """Build a plugin's options dataclass from its config table.

    Args:
        options_type: the dataclass the plugin registered, or ``None`` for no options.
        table: the keys the configuration gives (``use`` excluded).
        where: the slot and plugin, for error messages (for example ``"sensor 'range1d'"``).

    Raises:
        ConfigError: a key the plugin does not have, or a value of the wrong type.
    """
    origins: Mapping[str, str] = getattr(table, "origins", {})

    def set_in(key: str) -> str:  # where the config set the option, if known
        return f" ({origins[key]})" if key in origins else ""

    if options_type is None:
        if table:
            key = next(iter(table))
            raise ConfigError(
                f"unknown option {key!r} for {where}{set_in(key)}: it takes no options."
            )
        return None
    fields = {f.name: f for f in dataclasses.fields(options_type)}
    defaults = dataclasses.asdict(options_type())
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            known = ", ".join(sorted(fields)) or "none"
            raise ConfigError(
                f"unknown option {key!r} for {where}{set_in(key)}; its options are: {known}."
            )
        coerced = _coerce_like(defaults[key], value, key, f"{where}{set_in(key)}")
        if isinstance(defaults[key], tuple):
            coerced = tuple(coerced)
        values[key] = coerced
    try:
        options = options_type(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid options for {where}: {exc}") from None
    validate_options(options, where)  # the rules its fields declare
    return options
