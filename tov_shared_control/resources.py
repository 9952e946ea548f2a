"""Where the package's config files are: a colcon install, a pip install, or a checkout.

Order: the ament index share directory (colcon or any ROS install), then the checkout's own
``config/`` (editable installs and running from source), then ``<prefix>/share``.
"""
from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

PACKAGE = "tov_shared_control"


@lru_cache(maxsize=1)
def share_directory() -> Path:
    candidates: list[Path] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            candidates.append(Path(get_package_share_directory(PACKAGE)))
        except (PackageNotFoundError, OSError):  # OSError: no AMENT_PREFIX_PATH (not a ROS install)
            pass
    except ImportError:
        pass
    candidates.append(Path(__file__).resolve().parent.parent)
    candidates.append(Path(sys.prefix) / "share" / PACKAGE)
    for candidate in candidates:
        if (candidate / "config" / "robots").is_dir():
            return candidate
    raise FileNotFoundError(f"cannot find the {PACKAGE} config directory (looked in {candidates})")


def config_file(*parts: str) -> Path:
    return share_directory().joinpath("config", *parts)


def robot_file(name: str) -> Path:
    return config_file("robots", f"{name}.urdf")


def trajectory_file(name: str) -> Path:
    return config_file("trajectories", f"{name}.yaml")


DEFAULT_URDF = "viper_s850"
DEFAULT_TIP = "gripper"
