"""The jobs: ``learn``, ``replay`` and ``navigate``, the session that wires a world, a robot
and a learner together, the memory's training, and the ``run.json`` every run writes.
"""
