"""The simulator side: the world, the true pose, the robot, the drivers, the sensors' view of
the world, and everything that draws or evaluates with poses.

Only this package (and the observers and drivers built on it) knows where the robot is. The
learning side, :mod:`viewatlas.learning`, must never import it: an import contract in
``make test`` keeps the coordinate firewall.
"""
