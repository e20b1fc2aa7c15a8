"""viewatlas: coordinate-free navigation knowledge from a flow of input views.

A robot with a 1D range sensor moves through a static 2D world. From the flow of its views
viewatlas builds, without coordinates, an atlas of neighbourhoods of reference views
(Generation of Non-Coordinate Navigation Knowledge from a Flow of Input Views).

The public face is small:

- :mod:`viewatlas.contracts`: the payloads (:class:`~viewatlas.contracts.View`,
  :class:`~viewatlas.contracts.Command`) and the typed contract of every component slot;
- :mod:`viewatlas.hookspecs` and :class:`viewatlas.host.PluginHost`: the plugin system;
- :mod:`viewatlas.config`: the TOML configuration;
- :mod:`viewatlas.sim`: the simulator side, the only part that knows poses;
- :mod:`viewatlas.learning`: the learning side, which never imports the simulator;
- :mod:`viewatlas.testing`: the conformance kit for plugin authors.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("viewatlas")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
