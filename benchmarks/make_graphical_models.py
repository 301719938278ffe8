"""Draw the graphical model of each architecture: docs/assets/graph_<name>.png.

Usage: python benchmarks/make_graphical_models.py [OUT_DIR]   (default docs/assets)

Matplotlib only (no graphviz, no daft). One function per figure, each returning the
``Figure`` it drew (``FIGURES`` maps the file stem to it); :func:`main` saves them
all. The drawing is deterministic (fixed coordinates, no timestamps in the PNG
metadata), so a re-run rewrites the same bytes.

The figures are drawn by :mod:`graphical.figures`, one function per architecture,
with the conventions of :mod:`graphical.diagram` (observed, latent, parameter,
deterministic and GP nodes; random, deterministic and guide edges; plates), which
every legend shows.
"""

from __future__ import annotations

import io
import sys
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from graphical.diagram import DPI  # noqa: E402
from graphical.figures import (  # noqa: E402
    gp_narx,
    gp_narx_skeleton,
    gp_ssm,
    latent_rgp,
    mixed,
)
from matplotlib.figure import Figure  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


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
