"""Write eval/suites/handmade/: cylinder worlds of the paper's kind laid out by hand, not by the generator.

Every world is the paper's arena and task (14 m x 14 m obstacle region in 16 m x 16 m walls, start (0, 0, 1),
goal (10, 10, 1)), but the cylinders are placed by explicit geometry that no ``drone_nav.world.generate``
style produces: walls across the straight line with gates, a dead-end bay facing the start, a ring round
the goal opening away from the start, chicanes, L-shaped corridors, staggered rows, pickets on the
diagonal, thin dense poles and big pillars from a Halton sequence, mixed radii. Radii 0.1-1.2 m, gaps
down to 1.0 m (the footprint is 0.72 m across). Each world is checked solvable for the footprint.
Run once; the files are committed::

    python eval/make_handmade.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drone_nav.config import AirframeConfig
from drone_nav.world import is_solvable, save_world
from drone_nav.world.layout import World

ROOT = Path(__file__).resolve().parent / "suites" / "handmade"
BOUNDS = (-2.0, -2.0, 14.0, 14.0)
START, GOAL = (0.0, 0.0, 1.0), (10.0, 10.0, 1.0)
HEIGHT = 3.0
CLEAR = 1.0  # m of free surface round start and goal, as the generator keeps


def wall(p0: tuple[float, float], p1: tuple[float, float], radius: float, pitch: float,
         gates: tuple[tuple[float, float], ...] = ()) -> list[tuple[float, float, float]]:
    """Cylinders of ``radius`` every ``pitch`` m from p0 to p1, leaving free ``gates`` (centre along the
    segment in m from p0, free width in m between the cylinder surfaces)."""
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length
    out = []
    for s in np.arange(0.0, length + 1e-9, pitch):
        if any(abs(s - c) < w / 2 + radius for c, w in gates):
            continue
        x, y = a + s * u
        out.append((float(x), float(y), radius))
    return out


def arc(centre: tuple[float, float], r: float, from_deg: float, to_deg: float, radius: float,
        pitch: float) -> list[tuple[float, float, float]]:
    """Cylinders every ``pitch`` m of arc along a circle of radius ``r`` round ``centre``."""
    a0, a1 = np.radians(from_deg), np.radians(to_deg)
    n = max(2, int(abs(a1 - a0) * r / pitch) + 1)
    return [(centre[0] + r * float(np.cos(t)), centre[1] + r * float(np.sin(t)), radius)
            for t in np.linspace(a0, a1, n)]


def halton(n: int, base: int) -> np.ndarray:
    """The first ``n`` points (from index 1) of the van der Corput sequence in ``base``."""
    out = np.zeros(n)
    for i in range(n):
        f, k, x = 1.0, i + 1, 0.0
        while k:
            f /= base
            x += f * (k % base)
            k //= base
        out[i] = x
    return out


def spread(n: int, radius_of: object, min_gap: float, offset: int = 0) -> list[tuple[float, float, float]]:
    """Halton (2, 3) points over the 14 m x 14 m region, each kept if its surface is ``min_gap`` m from every
    kept one; ``radius_of(i)`` gives the i-th point's radius."""
    xs, ys = halton(4 * n + offset, 2)[offset:] * 14.0, halton(4 * n + offset, 3)[offset:] * 14.0
    out: list[tuple[float, float, float]] = []
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        r = float(radius_of(i))  # type: ignore[operator]
        if all(np.hypot(x - cx, y - cy) >= r + cr + min_gap for cx, cy, cr in out):
            out.append((float(x), float(y), r))
        if len(out) == n:
            break
    return out


def _diag(t: float, across: float = 0.0) -> tuple[float, float]:
    """The point ``t`` m along the start-goal diagonal from the start, ``across`` m to its left."""
    s = np.sqrt(0.5)
    return (t * s - across * s, t * s + across * s)


def layouts() -> dict[str, list[tuple[float, float, float]]]:
    """Name -> cylinders (x, y, radius) of each hand-made world."""
    d = 10.0 * np.sqrt(2.0)  # start-goal distance, 14.14 m
    worlds: dict[str, list[tuple[float, float, float]]] = {}
    # 1. Staggered rows across the arena, alternate rows shifted by half a pitch (a planted forest).
    worlds["hm-staggered-rows"] = [(x + (0.75 if k % 2 else 0.0), y, 0.25) for k, y in enumerate((2.0, 4.0, 6.0, 8.0,
                                                                                                   10.0, 12.0))
                                   for x in np.arange(-0.5, 13.5, 1.5)]
    # 2. A wall across the straight line through the middle, two 1.4 m gates off the line.
    worlds["hm-wall-two-gates"] = wall(_diag(d / 2, -7.0), _diag(d / 2, 7.0), 0.25, 0.6,
                                       gates=((7.0 - 3.0, 1.4), (7.0 + 3.5, 1.4)))
    # 3. Three walls across the line, one 1.3 m gate each, alternating sides: a zig-zag.
    worlds["hm-gate-field"] = [c for t, g in ((3.5, -2.0), (7.0, 2.0), (10.5, -2.0))
                               for c in wall(_diag(t, -6.0), _diag(t, 6.0), 0.2, 0.5, gates=((6.0 + g, 1.3),))]
    # 4. A dead-end bay facing the start across the line (the straight flight runs into it), then posts.
    worlds["hm-bay"] = arc(_diag(6.5), 1.8, 45.0 - 110.0, 45.0 + 110.0, 0.25, 0.55)
    # 5. A ring round the goal, opening away from the start (east): the last metres go round it.
    worlds["hm-ring-goal"] = [c for c in arc((10.0, 10.0), 2.4, 25.0, 335.0, 0.25, 0.6)]
    # 6. A chicane: two walls from opposite sides, an S-shaped way.
    worlds["hm-chicane"] = wall((-2.0, 3.5), (6.0, 3.5), 0.3, 0.6) + wall((4.0, 7.0), (14.0, 7.0), 0.3, 0.6)
    # 7. An L-shaped corridor: along x first, then up to the goal (walls 2.2 m apart).
    worlds["hm-l-corridor"] = (wall((-1.4, 1.4), (8.4, 1.4), 0.25, 0.55) + wall((8.4, 1.4), (8.4, 13.0), 0.25, 0.55)
                               + wall((1.4, -1.6), (11.6, -1.6), 0.25, 0.55)[1:]
                               + wall((11.6, -1.6), (11.6, 8.5), 0.25, 0.55)[1:])
    # 8. Pickets on the diagonal, flanked: a slalom.
    worlds["hm-pickets"] = [c for t in (3.0, 5.5, 8.0, 10.5)
                            for c in ((*_diag(t), 0.35), (*_diag(t + 1.25, 1.9), 0.35), (*_diag(t + 1.25, -1.9), 0.35))]
    # 9. Thin dense poles (radius 0.1), gaps >= 1.1 m.
    worlds["hm-thin-poles"] = spread(90, lambda i: 0.1, 1.1)
    # 10. Big pillars (radius 0.8-1.2 m), sparse.
    worlds["hm-big-pillars"] = spread(9, lambda i: 0.8 + 0.4 * ((i * 0.618) % 1.0), 1.2, offset=7)
    # 11. Mixed radii (0.15-0.5 m), about 40 cylinders, gaps >= 1.0 m.
    worlds["hm-mixed-radii"] = spread(40, lambda i: 0.15 + 0.35 * ((i * 0.754877) % 1.0), 1.0, offset=3)
    # 12. A square grid with 1.2 m surface gaps, rotated 30 degrees to the arena.
    rot = np.radians(30.0)
    grid = [(3.0 + 1.7 * i, -4.0 + 1.7 * j) for i in range(-6, 9) for j in range(0, 13)]
    c, s = np.cos(rot), np.sin(rot)
    worlds["hm-rotated-grid"] = [(float(x * c - y * s), float(x * s + y * c), 0.25) for x, y in grid]
    return worlds


def build(name: str, cyl: list[tuple[float, float, float]]) -> World:
    """The world: cylinders inside the obstacle region, none within CLEAR m of start or goal."""
    keep = []
    for x, y, r in cyl:
        inside = (0.0 <= x <= 14.0 and 0.0 <= y <= 14.0) or (BOUNDS[0] + r < x < BOUNDS[2] - r
                                                           and BOUNDS[1] + r < y < BOUNDS[3] - r)
        if not inside:
            continue
        if min(np.hypot(x - p[0], y - p[1]) for p in (START, GOAL)) < r + CLEAR:
            continue
        keep.append((x, y, r, HEIGHT))
    return World(name=name, bounds=np.array(BOUNDS), start=np.array(START), goal=np.array(GOAL), goal_radius=0.5,
                 cylinders=np.array(keep))


def main() -> None:
    ROOT.mkdir(parents=True, exist_ok=True)
    footprint = AirframeConfig().footprint_radius
    for name, cyl in layouts().items():
        world = build(name, cyl)
        if not is_solvable(world, footprint):
            raise SystemExit(f"{name}: no way from start to goal for the {footprint} m footprint")
        save_world(world, ROOT / f"{name}.json")
        print(f"{name:20s} {world.n_cylinders:3d} cylinders, radii {world.cylinders[:, 2].min():.2f}-"
              f"{world.cylinders[:, 2].max():.2f} m")


if __name__ == "__main__":
    main()
