"""Suites: presets × datasets × seeds, the training budget and what to score.

A suite is a TOML file in ``benchmarks/suites/`` (shipped as package data via the
``rgp_zoo/suites`` link) or any path given to ``--suite``:

.. code-block:: toml

    name = "quick"                     # must equal the file name without .toml
    description = "toy data, ≤ 3 min on 2 CPU cores"
    presets = ["narx_toy", "zero_velocity"]   # a grid: every preset × every dataset
    datasets = ["sine", "noisy_sine"]
    seeds = 2                          # seed indices 0 … seeds−1 (task seeds hashed)
    num_paths = 50                     # free-simulation sample paths S
    horizon = 180                      # optional cap on simulated steps per sequence
    levels = [0.5, 0.8, 0.9, 0.95]     # central-interval coverage levels
    metrics = ["mse", "nlpd", "crps", "coverage_90", "elbo_per_obs", "fit_seconds"]
    task_timeout_s = 300               # wall-clock limit per task
    data_seed = 0                      # seed of generated (toy) datasets
    lags = "dataset"                   # optional: each dataset's recommended lags
                                       # (Dataset.recommended_lags) replace lag_y and
                                       # lag_u of every preset whose Config has both
    preset_seeds = { slow_preset = 1 } # optional: fewer seeds for some presets

    [train]                            # budget override for every preset (optional)
    steps_factor = 0.5                 # see rgp_zoo.bench.presets.Budget
    max_steps = 400

    [[grid]]                           # optional extra grids (union with the above),
    presets = ["narx_walk"]            # for suites whose presets suit only some data
    datasets = ["cmu_walk"]

Validation is in two steps. :func:`load_suite` checks the file itself (unknown keys,
types, malformed TOML with file and line) and needs nothing else. :func:`check_suite`
then resolves every name against what is installed and returns the problems rather
than raising, so ``list`` can show a suite whose presets or datasets land later and
``run`` can explain what is missing before anything trains
(:meth:`SuitePlan.raise_for_problems`). Unknown presets, datasets and metrics are
:class:`SpecError`; a registered-but-unavailable piece (architecture not registered
yet, dataset files not downloaded) is :class:`UnmetRequirementsError`.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from rgp_zoo.bench._toml import read_toml, where
from rgp_zoo.bench.errors import (
    PresetError,
    SpecError,
    UnknownPresetError,
    UnknownSuiteError,
    UnmetRequirementsError,
)
from rgp_zoo.bench.presets import Budget, Preset, canonical_hash, load_preset

__all__ = [
    "COLUMNS",
    "Column",
    "Registries",
    "Suite",
    "SuitePlan",
    "check_suite",
    "column",
    "default_suite_dirs",
    "list_suites",
    "load_suite",
]

DEFAULT_LEVELS = (0.5, 0.8, 0.9, 0.95)


# --------------------------------------------------------------------- columns
@dataclass(frozen=True)
class Column:
    """A reportable metric.

    Attributes:
        name: the name used in suites (``coverage_90`` = coverage at level 0.90).
        label: table header.
        orientation: ``"lower"`` / ``"higher"`` is better, or ``"nominal"``
            (closest to ``target`` is best), or ``"none"`` (not ranked).
        variable: the variable in ``results.nc``.
        level: the nominal level for coverage columns (selects the ``level``
            coordinate of ``variable``).
        target: the value a ``"nominal"`` column aims at (``None``: ``level``);
            1.0 for the ratios of a forecast's motion to the recorded motion.
    """

    name: str
    label: str
    orientation: str
    variable: str
    level: float | None = None
    target: float | None = None

    @property
    def nominal(self) -> float | None:
        """What a ``"nominal"`` column's best value is closest to."""
        return self.target if self.target is not None else self.level


# Orientation is pinned by tests/bench/test_spec.py (STYLE §5: GPflow's harness
# shipped NLPD with the wrong orientation). Where rgp_zoo.metrics declares an
# orientation it must agree with this table; a test checks that too.
COLUMNS: dict[str, Column] = {
    c.name: c
    for c in [
        Column("mse", "MSE", "lower", "mse"),
        Column("mse_thesis", "MSE (thesis)", "lower", "mse_thesis"),
        Column("rmse", "RMSE", "lower", "rmse"),
        Column("nlpd", "NLPD", "lower", "nlpd"),
        Column("crps", "CRPS", "lower", "crps"),
        Column("calibration_error", "cal. err.", "lower", "calibration_error"),
        Column("elbo_per_obs", "ELBO/obs", "higher", "elbo_per_obs"),
        Column("fit_seconds", "fit s", "lower", "fit_seconds"),
        Column("predict_seconds", "predict s", "lower", "predict_seconds"),
        Column("compile_seconds", "compile s", "lower", "compile_seconds"),
        Column("foot_skate", "foot skate cm/s", "lower", "foot_skate"),
        Column(
            "foot_skate_path_median", "skate/path cm/s", "lower",
            "foot_skate_path_median",
        ),
        Column(
            "foot_skate_mean_path", "skate mean path", "lower", "foot_skate_mean_path"
        ),
        Column("foot_skate_recorded", "skate recorded", "none", "foot_skate_recorded"),
        Column(
            "joint_speed_ratio", "speed ratio", "nominal", "joint_speed_ratio",
            target=1.0,
        ),
        Column(
            "joint_speed_ratio_late", "speed ratio (late)", "nominal",
            "joint_speed_ratio_late", target=1.0,
        ),
        Column(
            "hip_swing_ratio", "hip swing ratio", "nominal", "hip_swing_ratio",
            target=1.0,
        ),
        Column("mse_autonomous", "MSE (auto u)", "lower", "mse_autonomous"),
        Column("nlpd_autonomous", "NLPD (auto u)", "lower", "nlpd_autonomous"),
        Column("rmse_original", "RMSE (orig. units)", "lower", "rmse_original"),
        Column("kstep_rmse", "k-step RMSE", "lower", "kstep_rmse"),
        Column("kstep_nlpd", "k-step NLPD", "lower", "kstep_nlpd"),
        Column("kstep_crps", "k-step CRPS", "lower", "kstep_crps"),
        Column(
            "kstep_rmse_original", "k-step RMSE (orig.)", "lower", "kstep_rmse_original"
        ),
    ]
}
_COVERAGE = re.compile(r"^coverage_(\d{1,3})$")


def column(name: str, levels: tuple[float, ...] = DEFAULT_LEVELS) -> Column:
    """Look up a column; ``coverage_NN`` must name one of ``levels``.

    Raises:
        SpecError: unknown name (lists the valid ones).
    """
    if name in COLUMNS:
        return COLUMNS[name]
    m = _COVERAGE.match(name)
    if m:
        level = int(m.group(1)) / 100
        if any(abs(level - lv) < 1e-9 for lv in levels):
            return Column(name, f"cov. {m.group(1)} %", "nominal", "coverage", level)
    valid = sorted(COLUMNS) + [f"coverage_{round(lv * 100)}" for lv in levels]
    raise SpecError(f"unknown metric {name!r}; valid: {valid}")


# ------------------------------------------------------------------ registries
@dataclass(frozen=True)
class Registries:
    """Where architectures and datasets are looked up (module names, picklable).

    The architecture module provides ``get_architecture``/``list_architectures``,
    the dataset module ``load_dataset``/``list_datasets``/``dataset_info``. Tests
    inject :mod:`rgp_zoo.bench.testing` for both.
    """

    architectures: str = "rgp_zoo.models"
    datasets: str = "rgp_zoo.data.registry"

    def _mod(self, which: str) -> Any:
        name = getattr(self, which)
        try:
            return importlib.import_module(name)
        except ImportError as exc:
            raise UnmetRequirementsError(
                f"the {which} registry {name!r} cannot be imported: {exc}"
            ) from exc

    def get_architecture(self, name: str) -> Any:
        """The architecture ``name`` (raises the registry's error if unknown)."""
        return self._mod("architectures").get_architecture(name)

    def list_architectures(self) -> list[str]:
        """Registered architecture names."""
        return list(self._mod("architectures").list_architectures())

    def load_dataset(self, name: str, *, data_dir: str | None = None, seed: int = 0):
        """Load a dataset by name (``Dataset`` with ``train``/``test`` batches)."""
        return self._mod("datasets").load_dataset(name, data_dir=data_dir, seed=seed)

    def list_datasets(self) -> list[str]:
        """Known dataset names."""
        return list(self._mod("datasets").list_datasets())

    def dataset_info(self, name: str) -> Any:
        """The registry's description of a dataset (name, group, needs_files …)."""
        return self._mod("datasets").dataset_info(name)


# ----------------------------------------------------------------------- suite
_SUITE_KEYS: dict[str, Any] = {
    "name": str,
    "description": str,
    "presets": list,
    "datasets": list,
    "grid": list,
    "seeds": int,
    "num_paths": int,
    "horizon": int,
    "levels": list,
    "metrics": list,
    "task_timeout_s": (int, float),
    "data_seed": int,
    "lags": str,
    "preset_seeds": dict,
    "train": dict,
    "custom_datasets": dict,
    "restarts": int,
    "k_step": int,
    "test_centring": str,
    "calibration": str,
    "calibration_fraction": float,
}
LAG_MODES = ("dataset",)
_BUDGET_KEYS = {f.name for f in dataclasses.fields(Budget)}


@dataclass(frozen=True)
class Suite:
    """A validated suite file (names not yet resolved; see :func:`check_suite`).

    Attributes:
        name: suite name.
        description: one line.
        grids: ``((presets, datasets), …)``; tasks are the union of their products.
        seeds: seed indices ``0 … seeds−1``.
        num_paths: sample paths per free simulation.
        horizon: cap on simulated steps (``None``: to the end of each sequence).
        levels: coverage levels.
        metrics: table columns, in order.
        task_timeout_s: wall-clock limit per task.
        data_seed: seed passed to dataset loaders (toy data generation).
        budget: training-budget override applied to every preset.
        lags: ``"dataset"``: every dataset's ``recommended_lags`` ``(L_y, L_u)``
            replace ``lag_y``/``lag_u`` of each preset whose ``Config`` has both
            (datasets without recommended lags keep the preset's); ``None``: the
            presets' own lags everywhere.
        preset_seeds: preset → how many of the seed indices it runs (fewer than
            ``seeds``, for expensive presets; the tables' ``n`` shows it).
        restarts: fit starts per task; the best training ELBO is kept
            (:func:`rgp_zoo.bench.protocol.evaluate`; ``--restarts`` overrides).
        k_step: also score ``k``-step-ahead forecasts (``None``: free simulation
            only; system identification uses 50, as PR-SSM and EnVI).
        test_centring: replaces the ``[protocol] test_centring`` of every preset
            that leaves it unset (``"offset"`` for data of other people, see
            :class:`~rgp_zoo.bench.presets.Protocol`); ``None``: the presets' own.
        calibration: recalibrate every probabilistic task on its training data
            (``"tail"`` or ``"loo"``, :mod:`rgp_zoo.bench.calibration`) and store
            the calibrated scores beside the raw ones; ``None``: no calibration.
        calibration_fraction: the tail's share of each training sequence for
            ``calibration = "tail"`` (default 0.3).
        custom_datasets: name → dataset defined by the suite itself from data
            files (``[custom_datasets.NAME]`` with ``kind = "amc"``: any CMU
            trials, :class:`~rgp_zoo.data.mocap.trials.AMCDatasetSpec`).
        path: source file.
    """

    name: str
    description: str = ""
    grids: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = ()
    seeds: int = 2
    num_paths: int = 50
    horizon: int | None = None
    levels: tuple[float, ...] = DEFAULT_LEVELS
    metrics: tuple[str, ...] = (
        "mse",
        "nlpd",
        "crps",
        "coverage_90",
        "elbo_per_obs",
        "fit_seconds",
    )
    task_timeout_s: float = 600.0
    data_seed: int = 0
    budget: Budget = field(default_factory=Budget)
    lags: str | None = None
    preset_seeds: dict[str, int] = field(default_factory=dict)
    custom_datasets: dict[str, Any] = field(default_factory=dict)
    restarts: int = 1
    k_step: int | None = None
    test_centring: str | None = None
    calibration: str | None = None
    calibration_fraction: float | None = None
    path: Path | None = None

    def seeds_for(self, preset: str) -> int:
        """Seed indices ``0 … n−1`` that ``preset`` runs."""
        return min(self.seeds, self.preset_seeds.get(preset, self.seeds))

    @property
    def presets(self) -> tuple[str, ...]:
        """Every preset named, in first-mention order."""
        return tuple(dict.fromkeys(p for ps, _ in self.grids for p in ps))

    @property
    def datasets(self) -> tuple[str, ...]:
        """Every dataset named, in first-mention order."""
        return tuple(dict.fromkeys(d for _, ds in self.grids for d in ds))

    def pairs(self) -> list[tuple[str, str]]:
        """(preset, dataset) pairs, de-duplicated, in grid order."""
        return list(
            dict.fromkeys((p, d) for ps, ds in self.grids for p in ps for d in ds)
        )

    def evaluation(self) -> dict[str, Any]:
        """The settings every task's result depends on besides its preset."""
        out = {
            "num_paths": self.num_paths,
            "horizon": self.horizon,
            "levels": list(self.levels),
            "data_seed": self.data_seed,
            "budget": self.budget.identity(),
        }
        if self.lags is not None:  # only when set: old task hashes stay valid
            out["lags"] = self.lags
        if self.restarts != 1:
            out["restarts"] = self.restarts
        if self.k_step is not None:
            out["k_step"] = self.k_step
        settings = self.calibration_settings
        if settings is not None:
            out.update(settings.identity())
        return out

    @property
    def calibration_settings(self) -> Any:
        """The :class:`~rgp_zoo.bench.calibration.CalibrationSettings` (or None)."""
        if self.calibration is None:
            return None
        from rgp_zoo.bench.calibration import (
            DEFAULT_CALIBRATION_FRACTION,
            CalibrationSettings,
        )

        f = self.calibration_fraction
        return CalibrationSettings(
            self.calibration, DEFAULT_CALIBRATION_FRACTION if f is None else f
        )

    def restrict(self, pattern: str | None) -> Suite:
        """The suite cut down to pairs matching a glob (``--only``).

        ``pattern`` is matched against ``preset/dataset``, the preset and the
        dataset; e.g. ``narx_*``, ``*/sine``, ``linear_ar/toy_control``.
        """
        if not pattern:
            return self
        keep = [
            (p, d)
            for p, d in self.pairs()
            if fnmatch.fnmatch(f"{p}/{d}", pattern)
            or fnmatch.fnmatch(p, pattern)
            or fnmatch.fnmatch(d, pattern)
        ]
        if not keep:
            raise SpecError(
                f"--only {pattern!r} matches no (preset, dataset) pair of "
                f"suite {self.name!r}; pairs: "
                f"{[f'{p}/{d}' for p, d in self.pairs()]}"
            )
        return dataclasses.replace(self, grids=tuple(((p,), (d,)) for p, d in keep))

    @property
    def hash(self) -> str:
        """Hash of everything that defines the suite's tasks and evaluation."""
        extra: dict[str, Any] = (
            {"preset_seeds": self.preset_seeds} if self.preset_seeds else {}
        )
        if self.custom_datasets:  # only when set: old suite hashes stay valid
            extra["custom_datasets"] = {
                k: v.identity() for k, v in self.custom_datasets.items()
            }
        return canonical_hash(
            {"grids": self.grids, "seeds": self.seeds, **self.evaluation(), **extra}
        )


def default_suite_dirs() -> list[Path]:
    """The package's suite folder (``rgp_zoo/suites`` → ``benchmarks/suites``)."""
    root = resources.files("rgp_zoo") / "suites"
    return [Path(str(root))] if root.is_dir() else []


def _suite_files(dirs: list[Path] | None = None) -> dict[str, Path]:
    found: dict[str, Path] = {}
    for d in [*(dirs or []), *default_suite_dirs()]:
        for f in sorted(Path(d).glob("*.toml")) if Path(d).is_dir() else []:
            found.setdefault(f.stem, f)
    return found


def list_suites(dirs: list[Path] | None = None) -> list[str]:
    """Names of the suites on the search path."""
    return sorted(_suite_files(dirs))


def _names(path, text, key, value, table=None) -> tuple[str, ...]:  # noqa: ANN001
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SpecError(
            f"{where(path, text, key, table)}: {key} must be a list of "
            f"names, got {value!r}"
        )
    if not value:
        raise SpecError(f"{where(path, text, key, table)}: {key} must not be empty")
    return tuple(value)


def parse_suite(
    data: dict[str, Any], *, path: Path | None = None, text: str | None = None
) -> Suite:
    """Validate a parsed suite table (structure and values, not names).

    Raises:
        SpecError: unknown keys (listing the valid ones), wrong types or values,
            with ``FILE:LINE`` where the line can be found.
    """
    unknown = set(data) - set(_SUITE_KEYS)
    if unknown:
        k = sorted(unknown)[0]
        raise SpecError(
            f"{where(path, text, k)}: unknown suite key(s) "
            f"{sorted(unknown)}; valid: {sorted(_SUITE_KEYS)}"
        )
    if "name" not in data:
        raise SpecError(f"{path or '<suite>'}: missing required key 'name'")
    for k, v in data.items():
        typ = _SUITE_KEYS[k]
        bad = not isinstance(v, typ) or (isinstance(v, bool) and typ is not bool)
        if bad:
            raise SpecError(
                f"{where(path, text, k)}: {k} must be "
                f"{getattr(typ, '__name__', 'a number')}, got {v!r}"
            )
    if path is not None and data["name"] != path.stem:
        raise SpecError(
            f"{where(path, text, 'name')}: suite name {data['name']!r} "
            f"must equal the file name {path.stem!r}"
        )
    grids: list[tuple[tuple[str, ...], tuple[str, ...]]] = []
    if "presets" in data or "datasets" in data:
        grids.append(
            (
                _names(path, text, "presets", data.get("presets")),
                _names(path, text, "datasets", data.get("datasets")),
            )
        )
    for i, g in enumerate(data.get("grid", [])):
        if not isinstance(g, dict) or set(g) - {"presets", "datasets"}:
            raise SpecError(
                f"{where(path, text, 'grid')}: grid[{i}] must be a table "
                f"with keys 'presets' and 'datasets', got {g!r}"
            )
        grids.append(
            (
                _names(path, text, "presets", g.get("presets"), "grid"),
                _names(path, text, "datasets", g.get("datasets"), "grid"),
            )
        )
    if not grids:
        raise SpecError(
            f"{path or '<suite>'}: a suite needs 'presets' and 'datasets' "
            "(or [[grid]] tables)"
        )
    for k in ("seeds", "num_paths", "restarts", "k_step"):
        if k in data and data[k] < 1:
            raise SpecError(f"{where(path, text, k)}: {k} must be >= 1, got {data[k]}")
    if "horizon" in data and data["horizon"] < 1:
        raise SpecError(f"{where(path, text, 'horizon')}: horizon must be >= 1")
    if "task_timeout_s" in data and data["task_timeout_s"] <= 0:
        raise SpecError(f"{where(path, text, 'task_timeout_s')}: must be > 0")
    levels = tuple(data.get("levels", DEFAULT_LEVELS))
    if not levels or not all(isinstance(v, float) and 0 < v < 1 for v in levels):
        raise SpecError(
            f"{where(path, text, 'levels')}: levels must be numbers in "
            f"(0, 1), got {list(levels)}"
        )
    metrics = tuple(data.get("metrics", Suite.metrics))
    for m in metrics:
        if not isinstance(m, str):
            raise SpecError(
                f"{where(path, text, 'metrics')}: metric names must be "
                f"strings, got {m!r}"
            )
        try:
            column(m, levels)
        except SpecError as exc:
            raise SpecError(f"{where(path, text, 'metrics')}: {exc}") from None
    if "lags" in data and data["lags"] not in LAG_MODES:
        raise SpecError(
            f"{where(path, text, 'lags')}: lags must be one of {list(LAG_MODES)} "
            f"(or absent: the presets' own lags), got {data['lags']!r}"
        )
    preset_seeds = data.get("preset_seeds", {})
    named = {p for ps, _ in grids for p in ps}
    for k, v in preset_seeds.items():
        if k not in named:
            raise SpecError(
                f"{where(path, text, k, 'preset_seeds')}: preset_seeds names "
                f"{k!r}, which is not a preset of this suite; presets: "
                f"{sorted(named)}"
            )
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise SpecError(
                f"{where(path, text, k, 'preset_seeds')}: preset_seeds.{k} must "
                f"be an integer >= 1, got {v!r}"
            )
    custom = _custom_datasets(path, text, data.get("custom_datasets", {}))
    from rgp_zoo.bench.presets import TEST_CENTRINGS

    if data.get("test_centring", "training") not in TEST_CENTRINGS:
        raise SpecError(
            f"{where(path, text, 'test_centring')}: test_centring must be one of "
            f"{list(TEST_CENTRINGS)}, got {data['test_centring']!r}"
        )
    _check_calibration(path, text, data)
    train = data.get("train", {})
    bad = set(train) - _BUDGET_KEYS
    if bad:
        k = sorted(bad)[0]
        raise SpecError(
            f"{where(path, text, k, 'train')}: unknown [train] key(s) "
            f"{sorted(bad)}; valid: {sorted(_BUDGET_KEYS)}"
        )
    try:
        budget = Budget(**train)
    except TypeError as exc:
        raise SpecError(f"{path}: [train]: {exc}") from None
    if budget.convergence is not None:
        from rgp_zoo.infer.config import ConfigError, Convergence

        try:
            Convergence(**budget.convergence)
        except (TypeError, ConfigError) as exc:
            raise SpecError(
                f"{where(path, text, 'convergence', 'train')}: [train] convergence: "
                f"{exc} (keys: window, min_gain, min_steps)"
            ) from None
    if budget.steps_factor <= 0 or (
        budget.max_steps is not None and budget.max_steps < 1
    ):
        raise SpecError(
            f"{where(path, text, 'train')}: [train] steps_factor must be "
            "> 0 and max_steps >= 1"
        )
    return Suite(
        name=data["name"],
        description=data.get("description", ""),
        grids=tuple(grids),
        seeds=data.get("seeds", 2),
        num_paths=data.get("num_paths", 50),
        horizon=data.get("horizon"),
        levels=levels,
        metrics=metrics,
        task_timeout_s=float(data.get("task_timeout_s", 600.0)),
        data_seed=data.get("data_seed", 0),
        budget=budget,
        lags=data.get("lags"),
        preset_seeds=dict(preset_seeds),
        custom_datasets=custom,
        restarts=data.get("restarts", 1),
        k_step=data.get("k_step"),
        test_centring=data.get("test_centring"),
        calibration=data.get("calibration"),
        calibration_fraction=data.get("calibration_fraction"),
        path=path,
    )


def _check_calibration(path, text, data: dict[str, Any]) -> None:  # noqa: ANN001
    """``calibration`` names a method; ``calibration_fraction`` only with tails."""
    from rgp_zoo.bench.calibration import (
        CALIBRATION_METHODS,
        CalibrationError,
        CalibrationSettings,
    )

    method = data.get("calibration")
    if "calibration" in data and method not in CALIBRATION_METHODS:
        raise SpecError(
            f"{where(path, text, 'calibration')}: calibration must be one of "
            f"{list(CALIBRATION_METHODS)} (or absent: no calibration), got "
            f"{method!r}"
        )
    if "calibration_fraction" in data:
        if method not in ("tail", "auto"):
            raise SpecError(
                f"{where(path, text, 'calibration_fraction')}: "
                "calibration_fraction applies to calibration = 'tail' or 'auto' "
                f"only, but calibration is {method!r}"
            )
        try:
            CalibrationSettings(method, data["calibration_fraction"])
        except CalibrationError as exc:
            raise SpecError(
                f"{where(path, text, 'calibration_fraction')}: {exc}"
            ) from None


def _custom_datasets(path, text, tables: dict[str, Any]) -> dict[str, Any]:  # noqa: ANN001
    from rgp_zoo.data.mocap.trials import AMCDatasetSpec, TrialSpecError

    out = {}
    for name, table in tables.items():
        if not isinstance(table, dict):
            raise SpecError(
                f"{where(path, text, name, 'custom_datasets')}: "
                f"[custom_datasets.{name}] must be a table, got {table!r}"
            )
        try:
            out[name] = AMCDatasetSpec.from_table(name, table)
        except (TrialSpecError, TypeError) as exc:
            raise SpecError(
                f"{where(path, text, name, 'custom_datasets')}: {exc}"
            ) from None
    return out


def load_suite(name_or_path: str | Path, dirs: list[Path] | None = None) -> Suite:
    """Load a suite by name (search path) or TOML path.

    Raises:
        UnknownSuiteError: no such suite (lists the valid names).
        SpecError: malformed file (file and line).
    """
    p = Path(name_or_path)
    if p.suffix == ".toml":
        if not p.is_file():
            raise UnknownSuiteError(f"suite file {str(p)!r} does not exist")
        path = p
    else:
        files = _suite_files(dirs)
        if str(name_or_path) not in files:
            raise UnknownSuiteError(
                f"unknown suite {str(name_or_path)!r}; valid names: {sorted(files)}"
            )
        path = files[str(name_or_path)]
    data, text = read_toml(path, SpecError)
    return parse_suite(data, path=path, text=text)


# ------------------------------------------------------------------ resolution
@dataclass
class SuitePlan:
    """A suite resolved against what is installed.

    Attributes:
        suite: the suite.
        presets: name → loaded preset (only those that resolved).
        architectures: preset name → architecture object.
        config_hashes: preset name → hash of its resolved configuration.
        datasets: dataset name → loaded ``Dataset`` (only those that loaded).
        groups: dataset name → group label (for report tables).
        pairs: runnable (preset, dataset) pairs.
        pair_presets: (preset, dataset) → the preset as run on that dataset (the
            suite's ``lags = "dataset"`` substituted; otherwise the preset itself).
        pair_hashes: (preset, dataset) → config hash of ``pair_presets``' entry.
        overrides: (preset, dataset) → the ``[config]`` fields the suite replaced.
        skipped: ``(preset, dataset, reason)`` for incompatible pairs.
        problems: exceptions that stop the suite from running as a whole.
        unavailable: dataset → why it did not load, for datasets that the
            ``only`` selection of :func:`check_suite` does not need (their pairs
            are left out of ``pairs``; not a problem).
    """

    suite: Suite
    presets: dict[str, Preset] = field(default_factory=dict)
    architectures: dict[str, Any] = field(default_factory=dict)
    config_hashes: dict[str, str] = field(default_factory=dict)
    datasets: dict[str, Any] = field(default_factory=dict)
    groups: dict[str, str] = field(default_factory=dict)
    pairs: list[tuple[str, str]] = field(default_factory=list)
    pair_presets: dict[tuple[str, str], Preset] = field(default_factory=dict)
    pair_hashes: dict[tuple[str, str], str] = field(default_factory=dict)
    overrides: dict[tuple[str, str], dict[str, Any]] = field(default_factory=dict)
    skipped: list[tuple[str, str, str]] = field(default_factory=list)
    problems: list[Exception] = field(default_factory=list)
    unavailable: dict[str, str] = field(default_factory=dict)

    def raise_for_problems(self) -> None:
        """Raise one error listing every problem (SpecError first)."""
        if not self.problems:
            return
        lines = "\n".join(f"  - {p}" for p in self.problems)
        kind = (
            SpecError
            if any(isinstance(p, SpecError | PresetError) for p in self.problems)
            else UnmetRequirementsError
        )
        raise kind(
            f"suite {self.suite.name!r} cannot run ({len(self.problems)} "
            f"problem(s)); nothing was trained:\n{lines}"
        )


def check_suite(
    suite: Suite,
    registries: Registries | None = None,
    *,
    preset_dirs: list[Path] | None = None,
    data_dir: str | None = None,
    load_data: bool = True,
    only: str | None = None,
    dataset_cache: dict[Any, Any] | None = None,
) -> SuitePlan:
    """Resolve every name of ``suite``; collect problems instead of raising.

    Args:
        suite: from :func:`load_suite`.
        registries: where to look architectures and datasets up.
        preset_dirs: extra preset folders searched first.
        data_dir: passed to dataset loaders.
        load_data: load the datasets (needed to run, and to tell whether their
            files are there; False only checks the names).
        only: the ``--only`` selection (:meth:`Suite.restrict`): a dataset that
            no selected pair needs is still loaded, but failing to load is no
            problem — it goes to :attr:`SuitePlan.unavailable` and its pairs are
            left out (``--only 'zero_velocity/gas_furnace'`` runs without the CMU
            files).
        dataset_cache: a dict shared between calls (``list`` checks every suite
            with one), so that each registry dataset is loaded once; keyed by
            name, data folder and seed.
    """
    reg = registries or Registries()
    plan = SuitePlan(suite)
    needed: set[str] | None = None
    if only:
        try:
            needed = {d for _, d in suite.restrict(only).pairs()}
        except SpecError as exc:
            plan.problems.append(exc)
    for name in suite.presets:
        try:
            preset = load_preset(name, preset_dirs)
        except (UnknownPresetError, PresetError) as exc:
            plan.problems.append(exc)
            continue
        try:
            arch = reg.get_architecture(preset.architecture)
        except KeyError as exc:
            plan.problems.append(
                UnmetRequirementsError(
                    f"preset {name!r} ({preset.path}) needs architecture "
                    f"{preset.architecture!r}: {exc}"
                )
            )
            continue
        except UnmetRequirementsError as exc:
            plan.problems.append(exc)
            continue
        try:
            plan.config_hashes[name] = preset.config_hash(arch, suite.budget)
        except PresetError as exc:
            plan.problems.append(exc)
            continue
        plan.presets[name] = preset
        plan.architectures[name] = arch
    try:
        known = set(reg.list_datasets())
    except UnmetRequirementsError as exc:
        plan.problems.append(exc)
        known = None
    if known is not None:
        known |= set(suite.custom_datasets)
    for name in suite.datasets:
        optional = needed is not None and name not in needed
        if name in suite.custom_datasets:
            _load_custom(plan, name, data_dir, load_data, optional)
            continue
        if known is not None and name not in known:
            plan.problems.append(
                SpecError(f"unknown dataset {name!r}; valid names: {sorted(known)}")
            )
            continue
        if known is None:
            continue
        try:
            info = reg.dataset_info(name)
            plan.groups[name] = str(getattr(info, "group", "") or "")
        except Exception:  # noqa: BLE001 - a registry without info: no groups
            plan.groups[name] = ""
        if load_data:
            _load_into(
                plan,
                name,
                lambda n=name: reg.load_dataset(
                    n, data_dir=data_dir, seed=suite.data_seed
                ),
                optional=optional,
                cache=dataset_cache,
                key=(reg.datasets, name, str(data_dir), suite.data_seed),
            )
    if not load_data:
        return plan
    from rgp_zoo.models.base import IncompatibleDataError

    for p, d in suite.pairs():
        if p not in plan.presets or d not in plan.datasets:
            continue
        arch, preset = plan.architectures[p], plan.presets[p]
        changes = _lag_overrides(suite, arch, plan.datasets[d])
        if changes:
            preset = dataclasses.replace(preset, config={**preset.config, **changes})
        if suite.test_centring and preset.protocol.test_centring is None:
            preset = dataclasses.replace(
                preset,
                protocol=dataclasses.replace(
                    preset.protocol, test_centring=suite.test_centring
                ),
            )
            changes = {**changes, "test_centring": suite.test_centring}
        try:
            config = preset.build_config(arch)
            arch.check_data(plan.datasets[d].train, config)
        except IncompatibleDataError as exc:
            plan.skipped.append((p, d, str(exc)))
            continue
        except PresetError as exc:
            plan.problems.append(PresetError(f"{exc} (on dataset {d!r})"))
            continue
        plan.pairs.append((p, d))
        plan.pair_presets[p, d] = preset
        plan.pair_hashes[p, d] = (
            preset.config_hash(arch, suite.budget) if changes else plan.config_hashes[p]
        )
        if changes:
            plan.overrides[p, d] = changes
    return plan


def _load_into(
    plan: SuitePlan,
    name: str,
    load: Callable[[], Any],
    *,
    optional: bool = False,
    cache: dict[Any, Any] | None = None,
    key: Any = None,
) -> None:
    """``load()`` into ``plan.datasets[name]``; problems collected, not raised.

    An ``optional`` dataset that fails goes to ``plan.unavailable`` instead.
    ``cache[key]`` holds the dataset or the exception of an earlier call.
    """
    if cache is not None and key in cache:
        got = cache[key]
    else:
        try:
            got = load()
        except Exception as exc:  # noqa: BLE001 - reported below
            got = exc
        if cache is not None:
            cache[key] = got
    if not isinstance(got, Exception):
        plan.datasets[name] = got
        return
    if isinstance(got, FileNotFoundError):  # DatasetNotFoundError: what to fetch
        problem = UnmetRequirementsError(f"dataset {name!r} is not available: {got}")
    else:
        problem = UnmetRequirementsError(
            f"dataset {name!r} failed to load: {type(got).__name__}: {got}"
        )
    if optional:
        plan.unavailable[name] = str(problem)
    else:
        plan.problems.append(problem)


def _load_custom(
    plan: SuitePlan, name: str, data_dir: str | None, load: bool, optional: bool
) -> None:
    """A suite-defined dataset into ``plan`` (problems collected, not raised)."""
    from rgp_zoo.data.mocap.trials import load_amc_dataset

    plan.groups[name] = "mocap"
    if load:
        spec = plan.suite.custom_datasets[name]
        _load_into(
            plan, name, lambda: load_amc_dataset(spec, data_dir), optional=optional
        )


def _lag_overrides(suite: Suite, architecture: Any, dataset: Any) -> dict[str, int]:
    """``{lag_y, lag_u}`` from the dataset when the suite asks for it (else empty)."""
    if suite.lags != "dataset":
        return {}
    lags = getattr(dataset, "recommended_lags", None)
    names = {f.name for f in dataclasses.fields(architecture.Config)}
    if lags is None or not {"lag_y", "lag_u"} <= names:
        return {}
    return {"lag_y": int(lags[0]), "lag_u": int(lags[1])}
