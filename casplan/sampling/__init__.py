"""Sampling-based seeds for the optimizer: a fast approximate posture check and RRT-Connect.

:class:`PostureChecker` checks postures against obstacles and the robot's own links (link hulls
against 26-DOPs, :mod:`casplan.sampling.bodies`, in loops compiled with numba,
:mod:`casplan.sampling.kernel`); :func:`sampled_path` plans a joint-space path with RRT-Connect
over it (:mod:`casplan.sampling.rrt`) and shortens it, as a multi-start's initial trajectory.
"""

from casplan.sampling.checker import PostureChecker
from casplan.sampling.seed import SampledPath, sampled_path

__all__ = ["PostureChecker", "SampledPath", "sampled_path"]
