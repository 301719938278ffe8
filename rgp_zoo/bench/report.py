"""Tables and plots from ``results.nc``: the docs' results pages. Never trains.

``python -m rgp_zoo.bench report DIR... --docs docs/results`` writes, per results
folder, ``docs/results/<suite>.md`` and PNGs in ``docs/results/<suite>/``, and
``docs/results/index.md``:

* one section per dataset group (``toy``, ``mocap``, ``sysid`` …) and one table per
  dataset in it (datasets of a group differ in scale, so they are not averaged);
  rows = presets, columns = the suite's metrics, each cell the mean ± standard
  error over the seeds that finished ``ok`` (``n`` column; a cell over fewer seeds
  says so), the best mean per column in **bold** by the metric's orientation
  (lower / higher / closest to the nominal level for coverage);
* a provenance line above every table (package version, commit, date, machine,
  device, precision, and the command that produced the results; when the
  table's tasks came from several commands or commits — ``--only`` passes,
  resumes — each of them, with its commit and task count);
* failed, diverged and skipped tasks listed under the table, with their error;
* where presets carry the thesis's numbers, a per-test-sequence comparison, and
  for CMU walk/run the thesis's Tables 4.1 and 4.2 with honest scores and foot
  skate beside them (:mod:`rgp_zoo.bench.thesis_tables`);
* under each table, the forecasts of seed 0 on the first test sequence, drawn
  from the folder's committed summaries (:mod:`rgp_zoo.bench.summary`): truth,
  mean and ±2σ band of a few channels for every preset in one PNG, and for mocap
  data a frame strip per preset (truth above, the mean forecast below, forward
  kinematics in original units);
* the per-dataset settings the suite imposed (``lags = "dataset"``) and the
  compute: task wall time per preset and in total;
* plots: ELBO traces, MSE and CRPS against horizon, reliability diagram;
* ``index.md``: a table and a toctree of every generated page in the folder, so a
  new suite's page appears by itself.

``--check`` renders the Markdown (pages and index) again from the committed
results and fails if the committed pages differ or reference an image that is
missing (PNG bytes depend on the matplotlib build, so their content is not
compared); with ``--no-plots`` only the Markdown is compared, against the page
as ``report`` writes it with its plots (or without, for a page written with
``--no-plots``), and images are not looked for. Everything in a page comes from
``results.nc`` and ``summaries/``, so the output is a pure function of committed
files; before rendering, the folder's task records and the summaries they list
are verified (:func:`rgp_zoo.bench.store.verify_folder`), and a truncated,
unreadable or altered file raises
:class:`~rgp_zoo.bench.errors.ResultsCorruptError` naming it.

The parts: :mod:`~rgp_zoo.bench.cells` (seed statistics, formatting, bold),
:mod:`~rgp_zoo.bench.tables` and :mod:`~rgp_zoo.bench.thesis_tables` (the
tables), :mod:`~rgp_zoo.bench.markdown` (the pages), :mod:`~rgp_zoo.bench.forecasts`
(which forecast images), :mod:`~rgp_zoo.bench.plots` with :mod:`rgp_zoo.viz`
(the PNGs); this module writes or checks them.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path

from rgp_zoo.bench.cells import (
    best_rows,
    frozen_rows,
    has_calibration,
    sequence_stats,
    summarise,
)
from rgp_zoo.bench.forecasts import ForecastImage, forecast_images, load_summaries
from rgp_zoo.bench.markdown import GENERATED, SUITE_ORDER, render_index, render_markdown
from rgp_zoo.bench.plots import write_plots
from rgp_zoo.bench.store import read_results, verify_folder
from rgp_zoo.bench.tables import (
    calibration_columns,
    calibration_table,
    format_table_console,
    plausibility_table,
    subject_table,
)
from rgp_zoo.viz.figures import preset_style

__all__ = [
    "GENERATED",
    "SUITE_ORDER",
    "CheckResult",
    "ForecastImage",
    "best_rows",
    "calibration_columns",
    "calibration_table",
    "forecast_images",
    "format_table_console",
    "frozen_rows",
    "has_calibration",
    "load_summaries",
    "plausibility_table",
    "preset_style",
    "render_index",
    "render_markdown",
    "report",
    "sequence_stats",
    "subject_table",
    "summarise",
    "write_plots",
]


@dataclass
class CheckResult:
    """What ``report`` wrote, or (``--check``) which pages drifted."""

    written: list[Path] = field(default_factory=list)
    drifted: list[tuple[Path, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No drift."""
        return not self.drifted


_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")


def _generated_pages(docs: Path) -> dict[str, str]:
    """Suite pages already in ``docs`` (written by ``report``; index excluded)."""
    out = {}
    for f in sorted(docs.glob("*.md")) if docs.is_dir() else []:
        if f.name == "index.md":
            continue
        text = f.read_text(encoding="utf-8")
        if text.startswith(GENERATED):
            out[f.stem] = text
    return out


def _drift(page: Path, old: str, new: str, source: str) -> tuple[Path, str]:
    diff = "".join(
        difflib.unified_diff(
            old.splitlines(True),
            new.splitlines(True),
            fromfile=f"{page} (committed)",
            tofile=f"{page} (from {source})",
            n=1,
        )
    )
    return page, diff or f"{page} is missing"


def report(
    dirs: list[str | Path], docs: str | Path, *, check: bool = False, plots: bool = True
) -> CheckResult:
    """Write (or check) ``docs/<suite>.md``, its plots, and ``docs/index.md``.

    Each results folder gives one page (tables, and under each table the
    forecast plots drawn from the folder's committed summaries) and a folder of
    PNGs; PNGs no longer referenced are removed. ``index.md`` lists every
    generated page in ``docs`` (so a new suite appears by itself).

    With ``check``, nothing is written: a page or index that differs from what
    the results produce, or an image the page references but ``docs`` lacks,
    is reported as drift (PNG bytes depend on the matplotlib build, so their
    content is not compared). With ``check`` and not ``plots``, only the
    Markdown is compared: a page that references images against the page with
    its plots, any other against the page without; images are not looked for.

    Raises:
        ResultsCorruptError: a results file, task record or summary of a folder
            is truncated, unreadable or differs from its recorded hash.
    """
    docs = Path(docs)
    result = CheckResult()
    pages = _generated_pages(docs)
    for d in dirs:
        ds = read_results(d)
        if Path(d).is_dir():
            verify_folder(d)
        suite = str(ds.attrs.get("suite", Path(d).name))
        page = docs / f"{suite}.md"
        old = page.read_text(encoding="utf-8") if page.is_file() else ""
        # --check --no-plots: the Markdown as the committed page was written
        images = plots or (check and bool(_IMAGE.search(old)))
        summaries = load_summaries(d, ds) if images else {}
        text = render_markdown(
            ds, images=suite if images else None, summaries=summaries
        )
        pages[suite] = text
        if check:
            if old != text:
                result.drifted.append(_drift(page, old, text, str(d)))
            for ref in _IMAGE.findall(text) if plots else []:
                if not (docs / ref).is_file():
                    result.drifted.append(
                        (page, f"{page} shows {ref}, which is not in {docs}")
                    )
            continue
        page.parent.mkdir(parents=True, exist_ok=True)
        page.write_text(text, encoding="utf-8")
        result.written.append(page)
        if plots:
            pngs = write_plots(ds, docs / suite, summaries)
            for stale in set((docs / suite).glob("*.png")) - set(pngs):
                stale.unlink()
            result.written += pngs
    index = docs / "index.md"
    text = render_index(pages)
    if check:
        old = index.read_text(encoding="utf-8") if index.is_file() else ""
        if old != text:
            result.drifted.append(_drift(index, old, text, "the suite pages"))
    else:
        index.write_text(text, encoding="utf-8")
        result.written.append(index)
    return result
