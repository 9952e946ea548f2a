"""config/foxglove/session.json: a Foxglove layout whose panels read topics and fields of our contract."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from tov_shared_control.contract import COST, CUE_WRENCH, MARKERS, ROBOT_DESCRIPTION, TOPICS
from tov_shared_control.session.bag import message_class

LAYOUT = Path(__file__).resolve().parent.parent / "config" / "foxglove" / "session.json"
CONTRACT = {name: spec.type for name, spec in TOPICS.items()}
# Panel types of Foxglove's layout format (the part of a panel id before "!")
PANEL_TYPES = {"3D", "Plot", "DiagnosticSummary", "DiagnosticStatusPanel"}


@pytest.fixture(scope="module")
def layout() -> dict:
    return json.loads(LAYOUT.read_text())


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) == {"direction", "splitPercentage", "first", "second"} and node["direction"] in ("row", "column")
    return leaves(node["first"]) + leaves(node["second"])


def field_exists(type_name: str, fields: list[str]) -> bool:
    kind = message_class(type_name)
    for name in fields:
        types = kind.get_fields_and_field_types()
        if name not in types:
            return False
        if types[name] in ("double", "float"):
            return True
        kind = message_class(types[name].replace("/", "/msg/"))
    return False


def test_layout_has_the_sections_foxglove_imports_and_every_panel_is_placed(layout):
    assert {"configById", "layout", "globalVariables"} <= set(layout)
    assert sorted(leaves(layout["layout"])) == sorted(layout["configById"])
    assert {panel.split("!")[0] for panel in layout["configById"]} == PANEL_TYPES


def test_3d_panel_draws_the_robot_from_robot_description_in_the_world_frame(layout):
    (scene,) = [c for p, c in layout["configById"].items() if p.startswith("3D!")]
    assert scene["followTf"] == "world"
    urdf = [layer for layer in scene["layers"].values() if layer["layerId"] == "foxglove.Urdf"]
    assert [(layer["sourceType"], layer["topic"]) for layer in urdf] == [("topic", ROBOT_DESCRIPTION)]
    assert MARKERS in scene["topics"] and set(scene["topics"]) <= set(CONTRACT)
    for frame in scene["transforms"]:
        assert frame.removeprefix("frame:") in {"world", "gripper", "object", "master_base"}


def test_plots_and_diagnostics_read_existing_topics_and_fields(layout):
    plotted = []
    for panel, config in layout["configById"].items():
        if panel.startswith("Plot!"):
            for path in config["paths"]:
                topic, *fields = path["value"].split(".")
                assert topic in CONTRACT, path["value"]
                assert field_exists(CONTRACT[topic], fields), path["value"]
                plotted.append(topic)
        elif panel.startswith("Diagnostic"):
            assert CONTRACT[config["topicToRender"]] == "diagnostic_msgs/msg/DiagnosticArray"
    assert {COST, CUE_WRENCH} <= set(plotted)
