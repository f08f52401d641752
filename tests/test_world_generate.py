"""World generation, layout and solvability: counts, clearances, determinism, shortest paths."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import post_wall
from scipy import ndimage
from scipy.sparse.csgraph import connected_components

from drone_nav.config.base import ConfigError
from drone_nav.config.world import WorldConfig
from drone_nav.world import (
    STYLES,
    World,
    WorldError,
    default_world,
    generate,
    is_solvable,
    path_length_lower_bound,
    shortest_path,
    solvable,
    way_back,
)


def _reachable_independent(world: World, drone_radius: float, res: float = 0.05) -> bool:
    """Independent check: flood-fill a finer grid built from World.clearance (walls included)."""
    b = world.bounds
    xs = np.arange(b[0] + res / 2, b[2], res)
    ys = np.arange(b[1] + res / 2, b[3], res)
    gx, gy = np.meshgrid(xs, ys)
    free = world.clearance(np.stack([gx.ravel(), gy.ravel()], 1), walls=True).reshape(gx.shape)
    labels, _ = ndimage.label(free >= drone_radius, structure=np.ones((3, 3)))

    def label_at(p: np.ndarray) -> int:
        return int(labels[int((p[1] - b[1]) // res), int((p[0] - b[0]) // res)])

    return label_at(world.start) != 0 and label_at(world.start) == label_at(world.goal)


def _empty(goal: tuple[float, float, float] = (10.0, 3.0, 1.0)) -> World:
    return World(name="empty", bounds=np.array([-2.0, -2.0, 14.0, 14.0]), start=np.array([0.0, 0.0, 1.0]),
                 goal=np.array(goal), goal_radius=0.5)


@pytest.mark.parametrize("style", STYLES)
def test_each_style_generates_clear_solvable_deterministic(style: str) -> None:
    cfg = WorldConfig(style=style)
    a = generate(cfg, np.random.default_rng(1))
    b = generate(cfg, np.random.default_rng(1))
    c = generate(cfg, np.random.default_rng(2))
    assert a == b
    assert a != c
    assert a.cylinders.shape[1] == 4 and not a.cylinders.flags.writeable
    assert np.all(a.cylinders[:, 2] == cfg.radius) and np.all(a.cylinders[:, 3] == cfg.height)
    # Counts: exact for these styles; gaps and lattice drop cylinders outside the region/clearance.
    if style in ("random", "corridor", "cluster", "two_clusters"):
        assert a.n_cylinders == cfg.count
    else:
        assert 0.6 * cfg.count <= a.n_cylinders <= cfg.count + 6
    # Region (switchbacks: their walls run to the arena walls, inside the bounds) and clearances.
    x0, y0, x1, y1 = cfg.bounds if style == "switchbacks" else cfg.obstacle_region
    assert np.all((a.cylinders[:, 0] >= x0) & (a.cylinders[:, 0] <= x1))
    assert np.all((a.cylinders[:, 1] >= y0) & (a.cylinders[:, 1] <= y1))
    assert a.clearance(np.array(cfg.start[:2])).item() >= cfg.start_clearance - 1e-9
    assert a.clearance(np.array(cfg.goal[:2])).item() >= cfg.goal_clearance - 1e-9
    # No overlapping cylinders.
    d = np.linalg.norm(a.cylinders[:, None, :2] - a.cylinders[None, :, :2], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 2 * cfg.radius
    assert _reachable_independent(a, cfg.drone_radius)


def test_random_style_keeps_min_spacing() -> None:
    cfg = WorldConfig(style="random", count=60)
    w = generate(cfg, np.random.default_rng(3))
    d = np.linalg.norm(w.cylinders[:, None, :2] - w.cylinders[None, :, :2], axis=-1)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 2 * cfg.radius + cfg.min_spacing - 1e-9


def test_generated_structures_block_the_straight_line() -> None:
    # cluster and gaps are laid across the start-goal line: the path must be longer than straight.
    for style in ("cluster", "gaps"):
        w = generate(WorldConfig(style=style), np.random.default_rng(0))
        length = path_length_lower_bound(w)
        assert length is not None and length > 1.02 * np.hypot(10, 10)


def _closed_runs(cyl: np.ndarray, gap: float) -> list[np.ndarray]:
    """Index arrays of the groups of cylinders chained by surface gaps below ``gap`` (m), largest first."""
    d = np.linalg.norm(cyl[:, None, :2] - cyl[None, :, :2], axis=-1) - cyl[:, None, 2] - cyl[None, :, 2]
    _, labels = connected_components(d < gap, directed=False)
    return sorted((np.flatnonzero(labels == k) for k in np.unique(labels)), key=len, reverse=True)


def test_structures_style_builds_closed_walls_and_loose_posts() -> None:
    """Each 'structures' world holds chains of cylinders too close for the footprint to pass (walls, bends, arcs)
    and loose posts min_spacing clear of everything; straight walls lie at headings spread over 60 degrees either
    side of across the way, and the structures lengthen the way in most worlds."""
    cfg = WorldConfig(style="structures", count=34)
    footprint = 2.0 * cfg.drone_radius
    headings, longer = [], 0
    for seed in range(60):
        w = generate(cfg, np.random.default_rng(seed))
        cyl = w.cylinders
        runs = _closed_runs(cyl, footprint)
        for run in runs:  # straight walls: their heading from across the start-goal line (degrees)
            pts = cyl[run, :2]
            if len(run) >= 5:
                _, sv, vt = np.linalg.svd(pts - pts.mean(axis=0))
                if sv[1] < 0.05 * sv[0]:
                    across = np.degrees(np.arctan2(vt[0, 1], vt[0, 0])) - 135.0  # v = (-1, 1) / sqrt(2)
                    headings.append((across + 90.0) % 180.0 - 90.0)
        if seed >= 12:
            continue
        assert w.n_cylinders == cfg.count
        assert len(runs[0]) >= 6, [len(r) for r in runs]  # at least one closed structure of 6+ cylinders
        assert sum(len(r) for r in runs if len(r) >= 3) >= 0.5 * cfg.count  # most of the count is in structures
        d = np.linalg.norm(cyl[:, None, :2] - cyl[None, :, :2], axis=-1) - 2 * cfg.radius
        np.fill_diagonal(d, np.inf)
        assert d.min() >= -1e-9  # no overlaps (an arc's chords, a bend's corner)
        loose = d.min(axis=1) >= cfg.min_spacing - 1e-9
        assert loose.sum() <= 0.45 * cfg.count  # posts (<= 35 %) and the odd fragment a gate left
        length = path_length_lower_bound(w)
        longer += length is not None and length > 1.02 * np.hypot(10, 10)
    assert longer >= 6
    for count in (1, 2):  # too few for a structure: loose posts
        assert generate(WorldConfig(style="structures", count=count), np.random.default_rng(0)).n_cylinders == count
    headings = np.abs(headings)
    assert len(headings) >= 20 and np.mean(headings > 63.0) < 0.1  # within 60 degrees of across (a bend leg: any)
    assert np.mean(headings < 10.0) < 0.4  # spread out (about 1/6 within 10 degrees), not all across the way


def _away_from_goal(world: World) -> float:
    found = way_back(world, 0.3555)
    assert found is not None
    return found


def test_switchbacks_walls_close_on_the_arena_and_turn_the_way_back() -> None:
    """Each 'switchbacks' world has closed walls with one end on an arena wall and the other open by at least 1.2
    gap widths; consecutive walls overlap from opposite arena walls, so the way zig-zags, at times back, away from
    the goal (which no Figure-2 style and hardly a 'structures' world asks)."""
    cfg = WorldConfig(style="switchbacks", count=34)
    b = np.array(cfg.bounds)
    back = longer = 0
    for seed in range(40):
        w = generate(cfg, np.random.default_rng(seed))
        assert w.n_cylinders == cfg.count
        cyl = w.cylinders
        walls = [r for r in _closed_runs(cyl, 2.0 * cfg.drone_radius) if len(r) >= 8]
        assert walls, seed
        for run in walls:
            xy = cyl[run, :2]
            to_bound = np.minimum(xy - b[:2], b[2:] - xy).min(axis=1) - cfg.radius  # surface to arena wall
            assert to_bound.min() < 2.0 * cfg.drone_radius, seed  # closed at one end
            far = np.argmax(np.linalg.norm(xy - xy[np.argmin(to_bound)], axis=1))  # the other end's post
            assert to_bound[far] >= 1.2 * cfg.gap_width - 1e-9, seed  # open
        back += _away_from_goal(w) > 1.0
        length = path_length_lower_bound(w)
        longer += length is not None and length > 1.2 * np.hypot(10, 10)
    assert back >= 4 and longer >= 10  # measured 7 and 14 of 40
    assert sum(_away_from_goal(generate(WorldConfig(style=s), np.random.default_rng(k))) > 1.0
               for s in ("random", "gaps", "structures") for k in range(4)) <= 1


def test_switchbacks_walls_stay_in_the_arena_for_a_short_way_near_its_edge() -> None:
    """A short way along the arena's south edge puts the outer walls' centre lines behind the start or beyond the
    goal: every post must still stand inside the arena (surface within the bounds)."""
    cfg = WorldConfig(style="switchbacks", count=30, bounds=(0.0, 0.0, 14.0, 14.0),
                      obstacle_region=(1.0, 1.0, 13.0, 13.0), start=(0.6, 7.0, 1.0), goal=(8.6, 7.0, 1.0))
    for seed in range(40):
        c = generate(cfg, np.random.default_rng(seed)).cylinders
        assert np.all(c[:, :2] - c[:, 2:3] >= -1e-9) and np.all(c[:, :2] + c[:, 2:3] <= 14.0 + 1e-9), seed


def test_way_back_is_the_chicane_leg_flown_away_from_the_goal() -> None:
    """Two touching-post walls from opposite arena walls, the goal beyond the second's west end but east of it: the
    way runs west between them, away from the goal, for several metres; without the second wall it never does."""
    walls = np.concatenate([post_wall(3.0, -1.75, 8.0), post_wall(6.0, 2.0, 13.75)])
    w = _empty(goal=(12.0, 10.0, 1.0)).with_cylinders(walls)
    back = way_back(w, 0.3555)
    assert back is not None and 5.0 < back < 9.0  # the leg from the first wall's east end to the second's west end
    assert way_back(w.with_cylinders(post_wall(3.0, -1.75, 8.0)), 0.3555) == 0.0
    assert way_back(_empty(), 0.3555) == 0.0
    assert way_back(w.with_cylinders(post_wall(3.0, -1.75, 13.75)), 0.3555) is None  # closed: no way at all


def test_away_length_is_exact_on_straight_legs() -> None:
    g = np.array([0.0, 10.0])
    # East along y = 0 from x = -4 to 6: away from (0, 10) once past x = 0, 6 m. Then straight to the goal: 0.
    assert solvable.away_length(np.array([[-4.0, 0.0], [6.0, 0.0], [0.0, 10.0]]), g) == pytest.approx(6.0)
    assert solvable.away_length(np.array([[-8.0, 0.0], [2.0, 0.0]]), g) == pytest.approx(2.0)  # its last 2 m
    # 79-90 degrees off the goal direction is not away: east from (-2, 0) to (0, 0).
    assert solvable.away_length(np.array([[-2.0, 0.0], [0.0, 0.0]]), g) == 0.0
    # Straight away (south) the whole way, and a leg that only turns away past its end.
    assert solvable.away_length(np.array([[0.0, 5.0], [0.0, 2.0]]), g) == pytest.approx(3.0)
    assert solvable.away_length(np.array([[-3.0, 12.0], [-1.0, 12.0]]), g) == 0.0


def test_impossible_config_raises_with_message() -> None:
    with pytest.raises(WorldError, match=r"style 'random': could not place 5000 cylinders of radius 0.25"):
        generate(WorldConfig(style="random", count=5000), np.random.default_rng(0))
    with pytest.raises(WorldError, match=r"style 'cluster': .* after 3 attempts"):
        generate(WorldConfig(style="cluster", count=3000, max_attempts=3), np.random.default_rng(0))


def test_unsolvable_sample_is_reported() -> None:
    # A drone wider than every gap in a dense random world: nothing is solvable.
    cfg = WorldConfig(style="random", count=150, min_spacing=0.3, drone_radius=0.5, max_attempts=2)
    with pytest.raises(WorldError, match="no collision-free path"):
        generate(cfg, np.random.default_rng(0))


def test_default_world_is_fixed() -> None:
    """The embedded default world is pinned by its data (a digest of the exact floats and a few values), not by
    comparing the generator with itself: a change to the generator or its seed fails here."""
    import hashlib

    w = default_world()
    assert w.name == "default" and w.n_cylinders == 34
    np.testing.assert_array_equal(w.bounds, [-2, -2, 14, 14])
    np.testing.assert_array_equal(w.start, [0, 0, 1])
    np.testing.assert_array_equal(w.goal, [10, 10, 1])
    assert w.goal_radius == 0.5
    np.testing.assert_array_equal(w.cylinders[:2], [[8.91746362250036, 3.7770139926941844, 0.25, 3.0],
                                                    [11.385783348803814, 12.778578081888105, 0.25, 3.0]])
    digest = hashlib.sha256(np.ascontiguousarray(w.cylinders, dtype="<f8").tobytes()).hexdigest()
    assert digest == "dc1bcd8b0b7f73a4a99334b4c2913b02b76eb11c1900cbcf7a306cd5f914f58c"


def test_config_validation_names_field() -> None:
    with pytest.raises(ConfigError, match=r"WorldConfig\.style"):
        WorldConfig(style="maze")
    with pytest.raises(ConfigError, match=r"WorldConfig\.bounds"):
        WorldConfig(bounds=(5.0, 0.0, 1.0, 10.0))
    with pytest.raises(ConfigError, match=r"WorldConfig\.goal"):
        WorldConfig(goal=(20.0, 10.0, 1.0))
    with pytest.raises(ConfigError, match=r"WorldConfig\.obstacle_region"):
        WorldConfig(obstacle_region=(0.0, 0.0, 20.0, 14.0))
    with pytest.raises(ConfigError, match=r"WorldConfig\.radius"):
        WorldConfig(radius=-1.0)


def test_world_validation() -> None:
    w = _empty()
    with pytest.raises(WorldError, match="covers the start"):
        w.with_cylinders(np.array([[0.1, 0.0, 0.25, 3.0]]))
    with pytest.raises(WorldError, match="not finite"):
        w.with_cylinders(np.array([[np.nan, 1.0, 0.25, 3.0]]))
    with pytest.raises(WorldError, match="radius > 0"):
        w.with_cylinders(np.array([[5.0, 5.0, 0.0, 3.0]]))
    with pytest.raises(WorldError, match=r"\(K, 4\)"):
        w.with_cylinders(np.zeros((3, 3)))
    with pytest.raises(WorldError, match="outside bounds"):
        w.replace(goal=np.array([30.0, 0.0, 1.0]))


def test_clearance_matches_geometry() -> None:
    w = _empty().with_cylinders(np.array([[5.0, 5.0, 0.5, 3.0], [8.0, 5.0, 0.25, 3.0]]))
    pts = np.array([[5.0, 7.0], [5.0, 5.0], [8.0, 6.0]])
    np.testing.assert_allclose(w.clearance(pts), [1.5, -0.5, 0.75])
    assert w.clearance(np.array([-1.5, 5.0]), walls=True).item() == pytest.approx(0.5)
    assert np.isinf(_empty().clearance(np.zeros((1, 2)))).all()


def test_shortest_path_empty_world_is_straight() -> None:
    w = _empty()
    straight = np.hypot(10.0, 3.0)
    path, grid_length = shortest_path(w, 0.36, 0.1)
    np.testing.assert_array_equal(path[0], w.start[:2])
    np.testing.assert_array_equal(path[-1], w.goal[:2])
    assert straight <= grid_length <= 1.09 * straight  # octile metric
    assert path_length_lower_bound(w, 0.36, 0.1) == pytest.approx(straight, rel=0.02)


def test_shortest_path_goes_through_the_gap() -> None:
    ys = np.arange(-2.0, 14.01, 0.5)
    ys = ys[np.abs(ys - 7.0) > 0.6]  # cylinders touch, except a free gap y = 6.25 .. 7.75
    wall = np.column_stack([np.full(len(ys), 5.0), ys, np.full(len(ys), 0.25), np.full(len(ys), 3.0)])
    w = _empty(goal=(10.0, 0.0, 1.0)).with_cylinders(wall)
    path, _ = shortest_path(w, 0.36, 0.1)
    crossing = path[np.argmin(np.abs(path[:, 0] - 5.0)), 1]
    assert 6.25 + 0.36 - 0.1 <= crossing <= 7.75 - 0.36 + 0.1
    # Exact optimum: tangent from start to the inflated circle of the gap's lower cylinder (centre
    # (5, 6), radius 0.25 + 0.36), the arc over its top, tangent down to the goal.
    c, r = np.array([5.0, 6.0]), 0.61
    s, g = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    ds, dg = np.linalg.norm(s - c), np.linalg.norm(g - c)
    wrap = 2 * np.pi - np.arccos(np.dot(s - c, g - c) / (ds * dg)) - np.arccos(r / ds) - np.arccos(r / dg)
    best = np.sqrt(ds**2 - r**2) + np.sqrt(dg**2 - r**2) + r * wrap
    length = path_length_lower_bound(w, 0.36, 0.1)
    assert best - 1e-6 <= length <= 1.015 * best
    assert is_solvable(w, 0.36, 0.1)
    assert not is_solvable(w, 0.8, 0.1)  # too wide for the gap


def test_astar_fallback_matches_dijkstra() -> None:
    w = generate(WorldConfig(style="cluster"), np.random.default_rng(5))
    grid = solvable.occupancy_grid(w, 0.36, 0.1)
    free = ~grid.blocked
    nx = free.shape[1]
    (sy, sx), (gy, gx) = grid.cell_of(w.start[:2]), grid.cell_of(w.goal[:2])
    a = solvable._search_astar(free, sy * nx + sx, gy * nx + gx, 0.1)
    b = solvable._search_scipy(free, sy * nx + sx, gy * nx + gx, 0.1)

    def length(cells: list[int]) -> float:
        iy, ix = np.divmod(np.asarray(cells), nx)
        return float(np.linalg.norm(np.diff(grid.centres(iy, ix), axis=0), axis=1).sum())

    assert length(a) == pytest.approx(length(b))


def test_blocked_start_is_unsolvable() -> None:
    w = _empty().with_cylinders(np.array([[0.5, 0.0, 0.3, 3.0]]))
    assert shortest_path(w, 0.36, 0.1) is None
    assert path_length_lower_bound(w, 0.36, 0.1) is None
