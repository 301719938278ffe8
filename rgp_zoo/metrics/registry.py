"""Every metric the zoo reports, with its orientation (STYLE §5).

A :class:`Metric` declares which direction is better:

* ``"lower"`` — smaller is better (MSE, NLPD, CRPS, calibration error, seconds);
* ``"higher"`` — larger is better (ELBO per observation);
* ``"target"`` — closest to a target value is better. Interval coverage is the one
  such metric: the target is the nominal level. The generic ``"coverage"`` entry
  has ``target=None`` and needs the level passed at comparison time
  (``is_better("coverage", a, b, target=0.9)``); the per-level entries
  ``coverage_50``, ``coverage_80``, ``coverage_90``, ``coverage_95`` (the keys of
  :meth:`rgp_zoo.metrics.forecast.ForecastScores.as_dict`) carry their target.

All comparisons go through :meth:`Metric.badness`, a single "lower is better" key,
so tables bold the best entry with the same rule everywhere. NaN means "not
applicable" (e.g. NLPD of a point forecaster): it is never better than a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "METRICS",
    "Metric",
    "Orientation",
    "UnknownMetricError",
    "get_metric",
    "is_better",
]

Orientation = Literal["lower", "higher", "target"]


class UnknownMetricError(KeyError):
    """No metric of that name; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0])


@dataclass(frozen=True, kw_only=True)
class Metric:
    """A reported score and how to read it.

    Attributes:
        name: registry key.
        orientation: ``"lower"``, ``"higher"`` or ``"target"`` (closest to
            ``target`` is best).
        description: one line, for tables and docs.
        unit: unit of the value (``"y²"``, ``"nats/obs"``, ``"s"`` …).
        target: the ideal value for ``"target"`` metrics; ``None`` when it depends
            on the entry (generic coverage: the level) and is supplied per call.
    """

    name: str
    orientation: Orientation
    description: str
    unit: str
    target: float | None = None

    def __post_init__(self) -> None:
        if self.orientation not in ("lower", "higher", "target"):
            raise ValueError(
                f"metric {self.name!r}: orientation must be 'lower', 'higher' or "
                f"'target', got {self.orientation!r}"
            )
        if self.orientation != "target" and self.target is not None:
            raise ValueError(
                f"metric {self.name!r}: target is only meaningful for orientation "
                f"'target', got orientation {self.orientation!r}"
            )

    def badness(self, value: float, *, target: float | None = None) -> float:
        """Return a key where lower is always better; ``inf`` for NaN (not applicable).

        Args:
            value: the metric value.
            target: overrides :attr:`target` for ``"target"`` metrics.

        Raises:
            ValueError: a ``"target"`` metric without a target.
        """
        v = float(value)
        if math.isnan(v):
            return math.inf
        if self.orientation == "lower":
            return v
        if self.orientation == "higher":
            return -v
        tgt = self.target if target is None else target
        if tgt is None:
            raise ValueError(
                f"metric {self.name!r} is closest-to-target and has no fixed target; "
                "pass target= (for coverage: the nominal level)"
            )
        return abs(v - float(tgt))

    def is_better(self, a: float, b: float, *, target: float | None = None) -> bool:
        """Whether ``a`` is strictly better than ``b`` (NaN never is)."""
        if math.isnan(float(a)):
            return False
        return self.badness(a, target=target) < self.badness(b, target=target)


def _build() -> dict[str, Metric]:
    entries = [
        Metric(name="elbo_per_obs", orientation="higher", unit="nats/obs",
               description="ELBO divided by the number of scalar training "
                           "observations"),
        Metric(name="mse", orientation="lower", unit="y²",
               description="MSE of the mean path over forecast steps (seed excluded)"),
        Metric(name="mse_thesis", orientation="lower", unit="y²",
               description="MSE over all T×D entries including the seed frames "
                           "(reference thesis, Table 4.1)"),
        Metric(name="rmse", orientation="lower", unit="y",
               description="square root of mse (seed excluded)"),
        Metric(name="mse_per_step", orientation="lower", unit="y²",
               description="MSE of the mean path at each horizon step, mean over D"),
        Metric(name="nlpd", orientation="lower", unit="nats/obs",
               description="negative log predictive density per observation, "
                           "Gaussian moment match of the sample paths"),
        Metric(name="crps", orientation="lower", unit="y",
               description="continuous ranked probability score per observation, "
                           "fair ensemble estimator"),
        Metric(name="crps_per_step", orientation="lower", unit="y",
               description="CRPS at each horizon step, mean over D"),
        Metric(name="coverage", orientation="target", unit="fraction",
               description="fraction of true values inside the central interval; "
                           "ideal = its nominal level (pass target=level)"),
        *[
            Metric(name=f"coverage_{round(100 * lv)}", orientation="target",
                   unit="fraction", target=lv,
                   description=f"coverage of the central {round(100 * lv)} % interval")
            for lv in (0.5, 0.8, 0.9, 0.95)
        ],
        Metric(name="calibration_error", orientation="lower", unit="fraction",
               description="mean |coverage − level| over the scored levels"),
        Metric(name="fit_seconds", orientation="lower", unit="s",
               description="wall time of fitting, compilation included"),
        Metric(name="predict_seconds", orientation="lower", unit="s",
               description="wall time of free simulation over the test sequences"),
        Metric(name="compile_seconds", orientation="lower", unit="s",
               description="wall time of the first (compiling) training step"),
        Metric(name="foot_skate", orientation="lower", unit="cm/s",
               description="mean horizontal foot speed while the foot is in "
                           "ground contact (motion capture; "
                           "rgp_zoo.data.mocap.plausibility.foot_skate)"),
    ]
    return {m.name: m for m in entries}


#: name → :class:`Metric` for every reported score
METRICS: dict[str, Metric] = _build()


def get_metric(name: str) -> Metric:
    """Look up a metric by name.

    Raises:
        UnknownMetricError: with the sorted list of valid names.
    """
    try:
        return METRICS[name]
    except KeyError:
        raise UnknownMetricError(
            f"unknown metric {name!r}; valid names: {sorted(METRICS)}"
        ) from None


def is_better(name: str, a: float, b: float, *, target: float | None = None) -> bool:
    """Whether value ``a`` of metric ``name`` is strictly better than ``b``.

    Args:
        name: a key of :data:`METRICS`.
        a: the candidate value; NaN ("not applicable") is never better.
        b: the value compared against; any number is better than NaN.
        target: the ideal value for closest-to-target metrics without a fixed
            target (generic ``"coverage"``: the nominal level).

    Raises:
        UnknownMetricError: unknown ``name``.
        ValueError: a target metric without a target.
    """
    return get_metric(name).is_better(a, b, target=target)
