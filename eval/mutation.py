"""Mutation testing of the core modules with mutmut (not part of the default test run).

    python eval/mutation.py files            # drone_nav/world/files.py
    python eval/mutation.py control          # drone_nav/control/ (cascade, rotor, step, layout)
    python eval/mutation.py task             # drone_nav/task.py
    python eval/mutation.py files --rev 2d67dac --children 1   # the same at an older commit

Each run works on a scratch copy (``git archive`` of ``--rev``, default the working tree's tracked and
untracked-but-not-ignored files), so the checkout is never touched: it writes a ``setup.cfg`` with a
``[mutmut]`` section there, runs ``mutmut run`` under ``nice``, prints the killed/survived counts per file
and the surviving mutants (``mutmut show NAME`` in the printed directory shows each diff), and writes
them as JSON to ``--json`` if given. How to read the results and the survivors judged equivalent:
``docs/testing.md``.

Why a scratch copy and per-target test lists:

* mutmut 3 never mutates decorated functions, and every controller function is decorated with numba's
  ``@register_jitable`` (so that the same source runs interpreted and compiled). For ``control`` the copy's
  cascade.py, rotor.py and step.py lose that decorator, and the tests are the pure-function ones (synthetic
  state in, commands out) that never import the compiled dispatcher (``drone_nav/control/native.py``
  would not compile the trampolined functions). The flight tests in tests/test_controller.py check that
  the compiled callback and the interpreted reference agree bit for bit, so what the pure tests pin holds
  for both.
* Each target runs only the test files aimed at it (``TARGETS``), which keeps a run to minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

TARGETS: dict[str, dict[str, list[str]]] = {
    "files": {"source": ["drone_nav/world/files.py"],
              "tests": ["tests/test_world_files.py", "tests/test_world_files_fuzz.py"]},
    "control": {"source": ["drone_nav/control/cascade.py", "drone_nav/control/rotor.py",
                           "drone_nav/control/step.py", "drone_nav/control/layout.py"],
                "tests": ["tests/test_mixer.py", "tests/test_rotor_model.py", "tests/test_cascade_loops.py",
                          "tests/test_control_layout.py"],
                "fallback": ["tests/test_controller.py"],
                "strip": ["drone_nav/control/cascade.py", "drone_nav/control/rotor.py", "drone_nav/control/step.py"]},
    "task": {"source": ["drone_nav/task.py"], "tests": ["tests/test_task_terms.py"],
             "fallback": ["tests/test_envs.py"]},
}
"""Per target: files to mutate, test files that run against the mutants (those present at the revision; at a
revision without any of them, the ``fallback`` tests that then covered the module: how the "before" scores of
docs/testing.md were measured), and files whose ``@register_jitable`` decorators are removed in the copy."""


def _snapshot(rev: str | None, dest: Path) -> None:
    if rev is not None:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
        return
    out = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         capture_output=True, check=True).stdout
    for name in filter(None, out.decode().split("\0")):
        src = REPO / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)


def _strip_jit(path: Path) -> None:
    text = path.read_text()
    text = re.sub(r"^@register_jitable\n", "", text, flags=re.MULTILINE)
    text = text.replace("from numba.extending import register_jitable\n", "")
    path.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("target", choices=sorted(TARGETS))
    ap.add_argument("--rev", help="git revision to test (default: the working tree)")
    ap.add_argument("--children", type=int, default=2, help="parallel mutant runs (default 2)")
    ap.add_argument("--json", type=Path, help="write the counts and survivors here")
    ap.add_argument("--keep", type=Path, help="work in this directory (kept) instead of a temporary one")
    ap.add_argument("--keep-jit", action="store_true",
                    help="leave @register_jitable in place (mutmut then skips every controller function)")
    args = ap.parse_args()
    spec = TARGETS[args.target]
    work = args.keep or Path(tempfile.mkdtemp(prefix=f"mutmut-{args.target}-"))
    if work.exists() and any(work.iterdir()):
        raise SystemExit(f"{work} is not empty")
    work.mkdir(parents=True, exist_ok=True)
    _snapshot(args.rev, work)
    for name in [] if args.keep_jit else spec.get("strip", []):
        _strip_jit(work / name)
    tests = [t for t in spec["tests"] if (work / t).is_file()]
    if not tests:
        tests = [t for t in spec.get("fallback", []) if (work / t).is_file()]
    if not tests:
        raise SystemExit(f"no test files of {spec['tests']} at this revision")
    # pyproject.toml has no [tool.mutmut], so mutmut reads setup.cfg.
    lines = ["[mutmut]", "source_paths =", *[f"    {s}" for s in spec["source"]],
             "also_copy =", "    assets/", "    drone_nav/", "    train/", "    eval/",
             "pytest_add_cli_args_test_selection =", *[f"    {t}" for t in tests],
             "pytest_add_cli_args =", "    -p", "    no:warnings", "    -q", ""]
    (work / "setup.cfg").write_text("\n".join(lines))
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "DRONE_NAV_HYPOTHESIS": "mutation"}
    print(f"mutmut in {work}: mutating {spec['source']} against {tests}", flush=True)
    run = subprocess.run(["nice", "-n", "19", sys.executable, "-m", "mutmut", "run", "--max-children",
                          str(args.children)], cwd=work, env=env)
    if run.returncode not in (0, 1):
        raise SystemExit(f"mutmut run failed ({run.returncode}); see {work}")
    res = subprocess.run([sys.executable, "-m", "mutmut", "results", "--all", "true"], cwd=work, env=env,
                         capture_output=True, text=True)
    per_file: dict[str, dict[str, int]] = {}
    survivors: list[str] = []
    for line in res.stdout.splitlines():
        if "__mutmut_" not in line or ": " not in line:
            continue
        name, status = line.strip().rsplit(": ", 1)
        module = name.split(".x")[0]  # e.g. drone_nav.control.cascade.x_rate_loop__mutmut_7
        d = per_file.setdefault(module, {})
        d[status] = d.get(status, 0) + 1
        if status != "killed":
            survivors.append(f"{name}: {status}")
    # Score = killed / all mutants: a mutant no selected test reaches ("no tests") counts as not killed.
    tk = tn = 0
    for module, d in sorted(per_file.items()):
        k, n = d.get("killed", 0) + d.get("timeout", 0), sum(d.values())
        tk, tn = tk + k, tn + n
        print(f"{module}: {k} of {n} killed, score {100.0 * k / max(n, 1):.1f} % ({dict(sorted(d.items()))})")
    print(f"all: {tk} of {tn} killed, score {100.0 * tk / max(tn, 1):.1f} %")
    print("not killed:", *survivors, sep="\n  ")
    if args.json is not None:
        args.json.write_text(json.dumps({"target": args.target, "rev": args.rev, "per_module": per_file,
                                         "survivors": survivors, "work": str(work)}, indent=2))


if __name__ == "__main__":
    main()
