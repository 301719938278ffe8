r"""Skeleton GP-NARX: one GP-NARX per joint, coupled along the skeleton tree.

The fully observed variants of the reference thesis (Wang 2018, Table 4.1). The
``D_y`` channels are grouped into J joints — ``"bone.dof"`` belongs to joint
``bone`` (``"lfemur.rx"`` → ``lfemur``); a channel without a dot is a joint of its
own — and each joint j, with outputs :math:`y^j_t \in \mathbb R^{P_j}` and parent
:math:`\pi(j)` (its nearest ancestor among the joints of the data), is a GP-NARX:

.. math::

    y^j_t = f_j(x^j_t) + \varepsilon^j_t,\qquad
    f_{j,p} \sim \mathcal{GP}(0, k_j),\qquad
    \varepsilon^j_{t,p} \sim \mathcal N(0, \sigma^2_{j,p}),\qquad
    x^j_t = [\bar y^j_{t-1}, \bar c^j_t],

with the own-lag window :math:`\bar y^j_{t-1} = [y^j_{t-1}, \dots, y^j_{t-L_y}]`
and the control window :math:`\bar c^j_t = [c^j_t, \dots, c^j_{t-L_u+1}]` of

=====================  ===================================  ====================
``coupling``           :math:`c^j_t` (non-root j)           root (no parent)
=====================  ===================================  ====================
``independent`` (V1)   none                                 none
``parent`` (V2)        :math:`y^{\pi(j)}_t` (eq. 4.3)       :math:`u_t`
``parent_and_root``    :math:`[y^{\pi(j)}_t, u_t]` (4.5)    :math:`u_t`
=====================  ===================================  ====================

where ``u`` is the sequence's control — for mocap the root delta (eq. 4.2). V4 is
V3 trained on walking and running together (a dataset choice, no new code).

Given the data, the joints' GPs are a priori independent and see disjoint targets,
so the ELBO is a sum of J GP-NARX ELBOs, and joint SVI equals separate training (up
to the shared optimiser's gradient clipping). The J layers are evaluated as a few
stacks (:mod:`rgp_zoo.gp.stack`; ``Config.stacks``, at most 3 by default): the
joints are split into stacks of similar widths
(:func:`rgp_zoo.gp.stack.partition_layers`), and within a stack every joint's
windows are zero-padded to the stack's widest ``D_in`` and its targets to its
largest ``P``, with the padding masked, so the ELBO is exactly the sum of the
per-joint GP-NARX ELBOs (tests). All joints share one time index, so a minibatch
is the same windows of every stack's ``X/<s> (J_s, N, D_s)`` and ``Y/<s> (J_s, N,
P_s)``.

Sites of stack s (J_s joints first; see :mod:`rgp_zoo.gp.stack`):
``joints/<s>/f/Z`` ``(J_s, M, D_s)``, ``joints/<s>/f/kernel/*``,
``joints/<s>/f/u`` (latent ``(J_s, P_s, M)``), ``joints/<s>/f/q_*`` (guide),
``joints/<s>/noise`` (σ², ``(J_s, P_s)``) and the factor ``joints/<s>/ell`` (the
expected log-likelihood: under q(f) for the ``analytic`` estimator, the default
here, under ``p(f | u)`` for ``sampled_u``). :meth:`SkeletonNARX.joint_params`
gives each joint's values under GP-NARX's names, by joint.

Prediction is free simulation with a ``lax.scan`` over time
(:mod:`rgp_zoo.models.skeleton_rollout`). Inside one step the joints are updated in
topological (depth-first) order (:mod:`rgp_zoo.models.skeleton_joints`), so a
child's control window holds its parent's value *predicted at that step* — the
cascade down the skeleton tree; the control ``u`` is the test sequence's (the true
root delta).

Cost per SVI step: :math:`O(J (M B D_{in} + M^2 B + M^3 + P M B))` for J joints
(29 for CMU) at the padded widths; a rollout step costs
:math:`O(S \sum_j M (D^j_{in} + P_j))`. The stack replaced a Python loop of
per-joint GP-NARX layers, whose step XLA compiled once per distinct joint width;
``benchmarks/perf_skeleton.py`` times both (``docs/performance.md``, *Skeleton
GP-NARX*).

Training note: with the thesis's learning rates (Adam at 0.2/0.1/0.05) the coupled
variants fall into the all-noise optimum in the first stage (kernel variance → 0,
noise → 1, forecasts of the normalised mean); a tenth of those rates trains every
variant (the ``fo_v*`` presets, which the ``thesis`` suite runs).

References: Mattos et al. 2016 (RGP); Wang 2018 (thesis, ch. 4, eq. 4.2–4.5);
Hensman et al. 2013 (SVGP).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro

from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.windows import narx_windows
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.gp.likelihoods import gaussian_expected_log_lik, noise_variance
from rgp_zoo.gp.posterior import layer_posterior
from rgp_zoo.gp.stack import (
    StackLayout,
    check_stackable,
    partition_layers,
    stack_layer_params,
    stacked_sparse_gp_guide,
    stacked_sparse_gp_model,
    unstack_layer_params,
)
from rgp_zoo.models import gp_narx
from rgp_zoo.models.base import (
    ConfigError,
    FittedModel,
    IncompatibleDataError,
    SVIArchitecture,
)
from rgp_zoo.models.config_io import EXECUTION_ONLY
from rgp_zoo.models.rollout import check_seed_window, control_windows
from rgp_zoo.models.skeleton_joints import (
    HIERARCHIES,
    Hierarchy,
    JointStructure,
    check_hierarchy,
    joint_structure,
)
from rgp_zoo.models.skeleton_rollout import HORIZON_BUCKET, RolloutPlan, simulate

__all__ = [
    "COUPLINGS",
    "HIERARCHIES",
    "Config",
    "JointStructure",
    "SkeletonNARX",
    "joint_structure",
]

COUPLINGS = ("independent", "parent", "parent_and_root")

#: The joints' layer by default: the thesis's M = 100 and (effectively) diagonal
#: q(u), with the closed-form expected log-likelihood (``sampled_u`` works too:
#: one draw of the stacked u per step). The stack needs a whitened q(u) and one
#: kernel and Z per joint (:func:`rgp_zoo.gp.stack.check_stackable`).
DEFAULT_GP = SparseGPConfig(
    num_inducing=100, q_family="mean_field", estimator="analytic"
)



@dataclass(frozen=True, kw_only=True)
class Config:
    """Skeleton GP-NARX configuration (JSON-serialisable, self-contained).

    Attributes:
        lag_y: own-output lags L_y of every joint (≥ 1).
        lag_u: control lags L_u (current value included): 0 for
            ``coupling="independent"``, ≥ 1 otherwise.
        gp: the sparse-GP settings shared by every joint's layer.
        coupling: ``"independent"`` (V1), ``"parent"`` (V2, eq. 4.3) or
            ``"parent_and_root"`` (V3, eq. 4.5); see the module docstring.
        hierarchy: the joints' parents: ``"cmu"``
            (:data:`~rgp_zoo.data.mocap.hierarchy.CMU_HIERARCHY`), ``"chain"``,
            ``"flat"``, or an explicit tuple of ``(bone, parent)`` pairs (a joint's
            parent is its nearest ancestor present in the data).
        init_noise: initial noise variance σ² per channel (> 0, model units).
        min_noise: lower bound added to σ² (≥ 0).
        stacks: the joints are evaluated as at most this many stacks of layers
            of similar widths (:func:`rgp_zoo.gp.stack.partition_layers`; ≥ 1).
            Fewer stacks compile faster, more pad less (``docs/performance.md``,
            *Skeleton GP-NARX*); the ELBO is the same either way, so the field
            is execution-only (not part of a result's config hash).
    """

    lag_y: int = 20
    lag_u: int = 20
    gp: SparseGPConfig = field(default_factory=lambda: DEFAULT_GP)
    coupling: str = "parent_and_root"
    hierarchy: Hierarchy = "cmu"
    init_noise: float = 0.01
    min_noise: float = 1e-6
    stacks: int = field(default=3, metadata={EXECUTION_ONLY: True})

    def __post_init__(self) -> None:
        if isinstance(self.gp, dict):
            object.__setattr__(self, "gp", SparseGPConfig(**self.gp))
        if not isinstance(self.gp, SparseGPConfig):
            raise ConfigError(
                f"gp must be a SparseGPConfig, got {type(self.gp).__name__}"
            )
        if self.coupling not in COUPLINGS:
            raise ConfigError(
                f"unknown coupling {self.coupling!r}; valid: {list(COUPLINGS)}"
            )
        if int(self.lag_y) < 1:
            raise ConfigError(f"gp_narx_skeleton needs lag_y >= 1, got {self.lag_y}")
        if int(self.lag_u) < 0:
            raise ConfigError(f"lag_u must be >= 0, got {self.lag_u}")
        if self.coupling == "independent" and self.lag_u != 0:
            raise ConfigError(
                f"coupling='independent' takes no control input; set lag_u=0 (got "
                f"lag_u={self.lag_u})"
            )
        if self.coupling != "independent" and self.lag_u < 1:
            raise ConfigError(
                f"coupling={self.coupling!r} feeds parent/root values as a control "
                f"window and needs lag_u >= 1 (got lag_u={self.lag_u})"
            )
        for name in ("init_noise",):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive variance, got {value}")
        if not (np.isfinite(self.min_noise) and self.min_noise >= 0):
            raise ConfigError(f"min_noise must be >= 0, got {self.min_noise}")
        object.__setattr__(self, "hierarchy", check_hierarchy(self.hierarchy))
        check_stackable(self.gp, "gp_narx_skeleton")
        if int(self.stacks) < 1:
            raise ConfigError(f"stacks must be >= 1, got {self.stacks}")

    @property
    def uses_control(self) -> bool:
        """Whether the sequence's control ``u`` enters the model."""
        return self.coupling != "independent"

    @property
    def history(self) -> int:
        """Frames of past outputs a step needs: ``max(L_y, L_u − 1)``."""
        return max(self.lag_y, self.lag_u - 1)


# ----------------------------------------------------------------------------------
# the architecture
# ----------------------------------------------------------------------------------
_NARX = gp_narx.GPNARX()

#: the stacks' site prefix: stack s declares its sites under ``joints/<s>/``
PREFIX = "joints"
#: training data of stack s: ``X/<s>``, ``Y/<s>`` (minibatched along axis 1) and,
#: held whole, its padding masks and its joints' indices (topological order)
_WINDOWED = ("X", "Y")
#: the likelihood's stacked params beside the layer's (padded axis, for views)
_NOISE = {"noise": "P"}


@lru_cache(maxsize=64)
def _joint_config(config: Config) -> gp_narx.Config:
    """The per-joint GP-NARX config (initialisation, and the tests' reference)."""
    return gp_narx.Config(
        lag_y=config.lag_y, lag_u=config.lag_u, gp=config.gp,
        init_noise=config.init_noise, min_noise=config.min_noise,
    )


def _n_stacks(data: Mapping[str, Any]) -> int:
    return sum(1 for k in data if k.startswith("X/"))


def _stack_layout(data: Mapping[str, Any], s: int) -> StackLayout:
    return StackLayout.from_masks(np.asarray(data[f"input_mask/{s}"]),
                                  np.asarray(data[f"output_mask/{s}"]))


def _stack_windows(
    data: Mapping[str, Any], s: int
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Stack s's joints in order, as views of ``data``.

    Yields:
        ``(j, windows (N, D^j_in), targets (N, P_j))``, ``j`` the joint's index in
        the topological order.
    """
    layout = _stack_layout(data, s)
    X, Y = np.asarray(data[f"X/{s}"]), np.asarray(data[f"Y/{s}"])
    for k, j in enumerate(np.asarray(data[f"members/{s}"])):
        yield int(j), X[k, :, : layout.input_dims[k]], Y[k, :, : layout.output_dims[k]]


class SkeletonNARX(SVIArchitecture):
    """One GP-NARX per skeleton joint, coupled to its parent (thesis V1–V4)."""

    name = "gp_narx_skeleton"
    description = (
        "Skeleton GP-NARX: one GP-NARX per joint; children take their parent's "
        "(predicted) values and/or the root delta as control (thesis V1-V4)"
    )
    Config = Config

    # -- set-up ---------------------------------------------------------------------
    def tiny_config(self, data: SequenceBatch) -> Config:
        """Two lags, five inducing points; V3 coupling when the data has controls."""
        names = data[0].y_names
        try:
            joint_structure(names, "cmu")
            hierarchy = "cmu"
        except IncompatibleDataError:
            hierarchy = "chain"
        coupling = "parent_and_root" if data.has_control else "independent"
        return Config(
            lag_y=2, lag_u=2 if data.has_control else 0, coupling=coupling,
            hierarchy=hierarchy, gp=dataclasses.replace(DEFAULT_GP, num_inducing=5),
        )

    def structure(self, y_names: SequenceABC[str], config: Config) -> JointStructure:
        """The joints of ``y_names`` under ``config.hierarchy``."""
        return joint_structure(y_names, config.hierarchy)

    def stacks(
        self, st: JointStructure, config: Config, d_u: int
    ) -> tuple[tuple[int, ...], ...]:
        """The joints (indices into ``st``) of each stack the model evaluates."""
        return tuple(members for members, _ in self._stack_layouts(st, config, d_u))

    def _stack_layouts(
        self, st: JointStructure, config: Config, d_u: int
    ) -> list[tuple[tuple[int, ...], StackLayout]]:
        """Each stack's joints and its layout."""
        layout = self.layout(st, config, d_u)
        return [(members, layout.subset(members))
                for members in partition_layers(layout, config.stacks)]

    def layout(self, st: JointStructure, config: Config, d_u: int) -> StackLayout:
        """The joints' widths: ``D^j_in = L_y P_j + L_u (P_π(j) + D_u)`` as coupled."""
        plan = _rollout_plan(st, config, sum(map(len, st.channels)), d_u)
        inputs = []
        for j, ch in enumerate(st.channels):
            control = (len(st.channels[plan.parents[j]]) if plan.parents[j] >= 0 else 0)
            control += d_u if plan.takes_u[j] else 0
            inputs.append(config.lag_y * len(ch) + plan.lag_u * control)
        return StackLayout(tuple(inputs), tuple(len(ch) for ch in st.channels))

    def check_data(self, data: SequenceBatch, config: Config) -> None:
        """One channel layout across sequences, a known hierarchy, controls if used."""
        names = data[0].y_names
        for seq in data:
            if seq.y_names != names:
                raise IncompatibleDataError(
                    f"sequence {seq.name!r} has channels {seq.y_names[:4]}..., "
                    f"sequence {data[0].name!r} has {names[:4]}...; the skeleton "
                    "model needs one channel layout"
                )
        self.structure(names, config)
        if config.uses_control and not data.has_control:
            raise IncompatibleDataError(
                f"gp_narx_skeleton with coupling={config.coupling!r} needs a control "
                f"input (the root delta), but the sequences {list(data.names)[:3]} "
                "have none"
            )

    # -- training ---------------------------------------------------------------
    def training_data(
        self, train: SequenceBatch, config: Config
    ) -> dict[str, np.ndarray]:
        """The joints' windows, stack by stack (:meth:`stacks`).

        Stack s of ``J_s`` joints: ``X/<s> (J_s, N, D_s)`` and ``Y/<s> (J_s, N,
        P_s)``, its k-th joint's windows in ``X/<s>[k, :, :D^j_in]`` and targets in
        ``Y/<s>[k, :, :P_j]``, zeros after; window n is the same (sequence, step)
        for every joint, and minibatches index axis 1 (:meth:`batch_axis`). Held
        whole: the padding masks ``input_mask/<s> (J_s, D_s)``, ``output_mask/<s>
        (J_s, P_s)`` and ``members/<s> (J_s,)``, the joints' indices in the
        topological order of :meth:`structure`.
        """
        self.check_data(train, config)
        st = self.structure(train[0].y_names, config)
        d_u = train[0].D_u if config.uses_control else 0
        xs, ys = [], []
        for j in range(st.n_joints):
            x_parts, y_parts = [], []
            for seq in train:
                ctrl = self._control(seq, st, j, config)
                sub = Sequence(seq.y[:, list(st.channels[j])], ctrl, name=seq.name)
                lag_u = 0 if ctrl is None else config.lag_u
                x, y = narx_windows(sub, config.lag_y, lag_u)
                x_parts.append(x)
                y_parts.append(y)
            xs.append(np.concatenate(x_parts, axis=0))
            ys.append(np.concatenate(y_parts, axis=0))
        out: dict[str, np.ndarray] = {}
        for s, (members, sub) in enumerate(self._stack_layouts(st, config, d_u)):
            out[f"X/{s}"] = sub.pad_inputs([xs[j] for j in members])
            out[f"Y/{s}"] = sub.pad_outputs([ys[j] for j in members])
            out[f"input_mask/{s}"] = sub.input_mask
            out[f"output_mask/{s}"] = sub.output_mask
            out[f"members/{s}"] = np.asarray(members)
        return out

    def batch_axis(self, name: str) -> int | None:
        """Windows are axis 1 of ``X/<s>`` and ``Y/<s>``; the rest is held whole."""
        return 1 if name.split("/", 1)[0] in _WINDOWED else None

    @staticmethod
    def joint_windows(
        data: Mapping[str, np.ndarray], j: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Joint j's own windows ``(N, D^j_in)`` and targets ``(N, P_j)`` in ``data``.

        ``j`` is the joint's index in the topological order.
        """
        for s in range(_n_stacks(data)):
            for member, X, Y in _stack_windows(data, s):
                if member == j:
                    return X, Y
        raise IndexError(f"no joint {j} in the training data")

    @staticmethod
    def _control(
        seq: Sequence, st: JointStructure, j: int, config: Config
    ) -> np.ndarray | None:
        """Joint j's control ``c^j (T, ·)``: ``[y^{π(j)}, u]`` as the coupling says."""
        parts = []
        parent = st.parents[j]
        if config.uses_control and parent >= 0:
            parts.append(seq.y[:, list(st.channels[parent])])
        if (config.uses_control and parent < 0) or config.coupling == "parent_and_root":
            parts.append(seq.u)
        return np.concatenate(parts, axis=1) if parts else None

    def n_obs(self, data: dict[str, np.ndarray], config: Config) -> int:
        """N × D_y scalar targets."""
        return int(sum(data[f"Y/{s}"].shape[1] * np.sum(data[f"output_mask/{s}"])
                       for s in range(_n_stacks(data))))

    def init_params(
        self, data: dict[str, np.ndarray], config: Config, seed: int
    ) -> dict[str, np.ndarray]:
        """Each joint's GP-NARX initialisation (Z from its windows, lengthscales)."""
        jc = _joint_config(config)
        out: dict[str, np.ndarray] = {}
        for s in range(_n_stacks(data)):
            layers = []
            for _, X, Y in _stack_windows(data, s):
                init = _NARX.init_params({"X": X, "Y": Y}, jc, seed)
                layers.append({k.removeprefix("f/"): v for k, v in init.items()})
            out.update(stack_layer_params(layers, f"{PREFIX}/{s}/f",
                                          _stack_layout(data, s)))
        return out

    def model(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """The J joints' GP-NARX models as stacks of layers (module docstring)."""
        for s in range(_n_stacks(batch)):
            out_mask = batch[f"output_mask/{s}"]
            with numpyro.handlers.scope(prefix=f"{PREFIX}/{s}"):
                with numpyro.handlers.scope(prefix="f"):
                    f_mean, f_var_sum = stacked_sparse_gp_model(
                        batch[f"X/{s}"], batch[f"input_mask/{s}"], out_mask,
                        config=config.gp,
                    )  # (J_s, P_s, B), (J_s, P_s)
                noise = noise_variance("noise", out_mask.shape, config.init_noise,
                                       config.min_noise)
                noise = jnp.where(out_mask, noise, 1.0)
                Y = jnp.swapaxes(batch[f"Y/{s}"], 1, 2)  # (J_s, P_s, B)
                # Σ E log N(y|f,σ²) = Σ log N(y|μ,σ²) − Σ_p Σ_t v_tp / 2σ_p²,
                # the padding left out
                ell = gaussian_expected_log_lik(Y, f_mean, 0.0, noise[..., None])
                total = (jnp.sum(jnp.where(out_mask[..., None], ell, 0.0))
                         - 0.5 * jnp.sum(jnp.where(out_mask, f_var_sum / noise, 0.0)))
                with numpyro.handlers.scale(scale=n_total / Y.shape[-1]):
                    numpyro.factor("ell", total)

    def guide(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """The stacks' q(u) (and q of the hyperparameters when variational)."""
        for s in range(_n_stacks(batch)):
            with numpyro.handlers.scope(prefix=f"{PREFIX}/{s}/f"):
                stacked_sparse_gp_guide(batch[f"input_mask/{s}"],
                                        batch[f"output_mask/{s}"], config=config.gp)

    def joint_params(
        self, params: Mapping[str, np.ndarray], st: JointStructure, config: Config,
        d_u: int,
    ) -> dict[str, dict[str, np.ndarray]]:
        """Each joint's parameters under GP-NARX's site names, by joint name.

        The names are ``f/Z (M, D^j_in)``, ``f/kernel/*``, ``f/q_*`` and ``noise
        (P_j,)``.

        Args:
            params: a fit's constrained params: the stack's ``joints/...`` sites, or
                the per-joint ``joint/<bone>/...`` sites of fits made before the
                joints were stacked.
            st: the joints (:meth:`structure`).
            config: the fit's config.
            d_u: the control's width (0 without control).
        """
        if f"{PREFIX}/0/noise" not in params:  # per-joint sites (earlier fits)
            missing = [b for b in st.names if f"joint/{b}/noise" not in params]
            if missing:
                raise IncompatibleDataError(
                    f"the fitted model has no parameters for joint(s) {missing}"
                )
            return {b: {k.removeprefix(f"joint/{b}/"): np.asarray(v)
                        for k, v in params.items() if k.startswith(f"joint/{b}/")}
                    for b in st.names}
        out: dict[str, dict[str, np.ndarray]] = {}
        for s, (members, sub) in enumerate(self._stack_layouts(st, config, d_u)):
            noise = params.get(f"{PREFIX}/{s}/noise")
            if noise is None or np.shape(noise)[0] != len(members):
                raise IncompatibleDataError(
                    f"the fitted model's joint stacks do not match the joints of the "
                    f"data (stack {s}: {len(members)} joints expected, params "
                    f"{None if noise is None else np.shape(noise)})"
                )
            views = unstack_layer_params(params, f"{PREFIX}/{s}/f", sub, extra=_NOISE)
            for j, view in zip(members, views, strict=True):
                out[st.names[j]] = {("noise" if k == "noise" else f"f/{k}"): v
                                    for k, v in view.items()}
        return {b: out[b] for b in st.names}

    def stack_joint_params(
        self, joints: Mapping[str, Mapping[str, np.ndarray]], st: JointStructure,
        config: Config, d_u: int,
    ) -> dict[str, np.ndarray]:
        """The inverse of :meth:`joint_params`.

        Per-joint GP-NARX params (by joint name, GP-NARX's site names) as the
        stack's ``joints/...`` params.
        """
        out: dict[str, np.ndarray] = {}
        for s, (members, sub) in enumerate(self._stack_layouts(st, config, d_u)):
            layers = [{k.removeprefix("f/"): np.asarray(v)
                       for k, v in joints[st.names[j]].items()} for j in members]
            out.update(stack_layer_params(layers, f"{PREFIX}/{s}/f", sub, extra=_NOISE))
        return out

    def finish_fit(
        self, fitted: FittedModel, train: SequenceBatch, config: Config
    ) -> FittedModel:
        """Record the channel names the joints were built from."""
        fitted.extras["y_names"] = np.asarray(train[0].y_names)
        return fitted

    # -- prediction -----------------------------------------------------------------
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
        """Free simulation cascading down the skeleton; ``u`` from ``sequence``.

        Each path draws every joint's ``u ~ q(u)`` once, then ``f | u`` per step
        (as :meth:`rgp_zoo.models.gp_narx.GPNARX.predict`; the correlation of f
        across steps given u is ignored). Within a step, joints are drawn parents
        first, and a child's control window starts with its parent's value just
        drawn for that step.
        """
        config: Config = fitted.config
        trained = fitted.extras.get("y_names")
        trained = None if trained is None else tuple(map(str, trained))
        if trained is not None and trained != sequence.y_names:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has channels {sequence.y_names[:4]}..., "
                f"the model was trained on {trained[:4]}..."
            )
        st = self.structure(sequence.y_names, config)
        h = check_seed_window(sequence, seed_length, horizon, config.history)
        if config.uses_control and not sequence.has_control:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has no controls but coupling="
                f"{config.coupling!r} uses the root delta"
            )
        lag_u = config.lag_u if config.uses_control else 0
        u_win = control_windows(sequence, lag_u, seed_length, h)
        joints = self.joint_params(fitted.params, st, config,
                                   sequence.D_u if lag_u else 0)
        posts = tuple(
            layer_posterior(joints[b], "f", len(ch), config.gp)
            for b, ch in zip(st.names, st.channels, strict=True)
        )
        noises = tuple(jnp.asarray(joints[b]["noise"]) + config.min_noise
                       for b in st.names)
        k_alpha, k_roll = jax.random.split(jax.random.PRNGKey(seed))
        alphas = tuple(
            p.sample_alpha(jax.random.fold_in(k_alpha, j), num_paths)
            for j, p in enumerate(posts)
        )
        L = config.history
        seed_y = jnp.asarray(sequence.y[seed_length - L : seed_length])
        plan = _rollout_plan(st, config, sequence.D_y, sequence.D_u if lag_u else 0)
        # run a horizon rounded up to a multiple of HORIZON_BUCKET (controls padded
        # by repeating the last window) so test sequences of similar lengths share
        # one compiled rollout; the extra steps are dropped
        h_run = -(-h // HORIZON_BUCKET) * HORIZON_BUCKET
        u_run = np.concatenate([u_win, np.repeat(u_win[-1:], h_run - h, axis=0)])
        sim = simulate(plan, posts, alphas, noises, seed_y, jnp.asarray(u_run), k_roll)
        sim = sim[:, :h]
        seed_part = np.broadcast_to(
            sequence.y[:seed_length], (num_paths, seed_length, sequence.D_y)
        )
        samples = np.concatenate([seed_part, np.asarray(sim)], axis=1)
        return Prediction(samples=samples, seed_length=seed_length,
                          sequence_name=sequence.name)


def _rollout_plan(
    st: JointStructure, config: Config, d_y: int, d_u: int
) -> RolloutPlan:
    """The rollout's wiring of ``st`` under ``config``'s coupling."""
    coupled = config.uses_control
    return RolloutPlan(
        lag_y=config.lag_y, lag_u=config.lag_u if coupled else 0,
        history=config.history, d_y=d_y, d_u=d_u, channels=st.channels,
        parents=tuple(p if coupled else -1 for p in st.parents),
        takes_u=tuple(
            coupled and (p < 0 or config.coupling == "parent_and_root")
            for p in st.parents
        ),
    )
