"""Spec numbers: booleans and strings are not numbers, and absurd magnitudes are schema errors.

Every int and float field of the spec and term models refuses ``true`` and ``"3"`` and is bounded
(coefficients ≤ 1e9, lengths and positions ≤ 1e4 m, margins ≤ 10 m, joint values ≤ 1e4,
n_steps ≤ 10 000, quaternion norms in [1e-6, 1e4]), with the path of the value.
"""

from __future__ import annotations

import copy

import pytest
from hypothesis import given
from hypothesis import strategies as st

from casplan import load_spec
from casplan.errors import format_path

from .conftest import JOINT_TARGET, TUTORIAL_REQUEST
from .test_hostile_files import BASE, FEW, _error

INT_FIELDS = [
    ("basic_info", "n_steps"),
    ("constraints", 0, "params", "timestep"),
    ("basic_info", "dofs_fixed", 0),
]
FLOAT_FIELDS = [
    ("costs", 0, "params", "coeffs", 0),
    ("constraints", 0, "params", "vals", 2),
    ("init_info", "endpoint", 0),
    ("robot", "start", 1),
    ("robot", "joint_values", "r_elbow_flex_joint"),
    ("scene", "obstacles", 0, "size", 1),
    ("scene", "obstacles", 0, "pose", "xyz", 2),
]


def _full_request() -> dict:
    spec = copy.deepcopy(TUTORIAL_REQUEST)
    spec["basic_info"]["dofs_fixed"] = [0]
    spec["constraints"][0]["params"] = {"vals": list(JOINT_TARGET), "timestep": 9}
    spec["robot"] = {"model": "pr2", "start": [0.0] * 7, "joint_values": {"r_elbow_flex_joint": 0}}
    box = {"name": "b", "type": "box", "size": [1, 1, 1], "pose": {"xyz": [1, 0, 0]}}
    spec["scene"] = {"obstacles": [box]}
    return spec


def _set(spec: dict, place: tuple, value) -> dict:
    node = spec
    for part in place[:-1]:
        node = node[part]
    node[place[-1]] = value
    return spec


def _path_text(place: tuple) -> str:
    return format_path(list(place))


def test_the_full_request_loads():
    assert load_spec(_full_request()).raw.robot.start == [0.0] * 7


@FEW
@given(
    place=st.sampled_from(INT_FIELDS + FLOAT_FIELDS),
    value=st.one_of(st.booleans(), st.sampled_from(["1", "0.5", "ten"])),
)
def test_booleans_and_strings_are_not_numbers(place, value):
    err = _error(_set(_full_request(), place, value))
    assert err.path == _path_text(place) and "input should be a valid" in err.message


def test_n_steps_true_is_an_error_and_ints_stay_floats_where_floats_are_expected():
    assert "valid integer, got True" in _error(BASE.replace("10", "true")).message
    spec = _set(_full_request(), ("costs", 0, "params", "coeffs"), [2])
    assert load_spec(spec).terms[0].params.coeffs == [2.0]
    spec = _set(_full_request(), ("basic_info", "n_steps"), 10.0)  # integral: still an int
    assert load_spec(spec).raw.basic_info.n_steps == 10


def test_yaml_exponents_without_a_dot_are_numbers_and_dates_are_strings():
    spec = load_spec(BASE.replace("rightarm", "2024-01-01") + "costs: [{type: joint_vel, "
                     "params: {coeffs: [1e3]}}]\n")
    assert spec.raw.basic_info.manip == "2024-01-01" and spec.terms[0].params.coeffs == [1000.0]


ABSURD = [
    (("costs", 0, "params", "coeffs", 0), 1e308, "less than or equal to 1000000000"),
    (("costs", 0, "params", "coeffs", 0), 2e9, "less than or equal to 1000000000"),
    (("constraints", 0, "params", "vals", 0), -1e5, "greater than or equal to -10000"),
    (("init_info", "endpoint", 3), 1e300, "less than or equal to 10000"),
    (("robot", "start", 0), 3e4, "less than or equal to 10000"),
    (("robot", "joint_values", "r_elbow_flex_joint"), -1e308, "greater than or equal to -10000"),
    (("scene", "obstacles", 0, "size", 0), 1e308, "less than or equal to 10000"),
    (("scene", "obstacles", 0, "pose", "xyz", 0), 2e4, "less than or equal to 10000"),
    (("basic_info", "n_steps"), 10_001, "less than or equal to 10000"),
    (("constraints", 0, "params", "timestep"), 10**9, "less than or equal to 10000"),
    (("basic_info", "dofs_fixed", 0), 10**6, "less than or equal to 10000"),
    (("solver",), {"params": {"trust_box_size": 1e300}}, "less than or equal to 1000000000"),
]


@pytest.mark.parametrize(("place", "value", "words"), ABSURD)
def test_absurd_magnitudes_are_schema_errors_with_the_path(place, value, words):
    err = _error(_set(_full_request(), place, value))
    expected = "solver.params.trust_box_size" if place == ("solver",) else _path_text(place)
    assert err.path == expected and words in err.message


@FEW
@given(
    radius=st.floats(1e4, 1e308, exclude_min=True),
    margin=st.floats(10, 1e308, exclude_min=True),
)
def test_obstacle_and_collision_magnitudes(radius, margin):
    spec = _full_request()
    spec["scene"]["obstacles"].append({"name": "s", "type": "sphere", "radius": radius})
    assert _error(spec).path == "scene.obstacles[1].radius"
    spec = _full_request()
    spec["costs"].append({"type": "collision", "params": {"coeffs": [1], "dist_pen": [margin]}})
    assert _error(spec).path == "costs[1].params.dist_pen[0]"


@pytest.mark.parametrize(
    ("wxyz", "words"), [([0, 0, 0, 0], "zero norm"), ([9e3] * 4, "norm 1.8e+04 exceeds")]
)
def test_quaternion_norms(wxyz, words):
    spec = _set(_full_request(), ("scene", "obstacles", 0, "pose"), {"wxyz": wxyz})
    err = _error(spec)
    assert err.path == "scene.obstacles[0].pose.wxyz" and words in err.message


@FEW
@given(size=st.integers(100, 2_000_000), where=st.sampled_from(["type", "key", "value"]))
def test_messages_never_repr_the_whole_input(size, where):
    big = "j" * size
    spec = copy.deepcopy(TUTORIAL_REQUEST)
    if where == "type":
        spec["costs"][0]["type"] = big
    elif where == "key":
        spec["basic_info"][big] = 1
    else:
        spec["basic_info"]["n_steps"] = [big] * 1000
    _error(spec)  # one line under 500 characters
