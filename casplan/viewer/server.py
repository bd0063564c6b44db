"""Starting a viser server with safe defaults: loopback, a free port, the URL said aloud.

viser binds every interface by default; casplan binds ``127.0.0.1`` unless told otherwise. A busy
port is not an error: the next free one is taken and the terminal says so.
"""

from __future__ import annotations

import contextlib
import errno
import io
import socket
import sys
from typing import TYPE_CHECKING, TextIO

from casplan.errors import CasplanError

if TYPE_CHECKING:
    import viser

DEFAULT_HOST = "127.0.0.1"
"""Loopback: only this machine can open the viewer."""
DEFAULT_PORT = 8080
PORT_TRIES = 100
"""How many ports after the requested one are tried."""
Out = TextIO | str | None
"""Where to say things: a stream, ``"stdout"`` / ``"stderr"`` (the streams current when saying,
so captured output works), or None for silence."""


def say(out: Out, text: str) -> None:
    """Print ``text`` to ``out`` (see :data:`Out`)."""
    if out is None:
        return
    stream = {"stdout": sys.stdout, "stderr": sys.stderr}.get(out) if isinstance(out, str) else out
    print(text, file=stream, flush=True)


def import_viser():
    """The ``viser`` module, or a CasplanError that names the extra to install."""
    try:
        import viser
    except ImportError as err:
        raise CasplanError(
            'the viewer needs viser: pip install "casplan[viewer]" (or pip install viser)'
        ) from err
    return viser


def _bind_error(host: str, port: int) -> OSError | None:
    """The error of binding ``(host, port)`` now, or None when it is free."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        # As the server will: a port whose last connection lingers in TIME_WAIT counts as free.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as err:
            return err
    return None


def free_port(host: str, port: int) -> int:
    """The first port from ``port`` on that can be bound on ``host``.

    Raises:
        CasplanError: When the host cannot be bound at all (not an address of this machine),
            or no port in ``port … port + PORT_TRIES`` is free.
    """
    if not 0 <= port <= 65535:
        raise CasplanError(f"--port {port}: expected a port number in 0..65535")
    for candidate in range(port, min(port + PORT_TRIES, 65536)):
        err = _bind_error(host, candidate)
        if err is None:
            return candidate
        if err.errno != errno.EADDRINUSE and not isinstance(err, PermissionError):
            raise CasplanError(f"--host {host}: cannot serve on this address ({err.strerror})")
        if candidate == 0:
            break
    raise CasplanError(f"no free port on {host} in {port}..{port + PORT_TRIES - 1}")


def start_server(
    host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, out: Out = "stdout"
) -> tuple[viser.ViserServer, str]:
    """Start a viser server on ``host`` at ``port`` or the next free port.

    Args:
        host: Address to bind; ``127.0.0.1`` keeps the viewer on this machine, ``0.0.0.0``
            opens it to the network.
        port: The port to try first; 0 lets the system choose.
        out: Where to say that a busy port was skipped (None: say nothing).

    Returns:
        (server, URL of the page).
    """
    viser = import_viser()
    chosen = free_port(host, port)
    if chosen != port and port != 0:
        say(out, f"port {port} is in use; using {chosen}")
    with contextlib.redirect_stdout(io.StringIO()):  # viser's banner; the caller says the URL
        server = viser.ViserServer(host=host, port=chosen, verbose=False)
    actual = server.get_port()
    if actual != chosen and chosen != 0:
        say(out, f"port {chosen} was taken meanwhile; using {actual}")
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    shown = f"[{shown}]" if ":" in shown else shown
    return server, f"http://{shown}:{actual}/"
