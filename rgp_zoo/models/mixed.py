"""The mixed multi-motion model: one model for several motion classes.

Shared dynamics, the class entering as a control, class-aware normalisation
(:func:`rgp_zoo.data.normalise.fit_normalisers` with ``"per_class"``), after
Wang (2018, §4.4). The wrapper composes any control-taking base architecture of
the registry (``gp_narx``, ``gp_narx_skeleton``, ``latent_rgp``, …):

.. math::

    \\tilde u_t = [u_t,\\; c_t],\\qquad c_t \\in \\Delta^{K-1},

where ``u_t`` is the sequence's own control (e.g. the CMU root delta), and ``c_t``
is the one-hot class of the sequence (K classes) during training and a blend of
classes during transition synthesis. The base model is trained on
``(y, ũ)``; its config must have a control lag ≥ 1.

**Transitions** (thesis Fig. 4.19). :func:`synthesise_transition` seeds with a
walking window, switches the class control to running at ``switch`` over
``blend`` steps, and rescales the normalised output back to original units with the
walking statistics before the switch, the running statistics after it, and their
average during the blend. :func:`stride_frequency` and :func:`controllability`
measure whether the switch took effect.

Sites: those of the base architecture. Cost: the base's with ``D_u + K`` controls.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.normalise import Normaliser
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models.base import (
    Architecture,
    ConfigError,
    DelegatingArchitecture,
    FittedModel,
    IncompatibleDataError,
)
from rgp_zoo.models.config_io import config_from_dict, config_to_dict

__all__ = [
    "Config",
    "MixedMotion",
    "blend_schedule",
    "controllability",
    "stride_frequency",
    "synthesise_transition",
]

_CONTROL_LAG_FIELDS = ("lag_u",)


@dataclass(frozen=True, kw_only=True)
class Config:
    """Mixed-model configuration.

    Attributes:
        base: registry name of the base architecture.
        base_config: the base's config as a dict (its fields; nested dicts for
            nested configs). Validated at construction.
        classes: the motion classes, in one-hot order (≥ 2, unique).
    """

    base: str = "gp_narx"
    base_config: dict[str, Any] = field(default_factory=lambda: {"lag_y": 20, "lag_u": 20})
    classes: tuple[str, ...] = ("walk", "run")

    def __post_init__(self) -> None:
        from rgp_zoo.models import UnknownArchitectureError, get_architecture

        classes = tuple(self.classes)
        if len(classes) < 2 or len(set(classes)) != len(classes):
            raise ConfigError(
                f"mixed model needs >= 2 distinct classes, got {list(classes)}"
            )
        object.__setattr__(self, "classes", classes)
        if self.base == "mixed":
            raise ConfigError("the mixed model cannot wrap itself")
        try:
            arch = get_architecture(self.base)
        except UnknownArchitectureError as exc:
            raise ConfigError(str(exc)) from None
        cfg = self.build_base_config(arch)
        lags = [getattr(cfg, f) for f in _CONTROL_LAG_FIELDS if hasattr(cfg, f)]
        if not lags or max(lags) < 1:
            raise ConfigError(
                f"the class enters as a control: base {self.base!r} needs a control "
                f"lag >= 1 (got {dict(zip(_CONTROL_LAG_FIELDS, lags, strict=False))})"
            )

    def build_base_config(self, arch: Architecture | None = None) -> Any:
        """The base architecture's config object."""
        from rgp_zoo.models import get_architecture

        arch = arch or get_architecture(self.base)
        if isinstance(self.base_config, dict):
            return config_from_dict(arch.Config, self.base_config)
        return self.base_config

    def __hash__(self) -> int:
        return hash((self.base, repr(sorted(config_to_dict(self)["base_config"].items())),
                     self.classes))


def class_controls(sequence: Sequence, classes: tuple[str, ...]) -> np.ndarray:
    """One-hot class channels ``(T, K)`` for a labelled sequence.

    Raises:
        IncompatibleDataError: no label, or a label not among ``classes``.
    """
    if sequence.label is None:
        raise IncompatibleDataError(
            f"the mixed model needs labelled sequences; {sequence.name!r} has no label"
        )
    if sequence.label not in classes:
        raise IncompatibleDataError(
            f"sequence {sequence.name!r} has class {sequence.label!r}; the model knows "
            f"{list(classes)}"
        )
    c = np.zeros((sequence.T, len(classes)), dtype=sequence.y.dtype)
    c[:, classes.index(sequence.label)] = 1.0
    return c


def with_class_controls(
    sequence: Sequence, classes: tuple[str, ...], weights: np.ndarray | None = None
) -> Sequence:
    """Append class channels (one-hot, or ``weights (T, K)``) to the controls."""
    c = class_controls(sequence, classes) if weights is None else np.asarray(weights)
    names = tuple(f"class.{k}" for k in classes)
    if sequence.u is None:
        return sequence.with_controls(c, names)
    return sequence.with_controls(
        np.concatenate([sequence.u, c], axis=1), sequence.u_names + names
    )


class MixedMotion(DelegatingArchitecture):
    """One model for several motion classes, the class entering as a control."""

    name = "mixed"
    description = "mixed multi-motion model: shared dynamics, class as a control"
    Config = Config
    #: the class control is made from each sequence's label; the sequences' own
    #: controls are passed on when present but not required (``uses_control`` is
    #: False: the config has no ``lag_u`` of its own)
    needs_label = True

    def tiny_config(self, data: SequenceBatch) -> Config:
        """A two-class gp_narx base with two lags."""
        return Config(
            base="gp_narx",
            base_config={"lag_y": 2, "lag_u": 2, "gp": {"num_inducing": 5}},
            classes=("a", "b"),
        )

    def _augment(self, batch: SequenceBatch, config: Config) -> SequenceBatch:
        return batch.map(lambda s: with_class_controls(s, config.classes))

    def check_data(self, data: SequenceBatch, config: Config) -> None:
        """Every sequence is labelled and every class appears in the training data."""
        for s in data:
            class_controls(s.slice(0, 1), config.classes)
        missing = set(config.classes) - {s.label for s in data}
        if missing:
            raise IncompatibleDataError(
                f"classes {sorted(missing)} do not occur in the training data "
                f"(labels found: {sorted({str(s.label) for s in data})})"
            )

    def _base_fitted(self, fitted: FittedModel) -> FittedModel:
        cfg: Config = fitted.config
        return replace(fitted, architecture=cfg.base, config=cfg.build_base_config())

    def delegate(
        self, train: SequenceBatch, config: Config
    ) -> tuple[Architecture, SequenceBatch, Any]:
        """The base, trained on the sequences with class channels appended."""
        from rgp_zoo.models import get_architecture

        self.check_data(train, config)
        base = get_architecture(config.base)
        return base, self._augment(train, config), config.build_base_config(base)

    def finish_fit(
        self, fitted: FittedModel, train: SequenceBatch, config: Config
    ) -> FittedModel:
        """The base's fit, relabelled as this architecture's."""
        return replace(fitted, architecture=self.name, config=config)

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
        """Forecast a labelled sequence with its own class as the control."""
        from rgp_zoo.models import get_architecture

        cfg: Config = fitted.config
        seq = self._augment(SequenceBatch([sequence]), cfg)[0]
        return get_architecture(cfg.base).predict(
            self._base_fitted(fitted), seq, seed_length=seed_length, horizon=horizon,
            num_paths=num_paths, seed=seed,
        )


def blend_schedule(
    T: int, classes: tuple[str, ...], start: str, end: str, switch: int, blend: int
) -> np.ndarray:
    """Class weights ``(T, K)``: ``start`` before ``switch``, then a linear blend over
    ``blend`` steps to ``end``."""
    if not 0 < switch < T:
        raise ValueError(f"switch step {switch} outside (0, T={T})")
    w = np.zeros((T, len(classes)))
    a, b = classes.index(start), classes.index(end)
    ramp = np.clip((np.arange(T) - switch + 1) / max(blend, 1), 0.0, 1.0)
    w[:, a] = 1.0 - ramp
    w[:, b] += ramp
    return w


def synthesise_transition(
    fitted: FittedModel,
    seed_sequence: Sequence,
    *,
    end_class: str,
    switch: int,
    blend: int = 10,
    horizon: int,
    seed_length: int = 20,
    controls: np.ndarray | None = None,
    normalisers: dict[str, Normaliser] | None = None,
    num_paths: int = 100,
    seed: int = 0,
) -> tuple[Prediction, np.ndarray]:
    """Start from a seed of one class and switch the class control to ``end_class``.

    Args:
        fitted: a fitted mixed model.
        seed_sequence: labelled sequence (model units) whose first ``seed_length``
            frames seed the synthesis.
        end_class: the class switched to.
        switch: the step (from the start, seed included) where the blend begins.
        blend: steps of the linear class blend.
        horizon: simulated steps after the seed.
        controls: the base controls ``(seed_length + horizon, D_u)`` (e.g. a root
            delta); default: the seed sequence's own controls, repeated
            periodically past its end, or none.
        normalisers: class → normaliser; if given, the returned samples are in
            original units, rescaled with the start class's statistics before the
            switch, the end class's after the blend, and their average during it.

    Returns:
        The prediction and the class weights ``(T, K)`` that drove it.
    """
    from rgp_zoo.models import get_architecture

    cfg: Config = fitted.config
    T = seed_length + horizon
    start = seed_sequence.label
    weights = blend_schedule(T, cfg.classes, start, end_class, switch, blend)
    if controls is None and seed_sequence.u is not None:
        reps = -(-T // seed_sequence.T)
        controls = np.concatenate([seed_sequence.u] * reps)[:T]
    y = np.concatenate(
        [seed_sequence.y[:seed_length], np.zeros((horizon, seed_sequence.D_y))]
    )
    seq = Sequence(y, controls, name=f"{seed_sequence.name}->{end_class}",
                   y_names=seed_sequence.y_names,
                   u_names=seed_sequence.u_names if controls is not None else (),
                   label=start, frame_rate=seed_sequence.frame_rate)
    seq = with_class_controls(seq, cfg.classes, weights)
    pred = get_architecture(cfg.base).predict(
        replace(fitted, architecture=cfg.base, config=cfg.build_base_config()), seq,
        seed_length=seed_length, horizon=horizon, num_paths=num_paths, seed=seed,
    )
    if normalisers is not None:
        a, b = normalisers[start], normalisers[end_class]
        w_end = weights[:, cfg.classes.index(end_class)]
        during = (w_end > 0) & (w_end < 1)
        mean = np.where(w_end[:, None] >= 1, b.y_mean, a.y_mean)
        scale = np.where(w_end[:, None] >= 1, b.y_scale, a.y_scale)
        mean[during] = 0.5 * (a.y_mean + b.y_mean)
        scale[during] = 0.5 * (a.y_scale + b.y_scale)
        pred = replace(pred, samples=pred.samples * scale + mean, normaliser=None)
    return pred, weights


def stride_frequency(
    y: np.ndarray, frame_rate: float, channels: tuple[int, ...], band: tuple[float, float] = (0.3, 3.0)
) -> float:
    """Dominant frequency (Hz) of the given channels ``y (T, D)`` within ``band``.

    The periodogram (Hann window, zero-padded to 8×T) is averaged over the channels
    after removing each channel's mean; for hip flexion (``lfemur.rx``,
    ``rfemur.rx``) its peak is the stride frequency (one stride = two steps).
    """
    x = y[:, list(channels)] - y[:, list(channels)].mean(axis=0)
    n = x.shape[0]
    win = np.hanning(n)[:, None]
    nfft = 8 * n
    power = np.abs(np.fft.rfft(x * win, n=nfft, axis=0)) ** 2
    freqs = np.fft.rfftfreq(nfft, d=1.0 / frame_rate)
    mask = (freqs >= band[0]) & (freqs <= band[1])
    if not mask.any():
        raise ValueError(f"no frequency bin in band {band} for T={n} at {frame_rate} Hz")
    spectrum = power[mask].mean(axis=1)
    return float(freqs[mask][np.argmax(spectrum)])


def controllability(f_generated: float, f_start: float, f_end: float) -> float:
    """How far a switch moved the stride frequency: 0 = stayed, 1 = reached the end
    class, ``(f_gen − f_start) / (f_end − f_start)``."""
    if f_end == f_start:
        raise ValueError("start and end classes have the same stride frequency")
    return (f_generated - f_start) / (f_end - f_start)
