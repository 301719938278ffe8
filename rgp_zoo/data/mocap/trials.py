"""Datasets from any CMU AMC trials: training and test lists across subjects.

A dataset of this kind names its trials as ``"SS_TT"`` (subject, trial), e.g.
``"35_01"`` or ``"02_01"``; each is read from ``root/cmu/subjectSS/SS_TT.amc`` with
*its own subject's* skeleton ``root/cmu/subjectSS/SS.asf`` (bone lengths and
pelvis height differ between people), in the depth-first skeleton channel order
the other CMU datasets use, every ``every``-th frame of the 120 Hz originals, with
Euler angles unwrapped in time (:mod:`rgp_zoo.data.mocap.angles`).

Channels are matched *by name* against the first training trial's: a subject
whose skeleton has other degrees of freedom (or another order) is refused with
:class:`ChannelOrderError` naming the channel, never silently misaligned.

In a suite TOML (``python -m rgp_zoo.bench``)::

    [custom_datasets.walk_35_to_02]
    kind = "amc"
    train = ["35_01", "35_02", "35_03", "35_04"]
    test = ["35_05", "35_06", "35_07", "35_08", "02_01"]
    every = 4            # 30 Hz
    label = "walk"       # Sequence.label of every trial (class statistics)

and in Python: ``load_amc_dataset(AMCDatasetSpec(name=..., train=..., test=...),
data_dir)``. :func:`fetch_amc_dataset` downloads what a spec names.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rgp_zoo.data.errors import DataValidationError
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = [
    "AMCDatasetSpec",
    "CATALOGUES",
    "ChannelOrderError",
    "TrialSpecError",
    "fetch_amc_dataset",
    "load_amc_dataset",
    "parse_trial",
    "subject_of",
]

_TRIAL = re.compile(r"^(\d{1,3})_(\d{1,3})$")


def _trials(subject: int, numbers: Iterable[int]) -> tuple[str, ...]:
    return tuple(f"{subject:02d}_{n:02d}" for n in numbers)


# Plain walking trials of the CMU database (its index's descriptions: "walk"),
# for cross-subject tests on whatever of them a data folder holds.
CATALOGUES: dict[str, tuple[str, ...]] = {
    "cmu_walks": (
        *_trials(2, (1, 2)),
        *_trials(5, (1,)),
        *_trials(6, (1,)),
        *_trials(7, range(1, 12)),
        *_trials(8, range(1, 12)),
        *_trials(12, range(1, 4)),
        *_trials(35, (*range(1, 13), 15, 16, *range(28, 35))),
        *_trials(38, (1, 2)),
    ),
}


class TrialSpecError(ValueError):
    """A trial name or dataset spec that cannot be read (says which and why)."""


class ChannelOrderError(DataValidationError):
    """A trial's channels differ from the training set's (names the channel)."""


def parse_trial(name: str) -> tuple[int, int]:
    """``"02_01"`` → ``(2, 1)``.

    Raises:
        TrialSpecError: not of the form ``SS_TT`` with decimal numbers.
    """
    m = _TRIAL.match(str(name))
    if not m:
        raise TrialSpecError(
            f"trial {name!r} is not of the form 'SS_TT' (subject_trial, e.g. '35_01')"
        )
    return int(m.group(1)), int(m.group(2))


def subject_of(sequence_name: str) -> str:
    """The subject part of a trial name (``"02_01"`` → ``"02"``)."""
    return str(sequence_name).split("_", 1)[0]


@dataclass(frozen=True, kw_only=True)
class AMCDatasetSpec:
    """A dataset of AMC trials (see the module docstring).

    Attributes:
        name: dataset name (table rows, results).
        train: training trials ``"SS_TT"``.
        test: test trials.
        every: keep every ``every``-th frame of the 120 Hz originals (≥ 1).
        label: the class label of every sequence (``None``: unlabelled).
        unwrap: unwrap Euler angles in time.
        description: one line (default: generated from the lists).
        test_if_present: trials added to ``test`` when their AMC file (and
            their subject's ASF) is in the data folder and they are not in
            ``train``/``test``: a list, or the name of a catalogue
            (:data:`CATALOGUES`, e.g. ``"cmu_walks"``), of which only the
            trials of subjects absent from ``train`` are taken (other people).
    """

    name: str
    train: tuple[str, ...]
    test: tuple[str, ...]
    every: int = 4
    label: str | None = None
    unwrap: bool = True
    description: str = ""
    test_if_present: tuple[str, ...] | str = ()

    def __post_init__(self) -> None:
        extra = self.test_if_present
        if isinstance(extra, str):
            if extra not in CATALOGUES:
                raise TrialSpecError(
                    f"dataset {self.name!r}: unknown catalogue {extra!r} in "
                    f"test_if_present; known: {sorted(CATALOGUES)}"
                )
            own = {parse_trial(t)[0] for t in self.train}
            extra = [t for t in CATALOGUES[extra] if parse_trial(t)[0] not in own]
        object.__setattr__(self, "test_if_present", tuple(str(t) for t in extra))
        for t in self.test_if_present:
            parse_trial(t)
        for key in ("train", "test"):
            value = getattr(self, key)
            if isinstance(value, str) or not isinstance(value, Iterable):
                raise TrialSpecError(
                    f"dataset {self.name!r}: {key} must be a list of trial names, "
                    f"got {value!r}"
                )
            object.__setattr__(self, key, tuple(str(v) for v in value))
            if not getattr(self, key):
                raise TrialSpecError(f"dataset {self.name!r}: {key} is empty")
            for t in getattr(self, key):
                parse_trial(t)
        both = set(self.train) & set(self.test)
        if both:
            raise TrialSpecError(
                f"dataset {self.name!r}: trials {sorted(both)} are in both train "
                "and test"
            )
        if isinstance(self.every, bool) or not isinstance(self.every, int) or (
            self.every < 1
        ):
            raise TrialSpecError(
                f"dataset {self.name!r}: every must be an integer >= 1, got "
                f"{self.every!r}"
            )

    @property
    def subjects(self) -> tuple[int, ...]:
        """Every subject named, in first-mention order."""
        return tuple(
            dict.fromkeys(parse_trial(t)[0] for t in (*self.train, *self.test))
        )

    def identity(self) -> dict[str, Any]:
        """What the loaded data depends on (for suite hashes)."""
        return {
            "kind": "amc", "train": list(self.train), "test": list(self.test),
            "every": self.every, "label": self.label, "unwrap": self.unwrap,
            **({"test_if_present": list(self.test_if_present)}
               if self.test_if_present else {}),
        }

    def present_extras(self, root: Path) -> tuple[str, ...]:
        """The ``test_if_present`` trials whose files are under ``root``."""
        named = {*self.train, *self.test}
        out = []
        for t in self.test_if_present:
            s, n = parse_trial(t)
            folder = root / "cmu" / f"subject{s:02d}"
            if t in named or not (folder / f"{s:02d}.asf").is_file():
                continue
            if (folder / f"{s:02d}_{n:02d}.amc").is_file():
                out.append(t)
        return tuple(out)

    @classmethod
    def from_table(cls, name: str, table: dict[str, Any]) -> AMCDatasetSpec:
        """Build from a suite's ``[custom_datasets.NAME]`` table.

        Raises:
            TrialSpecError: unknown keys, a kind other than ``"amc"``, bad values.
        """
        allowed = {
            "kind", "train", "test", "every", "label", "unwrap", "description",
            "test_if_present",
        }
        unknown = set(table) - allowed
        if unknown:
            raise TrialSpecError(
                f"dataset {name!r}: unknown key(s) {sorted(unknown)}; valid: "
                f"{sorted(allowed)}"
            )
        if table.get("kind") != "amc":
            raise TrialSpecError(
                f"dataset {name!r}: kind must be \"amc\", got {table.get('kind')!r}"
            )
        kw = {k: v for k, v in table.items() if k != "kind"}
        return cls(name=name, **kw)


def _sequences(
    root: Path, trials: tuple[str, ...], spec: AMCDatasetSpec, skeletons: dict
) -> list[Sequence]:
    from rgp_zoo.data.mocap.cmu import cmu_raw_sequences

    out = []
    for t in trials:
        subject, trial = parse_trial(t)
        (seq,), skel = cmu_raw_sequences(
            root, subject, [trial], every=spec.every, unwrap=spec.unwrap
        )
        skeletons.setdefault(f"{subject:02d}", skel)
        out.append(replace(seq, label=spec.label))
    return out


def check_channels(reference: Sequence, sequences: Iterable[Sequence]) -> None:
    """Every sequence has the reference's channels, by name and in order.

    Raises:
        ChannelOrderError: names the first channel that differs and both trials.
    """
    ref = tuple(reference.y_names)
    for s in sequences:
        names = tuple(s.y_names)
        if names == ref:
            continue
        for i, (a, b) in enumerate(zip(ref, names, strict=False)):
            if a != b:
                raise ChannelOrderError(
                    f"trial {s.name!r}: channel {i} is {b!r} where the training "
                    f"trial {reference.name!r} has {a!r}; the subjects' skeletons "
                    "declare other degrees of freedom or another order"
                )
        missing = ref[len(names):] or names[len(ref):]
        raise ChannelOrderError(
            f"trial {s.name!r} has {len(names)} channels, the training trial "
            f"{reference.name!r} has {len(ref)}; first unmatched channel: "
            f"{missing[0]!r}"
        )


def load_amc_dataset(spec: AMCDatasetSpec, data_dir: str | Path | None = None) -> Any:
    """Load a :class:`~rgp_zoo.data.registry.Dataset` from ``spec``'s trials.

    Args:
        spec: the trial lists and options.
        data_dir: data directory (default ``$RGP_ZOO_DATA``, then the cache).

    Returns:
        A ``Dataset`` whose ``skeleton`` is the first training subject's;
        ``meta["skeletons"]`` maps each subject (``"02"``) to its own skeleton and
        ``meta["subjects"]`` lists each test sequence's subject.

    Raises:
        DatasetNotFoundError: files missing (says which and how to fetch them).
        ChannelOrderError: a trial's channels differ from the training set's.
    """
    from rgp_zoo.data.mocap.channels import ROOT_CHANNELS
    from rgp_zoo.data.registry import Dataset, resolve_data_dir

    root = resolve_data_dir(data_dir)
    skeletons: dict[str, Any] = {}
    train = _sequences(root, spec.train, spec, skeletons)
    test = _sequences(root, (*spec.test, *spec.present_extras(root)), spec, skeletons)
    check_channels(train[0], [*train[1:], *test])
    first = f"{parse_trial(spec.train[0])[0]:02d}"
    return Dataset(
        name=spec.name,
        train=SequenceBatch(train),
        test=SequenceBatch(test),
        description=spec.description
        or f"AMC trials: train {', '.join(spec.train)}; test {', '.join(spec.test)}",
        frame_rate=120.0 / spec.every,
        skeleton=skeletons[first],
        meta={
            "root_channels": ROOT_CHANNELS,
            "units": "root translation in ASF length units, angles in degrees",
            "control": "root delta of the per-sequence-normalised root (eq. 4.2)",
            "source": "raw AMC, each subject with its own ASF",
            "sample_every": spec.every,
            "skeletons": skeletons,
            "subjects": [subject_of(s.name) for s in test],
            "spec": spec.identity(),
        },
    )


def fetch_amc_dataset(
    spec: AMCDatasetSpec, data_dir: str | Path | None = None, **kwargs: Any
) -> list[Path]:
    """Download every file ``spec`` names (each subject's ASF and its trials).

    Args:
        spec: the dataset.
        data_dir: where to put them (default as :func:`load_amc_dataset`).
        **kwargs: passed to :func:`rgp_zoo.data.mocap.download.download_cmu`
            (``base_url``, ``timeout`` …).

    Returns:
        The paths written or verified.
    """
    from rgp_zoo.data.mocap.download import download_cmu
    from rgp_zoo.data.registry import resolve_data_dir

    root = resolve_data_dir(data_dir)
    by_subject: dict[int, list[int]] = {}
    for t in (*spec.train, *spec.test):
        s, n = parse_trial(t)
        by_subject.setdefault(s, []).append(n)
    paths: list[Path] = []
    for subject, trials in by_subject.items():
        paths.extend(download_cmu(subject, trials, root, **kwargs))
    return paths
