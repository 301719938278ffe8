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
    python benchmarks/test_timing.py --old 201398b --rounds 1 --slowest 25 \\
        --json benchmarks/results/test_timing.json    # for docs/performance.md

``--json`` adds the measurement (commits, arguments, every run's wall and CPU
time and exit status, the load average before and after, and with ``--slowest N``
the new side's N slowest tests of its last run, setup and teardown included) to
a JSON list, replacing an earlier entry with the same arguments; the *Test
suite* section of ``docs/performance.md`` is rendered from it
(``python benchmarks/perf_doc.py``). The new side's XLA program cache
(``.jax_cache/tests``, tests/conftest.py) is used as the checkout holds it: the
script prints how many programs it held before the first run.

Not collected by the test suite (``testpaths = ["tests"]``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rgp_zoo.bench.provenance import git_commit

ROOT = Path(__file__).resolve().parents[1]


def _worktree(commit: str, parent: Path) -> Path:
    path = parent / commit.replace("/", "_")
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), commit],
        check=True, capture_output=True, text=True,
    )
    return path


def _run(cwd: Path, args: list[str], env: dict[str, str],
         junit: Path | None = None) -> tuple[float, float, int]:
    """(wall s, CPU s of the children, exit status) of one ``python -m pytest``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    report = ([f"--junitxml={junit}", "-o", "junit_duration_report=total"]
              if junit else [])
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
         *report, *args],
        cwd=cwd, env=env, capture_output=True, text=True, check=False,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    tail = proc.stdout.strip().splitlines()[-1:] or ["(no output)"]
    print(f"    {tail[0]}", flush=True)
    return wall, cpu, proc.returncode


def slowest_tests(junit: Path, n: int) -> list[dict[str, object]]:
    """The ``n`` longest tests of a JUnit report: node id and seconds (setup,
    call and teardown)."""
    import xml.etree.ElementTree as ET

    rows = []
    for case in ET.parse(junit).iter("testcase"):
        path = case.get("classname", "").replace(".", "/") + ".py"
        rows.append({"test": f"{path}::{case.get('name')}",
                     "seconds": round(float(case.get("time", 0.0)), 2)})
    return sorted(rows, key=lambda r: -r["seconds"])[:n]


def _cached_programs(checkout: Path) -> int:
    folder = checkout / ".jax_cache" / "tests"
    return sum(1 for p in folder.glob("*-cache")) if folder.is_dir() else 0


def _commit(path: Path) -> str:
    """The checkout's commit (12 digits), ``+dirty`` as the harness records it."""
    commit = git_commit(path)
    return commit[:12] + commit[40:]


def write_record(path: Path, record: dict) -> None:
    """Add ``record`` to the JSON list at ``path`` (replacing one with the same
    arguments), written atomically."""
    entries = json.loads(path.read_text()) if path.exists() else []
    entries = [e for e in entries if (e["old_args"], e["new_args"])
               != (record["old_args"], record["new_args"])] + [record]
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(entries, indent=1) + "\n")
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:  # noqa: D103
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", required=True, help="the older commit (any git rev)")
    ap.add_argument("--new", default=None,
                    help="a newer commit (default: this working tree as it is)")
    ap.add_argument("--rounds", type=int, default=2, help="old/new pairs (default 2)")
    ap.add_argument("--args", default="", help="pytest arguments for both sides")
    ap.add_argument("--old-args", default=None, help="pytest arguments, old side")
    ap.add_argument("--new-args", default=None, help="pytest arguments, new side")
    ap.add_argument("--json", type=Path, default=None,
                    help="add the measurement to this JSON list")
    ap.add_argument("--slowest", type=int, default=0,
                    help="record the new side's N slowest tests (last run)")
    ns = ap.parse_args(argv)
    old_args = shlex.split(ns.args if ns.old_args is None else ns.old_args)
    new_args = shlex.split(ns.args if ns.new_args is None else ns.new_args)
    env = dict(os.environ)
    env.setdefault("RGP_ZOO_DATA", str(ROOT.parent / "shared" / "data"))
    with tempfile.TemporaryDirectory(prefix="rgp_timing_") as tmp:
        old = _worktree(ns.old, Path(tmp))
        new = ROOT if ns.new is None else _worktree(ns.new, Path(tmp))
        junit = Path(tmp) / "new.xml" if ns.slowest else None
        commits = {"old": _commit(old), "new": _commit(new)}
        cached = _cached_programs(new)
        print(f"old {commits['old']}, new {commits['new']}; the new side's cache "
              f"holds {cached} programs", flush=True)
        load_before = os.getloadavg()
        try:
            times: dict[str, list[tuple[float, float, int]]] = {"old": [], "new": []}
            for r in range(ns.rounds):
                for side, cwd, args in (("old", old, old_args), ("new", new, new_args)):
                    print(f"round {r + 1} {side}: pytest {shlex.join(args)}",
                          flush=True)
                    wall, cpu, rc = _run(cwd, args, env,
                                         junit if side == "new" else None)
                    times[side].append((wall, cpu, rc))
                    print(f"    wall {wall:7.1f} s   cpu {cpu:7.1f} s   exit {rc}",
                          flush=True)
            slowest = slowest_tests(junit, ns.slowest) if junit else []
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
    if ns.json is not None:
        write_record(ns.json, {
            "created": datetime.datetime.now(datetime.UTC).strftime(
                "%Y-%m-%d %H:%M UTC"),
            "command": "python benchmarks/test_timing.py "
            + shlex.join(argv or sys.argv[1:]),
            "old": commits["old"], "new": commits["new"],
            "old_args": shlex.join(old_args), "new_args": shlex.join(new_args),
            "cached_programs_before": cached, "cpu_count": os.cpu_count(),
            "load_before": [round(x, 2) for x in load_before],
            "load_after": [round(x, 2) for x in os.getloadavg()],
            "runs": {s: [{"wall_s": round(w, 1), "cpu_s": round(c, 1), "exit": rc}
                         for w, c, rc in v] for s, v in times.items()},
            "median_wall_s": {s: round(m[0], 1) for s, m in med.items()},
            "median_cpu_s": {s: round(m[1], 1) for s, m in med.items()},
            "slowest": slowest,
        })
    if failed:
        print(f"pytest failed on the {' and '.join(failed)} side", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
