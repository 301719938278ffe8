"""Tasks, their records, and a sweep over a suite.

A task is one (preset, dataset, seed index). Its PRNG seed is a stable hash of its
key (:func:`task_seed`), so it does not depend on the order, the executor, or which
other tasks run. :func:`execute_task` runs the protocol for one task and always
returns a record (it never raises for a task's own failure; the task's own code
is :mod:`rgp_zoo.bench.tasks`):

* ``status``: ``ok``; ``diverged`` (the fit raised a ``DivergenceError`` or the
  forecast is non-finite); ``failed`` (any other exception, or the wall-clock limit);
* ``error`` (one line) and ``traceback``;
* ``fit_seconds``, ``compile_seconds``, ``predict_seconds``, ``wall_seconds``
  (and ``calibration_seconds`` with ``calibration``, the recalibration fit's
  wall time, :mod:`rgp_zoo.bench.calibration`);
* ``elbo_trace``, ``metrics`` (overall), ``per_step`` (per horizon step),
  ``per_sequence``; ``task_hash`` (what the result depends on) and provenance.

Failures are recorded, never retried with another seed. :func:`run_suite` skips a
task whose stored record has the same ``task_hash`` (so a changed preset, budget,
evaluation setting, dataset or scoring protocol —
:data:`rgp_zoo.bench.protocol.PROTOCOL_VERSION` — recomputes exactly the affected
tasks), runs the
rest on an executor, stores each record as it arrives and assembles
``results.nc``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rgp_zoo.bench.presets import canonical_hash
from rgp_zoo.bench.protocol import PROTOCOL_VERSION
from rgp_zoo.bench.spec import Registries, SuitePlan
from rgp_zoo.bench.store import FORMAT_VERSION, ResultStore, assemble, write_results
from rgp_zoo.bench.tasks import (
    Task,
    TaskPayload,
    data_fingerprint,
    execute_task,
    task_seed,
)

__all__ = [
    "RunSummary",
    "Task",
    "TaskPayload",
    "data_fingerprint",
    "execute_task",
    "run_suite",
    "task_seed",
]


@dataclass
class RunSummary:
    """What a sweep did.

    Attributes:
        ran: records computed now.
        reused: records found in the store with a matching hash.
        skipped: incompatible (preset, dataset, reason) pairs.
        results_path: the assembled ``results.nc``.
        stopped_early: the sweep stopped at the first failure (no ``keep_going``).
    """

    ran: list[dict] = field(default_factory=list)
    reused: list[dict] = field(default_factory=list)
    skipped: list[tuple[str, str, str]] = field(default_factory=list)
    results_path: Path | None = None
    stopped_early: bool = False

    @property
    def failures(self) -> list[dict]:
        """Records (new or stored) whose status is not ``ok``."""
        return [r for r in self.ran + self.reused if r["status"] != "ok"]


def _status_line(rec: dict) -> str:
    k = rec["key"]
    name = f"{k['preset']}/{k['dataset']}/seed{k['seed']}"
    if rec["status"] != "ok":
        return f"[{rec['status']}] {name}: {rec['error']}"
    m = rec["metrics"]
    parts = [f"mse={m.get('mse', math.nan):.4g}"]
    for key in ("nlpd", "crps"):
        v = m.get(key, math.nan)
        if v is not None and math.isfinite(v):
            parts.append(f"{key}={v:.4g}")
    parts.append(f"fit {rec.get('fit_seconds') or 0:.1f}s")
    return f"[ok] {name}: " + " ".join(parts)


def _summary(samples: dict, rec: dict, context: dict, say: Callable[[str], None]):  # noqa: ANN202
    """A task's forecast summary; a failure here never fails the task."""
    from rgp_zoo.bench.summary import summary_from_samples

    try:
        return summary_from_samples(samples, rec, context)
    except Exception as exc:  # noqa: BLE001 - plots are optional, scores are not
        k = rec["key"]
        say(
            f"[warning] {k['preset']}/{k['dataset']}/seed{k['seed']}: no forecast "
            f"summary ({type(exc).__name__}: {exc})"
        )
        return None


def _backfill_summaries(
    store: ResultStore,
    records: dict[tuple[str, str, int], dict],
    contexts: dict[str, dict],
    say: Callable[[str], None],
) -> None:
    """Summaries for finished seed-0 tasks that have samples but none (older runs)."""
    from rgp_zoo.bench.summary import read_samples

    for (p, d, s), rec in records.items():
        if rec.get("status") != "ok" or d not in contexts or s != 0:
            continue
        if store.summary_path(p, d, s).exists():
            continue
        src = store.samples_path(p, d, s)
        if not src.exists():
            continue
        try:
            samples = read_samples(src)
        except Exception:  # noqa: BLE001 - an unreadable sample file: no plot
            continue
        summary = _summary(samples, rec, contexts[d], say)
        if summary is not None:  # the record is re-sealed with the summary's hash
            records[p, d, s] = store.attach_summary(rec, summary)


def _timed_out_under_shorter_limit(rec: dict, timeout_s: float) -> bool:
    """A stored task that failed at its wall-clock limit, shorter than the new one."""
    limit = rec.get("timeout_s")
    return (
        rec.get("status") == "failed"
        and str(rec.get("error", "")).startswith("TaskTimeoutError")
        and isinstance(limit, int | float)
        and timeout_s > limit
    )


def _merge_stored(
    store: ResultStore,
    payloads: list[TaskPayload],
    records: dict[tuple[str, str, int], dict],
) -> None:
    """Add the intact records on disk that match a payload but are not in ``records``.

    ``results.nc`` then reflects the folder, not only what this run saw at its
    start (e.g. tasks another writer stored meanwhile).
    """
    for pl in payloads:
        t = pl.task
        key = (t.preset, t.dataset, t.seed_index)
        if key in records:
            continue
        rec = store.load(*key)
        if rec is not None and rec.get("task_hash") == pl.task_hash:
            records[key] = rec


def build_payloads(
    plan: SuitePlan,
    *,
    registries: Registries,
    x64: bool,
    svi_progress: bool,
    commit: str,
) -> list[TaskPayload]:
    """One payload per task of the plan's runnable pairs."""
    suite = plan.suite
    fingerprints = {d: data_fingerprint(ds) for d, ds in plan.datasets.items()}
    out = []
    for p, d in plan.pairs:
        preset = plan.pair_presets.get((p, d), plan.presets[p])
        config_hash = plan.pair_hashes.get((p, d), plan.config_hashes[p])
        for s in range(suite.seeds_for(p)):
            task = Task(p, d, s)
            h = canonical_hash(
                {
                    "config_hash": config_hash,
                    "dataset": d,
                    "data": fingerprints[d],
                    "seed_index": s,
                    "task_seed": task.seed,
                    "evaluation": suite.evaluation(),
                    "format": FORMAT_VERSION,
                    "protocol": PROTOCOL_VERSION,
                }
            )
            out.append(
                TaskPayload(
                    task=task,
                    task_hash=h,
                    config_hash=config_hash,
                    preset=preset,
                    train=plan.datasets[d].train,
                    test=plan.datasets[d].test,
                    registries=registries,
                    num_paths=suite.num_paths,
                    horizon=suite.horizon,
                    levels=suite.levels,
                    budget=suite.budget,
                    timeout_s=suite.task_timeout_s,
                    x64=x64,
                    svi_progress=svi_progress,
                    commit=commit,
                    skeleton=getattr(plan.datasets[d], "skeleton", None),
                    restarts=suite.restarts,
                    restart_pooling=suite.restart_pooling,
                    k_step=suite.k_step,
                    calibration=suite.calibration_settings,
                )
            )
    return out


def run_suite(
    plan: SuitePlan,
    out: str | Path,
    *,
    executor: Any = None,
    registries: Registries | None = None,
    keep_going: bool = False,
    retry_failed: bool = False,
    x64: bool = True,
    progress: bool = True,
    svi_progress: bool = False,
    timeout_override: float | None = None,
    provenance: dict[str, Any] | None = None,
    echo: Callable[[str], None] | None = None,
    only: str | None = None,
    command: str | None = None,
    allow_dirty: bool = False,
) -> RunSummary:
    """Run (or resume) every task of ``plan`` into the results folder ``out``.

    ``results.nc`` always covers the whole suite: with ``only`` (a glob over
    ``preset/dataset``, the preset or the dataset, as ``--only``) just the matching
    unfinished tasks run, the other finished ones are reused and the rest are
    ``missing`` — so a long suite can be filled in pass by pass. ``results.nc`` is
    built from every intact record on disk whose hash matches the plan, not only
    this run's. The folder is locked for the run (one run per folder); a stored
    record that fails its integrity checks is re-run, and so is a task that
    failed at its wall-clock limit when the limit is now longer.

    Args:
        plan: from :func:`rgp_zoo.bench.spec.check_suite` (problems raise here).
        out: the results folder.
        executor: an executor from :mod:`rgp_zoo.bench.executors` (default local).
        registries: passed to workers (must match the plan's).
        keep_going: run every task even after a failure (otherwise no new task
            starts after the first failure).
        retry_failed: re-run stored ``failed``/``diverged`` tasks (same seed).
        x64: enable float64 in the workers.
        progress: show the task bar.
        svi_progress: ask architectures for their per-task SVI bar.
        timeout_override: replace the suite's per-task limit.
        provenance: attrs for ``results.nc`` (default: collected here).
        echo: where status lines go (default: the bar's ``write``).
        only: restrict which tasks run (see above).
        command: the command line stored in each new record and the lock file
            (default: the ``command`` of ``provenance``, else from ``sys.argv``).
        allow_dirty: write under ``benchmarks/results/`` from a dirty tree.

    Returns:
        The :class:`RunSummary`.

    Raises:
        SpecError: ``only`` matches no pair of the suite.
        DirtyTreeError: ``out`` holds committed results and the tree is dirty.
        ResultsLockedError: another run holds ``out``.
    """
    from rgp_zoo.bench import executors as ex
    from rgp_zoo.bench.provenance import check_clean_output, command_line, git_commit

    plan.raise_for_problems()
    registries = registries or Registries()
    plan = _with_timeout(plan, timeout_override)
    run_command = command or (provenance or {}).get("command") or command_line()
    selected = set(plan.suite.restrict(only).pairs()) if only else None
    check_clean_output(out, allow_dirty=allow_dirty)
    executor = executor or ex.LocalExecutor()
    commit = git_commit()
    payloads = build_payloads(
        plan, registries=registries, x64=x64, svi_progress=svi_progress, commit=commit
    )
    store = ResultStore(out, plan.suite.name, command=run_command)
    sweep = _Sweep(plan, store, payloads, run_command, commit, provenance, out)
    with store:  # the folder's lock, held until the results are written
        return sweep.run(executor, selected, retry_failed, keep_going, progress, echo)


@dataclass
class _Sweep:
    """One run of :func:`run_suite` over an opened (locked) store."""

    plan: SuitePlan
    store: ResultStore
    payloads: list[TaskPayload]
    run_command: str
    commit: str
    provenance: dict[str, Any] | None
    out: str | Path

    def run(
        self,
        executor: Any,
        selected: set[tuple[str, str]] | None,
        retry_failed: bool,
        keep_going: bool,
        progress: bool,
        echo: Callable[[str], None] | None,
    ) -> RunSummary:
        """Reuse what is stored, run the rest, and write ``results.nc``."""
        from rgp_zoo.bench.summary import summary_context

        plan, store = self.plan, self.store
        summary = RunSummary(skipped=list(plan.skipped))
        records, pending, longer = _split_stored(
            store, self.payloads, summary, retry_failed
        )
        if selected is not None:
            pending = [
                pl for pl in pending if (pl.task.preset, pl.task.dataset) in selected
            ]

        bar, say = _progress_bar(plan.suite.name, len(pending), progress, echo)
        _announce(say, plan, store, longer, summary.reused, self.out)
        contexts = {d: summary_context(ds) for d, ds in plan.datasets.items()}
        on_done = _OnDone(
            store=store,
            records=records,
            summary=summary,
            contexts=contexts,
            say=say,
            bar=bar,
            run_command=self.run_command,
            commit=self.commit,
            keep_going=keep_going,
        )
        try:
            if pending:
                executor.run(pending, on_done)
        finally:
            bar.close()
            _merge_stored(store, self.payloads, records)
            _backfill_summaries(store, records, contexts, say)
            summary.stopped_early = on_done.stop and len(summary.ran) < len(pending)
            attrs = _results_attrs(plan, self.provenance, self.run_command, self.commit)
            summary.results_path = _write_suite_results(store, plan, records, attrs)
        return summary


def _with_timeout(plan: SuitePlan, timeout_override: float | None) -> SuitePlan:
    """``plan`` with its suite's per-task limit replaced (unchanged for ``None``)."""
    if timeout_override is None:
        return plan
    suite = dataclasses.replace(plan.suite, task_timeout_s=float(timeout_override))
    return dataclasses.replace(plan, suite=suite)


@dataclass
class _OnDone:
    """The executor's callback: stores each finished task as it arrives.

    Calling it returns whether new tasks may still start (False after the first
    failure without ``keep_going``); ``stop`` records that.
    """

    store: ResultStore
    records: dict[tuple[str, str, int], dict]
    summary: RunSummary
    contexts: dict[str, dict]
    say: Callable[[str], None]
    bar: Any
    run_command: str
    commit: str
    keep_going: bool
    stop: bool = False

    def __call__(self, payload: TaskPayload, rec: dict, samples: dict | None) -> bool:
        """Stamp, summarise, store and report one record; False to stop."""
        t = payload.task
        rec.update(command=self.run_command, dirty=self.commit.endswith("+dirty"))
        forecast = None
        if samples and rec["status"] == "ok" and t.seed_index == 0:
            forecast = _summary(samples, rec, self.contexts[t.dataset], self.say)
        self.store.write(rec, samples, forecast)
        self.records[(t.preset, t.dataset, t.seed_index)] = rec
        self.summary.ran.append(rec)
        self.say(_status_line(rec))
        self.bar.update(1)
        if rec["status"] != "ok" and not self.keep_going:
            self.stop = True
        return not self.stop


def _progress_bar(
    name: str, n: int, progress: bool, echo: Callable[[str], None] | None
) -> tuple[Any, Callable[[str], None]]:
    """The task bar (off without tasks or ``progress``) and where lines go."""
    from tqdm.auto import tqdm

    bar = tqdm(
        total=n,
        desc=f"{name}",
        unit="task",
        disable=not progress or not n,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    return bar, echo or (lambda s: bar.write(s, file=sys.stderr))


def _split_stored(
    store: ResultStore,
    payloads: list[TaskPayload],
    summary: RunSummary,
    retry_failed: bool,
) -> tuple[dict[tuple[str, str, int], dict], list[TaskPayload], list[str]]:
    """Stored records to reuse (appended to ``summary.reused``) and tasks to run.

    Returns:
        ``(records, pending, longer)``: the reused records by task key, the
        payloads still to run, and a line per task re-run because it failed at a
        shorter wall-clock limit than today's.
    """
    records: dict[tuple[str, str, int], dict] = {}
    pending: list[TaskPayload] = []
    longer: list[str] = []
    for pl in payloads:
        t = pl.task
        old = store.load(t.preset, t.dataset, t.seed_index)
        if (
            old is not None
            and old.get("task_hash") == pl.task_hash
            and (old["status"] == "ok" or not retry_failed)
            and not _timed_out_under_shorter_limit(old, pl.timeout_s)
        ):
            records[(t.preset, t.dataset, t.seed_index)] = old
            summary.reused.append(old)
        else:
            if old is not None and _timed_out_under_shorter_limit(old, pl.timeout_s):
                longer.append(
                    f"[retry] {t.key}: failed at the {old['timeout_s']:g} s limit; "
                    f"the limit is now {pl.timeout_s:g} s"
                )
            pending.append(pl)
    return records, pending, longer


def _announce(
    say: Callable[[str], None],
    plan: SuitePlan,
    store: ResultStore,
    longer: list[str],
    reused: list[dict],
    out: str | Path,
) -> None:
    """Status lines before the run: skipped pairs, corrupt records, reuse."""
    for p, d, reason in plan.skipped:
        say(f"[skipped] {p}/{d}: {reason}")
    for why in store.rejected:
        say(f"[corrupt] {why}; the task is re-run")
    for line in longer:
        say(line)
    if reused:
        n_bad = sum(r["status"] != "ok" for r in reused)
        say(
            f"{len(reused)} task(s) already finished in {out} (reused"
            + (
                f"; {n_bad} of them failed — --retry-failed re-runs them)"
                if n_bad
                else ")"
            )
        )


def _results_attrs(
    plan: SuitePlan,
    provenance: dict[str, Any] | None,
    run_command: str,
    commit: str,
) -> dict[str, Any]:
    """The attributes of ``results.nc``: provenance, the suite and its presets."""
    from rgp_zoo.bench.provenance import provenance as collect

    suite = plan.suite
    attrs = dict(provenance or collect())
    attrs["command"] = run_command
    # the commit the run's code came from, taken before it wrote anything:
    # at this point the run's own outputs (tracked results files) make the
    # tree look modified
    attrs["commit"] = commit
    attrs.update(
        suite=suite.name,
        suite_hash=suite.hash,
        suite_file=str(suite.path.name if suite.path else ""),
        suite_description=suite.description,
        metrics=list(suite.metrics),
        preset_config_hashes=plan.config_hashes,
        preset_descriptions={p: pr.description for p, pr in plan.presets.items()},
        preset_configs={
            p: plan.presets[p].resolved(plan.architectures[p], suite.budget)
            for p in plan.presets
        },
        thesis={p: pr.thesis for p, pr in plan.presets.items() if pr.thesis},
        thesis_tables={
            p: pr.thesis_tables for p, pr in plan.presets.items() if pr.thesis_tables
        },
        seed_length={p: pr.protocol.seed_length for p, pr in plan.presets.items()},
        normalisation={p: pr.protocol.normalisation for p, pr in plan.presets.items()},
        num_paths=suite.num_paths,
    )
    cal = suite.calibration_settings
    if cal is not None:  # only then: older results keep their attributes
        attrs["calibration"] = {"method": cal.method, "fraction": cal.fraction}
    if suite.restart_pooling != "best":  # only then: older results keep their attrs
        attrs["restart_pooling"] = suite.restart_pooling
        attrs["restarts"] = suite.restarts
    if suite.preset_seeds:
        attrs["preset_seeds"] = {
            p: suite.seeds_for(p) for p in sorted(suite.preset_seeds)
        }
    if plan.overrides:
        attrs["config_overrides"] = {
            f"{p}/{d}": ch for (p, d), ch in sorted(plan.overrides.items())
        }
    return attrs


def _write_suite_results(
    store: ResultStore,
    plan: SuitePlan,
    records: dict[tuple[str, str, int], dict],
    attrs: dict[str, Any],
) -> Path:
    """Assemble every record into ``results.nc`` in the store's folder."""
    suite = plan.suite
    ds = assemble(
        records,
        presets=list(suite.presets),
        datasets=list(suite.datasets),
        seeds=suite.seeds,
        levels=suite.levels,
        config_hashes=plan.config_hashes,
        groups=plan.groups,
        skipped={(p, d): r for p, d, r in plan.skipped},
        attrs=attrs,
    )
    path = store.root / "results.nc"
    write_results(ds, path)
    return path
