"""A colcon build of the package installs every executable where ``ros2 run`` looks for it.

The package files are copied into a fresh workspace ``src/``; colcon (from this Python
environment, with its own COLCON_HOME so no user defaults apply) builds it into
``build/`` and ``install/``. The installed ``tov_eval`` is then found through the ament index
of the install prefix, the way ``ros2 run tov_shared_control tov_eval`` resolves it, and
run from outside the checkout in the environment of ``install/setup.sh``.
"""
from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.geometry.path import ObjectPath
from tov_shared_control.resources import robot_file
from tov_shared_control.grasps.scene import TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem

REPO = Path(__file__).resolve().parent.parent
PACKAGE = "tov_shared_control"
PACKAGE_FILES = ("package.xml", "setup.py", "setup.cfg", "resource", PACKAGE, "config")
# docs/design.md §4: nodes and tools.
DESIGN_EXECUTABLES = {"haptic_master_sim", "slave_arm_sim", "slave_arm_bridge", "path_provider", "tov_cue_node",
                      "tov_foxglove", "tov_session", "tov_replay", "tov_eval", "tov_bench", "tov_experiment"}
BUILD_TIMEOUT = 90.0
# Variables of an outer ROS or colcon environment that would leak into the workspace.
OUTER = ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH", "PYTHONPATH", "COLCON_HOME",
         "COLCON_LOG_PATH", "COLCON_DEFAULTS_FILE", "COLCON_EXTENSION_BLOCKLIST")


def setup_py_executables() -> set[str]:
    """The keys of the EXECUTABLES dict in setup.py (read, not run: running it would call setup())."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "EXECUTABLES" for t in node.targets):
            return set(ast.literal_eval(node.value))
    raise AssertionError("setup.py has no EXECUTABLES mapping")


def clean_environment(**extra: str) -> dict[str, str]:
    env = {key: value for key, value in os.environ.items() if key not in OUTER}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.update(extra)
    return env


@pytest.fixture(scope="module", params=["install", "symlink-install"])
def workspace(request, tmp_path_factory) -> Path:
    """A built workspace: a plain install, and a --symlink-install (what developers use)."""
    root = tmp_path_factory.mktemp(f"colcon_{request.param}")
    source = root / "src" / PACKAGE
    source.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in PACKAGE_FILES:
        origin = REPO / name
        if origin.is_dir():
            shutil.copytree(origin, source / name, ignore=ignore)
        else:
            shutil.copy2(origin, source / name)
    # Mark the workspace's copy of T2 (same start, lower end) to tell its config from the checkout's.
    t2 = source / "config" / "trajectories" / "t2.yaml"
    path = yaml.safe_load(t2.read_text())
    path["waypoints"][-1]["position"][2] -= 0.05
    t2.write_text(yaml.safe_dump(path))

    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.is_file(), "colcon-core is not installed in this Python environment"
    done = subprocess.run(
        [str(colcon), "build", "--base-paths", "src", "--build-base", "build", "--install-base", "install",
         "--executor", "sequential", "--event-handlers", "console_direct-",
         *(["--symlink-install"] if request.param == "symlink-install" else [])],
        cwd=root, env=clean_environment(COLCON_HOME=str(root / "colcon_home"), COLCON_LOG_PATH=str(root / "log")),
        capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    assert done.returncode == 0, f"colcon build failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return root


def in_install_environment(workspace: Path, command: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``command`` after sourcing ``install/setup.sh`` (POSIX sh), from a clean environment."""
    script = '. "$1/setup.sh" && shift && exec "$@"'
    return subprocess.run(["sh", "-c", script, "sh", str(workspace / "install"), *command], cwd=cwd,
                          env=clean_environment(), capture_output=True, text=True, timeout=60)


def test_every_executable_and_the_config_are_installed(workspace):
    executables = setup_py_executables()
    assert DESIGN_EXECUTABLES <= executables
    prefix = workspace / "install" / PACKAGE
    for name in executables:
        exe = prefix / "lib" / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"missing executable lib/{PACKAGE}/{name}"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (prefix / "share" / PACKAGE / "package.xml").is_file()
    installed = {p.name for p in (prefix / "share" / PACKAGE / "config" / "robots").glob("*.urdf")}
    assert installed == {p.name for p in (REPO / "config" / "robots").glob("*.urdf")} and installed


def test_tov_eval_runs_as_ros2_run_would_start_it(workspace, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = ("import json, os, tov_shared_control as p, tov_shared_control.resources as r;"
             "from ament_index_python.packages import get_package_prefix as g;"
             f"print(json.dumps([g('{PACKAGE}'), str(r.share_directory()), p.__file__]))")
    done = in_install_environment(workspace, [sys.executable, "-c", probe], elsewhere)
    assert done.returncode == 0, done.stderr
    package_prefix, share, module = json.loads(done.stdout)
    install = (workspace / "install").resolve()
    assert Path(package_prefix).resolve() == install / PACKAGE
    assert Path(share).resolve() == install / PACKAGE / "share" / PACKAGE
    # The workspace's package (installed, or linked to its build/src with --symlink-install).
    assert Path(module).resolve().is_relative_to(workspace.resolve())
    assert not Path(module).resolve().is_relative_to(REPO)

    executable = Path(package_prefix) / "lib" / PACKAGE / "tov_eval"
    done = in_install_environment(workspace, [str(executable), "--json", "--samples", "30"], elsewhere)
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout)
    assert record["status"] == "ok" and record["samples"] == 30
    np.testing.assert_allclose(record["q0"], TOP_GRASP_Q)
    # It read the installed T2 (the workspace's marked copy), not the checkout's.
    robot = RobotModel.from_urdf(robot_file("viper_s850"), "gripper")

    def H(trajectory: Path) -> float:
        problem = TOVProblem(robot, ObjectPath.from_yaml(trajectory), samples=30)
        return problem.evaluate(problem.grasp_at(TOP_GRASP_Q), TOP_GRASP_Q).H

    installed_t2 = install / PACKAGE / "share" / PACKAGE / "config" / "trajectories" / "t2.yaml"
    assert record["H"] == pytest.approx(H(installed_t2), rel=1e-9)
    assert abs(record["H"] - H(REPO / "config" / "trajectories" / "t2.yaml")) > 1e-3
