"""The minimum-time reference (drone_nav.mintime): a point mass round the posts, and the real drone against it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drone_nav.analysis import accel_time_bound
from drone_nav.config import AirframeConfig, ControllerConfig
from drone_nav.mintime import airframe_jerk, min_time_trajectory
from drone_nav.world import default_world

FOOTPRINT = AirframeConfig().footprint_radius
A_MAX, V_MAX = 9.28, 10.0


def _empty():
    return default_world().with_cylinders(np.zeros((0, 4)))


def _wall_with_gap():
    """A row of posts across the diagonal (1.27 m apart, too close to pass) with one post missing off it: the
    flight must swerve to the gap or round an end of the row."""
    xs = 2.6 + 0.9 * np.arange(6)
    posts = [(x, 10.0 - x, 0.3, 2.0) for i, x in enumerate(xs) if i != 1]  # gap at (3.5, 6.5)
    return default_world().with_cylinders(np.array(posts))


def test_in_an_empty_arena_the_point_mass_needs_exactly_the_accel_bound() -> None:
    w = _empty()
    found = min_time_trajectory(w, A_MAX, V_MAX, FOOTPRINT)
    assert found is not None and found.converged
    length = float(np.linalg.norm(w.goal[:2] - w.start[:2])) - w.goal_radius
    assert found.time_s == pytest.approx(accel_time_bound(length, V_MAX, A_MAX), rel=0.01)
    assert np.linalg.norm(found.vel[0]) == 0.0  # from hover
    assert np.linalg.norm(found.pos[-1] - w.goal[:2]) <= w.goal_radius * 1.01
    assert found.path_length_m == pytest.approx(length, rel=0.01)  # straight to the goal disc's edge


def test_a_jerk_limit_costs_half_the_acceleration_ramp() -> None:
    """Straight S-curve: reaching a_max takes a_max / j, which delays the flight by a_max / (2 j)."""
    w = _empty()
    j = 30.0
    free = min_time_trajectory(w, A_MAX, V_MAX, FOOTPRINT)
    limited = min_time_trajectory(w, A_MAX, V_MAX, FOOTPRINT, j_max=j, n=60)
    assert free is not None and limited is not None and limited.converged
    assert limited.time_s - free.time_s == pytest.approx(A_MAX / (2 * j), rel=0.15)
    dt = limited.time_s / len(limited.acc)
    steps = np.linalg.norm(np.diff(limited.acc, axis=0, prepend=np.zeros((1, 2))), axis=1)
    assert steps.max() <= j * dt * 1.01


def test_airframe_jerk_is_the_tilt_rate_at_the_steepest_tilt() -> None:
    c = ControllerConfig()
    j = airframe_jerk(c.max_acc_xy, c.max_rate_rp)
    assert j == pytest.approx(9.81 * (1 + (c.max_acc_xy / 9.81) ** 2) * c.max_rate_rp)
    assert j > 9.81 * c.max_rate_rp  # faster than a tilt from level
    with pytest.raises(ValueError, match="max_tilt_rate"):
        airframe_jerk(9.0, 0.0)


def test_round_posts_the_flight_keeps_clear_obeys_the_limits_and_costs_more_than_the_bound() -> None:
    w = _wall_with_gap()
    found = min_time_trajectory(w, A_MAX, V_MAX, FOOTPRINT, j_max=40.0, n=40)
    assert found is not None and found.converged
    # Independent dense check of the same piecewise-constant-acceleration flight.
    dt = found.time_s / len(found.acc)
    s = np.linspace(0.0, dt, 20, endpoint=False)[None, :, None]
    pts = (found.pos[:-1, None] + found.vel[:-1, None] * s + 0.5 * found.acc[:, None] * s * s).reshape(-1, 2)
    gap = np.linalg.norm(pts[:, None] - w.cylinders[None, :, :2], axis=-1) - w.cylinders[None, :, 2] - FOOTPRINT
    assert gap.min() >= -0.01
    assert np.linalg.norm(found.vel, axis=1).max() <= V_MAX * 1.01
    assert np.linalg.norm(found.acc, axis=1).max() <= A_MAX * 1.01
    cross = pts[np.argmin(np.abs(pts[:, 0] + pts[:, 1] - 10.0))]  # where it crosses the row's line
    assert 2.6 < cross[0] < 4.4  # through the gap between the posts either side of it
    empty = min_time_trajectory(_empty(), A_MAX, V_MAX, FOOTPRINT, j_max=40.0, n=40)
    assert empty is not None and found.time_s > empty.time_s + 0.02  # the swerve costs time
    # ... and way: its path is the dense flight's length, longer than the straight one
    assert found.path_length_m == pytest.approx(float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()), rel=2e-3)
    assert found.path_length_m > empty.path_length_m + 0.02


def test_meshes_movers_and_bad_limits_are_refused_and_a_closed_world_has_none() -> None:
    w = default_world()
    moving = w.replace(movers=np.array([[5.0, 5.0, 0.3, 2.0, 1.0, 0.0]]))
    with pytest.raises(ValueError, match="moving cylinders"):
        min_time_trajectory(moving, A_MAX, V_MAX, FOOTPRINT)
    with pytest.raises(ValueError, match="a_max > 0"):
        min_time_trajectory(w, 0.0, V_MAX, FOOTPRINT)
    with pytest.raises(ValueError, match="j_max"):
        min_time_trajectory(w, A_MAX, V_MAX, FOOTPRINT, j_max=-1.0)
    with pytest.raises(ValueError, match=r"reach >= 0.*-1\.0"):
        min_time_trajectory(w, A_MAX, V_MAX, FOOTPRINT, reach=-1.0)
    with pytest.raises(ValueError, match="max_rounds >= 1"):
        min_time_trajectory(w, A_MAX, V_MAX, FOOTPRINT, max_rounds=0)
    ring = [(5.0 + 2.5 * math.cos(a), 5.0 + 2.5 * math.sin(a), 0.4, 2.0) for a in np.linspace(0, 2 * math.pi, 30)]
    closed = default_world().with_cylinders(np.array(ring)).replace(goal=np.array([5.0, 5.0, 1.0]))
    assert min_time_trajectory(closed, A_MAX, V_MAX, FOOTPRINT) is None


def _hand_made(name: str):
    from drone_nav.world.files import load_world

    return load_world(Path(__file__).resolve().parents[1] / "eval" / "suites" / "handmade" / f"{name}.json")


def _assert_a_clean_reference(w, found) -> None:
    """Converged, and an independent dense check of the flight keeps the footprint clear of every post and wall."""
    assert found is not None and found.converged, found and found.message
    dt = found.time_s / len(found.acc)
    s = np.linspace(0.0, dt, 20, endpoint=False)[None, :, None]
    pts = (found.pos[:-1, None] + found.vel[:-1, None] * s + 0.5 * found.acc[:, None] * s * s).reshape(-1, 2)
    assert (w.clearance(pts, walls=True) - FOOTPRINT).min() >= -0.01


@pytest.mark.parametrize("name", ["hm-l-corridor", "hm-chicane"])
def test_a_long_detour_through_a_hand_made_map_has_a_reference(name: str) -> None:
    """The way to the goal round a wall of posts is 1.28x (L corridor) and 1.42x (chicane) the straight line: the
    solver (on scaled variables and constraints) must still converge to a clean flight, no faster than the accel
    bound of the shortest way's length (unscaled, SLSQP's line search failed here, or stopped at its iteration limit
    inside a post)."""
    from drone_nav.world.solvable import path_length_lower_bound

    w = _hand_made(name)
    c = ControllerConfig()
    found = min_time_trajectory(w, c.max_acc_xy, V_MAX, FOOTPRINT, j_max=airframe_jerk(c.max_acc_xy, c.max_rate_rp))
    _assert_a_clean_reference(w, found)
    way = path_length_lower_bound(w, FOOTPRINT)
    assert way > 1.25 * float(np.linalg.norm(w.goal[:2] - w.start[:2]))  # it is a detour
    assert found.time_s >= accel_time_bound(way - w.goal_radius, V_MAX, c.max_acc_xy) * 0.99
    assert found.path_length_m >= (way - w.goal_radius) * 0.99


def test_in_a_tight_lattice_every_post_near_the_flight_is_kept_clear() -> None:
    """hm-rotated-grid (0.23 m a side): the optimum cuts the lattice's corners a metre or more from the first guess,
    past posts that are not among any sample's four nearest there; they are constrained too (``reach``)."""
    w = _hand_made("hm-rotated-grid")
    c = ControllerConfig()
    found = min_time_trajectory(w, c.max_acc_xy, V_MAX, FOOTPRINT, j_max=airframe_jerk(c.max_acc_xy, c.max_rate_rp))
    _assert_a_clean_reference(w, found)
    assert found.time_s > accel_time_bound(float(np.linalg.norm(w.goal[:2] - w.start[:2])) - w.goal_radius, V_MAX,
                                           c.max_acc_xy) + 0.5  # the lattice costs time


@pytest.mark.slow
def test_through_staggered_rows_the_rounded_start_converges_where_the_plain_one_diverges() -> None:
    """hm-staggered-rows: from the plain guess SLSQP runs off to a flight sooner than the straight line's bound (so
    it is given up); the rounded guess converges. ~5 min."""
    w = _hand_made("hm-staggered-rows")
    c = ControllerConfig()
    found = min_time_trajectory(w, c.max_acc_xy, V_MAX, FOOTPRINT, j_max=airframe_jerk(c.max_acc_xy, c.max_rate_rp))
    _assert_a_clean_reference(w, found)


def test_the_reference_benchmark_stores_rows_and_compares_them_side_by_side(tmp_path: Path) -> None:
    """eval/bench_mintime.py on the default world and one generated map: the stored rows are the reference as solved
    here, and run against itself every time ratio is 1; a malformed map spec or rows file is one line, no traceback."""
    import json
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[1] / "eval" / "bench_mintime.py"
    rows_file = tmp_path / "rows.json"
    cmd = [sys.executable, str(script), "--suites", "--generated", "random:10:0.25:5", "--json", str(rows_file)]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)
    rows = json.loads(rows_file.read_text())
    assert [r["world"] for r in rows] == ["default", "random-10-0.25-5"]
    c = ControllerConfig()
    found = min_time_trajectory(default_world(), c.max_acc_xy, V_MAX, FOOTPRINT,
                                j_max=airframe_jerk(c.max_acc_xy, c.max_rate_rp))
    assert rows[0]["converged"] and rows[0]["time_s"] == pytest.approx(found.time_s, rel=1e-9)
    again = subprocess.run([*cmd[:-2], "--against", str(rows_file)], check=True, capture_output=True, text=True,
                           timeout=300).stdout.splitlines()
    assert [line.split()[-2] for line in again[1:3]] == ["1.000", "1.000"]
    for bad, says in ((["--generated", "random:x:0.25:5"], "need STYLE:COUNT:RADIUS:SEED"),
                      (["--against", str(tmp_path / "none.json")], "not rows stored by --json")):
        run = subprocess.run([sys.executable, str(script), "--suites", *bad], capture_output=True, text=True,
                             timeout=120)
        assert run.returncode != 0 and says in run.stderr and "Traceback" not in run.stderr, run.stderr


def test_the_reference_and_its_bound_import_without_the_simulator() -> None:
    """drone_nav.mintime (with accel_time_bound) needs numpy, scipy and the world layout, not mujoco: a planner or a
    plotting script can use it without loading the simulator; drone_nav.analysis re-exports the same bound."""
    import subprocess
    import sys

    from drone_nav import analysis, mintime

    code = "import sys, drone_nav.mintime as m; print('mujoco' in sys.modules, m.accel_time_bound(1, 1, 1))"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["False", "1.5"]
    assert analysis.accel_time_bound is mintime.accel_time_bound
