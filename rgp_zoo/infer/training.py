"""Train any architecture: the one entry point, :func:`fit_model`.

The architectures (:mod:`rgp_zoo.models`) declare what is trained — a NumPyro
``model``/``guide`` pair with its training data (:class:`SVIArchitecture`), a
loss of their own with its parameters and units (:class:`LossArchitecture`), a
closed-form fit (:meth:`Architecture.fit`), or another architecture trained on
transformed data (:class:`DelegatingArchitecture`) — and never import the
trainer; this module trains them (:func:`~rgp_zoo.infer.fit.fit_svi` for the
SVI ones, :func:`~rgp_zoo.infer.loss.fit_loss` for the loss ones, both with the
optimiser of :mod:`rgp_zoo.infer.optim`), so the layers point down: ``infer``
imports ``models``, not the reverse.

Every fit goes through the boundary checks of :mod:`rgp_zoo.models.boundary`: a
non-empty :class:`~rgp_zoo.data.sequence.SequenceBatch` (a list of sequences is
converted), channels of a trainable magnitude, the architecture's
``check_data``, and the training signature recorded on the fitted model.
"""

from __future__ import annotations

from typing import Any

from rgp_zoo.core.config import TrainConfig
from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.infer.fit import fit_svi
from rgp_zoo.infer.loss import fit_loss
from rgp_zoo.infer.svi_setup import initial_param_shapes
from rgp_zoo.models.base import (
    Architecture,
    DelegatingArchitecture,
    FittedModel,
    LossArchitecture,
    SVIArchitecture,
)
from rgp_zoo.models.boundary import (
    as_training_batch,
    check_magnitude,
    signature_batch,
    train_signature,
)

__all__ = ["fit_model", "param_shapes"]


def fit_model(
    arch: Architecture,
    data: SequenceBatch | Any,
    config: Any,
    train_config: TrainConfig,
    *,
    seed: int = 0,
) -> FittedModel:
    """Train ``arch`` on ``data`` (already normalised as the protocol requires).

    Args:
        arch: the architecture (e.g. ``get_architecture("gp_narx")``).
        data: the training sequences, a :class:`SequenceBatch` (or a list of
            :class:`~rgp_zoo.data.sequence.Sequence`, or one).
        config: the architecture's config.
        train_config: schedule, batch size, particles (closed-form fits may
            ignore it).
        seed: PRNG seed; the same seed gives the same fit.

    Returns:
        The fitted model (parameters, ELBO trace, training signature).

    Raises:
        DataValidationError: empty or non-sequence data, or channels too large
            to train on (the message starts with ``<name>.fit``).
        IncompatibleDataError: data the architecture cannot use.
        DivergenceError: the loss became non-finite (SVI, or an architecture's
            own loss).
    """
    trained = SVIArchitecture | LossArchitecture | DelegatingArchitecture
    if not isinstance(arch, trained):
        return arch.fit(data, config, train_config, seed=seed)  # checks its input
    where = f"{arch.name}.fit"
    batch = as_training_batch(data, where)
    for seq in batch:
        check_magnitude(seq, where)
    if isinstance(arch, SVIArchitecture):
        arch.check_data(batch, config)
        fitted = fit_svi(arch, batch, config, train_config, seed=seed)
    elif isinstance(arch, LossArchitecture):
        arch.check_data(batch, config)
        fitted = fit_loss(arch, batch, config, train_config, seed=seed)
    else:
        base, base_batch, base_config = arch.delegate(batch, config)
        fitted = fit_model(base, base_batch, base_config, train_config, seed=seed)
    fitted = arch.finish_fit(fitted, batch, config)
    if not fitted.train_signature:
        fitted.train_signature = train_signature(batch)
    return fitted


def param_shapes(
    arch: Architecture, config: Any, signature: dict[str, Any]
) -> dict[str, tuple[int, ...]] | None:
    """Names and shapes of the parameters a fit of ``arch`` gives, untrained.

    For an :class:`SVIArchitecture`, the shapes NumPyro's initialisation gives on
    random data of ``signature``'s dimensions, names and lengths
    (:func:`~rgp_zoo.models.boundary.train_signature`), traced abstractly: nothing is
    compiled (:func:`~rgp_zoo.infer.svi_setup.initial_param_shapes`); otherwise
    :meth:`Architecture.param_shapes` (``None`` when the architecture cannot say).
    """
    if isinstance(arch, SVIArchitecture):
        return initial_param_shapes(arch, signature_batch(signature), config)
    return arch.param_shapes(config, signature)
