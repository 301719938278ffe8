"""The contract every architecture of the zoo follows.

An :class:`Architecture` turns training sequences into a :class:`FittedModel`
(``fit``) and a fitted model plus a seed window into a
:class:`~rgp_zoo.infer.prediction.Prediction` (``predict``). SVI architectures
(GP-NARX, latent RGP, GP-SSM, mixed) subclass :class:`SVIArchitecture`, which adds
the NumPyro ``model``/``guide`` pair, the training data, and initial parameters;
closed-form baselines implement ``fit`` directly.

Configuration is a frozen, keyword-only dataclass per architecture; it travels to
``model``/``guide`` as a static keyword argument, never as traced arrays.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.infer.config import TrainConfig
from rgp_zoo.infer.prediction import Prediction

__all__ = [
    "Architecture",
    "ConfigError",
    "FittedModel",
    "IncompatibleDataError",
    "SVIArchitecture",
    "config_from_dict",
    "EXECUTION_ONLY",
    "config_identity",
    "config_to_dict",
]


class ConfigError(ValueError):
    """A model or training configuration is invalid (says which field and why)."""


class IncompatibleDataError(ValueError):
    """The data does not suit the architecture (e.g. controls needed, none given)."""


#: dataclass field metadata of a config field that changes how a fit is computed
#: but not what it computes (the same ELBO, up to floating-point rounding): such
#: fields are left out of :func:`config_identity`
EXECUTION_ONLY = "execution_only"


def config_to_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready dict of a (possibly nested) config dataclass."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=list))


def config_identity(config: Any) -> dict[str, Any]:
    """:func:`config_to_dict` without the :data:`EXECUTION_ONLY` fields (at any
    depth): what identifies the model and its fit, e.g. for result hashes."""
    out = config_to_dict(config)

    def drop(obj: Any, d: dict[str, Any]) -> None:
        for f in dataclasses.fields(obj):
            if f.metadata.get(EXECUTION_ONLY):
                d.pop(f.name, None)
            elif dataclasses.is_dataclass(getattr(obj, f.name)) and isinstance(
                d.get(f.name), dict
            ):
                drop(getattr(obj, f.name), d[f.name])

    drop(config, out)
    return out


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Rebuild a config dataclass from :func:`config_to_dict` output.

    Nested dataclass fields are rebuilt from their declared types; lists become
    tuples (configs are hashable). Unknown keys raise :class:`ConfigError`.
    """
    import typing

    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(
            f"unknown {cls.__name__} field(s) {sorted(unknown)}; valid: {sorted(names)}"
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        hint = hints.get(name)
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            value = config_from_dict(hint, value)
        elif isinstance(value, list):
            value = _tuplify(value)
        kwargs[name] = value
    return cls(**kwargs)


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


@dataclass
class FittedModel:
    """A trained model: architecture name, configs, parameters and training record.

    Attributes:
        architecture: registry name.
        config: the architecture's config.
        params: constrained parameter values, name → array (NumPy).
        elbo_trace: ELBO per observation, one value per logged step (``(K,)``);
            empty for closed-form models.
        n_obs: number of scalar observations the ELBO is normalised by.
        fit_seconds: wall time of fitting, compile included.
        compile_seconds: wall time of the first (compiling) step.
        extras: architecture-specific arrays needed at prediction (NumPy).
    """

    architecture: str
    config: Any
    params: dict[str, np.ndarray]
    elbo_trace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_obs: int = 0
    fit_seconds: float = 0.0
    compile_seconds: float = 0.0
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def final_elbo_per_obs(self) -> float:
        """Mean of the last 10 logged ELBO/obs values (NaN when there is no trace)."""
        if self.elbo_trace.size == 0:
            return float("nan")
        return float(np.mean(self.elbo_trace[-10:]))

    def predict(
        self,
        sequence: Sequence,
        *,
        seed_length: int = 20,
        horizon: int | None = None,
        num_paths: int = 100,
        seed: int = 0,
    ) -> Prediction:
        """Free-simulate ``num_paths`` paths (see :meth:`Architecture.predict`)."""
        from rgp_zoo.models import get_architecture

        return get_architecture(self.architecture).predict(
            self, sequence, seed_length=seed_length, horizon=horizon,
            num_paths=num_paths, seed=seed,
        )


class Architecture:
    """Base class of registry entries.

    Subclasses set ``name``, ``description``, ``Config`` and implement ``fit`` and
    ``predict``.
    """

    name: ClassVar[str]
    description: ClassVar[str]
    Config: ClassVar[type]
    #: whether the architecture needs a control input ``u``
    needs_control: ClassVar[bool] = False
    #: whether predictions carry a spread (False for point forecasters)
    probabilistic: ClassVar[bool] = True

    def default_config(self, **overrides: Any) -> Any:
        """The architecture's config with ``overrides`` applied."""
        return self.Config(**overrides)

    def tiny_config(self, data: SequenceBatch) -> Any:
        """A configuration small enough for smoke tests on ``data`` (seconds)."""
        return self.Config()

    def check_data(self, data: SequenceBatch, config: Any) -> None:
        """Raise :class:`IncompatibleDataError` if ``data`` cannot be used."""
        if self.needs_control and not data.has_control:
            raise IncompatibleDataError(
                f"architecture {self.name!r} needs a control input, but the sequences "
                f"{list(data.names)[:3]} have none"
            )

    def fit(
        self,
        train: SequenceBatch,
        config: Any,
        train_config: TrainConfig,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """Train on ``train`` (already normalised as the protocol requires)."""
        raise NotImplementedError

    def predict(
        self,
        fitted: FittedModel,
        sequence: Sequence,
        *,
        seed_length: int = 20,
        horizon: int | None = None,
        num_paths: int = 100,
        seed: int = 0,
    ) -> Prediction:
        """Free simulation from the first ``seed_length`` true frames.

        Args:
            fitted: output of :meth:`fit`.
            sequence: the test sequence ``(T, D_y)``; its controls (if any) drive
                the simulation, its first ``seed_length`` frames seed it.
            seed_length: true frames given to the model.
            horizon: simulated steps; default ``T − seed_length``.
            num_paths: S, the Monte Carlo sample paths.
            seed: PRNG seed (same seed, same paths).

        Returns:
            A :class:`Prediction` with ``seed_length + horizon`` steps.
        """
        raise NotImplementedError


class SVIArchitecture(Architecture):
    """An architecture trained by stochastic variational inference.

    Subclasses implement ``model``/``guide`` (same signature:
    ``(batch: dict[str, Array], *, config, n_total: int)``), ``training_data``
    and ``init_params``; ``fit`` is provided by :func:`rgp_zoo.infer.fit.fit_svi`.
    """

    def training_data(self, train: SequenceBatch, config: Any) -> dict[str, np.ndarray]:
        """Arrays the model consumes; axis :meth:`batch_axis` = the minibatched unit."""
        raise NotImplementedError

    def batch_axis(self, name: str) -> int | None:
        """The axis of training-data entry ``name`` that minibatches index (the
        unit's axis: 0 by default), or ``None`` for an entry every minibatch holds
        whole (a mask, a layout)."""
        return 0

    def init_params(
        self, data: dict[str, np.ndarray], config: Any, seed: int
    ) -> dict[str, np.ndarray]:
        """Data-dependent initial values of ``numpyro.param`` sites (constrained)."""
        return {}

    def n_obs(self, data: dict[str, np.ndarray], config: Any) -> int:
        """Scalar observations in ``data`` (the ELBO is reported per observation)."""
        raise NotImplementedError

    def model(self, batch: dict[str, Any], *, config: Any, n_total: int) -> None:
        """NumPyro model."""
        raise NotImplementedError

    def guide(self, batch: dict[str, Any], *, config: Any, n_total: int) -> None:
        """NumPyro guide."""
        raise NotImplementedError

    def fit(
        self,
        train: SequenceBatch,
        config: Any,
        train_config: TrainConfig,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """Train by minibatch SVI (see :func:`rgp_zoo.infer.fit.fit_svi`)."""
        from rgp_zoo.infer.fit import fit_svi

        self.check_data(train, config)
        return fit_svi(self, train, config, train_config, seed=seed)
