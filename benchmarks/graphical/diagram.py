"""The drawing conventions every graphical model shares: :class:`Diagram`.

Observed variables are shaded circles, latent variables white circles, parameters
(point estimates: inducing inputs Z, kernel hyperparameters θ, noise variances σ²)
small black dots, deterministic quantities (windows, concatenations) white
diamonds, and GP functions rounded squares. A solid arrow is a random dependence
(the child is drawn given the parent), a dotted grey arrow a deterministic one (the
child is a fixed function of the parent), a dashed red arrow the amortised guide
(inference, not generation). Rectangles are plates (repetition over time steps /
windows / subsequences) and the sparse-GP layers (the sites under one scope prefix,
e.g. ``f/``). :meth:`Diagram.finish` draws these conventions in each legend.

Coordinates are fixed data units (:data:`X_UNITS` wide, equal aspect): nothing
depends on the machine, so the same drawing gives the same pixels.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import (
    Circle,
    FancyArrowPatch,
    FancyBboxPatch,
    Patch,
    Polygon,
    Rectangle,
)

DPI = 110
FIGSIZE = (10.0, 6.2)  # inches: 1100 x 682 px at DPI
#: the diagram's axes in figure fractions; the legend sits to its right
AXES = (0.005, 0.01, 0.74, 0.80)
X_UNITS = 15.0  # diagram width in data units; height follows (equal aspect)

OBS_FILL = "#bdbdbd"
GP_FILL = "#dbe8f6"
GUIDE = "#c0392b"
DET = "#6e6e6e"
PARENT = "#1f5fbf"  # an edge present in some variants only
ROOT = "#2a8a3a"  # a second optional edge kind
R = 0.42  # node radius


class Diagram:
    """One figure: title, caption lines, a diagram in data units, a legend."""

    def __init__(self, title: str, caption: list[str]) -> None:
        self.fig = plt.figure(figsize=FIGSIZE, dpi=DPI)
        self.ax = self.fig.add_axes(AXES)
        w_in = AXES[2] * FIGSIZE[0]
        h_in = AXES[3] * FIGSIZE[1]
        self.height = X_UNITS * h_in / w_in
        self.ax.set_xlim(0, X_UNITS)
        self.ax.set_ylim(0, self.height)
        self.ax.set_aspect("equal")
        self.ax.axis("off")
        self.fig.text(0.5, 0.965, title, ha="center", va="center", fontsize=14,
                      weight="bold")
        for i, line in enumerate(caption):
            self.fig.text(0.5, 0.915 - 0.042 * i, line, ha="center", va="center",
                          fontsize=11 if i == 0 else 9.5)
        self.nodes: dict[str, object] = {}
        self.extra_legend: list[tuple[object, str]] = []

    # -- nodes ------------------------------------------------------------------
    def _label(self, x: float, y: float, text: str, size: float = 11) -> None:
        self.ax.text(x, y, text, ha="center", va="center", fontsize=size, zorder=5)

    def note(self, x: float, y: float, text: str, size: float = 7.5,
             color: str = "#444444", **kw) -> None:
        """Small text: a site name, a shape, a remark."""
        kw.setdefault("ha", "center")
        kw.setdefault("va", "center")
        self.ax.text(x, y, text, fontsize=size, color=color, zorder=5, **kw)

    def var(self, key: str, x: float, y: float, label: str, *, observed: bool,
            r: float = R, size: float = 11) -> None:
        """A random variable: shaded if observed, white if latent."""
        c = Circle((x, y), r, facecolor=OBS_FILL if observed else "white",
                   edgecolor="black", lw=1.2, zorder=3)
        self.ax.add_patch(c)
        self._label(x, y, label, size)
        self.nodes[key] = c

    def param(self, key: str, x: float, y: float, label: str, *,
              side: str = "right") -> None:
        """A parameter (point estimate): a small black dot with its label."""
        c = Circle((x, y), 0.09, facecolor="black", edgecolor="black", zorder=3)
        self.ax.add_patch(c)
        dx = {"right": 0.18, "left": -0.18}.get(side, 0.0)
        dy = {"above": 0.3, "below": -0.3}.get(side, 0.0)
        ha = {"right": "left", "left": "right"}.get(side, "center")
        self.ax.text(x + dx, y + dy, label, ha=ha, va="center", fontsize=9.5,
                     zorder=5)
        self.nodes[key] = c

    def det(self, key: str, x: float, y: float, label: str, *, r: float = 0.55,
            size: float = 11) -> None:
        """A deterministic quantity (window, concatenation): a white diamond."""
        p = Polygon([(x - r, y), (x, y + r), (x + r, y), (x, y - r)], closed=True,
                    facecolor="white", edgecolor="black", lw=1.2, zorder=3)
        self.ax.add_patch(p)
        self._label(x, y, label, size)
        self.nodes[key] = p

    def gp(self, key: str, x: float, y: float, label: str, *, w: float = 1.0,
           h: float = 1.0, size: float = 13) -> None:
        """A GP function: a rounded square."""
        b = FancyBboxPatch((x - w / 2, y - h / 2), w, h,
                           boxstyle="round,pad=0.02,rounding_size=0.15",
                           facecolor=GP_FILL, edgecolor="black", lw=1.4, zorder=3)
        self.ax.add_patch(b)
        self._label(x, y, label, size)
        self.nodes[key] = b

    def box(self, key: str, x: float, y: float, w: float, h: float, label: str,
            *, dashed: bool = False, size: float = 9, color: str = "black") -> None:
        """A labelled rounded box (a network, a group of windowed variables)."""
        b = FancyBboxPatch((x - w / 2, y - h / 2), w, h,
                           boxstyle="round,pad=0.02,rounding_size=0.2",
                           facecolor="white", edgecolor=color, lw=1.1,
                           ls="--" if dashed else "-", zorder=2)
        self.ax.add_patch(b)
        if label:
            self._label(x, y, label, size)
        self.nodes[key] = b

    def window(self, key: str, x: float, y_top: float, labels: list[str],
               name: str, *, observed: bool, step: float = 1.0,
               name_side: str = "above") -> None:
        """A lag window: a column of variables inside a rounded group box."""
        n = len(labels)
        h = (n - 1) * step + 2 * R + 0.3
        y_mid = y_top - (n - 1) * step / 2
        self.box(key, x, y_mid, 2 * R + 0.35, h, "", color="#555555")
        for i, lab in enumerate(labels):
            yy = y_top - i * step
            if lab == "⋮":
                self._label(x, yy, "⋮", 13)
            else:
                self.var(f"{key}_{i}", x, yy, lab, observed=observed,
                         size=9.5 if len(lab) < 11 else 7)
        if name_side == "left":
            self.note(x - R - 0.3, y_mid, name, size=10.5, color="black", ha="right")
        else:
            self.note(x, y_top + R + 0.42, name, size=10.5, color="black")

    def hwindow(self, key: str, x_right: float, y: float, labels: list[str],
                name: str, *, observed: bool, step: float = 1.0) -> None:
        """A lag window drawn along time: the most recent variable on the right."""
        n = len(labels)
        w = (n - 1) * step + 2 * R + 0.3
        x_mid = x_right - (n - 1) * step / 2
        self.box(key, x_mid, y, w, 2 * R + 0.3, "", color="#555555")
        for i, lab in enumerate(labels):
            xx = x_right - i * step
            if lab == "⋯":
                self._label(xx, y, "⋯", 13)
            else:
                self.var(f"{key}_{i}", xx, y, lab, observed=observed,
                         size=9.5 if len(lab) < 11 else 7)
        self.note(x_mid, y + R + 0.38, name, size=10.5, color="black")

    def plate(self, x0: float, y0: float, x1: float, y1: float, label: str, *,
              color: str = "#333333", fill: str | None = None,
              corner: str = "lower right") -> None:
        """A plate / layer box with its label in one corner."""
        self.ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0,
                                    facecolor=fill or "none", edgecolor=color,
                                    lw=1.0, zorder=0.5 if fill else 1))
        xx = x1 - 0.12 if "right" in corner else x0 + 0.12
        yy = y0 + 0.22 if "lower" in corner else y1 - 0.22
        self.note(xx, yy, label, size=8, color=color,
                  ha="right" if "right" in corner else "left")

    # -- edges ------------------------------------------------------------------
    def edge(self, a: str, b: str, kind: str = "random", *, rad: float = 0.0,
             color: str | None = None, label: str | None = None,
             label_pos: float = 0.5, label_offset: tuple[float, float] = (0, 0.22),
             label_color: str | None = None) -> None:
        """An arrow from node a to node b; kind: random, det or guide."""
        style = {"random": ("-", "black", 1.3), "det": (":", DET, 1.6),
                 "guide": ("--", GUIDE, 1.4)}[kind]
        ls, col, lw = style
        col = color or col
        pa, pb = self.nodes[a], self.nodes[b]
        arrow = FancyArrowPatch(
            posA=centre(pa), posB=centre(pb), patchA=pa, patchB=pb,
            arrowstyle="-|>", mutation_scale=13, shrinkA=1.5, shrinkB=1.5,
            connectionstyle=f"arc3,rad={rad}", linestyle=ls, color=col, lw=lw,
            zorder=2.5,
        )
        self.ax.add_patch(arrow)
        if label:
            (xa, ya), (xb, yb) = centre(pa), centre(pb)
            xm = xa + (xb - xa) * label_pos + label_offset[0]
            ym = ya + (yb - ya) * label_pos + label_offset[1]
            self.note(xm, ym, label, size=8, color=label_color or col)

    # -- legend -----------------------------------------------------------------
    def finish(self, extra: list[tuple[object, str]] | None = None,
               guide: bool = True, det: bool = True) -> Figure:
        """Draw the legend (the conventions plus this figure's extras)."""
        ms = 13
        items = [
            (Line2D([], [], ls="none", marker="o", ms=ms, mfc=OBS_FILL, mec="black"),
             "observed variable"),
            (Line2D([], [], ls="none", marker="o", ms=ms, mfc="white", mec="black"),
             "latent variable"),
            (Line2D([], [], ls="none", marker="o", ms=4.5, mfc="black", mec="black"),
             "parameter (point estimate)"),
        ]
        if det:
            items.append((Line2D([], [], ls="none", marker="D", ms=ms - 3,
                                 mfc="white", mec="black"),
                          "deterministic (window,\nconcatenation)"))
        items += [
            (Line2D([], [], ls="none", marker="s", ms=ms + 1, mfc=GP_FILL,
                    mec="black"), "GP function (sparse GP)"),
            (Line2D([], [], color="black", lw=1.4), "random dependence"),
        ]
        if det:
            items.append((Line2D([], [], color=DET, lw=1.8, ls=":"),
                          "deterministic dependence"))
        if guide:
            items.append((Line2D([], [], color=GUIDE, lw=1.5, ls="--"),
                          "amortised guide q\n(inference, not generation)"))
        items.append((Patch(facecolor="none", edgecolor="#333333"),
                      "plate / sparse-GP layer"))
        items += extra or []
        handles, labels = zip(*items, strict=True)
        self.fig.legend(handles, labels, loc="upper left",
                        bbox_to_anchor=(0.752, 0.815), fontsize=8.5, frameon=True,
                        handlelength=2.2, borderpad=0.7, labelspacing=0.9,
                        title="legend", title_fontsize=9)
        return self.fig


def centre(patch) -> tuple[float, float]:
    if isinstance(patch, Circle):
        return patch.center
    if isinstance(patch, Polygon):
        xy = patch.get_xy()[:-1]
        return (float(xy[:, 0].mean()), float(xy[:, 1].mean()))
    return (patch.get_x() + patch.get_width() / 2,
            patch.get_y() + patch.get_height() / 2)


def sparse_gp_node(d: Diagram, name: str, x: float, y: float, *, site: str,
               gp_key: str) -> None:
    """Inducing outputs u (latent, guide q(u)) and Z, θ above a GP box at (x, y)."""
    d.var(f"{name}_u", x, y, f"$u_{{{name}}}$", observed=False, r=0.4)
    d.param(f"{name}_Z", x - 1.15, y + 0.55, f"$Z_{{{name}}}$", side="left")
    d.param(f"{name}_th", x - 1.15, y - 0.45, rf"$\theta_{{{name}}}$", side="left")
    d.param(f"{name}_q", x + 1.1, y + 0.55, "q_loc, q_scale", side="right")
    d.edge(f"{name}_Z", f"{name}_u")
    d.edge(f"{name}_th", f"{name}_u")
    d.edge(f"{name}_q", f"{name}_u", "guide")
    d.edge(f"{name}_u", gp_key)
    d.note(x + 1.05, y - 0.45, f"site {site}u", ha="left")
