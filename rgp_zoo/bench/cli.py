"""Command line of the benchmark harness: ``python -m rgp_zoo.bench``.

Commands::

    python -m rgp_zoo.bench                     # = run --suite quick, then the table
    python -m rgp_zoo.bench run --suite NAME|FILE.toml [--out DIR] [--seeds N]
        [--restarts N] [--restart-pooling best|ensemble]
        [--only PATTERN] [--jobs N] [--executor local|process|dask]
        [--scheduler tcp://HOST:PORT] [--scheduler-timeout S] [--keep-going]
        [--retry-failed] [--timeout S] [--data-dir DIR] [--presets-dir DIR]
        [--float32] [--compile-profile xla|balanced|fast-compile] [--no-progress]
        [--allow-dirty]
    python -m rgp_zoo.bench report DIR... [--docs docs/results] [--check] [--no-plots]
    python -m rgp_zoo.bench list [suites|presets|datasets|metrics] [--data-dir DIR]

Exit codes: 0 success; 1 a task failed or diverged (``run`` without
``--keep-going``) or ``report --check`` found drift; 2 bad input (a usage
error such as ``--jobs 0``, ``--seeds 0`` or ``--timeout 0``, reported by
argparse; unknown or malformed suite/preset/dataset/metric, missing data,
unreachable scheduler, an ``--out`` that is a file or cannot be created, a results
folder that is incompatible, corrupt or in use by another run, committed results
from a dirty tree); 124 a task hung in native code (local executor).

``run`` into ``benchmarks/results/`` (committed results) needs a clean git tree
unless ``--allow-dirty`` (:func:`rgp_zoo.bench.provenance.check_clean_output`).
``report --check --no-plots`` compares the Markdown only: a page matches when
it equals what ``report`` writes with or without its plots, and image files
are not looked for.

``list`` loads each dataset the suites name (once) to say whether a suite is
``ready`` or what it ``needs`` (missing files, unregistered architectures).
``run --only`` checks only the data the selected tasks need: another dataset of
the suite that does not load is left out of this run's ``results.nc`` (a note
says so), not refused.

Float64 is switched on here, at program entry (``--float32`` keeps JAX's default),
and so is the XLA compile profile (:func:`rgp_zoo.runtime.set_compile_profile`).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

from rgp_zoo.runtime import COMPILE_PROFILES

__all__ = ["main"]


def _int_at_least(lowest: int) -> Callable[[str], int]:
    """An argparse type: an integer ≥ ``lowest`` (else a usage error, exit 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected an integer >= {lowest}, got {text!r}"
            ) from None
        if value < lowest:
            raise argparse.ArgumentTypeError(
                f"expected an integer >= {lowest}, got {value}"
            )
        return value

    return parse


_non_negative_int = _int_at_least(0)
_positive_int = _int_at_least(1)


def _positive_seconds(text: str) -> float:
    """A finite number of seconds > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected seconds > 0, got {text!r}"
        ) from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected seconds > 0, got {text}")
    return value


class _Defaults(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default when it has one and its help does not say it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        said = "default" in (action.help or "").lower()
        if said or action.default in (None, False, []):
            return action.help
        if action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m rgp_zoo.bench",
        description="Benchmark harness of rgp_zoo: suites → runs → results → tables.",
    )
    sub = p.add_subparsers(dest="command")
    defaults = _Defaults
    r = sub.add_parser("run", help="run (or resume) a suite", formatter_class=defaults)
    _add_run_selection(r)
    _add_run_execution(r)
    _add_run_environment(r)
    rep = sub.add_parser(
        "report", help="write docs tables/plots from results", formatter_class=defaults
    )
    _add_report_arguments(rep)
    ls = sub.add_parser(
        "list",
        help="list suites (and whether their data is there), presets, datasets, "
        "metrics",
        formatter_class=defaults,
    )
    _add_list_arguments(ls)
    return p


def _add_run_selection(r: argparse.ArgumentParser) -> None:
    """``run``: which suite, where to, which tasks."""
    r.add_argument("--suite", default="quick", help="suite name or path to a .toml")
    r.add_argument(
        "--out", default=None, help="results folder (default bench-results/<suite>)"
    )
    r.add_argument(
        "--seeds", type=_positive_int, default=None, help="override the seed count"
    )
    r.add_argument(
        "--restarts",
        type=_positive_int,
        default=None,
        help="fit N starts per task and keep the best training ELBO (overrides "
        "the suite's restarts; the ELBOs and the chosen start are stored)",
    )
    r.add_argument(
        "--restart-pooling",
        default=None,
        metavar="best|ensemble",
        help="forecast with the best start alone or pool every start's sample "
        "paths (overrides the suite's restart_pooling)",
    )
    r.add_argument(
        "--only",
        default=None,
        metavar="PATTERN",
        help="run only the tasks matching a glob over preset/dataset, e.g. "
        "'narx_*' or '*/sine' (results.nc still covers the whole suite: the "
        "others are reused or missing)",
    )


def _add_run_execution(r: argparse.ArgumentParser) -> None:
    """``run``: how tasks are executed, limited and retried."""
    r.add_argument("--jobs", type=_positive_int, default=1, help="parallel tasks")
    r.add_argument(
        "--executor",
        choices=("local", "process", "dask"),
        default=None,
        help="default: local for --jobs 1, else process",
    )
    r.add_argument(
        "--worker-threads",
        type=_non_negative_int,
        default=0,
        metavar="N",
        help="compute threads (XLA, BLAS) of each process-executor worker; 1 "
        "switches XLA's Eigen pool off (default 0: as the environment sets them)",
    )
    r.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="existing Dask scheduler (implies --executor dask)",
    )
    r.add_argument(
        "--scheduler-timeout",
        type=_positive_seconds,
        default=10.0,
        metavar="S",
        help="seconds to wait for --scheduler (default 10)",
    )
    r.add_argument(
        "--keep-going",
        action="store_true",
        help="run every task despite failures; exit 0",
    )
    r.add_argument(
        "--retry-failed",
        action="store_true",
        help="re-run stored failed/diverged tasks (same seeds)",
    )
    r.add_argument(
        "--timeout",
        type=_positive_seconds,
        default=None,
        metavar="S",
        help="per-task wall-clock limit (default: the suite's); a task that "
        "failed at a shorter limit is re-run",
    )


def _add_run_environment(r: argparse.ArgumentParser) -> None:
    """``run``: data, presets, precision, compilation, output."""
    r.add_argument("--data-dir", default=None, help="dataset folder")
    r.add_argument(
        "--presets-dir",
        action="append",
        default=[],
        type=Path,
        help="extra preset folder searched first (repeatable)",
    )
    r.add_argument("--float32", action="store_true", help="do not enable float64")
    r.add_argument(
        "--compile-profile",
        choices=sorted(COMPILE_PROFILES),
        default="balanced",
        help="how hard XLA optimises the compiled steps (default balanced; "
        "fast-compile for short fits; docs/performance.md, Compile options)",
    )
    r.add_argument("--no-progress", action="store_true", help="no progress bars")
    r.add_argument(
        "--allow-dirty",
        action="store_true",
        help="write under benchmarks/results/ (committed results) although the git "
        "tree has uncommitted changes (scratch output; records say +dirty)",
    )
    r.add_argument("--registries", default=None, help=argparse.SUPPRESS)


def _add_report_arguments(rep: argparse.ArgumentParser) -> None:
    """``report``'s arguments."""
    rep.add_argument("dirs", nargs="+", type=Path, help="results folders")
    rep.add_argument(
        "--docs", default="docs/results", type=Path, help="folder of the pages"
    )
    rep.add_argument(
        "--check",
        action="store_true",
        help="fail if committed pages differ from the results",
    )
    rep.add_argument(
        "--no-plots", action="store_true", help="write the pages, not the PNG plots"
    )


def _add_list_arguments(ls: argparse.ArgumentParser) -> None:
    """``list``'s arguments."""
    ls.add_argument(
        "what",
        nargs="?",
        default="all",
        choices=("all", "suites", "presets", "datasets", "metrics"),
    )
    ls.add_argument(
        "--presets-dir",
        action="append",
        default=[],
        type=Path,
        help="extra preset folder searched first (repeatable)",
    )
    ls.add_argument(
        "--data-dir",
        default=None,
        help="dataset folder whose files the suites' check reads (default: "
        "$RGP_ZOO_DATA, else ~/.cache/rgp_zoo)",
    )
    ls.add_argument("--registries", default=None, help=argparse.SUPPRESS)


def _registries(arg: str | None):  # noqa: ANN202
    from rgp_zoo.bench.spec import Registries

    return Registries(arg, arg) if arg else Registries()


def _cmd_run(args: argparse.Namespace) -> int:
    import dataclasses

    from rgp_zoo.bench.provenance import check_clean_output, command_line
    from rgp_zoo.bench.runner import run_suite
    from rgp_zoo.bench.spec import check_suite, load_suite
    from rgp_zoo.bench.store import check_output_folder

    t0 = time.perf_counter()
    regs = _registries(args.registries)
    suite = load_suite(args.suite)
    if args.seeds is not None:
        suite = dataclasses.replace(suite, seeds=args.seeds)
    if args.restarts is not None:
        suite = dataclasses.replace(suite, restarts=args.restarts)
    if args.restart_pooling is not None:
        suite = dataclasses.replace(suite, restart_pooling=args.restart_pooling)
    suite.check_restart_pooling()  # the overrides too, before any data is loaded
    out = Path(args.out or Path("bench-results") / suite.name)
    # fail fast, before any data is loaded
    check_output_folder(out)
    check_clean_output(out, allow_dirty=args.allow_dirty)
    suite.restrict(args.only)  # a pattern that matches nothing
    plan = check_suite(
        suite,
        regs,
        preset_dirs=args.presets_dir,
        data_dir=args.data_dir,
        only=args.only,
    )
    plan.raise_for_problems()
    if plan.unavailable:
        print(
            f"note: dataset(s) {', '.join(plan.unavailable)} did not load from "
            f"{_data_folder(args.data_dir)}; --only {args.only!r} does not need "
            f"them, and their tasks are left out of {out / 'results.nc'} this time",
            file=sys.stderr,
        )
    kind, executor = _executor(args)
    show = not args.no_progress
    summary = run_suite(
        plan,
        out,
        executor=executor,
        registries=regs,
        keep_going=args.keep_going,
        retry_failed=args.retry_failed,
        x64=not args.float32,
        progress=show,
        svi_progress=show and kind == "local" and sys.stderr.isatty(),
        timeout_override=args.timeout,
        only=args.only,
        command=command_line(args.argv),
        allow_dirty=args.allow_dirty,
    )
    _print_run_summary(summary, out, t0)
    if summary.failures and not args.keep_going:
        return 1
    return 0


def _executor(args: argparse.Namespace):  # noqa: ANN202
    """``(kind, executor)`` from ``--executor``/``--jobs``/``--scheduler``.

    A given Dask scheduler is connected to once here, to fail before any output.
    """
    from rgp_zoo.bench.executors import make_executor

    kind = args.executor or (
        "dask" if args.scheduler else "local" if args.jobs <= 1 else "process"
    )
    executor = make_executor(
        kind,
        jobs=args.jobs,
        scheduler=args.scheduler,
        connect_timeout=args.scheduler_timeout,
        threads=args.worker_threads,
    )
    if kind == "dask" and args.scheduler:
        client, _ = executor.connect()  # fail fast, before any output
        client.close()
    return kind, executor


def _print_run_summary(summary, out: Path, t0: float) -> None:  # noqa: ANN001
    """The console table of ``out/results.nc``, the counts and what to run next.

    ``t0``: ``time.perf_counter()`` when the command started.
    """
    from rgp_zoo.bench.report import format_table_console
    from rgp_zoo.bench.store import read_results

    ds = read_results(out)
    print(format_table_console(ds))
    n_ok = sum(r["status"] == "ok" for r in summary.ran + summary.reused)
    fails = summary.failures
    print(
        f"\n{n_ok} ok, {len(fails)} failed/diverged, {len(summary.skipped)} "
        f"pair(s) skipped, {len(summary.reused)} reused; "
        f"results: {summary.results_path} ({time.perf_counter() - t0:.0f} s)"
    )
    if summary.stopped_early:
        print("stopped after the first failure (use --keep-going to run the rest)")
    print(
        f"next: python -m rgp_zoo.bench report {out} --docs DOCS_FOLDER "
        "(tables and plots as Markdown pages)"
    )


def _cmd_report(args: argparse.Namespace) -> int:
    from rgp_zoo.bench.report import report

    res = report(args.dirs, args.docs, check=args.check, plots=not args.no_plots)
    if args.check:
        if res.ok:
            print(f"report --check: {len(args.dirs)} page(s) match their results")
            return 0
        for page, diff in res.drifted:
            print(f"DRIFT: {page} differs from what its results produce:\n{diff}")
        print(
            "regenerate with: python -m rgp_zoo.bench report "
            + " ".join(map(str, args.dirs))
            + f" --docs {args.docs}"
        )
        return 1
    for p in res.written:
        print(f"wrote {p}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from rgp_zoo.bench.presets import list_presets, load_preset
    from rgp_zoo.bench.spec import (
        COLUMNS,
        DEFAULT_LEVELS,
        check_suite,
        list_suites,
        load_suite,
    )

    regs = _registries(args.registries)
    what = args.what
    if what in ("all", "suites"):
        print(f"Suites (data folder: {_data_folder(args.data_dir)}):")
        cache: dict = {}  # each dataset loaded once over all suites
        for name in list_suites():
            try:
                suite = load_suite(name)
                plan = check_suite(
                    suite,
                    regs,
                    preset_dirs=args.presets_dir,
                    data_dir=args.data_dir,
                    dataset_cache=cache,
                )
                n = sum(suite.seeds_for(p) for p, _ in suite.pairs())
                print(f"  {name:<10} {n:>4} tasks  {suite.description}")
                if not plan.problems:
                    print(f"  {'':<10}        ready")
                data, other = [], []
                for prob in plan.problems:
                    m = _DATA_PROBLEM.match(str(prob))
                    (data if m else other).append(m.group(1) if m else prob)
                if data:
                    print(
                        f"  {'':<10}        needs data: {', '.join(data)} (did "
                        f"not load; `run --suite {name}` says why)"
                    )
                for prob in other:
                    print(f"  {'':<10}        needs: {str(prob).splitlines()[0]}")
            except Exception as exc:  # noqa: BLE001 - list shows broken suites too
                print(f"  {name:<10} INVALID: {exc}")
    if what in ("all", "presets"):
        print("Presets:")
        try:
            archs = set(regs.list_architectures())
        except Exception:  # noqa: BLE001
            archs = set()
        for name in list_presets(args.presets_dir):
            try:
                pr = load_preset(name, args.presets_dir)
                mark = (
                    ""
                    if pr.architecture in archs
                    else "  [architecture not registered]"
                )
                print(f"  {name:<22} {pr.architecture:<14} {pr.description}{mark}")
            except Exception as exc:  # noqa: BLE001
                print(f"  {name:<22} INVALID: {exc}")
    if what in ("all", "datasets"):
        print("Datasets:")
        try:
            for name in regs.list_datasets():
                info = regs.dataset_info(name)
                flags = ("files" if info.needs_files else "generated") + (
                    ", control" if info.has_control else ""
                )
                print(f"  {name:<16} {info.group:<6} {flags:<18} {info.description}")
        except Exception as exc:  # noqa: BLE001
            print(f"  (dataset registry unavailable: {exc})")
    if what in ("all", "metrics"):
        print("Metrics (orientation):")
        for c in COLUMNS.values():
            print(f"  {c.name:<18} {c.orientation:<7} {c.label}")
        for lv in DEFAULT_LEVELS:
            print(f"  coverage_{round(lv * 100):<9} nominal closest to {lv}")
    return 0


#: how :func:`rgp_zoo.bench.spec.check_suite` words a dataset that did not load
_DATA_PROBLEM = re.compile(r"^dataset '([^']+)' (?:is not available|failed to load)")


def _data_folder(data_dir: str | None) -> str:
    """Where dataset files are read from, and which setting chose it."""
    import os

    from rgp_zoo.data.registry import DATA_ENV, resolve_data_dir

    root = resolve_data_dir(data_dir)
    how = (
        "--data-dir"
        if data_dir is not None
        else f"${DATA_ENV}"
        if os.environ.get(DATA_ENV)
        else "default"
    )
    missing = "" if root.is_dir() else ", absent"
    return f"{root} ({how}{missing})"


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    import rgp_zoo
    from rgp_zoo.bench.errors import BenchError

    argv = list(sys.argv[1:] if argv is None else argv)
    rgp_zoo.limit_blas_threads(1)  # before any factorisation (docs/performance.md)
    rgp_zoo.tune_allocator()  # keep freed buffers mapped: half a mocap step (same page)
    args = _parser().parse_args(argv or ["run"])
    args.argv = argv  # the command as typed, for provenance
    if args.command == "run" and not getattr(args, "float32", False):
        rgp_zoo.enable_x64()
    if args.command == "run":
        try:  # before JAX's backend starts
            rgp_zoo.set_compile_profile(args.compile_profile)
        except RuntimeError as exc:  # main() called after a program computed
            warnings.warn(f"{exc}; running with the XLA options in force", stacklevel=2)
        rgp_zoo.enable_compilation_cache()  # workers load steps compiled before
    try:
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "report":
            return _cmd_report(args)
        return _cmd_list(args)
    except BenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
