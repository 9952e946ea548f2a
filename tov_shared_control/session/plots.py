"""PNG plots of a session: H and |f| over time, the paper's Fig. 5, the gripper path."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .analysis import Recomputation, SessionData


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_cost_and_cue(data: SessionData, png: str | Path, released_s: float | None = None) -> Path:
    """H (``/tov/cost``) and the cue force norm |f| (``/master/cue_wrench``) over time (s since
    the first recorded message), with the start of the operator marked: ``released_s``, when the
    session released it (the summary's), else (older bags) the master's first message."""
    plt = _pyplot()
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    top.plot(data.cost_t, data.cost, color="tab:red")
    top.set_ylabel("H")
    top.set_title("TOV cost and force cue")
    bottom.plot(data.cue_t, np.linalg.norm(data.cue[:, :3], axis=1) if len(data.cue) else [], color="tab:blue")
    bottom.set_ylabel("|f| (N)")
    bottom.set_xlabel("time (s)")
    start = released_s if released_s is not None else (data.master_twist_t[0] if len(data.master_twist_t) else None)
    for axis in (top, bottom):
        axis.grid(alpha=0.3)
        if start is not None:
            axis.axvline(start, color="gray", linestyle="--", linewidth=1)
    if start is not None:
        top.annotate("operator starts", (start, 1.0), xycoords=("data", "axes fraction"),
                     xytext=(3, -12), textcoords="offset points", fontsize="small", color="gray")
    return _save(figure, png)


def plot_cost_history(data: SessionData, recomputed: Recomputation, png: str | Path) -> Path:
    """The paper's Fig. 5: H over time (recorded and recomputed) and the joint velocity integral."""
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(8, 4.5))
    axis.plot(data.cost_t, data.cost, color="tab:red", label="H recorded (/tov/cost)")
    axis.plot(recomputed.t, recomputed.H, color="black", linestyle="--", linewidth=1, label="H recomputed")
    axis.set_xlabel("time (s)")
    axis.set_ylabel("H", color="tab:red")
    axis.grid(alpha=0.3)
    twin = axis.twinx()
    twin.plot(recomputed.t, recomputed.joint_velocity_integral, color="tab:green",
              label="joint velocity integral")
    twin.set_ylabel("∫|dq/ds| ds (rad)", color="tab:green")
    lines = axis.get_lines() + twin.get_lines()
    axis.legend(lines, [line.get_label() for line in lines], loc="upper right")
    axis.set_title("TOV cost and joint velocity integral of the current grasp")
    return _save(figure, png)


def plot_gripper_path(data: SessionData, png: str | Path) -> Path:
    """The recorded gripper path in 3D and its xy, xz, yz projections, with the object."""
    plt = _pyplot()
    figure = plt.figure(figsize=(10, 8))
    positions = data.gripper_poses[:, :3, 3]
    objects = data.object_poses[:, :3, 3]
    waypoints = (np.array([p[:3, 3] for p in data.path.waypoint_poses()])
                 if data.path is not None else np.zeros((0, 3)))
    space = figure.add_subplot(2, 2, 1, projection="3d")
    space.plot(*positions.T, color="tab:blue", label="gripper")
    if len(positions):
        space.scatter(*positions[-1], color="tab:blue", marker="o", label="final grasp")
    if len(objects):
        space.scatter(*objects[-1], color="tab:red", marker="s", label="object")
    if len(waypoints):
        space.plot(*waypoints.T, color="tab:red", linestyle=":", label="object path")
    space.set_xlabel("x (m)")
    space.set_ylabel("y (m)")
    space.set_zlabel("z (m)")
    space.legend(loc="upper left", fontsize="small")
    for slot, (i, j) in zip((2, 3, 4), ((0, 1), (0, 2), (1, 2))):
        axis = figure.add_subplot(2, 2, slot)
        axis.plot(positions[:, i], positions[:, j], color="tab:blue")
        if len(positions):
            axis.scatter(positions[-1, i], positions[-1, j], color="tab:blue")
        if len(objects):
            axis.scatter(objects[-1, i], objects[-1, j], color="tab:red", marker="s")
        if len(waypoints):
            axis.plot(waypoints[:, i], waypoints[:, j], color="tab:red", linestyle=":")
        axis.set_xlabel("xyz"[i] + " (m)")
        axis.set_ylabel("xyz"[j] + " (m)")
        axis.set_aspect("equal", adjustable="datalim")
        axis.grid(alpha=0.3)
    figure.suptitle("gripper path (world frame)")
    return _save(figure, png)


def _save(figure, png: str | Path) -> Path:
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    figure.savefig(png, dpi=110)
    _pyplot().close(figure)
    return png
