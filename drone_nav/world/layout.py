"""The world as pure data: arena bounds, start, goal, cylinders and convex mesh obstacles.

A :class:`World` holds no MuJoCo objects; ``drone_nav.world.build`` turns one into a model. Every
array is float64 (int32 for faces), in metres in the world frame (z up, floor at z = 0), and
read-only, so a world can be shared between environments without copies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np


class WorldError(ValueError):
    """A world is malformed, or no world satisfying a config could be generated."""


class WorldFileError(WorldError):
    """A world, obstacle or mesh file could not be read or written. The message names the file."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _vector(value: object, n: int, what: str) -> np.ndarray:
    a = np.array(value, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise WorldError(f"{what} must have {n} numbers, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise WorldError(f"{what} must be finite, got {a.tolist()}")
    return _frozen(a)


def _cylinder_rows(value: object, ncol: int, what: str, columns: str) -> np.ndarray:
    """(K, ncol) float64 rows whose columns 2-3 (radius, height) must be > 0; errors name the row."""
    a = np.array(value, dtype=np.float64)
    if a.size == 0:
        a = np.zeros((0, ncol))
    if a.ndim != 2 or a.shape[1] != ncol:
        raise WorldError(f"{what}s must be (K, {ncol}) {columns}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.argwhere(~np.all(np.isfinite(a), axis=1))[0, 0])
        raise WorldError(f"{what} {bad} is not finite: {a[bad].tolist()}")
    if np.any(a[:, 2:4] <= 0.0):
        bad = int(np.argwhere(np.any(a[:, 2:4] <= 0.0, axis=1))[0, 0])
        raise WorldError(f"{what} {bad} needs radius > 0 and height > 0, got {a[bad].tolist()}")
    return a


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain).

    Args:
        points: (N, 2) xy points (m).

    Returns:
        (H, 2) hull vertices, counter-clockwise, no repeated first vertex; fewer than 3 rows when
        the points are collinear.
    """
    pts = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if len(pts) < 3:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-12:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-12:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


@dataclass(frozen=True, eq=False)
class MeshObstacle:
    """One convex collision mesh (MuJoCo takes the convex hull of a mesh geom anyway).

    Attributes:
        name: identifier, unique within a world.
        vertices: (V, 3) float64 m, world frame.
        faces: (F, 3) int32 vertex indices, outward (counter-clockwise) winding.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=np.float64)
        f = np.array(self.faces)
        if not self.name or not isinstance(self.name, str):
            raise WorldError(f"mesh obstacle name must be a non-empty string, got {self.name!r}")
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
            raise WorldError(f"mesh {self.name!r}: vertices must be (V >= 4, 3), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise WorldError(f"mesh {self.name!r}: vertices must be finite")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) < 4 or not np.issubdtype(f.dtype, np.integer):
            raise WorldError(f"mesh {self.name!r}: faces must be integer (F >= 4, 3), got "
                             f"{f.shape} {f.dtype}")
        if f.min() < 0 or f.max() >= len(v):
            raise WorldError(f"mesh {self.name!r}: face index out of range [0, {len(v)})")
        object.__setattr__(self, "vertices", _frozen(v))
        object.__setattr__(self, "faces", _frozen(f.astype(np.int32)))

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned box: row 0 the minimum corner, row 1 the maximum (m)."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def footprint_xy(self) -> np.ndarray:
        """(H, 2) counter-clockwise convex hull of the vertices projected on the floor (m)."""
        return convex_hull_2d(self.vertices[:, :2])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MeshObstacle):
            return NotImplemented
        return (self.name == other.name and np.array_equal(self.vertices, other.vertices)
                and np.array_equal(self.faces, other.faces))

    __hash__ = None  # type: ignore[assignment]


def _polygon_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Signed xy distance from points to a convex polygon (negative inside).

    Args:
        points: (N, 2) m.  poly: (H, 2) counter-clockwise vertices (m); H may be 1 or 2.

    Returns:
        (N,) m.
    """
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a  # (H, 2)
    ap = points[:, None, :] - a[None, :, :]  # (N, H, 2)
    denom = np.maximum(np.einsum("hk,hk->h", ab, ab), 1e-300)
    t = np.clip(np.einsum("nhk,hk->nh", ap, ab) / denom, 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab[None], axis=-1).min(axis=1)
    if len(poly) < 3:
        return d
    cross = ab[None, :, 0] * ap[..., 1] - ab[None, :, 1] * ap[..., 0]  # (N, H), >= 0 left of edge
    inside = np.all(cross >= 0.0, axis=1)
    return np.where(inside, -d, d)


@dataclass(frozen=True, eq=False)
class World:
    """One arena: bounds, start, goal, cylinders and convex meshes. Immutable; arrays read-only.

    Attributes:
        name: label for logs and files.
        bounds: (4,) float64 m, arena walls (xmin, ymin, xmax, ymax).
        start: (3,) float64 m, take-off position.
        goal: (3,) float64 m, goal position (centre of the goal box).
        goal_radius: m, arrival distance.
        cylinders: (K, 4) float64, columns x, y, radius, height (m); standing on the floor.
        meshes: convex mesh obstacles.
        movers: (M, 6) float64, moving cylinders: x, y (m, initial), radius, height (m), vx, vy (m/s);
            they move at constant velocity and bounce off the arena bounds.
    """

    name: str
    bounds: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    goal_radius: float
    cylinders: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    meshes: tuple[MeshObstacle, ...] = ()
    movers: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise WorldError(f"world name must be a string, got {self.name!r}")
        bounds = _vector(self.bounds, 4, "bounds")
        if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
            raise WorldError(f"bounds must be (xmin, ymin, xmax, ymax) with min < max, got "
                             f"{bounds.tolist()}")
        start = _vector(self.start, 3, "start")
        goal = _vector(self.goal, 3, "goal")
        for what, p in (("start", start), ("goal", goal)):
            if not (bounds[0] < p[0] < bounds[2] and bounds[1] < p[1] < bounds[3]):
                raise WorldError(f"{what} {p.tolist()} lies outside bounds {bounds.tolist()}")
        gr = float(self.goal_radius)
        if not (np.isfinite(gr) and gr > 0.0):
            raise WorldError(f"goal_radius must be a finite number > 0, got {self.goal_radius!r}")
        cyl = _cylinder_rows(self.cylinders, 4, "cylinder", "[x, y, radius, height]")
        outside = ((cyl[:, 0] < bounds[0]) | (cyl[:, 0] > bounds[2])
                   | (cyl[:, 1] < bounds[1]) | (cyl[:, 1] > bounds[3]))
        if np.any(outside):
            bad = int(np.argwhere(outside)[0, 0])
            raise WorldError(f"cylinder {bad} centre {cyl[bad, :2].tolist()} lies outside bounds "
                             f"{bounds.tolist()}")
        meshes = tuple(self.meshes)
        if not all(isinstance(m, MeshObstacle) for m in meshes):
            raise WorldError("meshes must be MeshObstacle instances")
        names = [m.name for m in meshes]
        if len(set(names)) != len(names):
            raise WorldError(f"mesh names must be unique, got {names}")
        object.__setattr__(self, "bounds", bounds)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "goal_radius", gr)
        object.__setattr__(self, "cylinders", _frozen(cyl))
        object.__setattr__(self, "meshes", meshes)
        mov = _cylinder_rows(self.movers, 6, "mover", "[x, y, radius, height, vx, vy]")
        object.__setattr__(self, "movers", _frozen(mov))
        for what, p in (("start", start), ("goal", goal)):
            inside = np.hypot(cyl[:, 0] - p[0], cyl[:, 1] - p[1]) < cyl[:, 2]
            if np.any(inside):
                bad = int(np.argwhere(inside)[0, 0])
                raise WorldError(f"cylinder {bad} at {cyl[bad, :2].tolist()} radius {cyl[bad, 2]} "
                                 f"covers the {what} {p[:2].tolist()}")

    @property
    def n_cylinders(self) -> int:
        """Number of cylinders K."""
        return int(self.cylinders.shape[0])

    @property
    def size(self) -> np.ndarray:
        """(2,) arena extent (width along x, depth along y) (m)."""
        return self.bounds[2:] - self.bounds[:2]

    def with_cylinders(self, cylinders: np.ndarray, name: str | None = None) -> World:
        """A copy with other cylinders ((K, 4) x, y, radius, height, m) and optionally another name."""
        return dataclasses.replace(self, cylinders=cylinders, name=self.name if name is None else name)

    def replace(self, **changes: object) -> World:
        """A validated copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def shrunk(self, by: float) -> World:
        """A copy whose static cylinders are ``by`` m thinner (each keeps at least half its radius), named
        ``"<name> (shrunk by <by> m)"``; movers and meshes are kept as they are. ``PPOConfig.practice_shrink``
        trains on it first: its gaps are ``2 by`` m wider.

        Raises:
            WorldError: ``by`` is not a finite number >= 0.
        """
        if isinstance(by, bool) or not (isinstance(by, (int, float)) and math.isfinite(by) and by >= 0):
            raise WorldError(f"a cylinder shrink must be a finite number of metres >= 0, got {by!r}")
        cyl = self.cylinders.copy()
        cyl[:, 2] = np.maximum(cyl[:, 2] - by, 0.5 * cyl[:, 2])
        return self.with_cylinders(cyl, name=f"{self.name} (shrunk by {by:g} m)")

    def clearance(self, points_xy: np.ndarray, walls: bool = False) -> np.ndarray:
        """Horizontal distance from points to the nearest obstacle surface.

        Cylinders count by their circle; mesh obstacles by their convex floor footprint (as if
        they reached from the floor to the sky). Heights are ignored.

        Args:
            points_xy: (N, 2) or (2,) xy positions (m).
            walls: also count the arena walls (the bounds rectangle) as obstacles.

        Returns:
            (N,) m (N = 1 for a (2,) input); negative inside an obstacle, ``inf`` when the world
            has no obstacle (and ``walls`` is false).
        """
        p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        out = np.full(len(p), np.inf)
        if self.n_cylinders:
            c = self.cylinders
            # Chunked so that (N, K) temporaries stay small for big grids and many cylinders.
            step = max(1, 4_000_000 // self.n_cylinders)
            for i in range(0, len(p), step):
                q = p[i:i + step]
                d = np.hypot(q[:, None, 0] - c[None, :, 0], q[:, None, 1] - c[None, :, 1]) - c[None, :, 2]
                out[i:i + step] = d.min(axis=1)
        for m in self.meshes:
            out = np.minimum(out, _polygon_distance(p, m.footprint_xy))
        if walls:
            b = self.bounds
            wall = np.minimum.reduce([p[:, 0] - b[0], p[:, 1] - b[1], b[2] - p[:, 0], b[3] - p[:, 1]])
            out = np.minimum(out, wall)
        return out

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, World):
            return NotImplemented
        return (self.name == other.name and np.array_equal(self.bounds, other.bounds)
                and np.array_equal(self.start, other.start) and np.array_equal(self.goal, other.goal)
                and self.goal_radius == other.goal_radius
                and np.array_equal(self.cylinders, other.cylinders) and self.meshes == other.meshes
                and np.array_equal(self.movers, other.movers))

    __hash__ = None  # type: ignore[assignment]
