"""Compile viewatlas's numba kernels once, at install, so that the first run does not.

The view encoder (``singular-points``), the inverse memory's TR (``kohonen``) and the route
solver (espp) run compiled loops (``numba.njit(cache=True)``). numba compiles a kernel the
first time it is called and keeps the machine code beside the source, in ``__pycache__``;
on a fresh machine that first call costs 20 to 40 s. ``make`` runs this script right after
installing, as a wheel would ship its compiled code: it learns a one-lap atlas of the paper
world with few training pairs and asks it for a route, in a temporary folder, which calls
every kernel. It prints how long that took.

Usage::

    .venv/bin/python scripts/compile-kernels.py
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

from viewatlas.cli import main as viewatlas


def compile_kernels() -> float:
    """Run the paths that call every kernel; return the seconds it took."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="viewatlas-kernels-") as folder:
        out = Path(folder) / "run"
        learn = ["learn", "--out", str(out), "--laps", "1", "--quiet"]
        learn += ["--set", "training.pairs=200", "--set", "training.held_out=20"]
        learn += ["--set", "observers.use=[]", "--set", "evaluation.localisation_lap=false"]
        route = ["route", str(out), "--from", "v0", "--to", "v10"]
        with contextlib.redirect_stdout(io.StringIO()):
            for argv in (learn, route):
                if viewatlas(argv) != 0:
                    raise SystemExit(f"viewatlas {argv[0]} failed while compiling the kernels")
    return time.perf_counter() - started


if __name__ == "__main__":
    seconds = compile_kernels()
    print(f"compiled viewatlas's numba kernels in {seconds:.1f} s", file=sys.stderr)
