"""The local solve of casplan's IK: Levenberg–Marquardt on the pose error, then on the pose error
and the collision hinge, within the joint limits.

One start q₀ is driven to the target by damped Gauss–Newton steps on the stacked residual

.. math::

    r(q) = \\begin{bmatrix} W e(q) \\\\ \\sqrt{w_c}\\,\\max(0,\\ m - d_i(q)) \\end{bmatrix},
    \\qquad (J^T J + \\lambda\\,(\\mathrm{diag}(J^T J) + \\epsilon I))\\,\\Delta = -J^T r

where e = [vec(quat(E)), E.t] is TrajOpt's pose error (:func:`casplan.sym.pose_error`; the
rotation rows are sin(θ/2)·axis, the position rows metres, W the spec's ``rot_coeffs`` and
``pos_coeffs``), d_i the signed distances of the pairs closer than the margin m (obstacles and
self, from FCL) and ∂d_i/∂q = nᵢᵀ(J_b − J_a) their linearization at the witness points. λ
shrinks after a step that lowers ‖r‖² and grows after one that does not (rejected). A DOF at a
limit whose step points outward is held and the step solved again without it; every step is
capped at ``max_step`` per DOF [rad or m] and clipped to the limits.

Phase 1 uses the pose rows only (a few microseconds per iteration); if its answer collides,
phase 2 goes on from there with the collision rows (one FCL query per iteration). A start
succeeds when the position error is ≤ ``pos_tol`` [m], the angle error ≤ ``rot_tol`` [rad] and
no pair is closer than 0 (no penetration, self-collision included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from casplan.collision.context import CollisionContext
from casplan.collision.pairs import Contact
from casplan.kinematics import Kinematics
from casplan.sym import matrix_to_quat


@dataclass(frozen=True)
class IKOptions:
    """Settings of the local solve (see the module docstring).

    Attributes:
        pos_tol: Largest position error of a solution [m].
        rot_tol: Largest rotation angle error of a solution [rad].
        margin: Collision margin the phase-2 rows push pairs beyond [m].
        collision_weight: w_c, the weight of the collision rows (per m of violation, squared).
        max_iter: Iterations of phase 1 (pose rows only).
        collision_iter: Iterations of phase 2 (pose and collision rows).
        repair_depth: Phase 2 runs only when phase 1 ends at most this deep in collision [m];
            a deeper answer is left for the next start (a deep repair rarely succeeds, and
            every iteration costs a collision query).
        max_step: Largest change of one DOF in one step [rad or m].
    """

    pos_tol: float = 1e-3
    rot_tol: float = 1e-2
    margin: float = 0.02
    collision_weight: float = 100.0
    max_iter: int = 60
    collision_iter: int = 15
    repair_depth: float = 0.1
    max_step: float = 0.4


@dataclass(frozen=True)
class LocalOutcome:
    """What one start gave.

    Attributes:
        q: The DOF values where it stopped (n_dof,).
        position_error: ‖weighted position rows‖ [m] (rows with weight 0 ignored).
        angle_error: Rotation angle between the link and the target [rad] (from the weighted
            rotation rows; 0 for a position-only target).
        contact: The deepest penetrating pair there, or None when collision-free.
        iterations: Iterations used (both phases).
    """

    q: np.ndarray
    position_error: float
    angle_error: float
    contact: Contact | None
    iterations: int

    def reached(self, options: IKOptions) -> bool:
        """Whether the pose is within the tolerances."""
        return self.position_error <= options.pos_tol and self.angle_error <= options.rot_tol

    def success(self, options: IKOptions) -> bool:
        """Pose reached and collision-free."""
        return self.reached(options) and self.contact is None


class Buffered:
    """A CasADi Function evaluated through preallocated numpy buffers: ``f.buffer()`` costs a
    microsecond per call where ``f(x)`` costs tens (the dependencies reference, §2.2).

    Outputs must be dense; each is a flat array of its values in column-major order.
    """

    def __init__(self, f: ca.Function) -> None:
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._buffer, self._trigger = f.buffer()
        for i, a in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, a in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """Evaluate at ``args``; the returned arrays are overwritten by the next call."""
        for buffer, value in zip(self.inputs, args, strict=True):
            buffer[:] = value
        self._trigger()
        return self.outputs


def pose_error_function(kinematics: Kinematics, link: str) -> ca.Function:
    """``f(q, p, target) -> (e (6,), J (6, n_dof))``: the pose error of ``link`` against a target
    pose given as 12 numbers (the rotation column-major, then the translation) and its exact
    Jacobian."""
    target = ca.SX.sym("target", 12)
    R = ca.reshape(target[:9], 3, 3)
    t = target[9:]
    T = kinematics.link_pose(link)
    R_err = ca.mtimes(R.T, T[:3, :3])
    p_err = ca.mtimes(R.T, T[:3, 3] - t)
    e = ca.vertcat(matrix_to_quat(R_err)[1:4], p_err)
    return ca.Function("ik_pose", [kinematics.q, kinematics.p, target],
                       [ca.densify(e), ca.densify(ca.jacobian(e, kinematics.q))])


def target_vector(T_target: np.ndarray) -> np.ndarray:
    """The 12 numbers of a target pose (4, 4) that :func:`pose_error_function` takes."""
    return np.concatenate([T_target[:3, :3].ravel(order="F"), T_target[:3, 3]])


class LinkPoses:
    """World poses of a list of links and, on demand, one link's pose derivatives (buffered).

    Args:
        kinematics: FK of the DOFs.
        links: The links (the collision world's moving links).
    """

    def __init__(self, kinematics: Kinematics, links: list[str]) -> None:
        self.kinematics, self.links = kinematics, list(links)
        self.index = {link: k for k, link in enumerate(self.links)}
        tops = [ca.vec(kinematics.link_pose(link)[:3, :]) for link in self.links]
        flat = ca.densify(ca.vertcat(*tops)) if tops else ca.DM(0, 1)
        self._poses = Buffered(ca.Function("ik_poses", [kinematics.q, kinematics.p], [flat]))
        self._jacobians: dict[str, Buffered] = {}

    def poses(self, q: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
        """Link → world pose (4, 4) at q."""
        (flat,) = self._poses(q, p)
        tops = flat.reshape(len(self.links), 4, 3).transpose(0, 2, 1)
        out = {}
        for k, link in enumerate(self.links):
            T = np.eye(4)
            T[:3, :] = tops[k]
            out[link] = T
        return out

    def point_jacobian(self, link: str, q: np.ndarray, p: np.ndarray,
                       local: np.ndarray) -> np.ndarray:
        """(3, n_dof) Jacobian of a point fixed in ``link`` (its coordinates ``local``) at q."""
        f = self._jacobians.get(link)
        if f is None:
            kin = self.kinematics
            top = ca.vec(kin.link_pose(link)[:3, :])
            f = Buffered(ca.Function("ik_link", [kin.q, kin.p],
                                     [ca.densify(ca.jacobian(top, kin.q))]))
            self._jacobians[link] = f
        (flat,) = f(q, p)
        dT = flat.reshape(-1, 12).T.reshape(4, 3, -1)  # [column c of T, row r, dof]
        return np.einsum("crn,c->rn", dT, np.append(np.asarray(local, float), 1.0))


class LocalIK:
    """The local solve for one (robot state, DOFs, link, scene); reused over targets and starts.

    Args:
        kinematics: FK of the DOFs (other joints fixed at the robot's current values).
        link: The link to place.
        collision: The collision context (world, link poses) of the scene, or None to ignore
            collisions.
        weights: (6,) row weights W: rotation rows, then position rows (0 drops a row).
        options: The settings.
    """

    def __init__(self, kinematics: Kinematics, link: str, collision: CollisionContext | None,
                 weights: np.ndarray, options: IKOptions) -> None:
        self.kinematics, self.collision, self.options = kinematics, collision, options
        self.p = kinematics.parameter_values()
        self.lower, self.upper = kinematics.lower, kinematics.upper
        self.weights = np.asarray(weights, float).reshape(6)
        self._pose = Buffered(pose_error_function(kinematics, link))
        self._links: LinkPoses | None = None

    # ----------------------------------------------------------------------------- errors

    def errors(self, e: np.ndarray) -> tuple[float, float]:
        """(position error [m], angle error [rad]) of a pose error e over the weighted rows."""
        keep = self.weights > 0
        pos = float(np.linalg.norm(e[3:][keep[3:]]))
        vec = float(np.linalg.norm(e[:3][keep[:3]]))
        return pos, 2.0 * math.asin(min(vec, 1.0))

    def pose_rows(self, q: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(e (6,), J (6, n_dof)) at q for a target vector."""
        e, J = self._pose(q, self.p, target)
        return e.copy(), J.reshape(-1, 6).T.copy()

    # ----------------------------------------------------------------------------- collision

    def link_poses(self) -> LinkPoses:
        """The buffered FK of the collision world's moving links (built on first use)."""
        assert self.collision is not None
        if self._links is None:
            self._links = LinkPoses(self.kinematics, self.collision.moving_links())
        return self._links

    def contacts(self, q: np.ndarray, distance: float) -> list[Contact]:
        """Pairs closer than ``distance`` [m] at q (none without a scene)."""
        if self.collision is None:
            return []
        links = self.link_poses()
        world = self.collision.world
        world.set_link_poses(links.poses(q, self.p))
        return world.contacts(distance, links=links.links)

    def deepest(self, q: np.ndarray) -> Contact | None:
        """The deepest penetrating pair at q, or None."""
        found = [c for c in self.contacts(q, 0.0) if c.distance < 0.0]
        return min(found, key=lambda c: c.distance) if found else None

    def collision_rows(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[Contact]]:
        """(r, J, contacts): the hinge rows √w_c (m − d) of the pairs closer than the margin at q,
        with ∂d/∂q = nᵀ(J_b − J_a) at the witness points."""
        contacts = self.contacts(q, self.options.margin)
        n = len(contacts)
        r, J = np.zeros(n), np.zeros((n, self.kinematics.n_dof))
        if not n:
            return r, J, contacts
        links, scale = self.link_poses(), math.sqrt(self.options.collision_weight)
        for i, c in enumerate(contacts):
            grad = -c.normal @ links.point_jacobian(c.link_a, q, self.p, c.point_a_local)
            if c.is_self and c.point_b_local is not None:
                grad += c.normal @ links.point_jacobian(c.name_b, q, self.p, c.point_b_local)
            r[i] = scale * (self.options.margin - c.distance)
            J[i] = -scale * grad
        return r, J, contacts

    # ----------------------------------------------------------------------------- steps

    def _residual(self, q: np.ndarray, target: np.ndarray, with_collision: bool
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Contact]]:
        """(r, J, e, contacts) of the stacked rows at q."""
        e, Je = self.pose_rows(q, target)
        r, J = self.weights * e, self.weights[:, None] * Je
        contacts: list[Contact] = []
        if with_collision:
            rc, Jc, contacts = self.collision_rows(q)
            r, J = np.concatenate([r, rc]), np.vstack([J, Jc])
        return r, J, e, contacts

    def _step(self, q: np.ndarray, r: np.ndarray, J: np.ndarray, lam: float) -> np.ndarray:
        """A damped Gauss–Newton step within the limits (held DOFs at active limits)."""
        free = np.ones(q.size, dtype=bool)
        for _ in range(2):
            Jf = J[:, free]
            H = Jf.T @ Jf
            H[np.diag_indices_from(H)] += lam * (np.diag(H) + 1e-6)
            delta = np.zeros(q.size)
            delta[free] = np.linalg.solve(H, -Jf.T @ r)
            at_low = (q <= self.lower + 1e-12) & (delta < 0)
            at_high = (q >= self.upper - 1e-12) & (delta > 0)
            held = (at_low | at_high) & free
            if not held.any():
                break
            free &= ~held
            if not free.any():
                return q.copy()
        biggest = float(np.max(np.abs(delta)))
        if biggest > self.options.max_step:
            delta *= self.options.max_step / biggest
        return np.clip(q + delta, self.lower, self.upper)

    def _descend(self, q: np.ndarray, target: np.ndarray, with_collision: bool,
                 iterations: int) -> tuple[np.ndarray, int]:
        """LM iterations from q until the pose is reached (and, with collision, no pair
        penetrates); returns the last accepted q and the iterations used."""
        r, J, e, contacts = self._residual(q, target, with_collision)
        cost, lam = float(r @ r), 1e-3
        for k in range(iterations):
            if self._done(e, contacts, with_collision):
                return q, k
            trial = self._step(q, r, J, lam)
            r2, J2, e2, c2 = self._residual(trial, target, with_collision)
            cost2 = float(r2 @ r2)
            if cost2 < cost:
                q, r, J, e, contacts, cost = trial, r2, J2, e2, c2, cost2
                lam = max(lam / 3.0, 1e-7)
            else:
                lam = min(lam * 8.0, 1e6)
                if lam >= 1e6:
                    return q, k + 1
        return q, iterations

    def _done(self, e: np.ndarray, contacts: list[Contact], with_collision: bool) -> bool:
        pos, ang = self.errors(e)
        if pos > self.options.pos_tol or ang > self.options.rot_tol:
            return False
        return not with_collision or all(c.distance >= 0.0 for c in contacts)

    def solve(self, q0: np.ndarray, target: np.ndarray) -> LocalOutcome:
        """Phase 1 (pose), then phase 2 (pose and collision) if the answer collides."""
        q = np.clip(np.asarray(q0, float), self.lower, self.upper)
        q, used = self._descend(q, target, False, self.options.max_iter)
        contact = self.deepest(q)
        if contact is not None and -contact.distance <= self.options.repair_depth:
            q, more = self._descend(q, target, True, self.options.collision_iter)
            used += more
            contact = self.deepest(q)
        pos, ang = self.errors(self.pose_rows(q, target)[0])
        return LocalOutcome(q, pos, ang, contact, used)
