r"""Training subsequences: sequences tiled into zero-padded, masked windows.

The latent RGP and the GP-SSM train on subsequences of ``T_sub`` modelled steps,
each prefixed by the ``C`` context frames its initial state is read from
(``C = 0`` for the GP-SSM). A sequence ``y (T, D_y)`` gives one subsequence per
start ``a = C, C + s, C + 2s, … < T`` (``s`` the stride):

.. math::

    y^{(a)} = [y_{a-C}, \dots, y_{a+n-1}, 0, \dots, 0],\qquad
    m^{(a)}_k = [k < n],\qquad n = \min(T_\mathrm{sub}, T - a),

so the last subsequence of each sequence is zero-padded and masked. With overlap
(``s < T_sub``) every observation lies in about ``T_sub / s`` subsequences, so each
subsequence's terms are weighted by :func:`overlap_weight` ``= s / T_sub`` and the
ELBO still counts each observation about once. Cost ``O(N_sub (C + T_sub) D)``.
"""

from __future__ import annotations

import numpy as np

from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import SequenceBatch

__all__ = ["overlap_weight", "subsequences", "weighted_observations"]


def overlap_weight(length: int | None, stride: int | None) -> float:
    """``stride / T_sub``, the weight of each subsequence's terms (1: a tiling).

    Args:
        length: ``T_sub``, or ``None`` for whole sequences.
        stride: steps between subsequence starts, or ``None`` for ``T_sub``.
    """
    if length is None or stride is None:
        return 1.0
    return int(stride) / int(length)


def subsequences(
    train: SequenceBatch,
    *,
    length: int | None,
    stride: int | None,
    context: int = 0,
    use_control: bool,
    min_steps: int,
    too_short: str,
) -> dict[str, np.ndarray]:
    """Tile every sequence into context-prefixed, zero-padded subsequences.

    Args:
        train: the training sequences (``N`` of them, ragged lengths ``T_i``).
        length: ``T_sub`` modelled steps per subsequence; ``None``: the longest
            sequence's ``T_i − C`` (one subsequence per sequence).
        stride: steps between consecutive starts; ``None``: ``T_sub`` (a tiling).
        context: ``C`` frames before each subsequence's first modelled step.
        use_control: include the controls (``D_u`` columns) instead of none.
        min_steps: the fewest steps ``T_i`` a sequence may have.
        too_short: the reason a shorter sequence is refused, completing
            ``"sequence 'name' has T=… steps, "``.

    Returns:
        ``y (N_sub, C + T_sub, D_y)``, ``u (N_sub, C + T_sub, D_u or 0)`` and
        ``mask (N_sub, T_sub)`` (1 on real modelled steps), in the sequences'
        dtype, sequence by sequence and start by start.

    Raises:
        WindowError: a sequence has fewer than ``min_steps`` steps.
    """
    C = int(context)
    for seq in train:
        if seq.T < min_steps:
            raise WindowError(f"sequence {seq.name!r} has T={seq.T} steps, {too_short}")
    T_sub = int(length or max(s.T - C for s in train))
    step = int(stride or T_sub)
    d_u = train.D_u if use_control else 0
    ys, us, masks = [], [], []
    for seq in train:
        u_all = seq.u if d_u else np.zeros((seq.T, 0), seq.y.dtype)
        for a in range(C, seq.T, step):
            n = min(T_sub, seq.T - a)
            y = np.zeros((C + T_sub, seq.D_y), seq.y.dtype)
            u = np.zeros((C + T_sub, d_u), seq.y.dtype)
            y[: C + n] = seq.y[a - C : a + n]
            u[: C + n] = u_all[a - C : a + n]
            m = np.zeros(T_sub, seq.y.dtype)
            m[:n] = 1.0
            ys.append(y)
            us.append(u)
            masks.append(m)
    return {"y": np.stack(ys), "u": np.stack(us), "mask": np.stack(masks)}


def weighted_observations(data: dict[str, np.ndarray], weight: float) -> int:
    """Real (unpadded) steps × ``D_y`` of :func:`subsequences` output, weighted.

    ``max(round(Σ mask · weight), 1) · D_y``: about the number of observations when
    ``weight`` is :func:`overlap_weight` (the ELBO is reported per observation).
    """
    steps = float(data["mask"].sum()) * weight
    return max(int(round(steps)), 1) * int(data["y"].shape[-1])
