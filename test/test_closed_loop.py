"""Closed loop: a passive operator follows the cue and H falls.

tov_cue → haptic_master (operator passive: τ_h = 0, the hand yields to the cue) → slave_arm
(eq. 23) → tov_cue, with the classes the nodes run, in simulated time
(:mod:`tov_shared_control.experiments.simulation`: the node rates, no DDS). From the top grasp of
the original scene's T2 the cue must drive the grasp downhill: H is (almost) never increasing
while the cue follows ∇H, and drops by ≥ 30 %.

The loop is closed in simulated time on purpose. The same four nodes on one executor thread of
one process (this test before) closed it through the machine's schedule: a loaded machine
delayed the force loop by tens of milliseconds and the passive master, a mass on a damper pushed
by a delayed force, overshot the minimum, so H rose with the load, not with the code. The nodes'
own loop is the session's (separate processes), measured by ``tov_bench --session``.
"""
from __future__ import annotations

import numpy as np

from tov_shared_control.experiments import runner, simulation
from tov_shared_control.grasps.scene import TOP_GRASP, TOP_GRASP_Q, Scene

DURATION = 4.0  # s of simulated closed loop
RELATIVE_TOLERANCE = 1e-9  # a "non-increasing" step may rise by this much (round-off)


def test_passive_operator_follows_the_cue_and_h_decreases():
    problem = runner.problem_of(Scene.original(), "t2")
    trace = simulation.simulate(simulation.Trial(start_grasp=TOP_GRASP, duration=DURATION), runner.viper(),
                                problem.path, np.asarray(TOP_GRASP_Q), problem)
    h = np.asarray(trace.H)
    assert len(h) >= DURATION * simulation.CUE_RATE and np.all(np.isfinite(h)), f"{len(h)} cost samples"
    steps = np.diff(h)
    non_increasing = np.mean(steps <= RELATIVE_TOLERANCE * h[:-1])
    drop = 1.0 - h[-1] / h[0]
    assert non_increasing >= 0.95, (f"{non_increasing:.3f} of the steps non-increasing (largest rise "
                                    f"{np.max(steps / h[:-1]):.2e}); H {h[0]:.4g} -> {h[-1]:.4g}")
    assert drop >= 0.30, f"H fell by {100 * drop:.1f} % only ({h[0]:.4g} -> {h[-1]:.4g})"
