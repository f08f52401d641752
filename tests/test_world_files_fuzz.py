"""Property: any text either loads as a valid world or raises WorldFileError naming the file and the line."""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drone_nav.world import World, WorldFileError, load_world

NUMBER = st.one_of(st.integers(-30, 30).map(str), st.floats(-40, 40, allow_nan=False).map(repr),
                   st.sampled_from(["nan", "inf", "-inf", "1e400", "", " ", "x", "0", "-0.0", "0.1", "3e-1"]))


def _numbers(n_min: int, n_max: int) -> st.SearchStrategy[str]:
    return st.lists(NUMBER, min_size=n_min, max_size=n_max).map(lambda xs: ", ".join(xs))


DIRECTIVE = st.tuples(
    st.sampled_from(["name", "bounds", "start", "goal", "goal_radius", "height", "radius", "colour", "Start", ""]),
    st.one_of(_numbers(0, 5), st.text(max_size=12)),
).map(lambda kv: f"# @{kv[0]} {kv[1]}")
WELL_FORMED = st.one_of(                                           # directives of the right arity, small numbers
    st.lists(st.integers(-3, 16), min_size=4, max_size=4).map(lambda v: "# @bounds " + ", ".join(map(str, v))),
    st.lists(st.integers(-3, 16), min_size=3, max_size=3).map(lambda v: "# @start " + ", ".join(map(str, v))),
    st.lists(st.integers(-3, 16), min_size=3, max_size=3).map(lambda v: "# @goal " + ", ".join(map(str, v))),
    st.sampled_from(["goal_radius", "height", "radius"]).flatmap(
        lambda k: st.floats(-1, 3, allow_nan=False).map(lambda v: f"# @{k} {v!r}")),
)
LINE = st.one_of(
    _numbers(1, 4),                                               # cylinder rows, right and wrong
    DIRECTIVE,
    WELL_FORMED,
    st.sampled_from(["", "   ", "# a comment", "5, 5  # trailing", "#", "# @", "@bounds 0,0,1,1", ",", ",,"]),
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=20),  # anything at all
)
TEXT = st.one_of(st.lists(LINE, max_size=12).map("\n".join),
                 st.text(st.characters(blacklist_categories=("Cs",)), max_size=200))


def _check_valid(w: World) -> None:
    assert isinstance(w, World)
    b = w.bounds
    assert b.shape == (4,) and b[0] < b[2] and b[1] < b[3]
    c = w.cylinders
    assert c.ndim == 2 and c.shape[1] == 4 and np.all(np.isfinite(c)) and np.all(c[:, 2:] > 0)
    assert np.all((c[:, 0] >= b[0]) & (c[:, 0] <= b[2]) & (c[:, 1] >= b[1]) & (c[:, 1] <= b[3]))
    for p in (w.start, w.goal):
        assert np.all(np.isfinite(p)) and b[0] <= p[0] <= b[2] and b[1] <= p[1] <= b[3]
    assert w.goal_radius > 0


@settings(suppress_health_check=[HealthCheck.too_slow])  # examples: the profile in conftest.py
@given(text=TEXT)
def test_any_text_loads_or_names_file_and_line(text: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fuzz.txt"
        path.write_text(text, encoding="utf-8")
        try:
            w = load_world(path)
        except WorldFileError as err:
            m = re.match(re.escape(str(path)) + r":(\d+): \S", str(err))
            assert m, f"no file:line in {err}"
            n_lines = len(path.read_text(encoding="utf-8").splitlines())
            assert 1 <= int(m.group(1)) <= n_lines
            return
        _check_valid(w)


JSON_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-20, 20), st.floats(-20, 20, allow_nan=False),
              st.sampled_from(["drone_nav.world", "x", ""])),
    lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(
        st.sampled_from(["x", "y", "radius", "height", "vx", "vy", "name", "vertices", "faces", "other"]),
        inner, max_size=5)),
    max_leaves=20,
)
DOC = st.fixed_dictionaries(
    {"format": st.sampled_from(["drone_nav.world", "drone_nav.world", "other"]),
     "version": st.sampled_from([1, 1, 2, True])},
    optional={"cylinders": st.lists(st.fixed_dictionaries({"x": st.floats(-5, 20), "y": st.floats(-5, 20)},
                                                          optional={"radius": JSON_VALUE, "height": JSON_VALUE}),
                                    max_size=4) | JSON_VALUE,
              "bounds": st.lists(st.integers(-5, 20), max_size=5) | JSON_VALUE,
              "start": st.lists(st.integers(-5, 20), min_size=3, max_size=3) | JSON_VALUE,
              "goal": st.lists(st.integers(-5, 20), min_size=3, max_size=3) | JSON_VALUE,
              "goal_radius": JSON_VALUE, "name": JSON_VALUE, "meshes": JSON_VALUE, "movers": JSON_VALUE,
              "typo": JSON_VALUE},
)


@settings(suppress_health_check=[HealthCheck.too_slow])
@given(doc=DOC)
def test_any_json_document_loads_or_names_the_file(doc: dict[str, object]) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fuzz.json"
        path.write_text(json.dumps(doc))
        try:
            w = load_world(path)
        except WorldFileError as err:
            assert str(err).startswith(f"{path}: ") or str(err).startswith(f"{path}:"), str(err)
            return
        _check_valid(w)
