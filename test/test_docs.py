"""The README and docs/ stay true: short README with the two commands first, every relative link
resolves, every console command they show is installed (the tools' ``--help`` exits 0), and
every import from the package they show exists."""
from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PAGES = [REPO / "README.md", REPO / "CHANGELOG.md", REPO / "bags" / "README.md", *sorted((REPO / "docs").glob("*.md"))]
TOOLS = ("tov_session", "tov_replay", "tov_eval", "tov_bench", "tov_experiment")
NODES = ("haptic_master_sim", "slave_arm_sim", "slave_arm_bridge", "path_provider", "tov_cue_node", "tov_foxglove")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_the_readme_is_short_and_starts_with_the_two_commands():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    first_block = next(block for block in text.split("\n\n") if block.startswith("    "))
    assert "make demo" in first_block and "make test" in first_block


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    broken = [target for target in LINK.findall(page.read_text())
              if not target.startswith(("http://", "https://", "mailto:", "#"))
              and not (page.parent / target.split("#")[0]).exists()]
    assert not broken, f"{page.relative_to(REPO)}: {broken}"


def shown_commands() -> set[str]:
    names = set()
    for page in PAGES:
        for name in (*TOOLS, *NODES):
            if re.search(rf"(^|[\s`/]){name}(\s|`|$)", page.read_text(), re.M):
                names.add(name)
    return names


def test_the_pages_show_every_tool():
    assert set(TOOLS) <= shown_commands()


@pytest.mark.parametrize("name", sorted(set(NODES)))
def test_every_node_shown_is_installed(name):
    assert (Path(sys.executable).parent / name).is_file(), f"{name} is not installed next to {sys.executable}"


@pytest.mark.parametrize("name", TOOLS)
def test_every_tool_shown_answers_help(name):
    done = subprocess.run([str(Path(sys.executable).parent / name), "--help"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and "usage" in done.stdout.lower(), done.stderr


PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", re.S)


def shown_imports() -> list[tuple[str, str, str]]:
    """(page, module, name) of every ``from tov_shared_control… import name`` in a Python block."""
    found = []
    for page in PAGES:
        for block in PYTHON_BLOCK.findall(page.read_text()):
            for node in ast.walk(ast.parse(block)):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tov_shared_control"):
                    found += [(page.name, node.module, alias.name) for alias in node.names]
    return found


def test_the_pages_show_imports_of_the_package():
    assert ("README.md", "tov_shared_control", "TOVProblem") in shown_imports()


@pytest.mark.parametrize("page, module, name", shown_imports(), ids=lambda v: str(v))
def test_every_import_shown_exists(page, module, name):
    assert hasattr(importlib.import_module(module), name), f"{page}: {module} has no {name}"
