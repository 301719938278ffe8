"""Suite files: parse and validate one TOML suite (names not yet resolved).

The format is in :mod:`rgp_zoo.bench.spec`; :func:`load_suite` finds a suite by
name or path and :func:`parse_suite` checks its keys, types and values, raising
:class:`~rgp_zoo.bench.errors.SpecError` with ``FILE:LINE``.
"""

from __future__ import annotations

import dataclasses
import fnmatch
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from rgp_zoo.bench._toml import read_toml, where
from rgp_zoo.bench.columns import DEFAULT_LEVELS, column
from rgp_zoo.bench.errors import SpecError, UnknownSuiteError
from rgp_zoo.bench.presets import Budget, canonical_hash

__all__ = [
    "LAG_MODES",
    "Suite",
    "default_suite_dirs",
    "list_suites",
    "load_suite",
    "parse_suite",
]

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
    "restart_pooling": str,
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
        restart_pooling: what the starts forecast with: ``"best"`` the start of
            best training ELBO alone, ``"ensemble"`` the pooled sample paths of
            every start (:func:`rgp_zoo.bench.forecasting.predict_pooled`;
            ``--restart-pooling`` overrides).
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
    restart_pooling: str = "best"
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
        if self.restart_pooling != "best":  # only when set: old hashes stay valid
            out["restart_pooling"] = self.restart_pooling
        if self.k_step is not None:
            out["k_step"] = self.k_step
        settings = self.calibration_settings
        if settings is not None:
            out.update(settings.identity())
        return out

    def check_restart_pooling(self) -> None:
        """Refuse an unknown ``restart_pooling`` or an ensemble short of paths.

        For suites changed after parsing (``--restarts``, ``--restart-pooling``).

        Raises:
            SpecError: see :func:`rgp_zoo.bench.forecasting.check_restart_pooling`.
        """
        from rgp_zoo.bench.forecasting import check_restart_pooling
        from rgp_zoo.models.base import ConfigError

        try:
            check_restart_pooling(self.restart_pooling, self.restarts, self.num_paths)
        except ConfigError as exc:
            raise SpecError(f"suite {self.name!r}: {exc}") from None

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
    _check_keys(path, text, data)
    grids = _grids(path, text, data)
    _check_counts(path, text, data)
    levels, metrics = _levels_and_metrics(path, text, data)
    preset_seeds = _preset_seeds(path, text, data, grids)
    custom = _custom_datasets(path, text, data.get("custom_datasets", {}))
    from rgp_zoo.bench.presets import TEST_CENTRINGS

    if data.get("test_centring", "training") not in TEST_CENTRINGS:
        raise SpecError(
            f"{where(path, text, 'test_centring')}: test_centring must be one of "
            f"{list(TEST_CENTRINGS)}, got {data['test_centring']!r}"
        )
    _check_calibration(path, text, data)
    _check_restart_pooling(path, text, data)
    budget = _budget(path, text, data)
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
        restart_pooling=data.get("restart_pooling", "best"),
        k_step=data.get("k_step"),
        test_centring=data.get("test_centring"),
        calibration=data.get("calibration"),
        calibration_fraction=data.get("calibration_fraction"),
        path=path,
    )


def _check_keys(path, text, data: dict[str, Any]) -> None:  # noqa: ANN001
    """Every key known and of its type; ``name`` present and the file's stem."""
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


def _grids(  # noqa: ANN202
    path,  # noqa: ANN001
    text,  # noqa: ANN001
    data: dict[str, Any],
):
    """The suite's ``(presets, datasets)`` grids: the top-level one, then [[grid]]."""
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
    return grids


def _check_counts(path, text, data: dict[str, Any]) -> None:  # noqa: ANN001
    """Counts at least 1, the horizon at least 1, the time limit positive."""
    for k in ("seeds", "num_paths", "restarts", "k_step"):
        if k in data and data[k] < 1:
            raise SpecError(f"{where(path, text, k)}: {k} must be >= 1, got {data[k]}")
    if "horizon" in data and data["horizon"] < 1:
        raise SpecError(f"{where(path, text, 'horizon')}: horizon must be >= 1")
    if "task_timeout_s" in data and data["task_timeout_s"] <= 0:
        raise SpecError(f"{where(path, text, 'task_timeout_s')}: must be > 0")


def _levels_and_metrics(  # noqa: ANN202
    path,  # noqa: ANN001
    text,  # noqa: ANN001
    data: dict[str, Any],
):
    """Coverage levels in (0, 1) and metric names that are columns at them."""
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
    return levels, metrics


def _preset_seeds(  # noqa: ANN202
    path,  # noqa: ANN001
    text,  # noqa: ANN001
    data: dict[str, Any],
    grids: list,
):
    """The ``lags`` mode checked, and ``preset_seeds`` (presets of the suite, ≥ 1)."""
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
    return preset_seeds


def _budget(path, text, data: dict[str, Any]) -> Budget:  # noqa: ANN001
    """The ``[train]`` table as a :class:`~rgp_zoo.bench.presets.Budget`."""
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
    return budget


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


def _check_restart_pooling(path, text, data: dict[str, Any]) -> None:  # noqa: ANN001
    """``restart_pooling`` names a rule; an ensemble has a path for every start."""
    from rgp_zoo.bench.forecasting import check_restart_pooling
    from rgp_zoo.models.base import ConfigError

    try:
        check_restart_pooling(
            data.get("restart_pooling", "best"),
            data.get("restarts", 1),
            data.get("num_paths", Suite.num_paths),
        )
    except ConfigError as exc:
        raise SpecError(f"{where(path, text, 'restart_pooling')}: {exc}") from None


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
