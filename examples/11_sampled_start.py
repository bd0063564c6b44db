"""A sampled start where straight lines and waypoints fail: MotionBenchMaker Fetch bookshelf #6.

The Fetch starts tucked beside its torso and must reach into a shelf; the optimizer from the
straight line converges inside the shelf. :func:`casplan.sampling.sampled_path` plans a joint
path with RRT-Connect over a fast approximate collision check (compiled with numba; the first
run compiles it, some 20 s, then it is cached), and the optimizer starts from it: the result is
certified collision-free by the dense check, as every success is. The set and the model ship
with casplan (``casplan/data/mbm``, ``casplan/data/robots/fetch``).
Run: ``python examples/11_sampled_start.py [scene] [index]``.
"""

import sys
import warnings

import numpy as np

import casplan
from casplan import data
from casplan.bench.mbm import MBMDataWarning, fit_to_robot, load_mbm, problem_spec
from casplan.sampling import sampled_path


def main(scene: str = "bookshelf_small", index: int = 6) -> casplan.Result:
    urdf = data.robot_urdf("fetch")
    robot = casplan.Robot.load(urdf, srdf=data.robot_dir("fetch") / "fetch.srdf")
    with warnings.catch_warnings():  # the set's wheel joints are not joints of this model
        warnings.simplefilter("ignore", MBMDataWarning)
        mbm = fit_to_robot(load_mbm(data.mbm_file("fetch")), robot, "mbm_fetch_dev.json")
    problem_data = next(p for p in mbm.problems[scene] if p.index == index)
    problem = casplan.compile(problem_spec(problem_data, mbm, urdf, robot), robot)
    straight = casplan.solve(problem, waypoints=[])
    print(f"straight line: success={straight.success}  {straight.summary()}")
    found = sampled_path(problem, np.asarray(problem_data.goal, float), time_limit=3.0, seed=0)
    assert found.path is not None, "no sampled path in 3 s"
    print(f"sampled path: {len(found.path)} nodes, {found.rounds} rounds, {found.seconds:.2f} s")
    result = casplan.solve(problem, waypoints=[found.path[1:-1]])  # a path's inner nodes
    print(result.summary())  # every start tried, and which one won
    assert result.success, result.safety
    return result


if __name__ == "__main__":
    args = sys.argv[1:]
    main(args[0] if args else "bookshelf_small", int(args[1]) if len(args) > 1 else 6)
