"""The trajoptpy tutorial's drive-and-reach: the PR2 drives across TrajOpt's kitchen and reaches
a pose above the counter, base + torso + right arm (11 DOF) in one trajectory.

Loads ``specs/pr2_drive_and_reach_kitchen.yaml`` (``manip: rightarm+torso+base``; the collision
cost sweeps every link between waypoints, the base included; the ``ik`` init's endpoint is
``casplan.ik`` with the tutorial's base trick), solves it and checks the motion densely. The
same problem against the kitchen as the head camera sees it (a depth image as boxes, a mesh or
convex pieces) is ``casplan bench geometry``. Run: ``python examples/09_drive_and_reach.py``.
"""

from pathlib import Path

import numpy as np

import casplan
from casplan.check import trajectory_is_safe

SPEC = Path(__file__).resolve().parent.parent / "specs" / "pr2_drive_and_reach_kitchen.yaml"


def main() -> casplan.Result:
    robot = casplan.Robot.load("pr2")
    problem = casplan.compile(SPEC, robot)
    result = casplan.solve(problem)
    print(result.summary())
    base = result.trajectory[:, -3:]
    print(f"base: ({base[0, 0]:.2f}, {base[0, 1]:.2f}) → ({base[-1, 0]:.2f}, {base[-1, 1]:.2f}),"
          f" {np.linalg.norm(np.diff(base[:, :2], axis=0), axis=1).sum():.2f} m driven")
    report = trajectory_is_safe(result.trajectory, problem)
    print("dense check:", report.describe())
    assert result.success and report.safe, result.safety
    return result


if __name__ == "__main__":
    main()
