"""Procedural worlds in the six styles of the paper's Figure 2, from a passed-in random generator.

``generate(cfg, rng)`` draws cylinder centres for ``cfg.style``, keeps the start and goal clear,
and accepts the sample only if a drone disc of ``cfg.drone_radius`` can reach the goal
(:func:`drone_nav.world.solvable.is_solvable`); otherwise it resamples, up to ``cfg.max_attempts``
times, then raises :class:`WorldError` saying why. The same generator state gives the same world.

Styles (u = unit vector start -> goal in xy, v = u rotated +90 degrees):

- ``random`` (Fig. 2 (1)): uniform centres in ``obstacle_region``, rejection-sampled so that surfaces
  are at least ``min_spacing`` apart and ``start_clearance``/``goal_clearance`` away. Exactly ``count``.
- ``corridor`` (2): a route start -> 1 or 2 random bends -> goal, lined on both sides by walls of
  cylinders leaving ``corridor_width`` of free width. Exactly ``count`` unless the walls are too
  short to hold them without overlap (then the attempt fails).
- ``gaps`` (3): walls of touching-close cylinders (surface gap = ``drone_radius``, too narrow to
  pass) across u, at equal fractions of the start-goal distance, each with one gap of
  ``gap_width`` at a random place. ``max(1, round(count / 17))`` walls; cylinders falling outside
  the region or in a clearance disc are dropped, so the count is at most ``count``.
- ``lattice`` (4): a neat nx x ny grid over the region (nx * ny ~ ``count``) with a random phase,
  random choice of staggered rows and optional ``lattice_jitter``; cylinders in a clearance disc
  are dropped, so the count is approximate.
- ``cluster`` (5): ``count`` cylinders hex-packed (random rotation, slight jitter) in a disc of
  ``cluster_radius`` centred near the middle of the start-goal segment; dense enough that the drone
  must fly around it. The disc grows if ``count`` cylinders cannot fit without overlap.
- ``two_clusters`` (6): two such clusters, each half the area, on either side of the start-goal
  line with a free gap of ``gap_width`` to 1.5 ``gap_width`` between them.

Beyond the figure (not in the default mix, :data:`drone_nav.config.world.EXTRA_STYLES`):

- ``structures``: closed structures of cylinders whose surfaces are 0-0.9 ``drone_radius`` apart (too
  narrow to pass) -- straight walls 3-12 m long at up to 60 degrees from across the way, L-shaped bends
  (legs 2.5-7 m, any heading), arcs of radius 1.2-3 m spanning 140-300 degrees opening any way (dead-end
  bays, rings; one round the goal when its centre falls there) -- with 0-2 gates of 1-1.5 ``gap_width``
  (arcs 0-1), centred along and 3.5 m either side of the start-goal line, up to 12 of them, until 65-100 %
  of ``count`` is used; the rest are loose posts ``min_spacing`` clear of everything. At most ``count``
  (a structure cut short where the count runs out, cylinders outside the region, in a clearance disc or
  on another structure dropped).
- ``switchbacks``: 1-3 parallel closed walls (surfaces as in ``structures``) 2.5-4.5 m apart along the way, up to 60
  degrees from across it, each from an arena wall (``bounds``, not ``obstacle_region``: a wall that left a band
  free beside the arena wall would not turn the way) to 1-4 m past the middle of the way, consecutive ones from
  opposite arena walls, open ends at least 1.2 ``gap_width`` from the arena wall: a zig-zag way, in part away from
  the goal. The rest of ``count`` are loose posts; exactly ``count``.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from collections.abc import Callable

import numpy as np

from drone_nav.config.world import ALL_STYLES, WorldConfig
from drone_nav.world.layout import World, WorldError
from drone_nav.world.solvable import is_solvable

STYLES: tuple[str, ...] = ALL_STYLES
"""The generator's styles: Figure-2 order, then those beyond the figure."""

_HEX_DENSITY = math.pi / (2.0 * math.sqrt(3.0))  # densest packing of equal discs, ~0.9069


class _RejectError(Exception):
    """One sample failed; the message says why (the last one is reported)."""


def _axes(cfg: WorldConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """start xy, goal xy, unit u (start -> goal), unit v (u rotated +90 deg), distance (m)."""
    s = np.array(cfg.start[:2], dtype=np.float64)
    g = np.array(cfg.goal[:2], dtype=np.float64)
    dist = float(np.linalg.norm(g - s))
    u = (g - s) / dist
    return s, g, u, np.array([-u[1], u[0]]), dist


def _allowed(cfg: WorldConfig, xy: np.ndarray) -> np.ndarray:
    """(N,) bool: centre inside the region and the surface clear of the start and goal discs."""
    x0, y0, x1, y1 = cfg.obstacle_region
    s, g = np.array(cfg.start[:2]), np.array(cfg.goal[:2])
    inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
    ds = np.linalg.norm(xy - s, axis=1) - cfg.radius
    dg = np.linalg.norm(xy - g, axis=1) - cfg.radius
    return inside & (ds >= cfg.start_clearance) & (dg >= cfg.goal_clearance)


def _require_allowed(cfg: WorldConfig, xy: np.ndarray, what: str) -> np.ndarray:
    if not np.all(_allowed(cfg, xy)):
        raise _RejectError(f"the {what} does not fit in region {cfg.obstacle_region} clear of start and goal")
    return xy


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


# --------------------------------------------------------------------------------------- styles


def _random(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    """Exactly ``cfg.count`` centres (see :func:`_scatter`)."""
    pts = _scatter(cfg, rng, cfg.count, np.zeros((0, 2)))
    if len(pts) < cfg.count:
        raise _RejectError(f"could not place {cfg.count} cylinders of radius {cfg.radius} with spacing "
                           f"{cfg.min_spacing} in region {cfg.obstacle_region} (placed {len(pts)})")
    return pts


def _scatter(cfg: WorldConfig, rng: np.random.Generator, n: int, fixed: np.ndarray) -> np.ndarray:
    """Up to ``n`` new centres, uniform in the region, surfaces ``min_spacing`` apart from each other and from
    the ``fixed`` (K, 2) ones and clear of start and goal: sequential rejection sampling in batches
    (vectorised against the accepted set); fewer when the draw budget runs out."""
    x0, y0, x1, y1 = cfg.obstacle_region
    min_d = 2.0 * cfg.radius + cfg.min_spacing
    pts = np.asarray(fixed, dtype=np.float64).reshape(-1, 2)
    want = len(pts) + n
    batch, drawn, budget = 256, 0, 40 * n + 2000
    while len(pts) < want and drawn < budget:
        cand = rng.uniform((x0, y0), (x1, y1), size=(batch, 2))
        drawn += batch
        cand = cand[_allowed(cfg, cand)]
        if len(pts) and len(cand):
            d = np.linalg.norm(cand[:, None, :] - pts[None, :, :], axis=-1).min(axis=1)
            cand = cand[d >= min_d]
        new: list[tuple[float, float]] = []  # plain floats: far faster than numpy for a few dozen points
        d2 = min_d * min_d
        for cx, cy in cand.tolist():
            if all((cx - ax) ** 2 + (cy - ay) ** 2 >= d2 for ax, ay in new):
                new.append((cx, cy))
                if len(pts) + len(new) == want:
                    break
        if new:
            pts = np.concatenate([pts, np.asarray(new)])
    return pts[len(fixed):]


def _offset_polyline(route: np.ndarray, offset: float) -> np.ndarray:
    """(P, 2) polyline offset sideways by ``offset`` m (left positive), mitre joints."""
    seg = np.diff(route, axis=0)
    n = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / np.linalg.norm(seg, axis=1)[:, None]
    out = [route[0] + offset * n[0]]
    for i in range(1, len(route) - 1):
        m = n[i - 1] + n[i]
        out.append(route[i] + offset * m / (1.0 + float(n[i - 1] @ n[i])))
    out.append(route[-1] + offset * n[-1])
    return np.asarray(out)


def _resample(poly: np.ndarray, step: float) -> np.ndarray:
    """(Q, 2) points every ~``step`` m along a polyline."""
    out = [poly[0:1]]
    for a, b in itertools.pairwise(poly):
        k = max(1, math.ceil(np.linalg.norm(b - a) / step))
        t = np.arange(1, k + 1)[:, None] / k
        out.append(a + t * (b - a))
    return np.concatenate(out)


def _corridor(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    s, g, u, v, dist = _axes(cfg)
    half = 0.5 * cfg.corridor_width + cfg.radius  # route to wall-cylinder centre (m)
    n_bends = int(rng.integers(1, 3))
    ts = np.arange(1, n_bends + 1) / (n_bends + 1)
    signs = rng.choice((-1.0, 1.0)) * (-1.0) ** np.arange(n_bends)  # alternate: an S when 2 bends
    offs = signs * rng.uniform(1.2, 1.6, size=n_bends) * (half + cfg.radius + cfg.drone_radius)
    route = np.concatenate([s[None], s + ts[:, None] * dist * u + offs[:, None] * v, g[None]])
    # Usable wall stretches: dense samples of both offset lines, allowed and clear of the route.
    sides = []
    for side in (-1.0, 1.0):
        dense = _resample(_offset_polyline(route, side * half), 0.02)
        seg_a, seg_b = route[:-1], route[1:]
        ab = seg_b - seg_a
        t = np.clip(np.einsum("qsk,sk->qs", dense[:, None] - seg_a[None], ab) / (ab * ab).sum(1), 0, 1)
        d_route = np.linalg.norm(dense[:, None] - (seg_a + t[..., None] * ab), axis=-1).min(axis=1)
        ok = _allowed(cfg, dense) & (d_route >= half - 1e-6)
        step = np.linalg.norm(np.diff(dense, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(step * (ok[1:] & ok[:-1]))])  # usable arc length
        sides.append((dense, ok, arc))
    total = sum(arc[-1] for _, _, arc in sides)
    pitch = total / max(cfg.count, 1)
    if pitch < 2.0 * cfg.radius + 1e-3:
        raise _RejectError(f"corridor walls ({total:.1f} m usable) are too short for {cfg.count} cylinders "
                      f"of radius {cfg.radius}")
    pts = []
    n_left = round(float(cfg.count * sides[0][2][-1] / total))
    for (dense, ok, arc), n in zip(sides, (n_left, cfg.count - n_left), strict=True):
        if n == 0:
            continue
        want = (np.arange(n) + 0.5) * arc[-1] / n
        idx = np.clip(np.searchsorted(arc, want), 0, len(dense) - 1)
        idx = np.where(ok[idx], idx, np.clip(idx - 1, 0, len(dense) - 1))
        pts.append(dense[idx])
    return _require_allowed(cfg, np.concatenate(pts), "corridor")


def _gaps(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    s, _, u, v, dist = _axes(cfg)
    n_walls = max(1, round(cfg.count / 17))
    per_wall = [cfg.count // n_walls + (1 if k < cfg.count % n_walls else 0) for k in range(n_walls)]
    pitch = 2.0 * cfg.radius + cfg.drone_radius  # surface gap = drone radius < drone diameter
    pts = []
    for k, n in enumerate(per_wall):
        if n < 2:
            continue
        centre = s + dist * (k + 1) / (n_walls + 1) * u
        n_left = int(rng.integers(1, n))  # cylinders on the -v side of the gap
        length = (n - 1) * pitch + (cfg.gap_width + 2.0 * cfg.radius - pitch)
        pos = -0.5 * length + np.arange(n) * pitch
        pos[n_left:] += cfg.gap_width + 2.0 * cfg.radius - pitch
        pos += rng.uniform(-0.25, 0.25) * pitch  # small lateral shift of the whole wall
        pts.append(centre + pos[:, None] * v)
    xy = np.concatenate(pts) if pts else np.zeros((0, 2))
    return xy[_allowed(cfg, xy)]


def _lattice(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    x0, y0, x1, y1 = cfg.obstacle_region
    w, h = x1 - x0, y1 - y0
    ny = max(1, round(math.sqrt(cfg.count * h / w)))
    nx = max(1, round(cfg.count / ny))
    px, py = w / nx, h / ny
    if min(px if nx > 1 else math.inf, py if ny > 1 else math.inf) < 2 * (cfg.radius + cfg.lattice_jitter):
        raise _RejectError(f"a {nx} x {ny} lattice in region {cfg.obstacle_region} has pitch "
                           f"{min(px, py):.2f} m, too small for radius {cfg.radius} and jitter "
                           f"{cfg.lattice_jitter}")
    stagger = 0.5 if rng.random() < 0.5 else 0.0
    phase = rng.uniform(0.0, 1.0, size=2)
    iy, ix = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    fx = np.mod(ix + 0.5 + phase[0] + stagger * (iy % 2), nx)
    fy = np.mod(iy + 0.5 + phase[1], ny)
    xy = np.stack([x0 + fx.ravel() * px, y0 + fy.ravel() * py], axis=1)
    xy = xy + rng.uniform(-cfg.lattice_jitter, cfg.lattice_jitter, size=xy.shape)
    return xy[_allowed(cfg, xy)]


def _hex_disc(n: int, radius: float, cyl_radius: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) centres hex-packed around the origin filling a disc of ~``radius`` m, non-overlapping."""
    pitch = max(math.sqrt(2.0 * math.pi * radius**2 / (math.sqrt(3.0) * n)), 2.0 * cyl_radius + 0.05)
    k = math.ceil(math.sqrt(n)) + 3
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    lattice = np.stack([i + 0.5 * j, j * math.sqrt(3.0) / 2.0], axis=-1).reshape(-1, 2) * pitch
    lattice = (lattice + rng.uniform(-0.5, 0.5, size=2) * pitch) @ _rotation(rng.uniform(0, math.pi / 3)).T
    order = np.argsort(np.linalg.norm(lattice, axis=1), kind="stable")
    pts = lattice[order[:n]]
    jitter = 0.25 * (pitch - 2.0 * cyl_radius)
    return pts + rng.uniform(-jitter, jitter, size=pts.shape)


def _cluster(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    s, _, u, v, dist = _axes(cfg)
    centre = s + rng.uniform(0.4, 0.6) * dist * u + rng.uniform(-1.0, 1.0) * v
    xy = centre + _hex_disc(cfg.count, cfg.cluster_radius, cfg.radius, rng)
    return _require_allowed(cfg, xy, f"cluster of {cfg.count} cylinders (radius {cfg.cluster_radius} m)")


def _two_clusters(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    s, _, u, v, dist = _axes(cfg)
    mid = s + rng.uniform(0.4, 0.6) * dist * u + rng.uniform(-1.0, 1.0) * v
    axis = _rotation(rng.uniform(-math.radians(25.0), math.radians(25.0))) @ v
    gap = cfg.gap_width * rng.uniform(1.0, 1.5)
    n1 = cfg.count // 2
    each = cfg.cluster_radius / math.sqrt(2.0)
    parts = []
    for n, side in ((n1, -1.0), (cfg.count - n1, 1.0)):
        if n == 0:
            continue
        local = _hex_disc(n, each, cfg.radius, rng)
        reach = float(np.max(-side * (local @ axis))) + cfg.radius  # extent towards the gap
        parts.append(mid + side * (reach + 0.5 * gap) * axis + local)
    return _require_allowed(cfg, np.concatenate(parts), f"pair of clusters of {cfg.count} cylinders")


def _run(points: np.ndarray, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres every ``pitch`` m along the (P, 2) polyline ``points`` and their arc length from its start (m)."""
    seg = np.diff(points, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    total = float(lengths.sum())
    at = np.arange(0.0, total + 1e-9, pitch)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    k = np.clip(np.searchsorted(cum, at, side="right") - 1, 0, len(seg) - 1)
    frac = (at - cum[k]) / np.maximum(lengths[k], 1e-12)
    return points[k] + frac[:, None] * seg[k], at


def _spaced(xy: np.ndarray, min_d: float) -> np.ndarray:
    """(N,) bool: greedily, in order, each point kept if ``min_d`` m (centre to centre) from every kept one (a bend's
    corner comes closer than its arc length)."""
    keep = np.zeros(len(xy), dtype=bool)
    for i in range(len(xy)):
        keep[i] = not keep[:i].any() or bool(np.min(np.linalg.norm(xy[:i][keep[:i]] - xy[i], axis=1)) >= min_d)
    return keep


def _structure(cfg: WorldConfig, rng: np.random.Generator, pitch: float) -> np.ndarray:
    """One closed structure (wall, bend or arc) with its gates cut, centred near the start-goal line."""
    s, _, u, v, dist = _axes(cfg)
    centre = s + rng.uniform(0.15, 1.05) * dist * u + rng.uniform(-3.5, 3.5) * v
    kind = int(rng.integers(3))
    if kind == 0:  # a straight wall, mostly across the way
        half = 0.5 * rng.uniform(3.0, 12.0) * (_rotation(rng.uniform(-math.pi / 3, math.pi / 3)) @ v)
        line = np.stack([centre - half, centre + half])
        n_gates = int(rng.integers(3))
    elif kind == 1:  # an L-shaped bend, corner at the centre
        a = rng.uniform(-math.pi, math.pi)
        d1 = np.array([math.cos(a), math.sin(a)])
        d2 = _rotation(math.copysign(math.pi / 2, rng.uniform(-1.0, 1.0))) @ d1
        line = np.stack([centre + rng.uniform(2.5, 7.0) * d1, centre, centre + rng.uniform(2.5, 7.0) * d2])
        n_gates = int(rng.integers(3))
    else:  # an arc: a bay or a ring, opening any way
        r = rng.uniform(1.2, 3.0)
        span = math.radians(rng.uniform(140.0, 300.0))
        mid = rng.uniform(-math.pi, math.pi)
        step = 2.0 * math.asin(min(1.0, 0.5 * pitch / r))  # angle whose chord is the pitch
        t = mid - span / 2 + np.arange(0.0, span + 1e-9, step)
        xy, at = centre + r * np.stack([np.cos(t), np.sin(t)], axis=1), r * (t - t[0])
        n_gates = int(rng.integers(2))
    if kind != 2:
        xy, at = _run(line, pitch)
        keep = _spaced(xy, 2.0 * cfg.radius)  # a bend's corner
        xy, at = xy[keep], at[keep]
    for _ in range(n_gates):
        width = cfg.gap_width * rng.uniform(1.0, 1.5)  # free width between the surfaces beside the gate
        keep = np.abs(at - rng.uniform(0.0, float(at[-1]) if len(at) else 0.0)) >= 0.5 * width + cfg.radius
        xy, at = xy[keep], at[keep]
    return xy


def _structures(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    """Structures on 65-100 % of the count, then loose posts (only posts where that share is under 3 cylinders)."""
    pitch = 2.0 * cfg.radius + rng.uniform(0.0, 0.9) * cfg.drone_radius  # surface gap < footprint: closed
    budget = cfg.count - round(rng.uniform(0.0, 0.35) * cfg.count)  # the rest: loose posts
    pts = np.zeros((0, 2))
    for _ in range(12):
        if budget - len(pts) < 3:
            break
        xy = _structure(cfg, rng, pitch)
        xy = xy[_allowed(cfg, xy)]
        if len(pts) and len(xy):  # nothing on another structure
            xy = xy[np.linalg.norm(xy[:, None, :] - pts[None, :, :], axis=-1).min(axis=1) >= pitch]
        pts = np.concatenate([pts, xy[: budget - len(pts)]])
    if not len(pts) and budget >= 3:
        raise _RejectError(f"no structure fits in region {cfg.obstacle_region} clear of start and goal")
    return np.concatenate([pts, _scatter(cfg, rng, cfg.count - len(pts), pts)])


def _wall_span(cfg: WorldConfig, centre: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Where the line through ``centre`` along unit ``w`` crosses the arena bounds, each end moved in by a radius (so
    the end post's surface touches the arena wall): (A, B) with B - A along +w; None where it misses the arena."""
    x0, y0, x1, y1 = cfg.bounds
    lo, hi = np.array([x0, y0]) + cfg.radius, np.array([x1, y1]) - cfg.radius
    t_lo, t_hi = -math.inf, math.inf
    for k in range(2):
        if abs(w[k]) > 1e-12:
            a, b = (lo[k] - centre[k]) / w[k], (hi[k] - centre[k]) / w[k]
            t_lo, t_hi = max(t_lo, min(a, b)), min(t_hi, max(a, b))
    return None if t_lo >= t_hi else (centre + t_lo * w, centre + t_hi * w)


def _switchbacks(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    """1-3 parallel closed walls 2.5-4.5 m apart, mostly across the way, each from an arena wall to 1-4 m past the
    middle of the way, consecutive ones from opposite arena walls: the way zig-zags round their open ends, in part
    away from the goal. The rest of the count: loose posts."""
    s, g, u, v, dist = _axes(cfg)
    pitch = 2.0 * cfg.radius + rng.uniform(0.0, 0.9) * cfg.drone_radius  # surface gap < footprint: closed
    w = _rotation(rng.uniform(-math.pi / 3, math.pi / 3)) @ v
    n = int(rng.integers(1, 4))
    apart = rng.uniform(2.5, 4.5)  # m along the way between consecutive walls
    at = rng.uniform(0.35, 0.65) * dist + apart * (np.arange(n) - 0.5 * (n - 1))
    first = 1.0 if rng.random() < 0.5 else -1.0
    lo, hi = np.array(cfg.bounds[:2]), np.array(cfg.bounds[2:])
    middle = float(w @ (0.5 * (s + g)))
    arena = dataclasses.replace(cfg, obstacle_region=cfg.bounds)  # walls on to the arena walls, clear of start, goal
    pts = np.zeros((0, 2))
    for i, f in enumerate(at):
        side = first * (-1) ** i  # +1: closed on the arena wall at the +w end
        span = _wall_span(cfg, s + float(np.clip(f, 0.0, dist)) * u, w)
        if span is None:
            continue
        closed = span[1] if side > 0 else span[0]
        end = middle - side * rng.uniform(1.0, 4.0)  # the open end's coordinate along w, past the middle
        length = side * (float(w @ closed) - end)
        if length < 2.0:
            continue
        xy, _ = _run(np.stack([closed, closed - side * length * w]), pitch)
        to_wall = np.minimum(xy - lo, hi - xy).min(axis=1) - cfg.radius
        near = np.arange(len(xy)) < max(1, len(xy) // 2)  # the closed half touches the arena wall
        ok = (near | (to_wall >= 1.2 * cfg.gap_width)) & (to_wall >= -1e-9) & _allowed(arena, xy)
        if len(pts):
            ok &= np.linalg.norm(xy[:, None, :] - pts[None, :, :], axis=-1).min(axis=1) >= pitch
        pts = np.concatenate([pts, xy[ok][: cfg.count - len(pts)]])  # cut from the open end: a wider opening
    return np.concatenate([pts, _scatter(cfg, rng, cfg.count - len(pts), pts)])


_STYLE_FNS: dict[str, Callable[[WorldConfig, np.random.Generator], np.ndarray]] = {
    "random": _random,
    "corridor": _corridor,
    "gaps": _gaps,
    "lattice": _lattice,
    "cluster": _cluster,
    "two_clusters": _two_clusters,
    "structures": _structures,
    "switchbacks": _switchbacks,
}
assert tuple(_STYLE_FNS) == STYLES


def _precheck(cfg: WorldConfig) -> None:
    """Fail at once (no attempts) when a random layout cannot fit even at the densest packing."""
    if cfg.style != "random" or cfg.count == 0:
        return
    x0, y0, x1, y1 = cfg.obstacle_region
    d = 2.0 * cfg.radius + cfg.min_spacing  # centre-to-centre minimum (m)
    most = _HEX_DENSITY * (x1 - x0 + d) * (y1 - y0 + d) / (math.pi * d * d / 4.0)
    if cfg.count > most:
        raise WorldError(f"style 'random': could not place {cfg.count} cylinders of radius {cfg.radius} "
                         f"with spacing {cfg.min_spacing} in region {cfg.obstacle_region}: even the "
                         f"densest packing holds at most {int(most)}")


def generate(cfg: WorldConfig, rng: np.random.Generator) -> World:
    """Generate a solvable world of style ``cfg.style``.

    Args:
        cfg: what to generate (style, count, sizes, arena, start, goal, clearances).
        rng: the only source of randomness; the same state gives the same world.

    Returns:
        A :class:`World` named after the style, with (K, 4) cylinders (x, y, radius, height, m),
        start/goal clear by ``start_clearance``/``goal_clearance`` and a collision-free path for a
        drone of ``cfg.drone_radius``.

    Raises:
        WorldError: the constraints could not be met within ``cfg.max_attempts`` samples.
    """
    _precheck(cfg)
    fn = _STYLE_FNS[cfg.style]
    reason = "no sample drawn"
    for _ in range(cfg.max_attempts):
        try:
            xy = fn(cfg, rng) if cfg.count else np.zeros((0, 2))
        except _RejectError as err:
            reason = str(err)
            continue
        cylinders = np.column_stack([xy, np.full(len(xy), cfg.radius), np.full(len(xy), cfg.height)])
        world = World(name=cfg.style, bounds=np.array(cfg.bounds), start=np.array(cfg.start),
                      goal=np.array(cfg.goal), goal_radius=cfg.goal_radius, cylinders=cylinders)
        if is_solvable(world, cfg.drone_radius, cfg.grid_resolution):
            return add_movers(cfg, world, rng) if cfg.moving else world
        reason = (f"no collision-free path for a drone of radius {cfg.drone_radius} m "
                  f"({len(xy)} cylinders)")
    raise WorldError(f"style {cfg.style!r}: {reason} after {cfg.max_attempts} attempts")


def add_movers(cfg: WorldConfig, world: World, rng: np.random.Generator) -> World:
    """``world`` plus ``cfg.moving`` cylinders at random places in ``cfg.obstacle_region`` (clear of start,
    goal and the static cylinders at t = 0), radius and height from ``cfg``, heading uniform, speed
    ``cfg.moving_speed``, after any movers it already has. Solvability ignores them (they move). Works on
    any world, a loaded one too."""
    x0, y0, x1, y1 = cfg.obstacle_region
    out = []
    for _ in range(200 * cfg.moving):
        if len(out) == cfg.moving:
            break
        p = rng.uniform((x0, y0), (x1, y1))
        far = min(np.hypot(*(p - world.start[:2])), np.hypot(*(p - world.goal[:2]))) > cfg.radius + 2.0
        if far and world.clearance(p)[0] > cfg.radius + cfg.min_spacing:
            a = rng.uniform(-np.pi, np.pi)
            out.append([p[0], p[1], cfg.radius, cfg.height,
                        cfg.moving_speed * np.cos(a), cfg.moving_speed * np.sin(a)])
    if len(out) < cfg.moving:
        raise WorldError(f"could not place {cfg.moving} moving cylinders in {cfg.obstacle_region}")
    return world.replace(movers=np.vstack([np.asarray(world.movers).reshape(-1, 6), np.array(out)]))


@functools.lru_cache(maxsize=1)
def default_world() -> World:
    """The embedded default training world: ``WorldConfig()`` defaults, style "random", seed 0."""
    world = generate(WorldConfig(style="random"), np.random.default_rng(0))
    return world.replace(name="default")
