"""Interactive solving (the original's ``SetInteractive``): pause after each SQP iteration.

``casplan.viewer.solve_interactive(problem)`` (or ``casplan.solve(problem,
callback=casplan.viewer.interactive(problem))``) shows each accepted iterate in the browser
(trajectory, contacts, costs, the progress plot) and waits for a button:

- **Step**: run one more iteration and pause again;
- **Continue**: run to the end, still showing each iterate;
- **Stop showing**: run to the end without updating the viewer.

A pause ends by itself after ``timeout`` seconds (for scripts), and when the last browser tab
that was watching closes: closing the browser never stops or hangs a solve. This module does not
import viser until a session starts. ``casplan.solve`` knows nothing of it: the interactive mode
is a callback wrapped around the solve.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

from casplan.viewer.server import DEFAULT_HOST, DEFAULT_PORT, Out, say

if TYPE_CHECKING:
    from casplan.problem import Problem
    from casplan.result import Result
    from casplan.sqp.result import IterationRecord

MODES = ("step", "continue", "hidden")


_SHARED: dict = {}
"""The server of the Python path (one per process) and the session drawing into it."""


def interactive(problem: Problem, timeout: float | None = None, host: str = DEFAULT_HOST,
                port: int = DEFAULT_PORT) -> InteractiveSession:
    """A solve callback that pauses after each iteration, drawing on the process's one viewer.

    The server starts on the first call (``host``, ``port``) and is reused by later ones, so a
    script that solves several problems keeps one browser tab; a new problem resets the scene.

    Args:
        problem: The problem about to be solved.
        timeout: A pause ends by itself after this many seconds (None: wait for a button).
        host: Address of the viewer (loopback by default).
        port: First port to try.

    Raises:
        CasplanError: When viser is not installed (``pip install "casplan[viewer]"``).
    """
    from casplan.viewer.server import import_viser, start_server

    import_viser()
    if "server" not in _SHARED:
        _SHARED["server"], _SHARED["url"] = start_server(host, port)
    session = _SHARED.get("session")
    if session is None or session.problem is not problem:
        server = _SHARED["server"]
        server.scene.reset()
        server.gui.reset()
        session = interactive_callback(problem, server=server, url=_SHARED["url"])
        _SHARED["session"] = session
    session.timeout = timeout
    return session


def solve_interactive(problem: Problem, timeout: float | None = None,
                      host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                      **solve_options: Any) -> Result:
    """:func:`casplan.solve` with :func:`interactive` as its callback (the original's
    ``SetInteractive(True)`` followed by ``OptimizeProblem``); works with the SQP and Ipopt.

    Args:
        problem: The problem.
        timeout, host, port: As in :func:`interactive`.
        **solve_options: Passed to :func:`casplan.solve` (``callback`` excepted).
    """
    from casplan.solving import solve

    return solve(problem, callback=interactive(problem, timeout, host, port), **solve_options)


def close_shared() -> None:
    """Stop the viewer that :func:`interactive` started (a later call starts a new one)."""
    session, server = _SHARED.pop("session", None), _SHARED.pop("server", None)
    _SHARED.pop("url", None)
    if session is not None:
        session.resume("hidden")
    if server is not None:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def interactive_callback(problem, server=None, url: str = "", timeout: float | None = None,
                         host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                         out: Out = "stdout") -> InteractiveSession:
    """A solve callback that shows each iterate and pauses (see the module docstring).

    Args:
        problem: The compiled problem being solved.
        server: A viser server to draw into (default: a new one on ``host:port``).
        url: The page's URL, when ``server`` is given (for the terminal message).
        timeout: A pause ends by itself after this many seconds (None: wait for a button).
        host: Address of a new server.
        port: First port to try for a new server.
        out: Where to say the URL and the pauses (None: silent).

    Returns:
        The session; pass it as ``callback=`` to :func:`casplan.solve`.
    """
    from casplan.viewer.viewer import Viewer

    viewer = Viewer(problem, server=server, host=host, port=port, out=out)
    return InteractiveSession(problem, viewer, url or viewer.url, timeout, out)


class InteractiveSession:
    """Shows iterates in a :class:`~casplan.viewer.viewer.Viewer` and pauses between them.

    Attributes:
        mode: ``step`` (pause after each iteration), ``continue`` or ``hidden``.
        records: The accepted iterations of the current solve.
        step_button, continue_button, stop_button: The GUI handles of the three buttons.
        pauses: How many pauses this session has waited through.
    """

    def __init__(self, problem, viewer, url: str, timeout: float | None, out: Out) -> None:
        self.problem, self.viewer, self.url = problem, viewer, url
        self.timeout, self.out = timeout, out
        self.mode, self.pauses = "step", 0
        self.records: list[IterationRecord] = []
        self._resume = threading.Event()
        self._told = self._waiting = False
        gui = viewer.server.gui
        with gui.add_folder("Interactive solve", order=-1):
            self.status_text = gui.add_markdown("waiting for the first iteration")
            self.step_button = gui.add_button("Step")
            self.continue_button = gui.add_button("Continue")
            self.stop_button = gui.add_button("Stop showing")
        self.step_button.on_click(lambda _: self.resume("step"))
        self.continue_button.on_click(lambda _: self.resume("continue"))
        self.stop_button.on_click(lambda _: self.resume("hidden"))
        self._watched = False
        viewer.server.on_client_connect(self._on_connect)
        viewer.server.on_client_disconnect(self._on_disconnect)

    def _on_connect(self, _client) -> None:
        self._watched = True

    def _on_disconnect(self, _client) -> None:
        """The last tab closed: a pause ends and the solve runs to the end by itself."""
        if self._watched and self._waiting and not self.viewer.server.get_clients():
            self.mode = "continue"
            self._resume.set()

    @property
    def paused(self) -> bool:
        """Whether the solve is waiting for a button now."""
        return self._waiting

    def resume(self, mode: str) -> None:
        """End the pause; ``mode`` decides what the next iterations do (see :data:`MODES`)."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self._resume.set()

    def __call__(self, record, x) -> bool:
        """The solve callback: show the iterate, then pause in ``step`` mode. Never stops."""
        if self.records and record.time < self.records[-1].time:
            self.records = []  # a new solve (or a new start of the same solve)
        self.records.append(record)
        if self.mode == "hidden":
            return True
        self._show(record, x)
        if self.mode == "step":
            self._pause(record)
        return True

    def _show(self, record, x) -> None:
        from casplan.result import term_report

        values, _ = self.problem.evaluate(x)
        costs, violations = term_report(self.problem, x, values)
        label = f"iteration {record.iteration + 1} (penalty round {record.round})"
        self.viewer.show(self.problem.trajectory(x), costs, violations, self.records, label,
                         self.problem.spec.sqp_params.cnt_tolerance)

    def _say(self, text: str) -> None:
        say(self.out, text)

    def _pause(self, record) -> None:
        k = record.iteration + 1
        self.status_text.content = (f"**paused** after iteration {k}, merit {record.merit:.6g}, "
                                    f"max violation {record.max_violation:.3g}")
        if not self._told:
            self._say(f"interactive solve: open {self.url} and press Step or Continue")
            self._told = True
        self._resume.clear()
        self._waiting, self.pauses = True, self.pauses + 1
        try:
            self._wait()
        finally:
            self._waiting = False
        self.status_text.content = f"running ({self.mode}) after iteration {k}"

    def _wait(self) -> None:
        start = time.monotonic()
        while not self._resume.wait(0.05):
            if self.timeout is not None and time.monotonic() - start >= self.timeout:
                return
            if self._watched and not self.viewer.server.get_clients():
                self.mode = "continue"
                break
        if self.mode == "continue" and self._watched and not self.viewer.server.get_clients():
            self._say("interactive solve: the browser closed; running to the end")
