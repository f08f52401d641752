"""World files: exact round trips (text and JSON), error messages naming file and line or key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drone_nav.config.world import WorldConfig
from drone_nav.world import MeshObstacle, World, WorldFileError, generate, load_world, save_world


def _world() -> World:
    return generate(WorldConfig(style="random"), np.random.default_rng(7)).replace(name="rt")


@pytest.mark.parametrize("suffix", [".txt", ".csv", ".json"])
def test_round_trip_exact(tmp_path: Path, suffix: str) -> None:
    w = _world()
    path = tmp_path / f"w{suffix}"
    save_world(w, path)
    back = load_world(path)
    assert back == w
    np.testing.assert_array_equal(back.cylinders, w.cylinders)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_json_round_trip_with_meshes_and_heights(tmp_path: Path) -> None:
    box = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 2)], dtype=float)
    box += np.array([4.0, 4.0, 0.0])
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    w = _world()
    cyl = w.cylinders.copy()
    cyl[:, 3] = np.linspace(1.0, 4.0, len(cyl))
    w = w.with_cylinders(cyl).replace(meshes=(MeshObstacle("box", box, faces),))
    save_world(w, tmp_path / "m.json")
    assert load_world(tmp_path / "m.json") == w
    with pytest.raises(WorldFileError, match="one height"):
        save_world(w, tmp_path / "m.txt")


def test_text_defaults_comments_and_bounds_growth(tmp_path: Path) -> None:
    path = tmp_path / "map.txt"
    path.write_text("# a hand-made map\n\n  3, 4   # trailing comment\n5.5 ,6, 0.4\n20, 1\n")
    w = load_world(path)
    d = WorldConfig()
    np.testing.assert_array_equal(w.cylinders, [[3, 4, d.radius, d.height], [5.5, 6, 0.4, d.height],
                                                [20, 1, d.radius, d.height]])
    np.testing.assert_array_equal(w.start, d.start)
    np.testing.assert_array_equal(w.goal, d.goal)
    assert w.name == "map"
    np.testing.assert_allclose(w.bounds, [-2, -2, 20 + d.radius + 1.0, 14])


def test_malformed_text_line_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    path.write_text("1, 2\n# ok\n\n3, 4, 0.2\nabc\n")
    with pytest.raises(WorldFileError, match=r"a\.txt:5: expected 'x,y' or 'x,y,radius', got 'abc'"):
        load_world(path)
    path.write_text("1, 2\n3, nan\n")
    with pytest.raises(WorldFileError, match=r"a\.txt:2: .*finite"):
        load_world(path)
    path.write_text("# @colour red\n")
    with pytest.raises(WorldFileError, match=r"a\.txt:1: unknown directive '@colour'"):
        load_world(path)


def test_obstacle_on_start_or_goal(tmp_path: Path) -> None:
    path = tmp_path / "s.txt"
    path.write_text("5, 5\n0.2, 0.1\n")
    with pytest.raises(WorldFileError, match=r"s\.txt:2: cylinder at \(0\.2, 0\.1\) .*covers the start"):
        load_world(path)
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"format": "drone_nav.world", "version": 1,
                                "cylinders": [{"x": 5, "y": 5}, {"x": 10.3, "y": 10.0}]}))
    with pytest.raises(WorldFileError, match=r"cylinders\[1\]: .*covers the goal"):
        load_world(path)


def _doc(**changes: object) -> dict[str, object]:
    doc: dict[str, object] = {"format": "drone_nav.world", "version": 1, "name": "j",
                              "cylinders": [{"x": 5.0, "y": 5.0, "radius": 0.3, "height": 2.0}]}
    doc.update(changes)
    return doc


@pytest.mark.parametrize(
    ("doc", "pattern"),
    [
        (_doc(cylinders=[{"x": 5.0, "y": 5.0, "radius": -1}]),
         r"cylinders\[0\]\.radius: must be a number > 0"),
        (_doc(cylinders=[{"x": 5.0}]), r"cylinders\[0\]: missing key 'y'"),
        (_doc(cylinders=[{"x": 5.0, "y": "a"}]), r"cylinders\[0\]\.y: must be a finite number"),
        (_doc(cylinders=[{"x": 5.0, "y": 5.0, "radus": 1}]), r"cylinders\[0\]: unknown key 'radus'"),
        (_doc(goal=[1, 2]), r"goal: must be a list of 3 numbers"),
        (_doc(start=[0, float("nan"), 1]), r"start\[1\]: must be a finite number"),
        (_doc(format="other"), r"format: must be 'drone_nav.world'"),
        (_doc(version=2), r"version: unsupported version 2"),
        (_doc(extra=1), r"unknown key 'extra'"),
    ],
)
def test_malformed_json_names_key(tmp_path: Path, doc: dict[str, object], pattern: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(WorldFileError, match=r"bad\.json: " + pattern):
        load_world(path)


def test_invalid_json_and_missing_and_suffix(tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text('{"format": ')
    with pytest.raises(WorldFileError, match=r"broken\.json:1:\d+: invalid JSON"):
        load_world(path)
    with pytest.raises(WorldFileError, match="no such file"):
        load_world(tmp_path / "nope.txt")
    with pytest.raises(WorldFileError, match="unknown world file suffix"):
        load_world(tmp_path / "w.yaml")


def test_save_is_atomic_on_failure(tmp_path: Path) -> None:
    path = tmp_path / "keep.json"
    save_world(_world(), path)
    before = path.read_bytes()
    w = _world().replace(meshes=())
    with pytest.raises(WorldFileError):
        save_world(w, tmp_path / "missing_dir" / "x.json")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.json"]


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n   \n# @name empty_map\n"])
def test_empty_text_file_is_an_empty_world_with_the_defaults(tmp_path: Path, text: str) -> None:
    """Documented: a text file without cylinders is a valid world with no obstacles (default start, goal, bounds)."""
    path = tmp_path / "empty.txt"
    path.write_text(text)
    w = load_world(path)
    d = WorldConfig()
    assert w.cylinders.shape == (0, 4) and not w.meshes and len(w.movers) == 0
    np.testing.assert_array_equal(w.start, d.start)
    np.testing.assert_array_equal(w.goal, d.goal)
    np.testing.assert_array_equal(w.bounds, d.bounds)
    assert w.name == ("empty_map" if "@name" in text else "empty")
