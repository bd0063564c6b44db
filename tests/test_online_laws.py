"""Motion laws of ``--human-law``: a whitelist parser, never eval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from casplan.online.laws import LawError, MotionLaw, parse_expression


def test_the_reference_law_and_others_evaluate():
    law = MotionLaw("x: 0.5 + 0.3*sin(0.3*i), y: 0")
    for i in (0, 7, 150):
        np.testing.assert_allclose(law.offset(i), [0.5 + 0.3 * math.sin(0.3 * i), 0.0, 0.0])
    step = MotionLaw("x: 0.5 + 0.3*step(i - 100), z: 0.01*min(i, 50)")
    np.testing.assert_allclose(step.offset(40), [0.5, 0.0, 0.4])
    np.testing.assert_allclose(step.offset(100), [0.8, 0.0, 0.5])
    assert parse_expression("1 if i < 3 else -2")(5.0) == -2
    assert parse_expression("clip(i, 0, 2) ** 2 + pi - pi")(7.0) == 4
    assert parse_expression("0 < i <= 3")(3.0) == 1 and parse_expression("0 < i <= 3")(4.0) == 0


@pytest.mark.parametrize(("text", "words"), [
    ("x: __import__('os').system('true')", "unknown function '__import__"),
    ("x: __import__('os')", "unknown function '__import__'"),
    ("x: i.__class__", "not allowed"),
    ("x: (lambda: 1)()", "unknown function"),
    ("x: [i for i in range(9)]", "not allowed"),
    ("x: open('f')", "unknown function 'open'"),
    ("x: sinn(i)", "did you mean 'sin'"),
    ("x: sin(i, 2)", "takes 1 argument"),
    ("x: j", "unknown name 'j'"),
    ("w: 1", "unknown axis 'w'"),
    ("x: 1, x: 2", "given twice"),
    ("x 1", "expected 'axis: expression'"),
    ("x: (1", "not an expression"),
    ("x: 'text'", "not allowed"),
])
def test_anything_outside_the_whitelist_is_refused_with_its_place(text, words):
    with pytest.raises(LawError, match=words) as err:
        MotionLaw(text, "--human-law").offset(1)
    assert str(err.value).startswith("--human-law")


@pytest.mark.parametrize(("text", "words"), [
    ("x: 1/(i - 3)", "division by zero"), ("x: log(i - 3)", "math domain error"),
    ("x: 2**(i*100)", "exponent"), ("x: exp(i*1000)", "x at i = 3"),
])
def test_evaluation_errors_name_the_tick(text, words):
    law = MotionLaw(text, "--human-law")
    with pytest.raises(LawError, match=words):
        law.offset(3)
