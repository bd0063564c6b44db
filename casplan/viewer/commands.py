"""``casplan view``, ``casplan render`` and the viewer side of ``casplan solve --view``.

A result file does not have to name its spec: ``--spec`` gives it, else the result's
``spec_path`` (or ``spec``) entry, tried as given and then relative to the result file.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import fields
from pathlib import Path

from casplan.errors import CasplanError
from casplan.viewer.server import DEFAULT_HOST, DEFAULT_PORT, Out, say

RENDER_SIZE = (1280, 800)
"""Default picture size [px]."""


def _read_result(path: str | Path):
    from casplan.result import FORMAT, Result

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise CasplanError(f"{path}: cannot read the result: {err}") from err
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise CasplanError(f"{path}: not a casplan result (format {found!r}, expected {FORMAT})")
    known = {f.name for f in fields(Result)}
    try:
        result = Result.from_dict({k: v for k, v in data.items() if k in known or k == "format"})
    except (KeyError, TypeError, ValueError) as err:
        raise CasplanError(f"{path}: cannot read the result: {err}") from err
    return result, data.get("spec_path") or data.get("spec")


def _spec_file(result_path: Path, named: str | None, given: str | None) -> Path:
    if given is not None:
        return Path(given)
    if not named:
        raise CasplanError(f"{result_path}: the result does not name its spec; "
                           f"give it with --spec SPEC")
    candidates = [Path(named), result_path.parent / named]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise CasplanError(f"{result_path}: its spec {named} was not found (tried "
                       f"{', '.join(map(str, candidates))}); give it with --spec SPEC")


def _say_warnings(caught: list, out: Out) -> None:
    for w in caught:
        if not issubclass(w.category, DeprecationWarning):
            say(out, f"warning: {w.message}")


def check_match(result, problem, where: str) -> None:
    """Raise a CasplanError when a result was not solved for this problem's robot and DOFs."""
    other_robot = bool(result.robot) and result.robot != problem.robot.name
    if other_robot or result.dofs != list(problem.dofs):
        raise CasplanError(
            f"{where}: the result is for robot '{result.robot}' with DOFs {result.dofs}, but the "
            f"spec plans '{problem.robot.name}' with {list(problem.dofs)}; give the spec the "
            f"result was solved from (--spec)")
    if result.trajectory.shape != (problem.n_steps, problem.n_dof):
        raise CasplanError(
            f"{where}: the result has {result.trajectory.shape[0]} waypoints, the spec "
            f"{problem.n_steps} (basic_info.n_steps); give the spec the result was solved from")


def load(result_path: str | Path, spec: str | None = None, out: Out = "stderr"):
    """(problem, result) of a result file and its spec, checked to belong together."""
    from casplan.compiler import compile as compile_problem

    result_path = Path(result_path)
    result, named = _read_result(result_path)
    spec_path = _spec_file(result_path, named, spec)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = compile_problem(str(spec_path))
    check_match(result, problem, str(result_path))
    _say_warnings(caught, out)
    return problem, result


def view(result, problem=None, spec: str | None = None, host: str = DEFAULT_HOST,
         port: int = DEFAULT_PORT, step: int = 0, out: Out = "stdout"):
    """A :class:`~casplan.viewer.viewer.Viewer` showing a result (a Result or a file).

    Args:
        result: A :class:`casplan.Result`, or the path of a result file.
        problem: The compiled problem (needed with a Result; loaded from ``spec`` with a file).
        spec: The spec of a result file that does not name it.
        host: Address to bind (loopback by default).
        port: First port to try.
        step: The waypoint shown first.
        out: Where to say the URL (None: silent).
    """
    from casplan.viewer.viewer import Viewer

    if isinstance(result, str | Path):
        problem, result = load(result, spec)
    elif problem is None:
        raise CasplanError("view(): a Result needs its problem (problem=...)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        viewer = Viewer(problem, host=host, port=port, out=out)
    _say_warnings(caught, out)
    viewer.show_result(result, step=step)
    return viewer


def serve(viewer, out: Out = "stdout", seconds: float | None = None) -> None:
    """Say the URL and keep serving until Ctrl-C (or for ``seconds``)."""
    end = None if seconds is None else time.monotonic() + seconds
    try:
        say(out, f"casplan viewer: {viewer.url} (Ctrl-C to stop)")
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()


def render(result, out_png: str | Path, problem=None, spec: str | None = None,
           step: int | None = None, size: tuple[int, int] = RENDER_SIZE, panel: bool = False,
           timeout: float | None = None) -> Path:
    """Write a PNG of a result through headless Chromium.

    Args:
        result: A :class:`casplan.Result`, or the path of a result file.
        out_png: The picture to write.
        problem: The compiled problem, with a Result.
        spec: The spec of a result file that does not name it.
        step: The waypoint shown (default: the middle one).
        size: (width, height) [px].
        panel: Keep the control panel open in the picture.
        timeout: Give up when the scene has not rendered after this many seconds (default
            :data:`casplan.viewer.screenshot.DEFAULT_WAIT`).
    """
    from casplan.viewer.screenshot import DEFAULT_WAIT, find_chromium, screenshot

    if find_chromium() is None:
        raise CasplanError("casplan render needs Chromium: apt-get install chromium "
                           "(or set CASPLAN_CHROMIUM to its path)")
    if isinstance(result, str | Path):
        problem, result = load(result, spec)
    middle = result.trajectory.shape[0] // 2
    viewer = view(result, problem, port=0, step=middle if step is None else step, out=None)
    try:
        if not panel:
            viewer.server.gui.main_panel.minimize()
        screenshot(viewer.url, out_png, *size, timeout=DEFAULT_WAIT if timeout is None
                   else timeout)
    finally:
        viewer.close()
    return Path(out_png)
