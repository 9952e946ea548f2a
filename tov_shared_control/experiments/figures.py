"""PNG figures of the experiments, drawn from their CSV rows only (headless, Agg backend)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse, Polygon  # noqa: E402

from . import exp2, exp3, two_link  # noqa: E402
from .tables import column  # noqa: E402

ELLIPSE_SCALE = 0.15
"""Drawn ellipse = ELLIPSE_SCALE × {x : xᵀ (J Jᵀ)⁻¹ x = 1} (the velocity ellipse for |q̇| = 1)."""


def _rectangle(pose: np.ndarray) -> np.ndarray:
    w, h = two_link.OBJECT_SIZE
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    return corners @ pose[:2, :2].T + pose[:2, 3]


def two_link_figure(rows: list[dict], path_rows: list[dict], file: Path) -> Path:
    """Fig. 3–4: the scene with ellipses at the best and worst grasp; a_mean and ∫|q̇| vs offset."""
    figure = plt.figure(figsize=(11, 4.8))
    scene = figure.add_subplot(1, 2, 1)
    path = two_link.half_circle_path()
    start, end = path.pose(0.0), path.pose(1.0)
    scene.add_patch(Polygon(_rectangle(start), closed=True, fc="#e06060", ec="k", alpha=0.6, label="object start"))
    scene.add_patch(Polygon(_rectangle(end), closed=True, fc="#a0703c", ec="k", alpha=0.6, label="target"))
    com = path.pose(np.linspace(0, 1, 200))[:, :2, 3]
    scene.plot(com[:, 0], com[:, 1], "k--", lw=1, label="object CoM path")
    scene.plot([0], [0], "ks", ms=8)
    for label, colour in (("best", "tab:green"), ("worst", "tab:purple")):
        picked = [r for r in path_rows if r["grasp"] == label]
        if not picked:
            continue
        x, y = column(picked, "x"), column(picked, "y")
        scene.plot(x, y, "-", color=colour, lw=1.5,
                   label=f"{label} grasp (offset {picked[0]['grasp_offset']:+.3f} m)")
        for r in picked:
            matrix = np.array([[r["jjt_xx"], r["jjt_xy"]], [r["jjt_xy"], r["jjt_yy"]]])
            values, vectors = np.linalg.eigh(matrix)
            radii = ELLIPSE_SCALE * np.sqrt(np.maximum(values, 0.0))
            angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
            scene.add_patch(Ellipse((r["x"], r["y"]), 2 * radii[1], 2 * radii[0], angle=angle,
                                    fill=False, ec=colour, lw=1))
            direction = np.array([r["ux"], r["uy"]])
            radius = ELLIPSE_SCALE / np.sqrt(direction @ np.linalg.solve(matrix, direction))
            scene.arrow(r["x"], r["y"], *(radius * direction), color="k", width=0.002, length_includes_head=True)
        first = picked[0]
        elbow = 0.5 * np.array([np.cos(first["q1"]), np.sin(first["q1"])])
        scene.plot([0, elbow[0], first["x"]], [0, elbow[1], first["y"]], "-o", color=colour, lw=3, alpha=0.5)
    scene.set_aspect("equal")
    scene.set_xlabel("x [m]")
    scene.set_ylabel("y [m]")
    scene.set_title(f"planar arm, ellipses ×{ELLIPSE_SCALE} (black: a(s) along the path)")
    scene.legend(fontsize=7, loc="lower left")
    scene.autoscale_view()
    offset = column(rows, "grasp_offset")
    top = figure.add_subplot(2, 2, 2)
    top.plot(offset, column(rows, "a_mean"), "b.-")
    top.set_ylabel("mean a(s)")
    top.grid(alpha=0.3)
    bottom = figure.add_subplot(2, 2, 4, sharex=top)
    bottom.plot(offset, column(rows, "joint_velocity_integral"), "r.-")
    bottom.set_ylabel("∫|dq/ds| ds [rad]")
    bottom.set_xlabel("grasp offset along the top edge [m]")
    bottom.grid(alpha=0.3)
    for axis in (top, bottom):
        for label, colour in (("best", "tab:green"), ("worst", "tab:purple")):
            picked = [r for r in path_rows if r["grasp"] == label]
            if picked:
                axis.axvline(picked[0]["grasp_offset"], color=colour, ls=":")
    figure.tight_layout()
    return _save(figure, file)


def exp1_figure(tables: dict[str, list[dict]], file: Path) -> Path:
    """Fig. 5: H (red) and the joint velocity integral (green) along time; the cue norm."""
    figure, (upper, lower) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                          gridspec_kw={"height_ratios": [3, 1]})
    right = upper.twinx()
    styles = {"exact": "-", "paper": "--"}
    for gradient, rows in tables.items():
        t = column(rows, "t")
        style = styles.get(gradient, ":")
        upper.plot(t, column(rows, "H"), "r" + style, label=f"H ({gradient} gradient)")
        right.plot(t, column(rows, "joint_velocity_integral"), "g" + style, label=f"∫|dq/ds| ({gradient})")
        lower.plot(t, column(rows, "force_norm"), "k" + style, label=gradient)
    upper.set_yscale("log")
    upper.set_ylabel("H (log scale)", color="r")
    right.set_ylabel("joint velocity integral [rad]", color="g")
    lines = upper.get_legend_handles_labels()
    more = right.get_legend_handles_labels()
    upper.legend(lines[0] + more[0], lines[1] + more[1], fontsize=8)
    upper.grid(alpha=0.3)
    lower.set_ylabel("|f| [N]")
    lower.set_xlabel("t [s] (session backend: since the recording started, node start-up included)")
    lower.legend(fontsize=8)
    lower.grid(alpha=0.3)
    upper.set_title("Experiment 1: passive operator following the cues (T2)")
    figure.tight_layout()
    return _save(figure, file)


def _grouped_bars(axis, rows: list[dict], measure: str, key: str, groups, label: str, scale: float = 1.0) -> None:
    """Bars of mean ± sd (finite values, times ``scale``) of ``measure`` per trajectory, one bar
    per ``(value of key, legend label, colour)`` of ``groups``."""
    names = list(dict.fromkeys(r["trajectory"] for r in rows))
    width = 0.8 / len(groups)
    for k, (value, legend, colour) in enumerate(groups):
        picked = [[scale * r[measure] for r in rows if r["trajectory"] == n and r[key] == value] for n in names]
        finite = [[x for x in v if np.isfinite(x)] for v in picked]
        means = [np.mean(v) if v else np.nan for v in finite]
        sds = [np.std(v, ddof=1) if len(v) > 1 else 0.0 for v in finite]
        axis.bar(np.arange(len(names)) + (k - (len(groups) - 1) / 2) * width, means, width, yerr=sds, capsize=4,
                 color=colour, label=legend)
    axis.set_xticks(np.arange(len(names)), [n.upper() for n in names])
    axis.set_ylabel(label)
    axis.grid(axis="y", alpha=0.3)
    axis.legend(fontsize=8)


EXP2_STYLE = {("goal", "off"): "0.7", ("goal", "paper"): "tab:blue", ("goal", "admissible"): "tab:cyan",
              ("regrasp", "off"): "0.45", ("regrasp", "paper"): "tab:orange", ("regrasp", "admissible"): "tab:red"}


def exp2_figure(rows: list[dict], file: Path) -> Path:
    """Fig. 7: mean ± sd of the joint velocity integral (left) and of H (right, log scale) per
    operator model and condition (unguided or the cue), over the trials whose final grasp has status ok."""
    figure, axes = plt.subplots(1, 2, figsize=(11, 4))
    ok = [{**r, "arm": (r.get("operator", "goal"), exp2.condition(r))} for r in rows if r.get("status", "ok") == "ok"]
    arms = list(dict.fromkeys(r["arm"] for r in ok))
    labels = {"off": "unguided", "paper": "paper's cue", "admissible": "admissible cue"}
    groups = [(arm, f"{arm[0]}, {labels.get(arm[1], arm[1])}", EXP2_STYLE.get(arm, "0.3")) for arm in arms]
    _grouped_bars(axes[0], ok, "joint_velocity_integral", "arm", groups, "joint velocity integral [rad]")
    _grouped_bars(axes[1], ok, "H", "arm", groups, "H")
    axes[1].set_yscale("log")
    figure.suptitle("Experiment 2: mean ± sd over the trials with status ok")
    figure.tight_layout()
    return _save(figure, file)


EXP3_STYLE = {"paper_cue": ("paper's cue", "0.6"), "admissible": ("admissible cue", "tab:blue"),
              "global": ("global suggestion", "tab:purple")}


def exp3_figure(rows: list[dict], file: Path) -> Path:
    """Experiment 3: mean ± sd of H, the joint velocity integral, the distance of the final
    grasp from the admissible set and the settle time, per trajectory and cue."""
    figure, axes = plt.subplots(2, 2, figsize=(11, 7))
    for axis, measure, label, scale in ((axes[0, 0], "H", "final H", 1.0),
                                        (axes[0, 1], "joint_velocity_integral", "joint velocity integral [rad]", 1.0),
                                        (axes[1, 0], "distance_to_set", "distance from the admissible set [mm]", 1e3),
                                        (axes[1, 1], "settle_time", "settle time [s] (settled trials)", 1.0)):
        _grouped_bars(axis, rows, measure, "cue", [(c, *EXP3_STYLE[c]) for c in exp3.CUES], label, scale)
    figure.suptitle("Experiment 3: mean ± sd over the trials")
    figure.tight_layout()
    return _save(figure, file)


def accuracy_figure(rows: list[dict], file: Path) -> Path:
    figure, axis = plt.subplots(figsize=(7, 3.5))
    bins = np.logspace(-13, 1, 57)
    for key, label in (("error_exact", "exact"), ("error_paper", "paper form")):
        axis.hist(np.clip(column(rows, key), 1e-13, 10), bins=bins, alpha=0.7, label=label)
    axis.set_xscale("log")
    axis.set_xlabel("relative error against central differences")
    axis.set_ylabel("grasps")
    axis.legend()
    figure.tight_layout()
    return _save(figure, file)


def _save(figure, file: Path) -> Path:
    file = Path(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(file, dpi=110)
    plt.close(figure)
    return file
