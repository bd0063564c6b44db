"""FCL geometry builders: primitives stay primitives, meshes become convex hulls or pieces.

Every :class:`Shape` is described by a *core* point set and an inflation radius: the shape is
``conv(vertices) ⊕ ball(inflate)`` exactly for boxes (8 corners, 0), spheres (centre, r),
capsules (2 axis end points, r) and convex hulls (hull vertices, 0); for cylinders the core is a
circumscribed 16-gon prism, which *contains* the cylinder (conservative for swept hulls and
bounds). The core points are what swept hulls and the exact swept prefilter are built from.

A hull of more than a few hundred vertices (a finely tessellated mesh) is replaced by a polytope
containing it within 1 mm (:mod:`casplan.collision.simplify`). Mesh hulls and V-HACD pieces are
cached on disk (``$CASPLAN_CACHE_DIR`` or ``~/.cache/casplan``) as ``.npz`` files of three
arrays (stacked vertices, stacked faces, counts: a read costs the same for 1 piece or 30) keyed
by the sha256 of the mesh file's bytes, the scale, the mode and the decomposition settings, and
in memory for the process.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fcl
import numpy as np

from casplan.cache import cache_dir
from casplan.collision.decompose import covering_pieces, needs_pieces
from casplan.collision.simplify import SIMPLIFY_ABOVE, SIMPLIFY_TOLERANCE, simplify_hull
from casplan.errors import CasplanError

SHAPE_KINDS = ("box", "sphere", "cylinder", "capsule", "convex")
CYLINDER_SIDES = 16
"""Sides of the circumscribed polygon prism used as a cylinder's core points."""
DEFAULT_VHACD: dict[str, Any] = {
    "maxConvexHulls": 8,
    "resolution": 400_000,
    "maxNumVerticesPerCH": 64,
}
"""V-HACD settings for ``pieces`` (trimesh/vhacdx keyword names); part of the cache key.

At most 8 pieces a mesh. Measured (union volume of the covering pieces over the mesh's): 8
pieces over-fill the UR5's forearm by 3 % and its upper arm by 10 % (16 pieces: 3 % and 8 %; one
hull: 55 % and 46 %); of the PR2's seven split meshes five are within 2.5 points of 16 pieces,
and the elbow flex and forearm roll links gain 0.07 and 0.006 dm³ (1.67 and 1.41 times their
mesh, against 1.26 and 1.29). Every shape pair is a pair to query and to certify: with 8 the UR5
has 269 self pairs, not 509, and in one sitting its MotionBenchMaker median fell 0.274 → 0.228 s
and the PR2 scenes' 0.220 → 0.160 s, the same problems valid and solved."""
CACHE_VERSION = 4
CACHE_LAYOUT = "stacked"
"""The cache files' layout, part of their names (a file of another layout is never read)."""

CACHE_STATS = {"computed": 0, "disk_hits": 0, "memory_hits": 0}
"""Counters of hull computations and cache hits (for diagnostics and tests)."""
_MEMORY: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}


class MeshError(CasplanError, ValueError):
    """A mesh file cannot be read, is empty, or cannot be decomposed."""


@dataclass(frozen=True, eq=False)
class Shape:
    """A collision shape in its own frame.

    Attributes:
        kind: ``box``, ``sphere``, ``cylinder``, ``capsule`` or ``convex``.
        dims: Box (lx, ly, lz) full edges [m]; sphere (r,); cylinder and capsule (r, length)
            with the full length along local z [m]; convex ().
        vertices: (N, 3) core points in the shape frame [m] (see the module docstring).
        faces: Convex: (F, 3) triangle indices into ``vertices``; otherwise None.
        inflate: Radius added around the core (sphere, capsule) [m]; 0 otherwise.
        radius: Bounding radius about the shape frame's origin [m].
        excess: How far ``conv(vertices) ⊕ ball(inflate)`` may reach beyond the true shape [m]
            (cylinders: ``r / cos(pi/16) - r``; 0 for the exact cores).
    """

    kind: str
    dims: tuple[float, ...]
    vertices: np.ndarray
    faces: np.ndarray | None
    inflate: float
    radius: float
    excess: float = 0.0

    def make(self) -> fcl.CollisionGeometry:
        """A new FCL geometry instance (every CollisionObject needs its own)."""
        if self.kind == "box":
            return fcl.Box(*self.dims)
        if self.kind == "sphere":
            return fcl.Sphere(self.dims[0])
        if self.kind == "cylinder":
            return fcl.Cylinder(*self.dims)
        if self.kind == "capsule":
            return fcl.Capsule(*self.dims)
        return convex_geometry(self.vertices, self.faces)

    def support(self, T: np.ndarray, u: np.ndarray) -> float:
        """``max u·z`` over the shape at world pose ``T`` (4, 4), for a unit vector ``u`` [m].

        Exact for every kind (cylinders: ``|a·u| l/2 + r sqrt(1 - (a·u)^2)`` about the centre,
        ``a = R e_z``), so ``-support(T, -u)`` is the shape's minimum along ``u``.
        """
        R, t = T[:3, :3], T[:3, 3]
        local = u @ R  # u in the shape frame
        centre = float(u @ t)
        if self.kind == "box":
            lx, ly, lz = self.dims
            return centre + 0.5 * (abs(local[0]) * lx + abs(local[1]) * ly + abs(local[2]) * lz)
        if self.kind == "sphere":
            return centre + self.dims[0]
        if self.kind in ("cylinder", "capsule"):
            r, half, a = self.dims[0], self.dims[1] / 2.0, float(local[2])
            if self.kind == "capsule":
                return centre + abs(a) * half + r
            return centre + abs(a) * half + r * math.sqrt(max(1.0 - a * a, 0.0))
        return centre + float((self.vertices @ local).max())

    def local_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre, half extents) of a box around the shape in its own frame [m]."""
        if self.kind == "box":
            return np.zeros(3), np.asarray(self.dims) / 2.0
        if self.kind in ("sphere", "cylinder", "capsule"):
            r = self.dims[0]
            half = (
                r
                if self.kind == "sphere"
                else self.dims[1] / 2.0 + (r if self.kind == "capsule" else 0.0)
            )
            return np.zeros(3), np.array([r, r, half])
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return (lo + hi) / 2.0, (hi - lo) / 2.0

    def aabb(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact world axis-aligned bounds (lo, hi) [m] of the shape at pose ``T`` (4, 4).

        Boxes: half extents ``|R| h``; cylinders: ``|a_i| l/2 + r sqrt(1 - a_i^2)`` with
        ``a = R e_z``; capsules ``|a_i| l/2 + r``; convex: the transformed vertices.
        """
        R, t = T[:3, :3], T[:3, 3]
        if self.kind == "box":
            ext = np.abs(R) @ (np.asarray(self.dims) / 2.0)
        elif self.kind == "sphere":
            ext = np.full(3, self.dims[0])
        elif self.kind in ("cylinder", "capsule"):
            r, half, a = self.dims[0], self.dims[1] / 2.0, np.abs(R[:, 2])
            side = r if self.kind == "capsule" else r * np.sqrt(np.clip(1.0 - a * a, 0.0, 1.0))
            ext = a * half + side
        else:
            V = self.vertices @ R.T + t
            return V.min(axis=0), V.max(axis=0)
        return t - ext, t + ext


def convex_geometry(vertices: np.ndarray, faces: np.ndarray | None) -> fcl.Convex:
    """``fcl.Convex`` of a hull; faces flattened as ``[3, i, j, k, 3, ...]``.

    Without faces (a point cloud, as for swept hulls) one dummy face ``[3, 0, 1, 2]`` is used:
    python-fcl 0.7.0.11's Convex support function is a maximum over all vertices, so the
    distance is that of the point cloud's convex hull (checked by a test against a real hull).
    """
    V = np.ascontiguousarray(vertices, dtype=float)
    if faces is None:
        return fcl.Convex(V, 1, [3, 0, 1, 2])
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    flat = np.column_stack([np.full(len(F), 3, dtype=np.int64), F]).ravel()
    return fcl.Convex(V, len(F), flat.tolist())


def box_shape(size: Any) -> Shape:
    """A box with full edge lengths ``size`` (3,) [m]; core = its 8 corners."""
    dims = tuple(float(s) for s in np.asarray(size, dtype=float).reshape(3))
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    V = signs * (np.asarray(dims) / 2.0)
    return Shape("box", dims, V, None, 0.0, float(np.linalg.norm(dims) / 2.0))


def sphere_shape(radius: float) -> Shape:
    """A sphere of ``radius`` [m]; core = its centre, inflated by the radius."""
    r = float(radius)
    return Shape("sphere", (r,), np.zeros((1, 3)), None, r, r)


def capsule_shape(radius: float, length: float) -> Shape:
    """A capsule along z: segment of full ``length`` [m] inflated by ``radius`` [m]."""
    r, L = float(radius), float(length)
    V = np.array([[0.0, 0.0, -L / 2.0], [0.0, 0.0, L / 2.0]])
    return Shape("capsule", (r, L), V, None, r, L / 2.0 + r)


def cylinder_shape(radius: float, length: float) -> Shape:
    """A cylinder along z; core = a circumscribed prism (radius ``r / cos(pi/16)``)."""
    r, L = float(radius), float(length)
    angles = 2.0 * np.pi * np.arange(CYLINDER_SIDES) / CYLINDER_SIDES
    rc = r / np.cos(np.pi / CYLINDER_SIDES)
    ring = np.column_stack([rc * np.cos(angles), rc * np.sin(angles)])
    V = np.vstack([np.column_stack([ring, np.full(len(ring), z)]) for z in (-L / 2, L / 2)])
    return Shape("cylinder", (r, L), V, None, 0.0, float(np.hypot(rc, L / 2.0)), rc - r)


def convex_shape(vertices: np.ndarray, faces: np.ndarray) -> Shape:
    """A convex hull given by its vertices (N, 3) [m] and triangles (F, 3)."""
    V = np.asarray(vertices, dtype=float).reshape(-1, 3)
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return Shape("convex", (), V, F, 0.0, float(np.linalg.norm(V, axis=1).max()))


def _scale_key(scale: Any) -> list[float]:
    if scale is None:
        return [1.0, 1.0, 1.0]
    return [float(s) for s in np.broadcast_to(np.asarray(scale, dtype=float), (3,))]


def cache_key(file_bytes: bytes, scale: Any, mode: str, vhacd: dict[str, Any] | None) -> str:
    """sha256 of the mesh bytes, the scale, the mode and (for pieces) the V-HACD settings."""
    meta = {
        "v": CACHE_VERSION,
        "simplify": [SIMPLIFY_ABOVE, SIMPLIFY_TOLERANCE],
        "scale": _scale_key(scale),
        "mode": mode,
        "vhacd": dict(sorted((vhacd or {}).items())) if mode == "pieces" else None,
    }
    digest = hashlib.sha256(file_bytes)
    digest.update(json.dumps(meta, sort_keys=True).encode())
    return digest.hexdigest()


def _scaled_mesh(path: Path, scale: Any) -> Any:
    """A mesh file as one trimesh mesh, scaled.

    Raises:
        MeshError: Unreadable, or fewer than 4 vertices.
    """
    import trimesh

    try:
        mesh = trimesh.load_mesh(str(path))
    except Exception as err:  # trimesh raises many types on unreadable files
        raise MeshError(f"cannot read mesh file {path}: {err}") from err
    if len(getattr(mesh, "vertices", ())) < 4:
        raise MeshError(f"mesh file {path} has fewer than 4 vertices")
    mesh.apply_scale(np.asarray(_scale_key(scale)))
    return mesh


def compute_convex_sets(
    path: Path, scale: Any, mode: str, vhacd: dict[str, Any] | None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex hull(s) of a mesh file: ``[(V, F)]`` for ``hull``, one per piece for ``pieces``.

    Raises:
        MeshError: Unreadable or empty mesh.
    """
    import trimesh

    mesh = _scaled_mesh(path, scale)
    parts: list[np.ndarray]
    if mode == "hull":
        parts = [np.asarray(mesh.vertices, dtype=float)]
    else:
        try:
            pieces = [np.asarray(p.vertices, dtype=float)
                      for p in mesh.convex_decomposition(**(vhacd or {}))]
        except Exception as err:  # vhacdx errors are not typed
            raise MeshError(f"V-HACD failed on {path}: {err}") from err
        parts = covering_pieces(mesh, pieces)
    hulls = [trimesh.convex.convex_hull(np.asarray(v, dtype=float)) for v in parts if len(v) >= 4]
    if not hulls:
        raise MeshError(f"mesh file {path} gave no convex piece")
    return [simplify_hull(np.asarray(h.vertices, dtype=float), np.asarray(h.faces, dtype=np.int64))
            for h in hulls]


def _read_cache(file: Path) -> list[tuple[np.ndarray, np.ndarray]] | None:
    """The sets stored by :func:`_write_cache`, None when the file is unreadable."""
    try:
        with np.load(file) as data:
            V, F, counts = data["V"].astype(float), data["F"].astype(np.int64), data["counts"]
    except (OSError, KeyError, ValueError):
        return None
    v_ends, f_ends = np.cumsum(counts[:, 0]), np.cumsum(counts[:, 1])
    return [(V[v_end - nv:v_end], F[f_end - nf:f_end])
            for (nv, nf), v_end, f_end in zip(counts, v_ends, f_ends, strict=True)]


def _write_cache(file: Path, sets: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Store the sets as three arrays (vertices and faces of every set stacked, and the
    (n_sets, 2) vertex and face counts): one read each, whatever the number of pieces."""
    counts = np.array([(len(V), len(F)) for V, F in sets], dtype=np.int64).reshape(-1, 2)
    V = np.concatenate([np.asarray(V, dtype=float).reshape(-1, 3) for V, _ in sets])
    F = np.concatenate([np.asarray(F, dtype=np.int64).reshape(-1, 3) for _, F in sets])
    with contextlib.suppress(OSError):
        file.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=file.parent, suffix=".npz.tmp")
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, V=V, F=F, counts=counts)
        os.replace(tmp, file)


def convex_sets(
    path: str | os.PathLike,
    scale: Any = None,
    mode: str = "hull",
    vhacd: dict[str, Any] | None = None,
    directory: Path | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cached :func:`compute_convex_sets`: memory, then disk, then compute and store.

    Args:
        path: Mesh file; ``scale``: None, a scalar or (3,) per-axis scale; ``mode``: ``hull`` or
            ``pieces``; ``vhacd``: V-HACD settings (default :data:`DEFAULT_VHACD`);
            ``directory``: cache folder (default :func:`cache_dir`).

    Raises:
        MeshError: Missing, unreadable or empty mesh; unknown mode.
    """
    if mode not in ("hull", "pieces"):
        raise MeshError(f"unknown mesh mode '{mode}'; expected 'hull' or 'pieces'")
    file = Path(path)
    try:
        data = file.read_bytes()
    except OSError as err:
        raise MeshError(f"cannot read mesh file {file}: {err}") from err
    settings = dict(DEFAULT_VHACD if vhacd is None else vhacd) if mode == "pieces" else None
    key = cache_key(data, scale, mode, settings)
    if key in _MEMORY:
        CACHE_STATS["memory_hits"] += 1
        return _MEMORY[key]
    stored = (directory or cache_dir()) / f"{key}.{CACHE_LAYOUT}.npz"
    sets = _read_cache(stored) if stored.is_file() else None
    if sets is not None:
        CACHE_STATS["disk_hits"] += 1
    else:
        sets = compute_convex_sets(file, scale, mode, settings)
        CACHE_STATS["computed"] += 1
        _write_cache(stored, sets)
    _MEMORY[key] = sets
    return sets


_NEEDS: dict[str, bool] = {}


def mesh_needs_pieces(path: str | os.PathLike, scale: Any = None,
                      directory: Path | None = None) -> bool:
    """Whether a mesh file's hull over-fills it (:func:`casplan.collision.decompose.needs_pieces`;
    cached in memory and on disk by the file's bytes and the scale, as the hulls are: a warm
    load reads no mesh).

    Raises:
        MeshError: An unreadable mesh.
    """
    file = Path(path)
    try:
        data = file.read_bytes()
    except OSError as err:
        raise MeshError(f"cannot read mesh file {file}: {err}") from err
    key = cache_key(data, scale, "needs_pieces", None)
    if key in _NEEDS:
        return _NEEDS[key]
    stored = (directory or cache_dir()) / f"{key}.json"
    try:
        found = json.loads(stored.read_text()) if stored.is_file() else None
    except (OSError, ValueError):
        found = None  # an unreadable cache entry is recomputed
    if not isinstance(found, bool):
        found = _compute_needs_pieces(file, scale)
        try:
            stored.parent.mkdir(parents=True, exist_ok=True)
            stored.write_text(json.dumps(found))
        except OSError:
            pass  # a read-only cache folder: computed again next time
    _NEEDS[key] = found
    return found


def _compute_needs_pieces(file: Path, scale: Any) -> bool:
    return needs_pieces(_scaled_mesh(file, scale))


def clear_memory_cache() -> None:
    """Forget the in-process hull cache (the disk cache stays)."""
    _MEMORY.clear()


def mesh_shapes(
    path: str | os.PathLike,
    scale: Any = None,
    mode: str = "hull",
    vhacd: dict[str, Any] | None = None,
) -> list[Shape]:
    """Convex shapes of a mesh file: one hull, or one per V-HACD piece (cached)."""
    return [convex_shape(V, F) for V, F in convex_sets(path, scale, mode, vhacd)]


def _cloud_shapes(obstacle: Any) -> list[Shape]:
    """The convex pieces of a ``point_cloud`` obstacle (:mod:`casplan.cloud`) as shapes."""
    from casplan.cloud import cloud_pieces

    return [convex_shape(V, F) for V, F in cloud_pieces(obstacle)]


OBSTACLE_SHAPES: dict[str, Callable[[Any], list[Shape]]] = {
    "box": lambda o: [box_shape(o.size)],
    "sphere": lambda o: [sphere_shape(o.radius)],
    "cylinder": lambda o: [cylinder_shape(o.radius, o.length)],
    "capsule": lambda o: [capsule_shape(o.radius, o.length)],
    "mesh": lambda o: mesh_shapes(o.file, None, o.decomposition),
    "point_cloud": lambda o: _cloud_shapes(o),
}
"""Obstacle type (:data:`casplan.spec.models.OBSTACLE_FIELDS`) → its convex shapes."""


def obstacle_shapes(obstacle: Any) -> list[Shape]:
    """Shapes of a :class:`casplan.scene.Obstacle` in its own frame.

    Raises:
        MeshError: For a mesh obstacle whose file cannot be used.
        CasplanError: An obstacle type without a shape function.
    """
    make = OBSTACLE_SHAPES.get(obstacle.type)
    if make is None:
        raise CasplanError(f"obstacle '{obstacle.name}': no collision shapes for type "
                           f"'{obstacle.type}' (known: {', '.join(OBSTACLE_SHAPES)})")
    return make(obstacle)
