"""Collision geometry from a point cloud: ``boxes``, ``mesh`` or ``convex`` (the tutorial's three).

All three give convex pieces — (vertices (N, 3), triangles (M, 3)) in the obstacle's frame, which
the collision layer turns into shapes (:func:`casplan.collision.shapes.obstacle_shapes`); FCL's
signed distance to BVH meshes is wrong (the dependencies reference §5.3), so no mesh is ever
handed to FCL as a mesh:

Every representation is grown by ``padding`` [m] on every side — boxes by moving their faces,
the other pieces by the Minkowski sum with a cube of half-edge ``padding`` (which holds the ball
of that radius) — so that the sensor's noise (σ ≈ 1 cm at 2.5 m for a Kinect), the gap between
a surface's last pixel and its true edge (one pixel, z / f: 1.1 cm at 3 m for a Kinect at 320 ×
240) and the decimation's small moves do not put the true surface outside the pieces.

- ``boxes``: the points fall into cubic voxels of edge ``voxel_size`` [m]; occupied voxels
  (holding at least ``min_points`` points: fewer is sensor noise) are merged into larger
  boxes (each grown along x, then y, then z while the cells it takes are occupied,
  :func:`merge_voxels`), so a table top is a few boxes, not thousands; each box then shrinks
  to the bounding box of the points it holds (a
  voxel reaches up to ``voxel_size`` past the surface in it: 5 cm voxels made a table 10 cm
  wider, and a passage beside it too narrow). Cheap to build; the normals of a contact are
  those of a box face, poor guidance out of a collision.
- ``mesh``: neighbouring pixels of the organized image are joined into triangles (two per pixel
  quad, dropped where an edge is longer than ``max_edge`` — a depth discontinuity — or a vertex
  is missing or on the floor), the mesh is decimated (quadric simplification,
  fast-simplification) to at most ``max_faces`` triangles, and each remaining one becomes a
  convex prism: the triangle and its copy ``thickness`` [m] farther along the camera's rays
  (the unseen space right behind a seen surface is taken as solid).
- ``convex``: the same thick surface decomposed into convex pieces by V-HACD (vhacdx), whose
  ``concavity`` is its allowed volume error [percent] (lower: more, tighter pieces).

Decimation and V-HACD approximate the surface and do not contain it (quadric decimation pulls a
boundary in: a table's corner ended 0.1 m inside the pieces, and the PR2's shoulder touched the
true table while 5 mm clear of them), so before the padding every point of the mesh and its
copy ``thickness`` behind is put back inside (:func:`holding`): the nearest piece grows to hold
it, or a voxel box does when no piece is within two voxels.
"""

from __future__ import annotations

import warnings

import numpy as np
from numba import njit

from casplan.errors import CasplanError

Piece = tuple[np.ndarray, np.ndarray]
"""A convex piece: vertices (N, 3) [m] and triangles (M, 3) of its hull."""

BOX_FACES = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                      [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
"""Triangles of a box whose 8 corners are indexed 4·x + 2·y + z (x, y, z ∈ {0, 1})."""
PRISM_FACES = np.array([[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4],
                        [2, 0, 3], [2, 3, 5]])
"""Triangles of a prism: the near triangle (0, 1, 2), the far one (3, 4, 5), three quads."""


CUBE_CORNERS = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0)
                         for z in (-1.0, 1.0)])
"""The corners of the cube [−1, 1]³."""


def grown(piece: Piece, padding: float) -> Piece:
    """The convex piece ``conv(V) ⊕ [−padding, padding]³``: its vertices moved by every corner
    of the cube, their hull (Qhull), triangles oriented outward. It holds every point within
    ``padding`` [m] of the piece."""
    V = np.asarray(piece[0], float)
    if padding <= 0.0:
        return piece
    from scipy.spatial import ConvexHull

    hull = ConvexHull((V[:, None, :] + padding * CUBE_CORNERS[None]).reshape(-1, 3))
    points, faces = hull.points, hull.simplices.copy()
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0.0
    faces[inward] = faces[inward][:, ::-1]
    used, index = np.unique(faces, return_inverse=True)
    return points[used], index.reshape(-1, 3)


def box_piece(lo: np.ndarray, hi: np.ndarray) -> Piece:
    """The convex piece of the axis-aligned box [lo, hi] (its 8 corners, 12 triangles)."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    return corners, BOX_FACES


# ----------------------------------------------------------------------------- boxes

def merge_voxels(occupied: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Greedy boxes covering exactly the True cells of a 3-D grid, without overlap: [(lo
    index, hi index)] with hi exclusive. The cells are visited z-, then y-, then x-major;
    from each one not yet covered a box grows along x while the cells are free, then along y
    while its whole row is, then along z while its whole rectangle is (greedy meshing). On
    the drive-and-reach's two kitchen images in 5 cm voxels (5448 and 2434 cells) it gives
    826 and 300 boxes, where growing a run only into an equal run gave 1096 and 366."""
    grid = np.ascontiguousarray(occupied, dtype=np.bool_)
    if grid.ndim != 3:
        raise CasplanError(f"merge_voxels: expected a 3-D grid, got shape {grid.shape}")
    found = _greedy_boxes(grid.copy())
    return [(row[:3].copy(), row[3:].copy()) for row in found]


@njit(cache=True)
def _greedy_boxes(free: np.ndarray) -> np.ndarray:
    """(boxes, 6) rows (lo x, y, z, hi x, y, z) of :func:`merge_voxels`; ``free`` (the cells
    still to cover) is consumed."""
    nx, ny, nz = free.shape
    out = np.empty((int(free.sum()), 6), np.int64)
    count = 0
    for z in range(nz):
        for y in range(ny):
            for x in range(nx):
                if not free[x, y, z]:
                    continue
                x1 = x + 1
                while x1 < nx and free[x1, y, z]:
                    x1 += 1
                y1 = y + 1
                while y1 < ny and free[x:x1, y1, z].all():
                    y1 += 1
                z1 = z + 1
                while z1 < nz and free[x:x1, y:y1, z1].all():
                    z1 += 1
                free[x:x1, y:y1, z:z1] = False
                out[count] = (x, y, z, x1, y1, z1)
                count += 1
    return out[:count]


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`merge_voxels`'s loop, so that a timed
    build is not charged for it."""
    merge_voxels(np.ones((1, 1, 1), dtype=bool))


MIN_EXTENT = 1e-3
"""Thinnest fitted box [m] (the points of a box may lie in a plane, or be one point)."""


def voxel_boxes(points: np.ndarray, voxel_size: float, min_points: int = 1,
                padding: float = 0.0, fit: bool = False) -> list[Piece]:
    """Merged voxel boxes of the points (N, 3) [m] — with ``fit``, each shrunk to the points
    in it (no thinner than :data:`MIN_EXTENT`) — grown by ``padding`` [m] on every side;
    voxels holding fewer than ``min_points`` points are left empty (module docstring)."""
    if not voxel_size > 0:
        raise CasplanError(f"voxel_size must be > 0, got {voxel_size}")
    P = points[np.isfinite(points).all(axis=1)]
    if len(P) == 0:
        return []
    origin = np.floor(P.min(axis=0) / voxel_size) * voxel_size
    index = np.floor((P - origin) / voxel_size).astype(np.int64)
    shape = index.max(axis=0) + 1
    if int(np.prod(shape)) > 200_000_000:
        raise CasplanError(f"voxel_size {voxel_size} m gives a grid of {shape.tolist()} cells; "
                           "use larger voxels")
    cells, counts = np.unique(index, axis=0, return_counts=True)
    grid = np.zeros(tuple(shape), bool)
    grid[tuple(cells[counts >= min_points].T)] = True
    merged = merge_voxels(grid)
    if not fit:
        return [box_piece(origin + lo * voxel_size - padding, origin + hi * voxel_size + padding)
                for lo, hi in merged]
    owner = np.full(tuple(shape), -1, np.int64)
    for k, (lo, hi) in enumerate(merged):
        owner[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = k
    box = owner[tuple(index.T)]
    held = box >= 0
    lo, hi = fitted_bounds(P[held], box[held], len(merged))
    middle, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, MIN_EXTENT / 2) + padding
    return [box_piece(m - h, m + h) for m, h in zip(middle, half, strict=True)]


def fitted_bounds(points: np.ndarray, box: np.ndarray, count: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (count, 3): per box the bounding box of the points (N, 3) it holds
    (``box`` (N,): each point's box; every box holds one at least)."""
    lo, hi = np.full((count, 3), np.inf), np.full((count, 3), -np.inf)
    np.minimum.at(lo, box, points)
    np.maximum.at(hi, box, points)
    return lo, hi


# ----------------------------------------------------------------------------- mesh

def median_filter(depth: np.ndarray, min_valid: int = 5) -> np.ndarray:
    """3 × 3 median of the valid neighbours of every pixel (the tutorial's smoothing before
    meshing): removes speckle noise and fills isolated dropouts, keeps depth edges; a pixel
    with fewer than ``min_valid`` valid neighbours is NaN."""
    H, W = depth.shape
    padded = np.full((H + 2, W + 2), np.nan)
    padded[1:-1, 1:-1] = depth
    stack = np.stack([padded[i:i + H, j:j + W] for i in range(3) for j in range(3)])
    valid = np.isfinite(stack).sum(axis=0)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
        out = np.nanmedian(stack, axis=0)
    out[valid < min_valid] = np.nan
    return out


def organized_mesh(points: np.ndarray, max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) joining neighbouring pixels of an organized cloud
    (H, W, 3) (NaN: missing), without triangles that have an edge longer than ``max_edge``."""
    H, W, _ = points.shape
    flat = points.reshape(-1, 3)
    ids = np.arange(H * W).reshape(H, W)
    a, b, c, d = ids[:-1, :-1], ids[:-1, 1:], ids[1:, :-1], ids[1:, 1:]
    tris = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3),
                           np.stack([b, c, d], -1).reshape(-1, 3)])
    corner = flat[tris]  # (F, 3, 3)
    valid = np.isfinite(corner).all(axis=(1, 2))
    tris, corner = tris[valid], corner[valid]
    edges = np.linalg.norm(corner - np.roll(corner, 1, axis=1), axis=2).max(axis=1)
    tris = tris[edges <= max_edge]
    used, inverse = np.unique(tris, return_inverse=True)
    return flat[used], inverse.reshape(-1, 3)


def decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """Quadric decimation (fast-simplification) to at most ``max_faces`` triangles."""
    if len(faces) <= max_faces:
        return vertices, faces
    reduction = 1.0 - max_faces / len(faces)
    import fast_simplification

    V, F = fast_simplification.simplify(np.ascontiguousarray(vertices, np.float32),
                                        np.ascontiguousarray(faces, np.int32),
                                        target_reduction=float(reduction))
    return np.asarray(V, float), np.asarray(F, np.int64)


def extrude(vertices: np.ndarray, faces: np.ndarray, eye: np.ndarray, thickness: float
            ) -> np.ndarray:
    """(F, 6, 3) prisms along the rays from ``eye`` through each triangle's vertices, from the
    surface to ``thickness`` behind it [m]."""
    V = np.asarray(vertices, float)
    return np.concatenate([V[faces], behind(V, eye, thickness)[faces]], axis=1)


def behind(points: np.ndarray, eye: np.ndarray, thickness: float) -> np.ndarray:
    """(N, 3) the points moved ``thickness`` [m] farther along the rays from ``eye``."""
    rays = points - eye
    return points + thickness * rays / np.linalg.norm(rays, axis=1, keepdims=True)


def prism_pieces(prisms: np.ndarray) -> list[Piece]:
    """Convex pieces of (F, 6, 3) prisms (degenerate ones, of zero area, dropped)."""
    near = prisms[:, :3]
    area = np.linalg.norm(np.cross(near[:, 1] - near[:, 0], near[:, 2] - near[:, 0]), axis=1)
    return [(p, PRISM_FACES) for p in prisms[area > 1e-10]]


def holding(pieces: list[Piece], points: np.ndarray, reach: float, voxel_size: float
            ) -> list[Piece]:
    """The pieces grown to hold every point (N, 3) [m]: a point outside them joins the piece
    nearest to it — by the largest of the piece's face-plane distances, a lower bound of the
    distance — which becomes the hull of both; a point farther than ``reach`` [m] from every
    piece goes into a voxel box of edge ``voxel_size`` [m] with the other such points.

    Decimation and a convex decomposition approximate a surface: quadric decimation pulls a
    surface's boundary in (a table's corner ends up ~0.1 m short), V-HACD cuts corners. Every
    point seen (and its copy ``thickness`` behind) is put back inside, so the pieces hold the
    whole seen surface whatever the approximation did."""
    from scipy.spatial import ConvexHull, cKDTree

    P = points[np.isfinite(points).all(axis=1)]
    if not pieces or len(P) == 0:
        return pieces
    gap, owner = np.full(len(P), np.inf), np.full(len(P), -1)
    centres = np.array([V.mean(axis=0) for V, _ in pieces])
    radii = np.array([np.linalg.norm(V - c, axis=1).max() for (V, _), c in zip(pieces, centres,
                                                                             strict=True)])
    near = cKDTree(P).query_ball_point(centres, radii + reach)  # the points a piece may hold
    for i, (V, _) in enumerate(pieces):
        rows = np.asarray(near[i], dtype=np.int64)
        if len(rows) == 0:
            continue
        planes = ConvexHull(V).equations
        g = (P[rows] @ planes[:, :3].T + planes[:, 3]).max(axis=1)
        better = g < gap[rows]
        gap[rows[better]], owner[rows[better]] = g[better], i
    joins = np.flatnonzero((gap > 1e-9) & (gap <= reach))
    joins = joins[np.argsort(owner[joins], kind="stable")]
    groups = np.split(joins, np.flatnonzero(np.diff(owner[joins])) + 1) if len(joins) else []
    extra = {int(owner[g[0]]): P[g] for g in groups}
    out = []
    for i, (V, F) in enumerate(pieces):
        if i not in extra:
            out.append((V, F))
            continue
        hull = ConvexHull(np.vstack([V, extra[i]]))
        out.append((hull.points[hull.vertices], hull.simplices))
    return out + voxel_boxes(P[gap > reach], voxel_size)


def thick_surface(prisms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh (vertices, faces) of all prisms, for a convex decomposition."""
    V = prisms.reshape(-1, 3)
    F = (PRISM_FACES[None] + 6 * np.arange(len(prisms))[:, None, None]).reshape(-1, 3)
    return V, F


def convex_pieces(vertices: np.ndarray, faces: np.ndarray, concavity: float,
                  max_pieces: int) -> list[Piece]:
    """V-HACD (vhacdx) pieces of a mesh, ``concavity`` its volume error [percent]."""
    import trimesh
    from vhacdx import compute_vhacd

    flat = np.column_stack([np.full(len(faces), 3), faces]).ravel().astype(np.uint32)
    try:
        parts = compute_vhacd(np.ascontiguousarray(vertices, float), flat,
                              maxConvexHulls=int(max_pieces), resolution=100_000,
                              minimumVolumePercentErrorAllowed=float(concavity),
                              maxNumVerticesPerCH=32, fillMode="surface")
    except Exception as err:  # vhacdx raises untyped errors
        raise CasplanError(f"V-HACD failed on the cloud's surface ({type(err).__name__})"
                           ) from err
    shapes = []
    for V, _ in parts:
        if len(V) >= 4:
            hull = trimesh.convex.convex_hull(np.asarray(V, float))
            shapes.append((np.asarray(hull.vertices, float), np.asarray(hull.faces)))
    return shapes
