"""Floquet multipliers on the unit circle, and the pitch mode's eigenvector."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from aerobat.plots.common import new_figure


def multipliers_figure(results: dict[str, dict]) -> Figure:
    """Left: every multiplier of each labelled stability result (``Stability.to_json()``) on
    the complex plane with the unit circle; right: each one's pitch-mode eigenvector
    (|component|, scaled states)."""
    fig = new_figure(10.0, 4.4)
    ax, ax_v = fig.subplots(1, 2, width_ratios=[1, 1.3])
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), color="0.4", lw=1)
    markers = ("o", "x", "s", "^")
    width = 0.8 / max(1, len(results))
    for i, (label, res) in enumerate(results.items()):
        v = np.array(res["multipliers"])
        ax.plot(
            v[:, 0],
            v[:, 1],
            markers[i % 4],
            ms=7,
            mfc="none",
            label=f"{label} (max |λ| {res['max_abs']:.3f})",
        )
        mode = res["pitch_mode"]
        vec = np.array(mode["eigenvector_abs"])
        x = np.arange(len(vec)) + width * (i - 0.5 * (len(results) - 1))
        lam = complex(*mode["multiplier"])
        ax_v.bar(x, vec, width=width, label=f"{label}: λ = {lam.real:.3f}{lam.imag:+.3f}i")
        ax_v.set_xticks(np.arange(len(vec)), res["state_names"], rotation=70, fontsize="x-small")
    ax.set_aspect("equal")
    ax.axhline(0, color="0.8", lw=0.6)
    ax.axvline(0, color="0.8", lw=0.6)
    ax.set_xlabel("Re λ")
    ax.set_ylabel("Im λ")
    ax.set_title("Floquet multipliers (per wingbeat)", fontsize="medium")
    ax.legend(fontsize="x-small", loc="lower left")
    ax_v.set_ylabel("|eigenvector| (scaled states)")
    ax_v.set_title("the pitch mode", fontsize="medium")
    ax_v.legend(fontsize="x-small")
    return fig
