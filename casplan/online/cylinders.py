"""Closed-form signed distance of two cylinders with parallel axes, static or one translating.

Two cylinders A (radius r_A, half-length h_A) and B (r_B, h_B) with a common axis direction u
differ by a cylinder: B ⊖ A = c_B − c_A + C with C the cylinder of radius R = r_A + r_B and
half-length H = h_A + h_B along u (disks add, intervals add). Their signed distance is
therefore that of the point δ = c_B − c_A to C: with a = u·δ and ρ = |δ − a u|,

    d_r = ρ − R,  d_z = |a| − H,
    sd = √(max(d_r, 0)² + max(d_z, 0)²)  outside (d_r > 0 or d_z > 0),  max(d_r, d_z) inside,

exact in both regimes. If A translates from c_A0 to c_A1 with no motion along u (a gantry
moving a vertical zone horizontally), its swept volume — the hull of its two poses, A ⊕ segment
— is handled the same way: a stays constant and ρ(f) = |ρ₀ − f v_⊥| is smallest at
f* = clip(ρ₀·v_⊥ / |v_⊥|², 0, 1), so sd_swept = sd(ρ(f*), a), again exact. The unit normal n
(from A to B) is ∂sd/∂δ, and by the envelope theorem the swept distance's derivatives are
∂sd/∂c_A0 = −(1 − f*) n and ∂sd/∂c_A1 = −f* n.

Nearly parallel axes (angle θ) and a small motion along u (|u·v|) are accepted with the bound
they imply subtracted: every point of A lies within θ·√(r_A² + h_A²) of the idealized A, so the
reported distance never exceeds the true one.
"""

from __future__ import annotations

import numpy as np

PARALLEL_TOL = 1e-4
"""Largest sin θ between the axes treated as parallel [rad] (error bound subtracted)."""
AXIAL_TOL = 1e-6
"""Largest motion along the axis treated as none [m] (subtracted from the distance)."""


def perpendicular(u: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``u``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e = _cross(u, helper)
    return e / np.linalg.norm(e)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors (numpy.cross costs ~50 µs of axis handling per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _overlap_mid(lo_a, hi_a, lo_b, hi_b):
    return 0.5 * (np.maximum(lo_a, lo_b) + np.minimum(hi_a, hi_b))


def swept_parallel_cylinders(
    cA0: np.ndarray, cA1: np.ndarray, uA: np.ndarray, rA: float, hA: float,
    cB: np.ndarray, uB: np.ndarray, rB: float, hB: float,
) -> tuple[np.ndarray, ...] | None:
    """Signed distance of A swept from ``cA0`` to ``cA1`` (K, 3) to B, for K segments at once.

    Args:
        cA0, cA1: (K, 3) centres of A at the segments' two ends [m] (equal for a static A).
        uA: (3,) unit axis of A (its rotation is the same at both ends).
        rA, hA: A's radius and half-length [m].
        cB: (3,) centre of B; uB: its unit axis; rB, hB: radius and half-length [m].

    Returns:
        (d, f, n, pA, pB): distances (K,) [m], the closest fraction f* (K,), unit normals from
        A to B (K, 3), witness points on A's swept volume and on B (K, 3) with
        pB − pA = d n; or None when the axes are not parallel or A moves along them (use a
        general method then).
    """
    sin = float(np.sqrt(_cross(uA, uB) @ _cross(uA, uB)))
    if sin > PARALLEL_TOL:
        return None
    u = uB
    v = cA1 - cA0
    along = v @ u
    if np.abs(along).max(initial=0.0) > AXIAL_TOL:
        return None
    slack = sin * float(np.hypot(rA, hA)) + np.abs(along)
    delta0 = cB - cA0
    a = delta0 @ u
    rho0 = delta0 - a[:, None] * u
    vp = v - along[:, None] * u
    vv = (vp * vp).sum(axis=1)
    moving = vv > 1e-18
    f = np.clip((rho0 * vp).sum(axis=1) / np.where(moving, vv, 1.0), 0.0, 1.0) * moving
    rho_vec = rho0 - f[:, None] * vp
    rho = np.sqrt((rho_vec * rho_vec).sum(axis=1))
    if rho.min() > 1e-12:
        e_r = rho_vec / rho[:, None]
    else:
        e_r = np.where(rho[:, None] > 1e-12, rho_vec / np.maximum(rho, 1e-12)[:, None],
                       perpendicular(u))
    sign = np.where(a >= 0.0, 1.0, -1.0)
    e_a = sign[:, None] * u
    abs_a = np.abs(a)
    dr, dz = rho - (rA + rB), abs_a - (hA + hB)
    outside = (dr > 0.0) | (dz > 0.0)
    pr, pz = np.maximum(dr, 0.0), np.maximum(dz, 0.0)
    d = np.where(outside, np.sqrt(pr * pr + pz * pz), np.maximum(dr, dz))
    radial = np.where(outside, dr > 0.0, dr > dz)  # the normal has a radial part
    axial = np.where(outside, dz > 0.0, dz >= dr)  # … an axial part
    inv = 1.0 / np.where(outside, d, 1.0)
    n = np.where(outside[:, None], (pr * inv)[:, None] * e_r + (pz * inv)[:, None] * e_a,
                 np.where(radial[:, None], e_r, e_a))
    x_a = np.where(radial, rA, _overlap_mid(-rA, rA, rho - rB, rho + rB))
    z_a = np.where(axial, hA, _overlap_mid(-hA, hA, abs_a - hB, abs_a + hB))
    pA = cA0 + f[:, None] * v + x_a[:, None] * e_r + z_a[:, None] * e_a
    d = d - slack
    return d, f, n, pA, pA + d[:, None] * n


def _sx_perpendicular(u):
    """A unit vector perpendicular to the unit SX 3-vector ``u``."""
    import casadi as ca

    helper = ca.if_else(ca.fabs(u[0]) < 0.9, ca.DM([1.0, 0.0, 0.0]), ca.DM([0.0, 1.0, 0.0]))
    e = ca.cross(u, helper)
    return e / ca.norm_2(e)


def _sx_mid(lo_a, hi_a, lo_b, hi_b):
    import casadi as ca

    return 0.5 * (ca.fmax(lo_a, lo_b) + ca.fmin(hi_a, hi_b))


def sx_swept_parallel_cylinders(c0, c1, uA, rA: float, hA: float, cB, uB, rB, hB):
    """:func:`swept_parallel_cylinders` for one segment as CasADi SX (compiled by the caller).

    Args:
        c0, c1: SX (3, 1) centres of A at the two ends; uA: A's unit axis; rA, hA: numbers.
        cB, uB: SX (3, 1) centre and unit axis of B; rB, hB: SX scalars.

    Returns:
        (d, f, n, pA, along, sin): the distance with the tolerance slack already subtracted,
        the closest fraction, the normal, A's witness point, the motion along the axis and
        sin θ of the axes (a caller checks the last two against :data:`AXIAL_TOL` and
        :data:`PARALLEL_TOL`, and falls back to a general method beyond them).
    """
    import casadi as ca

    cross = ca.cross(uA, uB)
    sin = ca.sqrt(ca.dot(cross, cross))
    v = c1 - c0
    along = ca.dot(v, uB)
    delta0 = cB - c0
    a = ca.dot(delta0, uB)
    rho0 = delta0 - a * uB
    vp = v - along * uB
    vv = ca.dot(vp, vp)
    f = ca.if_else(vv > 1e-18, ca.fmin(ca.fmax(ca.dot(rho0, vp) / ca.fmax(vv, 1e-18), 0), 1), 0)
    rv = rho0 - f * vp
    rho = ca.sqrt(ca.dot(rv, rv))
    e_r = ca.if_else(rho > 1e-12, rv / ca.fmax(rho, 1e-12), _sx_perpendicular(uB))
    e_a = ca.if_else(a >= 0, 1.0, -1.0) * uB
    abs_a = ca.fabs(a)
    dr, dz = rho - (rA + rB), abs_a - (hA + hB)
    outside = ca.logic_or(dr > 0, dz > 0)
    pr, pz = ca.fmax(dr, 0), ca.fmax(dz, 0)
    d = ca.if_else(outside, ca.sqrt(pr * pr + pz * pz), ca.fmax(dr, dz))
    radial = ca.if_else(outside, dr > 0, dr > dz)
    axial = ca.if_else(outside, dz > 0, dz >= dr)
    inv = 1 / ca.if_else(outside, d, 1)
    n = ca.if_else(outside, pr * inv * e_r + pz * inv * e_a, ca.if_else(radial, e_r, e_a))
    x_a = ca.if_else(radial, rA, _sx_mid(-rA, rA, rho - rB, rho + rB))
    z_a = ca.if_else(axial, hA, _sx_mid(-hA, hA, abs_a - hB, abs_a + hB))
    pA = c0 + f * v + x_a * e_r + z_a * e_a
    d = d - (sin * float(np.hypot(rA, hA)) + ca.fabs(along))
    return d, f, n, pA, along, sin
