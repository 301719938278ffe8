"""Dataset registry: a name → loader returning a :class:`Dataset`.

Groups: ``toy`` (``sine``, ``noisy_sine``, ``toy_control``; no files, seeded),
``mocap`` (``cmu_walk``, ``cmu_run``, ``cmu_walk_run``, ``cmu_golf``,
``cmu_jump``) and ``sysid`` (``actuator``, ``ballbeam``, ``drive``, ``dryer``,
``flutter``, ``gas_furnace``, ``tank``, ``cascaded_tanks``).

Data directory: the ``data_dir`` argument, else ``$RGP_ZOO_DATA``, else the cache
folder ``$XDG_CACHE_HOME/rgp_zoo`` (``~/.cache/rgp_zoo``). The project's
``../shared/data`` is just one such directory. Layout inside it:
``cmu/subjectNN/NN.asf|NN_TT.amc``, ``cmu/processed/cmu35WalkJog.mat``,
``sysid/...`` (see :mod:`rgp_zoo.data.sysid`).

Mocap datasets (``y (T, 62)`` raw, depth-first skeleton order; ``u (T, 6)``
root-delta control from the per-sequence-normalised root, thesis eq. 4.2):

* ``cmu_walk`` — subject 35 walks, train 01–04, test 05–08, every 4th frame (30 Hz,
  as the thesis; the 90/102/107/109-frame training lengths match RGP's models).
* ``cmu_run`` — subject 35 jogs from ``cmu35WalkJog.mat`` (the only source of the
  jog trials): train 17–20 (18 is the .mat's test jog), test 21–24, 30 Hz. The
  thesis used 60 Hz for running; the .mat holds only every 4th frame.
* ``cmu_walk_run`` — both, concatenated (walk first); ``meta["classes"]`` labels
  each sequence ``"walk"`` or ``"run"`` (train and test: ``meta["test_classes"]``).
* ``cmu_golf`` — subject 64 swings, train 01–08, test 09–10, every 3rd frame (40 Hz).
* ``cmu_jump`` — subject 118 jumps, train 01–25, test 26–30, every 4th frame
  (30 Hz; the rate is this project's choice, as for walking).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rgp_zoo.data import toy
from rgp_zoo.data.mocap.channels import ROOT_CHANNELS
from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.data.sysid import SYSID, load_sysid

if TYPE_CHECKING:
    from rgp_zoo.data.mocap.skeleton import Skeleton

__all__ = [
    "default_cache_dir",
    "Dataset",
    "DatasetSpec",
    "UnknownDatasetError",
    "dataset_info",
    "list_datasets",
    "load_dataset",
    "resolve_data_dir",
]

DATA_ENV = "RGP_ZOO_DATA"


def default_cache_dir() -> Path:
    """Return the cache folder ``$XDG_CACHE_HOME/rgp_zoo`` (``~/.cache/rgp_zoo``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rgp_zoo"


@dataclass(frozen=True)
class Dataset:
    """A loaded dataset: train and test sequences plus what models need to know.

    Attributes:
        name: registry name.
        train, test: the splits.
        description: one line.
        frame_rate: Hz, or ``None`` when unknown.
        recommended_lags: ``(L_y, L_u)`` from the literature, or ``None``.
        skeleton: the ASF skeleton (mocap only).
        meta: extras, e.g. ``{"root_channels": (0, …, 5), "classes": (…)}``.

    """

    name: str
    train: SequenceBatch
    test: SequenceBatch
    description: str
    frame_rate: float | None = None
    recommended_lags: tuple[int, int] | None = None
    skeleton: Skeleton | None = None
    meta: dict = field(default_factory=dict)


@dataclass(frozen=True)
class DatasetSpec:
    """What the registry knows about a dataset without loading it."""

    name: str
    description: str
    needs_files: bool
    has_control: bool
    group: str  # "toy" | "mocap" | "sysid"


class UnknownDatasetError(KeyError):
    """A dataset name that is not registered; the message lists the valid names."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def resolve_data_dir(data_dir: str | Path | None = None) -> Path:
    """``data_dir``, else ``$RGP_ZOO_DATA``, else the cache folder (not created)."""
    if data_dir is not None:
        return Path(data_dir).expanduser()
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser()
    return default_cache_dir()


# ----------------------------------------------------------------------------------
# loaders: (root, seed) -> Dataset
# ----------------------------------------------------------------------------------
_Loader = Callable[[Path, int], Dataset]


def _mocap_meta(every: int | None, source: str, **extra: object) -> dict:
    meta = {
        "root_channels": ROOT_CHANNELS,
        "channel_order": "skeleton depth-first (thesis / cmu35WalkJog.mat)",
        "units": "root translation in ASF length units, angles in degrees",
        "control": "root delta of the per-sequence-normalised root (thesis eq. 4.2)",
        "source": source,
    }
    if every is not None:
        meta["sample_every"] = every
        meta["source_frame_rate"] = 120.0
    meta.update(extra)
    return meta


def _raw_cmu(
    name: str, subject: int, train: range, test: range, every: int, description: str
) -> _Loader:
    def load(root: Path, seed: int) -> Dataset:
        from rgp_zoo.data.mocap.cmu import cmu_raw_sequences

        seqs, skel = cmu_raw_sequences(root, subject, [*train, *test], every=every)
        n = len(train)
        return Dataset(
            name=name,
            train=SequenceBatch(seqs[:n]),
            test=SequenceBatch(seqs[n:]),
            description=description,
            frame_rate=120.0 / every,
            skeleton=skel,
            meta=_mocap_meta(every, f"raw AMC, subject {subject}"),
        )

    return load


def _skeleton35(root: Path) -> Skeleton | None:
    from rgp_zoo.data.errors import DatasetNotFoundError
    from rgp_zoo.data.mocap.cmu import cmu_skeleton

    try:
        return cmu_skeleton(root, 35)
    except DatasetNotFoundError:
        return None


_RUN_TRAIN, _RUN_TEST = (17, 18, 19, 20), (21, 22, 23, 24)
_WALK_TRAIN, _WALK_TEST = range(1, 5), range(5, 9)


def _cmu_run(root: Path, seed: int) -> Dataset:
    from rgp_zoo.data.mocap.cmu import cmu35_mat_sequences

    return Dataset(
        name="cmu_run",
        train=SequenceBatch(cmu35_mat_sequences(root, _RUN_TRAIN)),
        test=SequenceBatch(cmu35_mat_sequences(root, _RUN_TEST)),
        description=_DESCRIPTIONS["cmu_run"],
        frame_rate=30.0,
        skeleton=_skeleton35(root),
        meta=_mocap_meta(
            None, "processed/cmu35WalkJog.mat (every 4th frame)", thesis_frame_rate=60.0
        ),
    )


def _cmu_walk_run(root: Path, seed: int) -> Dataset:
    from dataclasses import replace

    walk = _LOADERS["cmu_walk"](root, seed)
    run = _cmu_run(root, seed)
    train = SequenceBatch([*(replace(s, label="walk") for s in walk.train),
                           *(replace(s, label="run") for s in run.train)])
    test = SequenceBatch([*(replace(s, label="walk") for s in walk.test),
                          *(replace(s, label="run") for s in run.test)])
    return Dataset(
        name="cmu_walk_run",
        train=train,
        test=test,
        description=_DESCRIPTIONS["cmu_walk_run"],
        frame_rate=30.0,
        skeleton=walk.skeleton,
        meta=_mocap_meta(
            4,
            "raw AMC (walk) + processed/cmu35WalkJog.mat (run)",
            classes=("walk",) * len(walk.train) + ("run",) * len(run.train),
            test_classes=("walk",) * len(walk.test) + ("run",) * len(run.test),
        ),
    )


def _toy(
    name: str, fn: Callable[[int], tuple[SequenceBatch, SequenceBatch]]
) -> _Loader:
    def load(root: Path, seed: int) -> Dataset:
        train, test = fn(seed)
        return Dataset(
            name=name,
            train=train,
            test=test,
            description=_DESCRIPTIONS[name],
            meta={"seed": seed},
        )

    return load


def _sysid(name: str) -> _Loader:
    def load(root: Path, seed: int) -> Dataset:
        train, test = load_sysid(name, root)
        spec = SYSID[name]
        return Dataset(
            name=name,
            train=train,
            test=test,
            description=spec.description,
            frame_rate=train[0].frame_rate,
            recommended_lags=spec.lags,
            meta={"file": str(spec.file), "n_train": spec.n_train},
        )

    return load


_DESCRIPTIONS: dict[str, str] = {
    "sine": "the thesis sine (T=200, period 20); test is a phase-shifted copy",
    "noisy_sine": "the thesis sine with i.i.d. N(0, 0.1^2) noise",
    "toy_control": "2-output nonlinear toy system driven by a smooth random control",
    "cmu_walk": "CMU subject 35 walking: train 01-04, test 05-08, 30 Hz, 62 channels",
    "cmu_run": "CMU subject 35 jogging (cmu35WalkJog.mat): train 17-20, test 21-24, "
    "30 Hz (thesis: 60 Hz)",
    "cmu_walk_run": "cmu_walk and cmu_run together for the mixed model, with class "
    "labels in meta",
    "cmu_golf": "CMU subject 64 golf swings: train 01-08, test 09-10, 40 Hz",
    "cmu_jump": "CMU subject 118 jumps: train 01-25, test 26-30, 30 Hz",
}
_DESCRIPTIONS |= {k: s.description for k, s in SYSID.items()}

_LOADERS: dict[str, _Loader] = {
    "sine": _toy("sine", toy.sine),
    "noisy_sine": _toy("noisy_sine", toy.noisy_sine),
    "toy_control": _toy("toy_control", toy.toy_control),
    "cmu_walk": _raw_cmu(
        "cmu_walk", 35, _WALK_TRAIN, _WALK_TEST, 4, _DESCRIPTIONS["cmu_walk"]
    ),
    "cmu_run": _cmu_run,
    "cmu_walk_run": _cmu_walk_run,
    "cmu_golf": _raw_cmu(
        "cmu_golf", 64, range(1, 9), range(9, 11), 3, _DESCRIPTIONS["cmu_golf"]
    ),
    "cmu_jump": _raw_cmu(
        "cmu_jump", 118, range(1, 26), range(26, 31), 4, _DESCRIPTIONS["cmu_jump"]
    ),
    **{k: _sysid(k) for k in SYSID},
}

_SPECS: dict[str, DatasetSpec] = {
    **{
        k: DatasetSpec(k, _DESCRIPTIONS[k], False, k == "toy_control", "toy")
        for k in ("sine", "noisy_sine", "toy_control")
    },
    **{
        k: DatasetSpec(k, _DESCRIPTIONS[k], True, True, "mocap")
        for k in ("cmu_walk", "cmu_run", "cmu_walk_run", "cmu_golf", "cmu_jump")
    },
    **{k: DatasetSpec(k, _DESCRIPTIONS[k], True, True, "sysid") for k in SYSID},
}


def list_datasets() -> list[str]:
    """Return the registered dataset names, in registry order (toy, mocap, sysid)."""
    return list(_LOADERS)


def dataset_info(name: str) -> DatasetSpec:
    """Return the :class:`DatasetSpec` of ``name`` (no files are read).

    Raises:
        UnknownDatasetError: unknown name; the message lists the valid ones.

    """
    _check_name(name)
    return _SPECS[name]


def _check_name(name: str) -> None:
    if name not in _LOADERS:
        raise UnknownDatasetError(
            f"unknown dataset {name!r}; valid names: {', '.join(_LOADERS)}"
        )


def load_dataset(
    name: str, *, data_dir: str | Path | None = None, seed: int = 0
) -> Dataset:
    """Load a registered dataset.

    Args:
        name: one of :func:`list_datasets`.
        data_dir: data directory (default ``$RGP_ZOO_DATA``, then the cache
            folder); ignored by the toy datasets.
        seed: passed to the toy generators; the real datasets ignore it.

    Raises:
        UnknownDatasetError: unknown name (lists the valid ones).
        DatasetNotFoundError: files missing; the message says which, where, and how
            to get them.

    """
    _check_name(name)
    return _LOADERS[name](resolve_data_dir(data_dir), seed)
