"""The trajectory viewer: a viser scene of one problem and the GUI that walks its trajectory."""

from __future__ import annotations

import contextlib
import io
import threading
import time
from typing import Any

import numpy as np

from casplan.viewer import nodes
from casplan.viewer.meshes import link_visuals
from casplan.viewer.panels import contacts_markdown, costs_markdown, progress_data, uplot_config
from casplan.viewer.server import DEFAULT_HOST, DEFAULT_PORT, Out, start_server
from casplan.viewer.trajectory import TrajectoryView, targets, trajectory_view

CAMERA_DIRECTION = np.array([0.6, -1.0, 0.5])
"""From the scene's centre towards the camera (world frame): front right, above."""
CAMERA_DISTANCE = 1.6
"""Camera distance from the scene's centre, in radii of the scene's bounding sphere."""


class Viewer:
    """A browser view of a compiled problem: robot, obstacles, targets and a trajectory.

    Args:
        problem: From :func:`casplan.compile`.
        server: A viser server to draw into (default: a new one on ``host:port``).
        host: Address to bind; loopback by default.
        port: First port to try (the next free one is taken when it is busy).
        out: Where to say the URL and port changes (None: silent).

    Scene node names are listed in :mod:`casplan.viewer.nodes`; :meth:`show` replaces the
    trajectory, :meth:`set_step` moves the robot to a waypoint.
    """

    def __init__(self, problem, server=None, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, out: Out = "stdout") -> None:
        self.problem = problem
        self.server: Any
        self.server, self.url = (server, "") if server is not None else start_server(host, port,
                                                                                     out)
        self.visuals = link_visuals(problem.robot)
        self.links = [link for link in problem.robot.link_names if link in self.visuals]
        moving = set(problem.robot.kinematics(list(problem.dofs)).moving_links())
        self.moving = [i for i, link in enumerate(self.links) if link in moving]
        self.view: TrajectoryView | None = None
        self.step = 0
        self._lock = threading.RLock()
        self._frames: dict = {}
        self._ghosts: list = []
        self._playing = threading.Event()
        self._player: threading.Thread | None = None
        self._closed = False
        self._static_scene()
        self._gui()

    # ------------------------------------------------------------------------- scene

    def _static_scene(self) -> None:
        scene = self.server.scene
        scene.add_grid("/grid", width=4.0, height=4.0, cell_size=0.25, section_size=1.0)
        self.obstacles = nodes.add_obstacles(self.server, self.problem.scene)
        self.targets = nodes.add_targets(self.server, targets(self.problem))

    def _frame_camera(self, view: TrajectoryView) -> None:
        points = [view.T_world_link[:, :, :3, 3].reshape(-1, 3)]
        points += [o.T_world[:3, 3][None] for o in self.problem.scene or []]
        pts = np.concatenate(points)
        lo, hi = pts.min(0), pts.max(0)
        centre = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.5)
        direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + CAMERA_DISTANCE * radius * direction)

    # ------------------------------------------------------------------------- GUI

    def _timeline(self) -> tuple[int, tuple | None]:
        """(waypoints on the timeline, marks below it: values or (value, label) pairs); a
        viewer of several problems in a row (a walk) shows more."""
        return self.problem.n_steps, None

    def _gui(self) -> None:
        gui = self.server.gui
        n, marks = self._timeline()
        with gui.add_folder("Trajectory"):
            self.slider = gui.add_slider("waypoint", min=0, max=max(n - 1, 1), step=1,
                                         initial_value=0, marks=marks)
            self.play_button = gui.add_button("Play")
            self.speed = gui.add_slider("speed [waypoints/s]", min=0.5, max=20.0, step=0.5,
                                        initial_value=4.0)
            self.ghost_box = gui.add_checkbox("ghosts", initial_value=True)
        with gui.add_folder("Contacts at the waypoint"):
            self.contacts_text = gui.add_markdown("no trajectory yet")
        with gui.add_folder("Costs and violations"):
            self.costs_text = gui.add_markdown("no trajectory yet")
        with gui.add_folder("SQP progress"):
            self.plot = gui.add_uplot(data=(np.zeros(1), np.zeros(1), np.zeros(1)),
                                      title="merit and max violation", aspect=1.4,
                                      **uplot_config())
        self.slider.on_update(lambda _: self.set_step(int(self.slider.value)))
        self.play_button.on_click(lambda _: self.toggle_play())
        self.ghost_box.on_update(lambda _: self._show_ghosts(bool(self.ghost_box.value)))

    def _show_ghosts(self, visible: bool) -> None:
        with self._lock:
            for handle in self._ghosts:
                handle.visible = visible

    def toggle_play(self) -> None:
        """Start or pause the playback (the Play / Pause button)."""
        if self._playing.is_set():
            self._playing.clear()
            self.play_button.label = "Play"
            return
        self._playing.set()
        self.play_button.label = "Pause"
        if self._player is None or not self._player.is_alive():
            self._player = threading.Thread(target=self._play, daemon=True, name="casplan-play")
            self._player.start()

    def _play(self) -> None:
        while self._playing.is_set() and not self._closed:
            time.sleep(1.0 / max(float(self.speed.value), 0.1))
            view = self.view
            if view is not None and self._playing.is_set():
                self.slider.value = (int(self.slider.value) + 1) % view.n_steps

    # ------------------------------------------------------------------------- content

    def show(self, trajectory: np.ndarray, costs: dict | None = None,
             violations: dict | None = None, log=None, status: str = "",
             tolerance: float = 1e-4, step: int | None = None) -> None:
        """Show a trajectory (replacing the previous one), its costs and its SQP log.

        Call it from the thread that owns the problem (it queries the collision world).

        Args:
            trajectory: (n_steps, n_dof) DOF values [rad or m].
            costs: Cost of each cost term, by name.
            violations: Largest violation of each constraint, by name [m or rad].
            log: :class:`casplan.sqp.result.IterationRecord` of the solve so far.
            status: A word for the panel (``converged``, ``iteration 3`` …).
            tolerance: Violations above it are marked.
            step: The waypoint to show (default: keep the current one).
        """
        view = trajectory_view(self.problem, trajectory, self.links)
        with self._lock, self.server.atomic():
            first = self.view is None
            self.view = view
            if first:
                self._frame_camera(view)
                self._frames = nodes.add_robot(self.server, self.visuals, self.links,
                                               view.T_world_link[0])
            self._replace_trajectory_nodes(view)
            self.costs_text.content = costs_markdown(costs or {}, violations or {}, tolerance,
                                                     status)
            self._plot(log or [])
            self.set_step(self.step if step is None else step)

    def _replace_trajectory_nodes(self, view: TrajectoryView) -> None:
        moving = [self.links[i] for i in self.moving]
        T = view.T_world_link[:, self.moving]
        if self._ghosts:
            nodes.move_ghosts(self._ghosts, self.visuals, moving, T)
        else:
            self._ghosts = nodes.add_ghosts(self.server, self.visuals, moving, T)
            self._show_ghosts(bool(self.ghost_box.value))
        nodes.add_path(self.server, view.ee_path)

    def _plot(self, log) -> None:
        it, merit, viol = progress_data(log)
        if it.size == 0:
            it, merit, viol = np.zeros(1), np.zeros(1), np.zeros(1)
        self.plot.data = (it, merit, viol)

    def show_result(self, result, step: int | None = None) -> None:
        """Show a :class:`casplan.Result`: its trajectory, costs, violations and log."""
        self.show(result.trajectory, result.costs, result.violations, result.log,
                  result.status, result.cnt_tolerance, step)

    def set_step(self, step: int) -> None:
        """Put the robot and the contacts at waypoint ``step`` (clipped to the trajectory)."""
        with self._lock:
            view = self.view
            if view is None:
                return
            step = int(np.clip(step, 0, view.n_steps - 1))
            self.step = step
            with self.server.atomic():
                for i in self.moving:
                    wxyz, xyz = nodes.wxyz_xyz(view.T_world_link[step, i])
                    frame = self._frames[self.links[i]]
                    frame.wxyz, frame.position = wxyz, xyz
                nodes.show_contacts(self.server, view.contacts[step])
                self.contacts_text.content = contacts_markdown(view.contacts[step], step)
            if int(self.slider.value) != step:
                self.slider.value = step

    # ------------------------------------------------------------------------- inspection

    def node_names(self) -> list[str]:
        """Names of the scene nodes the server holds (its own state, not the page's)."""
        registry = getattr(self.server.scene, "_handle_from_node_name", None)
        if registry is not None:
            return sorted(registry)
        return sorted(h.name for h in [*self._frames.values(), *self._ghosts])

    def close(self) -> None:
        """Stop the playback and the server."""
        self._closed = True
        self._playing.clear()
        if self.url:
            with contextlib.redirect_stdout(io.StringIO()):  # viser's "Server stopped"
                self.server.stop()
