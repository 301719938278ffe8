r"""Latent RGP: a recurrent GP with autoregressive latent states (REVARB-style).

Generative process (thesis Fig. 4.2, Appendix A; Mattos et al. 2016). With latent
layers ``l = 1 … H`` of dimension ``D_h`` and lags ``L_h, L_y, L_u``:

.. math::

    h^{(1)}_t &= f^{(1)}([\bar h^{(1)}_{t-1}, \bar u_t]) + \varepsilon^{(1)}_t,\\
    h^{(l)}_t &= f^{(l)}([\bar h^{(l)}_{t-1}, \bar h^{(l-1)}_t]) + \varepsilon^{(l)}_t
        \quad (l \ge 2),\\
    y_t &= g\big([\bar h^{(H)}_t, \bar y_{t-1}]\big) + \varepsilon^{y}_t
        \ \text{(Fig. 4.2a, ``observation_history=True``)}\quad\text{or}\quad
        y_t = g\big(\bar h^{(H)}_t\big) + \varepsilon^{y}_t \ \text{(Fig. 4.2b)},

and with ``control_to_emission=True`` (the fix the thesis proposes in §4.4 for a
control that is too weak when it enters the latent layer only) g also reads the
control window:

.. math::

    y_t = g\big([\bar h^{(H)}_t, \bar y_{t-1}, \bar u_t]\big) + \varepsilon^{y}_t
        \quad\text{or}\quad
        y_t = g\big([\bar h^{(H)}_t, \bar u_t]\big) + \varepsilon^{y}_t,

``ε ~ N(0, diag σ²)``, ``h̄_t = [h_t, …, h_{t−L_h+1}]``, ``ȳ_{t−1} = [y_{t−1}, …,
y_{t−L_y}]``, ``ū_t = [u_t, …, u_{t−L_u+1}]``; every ``f^{(l)}`` and ``g`` is a
multi-output sparse GP of the shared core (:mod:`rgp_zoo.gp.layer`).

Subsequences. Training data are tiles of ``T_sub`` steps (``subsequence_length``)
of each sequence, the last one zero-padded, each preceded by ``C`` context frames
(``C = max(L_y, L_u − 1, W₀)``, ``W₀`` the encoder window, default ``L_h``). The
``L_h`` latent states before a tile, ``h̄_0``, are latent with prior ``N(0, I)``;
the context frames are conditioned on, not modelled. Prediction uses exactly this
set-up with the tile starting after the seed window.

Variational posterior (the guide). ``q(u_f) q(u_g)`` as in the core, and

.. math::

    q(h) = q(\bar h_0 \mid y_{\text{ctx}})\ \prod_{t=1}^{T_{sub}}
        q(h_t \mid \bar h_{t-1}, e_t, c_t),

an amortised, autoregressive Gaussian (:mod:`rgp_zoo.models.recognition`): a
window encoder for ``h̄_0`` from the context frames, then a step MLP run through
the tile in ``lax.scan`` with reparameterised draws. Both means carry a linear
skip ``A y_t`` from the observations (param ``recognition_skip``, initialised to
the outputs' principal components — REVARB initialises the latent means from
the outputs); the step networks learn the correction. Stacked layers are drawn
bottom-up, layer ``l`` reading the drawn window of layer ``l − 1`` as ``e_t``.

ELBO (Appendix A, eqs. A.3–A.22) for one draw of ``(u, h)`` per particle:

.. math::

    \mathcal L = \sum_t \mathbb E_{p(g|u)}\log p(y_t \mid g_t)
      + \sum_{l,t} \mathbb E_{p(f^{(l)}|u)}
          \log \mathcal N(h^{(l)}_t \mid f^{(l)}_t, σ_l^2)
      + \log p(\bar h_0) - \log q(h) - \sum \mathrm{KL}[q(u)\,\|\,p(u)],

the inner Gaussian expectations in closed form (``E log N(x|f,σ²) = log N(x|μ,σ²)
− v/2σ²``; with ``estimator="analytic"`` over ``q(f)`` instead of ``p(f|u)``).
Given the guide's ``h`` the model is *teacher-forced*: all GP inputs are known, so
every layer is one parallel ``sparse_gp_model`` call over ``B·T_sub`` inputs (no
scan in the model). Per-subsequence terms are scaled by ``N_sub / B``
(times ``stride / T_sub`` for overlapping subsequences).

Sites and the ELBO terms they carry (``TraceMeanField_ELBO(sum_sites=False)``; the
names :class:`~rgp_zoo.infer.fit.DivergenceError` reports):

================  ==========================================================
term              meaning
================  ==========================================================
``ell_y``         expected log-likelihood of y (factor)
``ell_h``         expected log transition density of h (factor, per layer)
``h_init``        ``log p(h̄_0)`` of the initial latent window (factor)
``h``             ``−log q(h)``: Monte Carlo entropy of q(h) (latent site)
``f/u``, ``g/u``  ``−KL[q(u) ‖ p(u)]`` in closed form (latent sites)
================  ==========================================================

With ``H ≥ 2`` layer ``l``'s sites are scoped ``layer{l}/`` (``layer2/h``,
``layer2/f/u`` …); ``g``, ``ell_y``, ``noise_y`` stay unscoped. ``h``'s model site
is an ``ImproperUniform`` (its density is in ``h_init``/``ell_h``) and the guide's
is a ``Delta`` at the recursive draw carrying ``log q(h)``. Why this estimator is
right under :class:`~numpyro.infer.TraceMeanField_ELBO` (which ``fit_svi`` uses):
the only closed-form KLs are those of ``u``, whose prior depends on no latent, and
``q(u)`` is independent of ``h`` in the guide — so the mean-field condition holds
— while ``h`` falls back to ``log p − log q`` at the sample (``KL(Delta, ·)``), the
Monte Carlo term of Appendix A. ``Trace_ELBO`` gives the same estimator with a
Monte Carlo KL of ``u``.

Other sites: ``noise_h`` ``(D_h,)`` per layer, ``noise_y`` ``(D_y,)``, the GP
layers' ``f/…`` and ``g/…`` sites (g's inputs are ``L_h·D_h + L_y·D_y`` wide, plus
``L_u·D_u`` with ``control_to_emission``), and the recognition modules
``encoder$params``, ``recognition$params`` and ``recognition_skip``
``(D_h, D_y)`` (per layer) and, for kind ``gru``, ``obs_encoder$params``.

Cost per SVI step: the GP layers ``O(M²·B·T_sub + M³)`` each (shared kernel and
Z), the recognition scan ``O(T_sub)`` sequential MLP passes over ``B`` rows.
References: Mattos et al. 2016 (RGP, REVARB); Wang 2018 (thesis, ch. 4, app. A);
Hensman et al. 2013 (SVGP); Krishnan et al. 2017 (structured inference networks).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
from numpyro import handlers
from numpyro.distributions import Delta, ImproperUniform, Normal, constraints

from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.subsequences import (
    overlap_weight,
    subsequences,
    weighted_observations,
)
from rgp_zoo.gp.kernels import InputBlocks
from rgp_zoo.gp.layer import (
    SparseGPConfig,
    default_lengthscale,
    init_inducing_inputs,
    layer_posterior,
    sparse_gp_guide,
    sparse_gp_model,
)
from rgp_zoo.gp.likelihoods import gaussian_expected_log_lik, noise_variance
from rgp_zoo.models.base import (
    ConfigError,
    FittedModel,
    IncompatibleDataError,
    SVIArchitecture,
)
from rgp_zoo.models.recognition import (
    EncoderConfig,
    RecognitionConfig,
    apply_window_encoder,
    gaussian_draw,
    observation_features,
    sample_recurrent,
    step_network,
    window_encoder,
)
from rgp_zoo.models.rollout import check_seed_window, control_windows

__all__ = ["Config", "LatentRGP", "layer_init_params", "lag_windows"]


def _positive(name: str, value: float) -> None:
    if not (np.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a positive variance, got {value}")


@dataclass(frozen=True, kw_only=True)
class Config:
    """Latent RGP configuration.

    Attributes:
        latent_dim: D_h (≥ 1).
        num_layers: H stacked latent layers (≥ 1).
        lag_h: L_h latent lags (≥ 1).
        lag_y: L_y output lags read by g when ``observation_history`` (≥ 1 then).
        lag_u: L_u control lags (0: no control input).
        observation_history: Fig. 4.2a (g reads ``ȳ_{t−1}``) if True, else 4.2b.
        control_to_emission: g also reads the control window ``ū_t`` (its input
            becomes ``[h̄_t, ȳ_{t−1}, ū_t]``, or ``[h̄_t, ū_t]`` for Fig. 4.2b);
            needs ``lag_u >= 1``.
        subsequence_length: T_sub steps per training subsequence (≥ 1), or
            ``None`` for whole sequences.
        subsequence_stride: steps between the starts of consecutive
            subsequences (1 ≤ stride ≤ T_sub; ``None``: T_sub, a tiling). With
            overlap every per-subsequence term is weighted by ``stride / T_sub``
            (the average over shifted tilings), so the ELBO still counts each
            observation about once; overlap shows the initial-window encoder
            many more starting points.
        transition: the sparse-GP config of every f layer.
        emission: the sparse-GP config of g.
        recognition: the step recognition q(h_t | …).
        encoder: the initial-window encoder q(h̄_0 | context); its ``window``
            (W₀) defaults to ``lag_h``.
        init_noise_h: initial transition noise variance (> 0).
        init_noise_y: initial observation noise variance (> 0).
        min_noise: floor added to both noise variances (≥ 0).
    """

    latent_dim: int = 1
    num_layers: int = 1
    lag_h: int = 20
    lag_y: int = 20
    lag_u: int = 0
    observation_history: bool = True
    control_to_emission: bool = False
    subsequence_length: int | None = 50
    subsequence_stride: int | None = None
    transition: SparseGPConfig = field(default_factory=SparseGPConfig)
    emission: SparseGPConfig = field(default_factory=SparseGPConfig)
    recognition: RecognitionConfig = field(default_factory=RecognitionConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    init_noise_h: float = 0.01
    init_noise_y: float = 0.01
    min_noise: float = 1e-6

    def __post_init__(self) -> None:
        for name, cls in (
            ("transition", SparseGPConfig),
            ("emission", SparseGPConfig),
            ("recognition", RecognitionConfig),
            ("encoder", EncoderConfig),
        ):
            if isinstance(getattr(self, name), dict):
                object.__setattr__(self, name, cls(**getattr(self, name)))
        if int(self.latent_dim) < 1:
            raise ConfigError(f"latent_dim (D_h) must be >= 1, got {self.latent_dim}")
        if int(self.num_layers) < 1:
            raise ConfigError(f"num_layers must be >= 1, got {self.num_layers}")
        if int(self.lag_h) < 1:
            raise ConfigError(f"lag_h must be >= 1, got {self.lag_h}")
        if int(self.lag_u) < 0:
            raise ConfigError(f"lag_u must be >= 0, got {self.lag_u}")
        if int(self.lag_y) < 0:
            raise ConfigError(f"lag_y must be >= 0, got {self.lag_y}")
        if self.observation_history and int(self.lag_y) < 1:
            raise ConfigError(
                "observation_history=True (Fig. 4.2a) needs lag_y >= 1, got "
                f"{self.lag_y}; set observation_history=False for y_t = g(h̄_t)"
            )
        if self.control_to_emission and int(self.lag_u) < 1:
            raise ConfigError(
                "control_to_emission=True feeds the control window ū_t to the "
                f"emission g, so it needs lag_u >= 1, got lag_u={self.lag_u}"
            )
        if self.subsequence_length is not None and int(self.subsequence_length) < 1:
            raise ConfigError(
                "subsequence_length must be >= 1 or None, got "
                f"{self.subsequence_length}"
            )
        if self.subsequence_stride is not None:
            stride = int(self.subsequence_stride)
            if self.subsequence_length is None:
                raise ConfigError(
                    "subsequence_stride needs a subsequence_length (None means whole "
                    "sequences, which cannot overlap)"
                )
            if not 1 <= stride <= int(self.subsequence_length):
                raise ConfigError(
                    f"subsequence_stride must be in [1, subsequence_length="
                    f"{self.subsequence_length}], got {self.subsequence_stride}"
                )
        _positive("init_noise_h", self.init_noise_h)
        _positive("init_noise_y", self.init_noise_y)
        if not (np.isfinite(self.min_noise) and self.min_noise >= 0):
            raise ConfigError(f"min_noise must be >= 0, got {self.min_noise}")

    @property
    def y_lags(self) -> int:
        """Output lags g actually reads (0 for Fig. 4.2b)."""
        return int(self.lag_y) if self.observation_history else 0

    @property
    def emission_u_lags(self) -> int:
        """Control lags g reads (``lag_u`` with ``control_to_emission``, else 0)."""
        return int(self.lag_u) if self.control_to_emission else 0

    @property
    def init_window(self) -> int:
        """W₀: context frames read by the initial-window encoder."""
        return int(self.encoder.window or self.lag_h)

    @property
    def overlap_weight(self) -> float:
        """``stride / T_sub``, the weight of each subsequence's terms (1: tiling)."""
        return overlap_weight(self.subsequence_length, self.subsequence_stride)

    @property
    def context(self) -> int:
        """C: frames needed before the first modelled step (the minimum seed)."""
        return max(self.y_lags, int(self.lag_u) - 1, self.init_window)


# ----------------------------------------------------------------------------------
# helpers shared with gp_ssm
# ----------------------------------------------------------------------------------


@partial(jax.jit, static_argnums=(1, 2, 3), static_argnames=("one_hot",))
def lag_windows(
    x: jax.Array, lags: int, start: int, T: int, *, one_hot: bool = False
) -> jax.Array:
    """Windows ``[x_{start+s}, x_{start+s−1}, …, x_{start+s−lags+1}]`` for ``s < T``.

    Args:
        x: ``(B, T_all, D)``; needs ``start − lags + 1 ≥ 0`` and ``start + T ≤ T_all``.
        lags: window length (0 gives ``(B, T, 0)``).
        start: position of the most recent frame of step 0's window.
        T: number of steps.
        one_hot: build the windows as one product with a constant 0/1 matrix
            ``(T, lags, T_all)`` instead of one gather. The values are the same
            (each entry is one frame times 1 plus zeros); the reverse pass is one
            product instead of a scatter-add. For the latent windows, which
            gradients flow through: it costs ``B·T·lags·T_all·D`` multiply-adds,
            so for small ``D``.

    Both forms are one operation where ``lags`` slices and a concatenation were,
    which compiles a smaller step (``docs/performance.md``, *Measurements behind
    the code*).

    Returns:
        ``(B, T, lags·D)``, most recent first (the layout of
        :mod:`rgp_zoo.data.windows`).
    """
    B, T_all, D = x.shape
    if lags == 0:
        return jnp.zeros((B, T, 0), x.dtype)
    source = start + np.arange(T)[:, None] - np.arange(lags)[None, :]  # (T, lags)
    if not one_hot:
        # rows of the flattened (B·T_all, D) frames, in output order: the gather
        # writes each window contiguously (no transpose after it); in range by
        # construction, so "clip" skips the out-of-bounds masking pass
        rows = np.arange(B)[:, None, None] * T_all + source[None]  # (B, T, lags)
        return jnp.take(x.reshape(B * T_all, D), rows.reshape(-1), axis=0,
                        mode="clip").reshape(B, T, lags * D)
    select = (source[..., None] == np.arange(T_all)).astype(x.dtype)
    return jnp.einsum("skt,btd->bskd", select, x).reshape(B, T, lags * D)


def _flat_blocks(*windows: jax.Array) -> jax.Array | InputBlocks:
    """A GP layer's inputs ``(B·T, Σ D_b)`` from windows ``(B, T, D_b)``, as blocks.

    The latent windows need an input gradient, the observed ones do not: as
    :class:`~rgp_zoo.gp.kernels.InputBlocks` the kernel's reverse pass forms it for
    the latent columns only. Empty windows are dropped; one window stays an array.
    """
    flat = [w.reshape(-1, w.shape[-1]) for w in windows if w.shape[-1] > 0]
    return flat[0] if len(flat) == 1 else InputBlocks(tuple(flat))


def layer_init_params(
    prefix: str, X: np.ndarray, d_out: int, gp: SparseGPConfig, seed: int
) -> dict[str, np.ndarray]:
    """Initial Z (a subset of the rows of ``X``) and ARD lengthscales from ``X``."""
    Z = init_inducing_inputs(X, gp.num_inducing, seed)
    if not gp.share_inducing:
        Z = np.broadcast_to(Z, (d_out,) + Z.shape).copy()
    ls = (
        default_lengthscale(X)
        if gp.init_lengthscale is None
        else np.full(X.shape[1], gp.init_lengthscale)
    )
    if not gp.share_kernel:
        ls = np.broadcast_to(ls, (d_out, X.shape[1])).copy()
    out = {f"{prefix}/Z": Z}
    if gp.hyperparameters == "point":
        out[f"{prefix}/kernel/lengthscale"] = ls
    else:
        out[f"{prefix}/kernel/lengthscale_loc"] = np.log(ls)
    return out


def _pca_skip(Y: np.ndarray, d_h: int) -> np.ndarray:
    """The initial skip ``A (D_h, D_y)`` of the recognition mean (PCA of ``Y``).

    ``A y`` are the top-``D_h`` principal components of ``Y`` scaled to unit
    variance (rows past ``D_y`` zero), so that at initialisation
    ``E q(h_t) ≈ A y_t`` — REVARB initialises the latent means from the outputs.
    """
    Yc = Y - Y.mean(axis=0)
    _, s, Vt = np.linalg.svd(Yc, full_matrices=False)
    k = min(d_h, Vt.shape[0])
    std = s[:k] / np.sqrt(max(len(Y) - 1, 1))
    A = np.zeros((d_h, Y.shape[1]), Y.dtype)
    A[:k] = Vt[:k] / np.where(std > 1e-12, std, 1.0)[:, None]
    return A


def _layer_prefix(layer: int, num_layers: int) -> str:
    return "" if num_layers == 1 else f"layer{layer + 1}"


def _layer_scope(layer: int, num_layers: int) -> contextlib.AbstractContextManager:
    prefix = _layer_prefix(layer, num_layers)
    return handlers.scope(prefix=prefix) if prefix else contextlib.nullcontext()


def _scoped(prefix: str, name: str) -> str:
    return f"{prefix}/{name}" if prefix else name


def _context_features(y: jax.Array, u: jax.Array, C: int, W0: int) -> jax.Array:
    """The encoder's input: the last ``W₀`` context frames, most recent first."""
    return jnp.concatenate(
        [lag_windows(y, W0, C - 1, 1)[:, 0], lag_windows(u, W0, C - 1, 1)[:, 0]], -1
    )


class LatentRGP(SVIArchitecture):
    """REVARB-style latent RGP with an amortised recurrent recognition guide."""

    name = "latent_rgp"
    description = (
        "Latent RGP (REVARB): h_t = f([h̄_{t-1}, ū_t]) + ε, "
        "y_t = g([h̄_t, ȳ_{t-1}]) + ε, amortised recurrent q(h)"
    )
    Config = Config

    def tiny_config(self, data: SequenceBatch) -> Config:
        """Two lags, five inducing points, 8-unit recognition nets."""
        small = {"hidden": (8,)}
        return Config(
            latent_dim=1,
            lag_h=2,
            lag_y=2,
            lag_u=2 if data.has_control else 0,
            subsequence_length=20,
            transition=SparseGPConfig(num_inducing=5),
            emission=SparseGPConfig(num_inducing=5),
            recognition=RecognitionConfig(**small, window=3),
            encoder=EncoderConfig(**small),
        )

    def check_data(self, data: SequenceBatch, config: Config) -> None:
        """Controls are required iff ``lag_u > 0``."""
        if config.lag_u > 0 and not data.has_control:
            where = " (control_to_emission=True)" if config.control_to_emission else ""
            raise IncompatibleDataError(
                f"latent_rgp with lag_u={config.lag_u}{where} needs a control input, "
                f"but the sequences {list(data.names)[:3]} have none"
            )

    def training_data(
        self, train: SequenceBatch, config: Config
    ) -> dict[str, np.ndarray]:
        """Context-prefixed, zero-padded subsequences.

        Returns:
            ``y (N_sub, C + T_sub, D_y)``, ``u (N_sub, C + T_sub, L_u>0 ? D_u : 0)``
            and ``mask (N_sub, T_sub)`` (1 on real steps).

        Raises:
            WindowError: a sequence has no step after the ``C`` context frames.
            IncompatibleDataError: ``lag_u > 0`` without controls.
        """
        self.check_data(train, config)
        C = config.context
        return subsequences(
            train,
            length=config.subsequence_length,
            stride=config.subsequence_stride,
            context=C,
            use_control=config.lag_u > 0,
            min_steps=C + 1,
            too_short=f"too short for the latent RGP's context of C={C} frames "
            f"(lag_y={config.y_lags}, lag_u={config.lag_u}, encoder window="
            f"{config.init_window}); it needs at least {C + 1} steps to form one "
            "training window",
        )

    def n_obs(self, data: dict[str, np.ndarray], config: Config) -> int:
        """Real (unpadded) steps × D_y, overlap-weighted (≈ the observations)."""
        return weighted_observations(data, config.overlap_weight)

    def init_params(
        self, data: dict[str, np.ndarray], config: Config, seed: int
    ) -> dict[str, np.ndarray]:
        """Z, lengthscales and the recognition skip from the data.

        Pseudo-inputs are data windows for the observed columns and ``N(0, 1)``
        draws (the scale of h̄_0's prior) for the latent ones; the skip is
        :func:`_pca_skip` of the outputs.
        """
        rng = np.random.default_rng(seed)
        y, u, mask = data["y"], data["u"], data["mask"]
        C, L, D = config.context, config.lag_h, config.latent_dim
        idx = np.argwhere(mask > 0)
        idx = idx[rng.permutation(len(idx))[:2000]]
        n = len(idx)
        pos = C + idx[:, 1]

        def window(x: np.ndarray, lags: int, offset: int) -> np.ndarray:
            rows = [x[idx[:, 0], pos - offset - k] for k in range(lags)]
            return np.concatenate(rows, -1) if rows else np.zeros((n, 0), x.dtype)

        out: dict[str, np.ndarray] = {}
        exo = window(u, config.lag_u, 0)
        for layer in range(config.num_layers):
            prefix = _scoped(_layer_prefix(layer, config.num_layers), "f")
            X = np.concatenate([rng.standard_normal((n, L * D)), exo], -1)
            out.update(layer_init_params(prefix, X, D, config.transition, seed + layer))
            exo = rng.standard_normal((n, L * D))
        Xg = np.concatenate(
            [exo, window(y, config.y_lags, 1), window(u, config.emission_u_lags, 0)],
            -1,
        )
        out.update(layer_init_params("g", Xg, y.shape[-1], config.emission, seed + 99))
        skip = _pca_skip(y[:, C:][mask > 0], D)
        for layer in range(config.num_layers):
            out[
                _scoped(_layer_prefix(layer, config.num_layers), "recognition_skip")
            ] = skip
        return out

    # ------------------------------------------------------------------ model/guide

    def model(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """Teacher-forced model given the guide's ``h`` (see module docstring)."""
        y, u, mask = batch["y"], batch["u"], batch["mask"]
        B, T = mask.shape
        C, L, D, H = config.context, config.lag_h, config.latent_dim, config.num_layers
        m = mask.reshape(1, B * T).astype(y.dtype)
        sub = n_total / B * config.overlap_weight
        exo = lag_windows(u, config.lag_u, C, T)
        for layer in range(H):
            with _layer_scope(layer, H):
                with handlers.scale(scale=sub):
                    h = numpyro.sample(
                        "h",
                        ImproperUniform(
                            constraints.real, (), event_shape=(B, L + T, D)
                        ),
                    )
                    numpyro.factor(
                        "h_init", jnp.sum(Normal(0.0, 1.0).log_prob(h[:, :L]))
                    )
                X = _flat_blocks(lag_windows(h, L, L - 1, T, one_hot=True), exo)
                with handlers.scope(prefix="f"):
                    f_mean, f_var = sparse_gp_model(
                        X, d_out=D, config=config.transition
                    )
                noise_h = noise_variance(
                    "noise_h", D, config.init_noise_h, config.min_noise
                )
                ell_h = gaussian_expected_log_lik(
                    h[:, L:].reshape(B * T, D).T, f_mean, f_var, noise_h[:, None]
                )
                with handlers.scale(scale=sub):
                    numpyro.factor("ell_h", jnp.sum(ell_h * m))
            # h̄_t: input of the next layer / of g
            exo = lag_windows(h, L, L, T, one_hot=True)
        P = y.shape[-1]
        Xg = _flat_blocks(
            exo,
            lag_windows(y, config.y_lags, C - 1, T),
            lag_windows(u, config.emission_u_lags, C, T),
        )
        with handlers.scope(prefix="g"):
            g_mean, g_var = sparse_gp_model(Xg, d_out=P, config=config.emission)
        noise_y = noise_variance("noise_y", P, config.init_noise_y, config.min_noise)
        ell_y = gaussian_expected_log_lik(
            y[:, C:].reshape(B * T, P).T, g_mean, g_var, noise_y[:, None]
        )
        with handlers.scale(scale=sub):
            numpyro.factor("ell_y", jnp.sum(ell_y * m))

    def guide(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """q(u_f) q(u_g) and the amortised recurrent q(h) (see module docstring)."""
        y, u, mask = batch["y"], batch["u"], batch["mask"]
        B, T = mask.shape
        C, L, D, H = config.context, config.lag_h, config.latent_dim, config.num_layers
        rec = config.recognition
        sub = n_total / B * config.overlap_weight
        mu0, s0 = window_encoder(
            "encoder",
            config.encoder,
            _context_features(y, u, C, config.init_window),
            H * L * D,
        )
        feat = observation_features("obs_encoder", rec, y[:, C:], u[:, C:], mask)
        exo = lag_windows(u, config.lag_u, C, T)
        P = y.shape[-1]
        y_obs = y[:, C:] * mask[..., None].astype(y.dtype)
        # context frames aligned with the initial window's steps (oldest first)
        n_ctx = min(L, C)
        y_pre = jnp.concatenate(
            [jnp.zeros((B, L - n_ctx, P), y.dtype), y[:, C - n_ctx : C]], axis=1
        )
        for layer in range(H):
            # the initial window's and the recursion's noise, from the seed handler
            k0, k1 = numpyro.prng_key(), numpyro.prng_key()
            with _layer_scope(layer, H):
                skip = numpyro.param("recognition_skip", jnp.zeros((D, P), y.dtype))
            block = slice(layer * L * D, (layer + 1) * L * D)
            loc0 = mu0[:, block].reshape(B, L, D) + y_pre @ skip.T
            h0, log_q0 = gaussian_draw(k0, loc0, s0[:, block].reshape(B, L, D))
            log_q0 = jnp.sum(log_q0, axis=-1)
            with _layer_scope(layer, H):
                net = step_network(
                    "recognition",
                    rec,
                    L * D + exo.shape[-1] + feat.shape[-1],
                    D,
                    y.dtype,
                    d_window=L * D,
                )
                h_steps, log_q = sample_recurrent(
                    net,
                    k1,
                    h0[:, ::-1].reshape(B, L * D),
                    exo,
                    feat,
                    mask,
                    d_h=D,
                    init_scale=rec.init_scale,
                    min_scale=rec.min_scale,
                    loc_offset=y_obs @ skip.T if rec.kind != "control" else None,
                )
                h = jnp.concatenate([h0, h_steps], axis=1)
                with handlers.scale(scale=sub):
                    numpyro.sample(
                        "h",
                        Delta(
                            h, log_density=jnp.sum(log_q0) + jnp.sum(log_q), event_dim=3
                        ),
                    )
                with handlers.scope(prefix="f"):
                    sparse_gp_guide(
                        d_in=L * D + exo.shape[-1], d_out=D, config=config.transition
                    )
            exo = lag_windows(h, L, L, T, one_hot=True)
        with handlers.scope(prefix="g"):
            sparse_gp_guide(
                d_in=exo.shape[-1]
                + config.y_lags * y.shape[-1]
                + config.emission_u_lags * u.shape[-1],
                d_out=y.shape[-1],
                config=config.emission,
            )

    # --------------------------------------------------------------------- predict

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
        """Encode the seed into ``h̄_0``, then free-simulate h and y jointly.

        Each path draws its initial latent window from the encoder's
        ``q(h̄_0 | last W₀ seed frames)`` and one ``u ~ q(u)`` per GP layer, then per
        step ``f | u``, ``g | u`` and the noises (as GP-NARX, the correlation of f
        across steps given u is not carried). ``latent_samples`` holds the
        simulated latent paths ``(S, T, H·D_h)`` (layers concatenated); seed steps
        hold the encoded ``h̄_0`` where it falls inside the seed, NaN before.
        """
        config: Config = fitted.config
        params = fitted.params
        h_steps = check_seed_window(sequence, seed_length, horizon, config.context)
        C, L, D, H = config.context, config.lag_h, config.latent_dim, config.num_layers
        d_y = int(np.shape(params["g/q_loc"])[0])
        f1 = _scoped(_layer_prefix(0, H), "f")
        d_u = (int(np.shape(params[f"{f1}/Z"])[-1]) - L * D) // max(config.lag_u, 1)
        if sequence.D_y != d_y:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has D_y={sequence.D_y} but the model was "
                f"trained on D_y={d_y}"
            )
        if config.lag_u > 0 and sequence.D_u != d_u:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has D_u={sequence.D_u} controls but the "
                f"model was trained with D_u={d_u} (lag_u={config.lag_u})"
            )
        u_all = sequence.u if config.lag_u > 0 else np.zeros((sequence.T, 0))
        u_win = control_windows(sequence, config.lag_u, seed_length, h_steps)
        u_win_g = u_win if config.control_to_emission else u_win[:, :0]
        dtype = jnp.asarray(params["noise_y"]).dtype
        ctx_y = jnp.asarray(sequence.y[None, seed_length - C : seed_length], dtype)
        ctx_u = jnp.asarray(u_all[None, seed_length - C : seed_length], dtype)
        mu0, s0 = apply_window_encoder(
            params,
            "encoder",
            config.encoder,
            _context_features(ctx_y, ctx_u, C, config.init_window),
            H * L * D,
        )
        posts = [
            layer_posterior(
                params, _scoped(_layer_prefix(i, H), "f"), D, config.transition
            )
            for i in range(H)
        ]
        post_g = layer_posterior(params, "g", d_y, config.emission)
        noise_h = (
            jnp.stack(
                [
                    jnp.asarray(params[_scoped(_layer_prefix(i, H), "noise_h")], dtype)
                    for i in range(H)
                ]
            )
            + config.min_noise
        )
        noise_y = jnp.asarray(params["noise_y"], dtype) + config.min_noise
        key = jax.random.PRNGKey(seed)
        k_init, k_g, k_roll, *k_f = jax.random.split(key, 3 + H)
        n_ctx = min(L, C)
        y_pre = jnp.concatenate(
            [jnp.zeros((L - n_ctx, d_y), dtype), ctx_y[0, C - n_ctx :]], axis=0
        )
        skips = jnp.stack(
            [
                jnp.asarray(
                    params[_scoped(_layer_prefix(i, H), "recognition_skip")], dtype
                )
                for i in range(H)
            ]
        )  # (H, D, D_y)
        loc0 = mu0.reshape(1, H, L, D) + jnp.einsum("lp,hdp->hld", y_pre, skips)[None]
        h0 = loc0 + s0.reshape(1, H, L, D) * jax.random.normal(
            k_init, (num_paths, H, L, D), dtype
        )  # oldest first
        alphas = [p.sample_alpha(k, num_paths) for p, k in zip(posts, k_f, strict=True)]
        alpha_g = post_g.sample_alpha(k_g, num_paths)
        seed_y = jnp.asarray(
            sequence.y[seed_length - config.y_lags : seed_length], dtype
        )
        ys, hs = _simulate(
            tuple(posts),
            tuple(alphas),
            post_g,
            alpha_g,
            noise_h,
            noise_y,
            h0,
            seed_y,
            jnp.asarray(u_win, dtype),
            jnp.asarray(u_win_g, dtype),
            k_roll,
        )
        S = num_paths
        seed_part = np.broadcast_to(sequence.y[:seed_length], (S, seed_length, d_y))
        samples = np.concatenate([seed_part, np.asarray(ys)], axis=1)
        latent = np.full((S, seed_length + h_steps, H * D), np.nan)
        latent[:, seed_length:] = np.asarray(hs)
        n0 = min(L, seed_length)
        pre = np.asarray(h0)[:, :, L - n0 :]  # (S, H, n0, D)
        latent[:, seed_length - n0 : seed_length] = np.moveaxis(pre, 1, 2).reshape(
            S, n0, H * D
        )
        return Prediction(
            samples=samples,
            seed_length=seed_length,
            sequence_name=sequence.name,
            latent_samples=latent,
        )


@partial(jax.jit)
def _simulate(
    posts,
    alphas,
    post_g,
    alpha_g,
    noise_h,
    noise_y,
    h0,
    seed_y,
    u_win,
    u_win_g,
    key,
):
    """Joint free simulation of the latent layers and y; see :meth:`LatentRGP.predict`.

    ``u_win (H_steps, L_u·D_u)`` drives the first latent layer and ``u_win_g`` (the
    same windows with ``control_to_emission``, else ``(H_steps, 0)``) the emission.

    Returns:
        ``y (S, H_steps, D_y)`` and ``h (S, H_steps, H·D_h)``.
    """
    S, H, L, D = h0.shape
    Ly, Dy = seed_y.shape
    hwins = tuple(h0[:, i, ::-1].reshape(S, L * D) for i in range(H))
    ywin = jnp.broadcast_to(seed_y[::-1].reshape(1, Ly * Dy), (S, Ly * Dy))
    keys = jax.random.split(key, u_win.shape[0])

    def step(carry, inputs):  # noqa: ANN001, ANN202
        hwins, ywin = carry
        u_t, ug_t, k = inputs
        ks = jax.random.split(k, H + 1)
        exo = jnp.broadcast_to(u_t, (S, u_t.shape[-1]))
        new, hs = [], []
        for i in range(H):
            x = jnp.concatenate([hwins[i], exo], -1)
            mean, var = posts[i].f_given_u(x, alphas[i])
            eps = jax.random.normal(ks[i], mean.shape, mean.dtype)
            h_t = mean + jnp.sqrt(var + noise_h[i]) * eps
            window = jnp.concatenate([h_t, hwins[i][:, : (L - 1) * D]], -1)
            new.append(window)
            hs.append(h_t)
            exo = window
        ug = jnp.broadcast_to(ug_t, (S, ug_t.shape[-1]))
        mean, var = post_g.f_given_u(jnp.concatenate([exo, ywin, ug], -1), alpha_g)
        y_t = mean + jnp.sqrt(var + noise_y) * jax.random.normal(
            ks[H], mean.shape, mean.dtype
        )
        if Ly:
            ywin = jnp.concatenate([y_t, ywin[:, : (Ly - 1) * Dy]], -1)
        return (tuple(new), ywin), (y_t, jnp.concatenate(hs, -1))

    _, (ys, hs) = jax.lax.scan(step, (hwins, ywin), (u_win, u_win_g, keys))
    return jnp.swapaxes(ys, 0, 1), jnp.swapaxes(hs, 0, 1)
