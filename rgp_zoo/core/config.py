"""Training options, kept apart from model configuration (STYLE §2).

In the core layer (below data, gp, models and infer): architectures take a
:class:`TrainConfig` and the trainer (:mod:`rgp_zoo.infer`) reads it.

Every option is checked at construction: a non-integer step count (``1.5``, a bool),
a learning rate that is not a finite positive number (``inf``, ``nan``, ``0``), and
the like raise :class:`ConfigError` naming the field, what was expected and what was
found.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field

from rgp_zoo.core.errors import ConfigError

__all__ = ["ConfigError", "Convergence", "IDENTITY_WHEN_SET", "Stage", "TrainConfig"]

# field metadata: a field added after results were committed enters a config's
# identity only when it differs from its default, so the results of configs that
# leave it at the default keep their hash (their behaviour is unchanged);
# rgp_zoo.models.config_io.config_identity reads it
IDENTITY_WHEN_SET = "identity_when_set"


def _found(value: object) -> str:
    return f"{value!r} ({type(value).__name__})"


def _positive_int(value: object, where: str) -> int:
    """``value`` as an ``int >= 1``; bools, floats (even ``2.0``) and strings fail."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"{where} must be an integer >= 1, got {_found(value)}")
    if int(value) < 1:
        raise ConfigError(f"{where} must be an integer >= 1, got {int(value)}")
    return int(value)


def _positive_finite(value: object, where: str) -> float:
    """``value`` as a finite ``float > 0``; bools, strings, NaN and inf fail."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{where} must be a finite number > 0, got {_found(value)}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{where} must be a finite number > 0, got {v!r}")
    return v


@dataclass(frozen=True, kw_only=True)
class Stage:
    """One stage of a piecewise-constant learning-rate schedule.

    Attributes:
        steps: SVI steps in this stage (an integer >= 1).
        learning_rate: Adam step size (finite, > 0).
        freeze: parameter-name substrings held fixed in this stage (e.g.
            ``("noise",)`` freezes every site whose name contains ``noise``).

    Raises:
        ConfigError: ``steps`` not an integer >= 1 (``1.5``, ``True``, ``0``),
            ``learning_rate`` not a finite positive number (``inf``, ``nan``,
            ``0``, ``-1``), or ``freeze`` a bare string or holding non-strings.
    """

    steps: int
    learning_rate: float
    freeze: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", _positive_int(self.steps, "Stage.steps"))
        object.__setattr__(
            self, "learning_rate",
            _positive_finite(self.learning_rate, "Stage.learning_rate"),
        )
        if isinstance(self.freeze, str):
            # tuple("noise") would freeze every site containing n, o, i, s or e
            raise ConfigError(
                f"Stage.freeze must be a sequence of name substrings, got the string "
                f"{self.freeze!r}; write ({self.freeze!r},)"
            )
        freeze = tuple(self.freeze)
        bad = [p for p in freeze if not isinstance(p, str)]
        if bad:
            raise ConfigError(f"Stage.freeze must hold strings, got {bad!r}")
        object.__setattr__(self, "freeze", freeze)


@dataclass(frozen=True, kw_only=True)
class Convergence:
    """A stage ends early once its smoothed ELBO stops rising.

    Checked every 50 steps (where :func:`~rgp_zoo.infer.fit.fit_svi` reads the
    losses back anyway) once the stage has run ``max(2 window, min_steps)`` steps:
    the stage ends when the mean ELBO per observation of its last ``window``
    steps exceeds that of the ``window`` steps before by less than ``min_gain``.
    The stage's ``steps`` stay its cap; the next stage starts where it would have
    (same keys, minibatches and learning rates as the fixed schedule), so a fit
    that never plateaus is identical to the fixed-budget fit. The steps run are
    recorded (:attr:`~rgp_zoo.models.base.FittedModel.steps_run`).

    Attributes:
        window: steps averaged on each side of the comparison (>= 1).
        min_gain: nats per observation (> 0).
        min_steps: steps a stage always runs (>= 0).
    """

    window: int = 200
    min_gain: float = 1e-3
    min_steps: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "window", _positive_int(self.window, "window"))
        object.__setattr__(
            self, "min_gain", _positive_finite(self.min_gain, "min_gain")
        )
        m = self.min_steps
        if isinstance(m, bool) or not isinstance(m, numbers.Integral) or m < 0:
            raise ConfigError(
                f"Convergence.min_steps must be an integer >= 0, got {_found(m)}"
            )
        object.__setattr__(self, "min_steps", int(m))

    def first_check(self) -> int:
        """Steps into a stage before the rule may end it."""
        return max(2 * self.window, self.min_steps)

    def plateaued(self, stage_elbos: SequenceABC[float]) -> bool:
        """Whether a stage whose ELBO/obs so far is ``stage_elbos`` has plateaued."""
        n, w = len(stage_elbos), self.window
        if n < self.first_check():
            return False
        last = math.fsum(stage_elbos[n - w:]) / w
        before = math.fsum(stage_elbos[n - 2 * w:n - w]) / w
        return last - before < self.min_gain


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """How to train (not what to train).

    Attributes:
        stages: the learning-rate schedule; the thesis used e.g. ``(Stage(500,
            0.2), Stage(500, 0.1, freeze=("noise",)), Stage(1500, 0.05))``.
        batch_size: windows (or subsequences) per step; ``None`` = full batch.
        num_particles: Monte Carlo samples of the ELBO per step.
        clip_norm: global gradient-norm clip (``None``: no clipping).
        progress: show a progress bar.
        log_every: record the ELBO trace every this many steps (1 = every step).
        convergence: end each stage early once its ELBO plateaus
            (:class:`Convergence`); ``None``: the fixed schedule.

    Raises:
        ConfigError: no stage, a stage that is not a :class:`Stage`, or a count
            (``batch_size``, ``num_particles``, ``log_every``) that is not an
            integer >= 1, or ``clip_norm`` not a finite positive number.
    """

    stages: tuple[Stage, ...] = field(
        default_factory=lambda: (Stage(steps=500, learning_rate=0.01),)
    )
    batch_size: int | None = None
    num_particles: int = 1
    clip_norm: float | None = 100.0
    progress: bool = False
    log_every: int = 1
    convergence: Convergence | None = field(
        default=None, metadata={IDENTITY_WHEN_SET: True}
    )

    def __post_init__(self) -> None:
        stages = tuple(self.stages)
        if not stages:
            raise ConfigError("TrainConfig.stages must hold at least one Stage")
        for i, s in enumerate(stages):
            if not isinstance(s, Stage):
                raise ConfigError(
                    f"TrainConfig.stages[{i}] must be a Stage, got {_found(s)}"
                )
        object.__setattr__(self, "stages", stages)
        if self.batch_size is not None:
            object.__setattr__(
                self, "batch_size", _positive_int(self.batch_size, "batch_size")
            )
        object.__setattr__(
            self, "num_particles", _positive_int(self.num_particles, "num_particles")
        )
        object.__setattr__(
            self, "log_every", _positive_int(self.log_every, "log_every")
        )
        if self.clip_norm is not None:
            object.__setattr__(
                self, "clip_norm", _positive_finite(self.clip_norm, "clip_norm")
            )
        if isinstance(self.convergence, dict):
            object.__setattr__(self, "convergence", Convergence(**self.convergence))
        if self.convergence is not None and not isinstance(
            self.convergence, Convergence
        ):
            raise ConfigError(
                f"TrainConfig.convergence must be a Convergence or None, got "
                f"{_found(self.convergence)}"
            )

    @property
    def total_steps(self) -> int:
        """Steps over all stages."""
        return sum(s.steps for s in self.stages)
