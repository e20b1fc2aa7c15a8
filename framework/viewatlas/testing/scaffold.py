"""``viewatlas new-plugin SLOT NAME``: write a plugin package that passes the kit as written.

The package holds the slot's template module (:mod:`viewatlas.testing.templates`) under the
plugin's names, a ``pyproject.toml`` that registers it through the ``viewatlas.plugins``
entry point, a ``py.typed`` marker and a test suite running the conformance kit on it with
:func:`~viewatlas.testing.parametrize_with_checks`. Its names all derive from ``NAME``
(``my-sonar``): the registered name ``my-sonar``, the distribution ``viewatlas-my-sonar``, the
module ``viewatlas_my_sonar`` and the class ``MySonar``.

Example:
    >>> import tempfile
    >>> from pathlib import Path
    >>> from viewatlas.testing.scaffold import new_plugin
    >>> folder = Path(tempfile.mkdtemp()) / "viewatlas-my-filter"
    >>> for path in new_plugin("loop_filters", "my-filter", folder):
    ...     print(path.relative_to(folder).as_posix())
    pyproject.toml
    README.md
    viewatlas_my_filter/__init__.py
    viewatlas_my_filter/py.typed
    tests/test_viewatlas_my_filter.py
"""

from __future__ import annotations

import importlib.util
import keyword
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from viewatlas.core.errors import UserError
from viewatlas.core.registry import unknown_name_message
from viewatlas.core.slots import SPECS

EXAMPLE_NAMES: dict[str, str] = {
    "sensor": "example-sensor",
    "view_encoder": "example-encoder",
    "heavy_change": "example-heavy-change",
    "inverse_memory": "example-memory",
    "loop_filters": "example-filter",
    "observers": "example-observer",
    "replay": "example-replay",
}
"""The name each slot's template registers, replaced by the plugin's own."""

NAME_PATTERN = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")
"""A plugin's name: lowercase words of letters and digits joined by hyphens."""


class ScaffoldError(UserError):
    """``new-plugin`` was given a slot, a name or a folder it cannot write a plugin for."""


@dataclass(frozen=True)
class PluginNames:
    """The names of one plugin, all derived from its registered name.

    Attributes:
        name: the registered name (``my-sonar``), what ``use`` selects.
        distribution: the package's distribution (``viewatlas-my-sonar``).
        module: the importable module (``viewatlas_my_sonar``).
        cls: the class of the component (``MySonar``).
    """

    name: str

    @property
    def distribution(self) -> str:
        """``viewatlas-NAME``."""
        return f"viewatlas-{self.name}"

    @property
    def module(self) -> str:
        """``viewatlas_`` and the name with underscores."""
        return "viewatlas_" + self.name.replace("-", "_")

    @property
    def cls(self) -> str:
        """The name's words capitalised and joined."""
        return "".join(word.capitalize() for word in self.name.split("-"))


def template(slot: str) -> str:
    """The text of ``slot``'s template module."""
    return resources.files("viewatlas.testing.templates").joinpath(f"{slot}.py").read_text("utf-8")


def render(slot: str, name: str) -> str:
    """``slot``'s template module with the names of plugin ``name`` in place of the example's."""
    example, own = PluginNames(EXAMPLE_NAMES[slot]), PluginNames(name)
    text = template(slot)
    for old, new in ((example.module, own.module), (example.cls, own.cls)):
        text = text.replace(old, new)
    return text.replace(example.name, own.name)


def select_hint(slot: str, name: str) -> str:
    """The ``--set`` that selects plugin ``name`` in ``slot``."""
    if SPECS[slot].many:
        return f"--set '{slot}.use=[\"{name}\"]'"
    return f"--set {slot}.use={name}"


def _pyproject(slot: str, names: PluginNames) -> str:
    return f"""\
# {names.distribution}: a viewatlas {slot} plugin, written by viewatlas new-plugin.
# Install it next to viewatlas (pip install .) and select it with {select_hint(slot, names.name)}.
[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "{names.distribution}"
version = "0.1.0"
description = "A viewatlas {slot} plugin."
requires-python = ">=3.11"
dependencies = ["viewatlas", "numpy>=2"]

# viewatlas finds plugins through this entry-point group; the value is the plugin module.
[project.entry-points."viewatlas.plugins"]
{names.name} = "{names.module}"

[tool.setuptools]
packages = ["{names.module}"]

[tool.setuptools.package-data]
{names.module} = ["py.typed"]

[tool.pytest.ini_options]
pythonpath = ["."]
"""


def _tests(names: PluginNames) -> str:
    return f'''\
"""The plugin's own test suite runs viewatlas's conformance kit on it."""

from __future__ import annotations

from collections.abc import Callable

import {names.module}

from viewatlas.testing import parametrize_with_checks


@parametrize_with_checks([{names.module}])
def test_{names.module}_conforms(plugin: object, check: Callable[[object], None]) -> None:
    check(plugin)
'''


def _readme(slot: str, names: PluginNames) -> str:
    select = select_hint(slot, names.name)
    direct = f"{slot}.use={names.module}:{names.cls}"
    return f"""\
# {names.distribution}

A viewatlas `{slot}` plugin registered as `{names.name}`, written by `viewatlas new-plugin`.

```sh
pip install .                            # next to viewatlas
viewatlas check-plugin {names.name}      # the conformance kit
python -m pytest tests                   # the same checks, one test each
viewatlas learn {select}
```

Without installing it, from this folder: `PYTHONPATH=. viewatlas check-plugin {names.module}`
and `PYTHONPATH=. viewatlas learn --set {direct}`.
"""


def new_plugin(slot: str, name: str, directory: Path | None = None) -> list[Path]:
    """Write the package of a ``slot`` plugin registered as ``name`` into ``directory``.

    Args:
        slot: the slot the plugin fills (``sensor``, ``heavy_change``, ...).
        name: the name it registers (lowercase words joined by hyphens).
        directory: the package's folder, new or empty; ``viewatlas-NAME`` when ``None``.

    Returns:
        The files written, in order.

    Raises:
        ScaffoldError: an unknown slot, a name that is not lowercase words joined by hyphens
            or whose class or module names are taken, or a folder that holds files already.
    """
    if slot not in SPECS:
        raise ScaffoldError(unknown_name_message("slot", slot, sorted(SPECS)))
    if not NAME_PATTERN.fullmatch(name):
        raise ScaffoldError(
            f"plugin name {name!r} must be lowercase words of letters and digits joined by "
            f"hyphens, such as 'my-sonar'."
        )
    names = PluginNames(name)
    if keyword.iskeyword(names.cls) or re.search(rf"\b{names.cls}\b", template(slot)):
        raise ScaffoldError(
            f"plugin name {name!r} would name its class {names.cls}, which the {slot} template "
            f"already uses; choose another name."
        )
    if importlib.util.find_spec(names.module) is not None:
        raise ScaffoldError(
            f"a module {names.module} can be imported already; choose another plugin name."
        )
    folder = Path(directory) if directory is not None else Path(names.distribution)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ScaffoldError(f"{folder} already exists and is not an empty folder; choose another.")
    files = {
        "pyproject.toml": _pyproject(slot, names),
        "README.md": _readme(slot, names),
        f"{names.module}/__init__.py": render(slot, name),
        f"{names.module}/py.typed": "",
        f"tests/test_{names.module}.py": _tests(names),
    }
    written = []
    for relative, text in files.items():
        path = folder / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written


__all__ = [
    "EXAMPLE_NAMES",
    "NAME_PATTERN",
    "PluginNames",
    "ScaffoldError",
    "new_plugin",
    "render",
    "select_hint",
    "template",
]
