"""The package's entry points (``from tov_shared_control import RobotModel, …``) are the objects
of the modules that define them, and they load on first use: importing the contract alone
does not load Pinocchio (a recorder or a node that needs only topic names stays light)."""
from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import tov_shared_control


@pytest.mark.parametrize("name", tov_shared_control.__all__)
def test_every_entry_point_is_the_object_of_its_module(name):
    module = importlib.import_module(f"tov_shared_control.{tov_shared_control._PUBLIC[name]}")
    assert getattr(tov_shared_control, name) is getattr(module, name)
    assert name in dir(tov_shared_control)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="TOVProblme"):
        tov_shared_control.TOVProblme  # noqa: B018


def test_the_contract_alone_loads_no_pinocchio():
    probe = ("import sys, tov_shared_control.contract; "
             "from tov_shared_control import __version__; "
             "sys.exit('pinocchio' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", probe], timeout=60).returncode == 0
