"""package.xml is the one place of the version and the maintainer; it declares what the tests use."""
from __future__ import annotations

import ast
import re
from pathlib import Path
from xml.etree import ElementTree

import tov_shared_control

REPO = Path(__file__).resolve().parent.parent
MANIFEST = ElementTree.parse(REPO / "package.xml").getroot()
# third-party modules the tests import -> their rosdep keys
TEST_MODULES = {"pytest": "python3-pytest", "hypothesis": "python3-hypothesis",
                "mcap_ros2": "python3-mcap-ros2-support"}


def test_the_version_is_written_once_in_package_xml():
    version = MANIFEST.findtext("version")
    assert re.fullmatch(r"\d+\.\d+\.\d+", version)
    assert tov_shared_control.__version__ == version
    setup_call = next(node for node in ast.walk(ast.parse((REPO / "setup.py").read_text()))
                      if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "setup")
    keywords = {k.arg: k.value for k in setup_call.keywords}
    for name in ("version", "maintainer", "maintainer_email", "license"):
        assert not isinstance(keywords[name], ast.Constant), f"setup.py writes {name} itself"
    literal = re.compile(rf"['\"]{re.escape(version)}['\"]")
    sources = [p for p in (REPO / "tov_shared_control").rglob("*.py")] + [REPO / "setup.py"]
    assert not [p for p in sources if literal.search(p.read_text())]


def test_maintainer_is_a_project_role_address():
    maintainer = MANIFEST.find("maintainer")
    assert maintainer.text.strip() and re.fullmatch(r"[\w.+-]+@[\w-]+(\.[\w-]+)+", maintainer.get("email"))


def test_test_depends_cover_what_the_tests_import_and_pytest_timeout():
    test_depends = {element.text for element in MANIFEST.findall("test_depend")}
    imported = set()
    for path in (REPO / "test").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split(".")[0])
    assert {TEST_MODULES[m] for m in imported & set(TEST_MODULES)} <= test_depends
    assert "--timeout" in (REPO / "pytest.ini").read_text() and "python3-pytest-timeout" in test_depends
