"""How the kit turns a registered implementation, or a bare factory, into a component.

Every slot's checks build the components they check the same way: from an
:class:`~viewatlas.core.registry.Implementation` (its factory, options dataclass and declared
capabilities) or from a bare factory (its ``Options`` and ``capabilities`` attributes, as the
``"package.module:attr"`` selection reads them), with options given as a dataclass or as a
config-like table.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from viewatlas.core.config import build_options
from viewatlas.core.errors import UserError
from viewatlas.core.registry import Implementation
from viewatlas.testing.checks import ConformanceError


@dataclass(frozen=True)
class Source:
    """What the kit builds a component from.

    Attributes:
        factory: called as ``factory(options, context)``.
        options: the options dataclass, or ``None``.
        where: how messages name it (``"sensor 'range1d'"``).
        capabilities: what it declares it can do.
    """

    factory: Callable[..., Any]
    options: type | None
    where: str
    capabilities: frozenset[str]


def source(impl_or_factory: Implementation | Callable[..., Any], slot: str) -> Source:
    """The :class:`Source` of a registered implementation or of a bare factory of ``slot``."""
    if isinstance(impl_or_factory, Implementation):
        impl = impl_or_factory
        return Source(impl.factory, impl.options, f"{impl.slot} {impl.name!r}", impl.capabilities)
    factory = impl_or_factory
    options = getattr(factory, "Options", None)
    name = getattr(factory, "__qualname__", repr(factory))
    return Source(
        factory,
        options if isinstance(options, type) else None,
        f"{slot} {name!r}",
        frozenset(getattr(factory, "capabilities", ())),
    )


def kit_options(options_type: type | None, options: object, where: str) -> Any:
    """The options to build with: the defaults for ``None``, a table checked like a config
    table, or an options object as given.

    Raises:
        ConformanceError: the table has an unknown option or a value of the wrong type.
    """
    if options is None:
        return options_type() if options_type is not None else None
    if isinstance(options, Mapping):
        try:
            return build_options(options_type, options, where)
        except UserError as exc:
            raise ConformanceError(f"{where}: {exc}") from None
    return options
