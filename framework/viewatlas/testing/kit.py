"""The one shape of every slot check: ``check_x(impl, kit)``.

``impl`` is what is checked: a registered :class:`~viewatlas.core.registry.Implementation`, or
a bare factory ``factory(options, context)`` (its ``Options`` and ``capabilities`` attributes
read as the ``"package.module:attr"`` selection reads them). ``kit`` is the slot's
:class:`Kit`: it builds components the way a run would (:meth:`Kit.build`) and holds the
samples the checks feed them (views, codes, training pairs, candidates), made once and shared
by the slot's checks. Each check module defines its slot's kit class as ``KIT``, beside its
``CHECKS``; :func:`slot_kit` makes one.

Example:
    >>> from viewatlas.testing import slot_kit
    >>> from viewatlas.host import PluginHost
    >>> kit = slot_kit("heavy_change")
    >>> impl = PluginHost().implementation("heavy_change", "levenshtein")
    >>> test = kit.build(impl)
    >>> test.compare(kit.codes[0], kit.codes[0]).heavy
    False
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from viewatlas.core.registry import Implementation
from viewatlas.testing.building import build, component_context
from viewatlas.testing.checks import SLOT_CHECK_MODULES

if TYPE_CHECKING:
    from viewatlas.world.world import World

Checked = Implementation | Callable[..., Any]
"""What a slot check checks: a registered implementation, or a bare factory."""

UNSET: Any = object()
"""The default of :meth:`Kit.build`'s ``options``: the kit's own options."""


@functools.cache
def paper_world() -> World:
    """The embedded paper world, the kit's default world (loaded once)."""
    from viewatlas.world.world import load_world

    world: World = load_world("paper")
    return world


@dataclass(frozen=True, eq=False)
class Kit:
    """What the checks of one slot build with, and the samples they feed what they build.

    Subclasses (one per slot, in the slot's check module) name the slot, the sentence that
    says what its contract needs, how its context is made (:meth:`context`) and their samples,
    as cached properties so that they are made once per kit.

    Attributes:
        options: the options every component is built with: an options instance, a mapping
            of option values (checked like a config table), or ``None`` for the defaults.
        seed: the seed components are built with, unless a check asks for another.
        world: the world the samples are made in; the paper world when ``None``.
    """

    slot: ClassVar[str] = ""
    needs: ClassVar[str] = ""
    """What the slot's contract needs, said when a member is missing."""

    options: object = None
    seed: int = 0
    world: World | None = None

    @functools.cached_property
    def scene_world(self) -> World:
        """The world the samples are made in (:attr:`world`, or the paper world)."""
        return paper_world() if self.world is None else self.world

    def context(self, seed: int) -> object:
        """The context a component is built with: the kit's command limits and the generator
        ``rng_for(seed, slot)`` (:func:`~viewatlas.testing.building.component_context`)."""
        return component_context(self.slot, seed=seed)

    def built_on(self) -> str:
        """What components are built on, for messages (``" on run.log"``); nothing here."""
        return ""

    def build(self, impl: Checked, *, seed: int | None = None, options: object = UNSET) -> Any:
        """Build a component of the slot from ``impl`` the way a run would.

        Args:
            impl: a registered implementation, or a bare factory.
            seed: the seed of its context; the kit's :attr:`seed` when ``None``.
            options: options other than the kit's :attr:`options`.

        Raises:
            ConformanceError: the factory raised, or built something that misses a member of
                the slot's Protocol.
        """
        return build(
            impl,
            self.slot,
            self.context(self.seed if seed is None else seed),
            self.options if options is UNSET else options,
            needs=self.needs,
            on=self.built_on(),
        )


def slot_kit(slot: str, **fields: Any) -> Kit:
    """The kit of ``slot``, made with ``fields`` (``options``, ``seed``, ``world`` and the
    slot kit's own fields).

    Raises:
        ValueError: no slot is named ``slot``.
    """
    if slot not in SLOT_CHECK_MODULES:
        names = ", ".join(SLOT_CHECK_MODULES)
        raise ValueError(f"no slot named {slot!r}; the slots are: {names}")
    kit_class: type[Kit] = importlib.import_module(SLOT_CHECK_MODULES[slot]).KIT
    return kit_class(**fields)


__all__ = ["UNSET", "Checked", "Kit", "paper_world", "slot_kit"]
