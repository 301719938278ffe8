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
``model``/``guide`` as a static keyword argument, never as traced arrays
(:mod:`rgp_zoo.models.config_io` turns configs into dicts and back).

Every subclass's ``fit`` and ``predict`` are checked at the boundary (wrapped once
per class by :meth:`Architecture.__init_subclass__`, so the architectures need not
repeat it; :func:`~rgp_zoo.infer.training.fit_model` applies the same checks
to the architectures it trains; the checks are :mod:`rgp_zoo.models.boundary`'s):
``fit`` takes a non-empty :class:`SequenceBatch`
(a list of sequences is converted; an empty one raises
:class:`DataValidationError`) whose channels are of a trainable magnitude, and
records :func:`~rgp_zoo.models.boundary.train_signature` on the fitted model;
``predict`` takes a :class:`Sequence` with the trained ``D_y`` and
``num_paths >= 1``.
"""

from __future__ import annotations

import functools
import inspect
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rgp_zoo.core.config import ConfigError, TrainConfig
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.errors import DataValidationError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models.boundary import (
    as_training_batch,
    check_magnitude,
    train_signature,
)

__all__ = [
    "Architecture",
    "ConfigError",
    "DelegatingArchitecture",
    "FittedModel",
    "IncompatibleDataError",
    "LossArchitecture",
    "LossProblem",
    "SVIArchitecture",
]


class IncompatibleDataError(ValueError):
    """The data does not suit the architecture (e.g. controls needed, none given)."""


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
        train_signature: what the model was trained on
            (:func:`~rgp_zoo.models.boundary.train_signature`:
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

        After a fit to data of ``signature``
        (:func:`~rgp_zoo.models.boundary.train_signature`);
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
