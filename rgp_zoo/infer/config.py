"""Training options, kept apart from model configuration (STYLE §2).

Every option is checked at construction: a non-integer step count (``1.5``, a bool),
a learning rate that is not a finite positive number (``inf``, ``nan``, ``0``), and
the like raise :class:`ConfigError` naming the field, what was expected and what was
found.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

__all__ = ["ConfigError", "Stage", "TrainConfig"]


class ConfigError(ValueError):
    """A model or training configuration is invalid (says which field and why).

    Defined here, at the bottom of the import graph, so that training options can
    raise it; :mod:`rgp_zoo.models.base` re-exports it.
    """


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

    @property
    def total_steps(self) -> int:
        """Steps over all stages."""
        return sum(s.steps for s in self.stages)
