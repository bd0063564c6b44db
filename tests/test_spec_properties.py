"""Property test: random mutations of the tutorial request raise SpecError and nothing else."""

from __future__ import annotations

import copy
import math
import warnings

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import casplan
from casplan import SpecError

from .conftest import TUTORIAL_REQUEST

LEAVES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-20, 20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.floats(-5, 5), max_size=9),
    st.builds(list),
    st.builds(dict),
    st.lists(st.lists(st.floats(-3, 3), max_size=8), max_size=11),
)
KEYS = st.sampled_from(
    [
        "type",
        "params",
        "coeffs",
        "vals",
        "n_steps",
        "manip",
        "timestep",
        "endpoint",
        "data",
        "name",
        "start_fixed",
        "dofs_fixed",
        "link",
        "xyz",
        "wxyz",
        "first_step",
        "last_step",
        "robot",
        "bogus",
    ]
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _apply(spec, path, action, value, key):
    parent = spec
    for part in path[:-1]:
        parent = parent[part]
    last = path[-1]
    if action == "replace":
        parent[last] = value
    elif action == "delete":
        del parent[last]
    elif action == "add" and isinstance(parent[last], dict):
        parent[last][key] = value


@st.composite
def mutated_requests(draw):
    spec = copy.deepcopy(TUTORIAL_REQUEST)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(spec) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        _apply(spec, path, action, draw(LEAVES), draw(KEYS))
    return spec


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(spec=mutated_requests())
def test_mutations_raise_only_spec_errors(pr2, spec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            problem = casplan.compile(spec, pr2)
        except SpecError as err:
            assert err.path is not None and str(err)
            return
    assert problem.n_vars == problem.n_steps * problem.n_dof
    assert all(math.isfinite(v) for v in problem.x_init.ravel())
