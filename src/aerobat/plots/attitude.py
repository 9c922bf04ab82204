"""The attitude flights (docs/attitude.md): wingbeat-mean roll, pitch and yaw rate against time,
open loop against the attitude law, with and without the gust. Reads trajectories; computes no
physics."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from aerobat.attitude import ANGLE_TOL_DEG, YAW_RATE_TOL_RAD_S, wingbeat_means
from aerobat.plots.common import new_figure, save_figure
from aerobat.so3 import roll_of

STYLES = {
    "open loop": ("tab:red", "-"),
    "attitude law": ("tab:blue", "-"),
    "open loop, gust": ("tab:red", ":"),
    "attitude law, gust": ("tab:blue", "--"),
}


def attitude_figure(results: dict) -> Figure:
    """Three panels (roll, pitch in deg; yaw rate in rad/s), wingbeat means of every flight of
    :func:`aerobat.attitude.attitude_flights`, the reference ± the done-when's tolerance
    shaded, the gust's window marked."""
    fig = new_figure(7.0, 6.5)
    axes = fig.subplots(3, 1, sharex=True)
    first = next(iter(results.values()))["trajectory"]
    ct = first.settings.control
    period = 1.0 / ct.flap_hz
    refs = (
        (ct.roll_ref_deg, ANGLE_TOL_DEG, "roll φ (deg)"),
        (ct.pitch_ref_deg, ANGLE_TOL_DEG, "pitch θ_y (deg, nose-down)"),
        (ct.yaw_rate_ref_rad_s, YAW_RATE_TOL_RAD_S, "yaw rate r (rad/s)"),
    )
    for name, res in results.items():
        tr = res["trajectory"]
        color, ls = STYLES.get(name, ("k", "-"))
        signals = (
            np.degrees(roll_of(tr["R_WB"])),
            np.degrees(tr["pitch"]),
            tr["omega_B"][:, 2],
        )
        for ax, x in zip(axes, signals, strict=True):
            starts, means = wingbeat_means(tr["t"], x, period)
            ax.plot(starts + 0.5 * period, means, color=color, ls=ls, lw=1.2, label=name)
    for ax, (ref, tol, label) in zip(axes, refs, strict=True):
        ax.axhspan(ref - tol, ref + tol, color="0.85", zorder=0)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for res in results.values():
        steps = res.get("wind_steps") or []
        if len(steps) == 2:
            for ax in axes:
                ax.axvspan(steps[0][0], steps[1][0], color="tab:orange", alpha=0.2, zorder=0)
            break
    axes[0].set_ylim(-40, 40)
    axes[1].set_ylim(ct.pitch_ref_deg - 30, ct.pitch_ref_deg + 30)
    axes[2].set_ylim(-2, 2)
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=2, loc="upper right")
    axes[0].set_title(
        f"{first.design}: wingbeat means in the crosswind {list(first.settings.aero.wind_m_s)} "
        "m/s (gust shaded orange)",
        fontsize=9,
    )
    return fig


def save_attitude_figure(results: dict, path: str | os.PathLike) -> Path:
    return save_figure(attitude_figure(results), path)
