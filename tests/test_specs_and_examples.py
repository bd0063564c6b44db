"""Every spec in specs/ solves with both QP backends to the same trajectory; every example runs."""

from __future__ import annotations

import runpy
import sys

import numpy as np
import pytest

import casplan
from casplan import data

from .conftest import EXAMPLES, SPECS

SPEC_FILES = sorted(
    p for folder in (SPECS, data.data_path("humanoid")) for p in folder.iterdir()
    if p.suffix in (".yaml", ".yml", ".json")
)
"""The specs of specs/ and the humanoid phases casplan ships (casplan/data/humanoid/)."""
EXAMPLE_FILES = sorted(EXAMPLES.glob("[0-9][0-9]_*.py"))


def test_there_are_specs_and_examples():
    assert len(SPEC_FILES) >= 3 and len(EXAMPLE_FILES) >= 2


@pytest.mark.parametrize("path", SPEC_FILES, ids=lambda p: p.name)
def test_spec_solves_with_both_backends(path):
    problem = casplan.compile(path)
    results = {qp: casplan.solve(problem, qp=qp) for qp in ("osqp", "clarabel")}
    for qp, result in results.items():
        assert result.converged, f"{qp}: {result.message}"
        assert result.max_violation <= problem.spec.sqp_params.cnt_tolerance
    np.testing.assert_allclose(
        results["osqp"].trajectory, results["clarabel"].trajectory, atol=1e-4
    )


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.name)
def test_example_runs(path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [str(path)])
    runpy.run_path(str(path), run_name="__main__")
    assert "status" in capsys.readouterr().out


def test_result_json_round_trip(tmp_path):
    result = casplan.solve(casplan.compile(SPECS / "pr2_arm_to_joint_target.yaml"))
    path = tmp_path / "result.json"
    result.to_json(path)
    loaded = casplan.Result.load(path)
    np.testing.assert_array_equal(loaded.trajectory, result.trajectory)
    assert loaded.status == result.status and loaded.costs == result.costs
    assert loaded.log == result.log and loaded.dofs == result.dofs
