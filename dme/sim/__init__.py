"""Closed-loop execution of scene-frame trajectories in MuJoCo: a floating parallel-jaw gripper
(:mod:`dme.sim.executor`), one scored episode on a LIBERO appliance (:mod:`dme.sim.episode`) and the evaluation
of rows of planners over many episodes (:mod:`dme.sim.evaluate`, ``dme sim-eval``)."""
