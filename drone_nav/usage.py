"""Command-line errors of the two CLIs: one line naming the flag, exit status 2.

``python -m drone_nav.train`` and ``python -m drone_nav.eval`` turn every bad input (a flag's value, a world
file, a checkpoint, an output path) into ``<prog>: error: --flag: reason`` on stderr and exit status 2 (the
status argparse uses for usage errors), never a traceback. Checks that need no simulation run before any.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path
from typing import NoReturn

EXIT_USAGE = 2
"""Exit status of a refused command line."""


class UsageError(ValueError):
    """A command-line option (``flag``) cannot be used as given; the message names the flag and why."""

    def __init__(self, flag: str, reason: str) -> None:
        self.flag = flag
        self.reason = reason
        super().__init__(f"{flag}: {reason}")


def check_number(flag: str, value: float | None, need: str, *, low: float = 0.0, high: float = math.inf,
                 above: bool = False) -> None:
    """Raise ``UsageError(flag, "must be <need>, got <value>")`` unless ``value`` is None (the flag unset) or a finite
    number in [``low``, ``high``] (``low`` itself refused when ``above``): NaN and infinities are refused too."""
    if value is None:
        return
    if not (math.isfinite(value) and (value > low if above else value >= low) and value <= high):
        raise UsageError(flag, f"must be {need}, got {value}")


def one_line(err: BaseException) -> str:
    """The first line of ``err``'s message (library errors sometimes span many)."""
    text = str(err).strip() or type(err).__name__
    return text.splitlines()[0]


def fail(prog: str, err: BaseException) -> NoReturn:
    """Print ``<prog>: error: <first line of err>`` to stderr and exit with status 2."""
    print(f"{prog}: error: {one_line(err)}", file=sys.stderr)
    raise SystemExit(EXIT_USAGE)


def _probe_dir(flag: str, folder: Path) -> None:
    """Create and remove a temporary file in ``folder`` (an existing directory): can files be written there?"""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".drone_nav_probe.", dir=folder)
    except OSError as err:
        raise UsageError(flag, f"cannot write into {folder} ({err.strerror or err})") from err
    os.close(fd)
    os.unlink(tmp)


def check_output_file(flag: str, path: Path) -> None:
    """``path`` can be written as a file: its directory exists and is writable, and it is not a directory.

    Raises:
        UsageError: naming ``flag`` and the problem.
    """
    path = Path(path)
    if path.is_dir():
        raise UsageError(flag, f"{path} is a directory; give a file name")
    parent = path.parent
    if not parent.exists():
        raise UsageError(flag, f"directory {parent} does not exist")
    if not parent.is_dir():
        raise UsageError(flag, f"{parent} is not a directory")
    _probe_dir(flag, parent)


def check_output_dir(flag: str, path: Path) -> None:
    """``path`` is, or can be created as, a writable directory (its nearest existing ancestor is a writable
    directory). Nothing is created.

    Raises:
        UsageError: naming ``flag`` and the problem.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(flag, f"{path} exists and is not a directory")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(flag, f"cannot create {path}: {probe} is not a directory")
    _probe_dir(flag, probe)
