"""Presets: the named variants of the zoo, one TOML file each (top-level ``models/``).

A preset names an architecture, its configuration, how to train it and the
evaluation protocol. The format (every table but ``[config]`` is validated here;
``[config]`` is validated by the architecture's ``Config`` via
:func:`rgp_zoo.models.config_io.config_from_dict`):

.. code-block:: toml

    name = "narx_toy"                 # must equal the file name without .toml
    architecture = "gp_narx"          # a name in rgp_zoo.models' registry
    description = "GP-NARX, 20 output lags, 30 inducing points (toy data)"

    [config]                          # fields of the architecture's Config;
    lag_y = 20                        # nested tables for nested dataclasses
    [config.gp]
    num_inducing = 30

    [train]                           # rgp_zoo.infer.config.TrainConfig
    batch_size = 256                  # omit for full batch
    num_particles = 1
    stages = [{ steps = 300, learning_rate = 0.01 },
              { steps = 100, learning_rate = 0.005, freeze = ["noise"] }]

    [protocol]                        # see rgp_zoo.bench.protocol
    normalisation = "per_sequence"    # "per_sequence" | "global" | "none"
    seed_length = 20                  # true frames that seed each free simulation
    normalise_u = true                # normalise controls too
    input_delay = 1                   # 1: u_{t-1}… (causal), 0: u_t… (feedthrough);
                                      # omitted: by the kind of control

    [thesis]                          # optional: the reference thesis's MSE
    cmu_walk = [0.337, 0.245, 0.308, 0.311]   # per test sequence, keyed by dataset
    [thesis.table_4_2]                # optional: another table's numbers for the
    cmu_run = [0.336, 0.36, 0.297, 0.339] # same preset, where the thesis's tables
                                          # disagree (read by the report)

Omitted fields take the architecture's / ``TrainConfig``'s defaults. The resolved
configuration (defaults filled in) is what :meth:`Preset.config_hash` hashes, so a
changed default also invalidates stored results.

Presets are looked up by name in, in order: directories given explicitly
(``--presets-dir``), then the package's ``rgp_zoo/presets`` (a link to the
top-level ``models/`` folder, so it ships as package data with ``pip install .``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from rgp_zoo.bench._toml import read_toml, where
from rgp_zoo.bench.errors import PresetError, UnknownPresetError
from rgp_zoo.infer.config import Convergence, Stage, TrainConfig

__all__ = [
    "NORMALISATIONS",
    "Budget",
    "Preset",
    "Protocol",
    "canonical_hash",
    "default_preset_dirs",
    "find_preset_files",
    "list_presets",
    "load_preset",
    "parse_preset",
]

NORMALISATIONS = ("per_sequence", "global", "none")
_TOP_KEYS = {
    "name": str,
    "architecture": str,
    "description": str,
    "config": dict,
    "train": dict,
    "protocol": dict,
    "thesis": dict,
}
_REQUIRED = ("name", "architecture", "description")
_TRAIN_KEYS = {f.name for f in dataclasses.fields(TrainConfig) if f.name != "progress"}
_STAGE_KEYS = {f.name for f in dataclasses.fields(Stage)}


def canonical_hash(obj: Any) -> str:
    """A stable 16-hex-digit SHA-256 of a JSON-ready object (sorted keys)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


TEST_CENTRINGS = ("training", "seed", "offset")


@dataclass(frozen=True, kw_only=True)
class Protocol:
    """How a preset is evaluated (see :mod:`rgp_zoo.bench.protocol`).

    Attributes:
        normalisation: scheme the model is trained (and thesis-scored) under.
        seed_length: true frames given to every free simulation.
        normalise_u: normalise controls with the same scheme.
        input_delay: steps between a control and the first output it acts on.
            ``1``: strictly causal regressors ``u_{t−1} … u_{t−L_u}`` (the
            convention of the system-identification literature); ``0``: direct
            feedthrough ``u_t … u_{t−L_u+1}``; ``None`` (default): ``0`` for a
            control derived from the outputs (the mocap root delta of frame
            ``t``, the thesis's choice) and ``1`` for an exogenous input. See
            :func:`rgp_zoo.bench.protocol.resolved_input_delay`.
        test_centring: where a test sequence's offsets come from when it is
            mapped into the model's units: ``"training"`` (default, ``None``:
            the training statistics), ``"seed"`` (each channel's mean over the
            seed window, which the forecaster is given) or ``"offset"`` (the seed
            window's departure from the training mean, shrunk by how far training
            windows stray: :func:`rgp_zoo.bench.protocol.seed_centred`); scale
            from training. So another person's constant joint-angle offsets are
            not read as motion. Scores are unaffected: they use training
            statistics.
    """

    normalisation: str = "per_sequence"
    seed_length: int = 20
    normalise_u: bool = True
    input_delay: int | None = None
    test_centring: str | None = None


@dataclass(frozen=True, kw_only=True)
class Budget:
    """A suite's override of every preset's training budget.

    Attributes:
        steps_factor: multiply every stage's steps (rounded, at least 1).
        max_steps: then cap the total, shrinking stages proportionally.
        batch_size: replace the preset's batch size (0 = full batch).
        num_particles: replace the preset's ELBO particles.
        convergence: end every SVI stage early once its ELBO plateaus, one rule
            for every preset (:class:`~rgp_zoo.infer.config.Convergence`'s
            fields: ``window``, ``min_gain``, ``min_steps``); ``None``: each
            preset's own (the fixed schedule unless it sets one).
    """

    def identity(self) -> dict[str, Any]:
        """What a suite's hash holds of the budget (late fields only when set)."""
        out = dataclasses.asdict(self)
        if out["convergence"] is None:
            del out["convergence"]
        return out

    steps_factor: float = 1.0
    max_steps: int | None = None
    batch_size: int | None = None
    num_particles: int | None = None
    convergence: dict[str, Any] | None = None

    def apply(self, train: TrainConfig) -> TrainConfig:
        """``train`` with this budget applied."""
        stages = [
            dataclasses.replace(s, steps=max(1, round(s.steps * self.steps_factor)))
            for s in train.stages
        ]
        total = sum(s.steps for s in stages)
        if self.max_steps is not None and total > self.max_steps:
            scale = self.max_steps / total
            stages = [
                dataclasses.replace(s, steps=max(1, math.floor(s.steps * scale)))
                for s in stages
            ]
        changes: dict[str, Any] = {"stages": tuple(stages)}
        if self.batch_size is not None:
            changes["batch_size"] = self.batch_size or None
        if self.num_particles is not None:
            changes["num_particles"] = self.num_particles
        if self.convergence is not None:
            changes["convergence"] = Convergence(**self.convergence)
        return dataclasses.replace(train, **changes)


@dataclass(frozen=True)
class Preset:
    """One named variant: architecture + raw config tables + protocol.

    Attributes:
        name: the preset's name (= file stem).
        architecture: registry name of the architecture.
        description: one line.
        config: the ``[config]`` table as written (validated on :meth:`build`).
        train: the resolved training configuration.
        protocol: the evaluation protocol.
        thesis: reference numbers per dataset (per test sequence).
        thesis_tables: table name → dataset → numbers, for a thesis table whose
            values for this preset differ from ``thesis`` (``[thesis.NAME]``).
        path: the file it came from (``None`` for presets built in code).
    """

    name: str
    architecture: str
    description: str
    config: dict[str, Any] = field(default_factory=dict)
    train: TrainConfig = field(default_factory=TrainConfig)
    protocol: Protocol = field(default_factory=Protocol)
    thesis: dict[str, tuple[float, ...]] = field(default_factory=dict)
    thesis_tables: dict[str, dict[str, tuple[float, ...]]] = field(
        default_factory=dict
    )
    path: Path | None = None

    def build_config(self, architecture: Any) -> Any:
        """The architecture's ``Config`` from ``[config]`` (defaults filled in).

        Raises:
            PresetError: unknown field or invalid value (names the file).
        """
        from rgp_zoo.models.config_io import config_from_dict

        try:
            return config_from_dict(architecture.Config, self.config)
        except (TypeError, ValueError) as exc:
            raise PresetError(
                f"{self.path or self.name}: [config] of preset {self.name!r} "
                f"(architecture {self.architecture!r}): {exc}"
            ) from None

    def resolved(self, architecture: Any, budget: Budget | None = None) -> dict:
        """JSON-ready resolved configuration: what :meth:`config_hash` hashes."""
        from rgp_zoo.models.config_io import config_identity

        train = budget.apply(self.train) if budget else self.train
        train_dict = config_identity(train)  # late fields only when set
        train_dict.pop("progress", None)
        return {
            "architecture": self.architecture,
            "config": config_identity(self.build_config(architecture)),
            "train": train_dict,
            "protocol": _protocol_identity(self.protocol),
        }

    def config_hash(self, architecture: Any, budget: Budget | None = None) -> str:
        """Hash of the resolved configuration (a changed default changes it)."""
        return canonical_hash(self.resolved(architecture, budget))

    def train_config(
        self, budget: Budget | None = None, **overrides: Any
    ) -> TrainConfig:
        """The training configuration, with the suite's budget and ``overrides``."""
        train = budget.apply(self.train) if budget else self.train
        return dataclasses.replace(train, **overrides) if overrides else train


def _fail(path: Path | None, text: str | None, key: str, table: str | None, msg: str):
    raise PresetError(f"{where(path, text, key, table)}: {msg}")


def _check_type(path, text, table, key, value, typ) -> None:  # noqa: ANN001
    ok = isinstance(value, typ) and not (
        typ in (int, float) and isinstance(value, bool)
    )
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok:
        name = (
            typ.__name__ if isinstance(typ, type) else "/".join(t.__name__ for t in typ)
        )
        _fail(
            path,
            text,
            key,
            table,
            f"{'[' + table + '] ' if table else ''}{key} must be {name}, got "
            f"{type(value).__name__} {value!r}",
        )


def _parse_train(path, text, data: dict) -> TrainConfig:  # noqa: ANN001
    unknown = set(data) - _TRAIN_KEYS
    if unknown:
        k = sorted(unknown)[0]
        _fail(
            path,
            text,
            k,
            "train",
            f"unknown [train] key(s) {sorted(unknown)}; valid: {sorted(_TRAIN_KEYS)}",
        )
    kwargs = dict(data)
    if "stages" in kwargs:
        stages = kwargs["stages"]
        if not isinstance(stages, list) or not stages:
            _fail(
                path,
                text,
                "stages",
                "train",
                "[train] stages must be a non-empty list of tables "
                "{ steps = N, learning_rate = LR, freeze = [...] }",
            )
        built = []
        for i, st in enumerate(stages):
            if not isinstance(st, dict):
                _fail(
                    path,
                    text,
                    "stages",
                    "train",
                    f"[train] stages[{i}] must be a table, got {st!r}",
                )
            bad = set(st) - _STAGE_KEYS
            if bad:
                _fail(
                    path,
                    text,
                    "stages",
                    "train",
                    f"[train] stages[{i}] has unknown key(s) {sorted(bad)}; "
                    f"valid: {sorted(_STAGE_KEYS)}",
                )
            try:
                built.append(
                    Stage(
                        **{
                            k: tuple(v) if isinstance(v, list) else v
                            for k, v in st.items()
                        }
                    )
                )
            except (TypeError, ValueError) as exc:
                _fail(path, text, "stages", "train", f"[train] stages[{i}]: {exc}")
        kwargs["stages"] = tuple(built)
    try:
        return TrainConfig(**kwargs)
    except (TypeError, ValueError) as exc:
        _fail(path, text, "train", None, f"[train]: {exc}")
        raise  # unreachable


# [protocol] keys added after results were first committed: they enter a preset's
# identity only when set, so results of presets that leave them at the default
# keep their config hash
_LATE_PROTOCOL_KEYS = {"input_delay": None, "test_centring": None}


def _protocol_identity(protocol: Protocol) -> dict[str, Any]:
    out = dataclasses.asdict(protocol)
    for k, default in _LATE_PROTOCOL_KEYS.items():
        if out.get(k) == default:
            out.pop(k)
    return out


def _parse_protocol(path, text, data: dict) -> Protocol:  # noqa: ANN001
    fields = {f.name: f for f in dataclasses.fields(Protocol)}
    unknown = set(data) - set(fields)
    if unknown:
        k = sorted(unknown)[0]
        _fail(
            path,
            text,
            k,
            "protocol",
            f"unknown [protocol] key(s) {sorted(unknown)}; valid: {sorted(fields)}",
        )
    types = {
        "normalisation": str, "seed_length": int, "normalise_u": bool,
        "input_delay": int, "test_centring": str,
    }
    for k, v in data.items():
        _check_type(path, text, "protocol", k, v, types[k])
    if data.get("input_delay", 0) not in (0, 1):
        _fail(
            path,
            text,
            "input_delay",
            "protocol",
            f"[protocol] input_delay must be 0 (feedthrough) or 1 (strictly "
            f"causal), got {data['input_delay']!r}",
        )
    if data.get("normalisation", "per_sequence") not in NORMALISATIONS:
        _fail(
            path,
            text,
            "normalisation",
            "protocol",
            f"[protocol] normalisation must be one of {list(NORMALISATIONS)}, got "
            f"{data['normalisation']!r}",
        )
    if data.get("test_centring", "training") not in TEST_CENTRINGS:
        _fail(
            path,
            text,
            "test_centring",
            "protocol",
            f"[protocol] test_centring must be one of {list(TEST_CENTRINGS)}, got "
            f"{data['test_centring']!r}",
        )
    if data.get("seed_length", 20) < 0:
        _fail(
            path,
            text,
            "seed_length",
            "protocol",
            f"[protocol] seed_length must be >= 0, got {data['seed_length']}",
        )
    return Protocol(**data)


def _thesis_values(path, text, table, ds, values) -> tuple[float, ...]:  # noqa: ANN001
    vals = values if isinstance(values, list) else [values]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
        _fail(
            path,
            text,
            ds,
            table,
            f"[{table}] {ds} must be a number or a list of numbers, got {values!r}",
        )
    return tuple(float(v) for v in vals)


def _parse_thesis(path, text, data: dict):  # noqa: ANN001, ANN202
    """``[thesis]``: dataset → numbers, plus ``[thesis.NAME]`` sub-tables."""
    thesis: dict[str, tuple[float, ...]] = {}
    tables: dict[str, dict[str, tuple[float, ...]]] = {}
    for key, values in data.items():
        if isinstance(values, dict):
            tables[key] = {
                ds: _thesis_values(path, text, f"thesis.{key}", ds, v)
                for ds, v in values.items()
            }
        else:
            thesis[key] = _thesis_values(path, text, "thesis", key, values)
    return thesis, tables


def parse_preset(
    data: dict[str, Any], *, path: Path | None = None, text: str | None = None
) -> Preset:
    """Validate a parsed preset table (everything but ``[config]``).

    Raises:
        PresetError: unknown or missing keys, wrong types, bad values; the message
            gives ``FILE:LINE`` where the line can be found.
    """
    unknown = set(data) - set(_TOP_KEYS)
    if unknown:
        k = sorted(unknown)[0]
        _fail(
            path,
            text,
            k,
            None,
            f"unknown preset key(s) {sorted(unknown)}; valid: {sorted(_TOP_KEYS)}",
        )
    for k in _REQUIRED:
        if k not in data:
            raise PresetError(f"{path or '<preset>'}: missing required key {k!r}")
    for k, v in data.items():
        _check_type(path, text, None, k, v, _TOP_KEYS[k])
    if path is not None and data["name"] != path.stem:
        _fail(
            path,
            text,
            "name",
            None,
            f"preset name {data['name']!r} must equal the file name {path.stem!r}",
        )
    thesis, tables = _parse_thesis(path, text, data.get("thesis", {}))
    return Preset(
        name=data["name"],
        architecture=data["architecture"],
        description=data["description"],
        config=data.get("config", {}),
        train=_parse_train(path, text, data.get("train", {})),
        protocol=_parse_protocol(path, text, data.get("protocol", {})),
        thesis=thesis,
        thesis_tables=tables,
        path=path,
    )


def default_preset_dirs() -> list[Path]:
    """The package's preset folder (``rgp_zoo/presets`` → top-level ``models/``)."""
    root = resources.files("rgp_zoo") / "presets"
    return [Path(str(root))] if root.is_dir() else []


def find_preset_files(dirs: Iterable[Path] | None = None) -> dict[str, Path]:
    """Name → file over the search path (earlier folders win)."""
    found: dict[str, Path] = {}
    for d in [*(dirs or []), *default_preset_dirs()]:
        d = Path(d)
        if not d.is_dir():
            continue
        for f in sorted(d.glob("*.toml")):
            found.setdefault(f.stem, f)
    return found


def list_presets(dirs: Iterable[Path] | None = None) -> list[str]:
    """Names of all presets on the search path, sorted."""
    return sorted(find_preset_files(dirs))


def load_preset(name_or_path: str | Path, dirs: Sequence[Path] | None = None) -> Preset:
    """Load a preset by name (search path) or by file path.

    Raises:
        UnknownPresetError: no such preset (lists the valid names).
        PresetError: the file is malformed (file and line).
    """
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        path = p
    else:
        files = find_preset_files(dirs)
        if str(name_or_path) not in files:
            raise UnknownPresetError(
                f"unknown preset {str(name_or_path)!r}; valid names: {sorted(files)}"
            )
        path = files[str(name_or_path)]
    data, text = read_toml(path, PresetError)
    return parse_preset(data, path=path, text=text)
