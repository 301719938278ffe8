"""What every trainer of the zoo shares: the optimiser, the freeze rule, divergence.

A :class:`~rgp_zoo.core.config.TrainConfig` trains by Adam (optax's defaults),
after a global gradient-norm clip when ``clip_norm`` is set, with a learning rate
that is constant within each of its stages:

* :func:`learning_rates` is the learning rate of every step, the stages'
  schedule; :func:`lr_schedule` is the same schedule as an optax schedule of the
  step count;
* :func:`adam` is the optax chain. Without a schedule its updates are Adam's
  direction, not yet scaled by the learning rate: the SVI trainer passes the
  step's rate (:func:`learning_rates`) to its compiled step as an argument, so
  its step is cached across fits whatever their schedule. With
  :func:`lr_schedule` the chain ends with the scaling by the learning rate, and
  its updates are the step itself: the trainer of an architecture's own loss
  does that, because the rate is then part of the compiled program (a
  compile-time constant when there is one stage), and the GRU's fits are the
  ones its results were computed with only so (a rate passed as an argument
  changes them in the last bits from the second step on, and after hundreds of
  steps completely);
* :func:`frozen` is the freeze rule: a stage holds fixed every parameter whose
  name contains one of its ``freeze`` substrings;
* :class:`DivergenceError` is what a trainer raises when the loss becomes NaN or
  inf: the step, the last finite value of the objective, and what went
  non-finite (:func:`nonfinite`; :func:`overflow_note` names a training value
  whose square overflows).

The trainers are :func:`~rgp_zoo.infer.fit.fit_svi` (SVI architectures) and
:func:`~rgp_zoo.infer.loss.fit_loss` (architectures that minimise a loss of
their own: the GRU).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from rgp_zoo.core.config import TrainConfig
from rgp_zoo.models.boundary import max_data_magnitude

__all__ = [
    "DivergenceError",
    "adam",
    "frozen",
    "learning_rates",
    "lr_schedule",
    "nonfinite",
    "overflow_note",
]


def adam(
    train_config: TrainConfig, learning_rate: optax.Schedule | None = None
) -> optax.GradientTransformation:
    """The optimiser of ``train_config``: clip (when ``clip_norm`` is set), then Adam.

    Adam is ``optax.scale_by_adam`` with its default moments and epsilon. Without
    ``learning_rate`` the chain ends there: its updates are the direction of the
    step, which the trainer scales by the step's learning rate
    (:func:`learning_rates`). With ``learning_rate`` (:func:`lr_schedule`) the
    chain ends with ``optax.scale_by_learning_rate`` of it, as ``optax.adam``
    does: its updates are the step, to be added to the parameters.
    """
    transforms = [optax.scale_by_adam()]
    if train_config.clip_norm is not None:
        transforms.insert(0, optax.clip_by_global_norm(train_config.clip_norm))
    if learning_rate is not None:
        transforms.append(optax.scale_by_learning_rate(learning_rate))
    return optax.chain(*transforms)


def learning_rates(train_config: TrainConfig) -> list[float]:
    """The learning rate of each step, ``total_steps`` of them, stage after stage."""
    return [s.learning_rate for s in train_config.stages for _ in range(s.steps)]


def lr_schedule(train_config: TrainConfig) -> optax.Schedule:
    """:func:`learning_rates` as an optax schedule of the step count.

    The stages' constant rates joined at the stages' boundaries
    (``optax.join_schedules``); a single stage is its constant, which the
    compiled step then holds as a constant.
    """
    stages = train_config.stages
    boundaries = np.cumsum([s.steps for s in stages])[:-1].tolist()
    return optax.join_schedules(
        [optax.constant_schedule(s.learning_rate) for s in stages], boundaries
    )


def frozen(name: str, patterns: Iterable[str]) -> bool:
    """Whether a stage whose ``freeze`` is ``patterns`` holds parameter ``name`` fixed.

    It does when ``name`` contains one of the substrings; a substring that matches
    no parameter is ignored, so one schedule serves several architectures.
    """
    return any(p in name for p in patterns)


class DivergenceError(FloatingPointError):
    """Training produced a non-finite loss; the message says when, and what went bad.

    Raised by every trainer (``trainer`` names it in the message): SVI, whose
    objective is the ELBO and which names the non-finite ELBO terms, and the
    trainer of an architecture's own loss, whose objective is its
    log-likelihood.

    Attributes:
        step: the first step whose loss was non-finite.
        last_finite_elbo: the last finite value of the objective per observation
            (the ELBO for SVI; NaN if none).
        bad_params: parameter names that are non-finite after that step.
        bad_terms: terms of the objective (site names) that were non-finite at
            that step; ``None`` where the objective has no terms.
        bad_grads: parameter names whose gradient was non-finite at that step.
        learning_rate: the learning rate of that step (``None``: unknown).
        note: what else is known (a diagnosis that could not be completed, the
            largest training value); empty when nothing.
        trainer: who diverged (``"SVI"``, ``"gru training"``).
        objective: what :attr:`last_finite_elbo` is (``"ELBO"``,
            ``"log-likelihood"``).
        remedy: what else to try besides a smaller learning rate.
    """

    def __init__(
        self, step: int, last_finite_elbo: float, bad_params: list[str],
        bad_terms: list[str] | None, *, bad_grads: list[str] | None = None,
        learning_rate: float | None = None, note: str = "", trainer: str = "SVI",
        objective: str = "ELBO",
        remedy: str = "a larger jitter or a larger initial noise",
    ) -> None:
        self.step, self.last_finite_elbo = step, last_finite_elbo
        self.bad_params, self.bad_terms = bad_params, bad_terms
        self.bad_grads = list(bad_grads or [])
        self.learning_rate, self.note = learning_rate, note
        self.trainer, self.objective, self.remedy = trainer, objective, remedy
        known = learning_rate is not None
        at = f" (learning rate {learning_rate:g})" if known else ""
        lr_hint = "a smaller learning rate" + (
            f" than {learning_rate:g}" if known else ""
        )
        terms = "" if bad_terms is None else (
            f"non-finite {objective} terms: {bad_terms or 'none identified'}; "
        )
        super().__init__(
            f"{trainer} diverged at step {step}{at}: loss became non-finite (last "
            f"finite {objective} per observation {last_finite_elbo:.6g}); {terms}"
            f"non-finite gradients: {self.bad_grads or 'none identified'}; "
            f"non-finite parameters after the step: {bad_params or 'none'}."
            f"{' ' + note if note else ''} Try {lr_hint}"
            f"{', ' + remedy if remedy else ''}."
        )

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # the default (cls, (message,)) cannot rebuild the keyword attributes
        return _rebuild_divergence, (
            self.step, self.last_finite_elbo, self.bad_params, self.bad_terms,
            self.bad_grads, self.learning_rate, self.note, self.trainer,
            self.objective, self.remedy,
        )


def _rebuild_divergence(
    step: int, last_finite_elbo: float, bad_params: list[str],
    bad_terms: list[str] | None, bad_grads: list[str], learning_rate: float | None,
    note: str, trainer: str = "SVI", objective: str = "ELBO",
    remedy: str = "a larger jitter or a larger initial noise",
) -> DivergenceError:
    return DivergenceError(step, last_finite_elbo, bad_params, bad_terms,
                           bad_grads=bad_grads, learning_rate=learning_rate, note=note,
                           trainer=trainer, objective=objective, remedy=remedy)


def nonfinite(tree: dict[str, Any]) -> list[str]:
    """The names (keys of ``tree``) whose values hold a NaN or inf, sorted.

    A value may be a pytree (a flax module's parameters); it counts as non-finite
    when one of its leaves does.
    """
    return sorted(
        k for k, v in tree.items()
        if not all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(v))
    )


def overflow_note(data: dict[str, Any]) -> str | None:
    """A note on an overflowing value in the training ``data``, else ``None``.

    Given when the largest magnitude of a floating entry exceeds
    :func:`~rgp_zoo.models.boundary.max_data_magnitude` (an outlier the divergence
    may come from).
    """
    peaks = {
        k: float(jnp.max(jnp.abs(v))) for k, v in data.items()
        if jnp.issubdtype(v.dtype, jnp.floating) and v.size
    }
    if not peaks:
        return None
    name = max(peaks, key=peaks.__getitem__)
    if not peaks[name] > max_data_magnitude():
        return None
    return (
        f"The training data {name!r} holds values up to {peaks[name]:.3g}, whose "
        "squares overflow: normalise the data or remove the outliers."
    )
