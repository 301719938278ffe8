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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rgp_zoo.bench.columns import COLUMNS, DEFAULT_LEVELS, Column, column
from rgp_zoo.bench.errors import (
    PresetError,
    SpecError,
    UnknownPresetError,
    UnmetRequirementsError,
)
from rgp_zoo.bench.presets import Preset, load_preset
from rgp_zoo.bench.registries import Registries
from rgp_zoo.bench.suites import (
    LAG_MODES,
    Suite,
    default_suite_dirs,
    list_suites,
    load_suite,
    parse_suite,
)

__all__ = [
    "COLUMNS",
    "DEFAULT_LEVELS",
    "LAG_MODES",
    "Column",
    "Registries",
    "Suite",
    "SuitePlan",
    "check_suite",
    "column",
    "default_suite_dirs",
    "list_suites",
    "load_suite",
    "parse_suite",
]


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
    _resolve_presets(plan, reg, preset_dirs)
    _resolve_datasets(plan, reg, data_dir, load_data, needed, dataset_cache)
    if not load_data:
        return plan
    _resolve_pairs(plan)
    return plan


def _resolve_presets(
    plan: SuitePlan, reg: Registries, preset_dirs: list[Path] | None
) -> None:
    """Load each preset and its architecture into ``plan`` (or note the problem)."""
    suite = plan.suite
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


def _resolve_datasets(
    plan: SuitePlan,
    reg: Registries,
    data_dir: str | None,
    load_data: bool,
    needed: set[str] | None,
    dataset_cache: dict[Any, Any] | None,
) -> None:
    """Check each dataset name, note its group, load it (see :func:`check_suite`)."""
    suite = plan.suite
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


def _resolve_pairs(plan: SuitePlan) -> None:
    """Every (preset, dataset) pair with its per-dataset settings, or why it is out."""
    suite = plan.suite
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
