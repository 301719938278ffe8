"""One function per architecture's graphical model, each returning its ``Figure``.

The symbols and site names are those of the module docstrings of
:mod:`rgp_zoo.models.gp_narx`, :mod:`~rgp_zoo.models.narx_skeleton`,
:mod:`~rgp_zoo.models.latent_rgp`, :mod:`~rgp_zoo.models.recognition`,
:mod:`~rgp_zoo.models.mixed` and :mod:`~rgp_zoo.models.gp_ssm`; the drawing
conventions are :mod:`graphical.diagram`'s.
"""

from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch

from graphical.diagram import DET, GUIDE, PARENT, ROOT, Diagram, centre, sparse_gp_node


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
    sparse_gp_node(d, "f", 6.9, 8.2, site="f/", gp_key="f")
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
    sparse_gp_node(d, "f", 3.5, 8.2, site="f/", gp_key="f")
    d.plate(7.6, 7.2, 14.7, H - 0.1, "emission GP, sites g/…", corner="upper left",
            fill="#f4f8fc")
    sparse_gp_node(d, "g", 10.8, 8.2, site="g/", gp_key="g")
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
        posA=(12.3, 8.7), posB=centre(d.nodes["g"]), patchB=d.nodes["g"],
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
    sparse_gp_node(d, "f", 3.4, 8.1, site="f/", gp_key="f")
    for t in range(2):
        d.edge("f", f"f{t}")
    extra = [(Line2D([], [], color=PARENT, lw=1.4), "use_control=True only")]
    return d.finish(extra, det=False)
