"""Link poses and point Jacobians of the collision links at every waypoint, in one CasADi call.

For link L with world pose T_L(q) = [R | t] and a point p fixed in L's frame, the world point is
p_w = R p + t and its Jacobian is

    J_L(p) = ∂p_w/∂q = Σ_c ∂T_L[:3, c]/∂q · [p; 1]_c        (3 × n_dof)

One mapped CasADi Function returns T_L and ∂T_L[:3, :]/∂q for every link and waypoint, so a whole
trajectory costs one call; point Jacobians are then a small contraction in numpy.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import TypeVar
from weakref import WeakKeyDictionary

import casadi as ca
import numpy as np


class BufferedCall:
    """A CasADi Function evaluated straight into numpy arrays (``Function.buffer``).

    Converting its dense outputs from DM to numpy costs ten times the evaluation itself (Talos's
    13 leg links at 7 waypoints: 1.5 ms against 0.14 ms); a function buffer writes them into
    preallocated arrays instead. Inputs and outputs are the flat column-major nonzeros, so a
    (rows, n) matrix argument is the C-order (n, rows) array. (CasADi's type stubs ask for a
    byte count beside each buffer; its SWIG wrapper takes it from the memoryview.)
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.buffer, self.trigger = function.buffer()
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, out in enumerate(self.outputs):
            self.buffer.set_res(i, memoryview(out))  # type: ignore[arg-type, call-arg]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """The outputs (copies) for flat C-order inputs of the right sizes."""
        kept = [np.ascontiguousarray(a, dtype=float).reshape(-1) for a in args]
        for i, a in enumerate(kept):
            if a.size != self.function.nnz_in(i):
                raise ValueError(f"{self.function.name()}: input {i} has {a.size} values, "
                                 f"expected {self.function.nnz_in(i)}")
            self.buffer.set_arg(i, memoryview(a))  # type: ignore[arg-type, call-arg]
        self.trigger()
        return [out.copy() for out in self.outputs]


MAPS_KEPT = 64
"""Mapped functions (one per number of configurations evaluated at once) a
:class:`LinkJacobians` keeps, the least recently used dropped first: the problems of a group
share one (:func:`link_jacobians`), and their swept segments ask for many sizes."""


def _kept(maps: OrderedDict[int, BufferedCall], n: int, make: Callable[[], BufferedCall]
          ) -> BufferedCall:
    """The call of size n from ``maps`` (made and kept if missing), marked most recent."""
    found = maps.get(n)
    if found is None:
        found = maps[n] = make()
        if len(maps) > MAPS_KEPT:
            maps.popitem(last=False)
    else:
        maps.move_to_end(n)
    return found


class LinkJacobians:
    """World poses (4×4) and pose derivatives of a fixed list of links at many waypoints.

    Args:
        kinematics: The group's :class:`casplan.kinematics.Kinematics`.
        links: The links whose poses are needed (e.g. every link with collision geometry that
            moves with the group).
        n_steps: Number of waypoints evaluated per call.
    """

    def __init__(self, kinematics, links: list[str], n_steps: int) -> None:
        self.links = list(links)
        self.index = {name: i for i, name in enumerate(self.links)}
        self.n_dof = kinematics.n_dof
        self.n_steps = n_steps
        q, p = kinematics.q, kinematics.p
        tops = [ca.vec(kinematics.link_pose(link)[:3, :]) for link in self.links]
        flat = ca.vertcat(*tops) if tops else ca.SX(0, 1)
        sparse = ca.jacobian(flat, q) if tops else ca.SX(0, self.n_dof)
        rows, cols = sparse.sparsity().get_triplet()
        self.chains = np.zeros((len(self.links), self.n_dof), dtype=bool)
        """(n_links, n_dof) True where a DOF moves a link (its pose depends on it
        structurally: a DOF off the link's chain has no entry in the Jacobian)."""
        self.chains[np.asarray(rows, dtype=int) // 12, np.asarray(cols, dtype=int)] = True
        single = ca.Function("collision_fk", [q, p], [ca.densify(flat), ca.densify(sparse)])
        self.function = single
        """(q, p) → (vec of every link's T[:3, :], its dense Jacobian), column-major."""
        self._mapped = single.map(n_steps) if n_steps > 1 else single
        self._pose_fn = ca.Function("collision_poses", [q, p], [ca.densify(flat)])
        self._pose_maps: OrderedDict[int, BufferedCall] = OrderedDict()
        self._jac_maps: OrderedDict[int, BufferedCall] = OrderedDict()

    def evaluate(self, X: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Poses and derivatives at every waypoint.

        Args:
            X: (n, n_dof) waypoints (n = n_steps uses the prebuilt map, any n works).
            p: Parameter values of the kinematics.

        Returns:
            T: (n, n_links, 4, 4) world poses.
            dT: (n, n_links, 3, 4, n_dof) derivatives of T[:3, :] with respect to q.
        """
        return self.evaluate_many(X, p)

    def evaluate_many(self, X: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`evaluate` for any number of waypoints (one mapped call per size)."""
        n = X.shape[0]
        if n == 0:
            k = len(self.links)
            return np.zeros((0, k, 4, 4)), np.zeros((0, k, 3, 4, self.n_dof))
        mapped = _kept(self._jac_maps, n, lambda: BufferedCall(
            self._mapped if n == self.n_steps else self.function.map(n)))
        flat, jac = mapped(X, np.tile(np.asarray(p, float).reshape(-1), n))
        return self._unpack(flat, jac, n)

    def _unpack(self, flat: np.ndarray, jac: np.ndarray, n: int
                ) -> tuple[np.ndarray, np.ndarray]:
        """T (n, k, 4, 4) and dT (n, k, 3, 4, n_dof) from the column-major outputs: flat[t]
        holds vec(T_L[:3, :]) of every link L, jac[t, j] its derivative along DOF j."""
        k = len(self.links)
        T = np.zeros((n, k, 4, 4))
        T[:, :, :3, :] = flat.reshape(n, k, 4, 3).transpose(0, 1, 3, 2)
        T[:, :, 3, 3] = 1.0
        J = jac.reshape(n, self.n_dof, k, 4, 3)
        return T, J.transpose(0, 2, 4, 3, 1)

    def poses_many(self, X: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(n, n_links, 4, 4) world poses of any number of waypoints (no derivatives), one call."""
        n, k = X.shape[0], len(self.links)
        mapped = _kept(self._pose_maps, n, lambda: BufferedCall(self._pose_fn.map(n)))
        (flat,) = mapped(X, np.tile(np.asarray(p, float).reshape(-1), n))
        T = np.zeros((n, k, 4, 4))
        T[:, :, :3, :] = flat.reshape(n, k, 4, 3).transpose(0, 1, 3, 2)
        T[:, :, 3, 3] = 1.0
        return T


_SHARED: WeakKeyDictionary = WeakKeyDictionary()
"""Kinematics → {key: object}: what every problem of a group shares (:func:`shared`)."""

Shared = TypeVar("Shared")


def shared(kinematics, key: tuple, make: Callable[[], Shared]) -> Shared:
    """The object under ``key`` of ``kinematics`` (``make()`` the first time): kept as long as
    the kinematics lives. A robot's kinematics of a group is cached, so every problem of that
    group and robot gets the same object."""
    table = _SHARED.setdefault(kinematics, {})
    if key not in table:
        table[key] = make()
    return table[key]


def link_jacobians(kinematics, links: list[str], n_steps: int) -> LinkJacobians:
    """The :class:`LinkJacobians` of ``links`` over ``n_steps`` waypoints, built once per
    kinematics (a robot's :meth:`~casplan.robot.Robot.kinematics` of a group is cached, so
    every problem of that group, robot and size shares them: building them — a symbolic
    Jacobian and its mapped Function — cost ~2.5 ms each, a sixth of compiling a
    MotionBenchMaker problem). They hold no state of a problem: the parameter values come
    with every call."""
    return shared(kinematics, ("link_jacobians", tuple(links), int(n_steps)),
                  lambda: LinkJacobians(kinematics, list(links), n_steps))


def point_jacobian(dT_link: np.ndarray, point_local: np.ndarray) -> np.ndarray:
    """(3, n_dof) Jacobian of a point fixed in a link's frame, from the link's ∂T[:3, :]/∂q."""
    return dT_link[:, :3].transpose(0, 2, 1) @ np.asarray(point_local, float) + dT_link[:, 3]
