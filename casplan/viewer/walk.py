"""A walk in the viewer: the robot along every phase, the support polygons, the COM's path.

Beyond a trajectory's nodes (:mod:`casplan.viewer.nodes`), a :class:`WalkViewer` draws::

    /walk/support/<i>        the support polygon of phase i on the ground (faint)
    /walk/support/current    the shown waypoint's phase's polygon (bright)
    /walk/com_path           the COM's ground projection along the walk (a line)
    /walk/com                the COM's ground projection at the shown waypoint (a point)

and puts the phases on the timeline: the waypoint slider is marked where each phase starts,
and a panel names the shown waypoint's phase, its status and its support margin.
"""

from __future__ import annotations

import numpy as np

from casplan.humanoid.result import WalkResult
from casplan.humanoid.walk import com_path
from casplan.viewer.nodes import node
from casplan.viewer.server import DEFAULT_HOST, DEFAULT_PORT, Out
from casplan.viewer.viewer import Viewer

GROUND_Z = 0.002
"""Height of the drawn polygons and COM path above the ground, so the grid does not hide
them [m]."""
POLYGON_COLOR, CURRENT_COLOR = (120, 160, 120), (20, 200, 60)
COM_COLOR = (200, 30, 160)
CAMERA_OFFSET = np.array([1.0, -2.2, 1.6])
"""Camera position from the point it looks at, the walk's middle [m]."""


def polygon_segments(vertices: np.ndarray, z: float = GROUND_Z) -> np.ndarray:
    """(k, 2, 3) segments of a closed polygon (k, 2) at height z."""
    v = np.asarray(vertices, np.float32)
    points = np.c_[v, np.full(len(v), z, np.float32)]
    return np.stack([points, np.roll(points, -1, axis=0)], axis=1)


def phase_text(walk: WalkResult, step: int) -> str:
    """The panel's markdown: which phase a waypoint belongs to, its outcome."""
    index = int(walk.phase_of[step])
    phase = walk.phases[index]
    return (f"**{phase.name}**  \nphase {index + 1} of {len(walk.phases)} ({phase.kind}), "
            f"waypoints {phase.first}–{phase.last}  \nstatus `{phase.status}`, max violation "
            f"{phase.max_violation:.2g}, support margin {phase.min_support_margin_m * 1e3:.1f} mm")


class WalkViewer(Viewer):
    """The viewer of a :class:`~casplan.humanoid.WalkResult` (see the module docstring).

    Args:
        walk: The planned walk (its phases carry their problems).
        server, host, port, out: As for :class:`~casplan.viewer.viewer.Viewer`.
    """

    def __init__(self, walk: WalkResult, server=None, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, out: Out = "stdout") -> None:
        problem = walk.phases[0].problem
        if problem is None:
            raise ValueError("a walk to show needs its phase problems (a WalkResult of "
                             "plan_walk, not one read back from a file)")
        self.walk = walk
        self.com = com_path(problem, walk.trajectory)
        super().__init__(problem, server, host, port, out)
        with self.server.gui.add_folder("Walk phase", order=0.5):
            self.phase_text = self.server.gui.add_markdown(phase_text(walk, 0))
        self._walk_nodes()
        violations = {p.name: p.max_violation for p in walk.phases}
        self.show(walk.trajectory, {}, violations, status=walk.message, step=0)

    def _frame_camera(self, view) -> None:
        """From the front right, closer than a trajectory's framing: the feet, the polygons
        and the COM's path on the ground matter here."""
        ground = self.com[:, :2]
        centre = np.array([*(ground.min(0) + ground.max(0)) / 2, 0.45])
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(centre + CAMERA_OFFSET)

    def _timeline(self) -> tuple[int, tuple | None]:
        """Every waypoint of the walk, marked with the phase numbers where each phase starts."""
        marks = tuple((p.first, str(i + 1)) for i, p in enumerate(self.walk.phases))
        return len(self.walk.trajectory), marks

    def _walk_nodes(self) -> None:
        scene = self.server.scene
        for i, phase in enumerate(self.walk.phases):
            scene.add_line_segments(node("walk", "support", str(i)),
                                    polygon_segments(phase.support), colors=POLYGON_COLOR,
                                    thickness=0.002)
        ground = np.c_[self.com[:, :2], np.full(len(self.com), GROUND_Z)].astype(np.float32)
        if len(ground) >= 2:
            scene.add_line_segments(node("walk", "com_path"),
                                    np.stack([ground[:-1], ground[1:]], axis=1),
                                    colors=COM_COLOR, thickness=0.003)
        self.com_point = scene.add_point_cloud(node("walk", "com"), ground[:1],
                                               colors=COM_COLOR, point_size=0.03,
                                               point_shape="circle")

    def set_step(self, step: int) -> None:
        """The robot at waypoint ``step``, with its phase's polygon, COM point and name."""
        super().set_step(step)
        walk = getattr(self, "walk", None)
        if walk is None or self.view is None:
            return
        step = self.step
        phase = walk.phases[int(walk.phase_of[step])]
        with self._lock, self.server.atomic():
            self.com_point.points = np.array([[*self.com[step, :2], GROUND_Z]], np.float32)
            self.server.scene.add_line_segments(node("walk", "support", "current"),
                                                polygon_segments(phase.support, 2 * GROUND_Z),
                                                colors=CURRENT_COLOR, thickness=0.006)
            self.phase_text.content = phase_text(walk, step)


def view_walk(walk: WalkResult, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
              out: Out = "stdout") -> WalkViewer:
    """A :class:`WalkViewer` of a walk, with the URL said on ``out``."""
    return WalkViewer(walk, host=host, port=port, out=out)
