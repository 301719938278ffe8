"""Diagnosis of a diverged SVI fit: the step, and what went non-finite in it.

When a loss of :func:`~rgp_zoo.infer.fit.fit_svi` is NaN or inf, the steps since
the last good snapshot are replayed with the same compiled step, and the ELBO terms
and gradients of the failed step are evaluated under ``jit``; the result is always
a :class:`~rgp_zoo.infer.optim.DivergenceError` naming the step, the last finite
ELBO per observation, the non-finite parameters, ELBO terms (site names) and
gradients and, where there is one, a training value whose square overflows.
Cost: the replayed steps (at most the ``check_every`` of the step loop) and one
more evaluation of the loss and its gradient.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo.infer.minibatch import minibatch
from rgp_zoo.infer.optim import DivergenceError, nonfinite, overflow_note
from rgp_zoo.infer.svi_setup import SVISetup, svi_loss

__all__ = ["raise_divergence"]


def raise_divergence(
    snapshot: tuple[int, Any, Any], losses: list[jax.Array], setup: SVISetup,
    step_keys: np.ndarray, schedule: np.ndarray, lrs: list[float],
    masks: list[Any], arch: Any, config: Any, last_finite: float,
    ran: list[int] | None = None,
) -> None:
    """Raise :class:`DivergenceError` for the first non-finite loss.

    The first non-finite loss after the last good ``snapshot``: the step is found
    from the recorded losses; the parameters before it are replayed from the
    snapshot with the same (jitted) step, and the ELBO terms and gradients of the
    failed step are evaluated under ``jit`` like the step itself.
    Eagerly they would not be: a Cholesky of concrete non-finite or huge values
    raises :class:`~rgp_zoo.gp.linalg.CholeskyError`, and NumPyro validates a
    distribution's concrete parameters (``... got invalid loc parameter``), so
    the divergence would be reported as that error. Whatever goes wrong while
    diagnosing is put in the error's note: the result is always a
    :class:`DivergenceError`.
    """
    start, up, opt_state = snapshot
    tail = np.asarray(jnp.stack(losses[start:]))
    pos = int(start + np.flatnonzero(~np.isfinite(tail))[0])
    finite = float(-tail[pos - start - 1] / setup.n_obs) if pos > start else last_finite
    # schedule indices of the steps run (they skip what the convergence rule cut)
    ran = list(range(len(losses))) if ran is None else ran
    replay, bad = ran[start:pos], ran[pos]
    bad_params: list[str] = []
    bad_terms: list[str] = []
    bad_grads: list[str] = []
    notes: list[str] = []
    try:
        for i in replay:
            up, opt_state, _ = setup.step(
                up, opt_state, step_keys[i], setup.data, schedule[i], lrs[i],
                masks[i], setup.transforms,
            )
        before = setup.unpack(up)
        bad_terms, bad_grads = _bad_terms_and_grads(
            arch, config, setup, before, step_keys[bad], schedule[bad]
        )
        up, opt_state, _ = setup.step(
            up, opt_state, step_keys[bad], setup.data, schedule[bad], lrs[bad],
            masks[bad], setup.transforms,
        )
        bad_params = nonfinite(setup.unpack(up))
    except Exception as exc:  # noqa: BLE001 - the divergence is the error to report
        notes.append(
            f"(The failed step could not be fully diagnosed: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        )
    peak = overflow_note(setup.data)
    if peak is not None:
        notes.append(peak)
    raise DivergenceError(
        bad, finite, bad_params, bad_terms, bad_grads=bad_grads,
        learning_rate=float(lrs[bad]), note=" ".join(notes),
    )


def _bad_terms_and_grads(
    arch: Any, config: Any, setup: SVISetup, uparams: dict[str, Any],
    key: np.ndarray, idx: np.ndarray,
) -> tuple[list[str], list[str]]:
    """The non-finite ELBO terms (site names) and gradients (parameter names).

    At ``uparams``, with the draws of ``key``, the minibatch ``idx`` and the
    particles of the step, evaluated under ``jit``.
    """
    terms_fn = svi_loss(arch, config, setup.n_total, TraceMeanField_ELBO(
        num_particles=setup.elbo.num_particles, sum_sites=False))
    full_batch, axes = setup.full_batch, setup.batch_axes

    def terms_and_grads(up, k, data, idx, tfs):  # noqa: ANN001, ANN202
        batch = data if full_batch else minibatch(data, idx, axes, mode="clip")

        def total(up):  # noqa: ANN001, ANN202
            terms = terms_fn(up, k, batch, tfs)
            return sum(jnp.sum(v) for v in terms.values()), terms

        (_, terms), grads = jax.value_and_grad(total, has_aux=True)(up)
        return terms, grads

    terms, grads = jax.jit(terms_and_grads)(
        uparams, key, setup.data, idx, setup.transforms
    )
    return nonfinite(terms), nonfinite(grads)
