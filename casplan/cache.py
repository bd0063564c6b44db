"""casplan's cache folder: convex hulls of meshes, parsed URDFs, generated benchmark problems."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """``$CASPLAN_CACHE_DIR``, else ``~/.cache/casplan``."""
    env = os.environ.get("CASPLAN_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "casplan"
