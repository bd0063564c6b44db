"""A URDF reduced to what casplan plans with, read by yourdfpy once and cached as JSON.

yourdfpy parses the URDF (its import alone pulls in trimesh, scipy.spatial and networkx: about
a second of a short command's start-up). casplan keeps only plain data of its own from that
parse: the links, the joints (:class:`~casplan.kinematics.JointModel`), the link masses, the
mesh URIs and the collision elements. That data is written to
``<cache>/urdf/<sha256 of the URDF bytes and the format>.json``, so later loads of the same
file read the JSON and never import yourdfpy. A missing, unreadable or stale cache file is
re-parsed; a URDF that fails to parse is not cached (the error repeats, naming the file).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.cache import cache_dir
from casplan.errors import RobotModelError
from casplan.kinematics import JointModel, joint_model
from casplan.mass import LinkMass

if TYPE_CHECKING:
    import yourdfpy

FORMAT = 1
"""Bumped whenever the cached fields or their meaning change."""


@dataclass(frozen=True)
class CollisionElement:
    """One ``<collision>`` of a link.

    Attributes:
        kind: ``box``, ``sphere``, ``cylinder`` or ``mesh``.
        origin: (4, 4) pose of the geometry in the link frame [m].
        dims: Box (lx, ly, lz) full edges; sphere (r,); cylinder (r, length) [m]; mesh ().
        filename: The mesh URI as written in the URDF (``package://…`` or relative), or None.
        scale: The mesh's (3,) scale, or None.
    """

    kind: str
    origin: np.ndarray
    dims: tuple[float, ...] = ()
    filename: str | None = None
    scale: tuple[float, float, float] | None = None


@dataclass
class UrdfModel:
    """The planning data of one URDF file.

    Attributes:
        name: The URDF's robot name.
        links: Link names, URDF order.
        joints: Joint models, URDF order (mimic references not yet resolved).
        masses: Links with a positive mass and their centres of mass.
        mesh_uris: Every mesh URI of the visuals and collisions.
        collisions: Link → its collision elements (links without any are absent).
    """

    name: str
    links: list[str]
    joints: list[JointModel]
    masses: list[LinkMass] = field(default_factory=list)
    mesh_uris: list[str] = field(default_factory=list)
    collisions: dict[str, list[CollisionElement]] = field(default_factory=dict)


def from_yourdfpy(urdf: yourdfpy.URDF) -> UrdfModel:
    """The planning data of a yourdfpy model.

    Raises:
        RobotModelError: An unsupported joint type, a zero joint axis or a negative or
            non-finite mass (naming the joint or link).
    """
    robot = urdf.robot
    geoms = [g.geometry for link in robot.links for g in [*link.visuals, *link.collisions]]
    collisions = {
        link.name: [_collision_element(link.name, c) for c in link.collisions]
        for link in robot.links
        if link.collisions
    }
    return UrdfModel(
        name=robot.name,
        links=[link.name for link in robot.links],
        joints=[joint_model(j) for j in robot.joints],
        masses=[m for m in (_link_mass(link) for link in robot.links) if m is not None],
        mesh_uris=[g.mesh.filename for g in geoms if g is not None and g.mesh and g.mesh.filename],
        collisions=collisions,
    )


def _link_mass(link: Any) -> LinkMass | None:
    """A link's positive ``<inertial><mass>`` and inertial origin, or None (no or zero mass)."""
    inertial = link.inertial
    if inertial is None or inertial.mass is None:
        return None
    mass = float(inertial.mass)
    if not np.isfinite(mass) or mass < 0.0:
        raise RobotModelError(f"link '{link.name}' has mass {mass}: expected ≥ 0 [kg]")
    if mass == 0.0:
        return None
    origin = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, float)
    return LinkMass(link.name, mass, origin[:3, 3].copy())


def _collision_element(link: str, collision: Any) -> CollisionElement:
    """A yourdfpy ``<collision>`` as plain data (the geometry's first given kind)."""
    origin = np.eye(4) if collision.origin is None else np.asarray(collision.origin, float)
    g = collision.geometry
    if g is None:
        return CollisionElement("none", origin)
    if g.box is not None:
        return CollisionElement("box", origin, tuple(float(s) for s in np.ravel(g.box.size)))
    if g.sphere is not None:
        return CollisionElement("sphere", origin, (float(g.sphere.radius),))
    if g.cylinder is not None:
        return CollisionElement("cylinder", origin, (float(g.cylinder.radius),
                                                     float(g.cylinder.length)))
    if g.mesh is None:
        return CollisionElement("none", origin)
    scale = None
    if g.mesh.scale is not None:
        s = np.broadcast_to(np.asarray(g.mesh.scale, dtype=float), (3,))
        scale = (float(s[0]), float(s[1]), float(s[2]))
    return CollisionElement("mesh", origin, (), g.mesh.filename, scale)


# ----------------------------------------------------------------------------- JSON form


def _to_json(model: UrdfModel) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "name": model.name,
        "links": model.links,
        "joints": [
            [j.name, j.type, j.parent, j.child, j.origin.tolist(), j.axis.tolist(), j.lower,
             j.upper, None if j.mimic is None else list(j.mimic)]
            for j in model.joints
        ],
        "masses": [[m.link, m.mass, m.com.tolist()] for m in model.masses],
        "mesh_uris": model.mesh_uris,
        "collisions": {
            link: [[e.kind, e.origin.tolist(), list(e.dims), e.filename,
                    None if e.scale is None else list(e.scale)] for e in elements]
            for link, elements in model.collisions.items()
        },
    }


def _from_json(data: dict[str, Any]) -> UrdfModel:
    """The model of a cache file (KeyError, TypeError or ValueError when it is not one)."""
    if data["format"] != FORMAT:
        raise ValueError("another format")
    joints = [
        JointModel(n, t, p, c, np.array(o, float), np.array(a, float), float(lo), float(hi),
                   None if m is None else (m[0], float(m[1]), float(m[2])))
        for n, t, p, c, o, a, lo, hi, m in data["joints"]
    ]
    collisions = {
        link: [CollisionElement(k, np.array(o, float), tuple(d), f,
                                None if s is None else (s[0], s[1], s[2]))
               for k, o, d, f, s in elements]
        for link, elements in data["collisions"].items()
    }
    return UrdfModel(
        name=str(data["name"]),
        links=[str(link) for link in data["links"]],
        joints=joints,
        masses=[LinkMass(n, float(m), np.array(c, float)) for n, m, c in data["masses"]],
        mesh_uris=[str(u) for u in data["mesh_uris"]],
        collisions=collisions,
    )


# ----------------------------------------------------------------------------- the cache


def cache_file(urdf_bytes: bytes, directory: Path | None = None) -> Path:
    """Where the model of a URDF with these bytes is cached."""
    digest = hashlib.sha256(urdf_bytes)
    digest.update(f"casplan-urdf-model-{FORMAT}".encode())
    return (directory or cache_dir()) / "urdf" / f"{digest.hexdigest()}.json"


def _read_cached(file: Path) -> UrdfModel | None:
    try:
        return _from_json(json.loads(file.read_text(encoding="utf-8")))
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return None


def _write_cached(file: Path, model: UrdfModel) -> None:
    with contextlib.suppress(OSError):
        file.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=file.parent, suffix=".json.tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(_to_json(model), handle)
        os.replace(tmp, file)


def read_urdf(path: Path, what: str = "URDF", directory: Path | None = None) -> UrdfModel:
    """The planning data of a URDF file: from the cache, else parsed by yourdfpy and cached.

    Args:
        path: The URDF file.
        what: How errors name the file ("URDF", "collision URDF").
        directory: The cache folder (default: ``$CASPLAN_CACHE_DIR`` or ``~/.cache/casplan``).

    Raises:
        RobotModelError: An unreadable or malformed URDF, or one casplan cannot plan with.
    """
    try:
        urdf_bytes = Path(path).read_bytes()
    except OSError as err:
        raise RobotModelError(f"cannot read {what} {path}: {err.strerror or err}") from err
    file = cache_file(urdf_bytes, directory)
    cached = _read_cached(file) if file.is_file() else None
    if cached is not None:
        return cached
    from casplan.model_files import load_urdf_model

    model = from_yourdfpy(load_urdf_model(Path(path), what)[0])
    _write_cached(file, model)
    return model
