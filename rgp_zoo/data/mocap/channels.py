"""Channel orders of CMU motion: the AMC files' bone order and the skeleton order.

Two orders of the 62 CMU channels are in use:

* **AMC order** (:data:`CMU_AMC_BONE_ORDER`): the order in which CMU's AMC files
  list the bones — root, lowerback … head, right arm, left arm, right leg, left leg.
* **skeleton order** (:func:`skeleton_bone_order`, :data:`CMU_SKELETON_BONE_ORDER`):
  a depth-first walk of the ASF hierarchy, children in hierarchy-line order, keeping
  bones with dofs — root, left leg, right leg, spine and head, left arm, right arm.
  ``processed/cmu35WalkJog.mat`` (GPmat's ``acclaimLoadChannels``) and the reference
  thesis use it.

Inside one bone the channels follow the bone's ``dof`` line (root: its ``order``).
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC

import numpy as np

from rgp_zoo.data.mocap.skeleton import Skeleton

__all__ = [
    "CMU_AMC_BONE_ORDER",
    "CMU_SKELETON_BONE_ORDER",
    "ROOT_CHANNELS",
    "amc_to_skeleton_order",
    "channel_permutation",
    "skeleton_bone_order",
    "skeleton_to_amc_order",
]

CMU_AMC_BONE_ORDER: tuple[str, ...] = (
    "root",
    "lowerback",
    "upperback",
    "thorax",
    "lowerneck",
    "upperneck",
    "head",
    "rclavicle",
    "rhumerus",
    "rradius",
    "rwrist",
    "rhand",
    "rfingers",
    "rthumb",
    "lclavicle",
    "lhumerus",
    "lradius",
    "lwrist",
    "lhand",
    "lfingers",
    "lthumb",
    "rfemur",
    "rtibia",
    "rfoot",
    "rtoes",
    "lfemur",
    "ltibia",
    "lfoot",
    "ltoes",
)

CMU_SKELETON_BONE_ORDER: tuple[str, ...] = (
    "root",
    "lfemur",
    "ltibia",
    "lfoot",
    "ltoes",
    "rfemur",
    "rtibia",
    "rfoot",
    "rtoes",
    "lowerback",
    "upperback",
    "thorax",
    "lowerneck",
    "upperneck",
    "head",
    "lclavicle",
    "lhumerus",
    "lradius",
    "lwrist",
    "lhand",
    "lfingers",
    "lthumb",
    "rclavicle",
    "rhumerus",
    "rradius",
    "rwrist",
    "rhand",
    "rfingers",
    "rthumb",
)

ROOT_CHANNELS: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
"""Columns of the 6-D root (tx ty tz rx ry rz) in both orders."""


def skeleton_bone_order(skeleton: Skeleton) -> tuple[str, ...]:
    """Depth-first bone order of ``skeleton`` (bones with dofs, root first)."""
    return skeleton.depth_first_bones


def channel_permutation(
    skeleton: Skeleton, from_order: SequenceABC[str], to_order: SequenceABC[str]
) -> np.ndarray:
    """Column indices ``p`` with ``values_to = values_from[..., p]``.

    Args:
        skeleton: gives each bone's number of channels.
        from_order: bone order of the input columns.
        to_order: bone order wanted (a permutation of ``from_order``).

    Raises:
        ValueError: the orders are not permutations of each other.

    """
    a, b = tuple(from_order), tuple(to_order)
    if sorted(a) != sorted(b) or len(set(a)) != len(a):
        raise ValueError(f"bone orders are not permutations of each other: {a} vs {b}")
    names_from = skeleton.channel_names(a)
    index = {n: i for i, n in enumerate(names_from)}
    return np.array([index[n] for n in skeleton.channel_names(b)], dtype=np.int64)


def amc_to_skeleton_order(
    values: np.ndarray,
    skeleton: Skeleton,
    amc_order: SequenceABC[str] = CMU_AMC_BONE_ORDER,
) -> np.ndarray:
    """Permute ``(…, C)`` values from AMC bone order to depth-first skeleton order."""
    perm = channel_permutation(skeleton, amc_order, skeleton.depth_first_bones)
    return np.asarray(values)[..., perm]


def skeleton_to_amc_order(
    values: np.ndarray,
    skeleton: Skeleton,
    amc_order: SequenceABC[str] = CMU_AMC_BONE_ORDER,
) -> np.ndarray:
    """Inverse of :func:`amc_to_skeleton_order`."""
    perm = channel_permutation(skeleton, skeleton.depth_first_bones, amc_order)
    return np.asarray(values)[..., perm]
