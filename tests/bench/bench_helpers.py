"""Helpers (not fixtures) for the harness tests: tiny suites and presets.

Every test here uses :mod:`rgp_zoo.bench.testing` (a NumPy AR(1) double and the
toy datasets) unless it says otherwise, so the harness is tested independently of
how long a real architecture takes to train.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rgp_zoo.bench.spec import Registries

REPO = Path(__file__).resolve().parents[2]
DOUBLES = Registries("rgp_zoo.bench.testing", "rgp_zoo.bench.testing")


def _toml_value(v) -> str:  # noqa: ANN001
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def write_preset(
    folder: Path,
    name: str,
    *,
    architecture: str = "double",
    config: dict | None = None,
    normalisation: str = "per_sequence",
    steps: int = 20,
    extra: str = "",
) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    lines = [
        f'name = "{name}"',
        f'architecture = "{architecture}"',
        f'description = "test preset {name}"',
        extra,
        "[config]",
    ]
    lines += [f"{k} = {_toml_value(v)}" for k, v in (config or {}).items()]
    lines += [
        "[train]",
        f"stages = [{{ steps = {steps}, learning_rate = 0.01 }}]",
        "[protocol]",
        f'normalisation = "{normalisation}"',
        "seed_length = 20",
    ]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_suite(
    folder: Path,
    name: str = "tiny",
    *,
    presets=("d1",),
    datasets=("sine",),
    seeds: int = 2,
    extra: str = "",
    num_paths: int = 8,
    horizon: int = 30,
) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(
        "\n".join(
            [
                f'name = "{name}"',
                'description = "a tiny test suite"',
                f"presets = {_toml_value(list(presets))}",
                f"datasets = {_toml_value(list(datasets))}",
                f"seeds = {seeds}",
                f"num_paths = {num_paths}",
                f"horizon = {horizon}",
                'metrics = ["mse", "mse_thesis", "nlpd", "crps", "coverage_90", '
                '"elbo_per_obs", "fit_seconds"]',
                extra,
            ]
        )
        + "\n"
    )
    return path


def run_cli(
    *args: str, timeout: float = 120, env: dict | None = None, check: bool = False
) -> subprocess.CompletedProcess:
    """``python -m rgp_zoo.bench ARGS`` in a subprocess (repo root on the path)."""
    e = {**os.environ, "PYTHONPATH": str(REPO), "JAX_PLATFORMS": "cpu", **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "rgp_zoo.bench", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=e,
        check=check,
    )


def run_args(suite: Path, pdir: Path, out: Path) -> list[str]:
    """CLI arguments of a ``run`` on the test doubles, without progress bars."""
    return [
        "run",
        "--suite",
        str(suite),
        "--out",
        str(out),
        "--presets-dir",
        str(pdir),
        "--registries",
        "rgp_zoo.bench.testing",
        "--no-progress",
    ]
