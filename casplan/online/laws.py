"""Obstacle motion laws such as ``"x: 0.5 + 0.3*sin(0.3*i), y: 0"``, read by a safe parser.

A law gives an obstacle's offset per axis as an expression of the tick index ``i``. The text is
parsed with Python's :mod:`ast` and checked against a whitelist — numbers, ``i``, ``pi``, ``e``,
the arithmetic operators, comparisons, ``a if c else b`` and the functions of
:data:`FUNCTIONS` — then evaluated by walking the tree; nothing is ever passed to ``eval``.
Examples: a faster sine ``"x: 0.5 + 0.3*sin(0.6*i)"``, a step ``"x: 0.5 + 0.3*step(i - 100)"``,
a ramp that stops ``"y: 0.01*min(i, 50)"``.
"""

from __future__ import annotations

import ast
import math
import operator
import re
from collections.abc import Callable

import numpy as np

from casplan.errors import CasplanError, did_you_mean

AXES = ("x", "y", "z")


def _step(v: float) -> float:
    return 1.0 if v >= 0 else 0.0


def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


FUNCTIONS: dict[str, tuple[Callable[..., float], int]] = {
    "sin": (math.sin, 1), "cos": (math.cos, 1), "tan": (math.tan, 1),
    "asin": (math.asin, 1), "acos": (math.acos, 1), "atan": (math.atan, 1),
    "atan2": (math.atan2, 2), "exp": (math.exp, 1), "log": (math.log, 1),
    "sqrt": (math.sqrt, 1), "abs": (abs, 1), "floor": (math.floor, 1), "ceil": (math.ceil, 1),
    "min": (min, 2), "max": (max, 2), "step": (_step, 1), "clip": (_clip, 3),
    "sign": (lambda v: math.copysign(1.0, v) if v else 0.0, 1),
}
"""Function name → (function, number of arguments). ``step(v)`` is 1 for v ≥ 0, else 0."""
CONSTANTS = {"pi": math.pi, "e": math.e}
BINARY: dict[type, Callable[[float, float], float]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Mod: operator.mod, ast.FloorDiv: operator.floordiv,
    ast.Pow: operator.pow}
UNARY: dict[type, Callable[[float], float]] = {ast.UAdd: operator.pos, ast.USub: operator.neg,
                                               ast.Not: operator.not_}
COMPARE: dict[type, Callable[[float, float], bool]] = {
    ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
    ast.Eq: operator.eq, ast.NotEq: operator.ne}
MAX_LENGTH = 500
MAX_POWER = 64.0
"""Largest exponent allowed (``10**10**10`` would not finish)."""


class LawError(CasplanError, ValueError):
    """A motion law that cannot be read or evaluated (the message names where)."""


Node = Callable[[float], float]


def _compile(node: ast.AST, where: str) -> Node:
    """A function of i for one whitelisted expression node (LawError for anything else)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not \
            isinstance(node.value, bool):
        value = float(node.value)
        return lambda i: value
    if isinstance(node, ast.Name):
        if node.id == "i":
            return lambda i: i
        if node.id in CONSTANTS:
            value = CONSTANTS[node.id]
            return lambda i: value
        known = ["i", *CONSTANTS]
        raise LawError(f"{where}: unknown name '{node.id}'{did_you_mean(node.id, known)}; "
                       f"a law may use i (the tick index), {', '.join(CONSTANTS)}")
    if isinstance(node, ast.BinOp) and type(node.op) in BINARY:
        return _binary(node, where)
    if isinstance(node, ast.UnaryOp) and type(node.op) in UNARY:
        f, inner = UNARY[type(node.op)], _compile(node.operand, where)
        return lambda i: float(f(inner(i)))
    if isinstance(node, ast.Call):
        return _call(node, where)
    if isinstance(node, ast.IfExp):
        test, a, b = (_compile(n, where) for n in (node.test, node.body, node.orelse))
        return lambda i: a(i) if test(i) else b(i)
    if isinstance(node, ast.Compare) and all(type(op) in COMPARE for op in node.ops):
        return _compare(node, where)
    if isinstance(node, ast.BoolOp):
        parts = [_compile(v, where) for v in node.values]
        if isinstance(node.op, ast.And):
            return lambda i: float(all(p(i) for p in parts))
        return lambda i: float(any(p(i) for p in parts))
    raise LawError(f"{where}: '{ast.unparse(node)}' is not allowed in a law (numbers, i, "
                   f"+ - * / % // **, comparisons, 'a if c else b' and "
                   f"{', '.join(FUNCTIONS)})")


def _binary(node: ast.BinOp, where: str) -> Node:
    f = BINARY[type(node.op)]
    left, right = _compile(node.left, where), _compile(node.right, where)
    power = isinstance(node.op, ast.Pow)

    def apply(i: float) -> float:
        a, b = left(i), right(i)
        if power and abs(b) > MAX_POWER:
            raise LawError(f"{where}: exponent {b:g} too large (at most {MAX_POWER:g})")
        return float(f(a, b))

    return apply


def _call(node: ast.Call, where: str) -> Node:
    name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
    if name not in FUNCTIONS or node.keywords:
        raise LawError(f"{where}: unknown function '{name}'{did_you_mean(name, list(FUNCTIONS))}"
                       f"; allowed: {', '.join(FUNCTIONS)}")
    f, arity = FUNCTIONS[name]
    if len(node.args) != arity:
        raise LawError(f"{where}: {name}() takes {arity} argument(s), got {len(node.args)}")
    args = [_compile(a, where) for a in node.args]
    return lambda i: float(f(*(a(i) for a in args)))


def _compare(node: ast.Compare, where: str) -> Node:
    first = _compile(node.left, where)
    rest = [(COMPARE[type(op)], _compile(c, where)) for op, c in zip(node.ops, node.comparators,
                                                                       strict=True)]

    def apply(i: float) -> float:
        a = first(i)
        for f, nxt in rest:
            b = nxt(i)
            if not f(a, b):
                return 0.0
            a = b
        return 1.0

    return apply


def parse_expression(text: str, where: str = "law") -> Node:
    """A function of the tick index i for an expression such as ``0.5 + 0.3*sin(0.3*i)``.

    Raises:
        LawError: A syntax error, or anything outside the whitelist (named, with ``where``).
    """
    if len(text) > MAX_LENGTH:
        raise LawError(f"{where}: longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as err:
        raise LawError(f"{where}: not an expression: {text.strip()!r} ({err.msg})") from None
    return _compile(tree.body, where)


def _split(text: str) -> list[str]:
    """Parts separated by commas outside brackets."""
    parts, depth, current = [], 0, ""
    for ch in text:
        depth += ch in "([{"
        depth -= ch in ")]}"
        if ch == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += ch
    return [*parts, current]


class MotionLaw:
    """An obstacle's offset per axis as expressions of the tick index i [m].

    Args:
        text: ``"x: <expr>, y: <expr>, z: <expr>"`` (axes in any order, missing ones 0).
        where: How messages name the law (a command-line option, say).

    Raises:
        LawError: An unknown axis, an axis given twice, or an expression that cannot be read.
    """

    def __init__(self, text: str, where: str = "law") -> None:
        self.text = text
        self.terms: dict[str, Node] = {}
        for part in _split(text):
            match = re.fullmatch(r"\s*(\w+)\s*:(.*)", part, flags=re.S)
            if match is None:
                raise LawError(f"{where}: expected 'axis: expression' items such as "
                               f"'x: 0.5 + 0.3*sin(0.3*i)', got {part.strip()!r}")
            axis, expr = match.group(1), match.group(2)
            if axis not in AXES:
                raise LawError(f"{where}: unknown axis '{axis}'{did_you_mean(axis, AXES)}; "
                               "expected x, y or z")
            if axis in self.terms:
                raise LawError(f"{where}: axis '{axis}' given twice")
            self.terms[axis] = parse_expression(expr, f"{where}: {axis}")
        self.where = where

    def offset(self, i: int) -> np.ndarray:
        """(3,) the offset at tick i [m].

        Raises:
            LawError: An expression fails at i (a domain error, a division by zero …) or is
                not finite.
        """
        out = np.zeros(3)
        for k, axis in enumerate(AXES):
            if axis in self.terms:
                try:
                    out[k] = self.terms[axis](float(i))
                except LawError:
                    raise
                except (ArithmeticError, ValueError) as err:
                    raise LawError(f"{self.where}: {axis} at i = {i}: {err}") from None
        if not np.all(np.isfinite(out)):
            raise LawError(f"{self.where}: not finite at i = {i}: {out.tolist()}")
        return out

    def __repr__(self) -> str:
        return f"MotionLaw({self.text!r})"
