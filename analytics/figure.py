"""The one figure factory of grasplog's reports and plots: a Matplotlib figure on the Agg
canvas (no display, no pyplot state), its resolution, and its PNG bytes or file.

The HTML report (:mod:`grasplog.analytics.report`), the post-grasp figures
(:mod:`grasplog.analytics.postgrasp.plots`) and the study page draw through it, so every
PNG grasplog writes has the same resolution.
"""

from __future__ import annotations

import io
from pathlib import Path

from grasplog.schemas.ground.files import atomic_write
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 100  # pixels per inch of every figure (a 12 x 5 inch figure is 1200 x 500 px)


def new_figure(width: float, height: float, constrained: bool = True) -> Figure:
    """A ``width`` x ``height`` inch figure on the Agg canvas; ``constrained`` lays it out
    (Matplotlib's constrained layout: about twice the drawing time)."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained" if constrained else None)
    FigureCanvasAgg(fig)
    return fig


def png_bytes(fig: Figure, tight: bool = False) -> bytes:
    """The figure as PNG; ``tight`` crops it to what is drawn."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight" if tight else None)
    return buf.getvalue()


def save_png(fig: Figure, path: Path) -> Path:
    """Write the figure as a PNG file atomically (a reader never sees half a file)."""
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI))
