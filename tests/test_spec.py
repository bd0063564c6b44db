"""Spec loading: the original format loads unchanged; every error names its path."""

from __future__ import annotations

import json

import pytest
import yaml

import casplan
from casplan import SpecError, load_spec
from casplan.spec.schema import json_schema

from .conftest import JOINT_TARGET, SPECS, TUTORIAL_REQUEST


def test_tutorial_request_loads_unchanged_from_json_text():
    spec = load_spec(json.dumps(TUTORIAL_REQUEST))
    assert [t.type for t in spec.terms] == ["joint_vel", "joint"]
    assert spec.terms[0].path == "costs[0]" and spec.terms[1].path == "constraints[0]"
    assert spec.raw.basic_info.start_fixed is True


def test_yaml_and_json_twins_load_to_the_same_spec():
    a = load_spec(SPECS / "pr2_arm_to_joint_target.yaml")
    b = load_spec(SPECS / "pr2_arm_to_joint_target.json")
    assert a.to_dict() == b.to_dict()


def test_round_trip_through_dict(request_dict):
    spec = load_spec(request_dict)
    assert load_spec(spec.to_dict()).to_dict() == spec.to_dict()


def _error(source) -> SpecError:
    with pytest.raises(SpecError) as info:
        load_spec(source)
    return info.value


@pytest.mark.parametrize(
    ("mutate", "path", "words"),
    [
        (lambda d: d["basic_info"].update(foo=1), "basic_info", "unknown key 'foo'"),
        (
            lambda d: d["costs"][0].update(type="joint_vell"),
            "costs[0].type",
            "did you mean 'joint_vel'",
        ),
        (
            lambda d: d["costs"][0]["params"].update(coefs=[1]),
            "costs[0].params",
            "did you mean 'coeffs'",
        ),
        (
            lambda d: d["costs"][0]["params"].update(coeffs=[float("nan")]),
            "costs[0].params.coeffs[0]",
            "finite",
        ),
        (
            lambda d: d["costs"][0]["params"].update(coeffs=[-1]),
            "costs[0].params.coeffs[0]",
            "greater than or equal to 0",
        ),
        (
            lambda d: d["basic_info"].update(n_steps=0),
            "basic_info.n_steps",
            "greater than or equal",
        ),
        (lambda d: d.pop("init_info"), "init_info", "missing"),
        (
            lambda d: d["init_info"].update(type="straightline"),
            "init_info.type",
            "did you mean 'straight_line'",
        ),
        (
            lambda d: d["constraints"][0].update(type="joint_vel"),
            "constraints[0].type",
            "only usable in costs",
        ),
        (
            lambda d: d["costs"][0].update(type="joint"),
            "costs[0].type",
            "only usable in constraints",
        ),
        (
            lambda d: d.update(solver={"params": {"max_itr": 3}}),
            "solver.params.max_itr",
            "did you mean 'max_iter'",
        ),
        (lambda d: d.update(solver={"qp": "osq"}), "solver.qp", "did you mean 'osqp'"),
        (
            lambda d: d["constraints"][0].update(penalty="abs"),
            "constraints[0].penalty",
            "costs only",
        ),
    ],
)
def test_errors_name_the_path(request_dict, mutate, path, words):
    mutate(request_dict)
    err = _error(request_dict)
    assert err.path == path
    assert words in str(err)


def test_unknown_type_lists_the_known_ones(request_dict):
    request_dict["costs"][0]["type"] = "joint_velocity"
    message = str(_error(request_dict))
    for known in ("joint_vel", "joint_acc", "pose", "cart_vel"):
        assert known in message


def test_tutorial_slip_given_traj_with_endpoint_suggests_straight_line(request_dict):
    request_dict["init_info"] = {"type": "given_traj", "endpoint": JOINT_TARGET}
    err = _error(request_dict)
    assert err.path == "init_info" and "straight_line" in str(err)


def test_unknown_init_type_is_not_silently_ignored(request_dict):
    request_dict["init_info"] = {"type": "random"}
    assert "known: stationary, straight_line, given_traj" in str(_error(request_dict))


def test_malformed_yaml_file_names_the_file_and_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("basic_info:\n  n_steps: [1, 2\n")
    err = _error(bad)
    assert "bad.yaml" in str(err) and "line" in str(err)


def test_malformed_json_names_the_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"basic_info": {"n_steps": 3,}}')
    assert "line 1" in str(_error(bad))


def test_missing_file_and_non_mapping(tmp_path):
    assert "not found" in str(_error(tmp_path / "nope.yaml"))
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    assert "expected a mapping" in str(_error(tmp_path / "list.yaml"))


def test_schema_lists_every_term_type():
    schema = json_schema()
    costs = {
        e["properties"]["type"]["const"] for e in schema["properties"]["costs"]["items"]["oneOf"]
    }
    constraints = {
        e["properties"]["type"]["const"]
        for e in schema["properties"]["constraints"]["items"]["oneOf"]
    }
    assert {"joint_vel", "joint_pos", "pose"} <= costs
    assert {"joint", "pose", "cart_vel", "joint_vel_limits"} <= constraints
    assert "joint" not in costs
    json.dumps(schema)


def test_spec_error_is_a_casplan_error():
    assert issubclass(SpecError, casplan.CasplanError)


def test_yaml_with_comments_loads(tmp_path):
    text = "# a comment\n" + yaml.safe_dump(TUTORIAL_REQUEST)
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert load_spec(path).raw.basic_info.n_steps == 10
