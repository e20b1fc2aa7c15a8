"""Ground truth and what is measured with it: the evaluation of the atlas against poses, the
supervisor's oracle, reference trajectories of recorded logs, the loop-closure log and the
geodesic distance. Only observers, runs and images use it; the learner never does.
"""
