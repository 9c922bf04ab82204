"""Shared drawing: Agg figures, atomic saving, and the linkage stick figure.

Plots speak millimetres and degrees (STYLE.md: units at the edges); the KS plane is drawn with
body y horizontal (outward to the right) and body z vertical (up), equal aspect.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from aerobat.analysis import WingSweep, link_outlines
from aerobat.io import atomic_output, check_output_path
from aerobat.units import m_to_mm

DPI = 150
DOWNSTROKE_COLOR = "tab:blue"
UPSTROKE_COLOR = "tab:orange"
LINK_COLOR = "0.35"
GROUND_COLOR = "0.45"
WING_WIDTH = 4.0  # points; KS links are drawn at 1.4
LINK_WIDTH = 1.4


class FigureFormatError(ValueError):
    """An output file suffix matplotlib cannot write."""


def new_figure(width_in: float, height_in: float) -> Figure:
    """A figure on the Agg canvas (no pyplot, no global backend change)."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def check_figure_path(path: str | os.PathLike, overwrite: bool = True) -> str:
    """The format of a figure file from its suffix (``png`` when it has none), checked before
    any long work, with the path itself (:func:`aerobat.io.check_output_path`: only a regular
    file may be replaced, and with ``overwrite`` False none).

    Raises
    ------
    FigureFormatError
        For a suffix matplotlib cannot write.
    aerobat.io.OutputPathError
        For a path that is not a regular file or cannot be written.
    aerobat.io.OutputExistsError
        When the file exists and ``overwrite`` is False.
    """
    path = check_output_path(path, overwrite=overwrite)
    fmt = path.suffix.lstrip(".").lower() or "png"
    supported = FigureCanvasAgg.get_supported_filetypes()
    if fmt not in supported:
        raise FigureFormatError(
            f"{path}: cannot write figures as .{fmt}; use one of "
            f"{', '.join('.' + s for s in sorted(supported))}"
        )
    return fmt


def save_figure(
    fig: Figure, path: str | os.PathLike, dpi: int = DPI, overwrite: bool = True
) -> Path:
    """Write a figure atomically (temporary file + :func:`os.replace`); parents are created.

    The format follows the file suffix (``.png`` by default, or any format matplotlib writes).

    Raises
    ------
    FigureFormatError
        For a suffix matplotlib cannot write.
    aerobat.io.OutputExistsError
        When the file exists and ``overwrite`` is False.
    """
    path = Path(path)
    fmt = check_figure_path(path, overwrite=overwrite)
    with atomic_output(path, overwrite=overwrite) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return path


def draw_linkage(
    ax: Axes,
    sw: WingSweep,
    i: int,
    wing_color: str = "k",
    alpha: float = 1.0,
    joints: bool = True,
) -> None:
    """Stick figure of the whole linkage at sample ``i`` of a sweep, in mm.

    Binary links are lines between their points, ternary (and larger) links filled polygons;
    the wing (humerus shoulder -> elbow, radius elbow -> tip) is drawn thick in ``wing_color``;
    ground joints are marked with triangles.
    """
    p_mm = m_to_mm(sw.p[i])
    for pts in link_outlines(sw.index, p_mm).values():
        if len(pts) >= 3:
            ax.add_patch(
                Polygon(
                    pts,
                    closed=True,
                    facecolor=LINK_COLOR,
                    edgecolor=LINK_COLOR,
                    alpha=0.25 * alpha,
                    linewidth=LINK_WIDTH,
                    zorder=2,
                )
            )
            ring = np.vstack([pts, pts[:1]])
            ax.plot(*ring.T, color=LINK_COLOR, lw=LINK_WIDTH, alpha=alpha, zorder=2)
        else:
            ax.plot(*pts.T, color=LINK_COLOR, lw=LINK_WIDTH, alpha=alpha, zorder=2)
    idx = sw.index
    shoulder = p_mm[idx.point(sw.humerus, sw.shoulder_joint)]
    elbow = p_mm[idx.point(sw.humerus, sw.elbow_joint)]
    tip = p_mm[idx.point(sw.radius, sw.tip)]
    wing = np.array([shoulder, elbow, tip])
    ax.plot(
        *wing.T,
        color=wing_color,
        lw=WING_WIDTH,
        alpha=alpha,
        solid_capstyle="round",
        zorder=3,
    )
    ax.plot(*tip, "o", color=wing_color, ms=4.5, alpha=alpha, zorder=4)
    if joints:
        xy = np.array([p_mm[k] for k in idx.joints.values()])
        ax.plot(
            *xy.T,
            "o",
            ms=3.2,
            mfc="white",
            mec="0.15",
            mew=0.8,
            alpha=alpha,
            zorder=5,
            linestyle="none",
        )
    g = np.array([p_mm[idx.joints[j]] for j in sw.stationary]).reshape(-1, 2)
    ax.plot(
        g[:, 0],
        g[:, 1],
        marker="^",
        ms=9,
        color=GROUND_COLOR,
        alpha=alpha,
        linestyle="none",
        zorder=1,
    )


def extent_mm(paths_m: list[np.ndarray], margin: float = 0.06) -> tuple[tuple, tuple]:
    """Axis limits (x, y) in mm enclosing arrays of points (..., 2) in m, with a margin."""
    xy = m_to_mm(np.concatenate([np.reshape(p, (-1, 2)) for p in paths_m]))
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = margin * float(np.max(hi - lo))
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


def style_plane_axes(ax: Axes, xlim, ylim, xlabel: bool = True, ylabel: bool = True) -> None:
    """Equal-aspect KS-plane axes in mm with light grid."""
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, color="0.9", lw=0.6)
    ax.set_axisbelow(True)
    ax.tick_params(labelsize=7)
    if xlabel:
        ax.set_xlabel("body y (mm)", fontsize=8)
    if ylabel:
        ax.set_ylabel("body z (mm)", fontsize=8)
