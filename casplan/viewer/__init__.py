"""Browser inspection of casplan problems with viser (the ``casplan[viewer]`` extra).

- :class:`Viewer`: a problem's robot (URDF visuals), obstacles and targets, and a trajectory
  with a timeline, ghosts, the end-effector path, contacts, per-term costs and the SQP progress.
- :func:`view`: a viewer of a result, with the URL said on the terminal.
- :func:`solve_interactive` / :func:`interactive`: pause after each iteration of a solve.
- :func:`render`: a PNG through headless Chromium.

Importing this package does not import viser; the parts that need it import it when used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from casplan.viewer.interactive import (
    InteractiveSession,
    close_shared,
    interactive,
    interactive_callback,
    solve_interactive,
)

if TYPE_CHECKING:
    from casplan.viewer.commands import render, view
    from casplan.viewer.viewer import Viewer

__all__ = [
    "InteractiveSession",
    "Viewer",
    "close_shared",
    "interactive",
    "interactive_callback",
    "render",
    "solve_interactive",
    "view",
]


def __getattr__(name: str):
    if name == "Viewer":
        from casplan.viewer.viewer import Viewer

        return Viewer
    if name in ("view", "render"):
        from casplan.viewer import commands

        return getattr(commands, name)
    raise AttributeError(f"module 'casplan.viewer' has no attribute '{name}'")
