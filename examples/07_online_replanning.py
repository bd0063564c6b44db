"""Online replanning: a UR5 on a 2-axis gantry carries its tool across the cell while a person
walks through it; every tick the obstacle moves, the robot executes one waypoint of the plan
and the replanner hands back a new collision-free plan from where the robot is.

    python examples/07_online_replanning.py            # print every tick
    python examples/07_online_replanning.py --view     # and watch it live in the browser

The workcell is casplan's own (casplan.online.workcell: example-robot-data's UR5 hung from a
gantry composed in memory); the tesseract benchmark is ``casplan bench online``.
"""

import argparse
import time

import numpy as np

from casplan.online import OnlineSettings, Replanner
from casplan.online.quality import dense_clearance
from casplan.online.workcell import PERSON, person_position, workcell_problem
from casplan.sym import pose_matrix

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--ticks", type=int, default=20, help="ticks to run (default 20)")
parser.add_argument("--view", action="store_true", help="show it live in the browser")
args = parser.parse_args()

problem = workcell_problem()
replanner = Replanner(problem, OnlineSettings(shift=True))  # receding horizon
view = None
if args.view:
    from casplan.viewer.online import LiveView

    view = LiveView(replanner)
tick = replanner.step()  # the first call solves fully
state = tick.trajectory[0]
print(f"first plan: status {tick.status.value}, {tick.seconds * 1e3:.0f} ms")
times, worst = [], np.inf
for i in range(1, args.ticks + 1):
    state = tick.trajectory[1]  # the robot executed one waypoint of the last plan
    replanner.update_obstacle(PERSON, pose_matrix(person_position(i), [1, 0, 0, 0]))
    tick = replanner.step(current_state=state)
    clearance = dense_clearance(problem, tick.trajectory)
    print(f"tick {i:3d}: status {tick.status.value:15s} {tick.seconds * 1e3:6.2f} ms  "
          f"clearance {clearance.distance * 1e3:5.0f} mm ({clearance.link} – "
          f"{clearance.obstacle or 'none within 0.5 m'})")
    times.append(tick.seconds)
    worst = min(worst, clearance.distance)
    if view is not None:
        view.update(tick, state, clearance.distance)
        time.sleep(0.15)
print(f"{len(times)} ticks: median {np.median(times) * 1e3:.2f} ms, smallest dense clearance "
      f"{worst * 1e3:.0f} mm")
if view is not None:
    print(f"serving {view.url} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        view.close()
