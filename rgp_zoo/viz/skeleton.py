"""Stick-figure pictures of motion: single frames, frame strips and GIFs.

Positions come from :meth:`Skeleton.forward_kinematics` (ASF units, Y up). They
are drawn in metres with matplotlib's 3-D axes, Y mapped to the vertical axis, on
fixed axes — a cube of the same size for every frame and panel, following the
root horizontally, with world-fixed grid lines on a ground plane at the lowest
foot height (so travel is visible). All functions use the Agg backend through an
explicit ``Figure``/``FigureCanvasAgg``, so importing this module has no side effects.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from rgp_zoo.data.mocap.skeleton import Skeleton

__all__ = ["animate_gif", "draw_stick_figure", "frame_strip", "to_metres"]

_LEFT = ("l",)


def to_metres(positions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """ASF-unit positions ``(…, 3)`` → metres, axes reordered to (x, z, y) = plot."""
    p = np.asarray(positions, dtype=np.float64) * skeleton.cm_per_unit / 100.0
    return p[..., [0, 2, 1]]


def _segments(skeleton: Skeleton) -> list[tuple[int, int, str]]:
    par = skeleton.parent_index
    out = []
    for j, name in enumerate(skeleton.joint_names[1:], start=1):
        side = (
            "l"
            if name.startswith(_LEFT) and name != "lowerback" and name != "lowerneck"
            else ("r" if name.startswith("r") else "c")
        )
        out.append((int(par[j]), j, side))
    return out


_COLOURS = {"l": "tab:red", "r": "tab:blue", "c": "0.25"}


def _half_width(all_positions: SequenceABC[np.ndarray]) -> float:
    """Half the side (m) of a cube that holds every pose of every sequence."""
    ext = 0.0
    for p in all_positions:
        p = p.reshape(-1, p.shape[-2], 3)
        rel = p - p[:, :1, :]
        ext = max(
            ext,
            float(np.abs(rel[..., :2]).max()),
            float((p[..., 2].max(axis=1) - p[..., 2].min(axis=1)).max()) / 2,
        )
    return max(ext * 1.1, 0.5)


def _limits(
    all_positions: SequenceABC[np.ndarray],
    centre: np.ndarray | None = None,
    ground: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Cube of fixed size; horizontally around ``centre`` (default: everything)."""
    half = _half_width(all_positions)
    pts = np.concatenate([p.reshape(-1, 3) for p in all_positions], axis=0)
    if centre is None:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        half = max(half, float((hi - lo)[:2].max()) / 2 * 1.05)
        centre = (lo + hi) / 2
    g = float(pts[:, 2].min()) if ground is None else ground
    lo3 = np.array([centre[0] - half, centre[1] - half, g])
    hi3 = np.array([centre[0] + half, centre[1] + half, g + 2 * half])
    return lo3, hi3


def draw_stick_figure(
    ax: object,
    positions: np.ndarray,
    skeleton: Skeleton,
    *,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    ground: float | None = None,
    title: str | None = None,
    colour: str | None = None,
) -> None:
    """Draw one pose on a 3-D axes.

    Args:
        ax: a matplotlib ``Axes3D``.
        positions: ``(J, 3)`` in metres, plot axes (see :func:`to_metres`).
        skeleton: gives the bone tree.
        limits: ``(lo (3,), hi (3,))`` fixed axes; default: this pose's box.
        ground: height (m) of the ground plane; default: the pose's lowest point.
        title: panel title.
        colour: one colour for all bones (default: left red, right blue).

    """
    lo, hi = _limits([positions]) if limits is None else limits
    g = float(positions[:, 2].min()) if ground is None else ground
    xx, yy = np.meshgrid([lo[0], hi[0]], [lo[1], hi[1]])
    ax.plot_surface(xx, yy, np.full_like(xx, g), color="0.85", alpha=0.5, shade=False)
    # world-fixed grid lines every 0.5 m show travel when the view follows the body
    for v in np.arange(np.ceil(lo[0] / 0.5) * 0.5, hi[0], 0.5):
        ax.plot([v, v], [lo[1], hi[1]], [g, g], color="0.6", lw=0.5)
    for v in np.arange(np.ceil(lo[1] / 0.5) * 0.5, hi[1], 0.5):
        ax.plot([lo[0], hi[0]], [v, v], [g, g], color="0.6", lw=0.5)
    for a, b, side in _segments(skeleton):
        seg = positions[[a, b]]
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=colour or _COLOURS[side], lw=2)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=10, azim=-60)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    if title:
        ax.set_title(title, fontsize=8)


def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def frame_strip(
    path: str | Path,
    skeleton: Skeleton,
    truth: np.ndarray,
    prediction: np.ndarray | None = None,
    *,
    n_frames: int = 8,
    frame_rate: float | None = None,
    labels: tuple[str, str] = ("ground truth", "prediction"),
    frames: SequenceABC[int] | None = None,
    notes: tuple[SequenceABC[str] | None, ...] | None = None,
    note_colours: dict[str, str] | None = None,
) -> Path:
    """Write a PNG strip of frames: truth on top, prediction below.

    Each row has its label as a header line above it; each panel is titled with
    its time and, if given, its note (e.g. the motion phase of that frame).

    Args:
        path: output PNG.
        skeleton: the skeleton.
        truth: ``(T, J, 3)`` FK positions (ASF units).
        prediction: ``(T', J, 3)`` or ``None`` (then one row).
        n_frames: panels per row, evenly spaced (ignored when ``frames`` is given).
        frame_rate: Hz, to label panels with time; else frame index.
        labels: row labels.
        frames: the frame indices to draw (the same in every row).
        notes: per row, one string per frame of that row (``(T,)``) shown under
            the panel's time, or ``None`` for none.
        note_colours: note → text colour of the panel title (default black).

    Returns:
        ``path``.

    """
    rows = [to_metres(truth, skeleton)]
    if prediction is not None:
        rows.append(to_metres(prediction, skeleton))
    ground = float(min(r[..., 2].min() for r in rows))
    n_t = min(r.shape[0] for r in rows)
    if frames is None:
        idx = np.linspace(0, n_t - 1, n_frames).round().astype(int)
    else:
        idx = np.asarray(frames, dtype=int)
        if idx.ndim != 1 or idx.size == 0 or idx.min() < 0 or idx.max() >= n_t:
            raise ValueError(
                f"frames must be indices in [0, {n_t}), got {list(np.atleast_1d(idx))}"
            )
    n_cols = len(idx)
    notes = tuple(notes) if notes is not None else (None,) * len(rows)
    colours = note_colours or {}
    fig = _figure(1.6 * n_cols, 2.6 * len(rows))
    sub = fig.subfigures(len(rows), 1, squeeze=False)[:, 0]
    for r, (pos, label) in enumerate(zip(rows, labels, strict=False)):
        sub[r].suptitle(
            label, x=0.005, y=0.99, ha="left", va="top", fontsize=10, weight="bold"
        )
        note = notes[r] if r < len(notes) else None
        for c, t in enumerate(idx):
            ax = sub[r].add_subplot(1, n_cols, c + 1, projection="3d")
            when = f"{t / frame_rate:.2f} s" if frame_rate else f"frame {t}"
            lims = _limits(rows, centre=pos[t, 0], ground=ground)
            text = f"{when}\n{note[t]}" if note is not None else when
            draw_stick_figure(
                ax, pos[t], skeleton, limits=lims, ground=ground, title=text
            )
            if note is not None and note[t] in colours:
                ax.title.set_color(colours[note[t]])
        sub[r].subplots_adjust(left=0, right=1, bottom=0, top=0.82, wspace=0)
    path = Path(path)
    fig.savefig(path)
    return path


def animate_gif(
    path: str | Path,
    skeleton: Skeleton,
    positions: np.ndarray,
    *,
    fps: float = 30.0,
    prediction: np.ndarray | None = None,
    title: str | None = None,
    notes: SequenceABC[str] | None = None,
) -> Path:
    """Write an animated GIF (Pillow writer), optionally truth beside prediction.

    Args:
        path: output ``.gif``.
        skeleton: the skeleton.
        positions: ``(T, J, 3)`` FK positions (ASF units).
        fps: frames per second of the GIF (use the motion's frame rate).
        prediction: ``(T, J, 3)`` drawn in a second panel.
        title: figure title.
        notes: one string per frame (``(T,)``), shown under the time (e.g. the
            motion phase).

    Returns:
        ``path``.

    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    panels = [to_metres(positions, skeleton)]
    if prediction is not None:
        panels.append(to_metres(prediction, skeleton))
    ground = float(min(p[..., 2].min() for p in panels))
    fig = _figure(3.2 * len(panels), 3.4)
    axes = [
        fig.add_subplot(1, len(panels), i + 1, projection="3d")
        for i in range(len(panels))
    ]
    names = ("ground truth", "prediction")
    n_t = min(p.shape[0] for p in panels)

    def update(t: int) -> list:
        for ax, pos, name in zip(axes, panels, names, strict=False):
            ax.cla()
            label = name if len(panels) > 1 else (title or "")
            lims = _limits(panels, centre=pos[t, 0], ground=ground)
            draw_stick_figure(
                ax,
                pos[t],
                skeleton,
                limits=lims,
                ground=ground,
                title=f"{label} {t / fps:.2f} s"
                + (f"\n{notes[t]}" if notes is not None else ""),
            )
        return []

    anim = FuncAnimation(fig, update, frames=n_t, blit=False)
    path = Path(path)
    anim.save(path, writer=PillowWriter(fps=fps))
    return path
