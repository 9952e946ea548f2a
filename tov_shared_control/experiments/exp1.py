"""Experiment 1 (§V-A, Fig. 5): a passive operator follows the cues from a poor grasp for T2.

Along time, at the cue rate: ``H`` of the current grasp, the joint velocity integral
``∫|dq/ds| ds`` of the joint path the arm would follow from it, and the norm of the force
cue. Run once with the exact gradient (``exp1.csv``) and once with the paper's form
(``exp1_paper.csv``). The paper reports a monotonic decrease of ``H``.
"""
from __future__ import annotations

import numpy as np

from .progress import ProgressBar
from .runner import Runner
from ..geometry.lie import inverse, log3
from .trials import trial

TRAJECTORY = "t2"
COLUMNS = ("t", "H", "joint_velocity_integral", "force_norm")
GRADIENTS = ("exact", "paper")
NON_INCREASE_TOLERANCE = 1e-9
NOTICEABLE_RISE = 0.01
"""A step that raises H by more than this fraction of H is a real increase, not cycle jitter."""


def run(duration: float = 20.0, runner: Runner | None = None) -> tuple[dict[str, list[dict]], dict]:
    """``{gradient: rows}`` for the exact and the paper gradient, and how far each run moved
    the grasp from the start (translation [m], rotation [rad])."""
    runner = runner or Runner()
    bar = ProgressBar(len(GRADIENTS), "exp1")
    tables, moved = {}, {}
    for gradient in GRADIENTS:
        start = runner.scene.exp1_start
        trace = runner(trial(None, duration, True, gradient, exp1_start=start), TRAJECTORY, f"exp1_{gradient}")
        tables[gradient] = [{"t": t, "H": h, "joint_velocity_integral": j, "force_norm": f}
                            for t, h, j, f in zip(trace.t, trace.H, trace.joint_velocity_integral, trace.force_norm)]
        if trace.final_grasp is not None:
            relative = inverse(start) @ trace.final_grasp
            moved[gradient] = {"translation_m": float(np.linalg.norm(relative[:3, 3])),
                               "rotation_rad": float(np.linalg.norm(log3(relative[:3, :3])))}
        bar.update()
    bar.close()
    return tables, moved


def monotonicity(H: np.ndarray) -> dict:
    """Fraction of steps with ``H_{k+1} ≤ H_k`` (relative tolerance), the drop of H, and the
    number of steps that raise H by more than ``NOTICEABLE_RISE`` of its value."""
    H = np.asarray(H, dtype=float)
    finite = H[np.isfinite(H)]
    if len(finite) < 2:
        return {"non_increasing": float("nan"), "H_start": float("nan"), "H_end": float("nan"),
                "drop": float("nan"), "relative_drop": float("nan"), "largest_increase": float("nan"),
                "noticeable_rises": 0}
    steps = np.diff(finite)
    tolerance = NON_INCREASE_TOLERANCE * np.maximum(1.0, np.abs(finite[:-1]))
    return {"non_increasing": float(np.mean(steps <= tolerance)), "H_start": float(finite[0]),
            "H_end": float(finite[-1]), "drop": float(finite[0] - finite[-1]),
            "relative_drop": float(1.0 - finite[-1] / finite[0]),
            "largest_increase": float(max(0.0, np.max(steps))),
            "noticeable_rises": int(np.sum(steps > NOTICEABLE_RISE * np.abs(finite[:-1])))}
