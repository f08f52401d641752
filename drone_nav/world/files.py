"""Reading and writing world files; the format is chosen by the file suffix.

**Plain text** (``.txt``, ``.csv``): one cylinder per line, ``x, y`` or ``x, y, radius`` (m, separated
by commas or by spaces/tabs, as ``numpy.savetxt`` writes them). A first cylinder line that is a column
header, ``x, y`` or ``x, y, radius`` (or ``r``; any case), is skipped. Blank lines and ``#`` comments
(whole-line or trailing) are ignored, except *directives*: comment lines of the form ``# @key value``
that override defaults::

    # @name      my_map
    # @bounds    -2, -2, 14, 14      (xmin, ymin, xmax, ymax, m)
    # @start     0, 0, 1             (x, y, z, m)
    # @goal      10, 10, 1           (x, y, z, m)
    # @goal_radius 0.5               (m)
    # @height    3.0                 (m, every cylinder)
    # @radius    0.25                (m, cylinders given as "x, y")

Anything not given comes from ``WorldConfig()`` defaults (start (0, 0, 1), goal (10, 10, 1), radius
0.25 m, height 3 m, bounds (-2, -2, 14, 14)). A file without cylinder lines (even an empty file) is a
valid world without obstacles, by design: an empty arena is a legitimate test world. Without a
``@bounds`` directive the bounds grow, if needed, to hold every cylinder plus a 1 m margin.
``save_world`` writes all directives, so a text file round-trips exactly (floats are written with
``repr``); it refuses worlds whose cylinders differ in height or that hold meshes (use JSON).

**JSON** (``.json``)::

    {
      "format": "drone_nav.world",          required, exactly this
      "version": 1,                         required, exactly 1
      "name": "my_map",                     optional, default the file stem
      "bounds": [-2, -2, 14, 14],           optional, m
      "start": [0, 0, 1],                   optional, m
      "goal": [10, 10, 1],                  optional, m
      "goal_radius": 0.5,                   optional, m
      "cylinders": [{"x": 1, "y": 2, "radius": 0.25, "height": 3}, ...],
                                            required; radius and height optional per cylinder
      "meshes": [{"name": "rock", "vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}, ...]
                                            optional, each convex, m
    }

Unknown keys are errors (they are usually typos). Every error is a :class:`WorldFileError` naming
the file and the line (text: the offending line or directive) or the key path (JSON), e.g.
``maps/a.txt:7: expected 'x,y' or 'x,y,radius', got 'abc'`` or
``maps/a.json: cylinders[3].radius: must be a number > 0, got -1``.
A cylinder whose surface comes within the default drone radius (0.36 m) of the start or goal in
xy is an error. Saving is atomic: a temporary file in the same directory, then ``os.replace``.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from drone_nav.config.world import WorldConfig
from drone_nav.world.layout import MeshObstacle, World, WorldError, WorldFileError

FORMAT = "drone_nav.world"
"""Value of the JSON ``format`` key."""
VERSION = 1
"""Current JSON schema version."""
TEXT_SUFFIXES = (".txt", ".csv")
JSON_SUFFIXES = (".json",)
BOUNDS_MARGIN = 1.0
"""Free margin kept around text-file cylinders when the default bounds must grow (m)."""

_DIRECTIVES = ("name", "bounds", "start", "goal", "goal_radius", "height", "radius")
_SEPARATOR = re.compile(r"\s*,\s*|\s+")
"""Between the numbers of a line: a comma (with any spaces around it) or a run of spaces/tabs."""
_HEADERS = (("x", "y"), ("x", "y", "radius"), ("x", "y", "r"))
"""Column headers a first cylinder line may hold instead of numbers (skipped, any case)."""


def _fields(text: str) -> list[str]:
    """The comma- or whitespace-separated fields of ``text`` (``'1,,2'`` keeps its empty field)."""
    return _SEPARATOR.split(text.strip())


def atomic_write(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temporary file in the same directory, then rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _check_start_goal(where: str, x: float, y: float, r: float, start: np.ndarray, goal: np.ndarray,
                      clearance: float) -> None:
    for what, p in (("start", start), ("goal", goal)):
        surface = math.hypot(x - p[0], y - p[1]) - r
        if surface < clearance:
            raise WorldFileError(f"{where}: cylinder at ({x}, {y}) radius {r} covers the {what} "
                                 f"{tuple(float(c) for c in p[:2])} (surface {surface:.3f} m away, "
                                 f"need >= drone radius {clearance} m)")


# ------------------------------------------------------------------------------------------- text


def _numbers(where: str, text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(p) for p in _fields(text))
    except ValueError:
        vals = ()
    if len(vals) != n:
        raise WorldFileError(f"{where}: {what}: expected {n} number{'s' if n > 1 else ''} "
                             f"(comma- or space-separated), got {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise WorldFileError(f"{where}: {what}: numbers must be finite, got {text!r}")
    return vals


def _load_text(path: Path, clearance: float) -> World:
    d = WorldConfig()
    meta: dict[str, object] = {}
    meta_line: dict[str, int] = {}  # the line of each directive, for errors
    rows: list[tuple[int, str]] = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as err:
        raise WorldFileError(f"{path}: not a UTF-8 text file ({err})") from err
    for lineno, raw in enumerate(lines, start=1):
        where = f"{path}:{lineno}"
        line = raw.strip()
        if line.startswith("#"):
            body = line[1:].strip()
            if body.startswith("@"):
                key, value = [*re.split(r"\s+", body[1:], maxsplit=1), ""][:2]
                if key not in _DIRECTIVES:
                    raise WorldFileError(f"{where}: unknown directive '@{key}' (known: "
                                         f"{', '.join('@' + k for k in _DIRECTIVES)})")
                meta_line[key] = lineno
                if key == "name":
                    meta[key] = value
                else:
                    n = {"bounds": 4, "start": 3, "goal": 3}.get(key, 1)
                    nums = _numbers(where, value, n, f"@{key}")
                    meta[key] = nums if n > 1 else nums[0]
            continue
        line = line.split("#", 1)[0].strip()
        if line:
            rows.append((lineno, line))
    if rows and tuple(f.lower() for f in _fields(rows[0][1])) in _HEADERS:  # a header in the first line only
        rows.pop(0)
    start = np.array(meta.get("start", d.start), dtype=np.float64)
    goal = np.array(meta.get("goal", d.goal), dtype=np.float64)
    radius = float(meta.get("radius", d.radius))  # type: ignore[arg-type]
    height = float(meta.get("height", d.height))  # type: ignore[arg-type]
    for key, value in (("radius", radius), ("height", height), ("goal_radius", meta.get("goal_radius"))):
        if value is not None and float(value) <= 0.0:  # type: ignore[arg-type]
            raise WorldFileError(f"{path}:{meta_line[key]}: @{key} must be > 0, got {value}")
    cyl = np.zeros((len(rows), 4))
    for k, (lineno, line) in enumerate(rows):
        where = f"{path}:{lineno}"
        try:
            vals = [float(p) for p in _fields(line)]
        except ValueError:
            vals = []
        if len(vals) not in (2, 3):
            raise WorldFileError(f"{where}: expected 'x,y' or 'x,y,radius', got {line!r}")
        if not all(math.isfinite(v) for v in vals):
            raise WorldFileError(f"{where}: values must be finite, got {line!r}")
        x, y = vals[0], vals[1]
        r = vals[2] if len(vals) == 3 else radius
        if r <= 0.0:
            raise WorldFileError(f"{where}: radius must be > 0, got {r}")
        _check_start_goal(where, x, y, r, start, goal, clearance)
        cyl[k] = (x, y, r, height)
    if "bounds" in meta:
        bounds = np.array(meta["bounds"], dtype=np.float64)
        for k, (lineno, _) in enumerate(rows):
            x, y = cyl[k, :2]
            if not (bounds[0] <= x <= bounds[2] and bounds[1] <= y <= bounds[3]):
                raise WorldFileError(f"{path}:{lineno}: cylinder at ({x}, {y}) lies outside @bounds "
                                     f"{tuple(bounds.tolist())}")
    else:
        bounds = np.array(d.bounds, dtype=np.float64)
        if len(cyl):
            reach = cyl[:, 2] + BOUNDS_MARGIN
            lo = np.minimum(bounds[:2], (cyl[:, :2] - reach[:, None]).min(axis=0))
            hi = np.maximum(bounds[2:], (cyl[:, :2] + reach[:, None]).max(axis=0))
            bounds = np.concatenate([lo, hi])
    try:
        return World(name=str(meta.get("name", path.stem)), bounds=bounds, start=start, goal=goal,
                     goal_radius=float(meta.get("goal_radius", d.goal_radius)),  # type: ignore[arg-type]
                     cylinders=cyl)
    except WorldFileError:
        raise
    except WorldError as err:  # start, goal or goal radius against the bounds: name the first such directive
        line = min((meta_line[k] for k in ("bounds", "start", "goal", "goal_radius") if k in meta_line), default=None)
        raise WorldFileError(f"{path}{'' if line is None else f':{line}'}: {err}") from err


def _fmt(values: np.ndarray | tuple[float, ...]) -> str:
    return ", ".join(repr(float(v)) for v in values)


def _text_of(world: World) -> str:
    heights = np.unique(world.cylinders[:, 3])
    if len(heights) > 1:
        raise WorldFileError("text world files hold one height for all cylinders; this world has "
                             f"{len(heights)} different heights (use .json)")
    if world.meshes:
        raise WorldFileError("text world files cannot hold mesh obstacles (use .json)")
    if len(world.movers):
        raise WorldFileError("text world files cannot hold moving obstacles (use .json)")
    if "\n" in world.name:
        raise WorldFileError(f"world name {world.name!r} cannot contain a newline")
    height = float(heights[0]) if len(heights) else WorldConfig().height
    lines = [
        "# drone_nav world: one cylinder per line, x, y, radius (m)",
        f"# @name {world.name}",
        f"# @bounds {_fmt(world.bounds)}",
        f"# @start {_fmt(world.start)}",
        f"# @goal {_fmt(world.goal)}",
        f"# @goal_radius {world.goal_radius!r}",
        f"# @height {height!r}",
    ]
    lines += [_fmt(c[:3]) for c in world.cylinders]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------- json


def _num(where: str, value: object, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise WorldFileError(f"{where}: must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise WorldFileError(f"{where}: must be a number > 0, got {value!r}")
    return float(value)


def _vec(where: str, value: object, n: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise WorldFileError(f"{where}: must be a list of {n} numbers, got {value!r}")
    return np.array([_num(f"{where}[{i}]", v) for i, v in enumerate(value)])


def _keys(where: str, obj: object, required: set[str], optional: set[str]) -> dict[str, object]:
    if not isinstance(obj, dict):
        raise WorldFileError(f"{where}: must be an object, got {type(obj).__name__}")
    missing = sorted(required - obj.keys())
    if missing:
        raise WorldFileError(f"{where}: missing key {missing[0]!r}")
    unknown = sorted(obj.keys() - required - optional)
    if unknown:
        raise WorldFileError(f"{where}: unknown key {unknown[0]!r} (known: "
                             f"{', '.join(sorted(required | optional))})")
    return obj


def _load_json(path: Path, clearance: float) -> World:
    d = WorldConfig()
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise WorldFileError(f"{path}:{err.lineno}:{err.colno}: invalid JSON: {err.msg}") from err
    except UnicodeDecodeError as err:
        raise WorldFileError(f"{path}: not a UTF-8 text file ({err})") from err
    top = f"{path}"
    doc = _keys(top, doc, {"format", "version", "cylinders"},
                {"name", "bounds", "start", "goal", "goal_radius", "meshes", "movers"})
    if doc["format"] != FORMAT:
        raise WorldFileError(f"{top}: format: must be {FORMAT!r}, got {doc['format']!r}")
    if doc["version"] != VERSION or isinstance(doc["version"], bool):
        raise WorldFileError(f"{top}: version: unsupported version {doc['version']!r} (this code reads "
                             f"{VERSION})")
    name = doc.get("name", path.stem)
    if not isinstance(name, str):
        raise WorldFileError(f"{top}: name: must be a string, got {name!r}")
    bounds = _vec(f"{top}: bounds", doc["bounds"], 4) if "bounds" in doc else np.array(d.bounds)
    start = _vec(f"{top}: start", doc["start"], 3) if "start" in doc else np.array(d.start)
    goal = _vec(f"{top}: goal", doc["goal"], 3) if "goal" in doc else np.array(d.goal)
    goal_radius = (_num(f"{top}: goal_radius", doc["goal_radius"], positive=True)
                   if "goal_radius" in doc else d.goal_radius)
    cyls = doc["cylinders"]
    if not isinstance(cyls, list):
        raise WorldFileError(f"{top}: cylinders: must be a list, got {type(cyls).__name__}")
    cyl = np.zeros((len(cyls), 4))
    for i, c in enumerate(cyls):
        where = f"{top}: cylinders[{i}]"
        c = _keys(where, c, {"x", "y"}, {"radius", "height"})
        x, y = _num(f"{where}.x", c["x"]), _num(f"{where}.y", c["y"])
        r = _num(f"{where}.radius", c["radius"], positive=True) if "radius" in c else d.radius
        h = _num(f"{where}.height", c["height"], positive=True) if "height" in c else d.height
        _check_start_goal(where, x, y, r, start, goal, clearance)
        cyl[i] = (x, y, r, h)
    meshes = []
    raw_meshes = doc.get("meshes", [])
    if not isinstance(raw_meshes, list):
        raise WorldFileError(f"{top}: meshes: must be a list, got {type(raw_meshes).__name__}")
    for i, m in enumerate(raw_meshes):
        where = f"{top}: meshes[{i}]"
        m = _keys(where, m, {"name", "vertices", "faces"}, set())
        try:
            verts = np.array(m["vertices"], dtype=np.float64)
            faces = np.array(m["faces"], dtype=np.int64)
            meshes.append(MeshObstacle(name=str(m["name"]), vertices=verts, faces=faces))
        except (ValueError, TypeError) as err:  # WorldError is a ValueError
            raise WorldFileError(f"{where}: {err}") from err
    raw_movers = doc.get("movers", [])
    if not isinstance(raw_movers, list):
        raise WorldFileError(f"{top}: movers: must be a list, got {type(raw_movers).__name__}")
    movers = np.zeros((len(raw_movers), 6))
    for i, m in enumerate(raw_movers):
        where = f"{top}: movers[{i}]"
        m = _keys(where, m, {"x", "y", "vx", "vy"}, {"radius", "height"})
        r = _num(f"{where}.radius", m["radius"], positive=True) if "radius" in m else d.radius
        h = _num(f"{where}.height", m["height"], positive=True) if "height" in m else d.height
        movers[i] = (_num(f"{where}.x", m["x"]), _num(f"{where}.y", m["y"]), r, h,
                     _num(f"{where}.vx", m["vx"]), _num(f"{where}.vy", m["vy"]))
    try:
        return World(name=name, bounds=bounds, start=start, goal=goal, goal_radius=goal_radius,
                     cylinders=cyl, meshes=tuple(meshes), movers=movers)
    except WorldError as err:
        raise WorldFileError(f"{path}: {err}") from err


def _json_of(world: World) -> str:
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "name": world.name,
        "bounds": world.bounds.tolist(),
        "start": world.start.tolist(),
        "goal": world.goal.tolist(),
        "goal_radius": world.goal_radius,
        "cylinders": [{"x": c[0], "y": c[1], "radius": c[2], "height": c[3]}
                      for c in world.cylinders.tolist()],
    }
    if world.meshes:
        doc["meshes"] = [{"name": m.name, "vertices": m.vertices.tolist(), "faces": m.faces.tolist()}
                         for m in world.meshes]
    if len(world.movers):
        doc["movers"] = [{"x": m[0], "y": m[1], "radius": m[2], "height": m[3], "vx": m[4], "vy": m[5]}
                         for m in world.movers.tolist()]
    return json.dumps(doc, indent=1) + "\n"


# ------------------------------------------------------------------------------------------ public


def load_world(path: str | os.PathLike[str], clearance: float | None = None) -> World:
    """Read a world from a ``.txt``/``.csv`` or ``.json`` file (see the module docstring).

    Args:
        path: the file.
        clearance: smallest allowed xy gap between a cylinder surface and the start or goal (m);
            default ``WorldConfig().drone_radius``.

    Raises:
        WorldFileError: the file is missing, unreadable or malformed (message names file and line/key).
    """
    path = Path(path)
    clearance = WorldConfig().drone_radius if clearance is None else float(clearance)
    suffix = path.suffix.lower()
    if suffix not in TEXT_SUFFIXES + JSON_SUFFIXES:
        raise WorldFileError(f"{path}: unknown world file suffix {path.suffix!r} (use "
                             f"{', '.join(TEXT_SUFFIXES + JSON_SUFFIXES)})")
    if not path.is_file():
        raise WorldFileError(f"{path}: no such file")
    try:
        return _load_text(path, clearance) if suffix in TEXT_SUFFIXES else _load_json(path, clearance)
    except OSError as err:
        raise WorldFileError(f"{path}: cannot read ({err})") from err


def save_world(world: World, path: str | os.PathLike[str]) -> None:
    """Write ``world`` to ``path`` (format by suffix, see the module docstring), atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in TEXT_SUFFIXES:
        try:
            text = _text_of(world)
        except WorldFileError as err:
            raise WorldFileError(f"{path}: {err}") from err
    elif suffix in JSON_SUFFIXES:
        text = _json_of(world)
    else:
        raise WorldFileError(f"{path}: unknown world file suffix {path.suffix!r} (use "
                             f"{', '.join(TEXT_SUFFIXES + JSON_SUFFIXES)})")
    try:
        atomic_write(path, text.encode("utf-8"))
    except OSError as err:
        raise WorldFileError(f"{path}: cannot write ({err})") from err
