"""Benchmark settings: read from YAML, every field with a default tuned on the dev sets.

The defaults were chosen on the MotionBenchMaker Panda development set: 20 waypoints, swept + self
collision as a cost with coeff 40 (as the TrajOpt paper's benchmark; 20 left more converged
trajectories a few millimetres inside obstacles between waypoints in the cage) and a 3 cm margin,
Clarabel for the hinge-heavy QPs, stalled starts abandoned after 6 steps without 1 % progress, and
a round converged once the model promises less than 1 % (13 % faster than 0.1 % at the same
success on 105 problems, paths 1 % longer).
Collision as a constraint and random waypoints were measured and made things worse.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from casplan.errors import SpecError
from casplan.spec.errors import spec_error_from

FirstJoint = Literal["keep", "mean", "goal", "start"]
"""How a waypoint's first joint is set: kept, or the mean of start and goal, the goal's, the
start's."""


class BenchSettings(BaseModel):
    """How every problem of a benchmark run is posed and solved."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    n_steps: int = Field(default=20, ge=2)
    """Waypoints per trajectory."""
    coeff: float = Field(default=40.0, ge=0)
    """Collision penalty coefficient [cost per m]."""
    dist_pen: float = 0.03
    """Collision margin against obstacles [m]."""
    collision_role: Literal["cost", "constraint"] = "cost"
    """Collision as a hinge cost (coeff) or as a constraint (its penalty grows until satisfied)."""
    continuous: bool = True
    """Swept-hull collision between waypoints (else waypoints only)."""
    self_collision: bool = True
    """Self-collision rows at the waypoints."""
    self_dist_pen: float | None = None
    """Self-collision margin [m] (default min(0.01, dist_pen))."""
    max_contacts: int = Field(default=16, ge=1)
    """Collision rows per waypoint or segment, the closest contacts filling them (the term's
    own default is 8). A contact left out is one the model cannot see: a step moves it closer,
    it displaces a farther one from the slots, and the exact merit rises where the model
    promised a fall (a rejected step, then a box a tenth the size). With 8, 8.6 % of the
    Fetch's slot runs left contacts out (13 links with geometry, the cage's bars), 0.4 % of the
    Panda's. With 16 the dev sets took 11 % (Fetch), 6 % (UR5) and 3 % (PR2) fewer SQP steps
    and 2 % more on the Panda; the Fetch solved 342 of 343 problems against 340 and 88 % from
    its first start against 85 %, its p95 fell 11 %; each step costs more, and the Panda's
    and the PR2's medians rose 5–10 %."""
    collision_params: dict[str, Any] = Field(default_factory=dict)
    """Further parameters of the collision term (``casplan schema``: e.g. ``self_continuous``,
    ``max_sweep_deviation``), over the ones above."""
    waypoints: list[list[float]] | None = None
    """Waypoint postures of the multi-start (default: the problem set's own)."""
    waypoint_first_joint: list[FirstJoint] = Field(
        default_factory=lambda: list[FirstJoint](["mean", "goal", "start"]))
    """Variants of each waypoint with its first joint replaced (mean of start and goal …)."""
    multi_init: bool = True
    """Try waypoint starts after the straight line (else the straight line only)."""
    derived_waypoints: int = Field(default=8, ge=0)
    """Waypoint postures derived from the robot and the scene (:mod:`casplan.waypoints`: SRDF
    postures and random samples, chosen by clearance and by how little their paths collide),
    for problems whose set has none of its own; found only when the first start fails. 8, not
    4: the Fetch dev set's failures had used a median 5.3 s of their 10 s with 4, and 4 more
    solved 17 of its 134 failures (every robot is measured in the closing note)."""
    sampled_paths: int = Field(default=3, ge=0)
    """Sampled paths tried as starts (:func:`casplan.sampling.sampled_path`: RRT-Connect over
    a compiled approximate check, shortcut; each with its own seed, searched only when the
    start before failed), right after the straight line and before the waypoint postures, for
    problems whose set has no waypoints of its own; 0: none. Of the Fetch dev set's 51
    failures left after one path, a second or third seed solved 11."""
    sampled_path_time: float = Field(default=3.0, gt=0)
    """Seconds per sampled path's search (never into the budget's last second)."""
    waypoint_samples: int = Field(default=32, ge=0)
    """Random postures drawn for the derived waypoints (seeded by the problem's key)."""
    random_waypoints: int = Field(default=0, ge=0)
    """Collision-free random postures tried last (seeded by the problem's key); they did not
    lift success on the MotionBenchMaker Panda dev set, so none by default."""
    qp: Literal["osqp", "clarabel", "auto"] = "auto"
    """QP backend of the SQP."""
    sqp: dict[str, Any] = Field(
        default_factory=lambda: {"stall_iterations": 6, "min_approx_improve_frac": 0.01})
    """SQP parameters (casplan.SQPParams fields)."""
    time_limit: float = Field(default=10.0, gt=0)
    """Seconds per problem, all starts together (the solver stops itself)."""
    kill_after: float = Field(default=30.0, gt=0)
    """Seconds past ``time_limit`` after which a problem that has not returned (a hang, e.g. in
    a native library) is cut: its worker is killed and replaced, the problem recorded as timed
    out. The margin covers what runs outside the solver's own limit: compiling the problem, the
    validity check and the dense check of the result."""


def load_settings(path: str | Path | None) -> BenchSettings:
    """Settings from a YAML file (None: the defaults)."""
    if path is None:
        return BenchSettings()
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise SpecError(str(path), f"cannot read the settings: {err}") from err
    try:
        return BenchSettings.model_validate(data)
    except ValidationError as err:
        raise spec_error_from(err, BenchSettings, prefix=str(path)) from None
