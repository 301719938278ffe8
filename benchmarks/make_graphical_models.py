"""Draw the graphical model of each architecture: docs/assets/graph_<name>.png.

Usage: python benchmarks/make_graphical_models.py [OUT_DIR]   (default docs/assets)

Matplotlib only (no graphviz, no daft). One function per figure, each returning the
``Figure`` it drew (``FIGURES`` maps the file stem to it); :func:`main` saves them
all. The drawing is deterministic (fixed coordinates, no timestamps in the PNG
metadata), so a re-run rewrites the same bytes.

Conventions, shared by every figure and drawn in each legend: observed variables are
shaded circles, latent variables white circles, parameters (point estimates:
inducing inputs Z, kernel hyperparameters θ, noise variances σ²) small black dots,
deterministic quantities (windows, concatenations) white diamonds, and GP functions
rounded squares. A solid arrow is a random dependence (the child is drawn given
the parent), a dotted grey arrow a deterministic one (the child is a fixed function
of the parent), a dashed red arrow the amortised guide (inference, not generation).
Rectangles are plates (repetition over time steps / windows / subsequences) and the
sparse-GP layers (the sites under one scope prefix, e.g. ``f/``).

The symbols and site names are those of the module docstrings of
:mod:`rgp_zoo.models.gp_narx`, :mod:`~rgp_zoo.models.narx_skeleton`,
:mod:`~rgp_zoo.models.latent_rgp`, :mod:`~rgp_zoo.models.recognition`,
:mod:`~rgp_zoo.models.mixed` and :mod:`~rgp_zoo.models.gp_ssm`.
"""

from __future__ import annotations

import io
import sys
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import (  # noqa: E402
    Circle,
    FancyArrowPatch,
    FancyBboxPatch,
    Patch,
    Polygon,
    Rectangle,
)

REPO = Path(__file__).resolve().parents[1]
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
            posA=_centre(pa), posB=_centre(pb), patchA=pa, patchB=pb,
            arrowstyle="-|>", mutation_scale=13, shrinkA=1.5, shrinkB=1.5,
            connectionstyle=f"arc3,rad={rad}", linestyle=ls, color=col, lw=lw,
            zorder=2.5,
        )
        self.ax.add_patch(arrow)
        if label:
            (xa, ya), (xb, yb) = _centre(pa), _centre(pb)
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


def _centre(patch) -> tuple[float, float]:
    if isinstance(patch, Circle):
        return patch.center
    if isinstance(patch, Polygon):
        xy = patch.get_xy()[:-1]
        return (float(xy[:, 0].mean()), float(xy[:, 1].mean()))
    return (patch.get_x() + patch.get_width() / 2,
            patch.get_y() + patch.get_height() / 2)


def _sparse_gp(d: Diagram, name: str, x: float, y: float, *, site: str,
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


# ---------------------------------------------------------------------------
# the figures
# ---------------------------------------------------------------------------


def gp_narx() -> Figure:
    """GP-NARX: lagged outputs and controls → x_t → f → y_t."""
    d = Diagram(
        "GP-NARX (gp_narx): the fully observed recurrent GP",
        [r"$x_t = [\bar y_{t-1}, \bar u_t],\quad f_p \sim \mathcal{GP}(0, k_p),\quad"
         r" y_{t,p} = f_p(x_t) + \varepsilon_{t,p},\quad"
         r" \varepsilon_{t,p} \sim \mathcal{N}(0, \sigma_p^2)$",
         r"$\bar y_{t-1} = [y_{t-1}, \dots, y_{t-L_y}]$,  "
         r"$\bar u_t = [u_t, \dots, u_{t-L_u+1}]$;  one sparse GP per output"
         r" $p = 1\dots P$, shared $Z$;  minibatch of $B$ windows scaled by $N/B$"],
    )
    H = d.height
    d.plate(0.35, 0.3, 11.6, 6.75, "windows t = 1 … N")
    d.window("ybar", 2.0, 5.9, ["$y_{t-1}$", "⋮", "$y_{t-L_y}$"],
             r"$\bar y_{t-1}$", observed=True, step=0.85, name_side="left")
    d.window("ubar", 2.0, 2.75, ["$u_t$", "⋮", "$u_{t-L_u+1}$"],
             r"$\bar u_t$", observed=True, step=0.85, name_side="left")
    d.det("x", 4.3, 3.55, "$x_t$")
    d.note(4.3, 2.7, r"$(L_y D_y + L_u D_u)$", size=8)
    d.edge("ybar", "x", "det")
    d.edge("ubar", "x", "det")
    d.gp("f", 6.9, 3.55, "$f$")
    d.edge("x", "f")
    d.var("y", 9.3, 3.55, "$y_t$", observed=True)
    d.edge("f", "y")
    d.note(8.1, 3.2, r"$f(x_t)$", size=8.5, color="black")
    d.param("noise", 9.3, 5.4, r"$\sigma^2$ (noise, $P$)", side="above")
    d.edge("noise", "y")
    d.note(9.3, 2.5, "site y (B, P)\nor factor ell", size=7.5)
    # the sparse-GP layer: Z, θ, u above f
    d.plate(4.2, 7.05, 11.6, H - 0.1, "sparse GP layer, sites f/… (M inducing points)",
            corner="upper left", fill="#f4f8fc")
    _sparse_gp(d, "f", 6.9, 8.2, site="f/", gp_key="f")
    # free simulation: y_t becomes part of the window at t + 1
    d.box("next", 13.35, 3.55, 2.3, 1.1, "free simulation:\n"
          r"$y_t$ enters $\bar y_t$" "\nat step $t+1$", size=8, color=DET)
    d.edge("y", "next", "det")
    return d.finish(guide=True)


def gp_narx_skeleton() -> Figure:
    """Skeleton GP-NARX: one GP-NARX per joint, parent's y_t and u_t as controls."""
    d = Diagram(
        "Skeleton GP-NARX (gp_narx_skeleton): one GP-NARX per joint, coupled along "
        "the tree",
        [r"$y^j_t = f_j([\bar y^j_{t-1}, \bar c^j_t]) + \varepsilon^j_t,\quad"
         r" f_{j,p} \sim \mathcal{GP}(0, k_j),\quad"
         r" \varepsilon^j_{t,p} \sim \mathcal{N}(0, \sigma^2_{j,p})$",
         r"$c^j_t$ (non-root $j$): independent none  |  parent $y^{\pi(j)}_t$  |  "
         r"parent_and_root $[y^{\pi(j)}_t, u_t]$;   root: $c_t = u_t$ (not in"
         r" independent)"],
    )
    rows = {"root": 7.2, "lfemur": 4.4, "ltibia": 1.6}
    parent = {"lfemur": "root", "ltibia": "lfemur"}
    d.plate(0.3, 0.35, 11.4, 8.55, "time steps t (one index for all joints)",
            corner="upper left")
    d.var("u", 5.3, 9.6, "$u_t$", observed=True)
    d.note(4.7, 9.75, "control: root delta\n" r"(window $\bar u_t$)", ha="right",
           size=8)
    for j, y in rows.items():
        lab = rf"\mathrm{{{j}}}"
        d.var(f"lag_{j}", 1.5, y, rf"$\bar y^{{{lab}}}_{{t-1}}$", observed=True,
              r=0.62, size=9)
        d.gp(f"f_{j}", 6.0, y, f"$f_{{{lab}}}$", w=1.6, h=0.95, size=12)
        d.var(f"y_{j}", 9.2, y, rf"$y^{{{lab}}}_t$", observed=True, r=0.55, size=10)
        d.edge(f"lag_{j}", f"f_{j}", label="own lags", label_offset=(0, 0.25))
        d.edge(f"f_{j}", f"y_{j}")
        d.param(f"s_{j}", 10.6, y, rf"$\sigma^2_{{{lab}}}$", side="above")
        d.edge(f"s_{j}", f"y_{j}")
        d.note(6.0, y - 0.78, "joints/<s>/f/… (own Z, u, k, σ²)", size=7)
    d.edge("u", "f_root", color=PARENT)
    d.note(5.95, 8.85, "parent, parent_and_root", size=8, color=PARENT, ha="left")
    d.note(4.6, 8.85, "parent_and_root", size=8, color=ROOT, ha="right")
    for j, p in parent.items():
        d.edge(f"y_{p}", f"f_{j}", color=PARENT)
        yp, yj = rows[p], rows[j]
        d.note(8.15, (yp + yj) / 2, r"$y^{\pi(j)}_t$ (same step $t$)",
               size=8.5, color=PARENT, ha="left")
        d.edge("u", f"f_{j}", color=ROOT, rad=0.32 if j == "lfemur" else 0.42)
    # a small part of the tree: root -> lfemur -> ltibia, root -> lowerback
    d.note(13.5, 6.7, "skeleton tree (CMU):\nparent = nearest\nancestor with data",
           size=8, color="black")
    tree = {"root": (13.5, 5.4), "lfemur": (12.85, 4.3), "lowerback": (14.15, 4.3),
            "ltibia": (12.85, 3.2)}
    for a, b in [("root", "lfemur"), ("lfemur", "ltibia"), ("root", "lowerback")]:
        (xa, ya), (xb, yb) = tree[a], tree[b]
        d.ax.plot([xa, xb], [ya, yb], color="black", lw=1, zorder=3)
    for name, (x, y) in tree.items():
        on = name in rows
        d.ax.plot([x], [y], marker="o", ms=7 if on else 5,
                  mfc="black" if on else "white", mec="black", zorder=4)
        if name in ("lfemur", "ltibia"):
            d.note(x - 0.18, y, name, size=7, ha="right")
        else:
            d.note(x, y + 0.3 if name == "root" else y - 0.3, name, size=7)
    d.note(13.5, 1.6, "free simulation: in a step,\nroot first, then each child\n"
           "reads its parent's draw", size=7.5)
    extra = [
        (Line2D([], [], color=PARENT, lw=1.4), "coupling parent and\nparent_and_root"),
        (Line2D([], [], color=ROOT, lw=1.4), "coupling parent_and_root\nonly"),
    ]
    return d.finish(extra, guide=False, det=False)


def latent_rgp() -> Figure:
    """Latent RGP: h_t from its lags and controls via f, y_t via g; q(h) dashed."""
    d = Diagram(
        "Latent RGP (latent_rgp): REVARB-style recurrent GP with latent states",
        [r"$h_t = f([\bar h_{t-1}, \bar u_t]) + \varepsilon^h_t,\quad"
         r" y_t = g([\bar h_t, \bar y_{t-1}]) + \varepsilon^y_t$ (Fig. 4.2a) or"
         r" $y_t = g(\bar h_t) + \varepsilon^y_t$ (4.2b)",
         r"guide $q(u_f)\,q(u_g)\,q(h)$, $q(h) = q(\bar h_0 \mid y_{ctx})"
         r"\Pi_t\, \mathcal{N}(h_t \mid \mu_t, \sigma^2_t)$,"
         r" $(\mu_t, \log\sigma_t) = \mathrm{MLP}([\bar h_{t-1}, \bar u_t, c_t])"
         r" + A y_t$,  $c_t$: backward GRU over $[y, u]_{t:T}$"],
    )
    H = d.height
    d.plate(0.3, 0.3, 14.7, 6.85, "steps t = 1 … T_sub of a subsequence "
            "(B subsequences, scaled N_sub / B)", corner="lower right")
    d.hwindow("ubar", 3.2, 5.75, ["$u_t$", "⋯", "$u_{t-L_u+1}$"], r"$\bar u_t$",
              observed=True, step=0.95)
    d.hwindow("hbar", 3.2, 3.75, ["$h_{t-1}$", "⋯", "$h_{t-L_h}$"],
              r"$\bar h_{t-1}$", observed=False, step=0.95)
    d.hwindow("ybar", 3.2, 1.45, ["$y_{t-1}$", "⋯", "$y_{t-L_y}$"],
              r"$\bar y_{t-1}$", observed=True, step=0.95)
    d.gp("f", 5.7, 5.0, "$f$")
    d.edge("ubar", "f")
    d.edge("hbar", "f")
    d.var("h", 7.7, 5.0, "$h_t$", observed=False)
    d.edge("f", "h")
    d.param("nh", 7.7, 6.3, r"$\sigma^2_h$ (noise_h)", side="left")
    d.edge("nh", "h")
    d.gp("g", 9.7, 2.5, "$g$")
    d.edge("h", "g")
    d.edge("hbar", "g")
    d.edge("ybar", "g", label="Fig. 4.2a only", label_offset=(0.2, -0.3),
           label_pos=0.55, label_color="black")
    d.edge("ubar", "g", color=ROOT, rad=0.12)  # green: see the legend
    d.var("y", 11.7, 2.5, "$y_t$", observed=True)
    d.edge("g", "y")
    d.param("ny", 11.7, 1.1, r"$\sigma^2_y$ (noise_y)", side="right")
    d.edge("ny", "y")
    # the recognition network: dashed, from y to h
    d.box("rec", 11.7, 5.0, 2.4, 1.1, "recognition\nstep MLP + GRU", dashed=True,
          color=GUIDE, size=8.5)
    d.var("yfut", 13.9, 3.5, "$y_{t+1:T}$", observed=True, r=0.5, size=8)
    d.edge("y", "rec", "guide")
    d.edge("yfut", "rec", "guide")
    d.edge("rec", "h", "guide")
    d.note(9.25, 5.32, r"$q(h_t \mid \bar h_{t-1}, \bar u_t, c_t)$", size=8,
           color=GUIDE)
    d.note(11.7, 6.2, "recognition\\$params, obs_encoder\\$params,\n"
           "recognition_skip A", size=7, color=GUIDE)
    # the two sparse-GP layers
    d.plate(0.3, 7.2, 7.35, H - 0.1, "transition GP, sites f/…", corner="upper left",
            fill="#f4f8fc")
    _sparse_gp(d, "f", 3.5, 8.2, site="f/", gp_key="f")
    d.plate(7.6, 7.2, 14.7, H - 0.1, "emission GP, sites g/…", corner="upper left",
            fill="#f4f8fc")
    _sparse_gp(d, "g", 10.8, 8.2, site="g/", gp_key="g")
    extra = [(Line2D([], [], color=ROOT, lw=1.4),
              "control_to_emission=True\nonly")]
    return d.finish(extra, det=False)


def mixed() -> Figure:
    """Mixed multi-motion model: class one-hot appended to the control."""
    from rgp_zoo.models.mixed import blend_schedule

    d = Diagram(
        "Mixed multi-motion model (mixed): the class enters as a control (walk + run)",
        [r"$\tilde u_t = [u_t,\; c_t],\quad c_t \in \Delta^{K-1}$;  the base"
         r" architecture is trained on $(y, \tilde u)$ with control lag $L_u \geq 1$",
         "base: any control-taking architecture (gp_narx, gp_narx_skeleton, "
         "latent_rgp); drawn: latent_rgp, as in presets latent_v3*; "
         "sites are the base's"],
    )
    H = d.height
    d.plate(0.3, 0.3, 14.7, H - 0.1, "steps t (one sequence: one label)",
            corner="upper right")
    d.var("lab", 1.6, 8.3, r"$\ell$", observed=True)
    d.note(1.6, 9.2, "class label\nwalk | run", size=8, color="black")
    d.det("c", 3.5, 8.3, "$c_t$")
    d.edge("lab", "c", "det")
    d.note(3.5, 9.3, "one-hot, K = 2\nwalk (1, 0), run (0, 1)", size=7.5)
    d.var("u", 1.6, 6.1, "$u_t$", observed=True)
    d.note(1.75, 5.2, "own control\n(CMU: 6-D root delta)", size=7.5)
    d.det("ut", 5.3, 7.2, r"$\tilde u_t$")
    d.edge("c", "ut", "det")
    d.edge("u", "ut", "det")
    d.note(5.3, 6.15, r"window $\bar{\tilde u}_t$" "\n" r"$L_u(D_u + K)$ wide",
           size=7.5)
    # the base: a latent RGP
    d.plate(6.9, 1.2, 14.45, 9.45, "base: latent_rgp (presets latent_v3*)",
            color=DET, corner="upper left")
    d.gp("f", 8.4, 7.2, "$f$")
    d.edge("ut", "f")
    d.window("hbar", 8.4, 5.0, ["$h_{t-1}$", "⋮"], r"$\bar h_{t-1}$",
             observed=False, step=0.75, name_side="left")
    d.edge("hbar", "f")
    d.var("h", 10.4, 7.2, "$h_t$", observed=False)
    d.edge("f", "h")
    d.gp("g", 12.3, 4.6, "$g$")
    d.edge("h", "g")
    d.edge("hbar", "g")
    # green, over f and h_t (see the legend); arms in points
    d.ax.plot([5.3, 5.3, 12.3], [7.75, 8.7, 8.7], color=ROOT, lw=1.3, zorder=2.5)
    d.ax.add_patch(FancyArrowPatch(
        posA=(12.3, 8.7), posB=_centre(d.nodes["g"]), patchB=d.nodes["g"],
        arrowstyle="-|>", mutation_scale=13, shrinkA=0, shrinkB=1.5, color=ROOT,
        lw=1.3, zorder=2.5))
    d.window("ybar", 10.4, 3.5, ["$y_{t-1}$", "⋮"], r"$\bar y_{t-1}$",
             observed=True, step=0.75, name_side="left")
    d.edge("ybar", "g")
    d.var("y", 13.8, 4.6, "$y_t$", observed=True)
    d.edge("g", "y")
    d.note(10.65, 1.65, "GP layers f/…, g/…, noises and the guide q(h):\n"
           "as in the latent RGP figure; sites are the base's", size=7.5)
    # the class weights of a transition synthesis, from the code
    classes = ("walk", "run")
    w = blend_schedule(200, classes, "walk", "run", switch=60, blend=15)
    ins = d.fig.add_axes((0.07, 0.085, 0.23, 0.19))
    ins.plot(w[:, 0], color="#555555", lw=1.6, label="walk")
    ins.plot(w[:, 1], color="black", lw=1.6, ls="--", label="run")
    ins.set_xlim(0, 200)
    ins.set_ylim(-0.08, 1.08)
    ins.set_yticks([0, 1])
    ins.set_xticks([0, 60, 75, 200])
    ins.tick_params(labelsize=7)
    ins.set_title("$c_t$ in a transition synthesis\n(blend_schedule: switch 60, "
                  "blend 15)", fontsize=7.5)
    ins.set_xlabel("step", fontsize=7, labelpad=1)
    ins.legend(fontsize=6.5, loc="center right", frameon=False)
    extra = [(Line2D([], [], color=ROOT, lw=1.4),
              "control_to_emission=True\nonly")]
    return d.finish(extra, guide=False)


def gp_ssm() -> Figure:
    """GP-SSM (PR-SSM): latent state chain with a GP transition, y_t = C x_t."""
    d = Diagram(
        "GP-SSM (gp_ssm): PR-SSM, a latent state with a GP transition",
        [r"$x_0 \sim \mathcal{N}(0, s_0^2 I),\quad x_{t+1} = x_t + f([x_t, u_t])"
         r" + \varepsilon^x_t,\quad \varepsilon^x_t \sim \mathcal{N}(0,"
         r" \mathrm{diag}\,\sigma_x^2),\quad y_t = C x_t + \varepsilon^y_t,\quad"
         r" C = [I_{D_y}\; 0]$",
         r"guide $q(x_0 \mid y_{0:W}, u_{0:W})\; q(u_f)\; p(x_{1:T} \mid x_0, u_f)$:"
         r" the trajectory follows the model's own transition (site x_noise,"
         r" $q = p$, KL 0)"],
    )
    H = d.height
    xs = [2.3, 6.5, 10.7]
    d.plate(0.3, 0.3, 14.7, 6.9, "steps of a subsequence (B subsequences of T_sub, "
            "each with its own x_0)", corner="upper right")
    for t, x in enumerate(xs):
        d.var(f"x{t}", x, 3.8, f"$x_{t}$", observed=False)
        d.var(f"y{t}", x, 1.65, f"$y_{t}$", observed=True)
        d.edge(f"x{t}", f"y{t}", label="$C x_t$", label_offset=(0.38, 0.0),
               label_color="black")
    d.note(xs[-1] + 1.6, 3.8, "⋯", size=16, color="black")
    d.note(xs[-1] + 1.6, 1.65, "⋯", size=16, color="black")
    for t in range(2):
        xm = (xs[t] + xs[t + 1]) / 2
        d.var(f"f{t}", xm, 5.5, f"$f_{t}$", observed=False, r=0.38, size=10)
        d.var(f"u{t}", xm - 1.55, 5.5, f"$u_{t}$", observed=True, r=0.38, size=10)
        d.edge(f"x{t}", f"f{t}")
        d.edge(f"u{t}", f"f{t}", color=PARENT)
        d.edge(f"x{t}", f"x{t + 1}", label=r"$x_t + f_t$", label_offset=(0, -0.3),
               label_color="black")
        d.edge(f"f{t}", f"x{t + 1}")
    d.note(xs[-1] + 1.6, 5.3, r"$f_t = f([x_t, u_t])$" "\n" r"$\sim p(f \mid u_f)$"
           "\nper step", size=8, color="black")
    d.param("s0", 0.75, 5.0, r"$s_0$", side="above")
    d.edge("s0", "x0")
    d.param("nx", 8.6, 2.75, r"$\sigma^2_x$ (noise_x)", side="right")
    d.edge("nx", "x1")
    d.edge("nx", "x2")
    d.param("ny", 6.5, 0.55, r"$\sigma^2_y$ (noise_y)", side="right")
    for t in range(3):
        d.edge("ny", f"y{t}")
    # the initial-state encoder
    d.box("enc", 1.2, 2.2, 1.5, 1.9, "", dashed=True, color=GUIDE)
    d.note(1.2, 2.6, "encoder\n(x0_encoder)", size=7, color=GUIDE)
    d.note(1.2, 1.75, r"$y_{0:W}$" "\n" r"$u_{0:W}$", size=9, color="black")
    d.edge("enc", "x0", "guide", label=r"$q(x_0)$", label_offset=(-0.8, 0.3),
           label_color=GUIDE)
    # the transition GP
    d.gp("f", 7.6, 8.1, "$f$")
    d.plate(0.3, 7.25, 14.7, H - 0.1, "transition GP (D_x outputs), sites f/…",
            corner="upper left", fill="#f4f8fc")
    _sparse_gp(d, "f", 3.4, 8.1, site="f/", gp_key="f")
    for t in range(2):
        d.edge("f", f"f{t}")
    extra = [(Line2D([], [], color=PARENT, lw=1.4), "use_control=True only")]
    return d.finish(extra, det=False)


#: file stem → figure function; docs/assets/graph_<stem>.png
FIGURES: dict[str, Callable[[], Figure]] = {
    "gp_narx": gp_narx,
    "gp_narx_skeleton": gp_narx_skeleton,
    "latent_rgp": latent_rgp,
    "mixed": mixed,
    "gp_ssm": gp_ssm,
}


def main(argv: list[str]) -> None:
    """Write every figure to OUT_DIR (default docs/assets)."""
    out = Path(argv[1]) if len(argv) > 1 else REPO / "docs" / "assets"
    out.mkdir(parents=True, exist_ok=True)
    for name, draw in FIGURES.items():
        path = out / f"graph_{name}.png"
        save_png(draw(), path)
        print("wrote", path, f"({path.stat().st_size // 1024} KB)")


def save_png(fig: Figure, path: Path) -> None:
    """Save as a 128-colour palette PNG (a third of the RGBA size; line art).

    Median-cut without dithering is deterministic, and no date or software
    metadata is written, so the bytes depend only on the drawing.
    """
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    buf.seek(0)
    with Image.open(buf) as im:
        pal = im.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT,
                                         dither=Image.Dither.NONE)
    pal.save(path, format="PNG", optimize=True)


if __name__ == "__main__":
    main(sys.argv)
