"""The viewer's part of the ``casplan`` command: ``view``, ``render``, ``solve --view``,
``solve --interactive``. Nothing here imports viser until a command runs."""

from __future__ import annotations

import argparse

from casplan.viewer.server import DEFAULT_HOST, DEFAULT_PORT


def _server_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help="address to serve on (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help="port (default 8080; a busy port gives the next free one)")


def add_parsers(sub, solve: argparse.ArgumentParser) -> None:
    """Add ``view`` and ``render`` to the subcommands, and the viewer flags to ``solve``."""
    solve.add_argument("--view", action="store_true",
                       help="show the result in the browser (casplan[viewer])")
    solve.add_argument("--interactive", action="store_true",
                       help="pause after each SQP iteration and show it in the browser")
    solve.add_argument("--timeout", type=float, default=None,
                       help="--interactive: end each pause after this many seconds, and exit "
                            "when the solve ends")
    _server_options(solve)
    view = sub.add_parser("view", help="show a result in the browser (casplan[viewer])")
    view.add_argument("result", help="a result file written by casplan solve --out")
    view.add_argument("--spec", help="the spec the result was solved from")
    view.add_argument("--timestep", type=int, default=0, help="waypoint shown first")
    _server_options(view)
    render = sub.add_parser("render", help="write a PNG of a result (headless Chromium)")
    render.add_argument("result", help="a result file written by casplan solve --out")
    render.add_argument("--out", required=True, help="the PNG to write")
    render.add_argument("--spec", help="the spec the result was solved from")
    render.add_argument("--timestep", type=int, default=None,
                        help="waypoint shown (default: the middle one)")
    render.add_argument("--size", type=int, nargs=2, default=(1280, 800),
                        metavar=("WIDTH", "HEIGHT"), help="picture size in pixels")
    render.add_argument("--panel", action="store_true", help="keep the control panel open")
    render.add_argument("--wait", type=float, default=None, metavar="SECONDS",
                        help="give up when the scene has not rendered after this long "
                             "(default 120; software WebGL is slow on a loaded machine)")


def cmd_view(args: argparse.Namespace) -> int:
    """``casplan view RESULT``: serve the result until Ctrl-C."""
    from casplan.viewer.commands import serve, view

    viewer = view(args.result, spec=args.spec, host=args.host, port=args.port,
                  step=args.timestep)
    serve(viewer)
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    """``casplan render RESULT --out PNG``."""
    from casplan.viewer.commands import render

    path = render(args.result, args.out, spec=args.spec, step=args.timestep,
                  size=tuple(args.size), panel=args.panel, timeout=args.wait)
    print(f"picture written to {path}")
    return 0


def solve_callback(args: argparse.Namespace, problem):
    """The interactive session of ``solve --interactive`` (None without the flag)."""
    if getattr(args, "view", False) or getattr(args, "interactive", False):
        from casplan.viewer.server import import_viser

        import_viser()  # fail before solving when the extra is missing
    if not getattr(args, "interactive", False):
        return None
    from casplan.viewer.interactive import interactive_callback

    return interactive_callback(problem, timeout=args.timeout, host=args.host, port=args.port)


def after_solve(args: argparse.Namespace, problem, result, session) -> None:
    """``--view``: serve the result until Ctrl-C; ``--interactive``: show the final result and
    keep serving, unless "Stop showing" was pressed or ``--timeout`` was given."""
    from casplan.viewer.commands import serve, view

    if session is not None:
        if session.mode == "hidden" or (args.timeout is not None and not args.view):
            session.viewer.close()
            return
        session.viewer.show_result(result)
        serve(session.viewer)
    elif getattr(args, "view", False):
        serve(view(result, problem, host=args.host, port=args.port))
