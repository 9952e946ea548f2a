"""The rates table is written once in code (contract.STREAM_RATES) and agrees with the nodes'
defaults, the packaged session.yaml and the table of docs/design.md §7."""
from __future__ import annotations

import re
from pathlib import Path

import yaml

from tov_shared_control import contract
from tov_shared_control.nodes import haptic_master, path_provider, slave_arm, tov_cue
from tov_shared_control.resources import config_file

REPO = Path(__file__).resolve().parent.parent
NODE_SPECS = {contract.HAPTIC_MASTER: haptic_master.SPECS, contract.SLAVE_ARM: slave_arm.SPECS,
              contract.PATH_PROVIDER: path_provider.SPECS, contract.TOV_CUE: tov_cue.SPECS}


def default(node: str, parameter: str) -> float:
    return next(spec.default for spec in NODE_SPECS[node] if spec.name == parameter)


def test_every_rated_topic_defaults_to_its_contract_rate_in_the_node_and_in_session_yaml():
    sections = yaml.safe_load(config_file("session.yaml").read_text())
    for topic, spec in contract.TOPICS.items():
        if spec.rate_parameter is None or spec.publisher not in NODE_SPECS:
            continue
        assert default(spec.publisher, spec.rate_parameter) == spec.rate_hz, topic
        configured = sections[spec.publisher]["ros__parameters"].get(spec.rate_parameter)
        assert configured in (None, spec.rate_hz), topic
    assert default(contract.HAPTIC_MASTER, "rate") == contract.MASTER_LOOP_RATE_HZ
    assert default(contract.SLAVE_ARM, "rate") == contract.SLAVE_LOOP_RATE_HZ


def test_the_design_table_lists_the_contract_rates_in_order():
    design = (REPO / "docs" / "design.md").read_text()
    section = design[design.index("## 7."):design.index("## 8.")]
    rows = [line for line in section.splitlines() if re.match(r"\| .* \| \d+ (Hz|kHz)", line)]
    rates = [float(m.group(1)) * (1000.0 if m.group(2) == "kHz" else 1.0)
             for m in (re.search(r"\| (\d+) (Hz|kHz)", row) for row in rows)]
    assert rates == [rate for _, rate, _ in contract.STREAM_RATES]
