"""The skeleton type of ASF files: :class:`Skeleton`, :class:`Root`, :class:`Bone`.

A skeleton is the rest pose an ASF file describes (read by
:func:`~rgp_zoo.data.mocap.asf.parse_asf`, written by
:func:`~rgp_zoo.data.mocap.asf_writer.format_asf`). It fixes the channel layout of
an AMC frame: the root's six channels in ``order`` followed, for each bone with
degrees of freedom, by its ``dof`` values in the order of its ``dof`` line. Two
bone orders matter for CMU data (see :mod:`rgp_zoo.data.mocap.channels`): the AMC
files' own order and the depth-first walk of the hierarchy used by
``cmu35WalkJog.mat`` and the reference thesis.

``limits`` are kept as information only: real CMU data violates them (wrists,
thumbs, toes), so nothing is ever clamped. Building a skeleton walks the hierarchy
once, O(J), without recursion (a chain of thousands of bones is fine).
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field

import numpy as np

from rgp_zoo.data.mocap.kinematics import forward_kinematics

__all__ = ["ROOT_TOKENS", "Bone", "Root", "Skeleton"]

#: the root's channel tokens in their default AMC order
ROOT_TOKENS = ("TX", "TY", "TZ", "RX", "RY", "RZ")


@dataclass(frozen=True)
class Root:
    """The root segment.

    Attributes:
        order: channel order of the root's AMC values, e.g. ``("TX", …, "RZ")``.
        axis: Euler order of ``orientation`` (and of the root's rotation channels'
            composition is given by ``order``), e.g. ``"XYZ"``.
        position: ``(3,)`` rest position in ASF length units.
        orientation: ``(3,)`` rest orientation angles in ASF angle units.

    """

    order: tuple[str, ...] = ROOT_TOKENS
    axis: str = "XYZ"
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def dof(self) -> tuple[str, ...]:
        """The root's channel names in lower case (``"tx"``, …), in AMC order."""
        return tuple(t.lower() for t in self.order)


@dataclass(frozen=True)
class Bone:
    """One bone of the rest pose.

    Attributes:
        id: the ASF id.
        name: unique bone name.
        direction: ``(3,)`` unit direction in world coordinates (rest pose).
        length: length in ASF length units.
        axis: ``(3,)`` local-frame angles in ASF angle units.
        axis_order: Euler order of ``axis``, e.g. ``"XYZ"``.
        dof: degrees of freedom in AMC value order (``"rx"``, ``"ry"``, ``"rz"``,
            ``"tx"``, ``"ty"``, ``"tz"``, ``"l"``); empty for fixed bones.
        limits: one ``(low, high)`` per dof, as written (never enforced).

    """

    id: int
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str = "XYZ"
    dof: tuple[str, ...] = ()
    limits: tuple[tuple[float, float], ...] = ()

    @property
    def offset(self) -> np.ndarray:
        """``direction × length``, ``(3,)`` in ASF length units."""
        return np.asarray(self.direction, dtype=np.float64) * self.length


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A parsed ASF skeleton.

    Attributes:
        name: the ``:name`` field.
        units: ``{"mass": float, "length": float, "angle": "deg" | "rad"}``.
        root: the root segment.
        bones: the bones in file order.
        hierarchy: ``parent -> children`` in file order (``"root"`` is a parent).
        version: the ``:version`` field.
        documentation: the ``:documentation`` lines.

    """

    name: str
    units: dict
    root: Root
    bones: tuple[Bone, ...]
    hierarchy: dict[str, tuple[str, ...]]
    version: str = "1.10"
    documentation: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        by_name = {b.name: b for b in self.bones}
        object.__setattr__(self, "_by_name", by_name)
        # depth-first, children in file order; iterative so that a deep chain of
        # bones cannot exhaust Python's recursion limit
        order: list[str] = []
        seen: set[str] = set()
        stack = ["root"]
        while stack:
            name = stack.pop()
            if name in seen:
                raise ValueError(
                    f"skeleton {self.name!r}: bone {name!r} is reached twice from the "
                    "root; the hierarchy must be a tree"
                )
            seen.add(name)
            order.append(name)
            stack.extend(reversed(self.hierarchy.get(name, ())))
        object.__setattr__(self, "_depth_first", tuple(order))

    # -- lookup -------------------------------------------------------------------
    def bone(self, name: str) -> Bone:
        """Return the bone called ``name``; ``KeyError`` lists the valid names."""
        try:
            return self._by_name[name]  # type: ignore[attr-defined]
        except KeyError:
            raise KeyError(
                f"no bone {name!r} in skeleton {self.name!r}; bones: "
                f"{', '.join(self._by_name)}"  # type: ignore[attr-defined]
            ) from None

    def dof(self, name: str) -> tuple[str, ...]:
        """Channel names of bone ``name`` (``"root"`` included) in AMC value order."""
        return self.root.dof if name == "root" else self.bone(name).dof

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``"root"`` then every bone, depth-first: the J axis of FK positions."""
        return self._depth_first  # type: ignore[attr-defined]

    @property
    def parents(self) -> dict[str, str]:
        """``child -> parent`` for every bone."""
        return {c: p for p, cs in self.hierarchy.items() for c in cs}

    @property
    def parent_index(self) -> np.ndarray:
        """``(J,)`` index into :attr:`joint_names` of each joint's parent (-1 root)."""
        idx = {n: i for i, n in enumerate(self.joint_names)}
        par = self.parents
        return np.array([-1] + [idx[par[n]] for n in self.joint_names[1:]])

    @property
    def depth_first_bones(self) -> tuple[str, ...]:
        """Bones with channels (root first), depth-first: the thesis's channel order."""
        return tuple(n for n in self.joint_names if self.dof(n))

    def channel_layout(
        self, bone_order: SequenceABC[str] | None = None
    ) -> tuple[tuple[str, str], ...]:
        """``(bone, dof)`` per channel for ``bone_order`` (default depth-first)."""
        order = self.depth_first_bones if bone_order is None else tuple(bone_order)
        return tuple((b, d) for b in order for d in self.dof(b))

    def channel_names(
        self, bone_order: SequenceABC[str] | None = None
    ) -> tuple[str, ...]:
        """``"bone.dof"`` per channel, e.g. ``"root.tx"``, ``"lfemur.rx"``."""
        return tuple(f"{b}.{d}" for b, d in self.channel_layout(bone_order))

    @property
    def n_channels(self) -> int:
        """Number of values in one AMC frame (62 for CMU)."""
        return len(self.channel_layout())

    @property
    def cm_per_unit(self) -> float:
        """Centimetres per ASF length unit: ``(1 / length) × 2.54`` (CMU FAQ)."""
        return 2.54 / float(self.units["length"])

    def forward_kinematics(
        self,
        values: np.ndarray,
        *,
        bone_order: SequenceABC[str] | None = None,
        degrees: bool = True,
    ) -> np.ndarray:
        """Compute joint positions (see :func:`kinematics.forward_kinematics`).

        Args:
            values: ``(T, C)`` or ``(C,)`` channel values, in ``bone_order``
                (default: depth-first skeleton order); translations in ASF length
                units, angles in degrees (radians with ``degrees=False``).
            bone_order: the bone order of the columns of ``values``.
            degrees: whether the angle channels are in degrees.

        Returns:
            ``(T, J, 3)`` (or ``(J, 3)``) world positions in ASF length units, J in
            :attr:`joint_names` order (the root, then each bone's distal end).

        """
        return forward_kinematics(self, values, bone_order=bone_order, degrees=degrees)

    def __repr__(self) -> str:
        return (
            f"Skeleton(name={self.name!r}, bones={len(self.bones)}, "
            f"channels={self.n_channels})"
        )
