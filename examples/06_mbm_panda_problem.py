"""One MotionBenchMaker Panda problem: bookshelf_small #1, solved with multi-start and checked.

The problem set and the Panda model it was made with ship with casplan (:mod:`casplan.data`:
``casplan/data/mbm``, ``casplan/data/robots/panda``). The spec is built by
:func:`casplan.bench.mbm.problem_spec`: 20 waypoints, joint-velocity cost, swept + self collision
(coeff 20, margin 3 cm), the joint goal, a straight-line start, then start → "ready" → goal if
that fails.
Run: ``python examples/06_mbm_panda_problem.py [scene] [index]``.
"""

import sys

import casplan
from casplan import data
from casplan.bench.mbm import load_mbm, problem_spec


def main(scene: str = "bookshelf_small", index: int = 1) -> casplan.Result:
    mbm = load_mbm(data.mbm_file("panda"))
    problem_data = next(p for p in mbm.problems[scene] if p.index == index)
    urdf = data.robot_urdf("panda")
    robot = casplan.Robot.load(urdf)
    problem = casplan.compile(problem_spec(problem_data, mbm, urdf, robot), robot)
    result = casplan.solve(problem)
    print(result.summary())
    for attempt in result.attempts:
        print(
            f"  attempt {attempt['init']:<14} {attempt['status']:<24} safe={attempt['safe']}"
            f"  {attempt['time'] * 1e3:.0f} ms"
        )
    print(f"total {result.timings['total'] * 1e3:.0f} ms")
    assert result.success, result.safety
    return result


if __name__ == "__main__":
    args = sys.argv[1:]
    main(args[0] if args else "bookshelf_small", int(args[1]) if len(args) > 1 else 1)
