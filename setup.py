"""ament_python package definition of tov_shared_control."""
from pathlib import Path
from xml.etree import ElementTree

from setuptools import find_packages, setup

PACKAGE = "tov_shared_control"
HERE = Path(__file__).resolve().parent
MANIFEST = ElementTree.parse(HERE / "package.xml").getroot()  # the version and maintainer are written there only
MAINTAINER = MANIFEST.find("maintainer")


def _data_tree(folder: str) -> list[tuple[str, list[str]]]:
    """Install every file under ``folder`` into share/<package>/<folder>, keeping sub-folders."""
    entries: dict[str, list[str]] = {}
    for path in sorted((HERE / folder).rglob("*")):
        if path.is_file():
            relative = path.relative_to(HERE)
            entries.setdefault(f"share/{PACKAGE}/{relative.parent}", []).append(str(relative))
    return sorted(entries.items())


EXECUTABLES = {
    "haptic_master_sim": "nodes.haptic_master",
    "slave_arm_sim": "nodes.slave_arm",
    "slave_arm_bridge": "nodes.slave_arm_bridge",
    "path_provider": "nodes.path_provider",
    "tov_cue_node": "nodes.tov_cue",
    "tov_session": "session.cli",
    "tov_replay": "session.replay",
    "tov_foxglove": "session.foxglove_node",
    "tov_eval": "cli.eval",
    "tov_bench": "cli.bench",
    "tov_experiment": "experiments.cli",
}

setup(
    name=PACKAGE,
    version=MANIFEST.findtext("version"),
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *_data_tree("config"),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer=MAINTAINER.text,
    maintainer_email=MAINTAINER.get("email"),
    description="Task-oriented velocity manipulability force cues for haptic shared-control grasping.",
    license=MANIFEST.findtext("license"),
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            f"{exe} = {PACKAGE}.{module}:main" for exe, module in EXECUTABLES.items()
        ],
    },
)
