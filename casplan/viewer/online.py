"""Online replanning live in the browser: the robot, the moving obstacles, the current plan.

:class:`LiveView` is updated from the loop that runs the replanner (it reads the collision world
and CasADi Functions, which are not thread-safe) after every tick: the robot at the state it is
in (or the waypoint of the plan it is at), the obstacles where they are, faint ghosts of the
current plan at every waypoint and its path, the closest contact the plan's collision rows see
(coloured against the margin), and a plot of tick time [ms] and clearance [m] over the ticks.

Node names (see :mod:`casplan.viewer.nodes`): ``/robot/<link>``, ``/scene/<obstacle>``,
``/trajectory/ghosts/<link>/visual_<i>``, ``/trajectory/ee_path``, ``/contacts/…``.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np

from casplan.online.kinematics import TrajectoryPoses
from casplan.viewer import nodes
from casplan.viewer.contacts import ShownContact
from casplan.viewer.meshes import link_visuals
from casplan.viewer.server import DEFAULT_HOST, DEFAULT_PORT, Out, say, start_server
from casplan.viewer.trajectory import end_effector, targets

CAMERA_DIRECTION = np.array([0.4, -0.7, 1.0])
"""From the task's centre towards the camera: front right, well above (to see the zones)."""
CAMERA_DISTANCE = 2.2
"""Camera distance from the task's centre, in radii of its bounding sphere."""


def closest_contact(replanner) -> ShownContact | None:
    """The closest contact of the plan's collision rows at the last evaluation, or None."""
    best = None
    for rows in replanner.rows.collision:
        chosen = rows.last
        if chosen.distance.size == 0:
            continue
        k = int(np.argmin(chosen.distance))
        d = float(chosen.distance[k])
        if best is not None and d >= best.distance:
            continue
        a, b = chosen.point_a[k], chosen.point_b[k]
        gap = b - a
        normal = gap / d if abs(d) > 1e-9 else np.array([0.0, 0.0, 1.0])
        margin = float(rows.filler.margin[chosen.slot[k]])
        link, other = chosen.names[k]
        best = ShownContact(link, other, d, margin, a.copy(), b.copy(), normal)
    return best


def status_markdown(tick, clearance: float | None, contact: ShownContact | None) -> str:
    """The status panel: tick, status, time, violations, clearance and the closest contact."""
    lines = [f"**tick {tick.index}**: {tick.status.value}", "",
             f"time {tick.seconds * 1e3:.2f} ms, {tick.iterations} iteration(s), "
             f"{tick.qp_solves} QP(s)",
             f"violation {tick.max_violation:.2g} (goal {tick.goal_violation:.2g}, "
             f"collision {tick.collision_violation:.2g})"]
    if clearance is not None:
        lines.append(f"dense clearance {clearance * 1e3:.0f} mm")
    if contact is not None:
        lines.append(f"closest: {contact.describe()}")
    return "  \n".join(lines)


class LiveView:
    """A browser view of a :class:`casplan.online.Replanner` as it runs (module docstring).

    Args:
        replanner: The replanner (its problem gives the robot, the scene and the targets).
        server: A viser server to draw into (default: a new one on ``host:port``).
        host, port: Where a new server listens.
        out: Where to say the URL (None: silent).
        history: Ticks kept in the plot.
    """

    def __init__(self, replanner, server=None, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, out: Out = "stdout", history: int = 300) -> None:
        problem = replanner.problem
        self.replanner = replanner
        self.server: Any
        self.server, self.url = (server, "") if server is not None else start_server(host, port,
                                                                                     out)
        robot, kin = problem.robot, problem.kinematics
        self.visuals = link_visuals(robot)
        moving = set(kin.moving_links())
        self.links = [k for k in robot.link_names if k in self.visuals]
        self.moving = [k for k in self.links if k in moving]
        self.ee = end_effector(problem)
        p = kin.parameter_values()
        self._plan = TrajectoryPoses(kin, [*self.moving, self.ee], problem.n_steps, p)
        self._state = TrajectoryPoses(kin, self.links, 1, p)
        self._times: deque[tuple[int, float, float]] = deque(maxlen=history)
        self._ghosts: list = []
        self._setup(problem)

    def _setup(self, problem) -> None:
        scene = self.server.scene
        scene.add_grid("/grid", width=10.0, height=10.0, cell_size=0.5, section_size=1.0)
        self.obstacles = nodes.add_obstacles(self.server, problem.scene)
        nodes.add_targets(self.server, targets(problem))
        self._state.update(problem.x_init[0])
        T = self._state.T[0]
        self.frames = nodes.add_robot(self.server, self.visuals, self.links, T)
        gui = self.server.gui
        with gui.add_folder("Replanning"):
            self.status = gui.add_markdown("waiting for the first tick")
        with gui.add_folder("Tick time and clearance"):
            self.plot = gui.add_uplot(data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                                      title="tick [ms] and clearance [m]", aspect=1.4,
                                      **_plot_config())
        self._plan.update(problem.x_init.ravel())
        points = [self._plan.T[:, :, :3, 3].reshape(-1, 3),
                  *[o.T_world[:3, 3][None] for o in problem.scene]]
        pts = np.concatenate(points)
        centre = (pts.min(0) + pts.max(0)) / 2
        radius = max(float(np.linalg.norm(pts.max(0) - pts.min(0))) / 2, 0.5)
        direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + CAMERA_DISTANCE * radius * direction)

    def update(self, tick, state: np.ndarray | None = None,
               clearance: float | None = None) -> None:
        """Show a tick: the robot at ``state`` (default the plan's first waypoint), the plan,
        the obstacles, the closest contact, and the tick in the plot."""
        plan = tick.trajectory
        q = plan[0] if state is None else np.asarray(state, float)
        self._state.update(q)
        self._plan.update(plan.ravel())
        T_state, T_plan = self._state.T[0], self._plan.T
        contact = closest_contact(self.replanner)
        self._times.append((tick.index, tick.seconds * 1e3,
                            np.nan if clearance is None else clearance))
        with self.server.atomic():
            for link, T in zip(self.links, T_state, strict=True):
                wxyz, xyz = nodes.wxyz_xyz(T)
                frame = self.frames[link]
                frame.wxyz, frame.position = wxyz, xyz
            for obstacle in self.replanner.problem.scene:
                handle = self.obstacles.get(obstacle.name)
                if handle is not None:
                    handle.wxyz, handle.position = nodes.wxyz_xyz(obstacle.T_world)
            ghosts = T_plan[:, : len(self.moving)]
            if self._ghosts:
                nodes.move_ghosts(self._ghosts, self.visuals, self.moving, ghosts)
            else:
                self._ghosts = nodes.add_ghosts(self.server, self.visuals, self.moving, ghosts)
            nodes.add_path(self.server, T_plan[:, -1, :3, 3])
            nodes.show_contacts(self.server, [] if contact is None else [contact])
            self.status.content = status_markdown(tick, clearance, contact)
            data = np.array(self._times, float).T
            self.plot.data = (data[0], data[1], data[2])

    def node_names(self) -> list[str]:
        """Names of the scene nodes the server holds."""
        registry = getattr(self.server.scene, "_handle_from_node_name", None)
        return sorted(registry) if registry is not None else []

    def close(self) -> None:
        """Stop the server (when this view started it)."""
        if self.url:
            import contextlib
            import io

            with contextlib.redirect_stdout(io.StringIO()):
                self.server.stop()


def _plot_config() -> dict:
    return {
        "series": ({"label": "tick"},
                   {"label": "tick ms", "stroke": "#1f5fbf", "width": 2, "scale": "ms"},
                   {"label": "clearance m", "stroke": "#2a9d4a", "width": 2, "scale": "m"}),
        "scales": {"x": {"time": False, "auto": True}, "ms": {"auto": True},
                   "m": {"auto": True}},
        "axes": ({}, {"scale": "ms"}, {"scale": "m", "side": 1, "grid": {"show": False}}),
    }


def view_benchmark(law, ticks: int, workcell, period: float = 0.1, out: Out = "stdout",
                   port: int = DEFAULT_PORT) -> int:
    """``casplan bench online --view``: the continuous benchmark run live, paced at ``period``
    seconds per tick, the robot playing the current plan waypoint by waypoint; then serves
    until Ctrl-C."""
    from casplan.online import Replanner
    from casplan.online.quality import dense_clearance
    from casplan.online.scenes import HUMAN, benchmark_problem, translation

    problem = benchmark_problem("continuous", workcell=workcell)
    base = problem.scene[HUMAN].T_world[:3, 3].copy()
    replanner = Replanner(problem)
    view = LiveView(replanner, port=port, out=out)
    say(out, f"casplan bench online --view: {view.url} (Ctrl-C to stop)")
    try:
        tick = replanner.step()
        view.update(tick)
        for i in range(ticks):
            start = time.monotonic()
            replanner.update_obstacle(HUMAN, translation(base + law.offset(i)))
            tick = replanner.step()
            clearance = dense_clearance(problem, tick.trajectory, [HUMAN]).distance
            view.update(tick, tick.trajectory[i % problem.n_steps], clearance)
            time.sleep(max(period - (time.monotonic() - start), 0.0))
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        return 0
    finally:
        view.close()
