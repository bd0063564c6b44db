"""26-DOPs: the half-spaces of 26 fixed directions around a convex shape, in its own frame.

Every shape a posture check compares — an obstacle piece, a link shape — is bounded by the
half-spaces ``u_f · y ≤ h(u_f)`` of the 26 directions u_f ∈ {−1, 0, 1}³ \\ 0 (normalized), h
the shape's exact support function (:meth:`casplan.collision.shapes.Shape.support`). The DOP
contains the shape, so along each u_f the gap ``min_A u_f · x − h_B(u_f)`` between a shape A
and a shape B is a lower bound on their distance (projections onto a unit axis never exceed the
distance), and ``max_f (u_f · y − h_f)`` never overstates a point's clearance from B: a box is
its own DOP, a cylinder's cross-section an octagon around its circle.
"""

from __future__ import annotations

import itertools

import numpy as np

from casplan.collision.shapes import Shape

DIRECTIONS = np.array([d for d in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(d)])
DIRECTIONS /= np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)
"""(26, 3) unit directions of the DOP's half-spaces."""


def dop_offsets(shape: Shape) -> np.ndarray:
    """(26,) support values h(u_f) = max over the shape of u_f · y, in its own frame [m]: a
    convex piece's largest ``V u_f`` over its vertices V (one product for the 26 directions:
    a depth image's thousand pieces are packed in milliseconds), another kind's
    :meth:`~casplan.collision.shapes.Shape.support`."""
    if shape.kind == "convex":
        return (np.asarray(shape.vertices, float) @ DIRECTIONS.T).max(axis=0)
    eye = np.eye(4)
    return np.array([shape.support(eye, u) for u in DIRECTIONS])

