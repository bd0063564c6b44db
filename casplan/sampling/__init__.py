"""Sampling-based seeds for the optimizer: batched approximate posture checks and RRT-Connect.

:class:`PostureChecker` checks many postures at once against spheres and 26-DOPs
(:mod:`casplan.sampling.bodies`); :func:`sampled_path` plans a joint-space path with
RRT-Connect over it and shortens it, as a multi-start's initial trajectory
(:mod:`casplan.sampling.rrt`).
"""

from casplan.sampling.checker import PostureChecker
from casplan.sampling.seed import SampledPath, sampled_path

__all__ = ["PostureChecker", "SampledPath", "sampled_path"]
