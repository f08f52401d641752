"""eval/specialist_sweep.py's reading of a run's metrics.csv (the first evaluation at the target)."""

from __future__ import annotations

import csv
from pathlib import Path

from conftest import eval_script


def _sweep():
    return eval_script("specialist_sweep")


def _metrics(path: Path, rows: list[tuple[int, float, str]]) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "frames", "time_s", "eval_success"])
        for i, (frames, t, ev) in enumerate(rows):
            w.writerow([i, frames, t, ev])
    return path


def test_first_solve_is_the_first_logged_evaluation_at_the_target(tmp_path: Path) -> None:
    sweep = _sweep()
    # rows without an evaluation have an empty eval_success; 0.94 is below 0.95, 0.96 then 1.0 are not
    m = _metrics(tmp_path / "m.csv", [(100, 1.0, ""), (200, 2.0, "0.94"), (300, 3.0, ""), (400, 4.5, "0.96"),
                                       (500, 5.0, "1.0")])
    assert sweep.first_solve(m, 0.95) == (400, 4.5)
    assert sweep.first_solve(m, 0.94) == (200, 2.0)  # at the target counts
    assert sweep.first_solve(m, 1.0) == (500, 5.0)
    never = _metrics(tmp_path / "n.csv", [(100, 1.0, "0.5"), (200, 2.0, "")])
    assert sweep.first_solve(never, 0.95) is None


def test_first_solve_skips_the_practice_map(tmp_path: Path) -> None:
    # PPOConfig.practice_shrink: the evaluations of the practice map (practice = 1) are not the map's solve
    m = tmp_path / "p.csv"
    with m.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "frames", "time_s", "eval_success", "practice"])
        w.writerows([(0, 100, 1.0, "1.0", "1.0"), (1, 200, 2.0, "0.0", "0.0"), (2, 300, 3.0, "0.97", "0.0")])
    assert _sweep().first_solve(m, 0.95) == (300, 3.0)


def test_the_markdown_table_gives_each_world_its_trained_frames(capsys) -> None:
    # frames_after_solve makes the budget differ per world: the table must say how long each one trained
    sweep = _sweep()
    row = {"world": "w", "solved_frames": 150_000, "solved_s": 24.0, "frames": 3_161_600, "success": 1.0,
           "time_s": 2.38, "over_accel": 1.21, "min_time_s": 2.10, "over_min_time": 1.14, "path_over_min_time": 1.07,
           "max_speed": 9.6}
    sweep.print_markdown([row, {**row, "world": "never", "solved_frames": None, "solved_s": None,
                                "frames": 5_017_600, "success": 0.0, "time_s": None, "over_accel": None}])
    lines = capsys.readouterr().out.splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:]]
    assert len(cells) == 2 and all(len(c) == len(head) for c in cells)
    col = dict(zip(head, cells[0], strict=True))
    assert col["trained"] == "3.16 M" and col["≥ 95 % after"] == "0.15 M frames" and col["time to goal"] == "2.38 s"
    assert col["× reference"] == "1.14" and col["path × reference's"] == "1.07"
    never = dict(zip(head, cells[1], strict=True))
    assert never["trained"] == "5.02 M" and never["≥ 95 % after"] == "not within the budget"


def test_the_tables_give_the_slack_and_the_frames_practised(capsys) -> None:
    # PPOConfig.practice_shrink: a tight map's row says how tight it is and how long it practised on thinner posts
    sweep = _sweep()
    # the keys of the run summary (drone_nav.rl.loop, tests/test_practice.py) become the row's columns
    assert sweep.practice_columns({"frames": 3_512_000, "widest_slack_m": 0.2634, "practice_frames": 409_600}) == {
        "slack_m": 0.2634, "practice_frames": 409_600}
    assert sweep.practice_columns({"frames": 1}) == {"slack_m": None, "practice_frames": None}  # practice off
    row = {"world": "tight", "solved": True, "solved_frames": 512_000, "solved_s": 130.0, "frames": 3_512_000,
           "train_s": 900.0, "success": 1.0, "collision": 0.0, "time_s": 5.0, "accel_bound_s": 1.99,
           "over_accel": 2.52, "max_speed": 7.2, "slack_m": 0.2634, "practice_frames": 409_600}
    roomy = {**row, "world": "roomy", "slack_m": 1.0, "practice_frames": 0}
    unmeasured = {**row, "world": "off", "slack_m": None, "practice_frames": None}
    sweep.print_markdown([row, roomy, unmeasured])
    lines = capsys.readouterr().out.splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    cols = [dict(zip(head, [c.strip() for c in ln.strip("|").split("|")], strict=True)) for ln in lines[2:]]
    assert (cols[0]["slack"], cols[0]["practised"]) == ("0.26 m", "0.41 M frames")
    assert (cols[1]["slack"], cols[1]["practised"]) == ("≥ 1.00 m", "-")
    assert (cols[2]["slack"], cols[2]["practised"]) == ("-", "-")
    sweep.print_table([row, roomy])
    text = capsys.readouterr().out.splitlines()
    assert text[2].endswith("    0.26 m    409600" + " " * 29 + "-")
    assert text[3].rstrip().endswith("≥ 1.00 m         -" + " " * 29 + "-")


def test_the_tables_give_the_route_check(capsys) -> None:
    # PPOConfig.route_check: the first policy's path at its solve, the practised one's, which was kept, and the
    # frames of the one dropped (drone_nav.rl.routecheck's record in the run summary)
    sweep = _sweep()
    kept = {"threshold": 1.15, "kept": "practised", "plain": {"path_ratio": 1.4062, "solved_frames": 819_200,
            "frames": 819_200}, "practised": {"path_ratio": 1.0101, "solved_frames": 358_400, "frames": 358_400}}
    cols = sweep.practice_columns({"frames": 3_400_000, "widest_slack_m": 0.6, "practice_frames": 320_000,
                                   "route_check": kept})
    assert cols["route_plain"] == 1.4062 and cols["route_practised"] == 1.0101 and cols["route_kept"] == "practised"
    assert cols["route_dropped_frames"] == 819_200 and cols["route_trial"]
    short = {**kept, "kept": "plain", "practised": None, "plain": {**kept["plain"], "path_ratio": 1.02}}
    cols_short = sweep.practice_columns({"frames": 3_200_000, "route_check": short})
    assert cols_short["route_dropped_frames"] == 0 and not cols_short["route_trial"]
    third = {**kept, "kept": "reference", "practised": {**kept["practised"], "path_ratio": 1.2976},
             "reference": {"path_ratio": 1.1973, "solved_frames": 512_000, "frames": 512_000}}
    cols_third = sweep.practice_columns({"frames": 3_500_000, "route_check": third})
    assert cols_third["route_reference"] == 1.1973 and cols_third["route_kept"] == "reference"
    assert cols_third["route_dropped_frames"] == 819_200 + 358_400 and not cols["route_third"]
    base = {"world": "long", "solved": True, "solved_frames": 358_400, "solved_s": 90.0, "frames": 3_400_000,
            "train_s": 900.0, "success": 1.0, "collision": 0.0, "time_s": 2.45, "accel_bound_s": 1.9,
            "over_accel": 1.29, "max_speed": 9.7}
    sweep.print_markdown([{**base, **cols}, {**base, "world": "short", **cols_short},
                          {**base, "world": "off", **sweep.practice_columns({"frames": 1})},
                          {**base, "world": "third", **cols_third}])
    lines = capsys.readouterr().out.splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    route = [dict(zip(head, [c.strip() for c in ln.strip("|").split("|")], strict=True))["route check"]
             for ln in lines[2:]]
    assert route == ["1.41 > 1.01 practised", "1.02 plain", "-", "1.41 > 1.30 > 1.20 reference"]
