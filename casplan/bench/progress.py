"""Progress of long benchmark steps: tqdm's bar when tqdm is installed (the ``bench`` extra),
else a plain line at every tenth of the way."""

from __future__ import annotations

import sys
from typing import Protocol


class Progress(Protocol):
    """What the benchmarks call on a progress display."""

    def update(self, n: int = 1) -> object: ...

    def close(self) -> object: ...


class LineProgress:
    """Prints ``<desc>: k/total`` to stderr each time another tenth is done."""

    def __init__(self, total: int, desc: str) -> None:
        self.total, self.desc, self.done, self._shown = total, desc, 0, 0

    def update(self, n: int = 1) -> None:
        self.done += n
        tenth = (10 * self.done) // max(self.total, 1)
        if tenth > self._shown:
            self._shown = tenth
            print(f"{self.desc}: {self.done}/{self.total}", file=sys.stderr, flush=True)

    def close(self) -> None:
        """Nothing to release."""


def progress_bar(total: int, desc: str, unit: str = "problem") -> Progress:
    """A progress display for ``total`` steps: tqdm's bar, or :class:`LineProgress`."""
    try:
        from tqdm import tqdm
    except ImportError:
        return LineProgress(total, desc)
    return tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True)
