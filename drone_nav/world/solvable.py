"""Solvability check and shortest collision-free path length of a world (2-D, in the floor plane).

The drone is a disc of radius ``drone_radius`` flying at constant height; every obstacle counts at
every height (cylinders by their circle, meshes by their convex floor footprint), and the arena
walls are obstacles too. The search:

1. **Occupancy grid.** Cells of ``resolution`` metres over ``world.bounds``; a cell is blocked when
   its centre is closer than ``drone_radius`` to an obstacle or wall (obstacles inflated by the
   drone). Rasterisation is vectorised: each cylinder only touches the cells of its own window.
2. **Grid search.** 8-connected shortest path (steps of ``resolution`` and ``sqrt(2) resolution``;
   no diagonal corner-cutting past a blocked cell) from the start cell to the goal cell, by
   ``scipy.sparse.csgraph.dijkstra`` when scipy is installed, else a compact ``heapq`` A*.
3. **String pulling** (:func:`smooth_path`). Greedy line-of-sight shortcutting: from each kept
   vertex, jump to the farthest later vertex visible along a straight segment that stays
   ``drone_radius`` clear of every (exact, not rasterised) cylinder circle and wall; mesh
   footprints are offset by ``drone_radius`` with sharp corners (slightly conservative).

   Then each interior vertex slides towards its neighbours' midpoint as far as visibility allows,
   and the result is pulled again.

The 8-connected grid length overestimates Euclidean length by up to 8 % (octile metric); the
smoothed length removes most of that. What remains: around an obstacle the true shortest path
follows an arc of the inflated circle, while the smoothed path is a polygon with a few vertices
that started at cell centres (up to ~0.1 m off the circle) and are only partly relaxed; and the
grid search may pick a different homotopy class (which side of an obstacle) than the Euclidean
optimum when the two are within the grid error of each other. The smoothed length is therefore a
real collision-free path length, at or slightly above the true shortest (measured: 0.9 % above
for a detour through a one-gap wall, exact in open space) -- good enough for evaluation's
minimum-time bound ``length / max speed``; the bound is loose by the same ~1 %.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from drone_nav.config.world import WorldConfig
from drone_nav.world.layout import World, _polygon_distance

try:  # scipy is optional: Dijkstra in C when present, a pure-Python A* otherwise.
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra as _scipy_dijkstra
except ImportError:  # pragma: no cover - exercised only without scipy
    _scipy_dijkstra = None

_DEFAULTS = WorldConfig()
DEFAULT_DRONE_RADIUS: float = _DEFAULTS.drone_radius
"""Drone footprint radius used when none is given (m), from ``WorldConfig``."""
DEFAULT_RESOLUTION: float = _DEFAULTS.grid_resolution
"""Search grid cell size used when none is given (m), from ``WorldConfig``."""

# (dy, dx) moves of the 8-connected grid.
_MOVES: tuple[tuple[int, int], ...] = ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Inflated-obstacle grid over the arena.

    Attributes:
        blocked: (ny, nx) bool, indexed [iy, ix]; True where the drone centre may not be.
        origin: (2,) m, xy of the lower-left corner of cell [0, 0].
        resolution: cell size (m).
    """

    blocked: np.ndarray
    origin: np.ndarray
    resolution: float

    def cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        """(iy, ix) of the cell containing point ``xy`` (2,) m, clipped to the grid."""
        ny, nx = self.blocked.shape
        ix = int(np.clip(np.floor((xy[0] - self.origin[0]) / self.resolution), 0, nx - 1))
        iy = int(np.clip(np.floor((xy[1] - self.origin[1]) / self.resolution), 0, ny - 1))
        return iy, ix

    def centres(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        """(N, 2) m cell-centre xy of cells (iy, ix), each (N,)."""
        x = self.origin[0] + (np.asarray(ix) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(iy) + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)


def clearance_field(world: World, resolution: float = DEFAULT_RESOLUTION, reach: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each cell centre to the nearest obstacle surface or arena wall, m: ``(field (ny, nx), origin
    (2,) m)``, indexed [iy, ix], cells of ``resolution`` m over ``world.bounds``.

    Exact wherever it is below ``reach`` m; a cell farther than ``reach`` from every cylinder counts only the walls
    and meshes (so the field is then ``>= reach`` or exact). Rasterisation is vectorised: each cylinder only touches
    the cells of its own square window, many cylinders at once (in chunks, so that the (K, W, W) temporaries stay
    small for fine grids and many cylinders).
    """
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ValueError(f"resolution must be a finite number > 0 m, got {resolution!r}")
    if not (reach >= 0 and math.isfinite(reach)):
        raise ValueError(f"reach must be a finite number >= 0 m, got {reach!r}")
    b = world.bounds
    nx = max(1, math.ceil((b[2] - b[0]) / resolution - 1e-9))
    ny = max(1, math.ceil((b[3] - b[1]) / resolution - 1e-9))
    xs = b[0] + (np.arange(nx) + 0.5) * resolution
    ys = b[1] + (np.arange(ny) + 0.5) * resolution
    field = np.minimum(np.minimum(xs - b[0], b[2] - xs)[None, :], np.minimum(ys - b[1], b[3] - ys)[:, None])
    cyl = world.cylinders
    if len(cyl):
        flat = field.reshape(-1)  # a view: the scatter below writes the field
        h = math.ceil(float(cyl[:, 2].max() + reach) / resolution) + 1
        off = np.arange(-h, h + 1)
        step = max(1, 2_000_000 // off.size ** 2)
        for k in range(0, len(cyl), step):
            c = cyl[k:k + step]
            cx = np.floor((c[:, 0] - b[0]) / resolution).astype(np.int64)
            cy = np.floor((c[:, 1] - b[1]) / resolution).astype(np.int64)
            ix = cx[:, None, None] + off[None, None, :]  # (K, 1, W)
            iy = cy[:, None, None] + off[None, :, None]  # (K, W, 1)
            d = np.hypot(b[0] + (ix + 0.5) * resolution - c[:, 0, None, None],
                         b[1] + (iy + 0.5) * resolution - c[:, 1, None, None]) - c[:, 2, None, None]
            ix, iy = np.broadcast_to(ix, d.shape), np.broadcast_to(iy, d.shape)
            keep = (d < reach) & (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
            np.minimum.at(flat, iy[keep] * nx + ix[keep], d[keep])  # windows overlap: the nearest post wins
    # Mesh footprints (few, so a plain distance over all cells is fine).
    if world.meshes:
        gx, gy = np.meshgrid(xs, ys)
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        for m in world.meshes:
            field = np.minimum(field, _polygon_distance(pts, m.footprint_xy).reshape(ny, nx))
    return field, b[:2].copy()


def occupancy_grid(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS,
                   resolution: float = DEFAULT_RESOLUTION) -> OccupancyGrid:
    """Rasterise the world with every obstacle and wall inflated by ``drone_radius`` (m).

    A cell is blocked when its centre lies closer than ``drone_radius`` to an obstacle surface or
    a wall (:func:`clearance_field`). Cell size ``resolution`` (m); the grid covers ``world.bounds``.
    """
    if not (drone_radius >= 0 and math.isfinite(drone_radius)):
        raise ValueError(f"drone_radius must be a finite number >= 0 m, got {drone_radius!r}")
    field, origin = clearance_field(world, resolution, drone_radius)
    return OccupancyGrid(blocked=field < drone_radius, origin=origin, resolution=float(resolution))


def _edges(free: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All 8-connected moves between free cells: (src, dst, cost m), flat indices."""
    ny, nx = free.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    src, dst, cost = [], [], []
    for dy, dx in _MOVES:
        ys0, ys1 = slice(max(0, -dy), ny - max(0, dy)), slice(max(0, dy), ny - max(0, -dy))
        xs0, xs1 = slice(max(0, -dx), nx - max(0, dx)), slice(max(0, dx), nx - max(0, -dx))
        ok = free[ys0, xs0] & free[ys1, xs1]
        if dx and dy:  # no corner cutting: both orthogonal neighbours must be free too
            ok &= free[ys1, xs0] & free[ys0, xs1]
        src.append(idx[ys0, xs0][ok])
        dst.append(idx[ys1, xs1][ok])
        cost.append(np.full(int(ok.sum()), res * (math.sqrt(2.0) if dx and dy else 1.0)))
    return np.concatenate(src), np.concatenate(dst), np.concatenate(cost)


def _search_scipy(free: np.ndarray, s: int, g: int, res: float) -> list[int] | None:
    n = free.size
    src, dst, cost = _edges(free, res)
    graph = csr_matrix((cost, (src, dst)), shape=(n, n))
    dist, pred = _scipy_dijkstra(graph, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return None
    out = [g]
    while out[-1] != s:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def _search_astar(free: np.ndarray, s: int, g: int, res: float) -> list[int] | None:
    """Octile-heuristic A* over the 8-connected grid (pure Python fallback)."""
    ny, nx = free.shape
    flat = free.ravel()
    gy, gx = divmod(g, nx)
    r2 = math.sqrt(2.0)

    def h(i: int) -> float:
        y, x = divmod(i, nx)
        a, b = abs(x - gx), abs(y - gy)
        return res * (max(a, b) + (r2 - 1.0) * min(a, b))

    best = {s: 0.0}
    parent = {s: s}
    heap = [(h(s), 0.0, s)]
    done = set()
    while heap:
        _, d, i = heapq.heappop(heap)
        if i == g:
            out = [g]
            while out[-1] != s:
                out.append(parent[out[-1]])
            return out[::-1]
        if i in done:
            continue
        done.add(i)
        y, x = divmod(i, nx)
        for dy, dx in _MOVES:
            yy, xx = y + dy, x + dx
            if not (0 <= yy < ny and 0 <= xx < nx) or not flat[yy * nx + xx]:
                continue
            if dx and dy and not (flat[y * nx + xx] and flat[yy * nx + x]):
                continue
            j = yy * nx + xx
            nd = d + res * (r2 if dx and dy else 1.0)
            if nd < best.get(j, math.inf):
                best[j] = nd
                parent[j] = i
                heapq.heappush(heap, (nd + h(j), nd, j))
    return None


def polyline_length(path: np.ndarray) -> float:
    """Length (m) of the polyline through the points ``path`` (N, D) m: the sum of its segments."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def shortest_path(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS,
                  resolution: float = DEFAULT_RESOLUTION) -> tuple[np.ndarray, float] | None:
    """8-connected grid shortest path from start xy to goal xy around inflated obstacles.

    Args:
        world: the arena.
        drone_radius: footprint radius (m) by which obstacles and walls are inflated.
        resolution: grid cell size (m).

    Returns:
        ``(path, length)``: path (P, 2) m, from exactly the start xy through cell centres to exactly
        the goal xy; length its polyline length (m). ``None`` when start or goal is blocked or no
        path exists.
    """
    grid = occupancy_grid(world, drone_radius, resolution)
    free = ~grid.blocked
    nx = free.shape[1]
    sy, sx = grid.cell_of(world.start[:2])
    gy, gx = grid.cell_of(world.goal[:2])
    if not (free[sy, sx] and free[gy, gx]):
        return None
    search = _search_scipy if _scipy_dijkstra is not None else _search_astar
    cells = search(free, sy * nx + sx, gy * nx + gx, grid.resolution)
    if cells is None:
        return None
    iy, ix = np.divmod(np.asarray(cells), nx)
    path = grid.centres(iy, ix)
    if len(path) == 1:
        path = np.stack([world.start[:2], world.goal[:2]])
    else:
        path[0], path[-1] = world.start[:2], world.goal[:2]
    return path, polyline_length(path)


def _visible(world: World, a: np.ndarray, bs: np.ndarray, drone_radius: float) -> np.ndarray:
    """(M,) bool: segment a (2,) -> bs[m] (M, 2) keeps ``drone_radius`` clear of all obstacles."""
    eps = 1e-9
    bd = world.bounds
    ok = ((bs[:, 0] - bd[0] >= drone_radius - eps) & (bd[2] - bs[:, 0] >= drone_radius - eps)
          & (bs[:, 1] - bd[1] >= drone_radius - eps) & (bd[3] - bs[:, 1] >= drone_radius - eps))
    d = bs - a  # (M, 2)
    dd = np.maximum(np.einsum("mk,mk->m", d, d), 1e-300)
    cyl = world.cylinders
    if len(cyl):
        ac = cyl[:, :2] - a  # (K, 2)
        t = np.clip((d @ ac.T) / dd[:, None], 0.0, 1.0)  # (M, K)
        near = a + t[..., None] * d[:, None, :]  # (M, K, 2)
        dist = np.linalg.norm(near - cyl[None, :, :2], axis=-1)
        ok &= np.all(dist >= cyl[None, :, 2] + drone_radius - eps, axis=1)
    for m in world.meshes:
        poly = m.footprint_xy
        if len(poly) < 3:
            continue
        e = np.roll(poly, -1, axis=0) - poly
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]  # outward
        c = np.einsum("hk,hk->h", nrm, poly) + drone_radius  # half-planes n.p <= c
        # Cyrus-Beck: a + t d inside all half-planes for some t in [0, 1] means a collision.
        num = c[None, :] - nrm @ a  # (1, H)
        den = d @ nrm.T  # (M, H)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        t_in = np.where(den < 0, t, -np.inf).max(axis=1, initial=0.0)
        t_out = np.where(den > 0, t, np.inf).min(axis=1, initial=1.0)
        parallel_out = np.any((np.abs(den) <= 1e-15) & (num < 0), axis=1)
        hit = (t_in < t_out - eps) & ~parallel_out
        ok &= ~hit
    return ok


def smooth_path(world: World, path: np.ndarray, drone_radius: float = DEFAULT_DRONE_RADIUS) -> np.ndarray:
    """String-pull a collision-free polyline by greedy line-of-sight shortcuts.

    Args:
        world: the arena.
        path: (P, 2) m polyline, e.g. from :func:`shortest_path`.
        drone_radius: clearance every shortcut keeps from obstacle surfaces and walls (m).

    Returns:
        (Q, 2) m, Q <= P, with the same first and last points: a subsequence of ``path`` whose
        interior vertices have then been slid towards their neighbours' midpoint as far as
        visibility allows (so they rest against the inflated obstacles instead of cell centres).
    """
    path = _pull(world, np.asarray(path, dtype=np.float64), drone_radius)
    path = _relax(world, path, drone_radius)
    return _pull(world, path, drone_radius)


def _pull(world: World, path: np.ndarray, drone_radius: float) -> np.ndarray:
    """Greedy farthest-visible shortcutting: (P, 2) -> (Q, 2) subsequence, ends kept."""
    keep = [0]
    i, last = 0, len(path) - 1
    while i < last:
        vis = _visible(world, path[i], path[i + 1:], drone_radius)
        later = np.flatnonzero(vis)
        i = i + 1 + int(later[-1]) if len(later) else i + 1
        keep.append(i)
    return path[keep]


def _relax(world: World, path: np.ndarray, drone_radius: float, passes: int = 40,
           tol: float = 1e-4) -> np.ndarray:
    """Slide each interior vertex towards the midpoint of its neighbours while both of its segments
    stay visible (bisection), so vertices left at cell centres settle against the obstacles."""
    path = path.copy()
    for _ in range(passes):
        moved = 0.0
        for i in range(1, len(path) - 1):
            a, v, c = path[i - 1], path[i], path[i + 1]
            step = 0.5 * (a + c) - v

            def free(t: float, a: np.ndarray = a, v: np.ndarray = v, c: np.ndarray = c,
                     step: np.ndarray = step) -> bool:
                p = v + t * step
                return bool(_visible(world, a, p[None], drone_radius)[0]
                            and _visible(world, p, c[None], drone_radius)[0])

            lo, hi = (1.0, 1.0) if free(1.0) else (0.0, 1.0)
            for _ in range(12 if lo == 0.0 else 0):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if free(mid) else (lo, mid)
            path[i] = v + lo * step
            moved = max(moved, lo * float(np.linalg.norm(step)))
        if moved < tol:
            break
    return path


def smoothed_shortest_path(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS,
                           resolution: float = DEFAULT_RESOLUTION) -> tuple[np.ndarray, float] | None:
    """:func:`shortest_path` followed by :func:`smooth_path`: ``(path (Q, 2) m, length m)`` or None."""
    found = shortest_path(world, drone_radius, resolution)
    if found is None:
        return None
    path = smooth_path(world, found[0], drone_radius)
    return path, polyline_length(path)


def path_length_lower_bound(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS,
                            resolution: float = DEFAULT_RESOLUTION) -> float | None:
    """Near-shortest collision-free start-to-goal xy path length (m), or None when unsolvable.

    The smoothed grid path length (see the module docstring): the length of a real collision-free
    path, so strictly it is at or above the true shortest length, typically within ~1 % of it.
    ``length / max_speed`` serves as the minimum flight time in evaluation (a lower bound on the
    time up to that ~1 %).
    """
    found = smoothed_shortest_path(world, drone_radius, resolution)
    return None if found is None else found[1]


def is_solvable(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS,
                resolution: float = DEFAULT_RESOLUTION) -> bool:
    """True when a drone disc of ``drone_radius`` (m) can fly from start to goal.

    Decided on the grid of :func:`shortest_path` (``resolution`` m). Its moves never cut corners,
    so a path exists exactly when start and goal share a 4-connected component of free cells: one
    connected-component labelling (scipy.ndimage, ~0.3 ms for 160 x 160 cells) instead of a search.
    """
    return _connected(world, occupancy_grid(world, drone_radius, resolution))


def _connected(world: World, grid: OccupancyGrid) -> bool:
    """True when the start's and the goal's cells of ``grid`` are free and in one 4-connected component."""
    free = ~grid.blocked
    sy, sx = grid.cell_of(world.start[:2])
    gy, gx = grid.cell_of(world.goal[:2])
    if not (free[sy, sx] and free[gy, gx]):
        return False
    from scipy import ndimage

    labels, _ = ndimage.label(free)
    return bool(labels[sy, sx] == labels[gy, gx])


def widest_slack(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS, resolution: float | None = None,
                 most: float = 1.0) -> float | None:
    """The slack a side of the widest way from start to goal, m: the largest extra radius the drone's disc could
    have and still fly it (:func:`is_solvable`, the arena walls included), found to ``resolution`` m (default 0.02 m,
    coarser for arenas over 16 m: 800 cells across) by bisection up to ``most`` m (returned when the way is at least
    that wide); None when there is no way at all."""
    if resolution is None:
        resolution = max(0.02, float(np.max(world.size)) / 800.0)
    if not (drone_radius >= 0 and most >= 0 and math.isfinite(drone_radius + most)):
        raise ValueError(f"widest_slack: need finite drone_radius, most >= 0 m; got {drone_radius!r}, {most!r}")
    # One clearance field, exact up to the widest disc asked about; each bisection step only labels it.
    field, origin = clearance_field(world, resolution, drone_radius + most)

    def way(slack: float) -> bool:
        return _connected(world, OccupancyGrid(blocked=field < drone_radius + slack, origin=origin,
                                               resolution=float(resolution)))

    if not way(0.0):
        return None
    lo, hi = 0.0, float(most)
    if way(hi):
        return hi
    while hi - lo > 0.5 * resolution:
        mid = 0.5 * (lo + hi)
        if way(mid):
            lo = mid
        else:
            hi = mid
    return lo


def way_back(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS,
             resolution: float = DEFAULT_RESOLUTION) -> float | None:
    """Metres of the shortest way (:func:`smoothed_shortest_path`) flown more than 90 degrees from the direction to
    the goal, i.e. away from it (a chicane's U-turn; 0 where the way only bends round obstacles), or None when there
    is no way (:func:`away_length`)."""
    found = smoothed_shortest_path(world, drone_radius, resolution)
    return None if found is None else away_length(found[0], world.goal[:2])


def away_length(path: np.ndarray, goal: np.ndarray) -> float:
    """Length of the (P, 2) m polyline ``path`` along which it heads more than 90 degrees from the direction to
    ``goal`` (2,) m, exactly: on a straight segment A -> B the heading is fixed and the goal direction turns
    monotonically, so the part away from the goal is the tail beyond t* = (B - A).(g - A) / |B - A|^2."""
    a, d = path[:-1], np.diff(path, axis=0)
    sq = np.einsum("ij,ij->i", d, d)
    t = np.einsum("ij,ij->i", d, goal - a) / np.maximum(sq, 1e-24)
    return float(np.sum(np.sqrt(sq) * (1.0 - np.clip(t, 0.0, 1.0))))


def cost_to_go(world: World, drone_radius: float = DEFAULT_DRONE_RADIUS,
               resolution: float = DEFAULT_RESOLUTION, soft_margin: float = 0.0,
               soft_weight: float = 0.0) -> tuple[np.ndarray, OccupancyGrid]:
    """Grid distance to the goal from every cell (m), (ny, nx), ``inf`` where blocked or cut off.

    The same 8-connected grid as :func:`shortest_path` (obstacles and walls inflated by ``drone_radius``),
    one Dijkstra from the goal cell over all cells (~7 ms for 160 x 160 cells). A goal cell that is
    blocked is replaced by the nearest free cell. Needs scipy.

    With ``soft_margin`` > 0 the distance is weighted near the inflated obstacles: a move costs its length
    times 1 + ``soft_weight`` (1 - c / ``soft_margin``) (mean of its two cells), c = the cell's distance to
    the nearest blocked cell (m), for c < ``soft_margin``. Paths then keep off the obstacles where there is
    room and pass the middle of a narrow gap instead of grazing one side.
    """
    if _scipy_dijkstra is None:  # pragma: no cover
        raise ImportError("cost_to_go needs scipy")
    grid = occupancy_grid(world, drone_radius, resolution)
    free = ~grid.blocked
    ny, nx = free.shape
    field = np.full((ny, nx), np.inf)
    if not free.any():
        return field, grid
    gy, gx = grid.cell_of(world.goal[:2])
    if not free[gy, gx]:
        fy, fx = np.nonzero(free)
        k = int(np.argmin((fy - gy) ** 2 + (fx - gx) ** 2))
        gy, gx = int(fy[k]), int(fx[k])
    src, dst, cost = _edges(free, grid.resolution)
    if soft_margin > 0.0 and soft_weight > 0.0:
        from scipy import ndimage

        clear = ndimage.distance_transform_edt(free) * grid.resolution  # m to the nearest blocked cell
        factor = (1.0 + soft_weight * np.clip(1.0 - clear / soft_margin, 0.0, 1.0)).ravel()
        cost = cost * 0.5 * (factor[src] + factor[dst])
    graph = csr_matrix((cost, (src, dst)), shape=(free.size, free.size))
    dist = _scipy_dijkstra(graph, directed=True, indices=gy * nx + gx)
    field[:] = dist.reshape(ny, nx)
    # Moves are symmetric, so distances *from* the goal are distances *to* it.
    return field, grid
