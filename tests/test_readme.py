"""The README's Python blocks run as written (in one namespace, in the repository's root), and
its first command's solve succeeds."""

from __future__ import annotations

import os
import re

import pytest

from casplan.cli import main

from .conftest import ROOT

README = (ROOT / "README.md").read_text()
PYTHON_BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


def test_the_readme_has_its_python_blocks():
    assert len(PYTHON_BLOCKS) >= 2


def test_the_readme_python_blocks_run(monkeypatch, tmp_path):
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    for block in PYTHON_BLOCKS:
        code = block.replace('"result.json"', repr(str(tmp_path / "result.json")))
        exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["result"].success, namespace["result"].summary()


def test_the_first_command_solves(capsys, monkeypatch):
    first = README.split("```bash\n", 1)[1].split("\n", 1)[0]
    solve = first.split("&&", 1)[1].split()
    assert solve[:2] == ["casplan", "solve"]
    monkeypatch.chdir(ROOT)
    assert main(solve[1:]) == 0, capsys.readouterr().out
    assert "success     True" in capsys.readouterr().out


@pytest.mark.skipif(os.environ.get("CI_NO_SCHEMA") == "1", reason="opt-out for a quick run")
def test_casplan_schema_prints_json(capsys):
    import json

    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "casplan problem spec"
