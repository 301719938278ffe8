"""CMU motion-capture sequences for the dataset registry.

Files are looked up under a data directory ``root``:
``root/cmu/subjectNN/NN.asf``, ``root/cmu/subjectNN/NN_TT.amc`` (raw, 120 Hz) and
``root/cmu/processed/cmu35WalkJog.mat`` (GPmat's subject-35 walk/jog set, every 4th
frame, 30 Hz, depth-first skeleton order).

Every sequence has ``y (T, 62)``: the channels in the depth-first skeleton order
of the thesis (:data:`~rgp_zoo.data.mocap.channels.CMU_SKELETON_BONE_ORDER`),
raw units (root translation in ASF length units, angles in degrees; normalisation
is the protocol layer's job), named ``"root.tx"``, ``"lfemur.rx"``…; and
``u (T, 6)``: the root-delta control (thesis eq. 4.2) computed from the
per-sequence-normalised root — see :func:`~rgp_zoo.data.mocap.control.
root_delta_control`, which the protocol layer can call again with global
statistics.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from rgp_zoo.data.errors import DatasetNotFoundError
from rgp_zoo.data.mocap.amc import CMU_FRAME_RATE, read_amc, sample_every
from rgp_zoo.data.mocap.angles import unwrap_angles
from rgp_zoo.data.mocap.asf import read_asf
from rgp_zoo.data.mocap.channels import CMU_SKELETON_BONE_ORDER
from rgp_zoo.data.mocap.control import root_delta_control, root_delta_names
from rgp_zoo.data.mocap.skeleton import Skeleton
from rgp_zoo.data.sequence import Sequence

__all__ = [
    "CMU35_MAT",
    "CMU35_MAT_TEST_TRIALS",
    "CMU35_MAT_TRAIN_TRIALS",
    "cmu35_mat_sequences",
    "cmu_raw_sequences",
    "cmu_skeleton",
    "make_sequence",
]

CMU35_MAT = Path("cmu") / "processed" / "cmu35WalkJog.mat"
# Trials held in the .mat, in the order of the one-hot label columns (MANIFEST).
CMU35_MAT_TRAIN_TRIALS: tuple[int, ...] = (
    *range(1, 17),
    17,
    *range(19, 27),
    28,
    *range(30, 35),
)
CMU35_MAT_TEST_TRIALS: tuple[int, ...] = (18, 29)
_MAT_RATE = 30.0


def _subject_dir(root: Path, subject: int) -> Path:
    return root / "cmu" / f"subject{subject:02d}"


def _missing(what: list[Path], root: Path, how: str) -> DatasetNotFoundError:
    listing = ", ".join(str(p.relative_to(root)) for p in what)
    return DatasetNotFoundError(
        f"missing file(s) {listing} in data directory {root}; {how}"
    )


def _download_hint(subject: int, trials: Iterable[int], root: Path) -> str:
    t = ", ".join(str(int(x)) for x in trials)
    return (
        f"get them with rgp_zoo.data.mocap.download.download_cmu({subject}, [{t}], "
        f"{str(root)!r}) or point data_dir / $RGP_ZOO_DATA at a folder holding "
        f"cmu/subject{subject:02d}/"
    )


def cmu_skeleton(root: Path, subject: int) -> Skeleton:
    """Read ``root/cmu/subjectNN/NN.asf``.

    Raises:
        DatasetNotFoundError: the file is missing (the message says how to get it).

    """
    path = _subject_dir(root, subject) / f"{subject:02d}.asf"
    if not path.is_file():
        raise _missing([path], root, _download_hint(subject, [], root))
    return read_asf(path)


def make_sequence(
    y: np.ndarray, name: str, frame_rate: float, y_names: tuple[str, ...]
) -> Sequence:
    """Build a :class:`Sequence` with ``y`` and its per-sequence root-delta control."""
    return Sequence(
        y=y,
        u=root_delta_control(y),
        name=name,
        frame_rate=frame_rate,
        y_names=y_names,
        u_names=root_delta_names(y_names),
    )


def cmu_raw_sequences(
    root: Path,
    subject: int,
    trials: Iterable[int],
    *,
    every: int,
    unwrap: bool = True,
) -> tuple[list[Sequence], Skeleton]:
    """Sequences from raw AMC files, every ``every``-th frame, skeleton order.

    Args:
        root: data directory.
        subject: CMU subject, e.g. 35.
        trials: trial numbers.
        every: subsampling factor of the 120 Hz originals (4 → 30 Hz).
        unwrap: unwrap the Euler angles in time at the full frame rate, before
            subsampling (:func:`~rgp_zoo.data.mocap.angles.unwrap_angles`; an
            :class:`~rgp_zoo.data.mocap.angles.AngleUnwrapWarning` names each
            change). ``False`` keeps the file's values exactly.

    Raises:
        DatasetNotFoundError: files missing; the message lists them and how to get
            them.

    """
    trials = tuple(trials)
    folder = _subject_dir(root, subject)
    paths = [folder / f"{subject:02d}.asf"] + [
        folder / f"{subject:02d}_{t:02d}.amc" for t in trials
    ]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise _missing(missing, root, _download_hint(subject, trials, root))
    skel = read_asf(paths[0])
    names = skel.channel_names()
    seqs = []
    for path in paths[1:]:
        m = read_amc(path, skel, frame_rate=CMU_FRAME_RATE).in_skeleton_order()
        values = m.values
        if unwrap:
            values, _ = unwrap_angles(values, names, source=str(path))
        values = sample_every(values, every)
        seqs.append(make_sequence(values, path.stem, m.frame_rate / every, names))
    return seqs, skel


def cmu35_mat_sequences(
    root: Path, trials: Iterable[int], y_names: tuple[str, ...] | None = None
) -> list[Sequence]:
    """Subject-35 sequences from ``cmu35WalkJog.mat`` (30 Hz, skeleton order).

    Args:
        root: data directory.
        trials: trial numbers among :data:`CMU35_MAT_TRAIN_TRIALS` and
            :data:`CMU35_MAT_TEST_TRIALS`.
        y_names: channel names (default: derived from the CMU skeleton order).

    Raises:
        DatasetNotFoundError: the .mat is missing.
        ValueError: a trial is not in the file.

    """
    from scipy.io import loadmat

    path = root / CMU35_MAT
    if not path.is_file():
        raise _missing(
            [path],
            root,
            "it is not on the CMU site: take datasets/data/cmu35WalkJog.mat from the "
            "SheffieldML/GPmat repository (BSD-3) into cmu/processed/, or point "
            "data_dir / $RGP_ZOO_DATA at a folder holding it",
        )
    mat = loadmat(path)
    if y_names is None:
        dofs = _cmu_dofs()
        y_names = tuple(f"{b}.{d}" for b in CMU_SKELETON_BONE_ORDER for d in dofs[b])
    train_lbl = np.asarray(mat["lbls"]).argmax(axis=1)
    test_lbl = np.asarray(mat["lblstest"]).argmax(axis=1)
    out = []
    for t in trials:
        if t in CMU35_MAT_TRAIN_TRIALS:
            y = mat["Y"][train_lbl == CMU35_MAT_TRAIN_TRIALS.index(t)]
        elif t in CMU35_MAT_TEST_TRIALS:
            y = mat["Ytest"][test_lbl == CMU35_MAT_TEST_TRIALS.index(t)]
        else:
            raise ValueError(
                f"trial {t} is not in {path.name}; it holds "
                f"{sorted(CMU35_MAT_TRAIN_TRIALS + CMU35_MAT_TEST_TRIALS)}"
            )
        out.append(
            make_sequence(
                np.array(y, dtype=np.float64), f"35_{t:02d}", _MAT_RATE, y_names
            )
        )
    return out


def _cmu_dofs() -> dict[str, tuple[str, ...]]:
    """Return the CMU skeletons' dof lists (identical for subjects 35, 64 and 118)."""
    three, one = ("rx", "ry", "rz"), ("rx",)
    d = {
        "root": ("tx", "ty", "tz", "rx", "ry", "rz"),
        "lowerback": three,
        "upperback": three,
        "thorax": three,
        "lowerneck": three,
        "upperneck": three,
        "head": three,
    }
    for s in "lr":
        d |= {
            f"{s}femur": three,
            f"{s}tibia": one,
            f"{s}foot": ("rx", "rz"),
            f"{s}toes": one,
            f"{s}clavicle": ("ry", "rz"),
            f"{s}humerus": three,
            f"{s}radius": one,
            f"{s}wrist": ("ry",),
            f"{s}hand": ("rx", "rz"),
            f"{s}fingers": one,
            f"{s}thumb": ("rx", "rz"),
        }
    return d
