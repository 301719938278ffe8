"""The latent RGP's configuration, validated where it is built.

:class:`Config` holds the lags (``L_h``, ``L_y``, ``L_u``), the layers (``D_h``,
``H``), the training subsequences, the GP layers' and the recognition's settings
and the initial noises of :mod:`rgp_zoo.models.latent_rgp` (which exposes it as
``latent_rgp.Config``), and derives the lags the emission reads and the context
``C`` every window needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rgp_zoo.data.subsequences import overlap_weight
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.models.base import ConfigError
from rgp_zoo.models.recognition import EncoderConfig, RecognitionConfig

__all__ = ["Config"]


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
