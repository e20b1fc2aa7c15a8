"""The robot and its world, simulated or recorded: the only layer that knows the true pose
besides :mod:`viewatlas.truth`.

Worlds and their generator, the open3d scene, the simulator, the drivers, the camera, the
checks of recorded logs, and :mod:`~viewatlas.world.protocols`: the contracts of the pose-side
slots (sensor, observer, replay source). Importing the protocols or the pose loads no open3d.
:mod:`viewatlas.learning` sits beside this layer and may never import it.
"""
