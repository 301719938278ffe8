"""Skeleton joints: channels grouped into joints, ordered parents first.

A channel ``"bone.dof"`` belongs to joint ``bone`` (``"lfemur.rx"`` → ``lfemur``);
a channel without a dot is a joint of its own. A joint's parent is its nearest
ancestor among the joints of the data under a hierarchy: a name of
:data:`HIERARCHIES` or an explicit tuple of ``(bone, parent)`` pairs
(:func:`check_hierarchy` validates one). :func:`joint_structure` gives the joints
in depth-first order from the roots, the order in which
:mod:`rgp_zoo.models.narx_skeleton` simulates them.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from typing import Any

from rgp_zoo.data.mocap.hierarchy import CMU_HIERARCHY
from rgp_zoo.models.base import ConfigError, IncompatibleDataError

__all__ = [
    "HIERARCHIES",
    "Hierarchy",
    "JointStructure",
    "check_hierarchy",
    "joint_structure",
]

#: named hierarchies: ``"cmu"`` (:data:`~rgp_zoo.data.mocap.hierarchy.CMU_HIERARCHY`),
#: ``"chain"`` (each joint's parent is the joint before it in channel order) and
#: ``"flat"`` (no parents)
HIERARCHIES = ("cmu", "chain", "flat")

Hierarchy = str | tuple[tuple[str, str], ...]


def check_hierarchy(hierarchy: Any) -> Hierarchy:
    """Validate a ``hierarchy`` value and return it in canonical (hashable) form.

    Args:
        hierarchy: a name of :data:`HIERARCHIES` or an iterable of ``(bone,
            parent)`` pairs of non-empty strings.

    Returns:
        The name, or the pairs as a tuple of tuples.

    Raises:
        ~rgp_zoo.models.base.ConfigError: an unknown name, a malformed pair, a bone
            that is its own parent or has two, or a cycle.
    """
    if isinstance(hierarchy, str):
        if hierarchy not in HIERARCHIES:
            raise ConfigError(
                f"unknown hierarchy {hierarchy!r}; valid: {list(HIERARCHIES)} or a "
                "tuple of (bone, parent) pairs"
            )
        return hierarchy
    try:
        pairs = tuple(tuple(p) for p in hierarchy)
    except TypeError:
        raise ConfigError(
            f"hierarchy must be a name {list(HIERARCHIES)} or a tuple of (bone, "
            f"parent) pairs, got {hierarchy!r}"
        ) from None
    parent_of: dict[str, str] = {}
    for i, pair in enumerate(pairs):
        if len(pair) != 2 or not all(isinstance(n, str) and n for n in pair):
            raise ConfigError(
                f"hierarchy entry {i} must be a (bone, parent) pair of non-empty "
                f"strings, got {pair!r}"
            )
        child, parent = pair
        if child == parent:
            raise ConfigError(f"hierarchy entry {i}: bone {child!r} is its own parent")
        if child in parent_of:
            raise ConfigError(
                f"hierarchy entry {i}: bone {child!r} has two parents "
                f"({parent_of[child]!r} and {parent!r})"
            )
        parent_of[child] = parent
    for start in parent_of:
        seen, node = [start], start
        while node in parent_of:
            node = parent_of[node]
            if node in seen:
                cycle = " -> ".join([*seen[seen.index(node):], node])
                raise ConfigError(f"hierarchy has a cycle: {cycle}")
            seen.append(node)
    return pairs


@dataclass(frozen=True)
class JointStructure:
    """The joints of a channel layout, in topological (depth-first) order.

    Attributes:
        names: joint names; parents come before their children.
        channels: the channel indices (columns of ``y``) of each joint.
        parents: index into ``names`` of each joint's parent (-1 for a root).
    """

    names: tuple[str, ...]
    channels: tuple[tuple[int, ...], ...]
    parents: tuple[int, ...]

    @property
    def n_joints(self) -> int:
        """J."""
        return len(self.names)

    def parent_name(self, joint: str) -> str | None:
        """The parent joint of ``joint`` (``None`` for a root)."""
        p = self.parents[self.names.index(joint)]
        return None if p < 0 else self.names[p]


def _joint_of(channel: str) -> str:
    return channel.split(".", 1)[0]


def joint_structure(y_names: SequenceABC[str], hierarchy: Hierarchy) -> JointStructure:
    """Group channels into joints and order them parents-first.

    Args:
        y_names: channel names; ``"bone.dof"`` belongs to joint ``bone``, a name
            without a dot is a joint of its own.
        hierarchy: a :attr:`~rgp_zoo.models.narx_skeleton.Config.hierarchy`.

    Returns:
        The joints in depth-first order from the roots (roots, and the children of
        each joint, in order of their first channel).

    Raises:
        IncompatibleDataError: a joint the named/explicit hierarchy does not know.
    """
    hierarchy = check_hierarchy(hierarchy)
    first_seen: dict[str, list[int]] = {}
    for i, name in enumerate(y_names):
        first_seen.setdefault(_joint_of(name), []).append(i)
    joints = list(first_seen)
    present = set(joints)
    if hierarchy == "flat":
        parent = {j: None for j in joints}
    elif hierarchy == "chain":
        parent = {j: (joints[k - 1] if k else None) for k, j in enumerate(joints)}
    else:
        table = dict(CMU_HIERARCHY) if hierarchy == "cmu" else dict(hierarchy)
        known = set(table) | set(table.values())
        unknown = [j for j in joints if j not in known]
        if unknown:
            what = "the CMU skeleton" if hierarchy == "cmu" else "the hierarchy pairs"
            example = y_names[first_seen[unknown[0]][0]]
            raise IncompatibleDataError(
                f"joint(s) {unknown} (from channel names like {example!r}) "
                f"are not in {what}; use hierarchy='chain' or 'flat' for data "
                "that is not CMU motion capture, or list (bone, parent) pairs"
            )
        parent = {}
        for j in joints:
            node = table.get(j)
            while node is not None and node not in present:
                node = table.get(node)
            parent[j] = node
    children: dict[str | None, list[str]] = {}
    for j in joints:  # channel order
        children.setdefault(parent[j], []).append(j)
    order: list[str] = []

    def visit(j: str) -> None:
        order.append(j)
        for c in children.get(j, ()):
            visit(c)

    for root in children.get(None, ()):
        visit(root)
    index = {j: k for k, j in enumerate(order)}
    return JointStructure(
        names=tuple(order),
        channels=tuple(tuple(first_seen[j]) for j in order),
        parents=tuple(-1 if parent[j] is None else index[parent[j]] for j in order),
    )
