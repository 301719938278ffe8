"""Worker name -> function, for ``perf_svi.py --worker KIND TASK``."""

from __future__ import annotations

from collections.abc import Callable

from perf.parts.ceiling import work_ceiling
from perf.parts.compile_cache import work_cache_fit
from perf.parts.compile_profiles import work_compile_profiles
from perf.parts.compiles import work_compiles
from perf.parts.estimator import work_estimator
from perf.parts.latent import work_compile_anatomy, work_latent
from perf.parts.peer import work_peer
from perf.parts.precision import work_precision
from perf.parts.rollout import work_rollout
from perf.parts.scaling import work_scaling
from perf.parts.skeleton import work_skeleton
from perf.parts.steps import work_steps

WORKERS: dict[str, Callable[[dict], object]] = {
    "ceiling": work_ceiling,
    "compile_profiles": work_compile_profiles,
    "precision": work_precision,
    "steps": work_steps,
    "rollout": work_rollout,
    "compiles": work_compiles,
    "estimator": work_estimator,
    "scaling": work_scaling,
    "peer": work_peer,
    "latent": work_latent,
    "compile_anatomy": work_compile_anatomy,
    "cache_fit": work_cache_fit,
    "skeleton": work_skeleton,
}
