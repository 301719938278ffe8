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
so the ELBO is a sum of J GP-NARX ELBOs: each joint is
:meth:`rgp_zoo.models.gp_narx.GPNARX.model` / ``guide`` composed under
``numpyro.handlers.scope(prefix=f"joint/{bone}")`` in one NumPyro model, and joint
SVI equals separate training (up to the shared optimiser's gradient clipping). All
joints share one time index, so a minibatch is the same rows of every joint's
arrays.

Sites, per joint ``b`` (see :mod:`rgp_zoo.models.gp_narx`): ``joint/b/f/Z``,
``joint/b/f/kernel/*``, ``joint/b/f/u`` (latent), ``joint/b/f/q_*`` (guide),
``joint/b/noise`` (σ², ``(P_j,)``) and the observations ``joint/b/y`` (estimator
``sampled_u``) or the factor ``joint/b/ell`` (``analytic``, the default here).

Prediction is free simulation with a ``lax.scan`` over time. Inside one step the
joints are updated in topological (depth-first) order, so a child's control
window holds its parent's value *predicted at that step* — the cascade down the
skeleton tree; the control ``u`` is the test sequence's (the true root delta).

Cost per SVI step: :math:`\sum_j O(M B D^j_{in} + M^2 B + M^3 + P_j M B)` for J
joints (29 for CMU); a rollout step costs :math:`O(S \sum_j M (D^j_{in} + P_j))`.
The joints are a Python loop of GP-NARX layers. Evaluating the joints of equal
output count as one stack (``benchmarks/stacked_layers.py``, with an inverse
Cholesky factor so that no batched LAPACK call is needed: those can hang jaxlib
0.10 on CPU) was measured and not adopted: at the thesis
sizes (M = 100, L = 20, 328 windows, float64, 2-core machine) it took 94.8
against the loop's 91.1 ms per step for V1 and 139.9 against 128.6 ms for V3
(``python benchmarks/perf_svi.py --update skeleton``, ``docs/performance.md``).
What did pay was dropping the ``(M, M)`` product of the mean-field variance term:
the ``fo_v1`` step on cmu_walk went from 129 to 76 ms (median of 30).

Training note: with the thesis's learning rates (Adam at 0.2/0.1/0.05) the coupled
variants fall into the all-noise optimum in the first stage (kernel variance → 0,
noise → 1, forecasts of the normalised mean); a tenth of those rates trains every
variant (see ``benchmarks/thesis_narx.py`` and the ``fo_v*`` presets).

References: Mattos et al. 2016 (RGP); Wang 2018 (thesis, ch. 4, eq. 4.2–4.5);
Hensman et al. 2013 (SVGP).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from functools import lru_cache, partial
from types import MappingProxyType
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro

from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.windows import narx_windows
from rgp_zoo.gp.layer import SparseGPConfig, layer_posterior
from rgp_zoo.infer.config import TrainConfig
from rgp_zoo.infer.prediction import Prediction
from rgp_zoo.infer.rollout import check_seed_window, control_windows, narx_rollout
from rgp_zoo.models import gp_narx
from rgp_zoo.models.base import (
    ConfigError,
    FittedModel,
    IncompatibleDataError,
    SVIArchitecture,
)

__all__ = [
    "CMU_HIERARCHY",
    "COUPLINGS",
    "Config",
    "JointStructure",
    "SkeletonNARX",
    "joint_structure",
]

COUPLINGS = ("independent", "parent", "parent_and_root")

#: ``child -> parent`` of the CMU ASF skeletons (the ``:hierarchy`` of ``35.asf``,
#: identical in subjects 64 and 118), including the bones without dofs
#: (``lhipjoint``, ``rhipjoint``) that joints are parented *through*.
CMU_HIERARCHY: Mapping[str, str] = MappingProxyType({
    "lhipjoint": "root", "rhipjoint": "root", "lowerback": "root",
    "lfemur": "lhipjoint", "ltibia": "lfemur", "lfoot": "ltibia", "ltoes": "lfoot",
    "rfemur": "rhipjoint", "rtibia": "rfemur", "rfoot": "rtibia", "rtoes": "rfoot",
    "upperback": "lowerback", "thorax": "upperback", "lowerneck": "thorax",
    "lclavicle": "thorax", "rclavicle": "thorax", "upperneck": "lowerneck",
    "head": "upperneck",
    "lhumerus": "lclavicle", "lradius": "lhumerus", "lwrist": "lradius",
    "lhand": "lwrist", "lthumb": "lwrist", "lfingers": "lhand",
    "rhumerus": "rclavicle", "rradius": "rhumerus", "rwrist": "rradius",
    "rhand": "rwrist", "rthumb": "rwrist", "rfingers": "rhand",
})

#: named hierarchies: ``"cmu"`` (the table above), ``"chain"`` (each joint's
#: parent is the joint before it in channel order) and ``"flat"`` (no parents)
HIERARCHIES = ("cmu", "chain", "flat")

Hierarchy = str | tuple[tuple[str, str], ...]

#: The joints' layer by default: the thesis's M = 100 and (effectively) diagonal
#: q(u), with the closed-form expected log-likelihood. The ``sampled_u`` estimator
#: works too, but puts one reparameterised draw of u per joint into the SVI step:
#: for the 29 CMU joints (M = 10) those 29 threefry/erf⁻¹ blocks doubled the
#: compile time (8.9 → 17.8 s CPU) and made a step ~40× slower (4 → 177 ms).
DEFAULT_GP = SparseGPConfig(
    num_inducing=100, q_family="mean_field", estimator="analytic"
)


def _check_hierarchy(hierarchy: Any) -> Hierarchy:
    """Validate a ``hierarchy`` value and return it in canonical (hashable) form."""
    if isinstance(hierarchy, str):
        if hierarchy not in HIERARCHIES:
            raise ConfigError(
                f"unknown hierarchy {hierarchy!r}; valid: {list(HIERARCHIES)} or a "
                "tuple of (bone, parent) pairs"
            )
        return hierarchy
    try:
        pairs = tuple(tuple(p) for p in hierarchy)
    except TypeError:
        raise ConfigError(
            f"hierarchy must be a name {list(HIERARCHIES)} or a tuple of (bone, "
            f"parent) pairs, got {hierarchy!r}"
        ) from None
    parent_of: dict[str, str] = {}
    for i, pair in enumerate(pairs):
        if len(pair) != 2 or not all(isinstance(n, str) and n for n in pair):
            raise ConfigError(
                f"hierarchy entry {i} must be a (bone, parent) pair of non-empty "
                f"strings, got {pair!r}"
            )
        child, parent = pair
        if child == parent:
            raise ConfigError(f"hierarchy entry {i}: bone {child!r} is its own parent")
        if child in parent_of:
            raise ConfigError(
                f"hierarchy entry {i}: bone {child!r} has two parents "
                f"({parent_of[child]!r} and {parent!r})"
            )
        parent_of[child] = parent
    for start in parent_of:
        seen, node = [start], start
        while node in parent_of:
            node = parent_of[node]
            if node in seen:
                cycle = " -> ".join([*seen[seen.index(node):], node])
                raise ConfigError(f"hierarchy has a cycle: {cycle}")
            seen.append(node)
    return pairs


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
        hierarchy: the joints' parents: ``"cmu"`` (:data:`CMU_HIERARCHY`),
            ``"chain"``, ``"flat"``, or an explicit tuple of ``(bone, parent)``
            pairs (a joint's parent is its nearest ancestor present in the data).
        init_noise: initial noise variance σ² per channel (> 0, model units).
        min_noise: lower bound added to σ² (≥ 0).
    """

    lag_y: int = 20
    lag_u: int = 20
    gp: SparseGPConfig = field(default_factory=lambda: DEFAULT_GP)
    coupling: str = "parent_and_root"
    hierarchy: Hierarchy = "cmu"
    init_noise: float = 0.01
    min_noise: float = 1e-6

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
        object.__setattr__(self, "hierarchy", _check_hierarchy(self.hierarchy))

    @property
    def uses_control(self) -> bool:
        """Whether the sequence's control ``u`` enters the model."""
        return self.coupling != "independent"

    @property
    def history(self) -> int:
        """Frames of past outputs a step needs: ``max(L_y, L_u − 1)``."""
        return max(self.lag_y, self.lag_u - 1)


# ----------------------------------------------------------------------------------
# joint structure
# ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointStructure:
    """The joints of a channel layout, in topological (depth-first) order.

    Attributes:
        names: joint names; parents come before their children.
        channels: the channel indices (columns of ``y``) of each joint.
        parents: index into ``names`` of each joint's parent (-1 for a root).
    """

    names: tuple[str, ...]
    channels: tuple[tuple[int, ...], ...]
    parents: tuple[int, ...]

    @property
    def n_joints(self) -> int:
        """J."""
        return len(self.names)

    def parent_name(self, joint: str) -> str | None:
        """The parent joint of ``joint`` (``None`` for a root)."""
        p = self.parents[self.names.index(joint)]
        return None if p < 0 else self.names[p]


def _joint_of(channel: str) -> str:
    return channel.split(".", 1)[0]


def joint_structure(y_names: SequenceABC[str], hierarchy: Hierarchy) -> JointStructure:
    """Group channels into joints and order them parents-first.

    Args:
        y_names: channel names; ``"bone.dof"`` belongs to joint ``bone``, a name
            without a dot is a joint of its own.
        hierarchy: a validated :attr:`Config.hierarchy`.

    Returns:
        The joints in depth-first order from the roots (roots, and the children of
        each joint, in order of their first channel).

    Raises:
        IncompatibleDataError: a joint the named/explicit hierarchy does not know.
    """
    hierarchy = _check_hierarchy(hierarchy)
    first_seen: dict[str, list[int]] = {}
    for i, name in enumerate(y_names):
        first_seen.setdefault(_joint_of(name), []).append(i)
    joints = list(first_seen)
    present = set(joints)
    if hierarchy == "flat":
        parent = {j: None for j in joints}
    elif hierarchy == "chain":
        parent = {j: (joints[k - 1] if k else None) for k, j in enumerate(joints)}
    else:
        table = dict(CMU_HIERARCHY) if hierarchy == "cmu" else dict(hierarchy)
        known = set(table) | set(table.values())
        unknown = [j for j in joints if j not in known]
        if unknown:
            what = "the CMU skeleton" if hierarchy == "cmu" else "the hierarchy pairs"
            example = y_names[first_seen[unknown[0]][0]]
            raise IncompatibleDataError(
                f"joint(s) {unknown} (from channel names like {example!r}) "
                f"are not in {what}; use hierarchy='chain' or 'flat' for data "
                "that is not CMU motion capture, or list (bone, parent) pairs"
            )
        parent = {}
        for j in joints:
            node = table.get(j)
            while node is not None and node not in present:
                node = table.get(node)
            parent[j] = node
    children: dict[str | None, list[str]] = {}
    for j in joints:  # channel order
        children.setdefault(parent[j], []).append(j)
    order: list[str] = []

    def visit(j: str) -> None:
        order.append(j)
        for c in children.get(j, ()):
            visit(c)

    for root in children.get(None, ()):
        visit(root)
    index = {j: k for k, j in enumerate(order)}
    return JointStructure(
        names=tuple(order),
        channels=tuple(tuple(first_seen[j]) for j in order),
        parents=tuple(-1 if parent[j] is None else index[parent[j]] for j in order),
    )


# ----------------------------------------------------------------------------------
# the architecture
# ----------------------------------------------------------------------------------
_NARX = gp_narx.GPNARX()


@lru_cache(maxsize=64)
def _joint_config(config: Config) -> gp_narx.Config:
    """The per-joint GP-NARX config (its model/guide read only ``gp`` and noise)."""
    return gp_narx.Config(
        lag_y=config.lag_y, lag_u=config.lag_u, gp=config.gp,
        init_noise=config.init_noise, min_noise=config.min_noise,
    )


def _joint_names(batch: Mapping[str, Any]) -> list[str]:
    return [k[2:] for k in batch if k.startswith("X/")]


def _joint_batch(batch: Mapping[str, Any], joint: str) -> dict[str, Any]:
    return {"X": batch[f"X/{joint}"], "Y": batch[f"Y/{joint}"]}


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
        """Per-joint windows ``X/<joint> (N, D^j_in)``, targets ``Y/<joint> (N, P_j)``.

        Every joint's row n is the same (sequence, step), so minibatches take the
        same rows of every array. Keys come in topological order.
        """
        self.check_data(train, config)
        st = self.structure(train[0].y_names, config)
        out: dict[str, np.ndarray] = {}
        for j, joint in enumerate(st.names):
            xs, ys = [], []
            for seq in train:
                ctrl = self._control(seq, st, j, config)
                sub = Sequence(
                    seq.y[:, list(st.channels[j])], ctrl, name=seq.name,
                )
                lag_u = 0 if ctrl is None else config.lag_u
                x, y = narx_windows(sub, config.lag_y, lag_u)
                xs.append(x)
                ys.append(y)
            out[f"X/{joint}"] = np.concatenate(xs, axis=0)
            out[f"Y/{joint}"] = np.concatenate(ys, axis=0)
        return out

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
        return int(sum(v.size for k, v in data.items() if k.startswith("Y/")))

    def init_params(
        self, data: dict[str, np.ndarray], config: Config, seed: int
    ) -> dict[str, np.ndarray]:
        """Each joint's GP-NARX initialisation (Z from its windows, lengthscales)."""
        jc = _joint_config(config)
        init: dict[str, np.ndarray] = {}
        for joint in _joint_names(data):
            sub = _NARX.init_params(_joint_batch(data, joint), jc, seed)
            init.update({f"joint/{joint}/{k}": v for k, v in sub.items()})
        return init

    def model(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """Sum of per-joint GP-NARX models, one ``scope("joint/<joint>")`` each."""
        jc = _joint_config(config)
        for joint in _joint_names(batch):
            with numpyro.handlers.scope(prefix=f"joint/{joint}"):
                _NARX.model(_joint_batch(batch, joint), config=jc, n_total=n_total)

    def guide(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """Per-joint q(u) (and q of the hyperparameters when variational)."""
        jc = _joint_config(config)
        for joint in _joint_names(batch):
            with numpyro.handlers.scope(prefix=f"joint/{joint}"):
                _NARX.guide(_joint_batch(batch, joint), config=jc, n_total=n_total)

    def fit(
        self,
        train: SequenceBatch,
        config: Config,
        train_config: TrainConfig,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """SVI fit; records the channel names the joints were built from."""
        fitted = super().fit(train, config, train_config, seed=seed)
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
        missing = [b for b in st.names if f"joint/{b}/noise" not in fitted.params]
        if missing:
            raise IncompatibleDataError(
                f"the fitted model has no parameters for joint(s) {missing} of "
                f"sequence {sequence.name!r}"
            )
        posts = tuple(
            layer_posterior(fitted.params, f"joint/{b}/f", len(ch), config.gp)
            for b, ch in zip(st.names, st.channels, strict=True)
        )
        noises = tuple(
            jnp.asarray(fitted.params[f"joint/{b}/noise"]) + config.min_noise
            for b in st.names
        )
        k_alpha, k_roll = jax.random.split(jax.random.PRNGKey(seed))
        alphas = tuple(
            p.sample_alpha(jax.random.fold_in(k_alpha, j), num_paths)
            for j, p in enumerate(posts)
        )
        L = config.history
        seed_y = jnp.asarray(sequence.y[seed_length - L : seed_length])
        plan = _Plan.build(st, config, sequence.D_y, sequence.D_u if lag_u else 0)
        # run a horizon rounded up to a multiple of _HORIZON_BUCKET (controls padded
        # by repeating the last window) so test sequences of similar lengths share
        # one compiled rollout; the extra steps are dropped
        h_run = -(-h // _HORIZON_BUCKET) * _HORIZON_BUCKET
        u_run = np.concatenate([u_win, np.repeat(u_win[-1:], h_run - h, axis=0)])
        sim = _simulate(plan, posts, alphas, noises, seed_y, jnp.asarray(u_run), k_roll)
        sim = sim[:, :h]
        seed_part = np.broadcast_to(
            sequence.y[:seed_length], (num_paths, seed_length, sequence.D_y)
        )
        samples = np.concatenate([seed_part, np.asarray(sim)], axis=1)
        return Prediction(samples=samples, seed_length=seed_length,
                          sequence_name=sequence.name)


_HORIZON_BUCKET = 32


@dataclass(frozen=True)
class _Plan:
    """Static (hashable) wiring of one rollout step."""

    lag_y: int
    lag_u: int
    history: int
    d_y: int
    d_u: int
    channels: tuple[tuple[int, ...], ...]
    parents: tuple[int, ...]  # -1: no parent input
    takes_u: tuple[bool, ...]

    @classmethod
    def build(cls, st: JointStructure, config: Config, d_y: int, d_u: int) -> _Plan:
        coupled = config.uses_control
        return cls(
            lag_y=config.lag_y, lag_u=config.lag_u if coupled else 0,
            history=config.history, d_y=d_y, d_u=d_u, channels=st.channels,
            parents=tuple(p if coupled else -1 for p in st.parents),
            takes_u=tuple(
                coupled and (p < 0 or config.coupling == "parent_and_root")
                for p in st.parents
            ),
        )


@partial(jax.jit, static_argnums=0)
def _simulate(plan: _Plan, posts, alphas, noises, seed_y, u_win, key):  # noqa: ANN001, ANN202
    L, D, Lu = plan.history, plan.d_y, plan.lag_u
    flat = np.concatenate([np.asarray(c) for c in plan.channels])
    inverse = np.argsort(flat)  # joint-major draws -> channel order

    def step(x, k, t):  # noqa: ANN001, ANN202
        S = x.shape[0]
        hist = x[:, : L * D].reshape(S, L, D)  # hist[:, i] = y_{t-1-i}
        u = x[:, L * D :].reshape(S, Lu, plan.d_u) if plan.d_u else None
        keys = jax.random.split(k, len(plan.channels))
        drawn: list[jax.Array] = []
        for j, ch in enumerate(plan.channels):
            parts = [hist[:, : plan.lag_y][:, :, list(ch)].reshape(S, -1)]
            ctrl = []
            if plan.parents[j] >= 0:
                p = plan.parents[j]
                past = hist[:, : Lu - 1][:, :, list(plan.channels[p])]
                ctrl.append(jnp.concatenate([drawn[p][:, None], past], axis=1))
            if plan.takes_u[j]:
                ctrl.append(u)
            if ctrl:
                parts.append(jnp.concatenate(ctrl, axis=-1).reshape(S, -1))
            mean, var = posts[j].f_given_u(jnp.concatenate(parts, axis=-1), alphas[j])
            eps = jax.random.normal(keys[j], mean.shape, dtype=mean.dtype)
            drawn.append(mean + jnp.sqrt(var + noises[j]) * eps)
        return jnp.concatenate(drawn, axis=-1)[:, inverse]

    return narx_rollout(step, seed_y, u_win, key, alphas[0].shape[0])
