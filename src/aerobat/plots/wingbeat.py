"""The wingbeat cycle (seed Fig. 2C): stick figures over one crank revolution.

Small multiples of the whole linkage at evenly spaced crank angles, starting at the top of the
stroke (largest shoulder angle), each labelled downstroke or upstroke, and below them the
shoulder and elbow angles against the crank angle with the downstroke shaded.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from aerobat.analysis import WingSweep
from aerobat.plots.common import (
    DOWNSTROKE_COLOR,
    UPSTROKE_COLOR,
    draw_linkage,
    extent_mm,
    new_figure,
    style_plane_axes,
)
from aerobat.units import m_to_mm, rad_to_deg

FRAMES = 8
MAX_COLUMNS = 4
PANEL_WIDTH_IN = 3.2  # width of one stick-figure panel, inches
ANGLE_PANEL_IN = 2.4  # height of the joint-angle panel, inches
ARROW_SAMPLES = 0.04  # fraction of the cycle the tip's direction arrow spans


def frame_samples(sw: WingSweep, frames: int = FRAMES) -> np.ndarray:
    """Indices (frames,) of evenly spaced samples starting at the top of the stroke."""
    top = int(np.argmax(sw.shoulder))
    return (top + np.round(np.arange(frames) * sw.n / frames).astype(int)) % sw.n


def stroke_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs ``[start, stop)`` of True in a boolean array (not wrapped)."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def wingbeat_figure(sw: WingSweep, frames: int = FRAMES, title: str | None = None) -> Figure:
    """Wingbeat cycle of a sweep: stick figures at ``frames`` crank angles and the joint angles.

    Parameters
    ----------
    sw : WingSweep
        One crank revolution (:func:`aerobat.analysis.sweep_wing`).
    frames
        Number of stick figures, evenly spaced in crank angle from the top of the stroke.
    title
        Figure title (default: the design name and its FDC lengths).
    """
    idx = frame_samples(sw, frames)
    down = sw.downstroke
    ncols = min(MAX_COLUMNS, frames)
    nrows = math.ceil(frames / ncols)
    xlim, ylim = extent_mm([sw.p])
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    frame_h = PANEL_WIDTH_IN * aspect * 0.82  # the y labels take some of the width
    fig = new_figure(PANEL_WIDTH_IN * ncols, nrows * frame_h + ANGLE_PANEL_IN + 1.2)
    grid = fig.add_gridspec(nrows + 1, ncols, height_ratios=[frame_h] * nrows + [ANGLE_PANEL_IN])
    crank_deg = rad_to_deg(sw.crank)
    tip_mm = m_to_mm(sw.radius_path)
    elbow_mm = m_to_mm(sw.humerus_path)
    ahead = max(1, round(ARROW_SAMPLES * sw.n))
    for k, i in enumerate(idx):
        row, col = divmod(k, ncols)
        ax = fig.add_subplot(grid[row, col])
        color = DOWNSTROKE_COLOR if down[i] else UPSTROKE_COLOR
        ax.plot(*tip_mm.T, color="0.75", lw=0.8, ls="--", zorder=1)
        ax.plot(*elbow_mm.T, color="0.75", lw=0.8, ls="--", zorder=1)
        draw_linkage(ax, sw, i, wing_color=color)
        j = (i + ahead) % sw.n
        ax.annotate(
            "",
            xy=tip_mm[j],
            xytext=tip_mm[i],
            arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.2},
            zorder=6,
        )
        style_plane_axes(ax, xlim, ylim, xlabel=row == nrows - 1, ylabel=col == 0)
        stroke = "downstroke" if down[i] else "upstroke"
        ax.set_title(
            f"{k + 1}: crank {crank_deg[i] % 360:.0f}°, {stroke}",
            fontsize=9,
            color=color,
            fontweight="bold",
        )
    ax = fig.add_subplot(grid[nrows, :])
    for start, stop in stroke_runs(down):
        x0 = crank_deg[start]
        x1 = crank_deg[stop] if stop < sw.n else crank_deg[0] + 360.0
        ax.axvspan(x0, x1, color=DOWNSTROKE_COLOR, alpha=0.12, lw=0)
    span_s = rad_to_deg(np.ptp(sw.shoulder))
    span_e = rad_to_deg(np.ptp(sw.elbow))
    ax.plot(
        crank_deg,
        rad_to_deg(sw.shoulder),
        color="k",
        lw=1.8,
        label=f"shoulder θ_s (range {span_s:.0f}°)",
    )
    ax.plot(
        crank_deg,
        rad_to_deg(sw.elbow),
        color="tab:green",
        lw=1.8,
        label=f"elbow θ_e (range {span_e:.0f}°)",
    )
    for k, i in enumerate(idx):
        ax.axvline(crank_deg[i], color="0.6", lw=0.6, ls=":")
        ax.annotate(
            str(k + 1),
            (crank_deg[i], 1.0),
            xycoords=("data", "axes fraction"),
            ha="center",
            va="bottom",
            fontsize=8,
            color=DOWNSTROKE_COLOR if down[i] else UPSTROKE_COLOR,
        )
    handles, _ = ax.get_legend_handles_labels()
    handles.append(
        Patch(color=DOWNSTROKE_COLOR, alpha=0.12, label="downstroke\n(shoulder angle falling)")
    )
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_xlim(crank_deg[0], crank_deg[0] + 360.0)
    ax.set_xticks(np.arange(math.ceil(crank_deg[0] / 45) * 45, crank_deg[0] + 360.1, 45))
    ax.set_xlabel("crank angle (deg)", fontsize=8)
    ax.set_ylabel("angle (deg)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, color="0.9", lw=0.6)
    if title is None:
        fdcs = ", ".join(
            f"{n} {m_to_mm(v):.2f} mm" for n, v in zip(sw.index.fdcs, sw.fdc, strict=True)
        )
        title = f"{sw.design}: wingbeat cycle over one crank revolution ({fdcs})"
    fig.suptitle(title, fontsize=11)
    return fig
