"""The test suite's wall time at this tree against an older commit, side by side.

Absolute times on shared machines move by 1.5-2x within an hour (issue 22), so
this script times both suites in alternation (old, new, old, new, ...) and prints
the ratio of the medians, with the CPU time (user + sys of pytest and its workers)
beside each run: CPU time moves much less with the load than wall time does.

The old commit is checked out with ``git worktree add --detach`` into a temporary
folder and run with this interpreter (the same virtual environment), its own
package first on ``sys.path`` (``python -m pytest`` from the worktree's root). The
new side is this working tree as it is, uncommitted changes included (or, with
``--new COMMIT``, a second worktree). Real data is found through ``$RGP_ZOO_DATA``,
which defaults to this repository's ``../shared/data`` so both sides see the same
files.

Usage::

    python benchmarks/test_timing.py --old 726955b                    # README command
    python benchmarks/test_timing.py --old 726955b --new-args='-m "not slow"'
    python benchmarks/test_timing.py --old 726955b --args tests/gp --rounds 3

Not collected by the test suite (``testpaths = ["tests"]``).
"""

from __future__ import annotations

import argparse
import os
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _worktree(commit: str, parent: Path) -> Path:
    path = parent / commit.replace("/", "_")
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), commit],
        check=True, capture_output=True, text=True,
    )
    return path


def _run(cwd: Path, args: list[str], env: dict[str, str]) -> tuple[float, float, int]:
    """(wall s, CPU s of the children, exit status) of one ``python -m pytest``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
        cwd=cwd, env=env, capture_output=True, text=True, check=False,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    tail = proc.stdout.strip().splitlines()[-1:] or ["(no output)"]
    print(f"    {tail[0]}", flush=True)
    return wall, cpu, proc.returncode


def main(argv: list[str] | None = None) -> int:  # noqa: D103
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", required=True, help="the older commit (any git rev)")
    ap.add_argument("--new", default=None,
                    help="a newer commit (default: this working tree as it is)")
    ap.add_argument("--rounds", type=int, default=2, help="old/new pairs (default 2)")
    ap.add_argument("--args", default="", help="pytest arguments for both sides")
    ap.add_argument("--old-args", default=None, help="pytest arguments, old side")
    ap.add_argument("--new-args", default=None, help="pytest arguments, new side")
    ns = ap.parse_args(argv)
    old_args = shlex.split(ns.args if ns.old_args is None else ns.old_args)
    new_args = shlex.split(ns.args if ns.new_args is None else ns.new_args)
    env = dict(os.environ)
    env.setdefault("RGP_ZOO_DATA", str(ROOT.parent / "shared" / "data"))
    with tempfile.TemporaryDirectory(prefix="rgp_timing_") as tmp:
        old = _worktree(ns.old, Path(tmp))
        new = ROOT if ns.new is None else _worktree(ns.new, Path(tmp))
        try:
            times: dict[str, list[tuple[float, float, int]]] = {"old": [], "new": []}
            for r in range(ns.rounds):
                for side, cwd, args in (("old", old, old_args), ("new", new, new_args)):
                    print(f"round {r + 1} {side}: pytest {shlex.join(args)}",
                          flush=True)
                    wall, cpu, rc = _run(cwd, args, env)
                    times[side].append((wall, cpu, rc))
                    print(f"    wall {wall:7.1f} s   cpu {cpu:7.1f} s   exit {rc}",
                          flush=True)
        finally:
            for path in {old, new} - {ROOT}:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove",
                                "--force", str(path)], check=False)
    med = {s: [statistics.median(t[i] for t in v) for i in (0, 1)]
           for s, v in times.items()}
    print(f"median wall: old {med['old'][0]:.1f} s, new {med['new'][0]:.1f} s, "
          f"ratio old/new {med['old'][0] / med['new'][0]:.2f}")
    print(f"median cpu:  old {med['old'][1]:.1f} s, new {med['new'][1]:.1f} s, "
          f"ratio old/new {med['old'][1] / med['new'][1]:.2f}")
    failed = [s for s, v in times.items() if any(rc != 0 for *_, rc in v)]
    if failed:
        print(f"pytest failed on the {' and '.join(failed)} side", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
