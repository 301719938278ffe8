"""The ``peer`` part: GPJax's SVGP against the plain step (``pip install .[peer]``).

Same data, M, B, optimiser (clip + Adam) and float64 as the plain-JAX baseline:
GPJax's ``WhitenedVariationalGaussian`` SVGP with an ARD RBF kernel, Gaussian
likelihood and its own ``elbo`` objective, stepped with ``eqx.filter_value_and_grad``
as ``gpjax.fit`` does. One output, and 62 outputs sharing Z and the kernel (GPJax
has no independent-multi-output SVGP, so its single-output ELBO is vmapped over
the outputs' q(u) and noise, kernel and Z shared). Before timing, both ELBOs are
evaluated at identical parameters on the same batch; GPJax adds its jitter to the
diagonal of ``K_xx`` in q(f) (rgp_zoo only to ``K_zz``), which shifts its ELBO by a
known constant that the check removes. In the vmapped construction GPJax steps the
per-output q(u) and noise in their constrained form (its parameter wrappers do not
vmap), so the ELBO after the timed steps is reported, not compared.
"""

from __future__ import annotations

import importlib.util
import statistics
import time
from functools import partial

from perf.options import RunOptions
from perf.plain_step import make_plain_step, plain_loss, plain_tx
from perf.problems import synthetic_windows
from perf.runner import failure_line, run_worker
from perf.tables import peer_table


def _gpjax_problem(X, Y, Z, ls, var, noise, m, L, jitter):  # noqa: ANN001, ANN202
    import gpjax as gpx
    import jax.numpy as jnp

    kernel = gpx.kernels.RBF(lengthscale=jnp.asarray(ls), variance=jnp.asarray(var))
    # GPJax's jitter is absolute; rgp_zoo's is relative to mean(diag K_zz) = var
    prior = gpx.gps.Prior(
        mean_function=gpx.mean_functions.Zero(), kernel=kernel, jitter=jitter * var
    )
    lik = gpx.likelihoods.Gaussian(obs_stddev=jnp.sqrt(jnp.asarray(noise)))
    q = gpx.variational_families.WhitenedVariationalGaussian(
        prior * lik,
        jnp.asarray(Z),
        variational_mean=jnp.asarray(m)[:, None],
        variational_root_covariance=jnp.asarray(L),
    )
    return q


def _multi_elbo(q, stds, means, roots, batch_X, batch_Y, n_total):  # noqa: ANN001, ANN202
    """Σ_p GPJax elbo with per-output q(u) and noise, shared kernel and Z."""
    import equinox as eqx
    import gpjax as gpx
    import jax

    def one(std, mean, root, y):  # noqa: ANN001, ANN202
        qp = eqx.tree_at(
            lambda t: (
                t.model.likelihood.obs_stddev,
                t.variational_mean,
                t.variational_root_covariance,
            ),
            q,
            (std, mean, root),
        )
        return gpx.objectives.elbo(
            qp, gpx.Dataset(X=batch_X, y=y[:, None], n_total=n_total)
        )

    return jax.numpy.sum(jax.vmap(one)(stds, means, roots, batch_Y.T))


#: the peer problem (float64): windows, input width, inducing points, batch
N, D, M, B = 5000, 1240, 100, 1024
#: the kernel variance and the jitter (relative to it) of both steps
VAR, JITTER = 1.0, 1e-6


def work_peer(task: dict) -> dict:
    """GPJax's step against the plain step, one output and 62 (module docstring)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import gpjax as gpx

    reps = task.get("reps", 8)
    out = {"gpjax": gpx.__version__, "rows": []}
    out["rows"] = [_peer_row(P, reps) for P in (1, 62)]
    return out


def _peer_row(P: int, reps: int) -> dict:
    """One row: the ELBOs at identical parameters, then both steps timed."""
    import jax.numpy as jnp
    import numpy as np

    pb = _peer_problem(P)
    Xd, Yd = jnp.asarray(pb["X"]), jnp.asarray(pb["Y"])
    row = {"outputs": P, "n": N, "d_in": D, "m": M, "b": B}
    # ---- ELBO agreement at identical parameters
    q = _gpjax_problem(pb["X"], pb["Y"][:, 0], pb["Z"], pb["ls"], VAR, pb["noise"][0],
                       pb["m"][0], pb["L"][0], JITTER)
    Xb, Yb = Xd[pb["idx"][0]], Yd[pb["idx"][0]]
    stds = jnp.sqrt(jnp.asarray(pb["noise"]))
    theirs = float(_multi_elbo(q, stds, jnp.asarray(pb["m"])[:, :, None],
                               jnp.asarray(pb["L"]), Xb, Yb, N))
    pp = _plain_params(pb)
    ours = -float(_plain_loss(pp, Xb, Yb))
    row["elbo_gpjax"], row["elbo_plain"] = theirs, ours
    row["elbo_rel_diff_raw"] = abs(theirs - ours) / abs(ours)
    # GPJax adds its jitter to the diagonal of K_xx in q(f): the expected
    # log-likelihood then carries −(N/B)·Σ_p B·jitter/(2σ_p²) more
    offset = N / B * np.sum(B * JITTER * VAR / (2.0 * pb["noise"]))
    row["elbo_rel_diff"] = abs(theirs - (ours - offset)) / abs(ours)
    # ---- timing: GPJax step vs the plain step, interleaved
    params = (q, stds, jnp.asarray(pb["m"])[:, :, None], jnp.asarray(pb["L"]))
    _time_steps(row, params, pp, Xd, Yd, pb["idx"], reps)
    return row


def _peer_problem(P: int) -> dict:
    """Windows, inducing inputs, start parameters and 4 minibatches, ``P`` outputs."""
    import numpy as np

    X, Y = synthetic_windows(N, D, P, np.float64)
    rng = np.random.default_rng(0)
    Z = X[rng.choice(N, M, replace=False)]
    ls = np.full(D, np.sqrt(D))
    noise = np.full(P, 0.05)
    m = 0.3 * rng.standard_normal((P, M))
    L = np.tril(0.02 * rng.standard_normal((P, M, M)), -1) + 0.5 * np.eye(M)
    idx = [rng.permutation(N)[:B].astype(np.int32) for _ in range(4)]
    return {"X": X, "Y": Y, "Z": Z, "ls": ls, "noise": noise, "m": m, "L": L,
            "idx": idx}


def _plain_params(pb: dict) -> dict:
    """The plain step's parameters equal to :func:`_peer_problem`'s."""
    import jax.numpy as jnp
    import numpy as np

    L = pb["L"]
    d = np.diagonal(L, axis1=-2, axis2=-1)
    raw = np.tril(L, -1) + (d + np.log(-np.expm1(-d)))[..., None] * np.eye(M)
    return {
        "log_ls": jnp.log(jnp.asarray(pb["ls"])),
        "log_var": jnp.log(jnp.asarray(VAR)),
        "log_noise": jnp.log(jnp.asarray(pb["noise"])),
        "Z": jnp.asarray(pb["Z"]),
        "q_loc": jnp.asarray(pb["m"]),
        "q_tril_raw": jnp.asarray(raw),
    }


def _plain_loss(pp: dict, Xb, Yb):  # noqa: ANN001, ANN202
    """The plain step's negative ELBO (``analytic``) on one batch."""
    return partial(
        plain_loss,
        n_total=N,
        estimator="analytic",
        min_noise=0.0,
        jitter=JITTER,
    )(pp, None, Xb, Yb)


def _neg_elbo(params, bx, by):  # noqa: ANN001, ANN202
    """GPJax's negative ELBO summed over the outputs, ``params = (q, σ, m, L)``."""
    q_, s_, m_, r_ = params
    return -_multi_elbo(q_, s_, m_, r_, bx, by, N)


def _gpjax_step(tx):  # noqa: ANN001, ANN202
    """GPJax's step as ``gpjax.fit`` takes it: filtered value-and-grad, then ``tx``."""
    import equinox as eqx
    import jax

    @eqx.filter_jit
    def g_step(params, opt_state, X, Y, ix, lr):  # noqa: ANN001, ANN202
        bx, by = X[ix], Y[ix]
        loss, grads = eqx.filter_value_and_grad(_neg_elbo)(params, bx, by)
        upd, opt_state = tx.update(
            grads, opt_state, eqx.filter(params, eqx.is_inexact_array)
        )
        upd = jax.tree.map(lambda u: -lr * u, upd)
        return eqx.apply_updates(params, upd), opt_state, loss

    return g_step


def _time_steps(row: dict, params: tuple, pp: dict, Xd, Yd, idx: list,  # noqa: ANN001
                reps: int) -> None:
    """GPJax's and the plain step interleaved ``reps`` times into ``row``, and the
    ELBO per observation of each after them (a GPJax failure: ``row['error']``)."""
    import equinox as eqx
    import jax
    import numpy as np

    tx = plain_tx()
    arrays = eqx.filter(params, eqx.is_inexact_array)
    g_step = _gpjax_step(tx)
    gst = {"p": params, "o": tx.init(arrays), "i": 0}
    plain = make_plain_step("analytic", N, 0.0, JITTER, tx)
    pst = {"p": pp, "o": tx.init(pp)}
    key = np.asarray(jax.random.PRNGKey(0))

    def run_g():
        i = gst["i"] = gst["i"] + 1
        gst["p"], gst["o"], loss = g_step(
            gst["p"], gst["o"], Xd, Yd, idx[i % 4], 0.01
        )
        loss.block_until_ready()

    def run_p():
        i = gst["i"]
        pst["p"], pst["o"], loss = plain(
            pst["p"], pst["o"], key, Xd, Yd, idx[i % 4], 0.01
        )
        loss.block_until_ready()

    t0 = time.perf_counter()
    try:
        run_g()
    except Exception as e:  # noqa: BLE001 - report, do not crash the run
        row["error"] = f"{type(e).__name__}: {str(e)[:300]}"
        return
    row["gpjax_first_call_s"] = time.perf_counter() - t0
    run_p()
    tg, tp = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        run_g()
        tg.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        run_p()
        tp.append(time.perf_counter() - t0)
    row["gpjax_ms"] = 1e3 * statistics.median(tg)
    row["plain_ms"] = 1e3 * statistics.median(tp)
    row["ratio"] = statistics.median(a / b for a, b in zip(tg, tp, strict=True))
    Xb, Yb = Xd[idx[0]], Yd[idx[0]]
    P = row["outputs"]
    row["final_elbo_per_obs_gpjax"] = -float(_neg_elbo(gst["p"], Xb, Yb)) / (B * P)
    row["final_elbo_per_obs_plain"] = -float(_plain_loss(pst["p"], Xb, Yb)) / (B * P)


def gpjax_installed() -> bool:
    """Whether ``gpjax`` can be imported (the ``peer`` extra)."""
    try:
        return importlib.util.find_spec("gpjax") is not None
    except (ImportError, ValueError):
        return False


def measure_peer(report: dict, opts: RunOptions) -> None:
    """Run the GPJax worker into ``report`` when GPJax is installed; print its table."""
    if not gpjax_installed():
        report["peer"] = {
            "status": "skipped",
            "reason": "gpjax is not installed (pip install .[peer])",
        }
        print("\npeer: skipped - gpjax is not installed (pip install '.[peer]')")
        return
    r = run_worker("peer", {"reps": 5 if opts.mode == "quick" else 8}, 600, opts.env)
    report["peer"] = r
    if r["status"] == "ok":
        print("\n" + peer_table(r["result"]))
    else:
        print(failure_line("peer", r))
