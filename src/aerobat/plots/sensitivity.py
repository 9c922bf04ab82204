"""FDC sensitivity of the wing's end-effector paths (seed Fig. 2D).

One panel per FDC: the humerus end effector (elbow joint) and radius end effector (wing tip)
paths over a crank revolution with that FDC at its min, nominal and max length, the others
nominal; the nominal linkage at the top of the stroke is drawn faintly for orientation.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from aerobat.analysis import FdcCase
from aerobat.plots.common import draw_linkage, extent_mm, new_figure, style_plane_axes
from aerobat.units import m_to_mm

LEVEL_COLORS = {"min": "tab:blue", "nominal": "k", "max": "tab:red"}
# the elbow traces its arc twice per cycle (down and back), which fills in dashes, so the
# humerus end effector is told apart by markers rather than a line style
RADIUS_STYLE = {"ls": "-", "lw": 1.5}  # radius end effector (tip)
HUMERUS_STYLE = {"ls": "-", "lw": 0.9, "marker": "o", "ms": 2.6, "markevery": 12}
PANEL_WIDTH_IN = 4.6


def sensitivity_figure(cases: dict[str, list[FdcCase]], title: str | None = None) -> Figure:
    """End-effector paths per FDC at its min, nominal and max length.

    Parameters
    ----------
    cases
        FDC name -> its cases (:func:`aerobat.analysis.fdc_sensitivity`).
    title
        Figure title (default: the design name).
    """
    names = list(cases)
    ncols = min(2, len(names)) if len(names) <= 4 else math.ceil(math.sqrt(len(names)))
    nrows = math.ceil(len(names) / ncols)
    sweeps = [c.sweep for cs in cases.values() for c in cs]
    xlim, ylim = extent_mm([np.concatenate([s.p for s in sweeps])])
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    fig = new_figure(PANEL_WIDTH_IN * ncols, PANEL_WIDTH_IN * aspect * nrows + 1.1)
    for k, name in enumerate(names):
        row, col = divmod(k, ncols)
        ax = fig.add_subplot(nrows, ncols, k + 1)
        nominal = next(c for c in cases[name] if c.level == "nominal").sweep
        draw_linkage(ax, nominal, int(np.argmax(nominal.shoulder)), wing_color="0.4", alpha=0.3)
        handles = []
        for case in cases[name]:
            color = LEVEL_COLORS.get(case.level, "0.5")
            ax.plot(*m_to_mm(case.sweep.radius_path).T, color=color, **RADIUS_STYLE)
            ax.plot(*m_to_mm(case.sweep.humerus_path).T, color=color, **HUMERUS_STYLE)
            handles.append(
                Line2D(
                    [], [], color=color, lw=2, label=f"{m_to_mm(case.value):.3g} mm ({case.level})"
                )
            )
        ax.legend(handles=handles, fontsize=7, loc="best", framealpha=0.85)
        style_plane_axes(ax, xlim, ylim, xlabel=row == nrows - 1, ylabel=col == 0)
        ax.set_title(f"FDC {name}", fontsize=10)
    fig.legend(
        handles=[
            Line2D([], [], color="0.3", **RADIUS_STYLE, label="radius end effector (wing tip)"),
            Line2D([], [], color="0.3", **HUMERUS_STYLE, label="humerus end effector (elbow)"),
            Line2D([], [], color="0.4", alpha=0.4, lw=3, label="nominal linkage, top of stroke"),
        ],
        loc="outside lower center",
        ncols=3,
        fontsize=8,
        frameon=False,
    )
    if title is None:
        title = (
            f"{sweeps[0].design}: end-effector paths over one crank revolution, "
            "each FDC at its min / nominal / max (others nominal)"
        )
    fig.suptitle(title, fontsize=11)
    return fig
