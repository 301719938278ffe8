"""The architecture registry: an explicit name → architecture dictionary.

Adding an architecture = one line here; the registry-wide contract test in
``tests/models/test_contract.py`` then covers it.
"""

from __future__ import annotations

from rgp_zoo.models.base import (
    Architecture,
    ConfigError,
    FittedModel,
    IncompatibleDataError,
    SVIArchitecture,
)

__all__ = [
    "ARCHITECTURES",
    "Architecture",
    "ConfigError",
    "FittedModel",
    "IncompatibleDataError",
    "SVIArchitecture",
    "UnknownArchitectureError",
    "get_architecture",
]


class UnknownArchitectureError(KeyError):
    """No architecture of that name; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0])


def _build_registry() -> dict[str, Architecture]:
    from rgp_zoo.models.gp_narx import GPNARX
    from rgp_zoo.models.gp_ssm import GPSSM
    from rgp_zoo.models.gru import GRUBaseline
    from rgp_zoo.models.latent_rgp import LatentRGP
    from rgp_zoo.models.linear_ar import LinearAR
    from rgp_zoo.models.mean_forecast import MeanForecast
    from rgp_zoo.models.mixed import MixedMotion
    from rgp_zoo.models.narx_skeleton import SkeletonNARX
    from rgp_zoo.models.ridge_ar import RidgeAR
    from rgp_zoo.models.zero_velocity import ZeroVelocity

    entries: list[Architecture] = [
        GPNARX(),
        LatentRGP(),
        GPSSM(),
        SkeletonNARX(),
        ZeroVelocity(),
        LinearAR(),
        RidgeAR(),
        MeanForecast(),
        GRUBaseline(),
        MixedMotion(),
    ]
    return {a.name: a for a in entries}


ARCHITECTURES: dict[str, Architecture] = {}


def get_architecture(name: str) -> Architecture:
    """Look up an architecture by registry name.

    Raises:
        UnknownArchitectureError: with the list of valid names.
    """
    if not ARCHITECTURES:
        ARCHITECTURES.update(_build_registry())
    try:
        return ARCHITECTURES[name]
    except KeyError:
        raise UnknownArchitectureError(
            f"unknown architecture {name!r}; valid names: {sorted(ARCHITECTURES)}"
        ) from None


def list_architectures() -> list[str]:
    """Registered names, sorted."""
    if not ARCHITECTURES:
        ARCHITECTURES.update(_build_registry())
    return sorted(ARCHITECTURES)
