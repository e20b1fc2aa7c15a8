"""viewatlas: coordinate-free navigation knowledge from a flow of input views.

A robot with a 1D range sensor moves through a static 2D world. From the flow of its views
viewatlas builds, without coordinates, an atlas of neighbourhoods of reference views
(Generation of Non-Coordinate Navigation Knowledge from a Flow of Input Views).

The folders are the layers, each importing only those below it (an import-linter
``layers`` contract in ``make test`` keeps it so; ``docs/architecture.md`` tells the story):

- :mod:`viewatlas.cli`: the command line;
- :mod:`viewatlas.testing`: the conformance kit for plugin authors;
- :mod:`viewatlas.runs`: the learn, replay and navigate jobs;
- :mod:`viewatlas.host`: the pluggy host that builds every slot from the configuration;
- :mod:`viewatlas.truth`: what only the evaluation may know: ground truth, the supervisor's
  oracle, reference trajectories, the geodesic distance;
- :mod:`viewatlas.drawing`: the offscreen images that show poses;
- :mod:`viewatlas.world` (the world, the true pose, the simulator, the drivers, the sensors'
  ray casting, the protocols of pose-side plugins) beside :mod:`viewatlas.learning` (VIEWS,
  the atlas, the learner, the GT-model), which never sees a pose;
- :mod:`viewatlas.core`: the payloads and slot contracts, hook specs, registry, configuration,
  errors and atomic writing, which carry no pose.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("viewatlas")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
