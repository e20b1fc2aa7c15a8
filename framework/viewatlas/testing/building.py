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
from viewatlas.core.contracts import CommandLimits, ComponentContext
from viewatlas.core.errors import PluginError, UserError
from viewatlas.core.registry import Implementation
from viewatlas.core.seeding import rng_for
from viewatlas.host import check_contract
from viewatlas.testing.checks import ConformanceError

KIT_LIMITS = CommandLimits.for_world(100.0, 4.0, 0.03)
"""The command limits the kit builds components with: the paper's, in a workspace of 100."""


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


def component_context(slot: str, *, seed: int = 0) -> ComponentContext:
    """The context the kit builds a view encoder, heavy-change test or inverse memory with:
    :data:`KIT_LIMITS` and the generator ``rng_for(seed, slot)``."""
    return ComponentContext(KIT_LIMITS, rng_for(seed, slot))


def build(
    impl_or_factory: Implementation | Callable[..., Any],
    slot: str,
    context: object,
    options: object = None,
    *,
    needs: str,
    on: str = "",
) -> Any:
    """Build a component of ``slot`` the way a run would, for checking it.

    Args:
        impl_or_factory: a registered implementation, or a bare factory.
        slot: its slot.
        context: what its factory gets besides the options.
        options: an options instance, a mapping of option values (checked like a config
            table), or ``None`` for the defaults.
        needs: the sentence that says what the slot's contract needs, added to the message
            when a member is missing (``"A view encoder needs encode(view)."``).
        on: what it is built on, for the message (``" on run.log"``), if anything.

    Raises:
        ConformanceError: the factory raised, or built something that misses a member of
            the slot's Protocol.
    """
    src = source(impl_or_factory, slot)
    opts = kit_options(src.options, options, src.where)
    try:
        built = src.factory(opts, context)
    except Exception as exc:
        reason = f"{type(exc).__name__}: {str(exc).rstrip('. ')}"
        raise ConformanceError(
            f"{src.where} does not build{on}: factory(options, context) raised {reason}; it "
            f"must build from its default options and a {type(context).__name__}."
        ) from None
    try:
        check_contract(slot, src.where, built)
    except PluginError as exc:
        raise ConformanceError(f"{exc} {needs}") from None
    return built
