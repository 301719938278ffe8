r"""A GRU with a Gaussian output head (``"gru"``), the neural baseline.

One GRU layer (``flax.linen.GRUCell``, hidden size ``D_h``)
reads :math:`x_t = [y_{t-1}, u_t]` and a dense head outputs
:math:`y_t\sim\mathcal N(m_t, s_t^2)` per output, :math:`m_t = y_{t-1} + \mathrm{head}`
(residual, as Martinez et al. 2017; optional) and
:math:`s_t = s_{\min} + \mathrm{softplus}(\cdot)`. Trained by minimising the
one-step negative log-likelihood per observation on random subsequences (hidden state
starts at zero on each; the first ``burn_in`` steps are not scored): the module
declares that loss (:meth:`GRUBaseline.loss_problem`, a
:class:`~rgp_zoo.models.base.LossArchitecture`) and
:func:`rgp_zoo.infer.fit_model <rgp_zoo.infer.training.fit_model>` minimises it with
the optimiser every trainer shares (Adam over the stages of the
:class:`~rgp_zoo.core.config.TrainConfig`, :mod:`rgp_zoo.infer.loss`). Prediction warms
the hidden state up on the seed window (teacher forcing), then feeds each path's own
sampled outputs back. Parameters are stored flat (``"cell/ir/kernel"`` → array); see
:func:`flatten_params` / :func:`unflatten_params`. Its training trace is a
log-likelihood, not an ELBO, so it is stored as ``extras["train_loglik_trace"]`` and
the ELBO trace is left empty (``elbo_per_obs`` not applicable).

Follows the :class:`~rgp_zoo.models.base.Architecture` contract and returns the
shared :class:`~rgp_zoo.core.prediction.Prediction`, so the same metrics score it
and the GP models.

References: Martinez, Black & Romero (2017), *On human motion prediction using
recurrent neural networks*; Cho et al. (2014) for the GRU.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models._baseline_checks import (
    _check_int,
    _check_output_dim,
    _check_positive,
    _control_or_error,
    _n_obs,
    _with_seed,
)
from rgp_zoo.models.base import (
    ConfigError,
    FittedModel,
    LossArchitecture,
    LossProblem,
)
from rgp_zoo.models.rollout import check_seed_window

__all__ = [
    "GRUBaseline",
    "GRUConfig",
    "flatten_params",
    "unflatten_params",
]


@dataclass(frozen=True, kw_only=True)
class GRUConfig:
    """GRU with a Gaussian output head.

    Attributes:
        hidden_size: GRU state size ``D_h >= 1``.
        subsequence_length: training subsequence length ``L >= 2`` (one-step
            predictions per subsequence; clipped to the shortest sequence − 1).
        burn_in: leading predictions of each subsequence not scored (the state
            starts at zero there), ``0 <= burn_in < subsequence_length``.
        min_std: lower bound added to the predicted std (> 0), in the units the
            model is trained in (normalised). Without it the NLL on noise-free data
            drives the std to 0 and Adam's steps blow up; 1e-2 measured stable on
            the thesis sine.
        residual: predict ``y_t − y_{t−1}`` (mean = ``y_{t−1}`` + head).
    """

    hidden_size: int = 32
    subsequence_length: int = 50
    burn_in: int = 5
    min_std: float = 1e-2
    residual: bool = True

    def __post_init__(self) -> None:
        _check_int("GRUConfig.hidden_size", self.hidden_size, 1)
        _check_int("GRUConfig.subsequence_length", self.subsequence_length, 2)
        _check_int("GRUConfig.burn_in", self.burn_in, 0)
        if self.burn_in >= self.subsequence_length:
            raise ConfigError(
                f"GRUConfig.burn_in={self.burn_in} must be < subsequence_length="
                f"{self.subsequence_length} (no step would be scored)"
            )
        _check_positive("GRUConfig.min_std", self.min_std)
        if not isinstance(self.residual, bool):
            raise ConfigError(
                f"GRUConfig.residual must be a bool, got {self.residual!r}"
            )


def flatten_params(tree: Mapping[str, Any], sep: str = "/") -> dict[str, np.ndarray]:
    """Nested parameter dict → flat ``{"cell/ir/kernel": array}`` of NumPy arrays.

    Args:
        tree: nested mapping of arrays (e.g. flax ``variables["params"]``).
        sep: separator of the flat names; must not occur in any key.
    """
    out: dict[str, np.ndarray] = {}

    def walk(node: Mapping[str, Any], prefix: str) -> None:
        for key, value in node.items():
            if sep in str(key):
                raise ValueError(
                    f"parameter key {key!r} contains the separator {sep!r}"
                )
            name = f"{prefix}{sep}{key}" if prefix else str(key)
            if isinstance(value, Mapping):
                walk(value, name)
            else:
                out[name] = np.asarray(value)

    walk(tree, "")
    return out


def unflatten_params(flat: Mapping[str, Any], sep: str = "/") -> dict[str, Any]:
    """Inverse of :func:`flatten_params` (arrays are kept as given)."""
    tree: dict[str, Any] = {}
    for name, value in flat.items():
        *parents, leaf = name.split(sep)
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


@functools.lru_cache(maxsize=16)
def _gru_net(hidden_size: int, d_y: int, min_std: float, residual: bool) -> Any:
    """The flax module (built lazily so importing this file does not import flax)."""
    import flax.linen as nn

    class _GRUNet(nn.Module):
        """One GRU step + Gaussian head: ``(h, x=[y_prev, u]) → (h', mean, std)``."""

        def setup(self) -> None:
            self.cell = nn.GRUCell(features=hidden_size)
            self.head = nn.Dense(2 * d_y)

        def __call__(self, h: jax.Array, x: jax.Array):
            h, _ = self.cell(h, x)
            out = self.head(h)
            mean = out[..., :d_y]
            if residual:
                mean = mean + x[..., :d_y]
            std = min_std + nn.softplus(out[..., d_y:])
            return h, mean, std

    return _GRUNet()


def _gaussian_nll(y: jax.Array, mean: jax.Array, std: jax.Array) -> jax.Array:
    return 0.5 * (jnp.log(2 * jnp.pi) + 2 * jnp.log(std) + ((y - mean) / std) ** 2)


def _gru_sequence_nll(
    net: Any, variables: Any, yw: jax.Array, uw: jax.Array, burn_in: int
) -> jax.Array:
    """Mean one-step NLL per scored observation of windows ``yw (B, L+1, D_y)``."""
    xs = jnp.concatenate([yw[:, :-1], uw[:, 1:]], axis=-1)  # (B, L, D_in)
    targets = yw[:, 1:]
    batch = yw.shape[0]
    h0 = jnp.zeros((batch, _hidden_size(variables)), dtype=yw.dtype)

    def step(h: jax.Array, inputs: tuple[jax.Array, jax.Array]):
        x, y = inputs
        h, mean, std = net.apply(variables, h, x)
        return h, _gaussian_nll(y, mean, std)

    _, nll = jax.lax.scan(
        step, h0, (jnp.swapaxes(xs, 0, 1), jnp.swapaxes(targets, 0, 1))
    )  # (L, B, D_y)
    return jnp.mean(nll[burn_in:])


def _hidden_size(variables: Any) -> int:
    return int(variables["params"]["cell"]["hn"]["kernel"].shape[0])


@functools.partial(jax.jit, static_argnames=("net",))
def _gru_rollout(
    net: Any,
    variables: Any,
    warm_inputs: jax.Array,
    y_last: jax.Array,
    u_future: jax.Array,
    eps: jax.Array,
) -> jax.Array:
    """Warm up on the seed, then free-simulate S paths.

    Args:
        net: the flax module.
        variables: ``{"params": ...}``.
        warm_inputs: teacher-forced inputs ``(s − 1, D_in)`` of the seed window.
        y_last: last seed frame ``(D_y,)``.
        u_future: controls ``(H, D_u)`` for the forecast steps (width 0 if none).
        eps: standard-normal noise ``(H, S, D_y)``.

    Returns:
        Paths ``(H, S, D_y)``.
    """
    hidden = _hidden_size(variables)
    h0 = jnp.zeros((hidden,), dtype=y_last.dtype)

    def warm(h: jax.Array, x: jax.Array):
        h, _, _ = net.apply(variables, h, x)
        return h, None

    h_seed, _ = jax.lax.scan(warm, h0, warm_inputs)
    n_paths = eps.shape[1]
    carry0 = (
        jnp.broadcast_to(h_seed, (n_paths, hidden)),
        jnp.broadcast_to(y_last, (n_paths, y_last.shape[0])),
    )

    def free(carry: tuple[jax.Array, jax.Array], inputs: tuple[jax.Array, jax.Array]):
        h, y_prev = carry
        u_t, e = inputs
        x = jnp.concatenate(
            [y_prev, jnp.broadcast_to(u_t, (n_paths, u_t.shape[0]))], axis=-1
        )
        h, mean, std = net.apply(variables, h, x)
        y = mean + std * e
        return (h, y), y

    _, ys = jax.lax.scan(free, carry0, (u_future, eps))
    return ys


class GRUBaseline(LossArchitecture):
    """GRU with a Gaussian head, NLL-trained, rolled out with sampled feedback."""

    name: ClassVar[str] = "gru"
    description: ClassVar[str] = (
        "GRU with a Gaussian output head trained by one-step NLL (flax + optax)"
    )
    Config: ClassVar[type] = GRUConfig

    def loss_problem(
        self, train: SequenceBatch, config: GRUConfig, *, seed: int = 0
    ) -> LossProblem:
        """The one-step NLL over random subsequences, and the initial GRU.

        The units are the ``(sequence, start)`` pairs of every subsequence of
        ``L + 1`` frames (``L`` = ``subsequence_length``, clipped to the shortest
        sequence − 1); the trainer draws ``train_config.batch_size`` of them per
        step, uniformly with replacement (``None``: every subsequence, every
        step). A stage's ``freeze`` substrings match the flat parameter names
        (e.g. ``"head"``, ``"cell/ir"``).

        Raises:
            WindowError: a sequence too short for one subsequence past ``burn_in``.
        """
        min_t = int(train.lengths.min())
        length = min(config.subsequence_length, min_t - 1)
        if length <= config.burn_in:
            raise WindowError(
                f"the shortest training sequence has T={min_t} steps: subsequences "
                f"of at most {min_t - 1} predictions do not reach past "
                f"burn_in={config.burn_in}"
            )
        y_pad, u_pad, _ = train.padded()
        d_y, d_u = train.D_y, train.D_u
        if u_pad is None:
            u_pad = np.zeros(y_pad.shape[:2] + (0,), dtype=y_pad.dtype)
        index = np.array(
            [(i, t0) for i, s in enumerate(train) for t0 in range(s.T - length)],
            dtype=np.int32,
        )  # (N_windows, 2): sequence, start of a window of length L + 1
        y_dev, u_dev = jnp.asarray(y_pad), jnp.asarray(u_pad)

        net = _gru_net(config.hidden_size, d_y, float(config.min_std), config.residual)
        key = jax.random.PRNGKey(seed)
        k_init, k_batch = jax.random.split(key)
        variables = net.init(
            k_init,
            jnp.zeros((config.hidden_size,), dtype=y_dev.dtype),
            jnp.zeros((d_y + d_u,), dtype=y_dev.dtype),
        )
        burn_in = config.burn_in

        def gather(starts: jax.Array) -> tuple[jax.Array, jax.Array]:
            def one(row: jax.Array):
                i, t0 = row[0], row[1]
                yw = jax.lax.dynamic_slice_in_dim(y_dev[i], t0, length + 1, axis=0)
                uw = jax.lax.dynamic_slice_in_dim(u_dev[i], t0, length + 1, axis=0)
                return yw, uw

            return jax.vmap(one)(starts)

        def loss(params: dict[str, jax.Array], rows: jax.Array) -> jax.Array:
            yw, uw = gather(rows)
            vs = {"params": unflatten_params(params)}
            return _gru_sequence_nll(net, vs, yw, uw, burn_in)

        return LossProblem(
            params=flatten_params(variables["params"]),
            loss=loss,
            units=index,
            key=k_batch,
            n_obs=_n_obs(train),
            remedy="a larger GRUConfig.min_std",
        )

    def finish_fit(
        self, fitted: FittedModel, train: SequenceBatch, config: GRUConfig
    ) -> FittedModel:
        """Record ``D_y`` and ``D_u`` (prediction rebuilds the network from them)."""
        fitted.extras["d_y"] = np.asarray(train.D_y)
        fitted.extras["d_u"] = np.asarray(train.D_u)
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
        """Warm up on the seed window, then feed sampled outputs back (S paths).

        With controls, the sequence's controls must cover ``seed_length +
        horizon`` steps.
        """
        cfg: GRUConfig = fitted.config
        d_y, d_u = int(fitted.extras["d_y"]), int(fitted.extras["d_u"])
        _check_output_dim(self.name, sequence, d_y)
        u = _control_or_error(self.name, sequence, d_u)
        h = check_seed_window(
            sequence, seed_length, horizon, min_seed=1, num_paths=num_paths,
            uses_control=d_u > 0,
        )
        net = _gru_net(cfg.hidden_size, d_y, float(cfg.min_std), cfg.residual)
        variables = {
            "params": jax.tree_util.tree_map(
                jnp.asarray, unflatten_params(fitted.params)
            )
        }
        dtype = jax.tree_util.tree_leaves(variables)[0].dtype
        y = sequence.y
        if u is None:
            u = np.zeros((max(sequence.T, seed_length + h), 0))
        warm = np.concatenate([y[: seed_length - 1], u[1:seed_length]], axis=1)
        eps = jax.random.normal(
            jax.random.PRNGKey(seed), (h, num_paths, d_y), dtype=dtype
        )
        ys = _gru_rollout(
            net, variables, jnp.asarray(warm, dtype=dtype),
            jnp.asarray(y[seed_length - 1], dtype=dtype),
            jnp.asarray(u[seed_length : seed_length + h], dtype=dtype), eps,
        )
        forecast = np.asarray(ys).transpose(1, 0, 2)
        return Prediction(
            samples=_with_seed(sequence, seed_length, forecast),
            seed_length=seed_length,
            sequence_name=sequence.name,
        )
