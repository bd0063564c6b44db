"""The tutorial's arm_to_joint_target with its table: collision cost, swept hulls, dense check.

Loads ``specs/pr2_arm_to_joint_target_table.yaml`` (the table is the spec's own obstacle; the
torso is raised to 0.3 m, see the spec's comment), solves it, and checks the whole motion densely
(no joint moves more than 0.01 rad and no collision-shape point more than 1 cm between samples).
Run: ``python examples/05_arm_to_joint_target_table.py``.
"""

from pathlib import Path

import casplan
from casplan.check import trajectory_is_safe

SPEC = Path(__file__).resolve().parent.parent / "specs" / "pr2_arm_to_joint_target_table.yaml"


def main() -> casplan.Result:
    problem = casplan.compile(SPEC)
    result = casplan.solve(problem)  # runs the dense check itself: result.safe, result.safety
    print(result.summary())
    report = trajectory_is_safe(result.trajectory, problem)
    print("dense check:", report.describe())
    assert result.success and report.safe, result.safety
    return result


if __name__ == "__main__":
    main()
