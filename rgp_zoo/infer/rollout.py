"""Free-simulation helpers (re-exported from :mod:`rgp_zoo.models.rollout`).

The ``lax.scan`` rollout and the seed-window checks are what the architectures
need at prediction time, so they belong to the models layer; this module keeps
the import path ``rgp_zoo.infer.rollout`` working.
"""

from rgp_zoo.models.rollout import check_seed_window, control_windows, narx_rollout

__all__ = ["check_seed_window", "control_windows", "narx_rollout"]
