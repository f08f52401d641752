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


def test_space_separated_lines_and_a_column_header_load_like_commas(tmp_path: Path) -> None:
    """``numpy.savetxt`` (spaces), tab-separated and header-topped CSV exports of a map are the same world as
    the comma-separated file; a header anywhere but the first cylinder line is still an error."""
    w = _world()
    save_world(w, tmp_path / "ref.txt")
    ref = load_world(tmp_path / "ref.txt")
    xyr = w.cylinders[:, :3]
    np.savetxt(tmp_path / "spaces.txt", xyr, fmt="%.17g")
    (tmp_path / "tabs.csv").write_text("# @goal\t10 10 1\nX\tY\tRadius\n"
                                       + "".join(f"{x!r}\t{y!r}  {r!r}\n" for x, y, r in xyr.tolist()))
    (tmp_path / "header.csv").write_text("x,y,r\n" + "".join(f"{x!r}, {y!r},{r!r}\n" for x, y, r in xyr.tolist()))
    for name in ("spaces.txt", "tabs.csv", "header.csv"):
        got = load_world(tmp_path / name)
        np.testing.assert_array_equal(got.cylinders, ref.cylinders, err_msg=name)
        np.testing.assert_array_equal(got.goal, ref.goal, err_msg=name)
    (tmp_path / "late.csv").write_text("1, 2\nx, y\n")
    with pytest.raises(WorldFileError, match=r"late\.csv:2: expected 'x,y' or 'x,y,radius', got 'x, y'"):
        load_world(tmp_path / "late.csv")
    (tmp_path / "gap.csv").write_text("1,,2\n")
    with pytest.raises(WorldFileError, match=r"gap\.csv:1: expected 'x,y'"):
        load_world(tmp_path / "gap.csv")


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
    _assert_json_refused(tmp_path, doc, pattern)


def _assert_json_refused(tmp_path: Path, doc: object, pattern: str) -> None:
    """Loading ``doc`` written as bad.json raises WorldFileError naming the file, then ``pattern``."""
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


def test_save_is_atomic_on_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A save that fails after the new bytes went to disk (here: fsync) leaves the old file whole and no temp."""
    path = tmp_path / "keep.json"
    save_world(_world(), path)
    before = path.read_bytes()
    other = _world().replace(name="other")

    seen: list[str] = []

    def broken_fsync(fd: int) -> None:  # the new bytes sit in a hidden temp file next to the target
        seen.extend(p.name for p in tmp_path.iterdir() if p.name != "keep.json")
        raise OSError(5, "Input/output error")

    monkeypatch.setattr("os.fsync", broken_fsync)
    with pytest.raises(WorldFileError, match=r"keep\.json: cannot write .*Input/output error"):
        save_world(other, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.json"]
    assert len(seen) == 1 and seen[0].startswith(".keep.json.") and seen[0].endswith(".tmp")  # *.tmp: gitignored
    monkeypatch.undo()
    save_world(other, path)
    assert load_world(path).name == "other"
    with pytest.raises(WorldFileError, match="cannot write"):
        save_world(other, tmp_path / "missing_dir" / "x.json")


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


def test_text_directives_set_every_field(tmp_path: Path) -> None:
    path = tmp_path / "d.txt"
    path.write_text("# @name   my map  \n# @bounds -5, -4, 20, 21\n# @start 1, 2, 1.5\n# @goal 15, 16, 2.5\n"
                    "#@goal_radius 0.75\n# @height 2.25\n# @radius 0.4\n7, 8\n9, 10, 0.6  # own radius\n")
    w = load_world(path)
    assert w.name == "my map"
    np.testing.assert_array_equal(w.bounds, [-5, -4, 20, 21])
    np.testing.assert_array_equal(w.start, [1, 2, 1.5])
    np.testing.assert_array_equal(w.goal, [15, 16, 2.5])
    assert w.goal_radius == 0.75
    np.testing.assert_array_equal(w.cylinders, [[7, 8, 0.4, 2.25], [9, 10, 0.6, 2.25]])


def test_text_round_trip_with_every_directive_non_default(tmp_path: Path) -> None:
    w = World(name="odd name 7", bounds=np.array([-3.5, -1.25, 17.0, 19.5]), start=np.array([0.5, 1.5, 1.25]),
              goal=np.array([13.0, 12.5, 0.8]), goal_radius=0.3,
              cylinders=np.array([[4.0, 5.0, 0.3, 1.7], [8.125, 2.0, 0.55, 1.7], [1e-3, 9.0, 0.2, 1.7]]))
    path = tmp_path / "w.txt"
    save_world(w, path)
    back = load_world(path)
    assert back == w and back.name == w.name and back.goal_radius == w.goal_radius
    for f in ("bounds", "start", "goal", "cylinders"):
        np.testing.assert_array_equal(getattr(back, f), getattr(w, f))
    text = path.read_text()
    for key in ("@name", "@bounds", "@start", "@goal", "@goal_radius", "@height"):
        assert f"# {key} " in text


def test_bounds_grow_around_cylinders_on_every_side(tmp_path: Path) -> None:
    path = tmp_path / "g.txt"
    path.write_text("-6, 5, 0.5\n5, -7\n20, 5\n5, 18, 0.3\n")
    w = load_world(path)
    r = WorldConfig().radius
    np.testing.assert_allclose(w.bounds, [-6 - 0.5 - 1.0, -7 - r - 1.0, 20 + r + 1.0, 18 + 0.3 + 1.0])
    path.write_text("5, 5\n")  # well inside: the default bounds stay
    np.testing.assert_array_equal(load_world(path).bounds, WorldConfig().bounds)


@pytest.mark.parametrize(("text", "pattern"), [
    ("# @bounds 1, 2, 3\n", r"d\.txt:1: @bounds: expected 4 numbers \(comma- or space-separated\), got '1, 2, 3'"),
    ("\n# @start 0, 0\n", r"d\.txt:2: @start: expected 3 numbers"),
    ("# @goal 1, 2, x\n", r"d\.txt:1: @goal: expected 3 numbers \(comma- or space-separated\), got '1, 2, x'"),
    ("# @goal 10, inf, 1\n", r"d\.txt:1: @goal: numbers must be finite, got '10, inf, 1'"),
    ("# @goal_radius 0\n", r"d\.txt:1: @goal_radius must be > 0, got 0\.0"),
    ("# @height -1\n", r"d\.txt:1: @height must be > 0, got -1\.0"),
    ("# @radius 0\n5, 5\n", r"d\.txt:1: @radius must be > 0, got 0\.0"),
    ("# @radius 1, 2\n", r"d\.txt:1: @radius: expected 1 number \(comma- or space-separated\), got '1, 2'"),
    ("# @name x\n# @Start 0, 0, 1\n", r"d\.txt:2: unknown directive '@Start' \(known: @name, @bounds"),
    ("5, 5, -0.2\n", r"d\.txt:1: radius must be > 0, got -0\.2"),
    ("5, 5, 0\n", r"d\.txt:1: radius must be > 0, got 0\.0"),
    ("# @start 20, 3, 1\n", r"d\.txt:1: start .*outside bounds"),
    ("\n\n# @goal 3, -9, 1\n", r"d\.txt:3: goal .*outside bounds"),
    ("5, 5, 0.2, 7\n", r"d\.txt:1: expected 'x,y' or 'x,y,radius', got '5, 5, 0\.2, 7'"),
    ("5\n", r"d\.txt:1: expected 'x,y' or 'x,y,radius', got '5'"),
    ("5, inf\n", r"d\.txt:1: values must be finite, got '5, inf'"),
    ("# @bounds -2, -2, 14, 14\n5, 5\n\n15, 5\n", r"d\.txt:4: cylinder at \(15\.0, 5\.0\) lies outside @bounds"),
    ("# @bounds -2, -2, 14, 14\n5, -3\n", r"d\.txt:2: cylinder at \(5\.0, -3\.0\) lies outside @bounds"),
    ("# @start 3, 3, 1\n3.3, 3.3\n", r"d\.txt:2: cylinder at \(3\.3, 3\.3\) radius 0\.25 covers the start"),
    ("# @goal 4, 4, 1\n4.3, 4.2, 0.1\n", r"d\.txt:2: .* covers the goal \(4\.0, 4\.0\)"),
    ("\n# @bounds -1, -1, 5, 5\n", r"d\.txt:2: goal .*outside bounds"),  # the default goal (10, 10) lies outside
])
def test_text_errors_name_file_and_line(tmp_path: Path, text: str, pattern: str) -> None:
    path = tmp_path / "d.txt"
    path.write_text(text)
    with pytest.raises(WorldFileError, match=pattern):
        load_world(path)


def test_clearance_around_start_and_goal_is_the_drone_radius(tmp_path: Path) -> None:
    path = tmp_path / "c.txt"
    r = WorldConfig().radius
    gap = WorldConfig().drone_radius
    path.write_text(f"{r + gap + 1e-6}, 0\n")  # surface just beyond the drone radius from the start: fine
    load_world(path)
    path.write_text(f"{r + gap - 1e-6}, 0\n")
    with pytest.raises(WorldFileError, match="covers the start"):
        load_world(path)
    load_world(path, clearance=0.1)  # a smaller clearance allows it
    path.write_text(f"{10 + r + gap - 1e-6}, 10\n")
    with pytest.raises(WorldFileError, match="covers the goal"):
        load_world(path)


def test_utf8_and_unreadable_files(tmp_path: Path) -> None:
    path = tmp_path / "b.txt"
    path.write_bytes(b"\xff\xfe5, 5\n")
    with pytest.raises(WorldFileError, match=r"b\.txt: not a UTF-8 text file"):
        load_world(path)
    path = tmp_path / "b.json"
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(WorldFileError, match=r"b\.json: not a UTF-8 text file"):
        load_world(path)
    (tmp_path / "dir.txt").mkdir()
    with pytest.raises(WorldFileError, match="no such file"):
        load_world(tmp_path / "dir.txt")
    with pytest.raises(WorldFileError, match=r"unknown world file suffix '\.yaml' \(use \.txt, \.csv, \.json\)"):
        save_world(_world(), tmp_path / "w.yaml")
    assert load_world(_saved(tmp_path / "UPPER.TXT")).name == "rt"  # suffixes are case-insensitive


def _saved(path: Path) -> Path:
    save_world(_world(), path)
    return path


def test_text_save_refuses_what_text_cannot_hold(tmp_path: Path) -> None:
    w = _world()
    with pytest.raises(WorldFileError, match=r"t\.txt: .*moving obstacles"):
        save_world(w.replace(movers=np.array([[5.0, 5.0, 0.3, 2.0, 1.0, 0.0]])), tmp_path / "t.txt")
    with pytest.raises(WorldFileError, match=r"t\.txt: world name 'a\\nb' cannot contain a newline"):
        save_world(w.replace(name="a\nb"), tmp_path / "t.txt")
    empty = w.with_cylinders(np.zeros((0, 4)))
    save_world(empty, tmp_path / "e.txt")
    assert load_world(tmp_path / "e.txt") == empty
    assert f"# @height {WorldConfig().height!r}" in (tmp_path / "e.txt").read_text()
    assert not list(tmp_path.glob(".*"))


def test_json_movers_meshes_and_defaults(tmp_path: Path) -> None:
    d = WorldConfig()
    path = tmp_path / "m.json"
    path.write_text(json.dumps(_doc(cylinders=[{"x": 5.0, "y": 5.0}], movers=[{"x": 3, "y": 7, "vx": 1, "vy": -0.5}])))
    w = load_world(path)
    np.testing.assert_array_equal(w.cylinders, [[5, 5, d.radius, d.height]])
    np.testing.assert_array_equal(w.movers, [[3, 7, d.radius, d.height, 1, -0.5]])
    np.testing.assert_array_equal(w.bounds, d.bounds)
    np.testing.assert_array_equal(w.start, d.start)
    np.testing.assert_array_equal(w.goal, d.goal)
    assert w.goal_radius == d.goal_radius and w.name == "j"
    doc = _doc()
    del doc["name"]
    path.write_text(json.dumps(doc))
    assert load_world(path).name == "m"  # the file stem
    save_world(w, tmp_path / "back.json")
    assert load_world(tmp_path / "back.json") == w


@pytest.mark.parametrize(
    ("doc", "pattern"),
    [
        ([], r"must be an object, got list"),
        (_doc(version=True), r"version: unsupported version True"),
        (_doc(name=3), r"name: must be a string, got 3"),
        (_doc(goal_radius=0), r"goal_radius: must be a number > 0, got 0"),
        (_doc(bounds=[0, 0, 1]), r"bounds: must be a list of 4 numbers"),
        (_doc(start=[0, True, 1]), r"start\[1\]: must be a finite number, got True"),
        (_doc(cylinders={"x": 1}), r"cylinders: must be a list, got dict"),
        (_doc(cylinders=[[5, 5]]), r"cylinders\[0\]: must be an object, got list"),
        (_doc(cylinders=[{"x": 5.0, "y": 5.0, "height": 0}]), r"cylinders\[0\]\.height: must be a number > 0"),
        (_doc(meshes={}), r"meshes: must be a list, got dict"),
        (_doc(meshes=[{"name": "m", "vertices": [[0, 0, 0]], "faces": []}]), r"meshes\[0\]: mesh 'm': vertices"),
        (_doc(meshes=[{"name": "m", "vertices": "abc", "faces": []}]), r"meshes\[0\]: "),
        (_doc(meshes=[{"name": "m", "vertices": []}]), r"meshes\[0\]: missing key 'faces'"),
        (_doc(movers={}), r"movers: must be a list, got dict"),
        (_doc(movers=[{"x": 1, "y": 1, "vx": 0}]), r"movers\[0\]: missing key 'vy'"),
        (_doc(movers=[{"x": 1, "y": 1, "vx": 0, "vy": "f"}]), r"movers\[0\]\.vy: must be a finite number"),
        (_doc(movers=[{"x": 1, "y": 1, "vx": 0, "vy": 0, "radius": -1}]), r"movers\[0\]\.radius: must be a number > 0"),
        (_doc(movers=[{"x": 1, "y": 1, "vx": 0, "vy": 0, "height": 0}]), r"movers\[0\]\.height: must be a number > 0"),
        (_doc(bounds=[-1, -1, 5, 5]), r"goal .*outside bounds"),
    ],
)
def test_more_malformed_json_names_key(tmp_path: Path, doc: object, pattern: str) -> None:
    _assert_json_refused(tmp_path, doc, pattern)


def test_trailing_comments_may_hold_hashes(tmp_path: Path) -> None:
    path = tmp_path / "h.txt"
    path.write_text("5, 5  # post # with # hashes\n")
    np.testing.assert_array_equal(load_world(path).cylinders[:, :2], [[5, 5]])


def test_bounds_edges_are_inclusive_and_each_side_checked(tmp_path: Path) -> None:
    path = tmp_path / "e.txt"
    head = "# @bounds -3, -1, 16, 12\n# @goal 10, 9, 1\n"
    path.write_text(head + "-3, 6\n16, 6\n6, -1\n6, 12\n")  # exactly on each edge: inside
    assert load_world(path).n_cylinders == 4
    for row in ("-3.001, 6", "16.001, 6", "6, -1.001", "6, 12.001", "13, 6", "6, 15"):  # just outside one edge
        x, y = map(float, row.split(","))
        path.write_text(head + row + "\n")
        if -3 <= x <= 16 and -1 <= y <= 12:
            assert load_world(path).n_cylinders == 1
        else:
            with pytest.raises(WorldFileError, match=r"e\.txt:3: cylinder at .* lies outside @bounds"):
                load_world(path)


def test_clearance_uses_both_coordinates_and_is_inclusive(tmp_path: Path) -> None:
    path = tmp_path / "k.txt"
    # Start (1, 4): a cylinder 0.75 m away in x from it (surface 0.5 m) is exactly at a 0.5 m clearance: allowed.
    path.write_text("# @start 1, 4, 1\n1.75, 4\n")
    load_world(path, clearance=0.5)
    path.write_text("# @start 1, 4, 1\n1.74, 4\n")
    with pytest.raises(WorldFileError, match=r"k\.txt:2: .*covers the start \(1\.0, 4\.0\)"):
        load_world(path, clearance=0.5)
    path.write_text("# @start 1, 4, 1\n4, 1\n")  # near (4, 1), i.e. x and y swapped, but far from (1, 4)
    load_world(path, clearance=0.5)


def test_text_refusals_say_why(tmp_path: Path) -> None:
    w = _world()
    two = w.cylinders.copy()
    two[: len(two) // 2, 3] = 2.0
    with pytest.raises(WorldFileError, match=r"t\.txt: text world files hold one height for all cylinders; this "
                                             r"world has 2 different heights \(use \.json\)"):
        save_world(w.with_cylinders(two), tmp_path / "t.txt")
    box = np.array([[x, y, z] for x in (4, 5) for y in (4, 5) for z in (0, 2)], dtype=float)
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    with pytest.raises(WorldFileError, match=r"t\.txt: text world files cannot hold mesh obstacles \(use \.json\)"):
        save_world(w.replace(meshes=(MeshObstacle("box", box, faces),)), tmp_path / "t.txt")
    with pytest.raises(WorldFileError, match=r"t\.txt: text world files cannot hold moving obstacles \(use \.json\)"):
        save_world(w.replace(movers=np.array([[5.0, 5.0, 0.3, 2.0, 1.0, 0.0]])), tmp_path / "t.txt")
    with pytest.raises(WorldFileError, match=r"w\.yml: unknown world file suffix '\.yml' \(use \.txt, \.csv, \.json\)"):
        load_world(tmp_path / "w.yml")


@pytest.mark.parametrize(("doc", "pattern"), [
    (_doc(cylinders=[{"x": 5.0, "y": 5.0, "radus": 1}]), r"cylinders\[0\]: unknown key 'radus' \(known: height, "
                                                          r"radius, x, y\)"),
    (_doc(cylinders=[{"x": "a", "y": 5.0}]), r"cylinders\[0\]\.x: must be a finite number, got 'a'"),
    (_doc(movers=[{"x": None, "y": 1, "vx": 0, "vy": 0}]), r"movers\[0\]\.x: must be a finite number"),
    (_doc(movers=[{"x": 1, "y": [], "vx": 0, "vy": 0}]), r"movers\[0\]\.y: must be a finite number"),
    (_doc(movers=[{"x": 1, "y": 1, "vx": "s", "vy": 0}]), r"movers\[0\]\.vx: must be a finite number"),
])
def test_json_errors_name_the_exact_key(tmp_path: Path, doc: object, pattern: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(WorldFileError, match=r"bad\.json: " + pattern):
        load_world(path)
