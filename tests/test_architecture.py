"""The package's floors: every import in drone_nav/ points down (or sideways within a floor), and no import
circle exists anywhere, function-level imports included (docs/architecture.md draws the same floors)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "drone_nav"

FLOORS: dict[str, int] = {
    # 0: configs with units, MJCF names, helpers with no drone_nav dependency
    "config": 0, "names": 0, "usage": 0, "gl": 0,
    # 1: the controller (knows nothing of the env); 2: the airframe model and the batched simulation
    "control": 1, "airframe": 2, "sim": 2,
    # 3: world data (layout, files, generation, solvability, MJCF building) and the task's terms
    "world": 3, "task": 3,
    # 4: pilots and analysis that use the simulation and the world, not the env
    "analysis": 4, "mintime": 4, "baseline": 4, "expert": 4,
    # 5: the environments (engine, world sources, gymnasium and TorchRL wrappers); 6-7: flying (and the safety shield
    # over a pilot) and drawing
    "envs": 5, "flights": 6, "shield": 6, "render": 7,
    # 8: reinforcement learning (PPO loop, collection, checkpoints, DAgger); 9: the command lines
    "rl": 8, "train": 9, "eval": 9, "export": 9,
}
"""Floor of each top-level module or subpackage of drone_nav (the package root gets the floor of what it imports)."""


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("drone_nav", *path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        elif parts[-1] == "__main__":
            continue
        out[".".join(parts)] = path
    return out


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """drone_nav modules imported anywhere in ``path``. ``from pkg import sub`` of a submodule counts ``pkg.sub``
    only: a package's ``__init__`` runs before any of its submodules anyway."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "drone_nav"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "drone_nav":
            assert node.level == 0, f"{path}: relative import"
            subs = {f"{node.module}.{a.name}" for a in node.names} & modules.keys()
            found |= subs
            if len(subs) < len(node.names):  # names defined in the module itself (not submodules of a package)
                found.add(node.module)
    return {m for m in found if m in modules}


def _floor(module: str, graph: dict[str, set[str]], seen: tuple[str, ...] = ()) -> int:
    parts = module.split(".")
    if len(parts) == 1:  # the package root: as high as what it imports
        return max((_floor(m, graph, (*seen, module)) for m in graph[module] if m not in seen), default=0)
    assert parts[1] in FLOORS, f"{module}: add its floor to FLOORS (and to docs/architecture.md)"
    return FLOORS[parts[1]]


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    modules = _modules()
    return {m: _imports(p, modules) - {m} for m, p in modules.items()}


def _climbs(graph: dict[str, set[str]]) -> list[str]:
    return [f"{m} (floor {_floor(m, graph)}) imports {d} (floor {_floor(d, graph)})"
            for m, deps in sorted(graph.items()) for d in sorted(deps) if _floor(d, graph) > _floor(m, graph)]


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    found: list[list[str]] = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                found.append([*path[path.index(d):], d])
            elif d not in state:
                visit(d, [*path, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return found


def test_imports_point_down(graph: dict[str, set[str]]) -> None:
    climbs = _climbs(graph)
    assert not climbs, "imports that climb a floor:\n" + "\n".join(climbs)


def test_no_import_circle(graph: dict[str, set[str]]) -> None:
    circles = _circles(graph)
    assert not circles, "import circles:\n" + "\n".join(" -> ".join(c) for c in circles)


def test_the_checks_see_a_planted_climb_and_circle(tmp_path: Path, graph: dict[str, set[str]]) -> None:
    """Not vacuous: a function-level import of the CLI from a config module is a climb, and closing the
    loop back is a circle."""
    fake = tmp_path / "fake.py"
    fake.write_text("def f():\n    from drone_nav.train import main\n")
    planted = {**graph, "drone_nav.config.fake": _imports(fake, _modules())}
    assert planted["drone_nav.config.fake"] == {"drone_nav.train"}
    assert _climbs(planted) == ["drone_nav.config.fake (floor 0) imports drone_nav.train (floor 9)"]
    planted["drone_nav.train"] = graph["drone_nav.train"] | {"drone_nav.config.fake"}
    assert ["drone_nav.config.fake", "drone_nav.train", "drone_nav.config.fake"] in _circles(planted)
