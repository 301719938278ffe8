r"""Forward kinematics in the Acclaim ASF/AMC convention.

For bone ``j`` with parent ``p``, axis angles ``a_j`` (Euler order ``o_j``) and dof
angles ``θ_j`` (column vectors, rotations applied first-listed first):

.. math::

    C_j = R_{o_j[2]} R_{o_j[1]} R_{o_j[0]}(a_j),\qquad
    M_j = R_z(θ_z) R_y(θ_y) R_x(θ_x)\ \text{(only the bone's dofs)},

    G_j = G_p\, C_j M_j C_j^{-1},\qquad
    x_j = x_p + G_j\, (\text{direction}_j · \text{length}_j).

The root has ``G_root = C_root M_root C_root^{-1}`` (``C_root`` from its
``orientation``/``axis``; ``M_root`` composed in the order of the rotation channels
in ``order``) and ``x_root = position + (tx, ty, tz)``. ``x_j`` is the distal end
of bone ``j``. World Y is up (CMU). Cost: O(T·J) 3×3 products, vectorised over T.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from typing import Any, Protocol

import numpy as np

__all__ = ["SkeletonLike", "bone_lengths", "euler_matrices", "forward_kinematics"]


class SkeletonLike(Protocol):
    """What forward kinematics reads of a skeleton.

    :class:`rgp_zoo.data.mocap.skeleton.Skeleton` is one (its
    :meth:`~rgp_zoo.data.mocap.skeleton.Skeleton.forward_kinematics` calls
    :func:`forward_kinematics`, so this module does not import it back).
    """

    name: str
    units: dict[str, Any]
    #: the root segment: ``orientation``, ``axis``, ``dof``, ``position``
    root: Any

    @property
    def joint_names(self) -> tuple[str, ...]:  # noqa: D102
        ...

    @property
    def parents(self) -> dict[str, str]:  # noqa: D102
        ...

    @property
    def parent_index(self) -> np.ndarray:  # noqa: D102
        ...

    def bone(self, name: str) -> Any:
        """The bone ``name``: ``axis``, ``axis_order``, ``dof``, ``offset``."""
        ...

    def channel_layout(  # noqa: D102
        self, bone_order: SequenceABC[str] | None = None
    ) -> tuple[tuple[str, str], ...]: ...


_AXIS = {"x": 0, "y": 1, "z": 2}


def _axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(T, 3, 3)`` about ``axis`` by ``angle (T,)`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    if axis == "x":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_matrices(angles: np.ndarray, order: str) -> np.ndarray:
    """Compose axis rotations, the first letter of ``order`` applied first.

    Args:
        angles: ``(T, k)`` radians, column ``i`` about axis ``order[i]``.
        order: e.g. ``"xyz"`` (case-insensitive), ``k`` letters.

    Returns:
        ``(T, 3, 3)``: ``R_{order[k-1]} … R_{order[0]}``.

    """
    angles = np.asarray(angles, dtype=np.float64)
    out = np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    for i, ax in enumerate(order.lower()):
        out = _axis_rotation(ax, angles[:, i]) @ out
    return out


def forward_kinematics(
    skeleton: SkeletonLike,
    values: np.ndarray,
    *,
    bone_order: SequenceABC[str] | None = None,
    degrees: bool = True,
) -> np.ndarray:
    """World positions of the root and every bone's distal end.

    Args:
        skeleton: the ASF skeleton.
        values: ``(T, C)`` or ``(C,)`` channel values in ``bone_order`` (default:
            depth-first skeleton order); translations in ASF length units.
        bone_order: bone order of the columns (e.g. ``CMU_AMC_BONE_ORDER``).
        degrees: angle channels in degrees (AMC ``:DEGREES``) or radians.

    Returns:
        ``(T, J, 3)`` (or ``(J, 3)``) in ASF length units, J in
        ``skeleton.joint_names`` order.

    Raises:
        ValueError: ``values`` has the wrong number of channels.

    """
    vals = np.asarray(values, dtype=np.float64)
    single = vals.ndim == 1
    vals = np.atleast_2d(vals)
    layout = skeleton.channel_layout(bone_order)
    if vals.ndim != 2 or vals.shape[1] != len(layout):
        raise ValueError(
            f"values must be (T, {len(layout)}) for skeleton {skeleton.name!r}, got "
            f"shape {np.shape(values)}"
        )
    n_t = vals.shape[0]
    col = {bd: i for i, bd in enumerate(layout)}
    ang = np.deg2rad if degrees else (lambda a: a)
    axis_ang = (
        np.deg2rad if skeleton.units.get("angle", "deg") == "deg" else (lambda a: a)
    )

    def local(name: str, dof: tuple[str, ...], c: np.ndarray) -> np.ndarray:
        rot = [d for d in dof if d in ("rx", "ry", "rz")]
        if not rot:
            return np.broadcast_to(np.eye(3), (n_t, 3, 3))
        m = euler_matrices(
            ang(vals[:, [col[(name, d)] for d in rot]]), "".join(d[1] for d in rot)
        )
        return c @ m @ c.T

    root = skeleton.root
    c_root = euler_matrices(axis_ang(root.orientation[None, :]), root.axis)[0]
    g = {"root": local("root", root.dof, c_root)}
    pos = np.broadcast_to(root.position, (n_t, 3)).copy()
    for i, d in enumerate(("tx", "ty", "tz")):
        if ("root", d) in col:
            pos[:, i] += vals[:, col[("root", d)]]
    x = {"root": pos}
    parents = skeleton.parents
    for name in skeleton.joint_names[1:]:
        bone = skeleton.bone(name)
        c = euler_matrices(axis_ang(np.asarray(bone.axis)[None, :]), bone.axis_order)[0]
        g[name] = g[parents[name]] @ local(name, bone.dof, c)
        x[name] = x[parents[name]] + g[name] @ bone.offset
    out = np.stack([x[n] for n in skeleton.joint_names], axis=1)
    return out[0] if single else out


def bone_lengths(skeleton: SkeletonLike, positions: np.ndarray) -> np.ndarray:
    """Distances ``(T, J-1)`` between each bone's end and its parent's (ASF units)."""
    p = np.asarray(positions)
    par = skeleton.parent_index[1:]
    return np.linalg.norm(p[..., 1:, :] - p[..., par, :], axis=-1)
