"""Where a suite's architectures and datasets are looked up (by module name)."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from rgp_zoo.bench.errors import UnmetRequirementsError

__all__ = ["Registries"]


@dataclass(frozen=True)
class Registries:
    """Where architectures and datasets are looked up (module names, picklable).

    The architecture module provides ``get_architecture``/``list_architectures``,
    the dataset module ``load_dataset``/``list_datasets``/``dataset_info``. Tests
    inject :mod:`rgp_zoo.bench.testing` for both.
    """

    architectures: str = "rgp_zoo.models"
    datasets: str = "rgp_zoo.data.registry"

    def _mod(self, which: str) -> Any:
        name = getattr(self, which)
        try:
            return importlib.import_module(name)
        except ImportError as exc:
            raise UnmetRequirementsError(
                f"the {which} registry {name!r} cannot be imported: {exc}"
            ) from exc

    def get_architecture(self, name: str) -> Any:
        """The architecture ``name`` (raises the registry's error if unknown)."""
        return self._mod("architectures").get_architecture(name)

    def list_architectures(self) -> list[str]:
        """Registered architecture names."""
        return list(self._mod("architectures").list_architectures())

    def load_dataset(self, name: str, *, data_dir: str | None = None, seed: int = 0):
        """Load a dataset by name (``Dataset`` with ``train``/``test`` batches)."""
        return self._mod("datasets").load_dataset(name, data_dir=data_dir, seed=seed)

    def list_datasets(self) -> list[str]:
        """Known dataset names."""
        return list(self._mod("datasets").list_datasets())

    def dataset_info(self, name: str) -> Any:
        """The registry's description of a dataset (name, group, needs_files …)."""
        return self._mod("datasets").dataset_info(name)
