"""Link poses and their derivatives at many configurations, evaluated into numpy buffers.

One mapped CasADi function per batch size (powers of two) writes straight into preallocated numpy
arrays through ``Function.buffer()`` (no DM → numpy conversion, which costs more than the
evaluation for the derivative's ~10⁵ numbers). The layout: a mapped (r, c) output is stored column
by column, so an (n, …) C-ordered numpy array receives sample s at ``[s]``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.collision.kinematics import link_jacobians, shared

if TYPE_CHECKING:
    from casplan.kinematics import Kinematics

MAX_BATCH = 1024
"""Most configurations per call."""


class BatchFK:
    """World poses T (4, 4) and ∂T[:3, :]/∂q of ``links`` at batches of configurations.

    The function is the collision rows' (:func:`casplan.collision.kinematics.link_jacobians`
    of the links over one waypoint, shared per kinematics): the same poses and derivatives,
    built once.

    Args:
        kinematics: The group's kinematics.
        links: The links (at least one).
    """

    def __init__(self, kinematics: Kinematics, links: list[str]) -> None:
        jacobians = link_jacobians(kinematics, links, 1)
        self._f = jacobians.function
        self.n_links, self.n_dof = len(links), kinematics.q.numel()
        self.n_param = kinematics.p.numel()
        self.chains = jacobians.chains
        """(n_links, n_dof) True where a DOF moves a link (its pose depends on it
        structurally: a DOF off the link's chain has no entry in the Jacobian)."""
        self._maps: dict[int, tuple[Any, ...]] = {}

    def _mapped(self, size: int) -> tuple[Any, ...]:
        found = self._maps.get(size)
        if found is None:
            k12 = 12 * self.n_links
            arrays = (np.zeros((size, self.n_dof)), np.zeros((size, max(self.n_param, 1))),
                      np.zeros((size, k12)), np.zeros((size, self.n_dof, k12)))
            buf, run = self._f.map(size).buffer()
            for i in (0, 1):  # the stubs ask for a size: SWIG takes it from the buffer
                buf.set_arg(i, memoryview(arrays[i]))  # type: ignore[call-arg, arg-type]
                buf.set_res(i, memoryview(arrays[2 + i]))  # type: ignore[call-arg, arg-type]
            found = self._maps[size] = (buf, run, *arrays)
        return found

    def __call__(self, Q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T (n, n_links, 4, 4), dT (n, n_links, 3, 4, n_dof)) at Q (n, n_dof)."""
        Ts, dTs = [], []
        for start in range(0, len(Q), MAX_BATCH):
            chunk = Q[start:start + MAX_BATCH]
            size = max(8, 1 << (len(chunk) - 1).bit_length())
            _, run, qa, pa, flat, jac = self._mapped(size)
            qa[:len(chunk)] = chunk
            qa[len(chunk):] = chunk[-1]
            pa[:, :self.n_param] = np.asarray(p, float).reshape(1, -1)
            run()
            Ts.append(self._poses(flat[:len(chunk)]))
            dTs.append(jac[:len(chunk)].reshape(len(chunk), self.n_dof, self.n_links, 4, 3)
                       .transpose(0, 2, 4, 3, 1).copy())
        return np.concatenate(Ts), np.concatenate(dTs)

    def _poses(self, flat: np.ndarray) -> np.ndarray:
        n = len(flat)
        T = np.zeros((n, self.n_links, 4, 4))
        T[:, :, :3, :] = flat.reshape(n, self.n_links, 4, 3).transpose(0, 1, 3, 2)
        T[:, :, 3, 3] = 1.0
        return T


def batch_fk(kinematics: Kinematics, links: list[str]) -> BatchFK:
    """The :class:`BatchFK` of ``links``, built once per kinematics (a robot's kinematics of a
    group is cached, so every problem of that group shares it: building one — a symbolic
    Jacobian, its Function and a mapped call per batch size — cost ~12 ms, the certificate
    setup of each MotionBenchMaker problem). It keeps no state of a call: its buffers are
    copied out."""
    return shared(kinematics, ("batch_fk", tuple(links)), lambda: BatchFK(kinematics, list(links)))
