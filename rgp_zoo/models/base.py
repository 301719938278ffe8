"""The contract every architecture of the zoo follows.

An :class:`Architecture` declares how training sequences become a
:class:`FittedModel` and turns a fitted model plus a seed window into a
:class:`~rgp_zoo.core.prediction.Prediction` (``predict``). SVI architectures
(GP-NARX, latent RGP, GP-SSM, the skeleton GP-NARX) subclass
:class:`SVIArchitecture`, which declares the NumPyro ``model``/``guide`` pair, the
training data, and initial parameters; :class:`DelegatingArchitecture` (mixed)
names another architecture to train on transformed data; :class:`LossArchitecture`
(the GRU) declares a loss of its own, its parameters and its training units
(:class:`LossProblem`); closed-form baselines implement ``fit`` directly.
:func:`~rgp_zoo.infer.training.fit_model` trains all four kinds: an architecture
never imports the trainer (the layers of ``docs/architecture.md``).

Configuration is a frozen, keyword-only dataclass per architecture; it travels to
``model``/``guide`` as a static keyword argument, never as traced arrays.

Every subclass's ``fit`` and ``predict`` are checked at the boundary (wrapped once
per class by :meth:`Architecture.__init_subclass__`, so the architectures need not
repeat it; :func:`~rgp_zoo.infer.training.fit_model` applies the same checks
to the architectures it trains): ``fit`` takes a non-empty :class:`SequenceBatch`
(a list of sequences is converted; an empty one raises
:class:`DataValidationError`) whose channels are of a trainable magnitude, and
records :func:`train_signature` on the fitted model; ``predict`` takes a
:class:`Sequence` with the trained ``D_y`` and ``num_paths >= 1``.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rgp_zoo.core.config import IDENTITY_WHEN_SET, ConfigError, TrainConfig
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.errors import DataValidationError
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = [
    "Architecture",
    "ConfigError",
    "DelegatingArchitecture",
    "FittedModel",
    "IncompatibleDataError",
    "LossArchitecture",
    "LossProblem",
    "SVIArchitecture",
    "config_from_dict",
    "EXECUTION_ONLY",
    "IDENTITY_WHEN_SET",
    "as_training_batch",
    "check_magnitude",
    "config_identity",
    "config_to_dict",
    "max_data_magnitude",
    "signature_batch",
    "train_signature",
]


class IncompatibleDataError(ValueError):
    """The data does not suit the architecture (e.g. controls needed, none given)."""


#: the typical magnitude allowed is √(largest float) times this: squares of such
#: values, divided by a variance floor of 1e-6 and summed over a million
#: observations, stay finite
_MAGNITUDE_HEADROOM = 1e-6


def max_data_magnitude() -> float:
    """The largest typical magnitude that ``fit`` and ``predict`` accept.

    A channel's median ``|value|`` may be at most ``√(max float) · 1e-6`` in the
    float type JAX computes in (float64: 1.3e148; float32, without x64: 1.8e13).
    """
    import jax

    dtype = jax.dtypes.canonicalize_dtype(np.float64)
    return float(np.sqrt(np.finfo(dtype).max)) * _MAGNITUDE_HEADROOM


def check_magnitude(seq: Sequence, where: str, limit: float | None = None) -> None:
    """Refuse a sequence whose channels are too large to train on or simulate.

    A channel's typical magnitude (median ``|value|`` over its steps) above
    ``limit`` (default :func:`max_data_magnitude`) means un-normalised data whose
    squares overflow in the ELBO and the kernels; one outlier in a channel of
    ordinary values is left to the training loop (it diverges, and
    :class:`~rgp_zoo.infer.fit.DivergenceError` says where).

    Raises:
        DataValidationError: naming ``where``, the sequence, the channel, its
            magnitude and the limit.
    """
    limit = max_data_magnitude() if limit is None else limit
    for what, arr, names in (("y", seq.y, seq.y_names), ("u", seq.u, seq.u_names)):
        if arr is None:
            continue
        typical = np.median(np.abs(arr), axis=0)
        bad = np.flatnonzero(typical > limit)
        if bad.size:
            d = int(bad[0])
            raise DataValidationError(
                f"{where}: sequence {seq.name!r}: {what} channel {d} ({names[d]!r}) "
                f"has typical magnitude (median |value|) {typical[d]:.3g}, above "
                f"the {limit:.3g} whose squares the model can compute without "
                "overflow; normalise the data first (rgp_zoo.data.normalise)"
            )


def as_training_batch(train: Any, where: str) -> SequenceBatch:
    """``train`` as a non-empty :class:`SequenceBatch`.

    A list or tuple of sequences, or one sequence, is converted.

    Raises:
        DataValidationError: empty, not sequences, or inconsistent sequences
            (the message starts with ``where``).
    """
    if isinstance(train, SequenceBatch):
        return train
    if isinstance(train, Sequence):
        return SequenceBatch([train])
    if isinstance(train, list | tuple):
        if not train:
            raise DataValidationError(
                f"{where}: the training data is empty (an empty {type(train).__name__}"
                "); pass a SequenceBatch of at least one Sequence"
            )
        try:
            return SequenceBatch(train)
        except DataValidationError as exc:
            raise DataValidationError(f"{where}: {exc}") from None
    raise DataValidationError(
        f"{where}: the training data must be a SequenceBatch (or a list of "
        f"Sequence), got {type(train).__name__}"
    )


def train_signature(batch: SequenceBatch) -> dict[str, Any]:
    """What a fit's parameter shapes may depend on, JSON-ready.

    ``D_y``, ``D_u``, the channel names, the sequence lengths and labels (see
    :meth:`Architecture.param_shapes`, :func:`signature_batch`).
    """
    return {
        "D_y": batch.D_y,
        "D_u": batch.D_u,
        "y_names": [str(n) for n in batch[0].y_names],
        "u_names": [str(n) for n in batch[0].u_names],
        "lengths": [int(t) for t in batch.lengths],
        "labels": [None if s.label is None else str(s.label) for s in batch],
    }


def signature_batch(signature: dict[str, Any]) -> SequenceBatch:
    """Random data of the shapes of ``signature`` (:func:`train_signature`).

    Sequences of its dimensions, channel names, lengths and labels.
    """
    d_y, d_u = int(signature["D_y"]), int(signature["D_u"])
    lengths, labels = signature["lengths"], signature["labels"]
    if len(labels) != len(lengths):
        raise ValueError(f"{len(lengths)} lengths but {len(labels)} labels")
    rng = np.random.default_rng(0)
    return SequenceBatch(
        Sequence(
            rng.standard_normal((int(t), d_y)),
            rng.standard_normal((int(t), d_u)) if d_u else None,
            name=f"signature{i}",
            y_names=tuple(signature["y_names"]),
            u_names=tuple(signature["u_names"]) if d_u else (),
            label=label,
        )
        for i, (t, label) in enumerate(zip(lengths, labels, strict=True))
    )


def _trained_d_y(fitted: Any) -> int | None:
    """The ``D_y`` ``fitted`` was trained on, when it records it."""
    d_y = getattr(fitted, "train_signature", {}).get("D_y")
    if d_y is None and "d_y" in getattr(fitted, "extras", {}):
        d_y = fitted.extras["d_y"]
    try:
        return None if d_y is None else int(d_y)
    except (TypeError, ValueError):
        return None


def _checked_fit(fit: Callable[..., Any]) -> Callable[..., Any]:
    """``fit`` with its training data checked and its signature recorded."""
    if getattr(fit, "_boundary_checked", False):
        return fit

    @functools.wraps(fit)
    def checked(self: Architecture, train: Any, *args: Any, **kwargs: Any) -> Any:
        where = f"{self.name}.fit"
        batch = as_training_batch(train, where)
        for seq in batch:
            check_magnitude(seq, where)
        fitted = fit(self, batch, *args, **kwargs)
        if isinstance(fitted, FittedModel) and not fitted.train_signature:
            fitted.train_signature = train_signature(batch)
        return fitted

    checked._boundary_checked = True  # type: ignore[attr-defined]
    return checked


def _checked_predict(predict: Callable[..., Any]) -> Callable[..., Any]:
    """``predict`` with its sequence, ``num_paths`` and ``D_y`` checked."""
    if getattr(predict, "_boundary_checked", False):
        return predict
    sig = inspect.signature(predict)

    @functools.wraps(predict)
    def checked(
        self: Architecture, fitted: Any, sequence: Any, *args: Any, **kwargs: Any
    ) -> Any:
        where = f"{self.name}.predict"
        if not isinstance(sequence, Sequence):
            raise DataValidationError(
                f"{where}: the sequence to forecast must be a Sequence, got "
                f"{type(sequence).__name__}"
            )
        try:
            bound = sig.bind(self, fitted, sequence, *args, **kwargs)
        except TypeError:  # let the method report its own signature error
            return predict(self, fitted, sequence, *args, **kwargs)
        bound.apply_defaults()
        if "num_paths" in bound.arguments:
            s = bound.arguments["num_paths"]
            if isinstance(s, bool) or not isinstance(s, numbers.Integral) or s < 1:
                raise ConfigError(
                    f"{where}: num_paths (S, the sample paths) must be an integer "
                    f">= 1, got {s!r}"
                )
        d_y = _trained_d_y(fitted)
        if d_y is not None and sequence.D_y != d_y:
            raise IncompatibleDataError(
                f"{where}: sequence {sequence.name!r} has D_y={sequence.D_y} but the "
                f"model was trained on D_y={d_y} output channels"
            )
        check_magnitude(sequence, where)
        return predict(self, fitted, sequence, *args, **kwargs)

    checked._boundary_checked = True  # type: ignore[attr-defined]
    return checked


#: dataclass field metadata of a config field that changes how a fit is computed
#: but not what it computes (the same ELBO, up to floating-point rounding): such
#: fields are left out of :func:`config_identity`
EXECUTION_ONLY = "execution_only"


def config_to_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready dict of a (possibly nested) config dataclass."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=list))


# IDENTITY_WHEN_SET (field metadata, defined beside TrainConfig at the bottom of
# the import graph): a field added after results were committed enters a config's
# identity only when it differs from its default


def config_identity(config: Any) -> dict[str, Any]:
    """What identifies a model and its fit, e.g. for result hashes.

    :func:`config_to_dict` without the :data:`EXECUTION_ONLY` fields (at any
    depth) and without :data:`IDENTITY_WHEN_SET` fields at their default.
    """
    out = config_to_dict(config)

    def drop(obj: Any, d: dict[str, Any]) -> None:
        for f in dataclasses.fields(obj):
            if f.metadata.get(EXECUTION_ONLY):
                d.pop(f.name, None)
            elif f.metadata.get(IDENTITY_WHEN_SET) and getattr(obj, f.name) == (
                f.default
            ):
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
        train_signature: what the model was trained on (:func:`train_signature`:
            ``D_y``, ``D_u``, channel names, lengths, labels), recorded by ``fit``;
            empty when unknown (a model loaded from an older checkpoint).
        steps_run: SVI steps run per stage (fewer than the stage's ``steps``
            where :class:`~rgp_zoo.core.config.Convergence` ended it);
            ``None`` for closed-form models.
    """

    architecture: str
    config: Any
    params: dict[str, np.ndarray]
    elbo_trace: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_obs: int = 0
    fit_seconds: float = 0.0
    compile_seconds: float = 0.0
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    train_signature: dict[str, Any] = field(default_factory=dict)
    steps_run: tuple[int, ...] | None = None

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

    Subclasses set ``name``, ``description``, ``Config`` and implement ``predict``
    and either ``fit`` (a closed-form model) or the members of
    :class:`SVIArchitecture`, :class:`DelegatingArchitecture` or
    :class:`LossArchitecture`; each subclass's own
    ``fit`` and ``predict`` are wrapped with the boundary checks of the module
    docstring. :func:`~rgp_zoo.infer.training.fit_model` trains any of them.
    """

    name: ClassVar[str]
    description: ClassVar[str]
    Config: ClassVar[type]
    #: whether the architecture needs a control input ``u`` whatever its config
    #: (see :meth:`uses_control` for a config that reads one)
    needs_control: ClassVar[bool] = False
    #: whether the architecture needs labelled sequences (``Sequence.label``)
    needs_label: ClassVar[bool] = False
    #: whether predictions carry a spread (False for point forecasters)
    probabilistic: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "fit" in cls.__dict__:
            cls.fit = _checked_fit(cls.__dict__["fit"])
        if "predict" in cls.__dict__:
            cls.predict = _checked_predict(cls.__dict__["predict"])

    def param_shapes(
        self, config: Any, signature: dict[str, Any]
    ) -> dict[str, tuple[int, ...]] | None:
        """Names and shapes of :attr:`FittedModel.params`, derived untrained.

        After a fit to data of ``signature`` (:func:`train_signature`);
        ``None`` when the architecture cannot say (checkpoints are then checked
        against the manifest they were saved with only).
        """
        return None

    def default_config(self, **overrides: Any) -> Any:
        """The architecture's config with ``overrides`` applied."""
        return self.Config(**overrides)

    def tiny_config(self, data: SequenceBatch) -> Any:
        """A configuration small enough for smoke tests on ``data`` (seconds)."""
        return self.Config()

    def uses_control(self, config: Any) -> bool:
        """Whether a model of ``config`` reads the control input ``u``.

        :attr:`needs_control`, or, by the configs' convention, a control lag
        ``lag_u > 0`` or ``use_control=True``; ``lag_u=None`` (resolved from the
        data at fit) reads controls only where the data have them. An architecture
        whose config says so otherwise overrides this. For such a config
        :meth:`check_data` refuses data without controls (the registry's contract
        test holds every architecture to that).
        """
        if self.needs_control or getattr(config, "use_control", False) is True:
            return True
        lag_u = getattr(config, "lag_u", None)
        return isinstance(lag_u, int) and not isinstance(lag_u, bool) and lag_u > 0

    def svi_problem(
        self, data: SequenceBatch, config: Any
    ) -> tuple[SVIArchitecture, SequenceBatch, Any] | None:
        """What a fit to ``data`` trains by SVI: ``(architecture, data, config)``.

        The architecture whose NumPyro ``model`` and ``guide`` are fitted, on the
        data and with the config it receives (a wrapper's base, on the data the
        wrapper prepares); ``None`` for an architecture with no NumPyro model
        (closed-form and point forecasters, the GRU).
        """
        return None

    def check_data(self, data: SequenceBatch, config: Any) -> None:
        """Raise :class:`IncompatibleDataError` if ``data`` cannot be used."""
        if self.needs_control and not data.has_control:
            raise IncompatibleDataError(
                f"architecture {self.name!r} needs a control input, but the sequences "
                f"{list(data.names)[:3]} have none"
            )
        if self.needs_label:
            unlabelled = [s.name for s in data if s.label is None]
            if unlabelled:
                raise IncompatibleDataError(
                    f"architecture {self.name!r} needs labelled sequences, but "
                    f"{unlabelled[:3]} have no label"
                )

    def fit(
        self,
        train: SequenceBatch,
        config: Any,
        train_config: TrainConfig,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """Closed-form training on ``train`` (normalised as the protocol requires).

        Architectures trained by SVI, by their own loss or through another
        architecture do not implement it:
        :func:`~rgp_zoo.infer.training.fit_model` trains every kind.
        """
        raise NotImplementedError(
            f"architecture {self.name!r} is not fitted in closed form; train it with "
            "rgp_zoo.infer.fit_model(arch, train, config, train_config, seed=...)"
        )

    def finish_fit(
        self, fitted: FittedModel, train: SequenceBatch, config: Any
    ) -> FittedModel:
        """What the architecture adds to a fit made by the trainer.

        :func:`~rgp_zoo.infer.training.fit_model` calls it with the checked
        training batch; by default ``fitted`` is returned unchanged.
        """
        return fitted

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
    and ``init_params``; :func:`~rgp_zoo.infer.training.fit_model` trains them (by
    :func:`rgp_zoo.infer.fit.fit_svi`, after ``check_data``), and
    :func:`rgp_zoo.infer.training.param_shapes` derives their parameter shapes.
    """

    def svi_problem(
        self, data: SequenceBatch, config: Any
    ) -> tuple[SVIArchitecture, SequenceBatch, Any]:
        """This architecture, on ``data`` as given, with ``config``."""
        return self, data, config

    def training_data(self, train: SequenceBatch, config: Any) -> dict[str, np.ndarray]:
        """Arrays the model consumes; axis :meth:`batch_axis` = the minibatched unit."""
        raise NotImplementedError

    def batch_axis(self, name: str) -> int | None:
        """The axis of training-data entry ``name`` that minibatches index.

        The unit's axis: 0 by default; ``None`` for an entry every minibatch holds
        whole (a mask, a layout).
        """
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


class DelegatingArchitecture(Architecture):
    """An architecture trained as another architecture on transformed data.

    Subclasses implement :meth:`delegate` and :meth:`finish_fit` (which turns
    the other architecture's fit into this one's);
    :func:`~rgp_zoo.infer.training.fit_model` trains the architecture that
    :meth:`delegate` names.
    """

    def delegate(
        self, train: SequenceBatch, config: Any
    ) -> tuple[Architecture, SequenceBatch, Any]:
        """Check ``train`` and return ``(architecture, its data, its config)``."""
        raise NotImplementedError

    def svi_problem(
        self, data: SequenceBatch, config: Any
    ) -> tuple[SVIArchitecture, SequenceBatch, Any] | None:
        """The delegate's SVI problem, on the data and config :meth:`delegate` gives."""
        arch, data, config = self.delegate(data, config)
        return arch.svi_problem(data, config)


@dataclass(frozen=True, kw_only=True)
class LossProblem:
    """What a :class:`LossArchitecture` gives the trainer to minimise.

    :func:`~rgp_zoo.infer.loss.fit_loss` minimises :attr:`loss` by the optimiser
    every trainer shares (:mod:`rgp_zoo.infer.optim`: clipped Adam, the stages'
    learning rates and freeze rule). Step ``i`` draws ``batch_size`` rows of
    :attr:`units` uniformly with replacement, from the key
    ``jax.random.fold_in(key, i)`` (every row at every step when ``batch_size``
    is ``None``), and evaluates :attr:`loss` on them.

    Attributes:
        params: the initial parameters by name (``"cell/ir/kernel"`` → array):
            the names a stage's ``freeze`` substrings match, and the keys of the
            fitted model's :attr:`FittedModel.params`.
        loss: ``loss(params, rows) -> scalar``, jittable: the mean negative
            log-likelihood per scored observation of the units ``rows``.
        units: ``(N_units, ...)``, the training units a minibatch draws rows of
            (e.g. ``(sequence, start)`` pairs of subsequences).
        key: the PRNG key the step number is folded into.
        n_obs: scalar observations of the training data (:attr:`FittedModel.n_obs`).
        remedy: what to try, besides a smaller learning rate, when training
            diverges (for :class:`~rgp_zoo.infer.optim.DivergenceError`).
    """

    params: dict[str, Any]
    loss: Callable[[dict[str, Any], Any], Any]
    units: Any
    key: Any
    n_obs: int
    remedy: str = ""


class LossArchitecture(Architecture):
    """An architecture trained by minimising a loss of its own (no NumPyro model).

    A point-estimated model such as the GRU: :meth:`loss_problem` gives its
    parameters, its loss (a negative log-likelihood per observation) and the
    units a minibatch draws; :func:`~rgp_zoo.infer.training.fit_model` trains it
    (by :func:`rgp_zoo.infer.loss.fit_loss`, after ``check_data``) and then calls
    :meth:`finish_fit`, which adds what prediction needs. The fitted model's
    training trace, minus the loss per logged step, is a log-likelihood per
    observation, not an ELBO: it is ``extras["train_loglik_trace"]`` and the
    ELBO trace is empty.
    """

    def loss_problem(
        self, train: SequenceBatch, config: Any, *, seed: int = 0
    ) -> LossProblem:
        """The loss, initial parameters and units of a fit to ``train`` (checked).

        ``seed`` draws the initial parameters and :attr:`LossProblem.key`.
        """
        raise NotImplementedError
