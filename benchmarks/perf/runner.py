"""One worker of ``perf_svi.py`` in a subprocess with a wall-clock limit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from perf.settings import ROOT, SCRIPT


def run_worker(kind: str, task: dict, timeout: float, env: dict | None = None) -> dict:
    """Run one worker in a subprocess with a wall-clock limit."""
    cmd = [
        sys.executable,
        str(SCRIPT),
        "--worker",
        kind,
        json.dumps(task),
    ]
    full_env = dict(os.environ, **(env or {}))
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, env=full_env, cwd=ROOT
        )
    except subprocess.TimeoutExpired as e:
        return {
            "status": "timeout",
            "wall_s": time.perf_counter() - t0,
            "timeout_s": timeout,
            "stderr_tail": (e.stderr or b"")[-2000:].decode(errors="replace")
            if isinstance(e.stderr, bytes)
            else str(e.stderr or "")[-2000:],
        }
    sys.stderr.write(proc.stderr[-4000:] if proc.returncode else "")
    if proc.returncode != 0:
        return {
            "status": "failed",
            "returncode": proc.returncode,
            "wall_s": time.perf_counter() - t0,
            "stderr_tail": proc.stderr[-2000:],
        }
    last = proc.stdout.strip().splitlines()[-1]
    return {
        "status": "ok",
        "wall_s": time.perf_counter() - t0,
        "result": json.loads(last),
        "threads": task.get("_threads"),
    }


def run_steps_worker(task: dict, env: dict, timeout: float) -> dict:
    cmd = [
        sys.executable,
        str(SCRIPT),
        "--worker",
        "steps",
        json.dumps(task),
    ]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT
        )
    except subprocess.TimeoutExpired:
        return {"status": "timeout (killed)", "wall_s": time.perf_counter() - t0}
    if proc.returncode != 0:
        return {
            "status": "failed",
            "wall_s": time.perf_counter() - t0,
            "stderr_tail": proc.stderr[-1500:],
        }
    return {
        "status": "ok",
        "wall_s": time.perf_counter() - t0,
        "result": json.loads(proc.stdout.strip().splitlines()[-1]),
    }


def gemm_rate() -> float | None:
    """Median f64 GFLOP/s of a 1024^3 product now (a :func:`work_ceiling` worker)."""
    r = run_worker("ceiling", {"precision": "f64"}, 300).get("result")
    return r["1024^3"]["median_gflops"] if isinstance(r, dict) else None


def failure_line(part: str, record: dict) -> str:
    """The console line of a worker run that did not succeed (its stderr's tail)."""
    return f"\n{part}: {record['status']}: {record.get('stderr_tail', '')[-800:]}"
