"""System-identification records with the literature's free-simulation splits.

Each loader reads one record from a data directory ``root`` (files under
``root/sysid/``, layout as in ``../shared/data/MANIFEST.md``) and returns
``(train, test)``: one :class:`Sequence` each, ``y (T, D_y)`` and ``u (T, D_u)``
in raw units. The first part is for training, the rest for testing (Cascaded
Tanks: the estimation record, then the validation record). Normalise with the
*training* statistics (the protocol layer does this) and simulate the test part
from its inputs alone.

============== ========================= ========= ===== ===============
name           file                      T         train lags (L_y, L_u)
============== ========================= ========= ===== ===============
actuator       rgp_daisy/actuator.mat    1024      512   (10, 10)
ballbeam       rgp_daisy/ballbeam.dat    1000      500   (10, 10)
drive          rgp_daisy/drive.mat       500       250   (10, 10)
dryer          rgp_daisy/dryer.dat       1000      500   (2, 2)
flutter        rgp_daisy/flutter.dat     1024      512   (5, 5)
gas_furnace    rgp_daisy/gas_furnace.csv 296       148   (3, 3)
tank           rgp_daisy/tank.mat        2500      1250  (3, 1)
cascaded_tanks cascaded_tanks/…Benchmark 1024+1024 1024  free choice
============== ========================= ========= ===== ===============
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rgp_zoo.data.errors import DatasetNotFoundError, DataValidationError
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = ["SYSID", "SysidSpec", "load_sysid"]


@dataclass(frozen=True)
class SysidSpec:
    """One record: file (relative to the data directory), split and lags."""

    name: str
    file: Path
    n_samples: int
    n_train: int
    lags: tuple[int, int] | None  # (L_y, L_u)
    description: str
    reader: Callable[[Path], tuple[np.ndarray, np.ndarray]]


def _loadmat(path: Path) -> dict:
    from scipy.io import loadmat

    try:
        return loadmat(path)
    except Exception as e:  # scipy raises several types for corrupt files
        raise DataValidationError(f"{path}: not a readable MATLAB file ({e})") from None


def _column(d: dict, key: str, path: Path) -> np.ndarray:
    if key not in d:
        raise DataValidationError(
            f"{path}: variable {key!r} missing; found "
            f"{sorted(k for k in d if k[0] != '_')}"
        )
    return np.asarray(d[key], dtype=np.float64).reshape(-1, 1)


def _read_actuator(path: Path) -> tuple[np.ndarray, np.ndarray]:
    d = _loadmat(path)
    return _column(d, "u", path), _column(d, "p", path)


def _read_drive(path: Path) -> tuple[np.ndarray, np.ndarray]:
    d = _loadmat(path)
    return _column(d, "u1", path), _column(d, "z1", path)


def _read_tank(path: Path) -> tuple[np.ndarray, np.ndarray]:
    d = _loadmat(path)
    u, y = np.asarray(d.get("u")), np.asarray(d.get("y"))
    if u.ndim != 2 or y.ndim != 2 or u.shape != (1, 2500) or y.shape != (2, 2500):
        raise DataValidationError(
            f"{path}: expected u 1x2500 and y 2x2500, got {u.shape} and {y.shape}"
        )
    return u.T.astype(np.float64), y.T.astype(np.float64)


def _read_table(
    path: Path, *, delimiter: str | None, skip_header: int, columns: int
) -> np.ndarray:
    """The first ``columns`` columns of a numeric text table, ``(T, columns)``.

    Lines are split on ``delimiter`` (``None``: whitespace) after ``skip_header``
    lines; ``#`` starts a comment; blank lines are skipped; columns past
    ``columns`` are not read (the Cascaded Tanks file leaves its ``Ts`` column
    empty after the first row).

    Raises:
        DataValidationError: an unreadable file, a row with too few columns, an
            entry that is not a number, or a non-finite one (NaN/inf), each as
            ``file:line column k`` (lines and columns counted from 1).
    """
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise DataValidationError(f"{path}: cannot read the table ({e})") from None
    rows: list[list[float]] = []
    for lineno, line in enumerate(lines[skip_header:], start=skip_header + 1):
        text = line.split("#", 1)[0]
        if not text.strip():
            continue
        fields = [f.strip() for f in text.split(delimiter)]
        if len(fields) < columns:
            raise DataValidationError(
                f"{path}:{lineno}: expected {columns} numeric columns, found "
                f"{len(fields)} ({line.strip()!r})"
            )
        row = []
        for k, tok in enumerate(fields[:columns], start=1):
            try:
                v = float(tok)
            except ValueError:
                raise DataValidationError(
                    f"{path}:{lineno} column {k}: {tok!r} is not a number"
                ) from None
            if not np.isfinite(v):
                raise DataValidationError(
                    f"non-finite value (nan/inf) at {path}:{lineno} column {k} "
                    f"({tok!r})"
                )
            row.append(v)
        rows.append(row)
    if not rows:
        raise DataValidationError(f"{path}: no data rows after {skip_header} header "
                                  "line(s)")
    return np.asarray(rows, dtype=np.float64)


def _two_columns(path: Path, skip_header: int = 0, delimiter: str | None = None):
    a = _read_table(path, delimiter=delimiter, skip_header=skip_header, columns=2)
    return a[:, :1].copy(), a[:, 1:2].copy()


def _read_dat(path: Path) -> tuple[np.ndarray, np.ndarray]:
    return _two_columns(path)


def _read_gas(path: Path) -> tuple[np.ndarray, np.ndarray]:
    return _two_columns(path, skip_header=1, delimiter=",")


def _read_cascaded(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``u (2048, 1)``, ``y (2048, 1)``: estimation then validation."""
    # columns uEst, uVal, yEst, yVal, Ts (only the first row has Ts)
    a = _read_table(path, delimiter=",", skip_header=1, columns=4)
    u = np.concatenate([a[:, 0], a[:, 1]])[:, None]
    y = np.concatenate([a[:, 2], a[:, 3]])[:, None]
    return u, y


_D = Path("sysid") / "rgp_daisy"
SYSID: dict[str, SysidSpec] = {
    s.name: s
    for s in (
        SysidSpec(
            "actuator",
            _D / "actuator.mat",
            1024,
            512,
            (10, 10),
            "hydraulic actuator (DaISy): valve opening u -> oil pressure p",
            _read_actuator,
        ),
        SysidSpec(
            "ballbeam",
            _D / "ballbeam.dat",
            1000,
            500,
            (10, 10),
            "ball and beam (DaISy): beam angle -> ball position",
            _read_dat,
        ),
        SysidSpec(
            "drive",
            _D / "drive.mat",
            500,
            250,
            (10, 10),
            "coupled electric drives: u1 -> z1",
            _read_drive,
        ),
        SysidSpec(
            "dryer",
            _D / "dryer.dat",
            1000,
            500,
            (2, 2),
            "hair dryer (DaISy): heater input -> air temperature",
            _read_dat,
        ),
        SysidSpec(
            "flutter",
            _D / "flutter.dat",
            1024,
            512,
            (5, 5),
            "wing flutter (DaISy): input -> output",
            _read_dat,
        ),
        SysidSpec(
            "gas_furnace",
            _D / "gas_furnace.csv",
            296,
            148,
            (3, 3),
            "Box-Jenkins gas furnace: input gas rate -> CO2",
            _read_gas,
        ),
        SysidSpec(
            "tank",
            _D / "tank.mat",
            2500,
            1250,
            (3, 1),
            "tank record of the RGP repository (origin unstated): u -> 2 outputs",
            _read_tank,
        ),
        SysidSpec(
            "cascaded_tanks",
            Path("sysid") / "cascaded_tanks" / "dataBenchmark.csv",
            2048,
            1024,
            None,
            "Cascaded Tanks benchmark (Schoukens et al.): train on the "
            "estimation record, test on the validation record; Ts = 4 s",
            _read_cascaded,
        ),
    )
}


def load_sysid(name: str, root: Path) -> tuple[SequenceBatch, SequenceBatch]:
    """Load record ``name`` from data directory ``root`` and split it.

    Raises:
        KeyError: unknown name.
        DatasetNotFoundError: the file is missing (message: where and how to get it).
        DataValidationError: the file does not have the expected contents.

    """
    spec = SYSID[name]
    path = root / spec.file
    if not path.is_file():
        raise DatasetNotFoundError(
            f"dataset {name!r} needs {spec.file} in data directory {root} (not found); "
            "these records are not downloaded automatically: copy the shared "
            "sysid/ folder (see ../shared/data/MANIFEST.md) there, or point data_dir "
            "/ $RGP_ZOO_DATA at a folder that holds it"
        )
    u, y = spec.reader(path)
    if u.shape[0] != spec.n_samples or y.shape[0] != spec.n_samples:
        raise DataValidationError(
            f"{path}: expected {spec.n_samples} samples, got u {u.shape[0]}, "
            f"y {y.shape[0]}"
        )
    rate = 0.25 if name == "cascaded_tanks" else None
    y_names = tuple(f"y{i}" for i in range(y.shape[1])) if y.shape[1] > 1 else ("y",)
    n = spec.n_train

    def seq(part: str, sl: slice) -> Sequence:
        return Sequence(
            y[sl],
            u[sl],
            name=f"{name}_{part}",
            frame_rate=rate,
            y_names=y_names,
            u_names=("u",),
        )

    return SequenceBatch([seq("train", slice(0, n))]), SequenceBatch(
        [seq("test", slice(n, None))]
    )
