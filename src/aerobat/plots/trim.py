"""The trim figure: cycle-mean pitch moment against pitch, the gait and each FDC at its bounds
(the picture of MIMIC's authority: how far each FDC moves the trim)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from aerobat.plots.common import new_figure


def trim_figure(curves: dict[str, np.ndarray], title: str = "") -> Figure:
    """One panel: M_y (mN·m, + nose-down) against θ_y; a colour per FDC, dashed at its minimum,
    solid at its maximum, the gait in black (:func:`aerobat.trim.moment_curves`)."""
    pitch = curves["pitch_deg"]
    fig = new_figure(6.5, 4.5)
    ax = fig.subplots()
    ax.plot(pitch, 1e3 * curves["gait"], "k-", lw=2.2, label="gait")
    names = sorted({k.rsplit(" ", 1)[0] for k in curves if k.endswith((" min", " max"))})
    for i, name in enumerate(names):
        color = f"C{i}"
        ax.plot(pitch, 1e3 * curves[f"{name} min"], ls="--", color=color, label=f"{name} min")
        ax.plot(pitch, 1e3 * curves[f"{name} max"], ls="-", color=color, label=f"{name} max")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel("clamped pitch θ_y (deg, nose-down)")
    ax.set_ylabel("cycle-mean pitch moment about the CoM\n(mN·m, + nose-down)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2)
    if title:
        ax.set_title(title, fontsize="medium")
    return fig
