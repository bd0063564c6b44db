"""The partial-results file of a benchmark run (``partial.jsonl``) and resuming from it.

Line 1 is a header, ``{"casplan_bench_run": {"digest": ..., "problems": N, "title": ...}}``;
every further line is one finished problem's row, appended the moment it finishes (a kill can
truncate only the last line, which is then skipped). The digest is a SHA-256 over every
problem's data and the settings, so a run is resumed only into the same problems posed and
solved the same way. Resuming reuses every row but crashed ones (a crash may be the machine's,
not the problem's): those problems run again, and a later row of a key replaces an earlier one.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from casplan.errors import CasplanError

HEADER = "casplan_bench_run"
RETRIED = ("crashed",)
"""Statuses of rows that a resumed run solves again."""

ResumeMode = Literal["auto", "resume", "fresh"]


def run_digest(problems: Sequence, settings) -> str:
    """SHA-256 (hex) of the problems (BenchProblem) and the settings (BenchSettings)."""
    data = {"problems": [p.to_dict() for p in problems], "settings": settings.model_dump()}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _lines(path: Path) -> Iterator[dict]:
    for line in path.read_text().splitlines():
        try:
            item = json.loads(line)
        except json.JSONDecodeError:
            continue  # empty, or the last line cut by a kill
        if isinstance(item, dict):
            yield item


def read_partial(path: str | Path) -> Iterator[dict]:
    """The rows of a JSON-lines results file (e.g. of an interrupted run), without its header."""
    return (item for item in _lines(Path(path)) if HEADER not in item)


def read_header(path: str | Path) -> dict | None:
    """The header of a partial-results file, or None (no file, or no header)."""
    path = Path(path)
    if not path.is_file():
        return None
    header = next(_lines(path), {}).get(HEADER)
    return header if isinstance(header, dict) else None


@dataclass
class Resumed:
    """What a run starts from: the rows it reuses (by key) and a line saying so."""

    rows: dict[str, dict] = field(default_factory=dict)
    note: str = ""


def start(path: Path, digest: str, keys: Sequence[str], title: str,
          mode: ResumeMode = "auto") -> Resumed:
    """Open ``path`` for a run: resume it, or start it afresh (writing the header).

    ``auto`` resumes when the file holds an unfinished run of the same digest, else starts
    afresh; ``resume`` must resume (a finished run is resumed too: nothing is left to solve);
    ``fresh`` always starts afresh. A file of another run that is replaced is kept as
    ``partial.jsonl.prev``.

    Raises:
        CasplanError: ``resume`` and the file holds no run of this digest.
    """
    header = read_header(path)
    same = header is not None and header.get("digest") == digest
    if mode == "resume" and not same:
        why = ("no partial run there" if header is None else
               "it holds a run of another problem set or other settings")
        raise CasplanError(f"--resume: cannot resume {path}: {why}; drop --resume (or use "
                           "another --out) to start afresh")
    rows = _reusable(path, set(keys)) if same else {}
    if same and (mode == "resume" or (mode == "auto" and len(rows) < len(keys))):
        return Resumed(rows, f"resuming {path}: {len(rows)} of {len(keys)} problems reused "
                             f"(finished before), {len(keys) - len(rows)} to run")
    note = ""
    if header is not None and not same and path.stat().st_size > 0:
        path.replace(path.with_name(path.name + ".prev"))
        note = f"{path} held another run: moved to {path.name}.prev"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({HEADER: {"digest": digest, "problems": len(keys),
                                         "title": title}}) + "\n")
    return Resumed({}, note)


def _reusable(path: Path, keys: set[str]) -> dict[str, dict]:
    rows: dict[str, dict] = {}
    for row in read_partial(path):
        if row.get("key") in keys:
            rows[row["key"]] = row
    return {k: r for k, r in rows.items() if r.get("status") not in RETRIED}


def append(path: Path | None, row: dict) -> None:
    """Append one row (flushed when the file closes, at once)."""
    if path is not None:
        with path.open("a") as f:
            f.write(json.dumps(row) + "\n")
