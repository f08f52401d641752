"""Mesh import (convex pieces) and whole-world export with trimesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from drone_nav.world import WorldFileError, default_world, is_solvable  # noqa: E402
from drone_nav.world.meshes import export_world_mesh, load_mesh_obstacles, world_to_trimesh  # noqa: E402


@pytest.mark.parametrize("suffix", [".stl", ".obj"])
def test_box_round_trips_to_one_convex_piece(tmp_path: Path, suffix: str) -> None:
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    path = tmp_path / f"box{suffix}"
    box.export(path)
    (piece,) = load_mesh_obstacles(path, scale=2.0, offset=(5.0, 6.0, 3.0))
    assert piece.name == "box_0"
    np.testing.assert_allclose(piece.bounds, [[4.0, 4.0, 0.0], [6.0, 8.0, 6.0]], atol=1e-9)
    assert piece.faces.dtype == np.int32 and piece.vertices.dtype == np.float64
    assert trimesh.Trimesh(piece.vertices, piece.faces).is_convex


def test_components_are_split_and_hulled(tmp_path: Path) -> None:
    a = trimesh.creation.box(extents=(1, 1, 1))
    b = trimesh.creation.icosphere(radius=0.5)
    b.apply_translation((4, 0, 0))
    path = tmp_path / "two.glb"
    trimesh.Scene([a, b]).export(path)
    pieces = load_mesh_obstacles(path)
    assert len(pieces) == 2
    assert all(trimesh.Trimesh(p.vertices, p.faces).is_convex for p in pieces)


def test_mesh_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(WorldFileError, match=r"missing\.stl: no such file"):
        load_mesh_obstacles(tmp_path / "missing.stl")
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"this is not a mesh at all")
    with pytest.raises(WorldFileError, match=r"junk\.stl"):
        load_mesh_obstacles(junk)
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(WorldFileError, match=r"flat\.obj: no solid component"):
        load_mesh_obstacles(flat)


def test_mesh_obstacle_blocks_the_solvability_grid(tmp_path: Path) -> None:
    wall = trimesh.creation.box(extents=(0.4, 40.0, 3.0))  # spans the whole arena in y
    path = tmp_path / "wall.stl"
    wall.export(path)
    w = default_world().with_cylinders(np.zeros((0, 4)))
    assert is_solvable(w)
    blocked = w.replace(meshes=load_mesh_obstacles(path, offset=(5.0, 6.0, 1.5)))
    assert not is_solvable(blocked)


@pytest.mark.parametrize("suffix", [".glb", ".obj", ".stl"])
def test_export_world_loads_back(tmp_path: Path, suffix: str) -> None:
    w = default_world()
    scene = world_to_trimesh(w)
    assert len(scene.geometry) == w.n_cylinders + 3  # floor, start, goal
    path = tmp_path / f"world{suffix}"
    export_world_mesh(w, path)
    back = trimesh.load(path)
    lo, hi = back.bounds
    c = w.cylinders
    # Cylinders may poke past the floor plate (centres lie in the region, which touches the walls).
    np.testing.assert_allclose(lo[:2], np.minimum(w.bounds[:2], (c[:, :2] - c[:, 2:3]).min(0)), atol=1e-2)
    np.testing.assert_allclose(hi[:2], np.maximum(w.bounds[2:], (c[:, :2] + c[:, 2:3]).max(0)), atol=1e-2)
    assert hi[2] == pytest.approx(max(w.cylinders[:, 3].max(), w.goal[2] + w.goal_radius))
    with pytest.raises(WorldFileError, match="unknown mesh suffix"):
        export_world_mesh(w, tmp_path / "world.ply")
