"""casplan's exception hierarchy.

Every error a user can cause is a :class:`CasplanError`; errors in a spec carry the path of the
offending entry (``costs[1].params.coeffs``) so that a message always names where the problem is.
Backend exceptions are wrapped at the boundary with ``raise ... from err``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


class CasplanError(Exception):
    """Base class of every error raised by casplan on purpose.

    Every subclass pickles (a worker process or a Ray task hands its errors back by pickling):
    the instance is rebuilt from its ``args`` and attributes without calling ``__init__``, so a
    subclass may take any constructor arguments (``SpecError(path, message)``).
    """

    def __reduce__(self) -> tuple[Any, ...]:
        return _rebuild, (type(self), self.args), dict(self.__dict__)


def _rebuild(cls: type[CasplanError], args: tuple[Any, ...]) -> CasplanError:
    """An instance of ``cls`` with these ``args``, its ``__init__`` not called (for pickle)."""
    return cls.__new__(cls, *args)


class SpecError(CasplanError, ValueError):
    """A problem spec is malformed or does not fit the robot.

    Args:
        path: Where in the spec the problem is, e.g. ``"costs[1].params.coeffs"`` ("" for the root).
        message: What was expected and what was found.
    """

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        self.all_errors: list[tuple[str, str]] = [(path, message)]
        """(path, sentence) of every problem found (several for a pydantic error)."""
        super().__init__(f"{path}: {message}" if path else message)


class RobotModelError(CasplanError, ValueError):
    """A robot model, link, joint or group cannot be found or is malformed."""


class DataNotFoundError(CasplanError, FileNotFoundError):
    """A file of casplan's packaged data (``casplan/data``) is missing."""


class QPSolverError(CasplanError, RuntimeError):
    """A QP backend failed in a way that is not a plain status (it raised)."""


class SolverNotFound(CasplanError, ValueError):
    """An unknown or uninstalled solver or QP backend was requested."""


def format_path(parts: Sequence[object]) -> str:
    """Join location parts into a spec path: ``("costs", 1, "params")`` → ``costs[1].params``."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def brief(value: object, limit: int = 60, quote: bool = True) -> str:
    """A bounded text of a value for messages: a repr (or the string itself, ``quote=False``)
    cut to at most ``limit`` characters, computed without formatting the whole value (a
    multi-megabyte input costs no more than a short one)."""
    import reprlib

    if isinstance(value, str) and not quote:
        text = value[: limit + 1]
    else:
        shorter = reprlib.Repr()
        shorter.maxlevel, shorter.maxdict = 3, 4
        shorter.maxlist = shorter.maxtuple = shorter.maxset = 6
        shorter.maxstring = shorter.maxother = shorter.maxlong = limit
        try:
            text = shorter.repr(value)
        except (ValueError, RecursionError):  # an int too long to print, a deep object
            text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def did_you_mean(word: str, choices: list[str] | tuple[str, ...]) -> str:
    """A ``" (did you mean 'x'?)"`` hint for the closest choice, or "" when none is close."""
    import difflib

    if len(word) > 4 * max((len(c) for c in choices), default=0) + 8:
        return ""  # far longer than every choice: no typo of one (and difflib would be slow)

    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""
