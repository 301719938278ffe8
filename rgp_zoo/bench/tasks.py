"""One task: its key and seed, its payload, its record, and running it.

A task is one (preset, dataset, seed index). Its PRNG seed is a stable hash of its
key (:func:`task_seed`), so it does not depend on the order, the executor, or which
other tasks run. :func:`execute_task` runs the protocol for one task and always
returns a record (it never raises for a task's own failure); every executor of
:mod:`rgp_zoo.bench.executors` calls it, and :func:`rgp_zoo.bench.runner.run_suite`
builds the payloads and stores the records.
"""

from __future__ import annotations

import hashlib
import math
import signal
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any

import numpy as np

from rgp_zoo.bench.errors import TaskTimeoutError
from rgp_zoo.bench.presets import Preset
from rgp_zoo.bench.protocol import PROTOCOL_VERSION
from rgp_zoo.bench.spec import Registries
from rgp_zoo.bench.store import FORMAT_VERSION

__all__ = [
    "Task",
    "TaskPayload",
    "base_record",
    "data_fingerprint",
    "execute_task",
    "task_seed",
    "timeout_record",
]


def task_seed(preset: str, dataset: str, seed_index: int) -> int:
    """A stable 31-bit seed from the task key (SHA-256, not Python's ``hash``)."""
    key = f"{preset}/{dataset}/{seed_index}".encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:4], "big") & 0x7FFFFFFF


@dataclass(frozen=True)
class Task:
    """One (preset, dataset, seed index)."""

    preset: str
    dataset: str
    seed_index: int

    @property
    def key(self) -> str:
        """``preset/dataset/seed<i>``."""
        return f"{self.preset}/{self.dataset}/seed{self.seed_index}"

    @property
    def seed(self) -> int:
        """The task's PRNG seed."""
        return task_seed(self.preset, self.dataset, self.seed_index)


def data_fingerprint(dataset: Any) -> str:
    """Hash of a dataset's arrays (a regenerated or edited dataset recomputes)."""
    h = hashlib.sha256()
    for split in (dataset.train, dataset.test):
        for s in split:
            h.update(s.name.encode())
            h.update(np.ascontiguousarray(s.y).tobytes())
            if s.u is not None:
                h.update(np.ascontiguousarray(s.u).tobytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class TaskPayload:
    """Everything a worker needs to run one task (picklable)."""

    task: Task
    task_hash: str
    config_hash: str
    preset: Preset
    train: Any
    test: Any
    registries: Registries
    num_paths: int
    horizon: int | None
    levels: tuple[float, ...]
    budget: Any
    timeout_s: float
    x64: bool = True
    svi_progress: bool = False
    commit: str = ""
    skeleton: Any = None
    restarts: int = 1
    restart_pooling: str = "best"
    k_step: int | None = None
    calibration: Any = None


def _error_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".strip()
    return text.splitlines()[0] if "\n" not in text[:500] else text[:500]


class _SoftTimeout:
    """SIGALRM-based limit (main thread only; elsewhere the executor enforces it)."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self.active = (
            hasattr(signal, "SIGALRM")
            and threading.current_thread() is threading.main_thread()
        )

    def _raise(self, signum, frame) -> None:  # noqa: ANN001
        raise TaskTimeoutError(
            f"task exceeded its wall-clock limit of {self.seconds:g} s"
        )

    def __enter__(self) -> _SoftTimeout:
        if self.active:
            self._old = signal.signal(signal.SIGALRM, self._raise)
            signal.setitimer(signal.ITIMER_REAL, self.seconds)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old)


def base_record(payload: TaskPayload) -> dict[str, Any]:
    """The identifying part of a task's record."""
    t = payload.task
    rec: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "key": {"preset": t.preset, "dataset": t.dataset, "seed": t.seed_index},
        "task_seed": t.seed,
        "task_hash": payload.task_hash,
        "config_hash": payload.config_hash,
        "architecture": payload.preset.architecture,
        "seed_length": payload.preset.protocol.seed_length,
        "protocol_version": PROTOCOL_VERSION,
        "levels": list(payload.levels),
        "commit": payload.commit,
        "timeout_s": payload.timeout_s,
        "status": "failed",
        "error": "",
        "traceback": "",
        "fit_seconds": None,
        "compile_seconds": None,
        "predict_seconds": None,
        "wall_seconds": None,
        "elbo_trace": [],
        "metrics": {},
        "per_step": {},
        "per_sequence": {},
        "deterministic": False,
    }
    if payload.restart_pooling != "best":  # only then: old records keep their keys
        rec["restart_pooling"] = payload.restart_pooling
    return rec


def timeout_record(payload: TaskPayload, seconds: float, how: str) -> dict[str, Any]:
    """A ``failed`` record for a task that ran past its limit."""
    rec = base_record(payload)
    rec["error"] = (
        f"TaskTimeoutError: exceeded the wall-clock limit of "
        f"{payload.timeout_s:g} s ({how})"
    )
    rec["wall_seconds"] = seconds
    rec["finished_at"] = time.time()
    return rec


def execute_task(payload: TaskPayload) -> tuple[dict[str, Any], dict | None]:
    """Run one task; return ``(record, samples)`` — never raises for the task's failure.

    ``samples`` maps test-sequence name → (paths, truth) in original units, or is
    ``None`` when the task did not finish.
    """
    if payload.x64:
        import rgp_zoo

        rgp_zoo.enable_x64()
    from rgp_zoo.bench.protocol import evaluate

    rec = base_record(payload)
    t0 = time.perf_counter()
    samples = None
    try:
        with _SoftTimeout(payload.timeout_s):
            arch = payload.registries.get_architecture(payload.preset.architecture)
            train_config = payload.preset.train_config(
                payload.budget, progress=payload.svi_progress
            )
            res = evaluate(
                arch,
                payload.preset,
                payload.train,
                payload.test,
                train_config=train_config,
                seed=payload.task.seed,
                num_paths=payload.num_paths,
                horizon=payload.horizon,
                levels=payload.levels,
                skeleton=payload.skeleton,
                restarts=payload.restarts,
                restart_pooling=payload.restart_pooling,
                k_step=payload.k_step,
                calibration=payload.calibration,
            )
        if payload.calibration is not None:  # only then: old records keep their keys
            rec.update(
                calibration=res.calibration,
                calibration_seconds=res.calibration_seconds,
            )
        rec.update(
            metrics=res.metrics,
            per_step=res.per_step,
            per_sequence=res.per_sequence,
            elbo_trace=res.elbo_trace,
            fit_seconds=res.fit_seconds,
            compile_seconds=res.compile_seconds,
            predict_seconds=res.predict_seconds,
            deterministic=res.deterministic,
        )
        if math.isfinite(res.metrics.get("mse", math.nan)):
            rec["status"] = "ok"
        else:
            rec["status"] = "diverged"
            rec["error"] = "non-finite forecast: the headline MSE is not finite"
        samples = res.samples
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 - every failure becomes a record
        diverged = any(
            c.__name__.endswith("DivergenceError") for c in type(exc).__mro__
        )
        rec["status"] = "diverged" if diverged else "failed"
        rec["error"] = _error_line(exc)
        rec["traceback"] = traceback.format_exc(limit=20)
    rec["wall_seconds"] = time.perf_counter() - t0
    rec["finished_at"] = time.time()
    return rec, samples
