"""Mesh obstacles in, whole-world meshes out (trimesh).

Import rules (:func:`load_mesh_obstacles`):

- STL, OBJ, PLY, GLB/GLTF, ... anything ``trimesh.load`` reads; a scene (several nodes) is
  flattened into one mesh in its own world frame, node transforms applied.
- Vertices are transformed as ``v * scale + offset`` (metres, world frame, z up). The file's
  units are not interpreted: pass ``scale=0.001`` for a model drawn in millimetres.
- The mesh is split into face-connected components, and **each component is replaced by its convex
  hull** (MuJoCo collides mesh geoms by their convex hull anyway). A non-convex component such as
  an arch or an L-shaped wall therefore becomes solid; split it into convex parts in the modelling
  tool (or use V-HACD) when the hollow matters. Flat or degenerate components (no volume) are
  skipped; a file with no solid component is an error.
- Errors (missing file, unreadable, not a triangle mesh, empty) raise ``WorldFileError`` naming
  the file.

Export (:func:`world_to_trimesh`, :func:`export_world_mesh`): a grey floor plate over the bounds
(top face at z = 0), grey cylinders, a green start marker, a yellow goal box (side 2 goal_radius)
and the mesh obstacles, as a GLB, OBJ or STL (by suffix; STL carries no colours).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import trimesh

from drone_nav.world.files import atomic_write
from drone_nav.world.layout import MeshObstacle, World, WorldFileError

FLOOR_THICKNESS = 0.02
"""Thickness of the exported floor plate (m); its top face is the z = 0 floor."""

_COLOURS = {
    "floor": (170, 170, 170, 255),
    "cylinder": (120, 100, 80, 255),
    "mesh": (110, 120, 140, 255),
    "start": (40, 180, 60, 255),
    "goal": (255, 215, 0, 255),
}


def _as_mesh(loaded: object, path: Path) -> trimesh.Trimesh:
    if isinstance(loaded, trimesh.Scene):
        if not loaded.geometry:
            raise WorldFileError(f"{path}: the file holds an empty scene")
        loaded = loaded.to_geometry()
    if not isinstance(loaded, trimesh.Trimesh):
        raise WorldFileError(f"{path}: not a triangle mesh (got {type(loaded).__name__})")
    if len(loaded.faces) == 0 or len(loaded.vertices) == 0:
        raise WorldFileError(f"{path}: the mesh is empty (no faces)")
    return loaded


def load_mesh_obstacles(path: str | os.PathLike[str], scale: float = 1.0,
                        offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[MeshObstacle, ...]:
    """Import a mesh file as convex obstacles, one per connected component (see module docstring).

    Args:
        path: STL/OBJ/GLB/... file.
        scale: multiplies the file's coordinates (-).
        offset: (3,) m added after scaling (world frame).

    Returns:
        One :class:`MeshObstacle` per solid component, named ``"<file stem>_<i>"``, each convex:
        vertices (V, 3) float64 m, faces (F, 3) int32 with outward winding.
    """
    path = Path(path)
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise WorldFileError(f"{path}: scale must be a finite number > 0, got {scale!r}")
    off = np.asarray(offset, dtype=np.float64)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise WorldFileError(f"{path}: offset must be 3 finite numbers (m), got {offset!r}")
    if not path.is_file():
        raise WorldFileError(f"{path}: no such file")
    try:
        loaded = trimesh.load(str(path))
    except Exception as err:  # trimesh raises many types for unreadable files
        raise WorldFileError(f"{path}: cannot read as a mesh ({type(err).__name__}: {err})") from err
    mesh = _as_mesh(loaded, path)
    mesh = trimesh.Trimesh(vertices=mesh.vertices * float(scale) + off, faces=mesh.faces, process=True)
    parts = mesh.split(only_watertight=False) or [mesh]
    out = []
    for part in parts:
        try:
            hull = part.convex_hull
        except Exception:  # qhull refuses flat or degenerate point sets
            continue
        if hull.volume <= 1e-12 or len(hull.faces) < 4:
            continue
        out.append(MeshObstacle(name=f"{path.stem}_{len(out)}", vertices=np.asarray(hull.vertices),
                                faces=np.asarray(hull.faces)))
    if not out:
        raise WorldFileError(f"{path}: no solid component (every part is flat or degenerate)")
    return tuple(out)


def _coloured(mesh: trimesh.Trimesh, kind: str) -> trimesh.Trimesh:
    mesh.visual.face_colors = np.tile(np.array(_COLOURS[kind], dtype=np.uint8), (len(mesh.faces), 1))
    return mesh


def world_to_trimesh(world: World) -> trimesh.Scene:
    """A trimesh scene of the world: floor, cylinders, start marker, goal box, mesh obstacles (m)."""
    scene = trimesh.Scene()
    b = world.bounds
    floor = trimesh.creation.box(extents=(b[2] - b[0], b[3] - b[1], FLOOR_THICKNESS))
    floor.apply_translation(((b[0] + b[2]) / 2, (b[1] + b[3]) / 2, -FLOOR_THICKNESS / 2))
    scene.add_geometry(_coloured(floor, "floor"), geom_name="floor")
    for i, (x, y, r, h) in enumerate(world.cylinders):
        cyl = trimesh.creation.cylinder(radius=r, height=h, sections=24)
        cyl.apply_translation((x, y, h / 2))
        scene.add_geometry(_coloured(cyl, "cylinder"), geom_name=f"cylinder_{i}")
    start = trimesh.creation.cone(radius=0.15, height=0.3, sections=16)
    start.apply_translation(world.start - (0.0, 0.0, 0.15))
    scene.add_geometry(_coloured(start, "start"), geom_name="start")
    side = 2.0 * world.goal_radius
    goal = trimesh.creation.box(extents=(side, side, side))
    goal.apply_translation(world.goal)
    scene.add_geometry(_coloured(goal, "goal"), geom_name="goal")
    for m in world.meshes:
        tm = trimesh.Trimesh(vertices=m.vertices, faces=m.faces, process=False)
        scene.add_geometry(_coloured(tm, "mesh"), geom_name=f"mesh_{m.name}")
    return scene


def export_world_mesh(world: World, path: str | os.PathLike[str]) -> None:
    """Write the world's scene (:func:`world_to_trimesh`) as ``.glb``, ``.obj`` or ``.stl``, atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    scene = world_to_trimesh(world)
    if suffix == ".glb":
        data = scene.export(file_type="glb")
    elif suffix == ".obj":
        data = scene.to_geometry().export(file_type="obj")
    elif suffix == ".stl":
        data = scene.to_geometry().export(file_type="stl")
    else:
        raise WorldFileError(f"{path}: unknown mesh suffix {path.suffix!r} (use .glb, .obj or .stl)")
    if isinstance(data, str):
        data = data.encode("utf-8")
    try:
        atomic_write(path, data)
    except OSError as err:
        raise WorldFileError(f"{path}: cannot write ({err})") from err
