"""Inference: the trainer and what it writes.

:func:`fit_model` fits any architecture (:mod:`rgp_zoo.infer.training`); SVI itself is
:mod:`rgp_zoo.infer.fit`, checkpoints :mod:`rgp_zoo.infer.checkpoint`. This layer
imports the architectures (:mod:`rgp_zoo.models`), never the reverse.
"""

from rgp_zoo.infer.training import fit_model, param_shapes

__all__ = ["fit_model", "param_shapes"]
