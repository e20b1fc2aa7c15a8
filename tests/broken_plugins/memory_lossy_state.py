"""Broken memory: state() rounds what was learned, so a loaded memory estimates otherwise."""

from __future__ import annotations

from typing import Any

import numpy as np

from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def state(self) -> dict[str, Any]:
        """The state with the memory rounded to two decimals, "to keep the model file small"."""
        state = super().state()
        state["memory"] = np.round(np.asarray(state["memory"]), 2).tolist()
        return state


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("lossy", Broken, options=KohonenOptions)
