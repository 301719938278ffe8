"""Executors: where tasks run. Results are identical whatever the executor.

Every executor calls the same :func:`rgp_zoo.bench.tasks.execute_task` on the same
payload (data included, so workers need no files), and every task's seed comes from
its key, so only timings differ between executors. Records are written by the
parent process only (one writer, no shared file system needed for Dask).

* :class:`LocalExecutor` — in this process, one task at a time. The wall-clock
  limit is a ``SIGALRM`` (raises inside the task); a task stuck in native code that
  never returns to Python is caught by a watchdog that records it as failed and
  exits the process (code 124) — re-running resumes after it.
* :class:`ProcessExecutor` — ``jobs`` spawned worker processes. A task past its
  limit gets the same ``SIGALRM`` in its worker; if the worker does not answer
  within a grace period it is killed and replaced.
* :class:`DaskExecutor` — Dask distributed: a ``LocalCluster`` of ``jobs``
  single-threaded worker processes, or an existing scheduler (``--scheduler
  tcp://…``; unreachable → :class:`SchedulerUnreachableError` within
  ``connect_timeout``). A task processing longer than its limit is recorded as
  failed and its worker restarted.

``executor.run(payloads, on_done)`` calls ``on_done(payload, record, samples)`` in
the parent as each task finishes; when it returns False no new task is started.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from rgp_zoo.bench.errors import SchedulerUnreachableError

__all__ = ["DaskExecutor", "LocalExecutor", "ProcessExecutor", "make_executor"]

OnDone = Callable[[Any, dict, Any], bool]
#: seconds a task may overrun its limit before its worker is killed
#: (environment variable ``RGP_ZOO_BENCH_GRACE_S`` overrides it)
GRACE_S = 30.0


def _grace(value: float | None) -> float:
    if value is not None:
        return float(value)
    return float(os.environ.get("RGP_ZOO_BENCH_GRACE_S", GRACE_S))


HANG_EXIT_CODE = 124
#: seconds a spawned worker may take to import its libraries
STARTUP_TIMEOUT_S = 180.0


class LocalExecutor:
    """Run tasks one after another in this process."""

    name = "local"

    def __init__(self, grace_s: float | None = None) -> None:
        self.grace_s = _grace(grace_s)

    def run(self, payloads: list, on_done: OnDone) -> None:
        """Run every payload in order until ``on_done`` returns False."""
        from rgp_zoo.bench.tasks import execute_task, timeout_record

        for pl in payloads:
            t0 = time.perf_counter()

            def hung(pl=pl, t0=t0) -> None:
                rec = timeout_record(
                    pl,
                    time.perf_counter() - t0,
                    "stuck in native code; the process was stopped",
                )
                try:
                    on_done(pl, rec, None)
                finally:
                    sys.stderr.write(
                        f"\nrgp_zoo.bench: task {pl.task.key} did not return within "
                        f"{pl.timeout_s + self.grace_s:g} s; recorded as failed and "
                        "stopping. Re-run the same command to resume.\n"
                    )
                    sys.stderr.flush()
                    os._exit(HANG_EXIT_CODE)

            watchdog = threading.Timer(pl.timeout_s + self.grace_s, hung)
            watchdog.daemon = True
            watchdog.start()
            try:
                rec, samples = execute_task(pl)
            finally:
                watchdog.cancel()
            if not on_done(pl, rec, samples):
                return


def worker_thread_flags(threads: int) -> str:
    """``XLA_FLAGS`` options that hold XLA's CPU kernels to ``threads``.

    XLA's Eigen pool spans every core of the machine; ``jobs`` workers on
    ``jobs`` cores then run ``jobs²`` compute threads that preempt each other.
    XLA (jaxlib 0.10) has one switch for it: one thread switches the Eigen pool
    off (``--xla_cpu_multi_thread_eigen=false``); for more than one thread there
    is no count to set (an unknown ``XLA_FLAGS`` option aborts the process), so
    the flags are empty and only the BLAS variables apply.
    """
    return "--xla_cpu_multi_thread_eigen=false" if threads == 1 else ""


def _limit_threads(threads: int | None) -> None:
    """Set this (fresh) process's XLA and BLAS thread counts before JAX starts."""
    if not threads:
        return
    current = os.environ.get("XLA_FLAGS", "").split()
    names = {f.split("=", 1)[0] for f in current}
    extra = [f for f in worker_thread_flags(threads).split()
             if f.split("=", 1)[0] not in names]
    os.environ["XLA_FLAGS"] = " ".join(current + extra)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, str(threads))


def _worker_main(conn, threads: int | None = None) -> None:  # noqa: ANN001 - a Connection
    """Loop of a spawned worker: receive a payload, send back (record, samples).

    ``threads``: the worker's compute threads (:func:`_limit_threads`), set before
    JAX is imported; ``None`` leaves the inherited settings.
    """
    _limit_threads(threads)
    import jax  # noqa: F401 - pay the import before the first task's clock starts

    from rgp_zoo.bench.tasks import execute_task

    conn.send("ready")
    while True:
        try:
            payload = conn.recv()
        except (EOFError, OSError):
            return
        if payload is None:
            return
        conn.send(execute_task(payload))


class ProcessExecutor:
    """A pool of ``jobs`` spawned worker processes with per-task hard limits.

    ``threads`` (default 0: the inherited settings) holds each worker's XLA and
    BLAS thread pools to that many threads (1: XLA's Eigen pool off), so that
    ``jobs`` workers on ``jobs`` cores need not run ``jobs²`` compute threads.
    Measured on 2 cores (thesis-suite subset latent_v1 and fo_v1 on walk and
    run at a quarter of their steps, alternated, second round): one worker
    93.6 s, two workers 102.6 s inheriting the threads, 102.0 s with one thread
    each — neither the second worker nor the limit pays there, so both are
    options, not defaults. Results do not depend on it (only the order of
    floating-point reductions inside a kernel could, at rounding level).
    """

    name = "process"

    def __init__(
        self, jobs: int = 2, grace_s: float | None = None, threads: int | None = None
    ) -> None:
        self.jobs = max(1, int(jobs))
        self.grace_s = _grace(grace_s)
        self.threads = 0 if threads is None else int(threads)
        self._ctx = mp.get_context("spawn")

    def _spawn(self):  # noqa: ANN202
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(
            target=_worker_main, args=(child, self.threads or None), daemon=True
        )
        proc.start()
        child.close()
        return proc, parent

    @staticmethod
    def _ready(worker, timeout: float = STARTUP_TIMEOUT_S):  # noqa: ANN001, ANN205
        """Wait until a worker has imported its libraries (not part of any task)."""
        proc, conn = worker
        if conn.poll(timeout):
            try:
                if conn.recv() == "ready":
                    return worker
            except (EOFError, OSError):
                pass
        proc.kill()
        raise RuntimeError(
            f"a process-pool worker did not start within {timeout:g} s "
            f"(exit code {proc.exitcode})"
        )

    def _start(self):  # noqa: ANN202
        return self._ready(self._spawn())

    def run(self, payloads: list, on_done: OnDone) -> None:
        """Run the payloads on the pool until done or ``on_done`` returns False."""
        from multiprocessing.connection import wait

        from rgp_zoo.bench.tasks import timeout_record

        queue = list(payloads)
        spawned = [self._spawn() for _ in range(min(self.jobs, len(queue)))]
        workers = [self._ready(w) for w in spawned]
        busy: dict[int, tuple[Any, float]] = {}  # worker index -> (payload, start)
        accepting = True
        try:
            while True:
                for i, (_, conn) in enumerate(workers):
                    if i not in busy and queue and accepting:
                        pl = queue.pop(0)
                        conn.send(pl)
                        busy[i] = (pl, time.monotonic())
                if not busy:
                    return
                now = time.monotonic()
                deadline = min(
                    st + pl.timeout_s + self.grace_s for pl, st in busy.values()
                )
                ready = wait(
                    [workers[i][1] for i in busy], timeout=max(0.05, deadline - now)
                )
                for i in list(busy):
                    proc, conn = workers[i]
                    pl, st = busy[i]
                    if conn in ready:
                        try:
                            rec, samples = conn.recv()
                        except (EOFError, OSError):
                            rec = timeout_record(
                                pl, time.monotonic() - st, "worker died"
                            )
                            rec["error"] = (
                                f"worker process died (exit code "
                                f"{proc.exitcode}) while running the task"
                            )
                            samples = None
                            workers[i] = self._restart(proc)
                        del busy[i]
                        accepting = on_done(pl, rec, samples) and accepting
                    elif time.monotonic() > st + pl.timeout_s + self.grace_s:
                        rec = timeout_record(pl, time.monotonic() - st, "worker killed")
                        workers[i] = self._restart(proc)
                        del busy[i]
                        accepting = on_done(pl, rec, None) and accepting
        finally:
            for _proc, conn in workers:
                try:
                    conn.send(None)
                except (OSError, ValueError):
                    pass
            for proc, _ in workers:
                proc.join(timeout=5)
                if proc.is_alive():
                    proc.kill()
                    proc.join(timeout=5)

    def _restart(self, proc):  # noqa: ANN001, ANN202
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=10)
        return self._start()


class DaskExecutor:
    """Dask distributed: a fresh ``LocalCluster`` or an existing scheduler.

    Args:
        jobs: workers of the ``LocalCluster`` (ignored with ``scheduler``).
        scheduler: ``tcp://host:port`` of a running scheduler.
        connect_timeout: seconds to wait for the scheduler before failing.

    Raises:
        SchedulerUnreachableError: on :meth:`run` when ``scheduler`` cannot be
            reached within ``connect_timeout``.
        ImportError: dask[distributed] is not installed (says how to install it).
    """

    name = "dask"

    def __init__(
        self,
        jobs: int = 2,
        scheduler: str | None = None,
        connect_timeout: float = 10.0,
        grace_s: float | None = None,
    ) -> None:
        try:
            import distributed  # noqa: F401
        except ImportError as exc:
            raise ImportError(
                "--executor dask needs dask[distributed]: pip install 'rgp_zoo[dask]'"
            ) from exc
        self.jobs = max(1, int(jobs))
        self.scheduler = scheduler
        self.connect_timeout = float(connect_timeout)
        self.grace_s = _grace(grace_s)

    def connect(self):  # noqa: ANN201 - (client, cluster or None)
        """Connect to the scheduler (or start a LocalCluster)."""
        import logging

        from distributed import Client, LocalCluster

        if self.scheduler:
            try:
                client = _client_with_deadline(self.scheduler, self.connect_timeout)
            except (OSError, TimeoutError) as exc:
                raise SchedulerUnreachableError(
                    f"cannot reach the Dask scheduler at {self.scheduler!r} within "
                    f"{self.connect_timeout:g} s ({type(exc).__name__}: {exc}). "
                    "Start one (`dask scheduler` and `dask worker ADDRESS`), check "
                    "the address, or use --executor dask without --scheduler for a "
                    "local cluster."
                ) from None
            return client, None
        cluster = LocalCluster(
            n_workers=self.jobs,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        return Client(cluster), cluster

    def run(self, payloads: list, on_done: OnDone) -> None:
        """Submit the payloads; call ``on_done`` as they complete."""
        from distributed import wait

        from rgp_zoo.bench.tasks import execute_task, timeout_record

        client, cluster = self.connect()
        try:
            futures = {}
            for pl in payloads:
                fut = client.submit(
                    execute_task,
                    pl,
                    pure=False,
                    key=f"rgp-{pl.task.key}-{pl.task_hash}".replace("/", "-"),
                )
                futures[fut.key] = (fut, pl)
            started: dict[str, float] = {}
            accepting = True
            while futures:
                try:
                    done, _ = wait(
                        [f for f, _ in futures.values()],
                        timeout=1.0,
                        return_when="FIRST_COMPLETED",
                    )
                except TimeoutError:  # nothing finished within the poll interval
                    done = set()
                for fut in done:
                    _, pl = futures.pop(fut.key)
                    try:
                        rec, samples = fut.result()
                    except Exception as exc:  # noqa: BLE001 - worker lost etc.
                        rec = timeout_record(pl, 0.0, "dask")
                        rec["error"] = f"dask task failed: {type(exc).__name__}: {exc}"
                        samples = None
                    accepting = on_done(pl, rec, samples) and accepting
                if not accepting:
                    for f, _ in futures.values():
                        f.cancel()
                    return
                now = time.monotonic()
                processing = client.processing()
                for worker, keys in processing.items():
                    for k in keys:
                        started.setdefault(k, now)
                        if k in futures:
                            fut, pl = futures[k]
                            if now - started[k] > pl.timeout_s + self.grace_s:
                                futures.pop(k)
                                fut.cancel()
                                client.restart_workers([worker])
                                accepting = (
                                    on_done(
                                        pl,
                                        timeout_record(
                                            pl,
                                            now - started[k],
                                            "dask worker restarted",
                                        ),
                                        None,
                                    )
                                    and accepting
                                )
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def _client_with_deadline(address: str, timeout: float):  # noqa: ANN202
    """``Client(address)`` that gives up after ``timeout`` seconds, whatever happens."""
    from distributed import Client

    box: dict[str, Any] = {}

    def connect() -> None:
        try:
            box["client"] = Client(address, timeout=timeout, set_as_default=False)
        except BaseException as exc:  # noqa: BLE001 - re-raised below
            box["error"] = exc

    th = threading.Thread(target=connect, daemon=True)
    th.start()
    th.join(timeout + 5.0)
    if "client" in box:
        return box["client"]
    err = box.get("error")
    if err is None:
        raise TimeoutError(f"no answer within {timeout:g} s")
    if isinstance(err, OSError | TimeoutError):
        raise err
    raise OSError(str(err))


def make_executor(
    kind: str,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    connect_timeout: float = 10.0,
    threads: int | None = None,
):  # noqa: ANN201
    """Build the executor a CLI ``--executor`` names.

    ``threads``: the process workers' compute threads (:class:`ProcessExecutor`).
    """
    if scheduler and kind != "dask":
        kind = "dask"
    if kind == "local":
        return LocalExecutor()
    if kind == "process":
        return ProcessExecutor(jobs, threads=threads)
    if kind == "dask":
        return DaskExecutor(jobs, scheduler, connect_timeout)
    raise ValueError(f"unknown executor {kind!r}; valid: local, process, dask")
