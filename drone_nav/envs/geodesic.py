"""Distance to the goal through free space, for the geodesic progress reward and spread-out starts.

The paper's progress term rewards getting closer to the goal in a straight line (Dis_{t-1} - Dis_t). In
front of a wall of cylinders every way round first leads *away* from the goal, so the straight-line
reward has a local optimum there: hover before the gap (``docs/figures.md`` shows it on half the Figure-2
styles). Navigation benchmarks reward the decrease of the *geodesic* distance instead (Habitat PointNav,
Savva et al. 2019): the length of the shortest collision-free way to the goal, which has no such optimum.
It is a training signal only; the policy still sees the paper's observation and knows nothing of the map.

:class:`GeodesicField` is that distance on the planner's grid (:func:`~drone_nav.world.solvable.cost_to_go`,
obstacles inflated by the drone's footprint), finite everywhere: a cell the footprint cannot occupy gets
the value of the nearest reachable cell plus the way to it, so a drone grazing a post still gets a
sensible reward until the contact ends the episode. :class:`FieldStack` looks N such fields up at once
(bilinear, per environment). :meth:`GeodesicField.start_cells` lists where a spread-out start may be.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from drone_nav.world.layout import World, WorldError
from drone_nav.world.solvable import cost_to_go, occupancy_grid


class GeodesicField:
    """Shortest free-space distance to ``world``'s goal (m) for a drone of ``drone_radius`` (m) on a grid of
    ``resolution`` m. With ``soft_margin`` > 0 every metre within ``soft_margin`` m of the inflated obstacles
    counts up to 1 + ``soft_weight`` times (:func:`~drone_nav.world.solvable.cost_to_go`): the field then
    falls fastest along ways that keep clear of the posts and pass through the middle of gaps. Raises
    :class:`~drone_nav.world.layout.WorldError` when the start's cell cannot reach the goal."""

    def __init__(self, world: World, drone_radius: float, resolution: float = 0.1, soft_margin: float = 0.0,
                 soft_weight: float = 0.0) -> None:
        field, grid = cost_to_go(world, drone_radius, resolution, soft_margin, soft_weight)
        reach = np.isfinite(field)
        sy, sx = grid.cell_of(world.start[:2])
        if not reach[sy, sx]:
            raise WorldError(f"world {world.name!r}: no free cell for a drone of radius {drone_radius} m reaches "
                             "the goal from the start (geodesic distance undefined)")
        if not reach.all():  # blocked or cut-off cells: nearest reachable cell + the straight way to it
            gap, (iy, ix) = ndimage.distance_transform_edt(~reach, return_indices=True)
            field = np.where(reach, field, field[iy, ix] + gap * grid.resolution)
        self.world = world
        self.grid = grid
        """The planner's grid the field lives on (origin, resolution, ``cell_of``)."""
        self.values = field.astype(np.float32)
        """(ny, nx) m, the distance at each cell centre."""
        self.reachable = reach
        """(ny, nx) bool, cells from which the footprint can reach the goal."""
        self.origin = grid.origin.astype(np.float64)
        """(2,) m, lower-left corner of cell [0, 0]."""
        self.resolution = float(grid.resolution)
        self.drone_radius = float(drone_radius)

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        """Distances (M,) m at points ``xy`` (M, 2) m (bilinear between cell centres, clamped to the grid)."""
        return FieldStack([self]).lookup(np.zeros(len(xy), dtype=np.int64), xy)

    def descent(self, xy: np.ndarray) -> np.ndarray:
        """Cells (P, 2) (iy, ix) of the steepest descent of the field from the cell of ``xy`` (2,) m to the goal:
        the shortest (soft-margin) way, one 8-connected move per row."""
        ny, nx = self.values.shape
        iy, ix = self.grid.cell_of(xy)
        v = np.where(self.reachable, self.values, np.inf)
        pad = np.pad(v, 1, constant_values=np.inf)
        out = [(iy, ix)]
        for _ in range(ny * nx):
            window = pad[iy:iy + 3, ix:ix + 3]
            k = int(np.argmin(window))
            dy, dx = divmod(k, 3)
            if window[dy, dx] >= v[iy, ix]:
                break
            iy, ix = iy + dy - 1, ix + dx - 1
            out.append((iy, ix))
        return np.array(out, dtype=np.int64)

    def start_cells(self, clearance: float, max_distance: float, min_distance: float,
                    near: np.ndarray | None = None, width: float = np.inf) -> np.ndarray:
        """Centres (K, 2) m of the reachable cells at least ``clearance`` m (beyond the drone radius) from every
        obstacle and wall, whose distance to the goal lies in [``min_distance``, ``max_distance``] m, and (with
        ``near``, cells (P, 2) (iy, ix) of a way) at most ``width`` m from that way."""
        ok = ~occupancy_grid(self.world, self.drone_radius + clearance, self.resolution).blocked & self.reachable
        ok &= (self.values >= min_distance) & (self.values <= max_distance)
        if near is not None and np.isfinite(width):
            off = np.ones_like(ok)
            off[near[:, 0], near[:, 1]] = False
            ok &= ndimage.distance_transform_edt(off) * self.resolution <= width
        iy, ix = np.nonzero(ok)
        return self.origin + (np.stack([ix, iy], axis=1) + 0.5) * self.resolution


class FieldStack:
    """Several :class:`GeodesicField` looked up together: entry k of a lookup reads field ``which[k]``."""

    def __init__(self, fields: list[GeodesicField]) -> None:
        ny = max(f.values.shape[0] for f in fields)
        nx = max(f.values.shape[1] for f in fields)
        self.values = np.zeros((len(fields), ny, nx), dtype=np.float32)
        self.shape = np.zeros((len(fields), 2), dtype=np.int64)  # (ny, nx) of each field
        self.origin = np.zeros((len(fields), 2))
        self.resolution = np.zeros(len(fields))
        for k, f in enumerate(fields):
            self.set(k, f)

    def set(self, k: int, f: GeodesicField) -> None:
        """Put field ``f`` in slot ``k`` (the stack grows when ``f``'s grid is larger)."""
        ny, nx = f.values.shape
        if ny > self.values.shape[1] or nx > self.values.shape[2]:
            old = self.values
            self.values = np.zeros((len(old), max(ny, old.shape[1]), max(nx, old.shape[2])), dtype=np.float32)
            self.values[:, :old.shape[1], :old.shape[2]] = old
        self.values[k] = 0.0
        self.values[k, :ny, :nx] = f.values
        self.shape[k] = (ny, nx)
        self.origin[k] = f.origin
        self.resolution[k] = f.resolution

    def lookup(self, which: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Bilinear values (M,) m of fields ``which`` (M,) at points ``xy`` (M, 2) m."""
        res = self.resolution[which]
        u = (xy - self.origin[which]) / res[:, None] - 0.5  # continuous cell coordinates (x, y)
        hi = self.shape[which][:, ::-1] - 1  # (M, 2) last cell index along x, y
        u = np.clip(u, 0.0, hi)
        i0 = np.minimum(np.floor(u).astype(np.int64), np.maximum(hi - 1, 0))
        t = u - i0
        i1 = np.minimum(i0 + 1, hi)
        v = self.values
        x0, y0, x1, y1 = i0[:, 0], i0[:, 1], i1[:, 0], i1[:, 1]
        tx, ty = t[:, 0], t[:, 1]
        bottom = v[which, y0, x0] * (1 - tx) + v[which, y0, x1] * tx
        top = v[which, y1, x0] * (1 - tx) + v[which, y1, x1] * tx
        return (bottom * (1 - ty) + top * ty).astype(np.float64)
