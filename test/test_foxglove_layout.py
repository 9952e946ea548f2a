"""config/foxglove/session.json: a Foxglove layout whose panels read topics and fields of our contract."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from tov_shared_control.contract import COST, CUE_WRENCH, MARKERS, ROBOT_DESCRIPTION, TELEOP, TOPICS
from tov_shared_control.session.bag import message_class

LAYOUT = Path(__file__).resolve().parent.parent / "config" / "foxglove" / "session.json"
CONTRACT = {name: spec.type for name, spec in TOPICS.items()}
# Panel types of Foxglove's layout format (the part of a panel id before "!")
PANEL_TYPES = {"3D", "Plot", "DiagnosticSummary", "DiagnosticStatusPanel", "Teleop"}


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


def test_teleop_panel_drives_the_master_beside_the_3d_view_within_its_speed_limit(layout):
    """The panel publishes Twist on the topic the master's teleop operator reads, each button one
    axis of it, at speeds the operator accepts, and sits beside the 3D view."""
    from tov_shared_control.nodes.haptic_master import TELEOP_DEFAULTS

    (teleop,) = [c for p, c in layout["configById"].items() if p.startswith("Teleop!")]
    assert teleop["topic"] == TELEOP and TOPICS[TELEOP].type == "geometry_msgs/msg/Twist"
    buttons = [teleop[f"{name}Button"] for name in ("up", "down", "left", "right")]
    for button in buttons:
        part, axis = button["field"].split("-")
        assert part in ("linear", "angular") and axis in "xyz"
        assert 0 < abs(button["value"]) <= (TELEOP_DEFAULTS.max_speed if part == "linear" else TELEOP_DEFAULTS.max_rate)
    assert len({b["field"] for b in buttons}) == 2  # two axes, both ways
    beside = layout["layout"]["first"]
    assert set(leaves(beside)) == {p for p in layout["configById"] if p.split("!")[0] in ("3D", "Teleop")}
