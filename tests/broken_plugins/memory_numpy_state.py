"""Broken memory: state() returns numpy arrays, which json.dumps cannot write."""

from __future__ import annotations

from typing import Any

import numpy as np

from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.kohonen import Kohonen, KohonenOptions


class Broken(Kohonen):
    """The default memory with one defect."""

    def state(self) -> dict[str, Any]:
        """The state with the memory left as a numpy array."""
        state = super().state()
        state["memory"] = np.asarray(state["memory"])
        return state


@hookimpl
def viewatlas_register_inverse_memory(registry: Registry) -> None:
    """Register the broken memory."""
    registry.add("numpy-state", Broken, options=KohonenOptions)
