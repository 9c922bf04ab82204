"""The flight figure (seed Fig. 4 and 5): body position, velocity, pitch, wing angles, aero force.

Reads a :class:`aerobat.flight.Trajectory` (or its file); never recomputes physics. Degrees and
the time axis in seconds at the edge (STYLE.md).
"""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.figure import Figure

from aerobat.metrics import METRIC_BEATS, window_mean, wingbeat_mean, wingbeat_period_s
from aerobat.plots.common import new_figure, save_figure
from aerobat.units import rad_to_deg


def flight_figure(traj) -> Figure:
    """Five panels over time: position, velocity, pitch, shoulder/elbow angles, aero force."""
    d = traj.data
    t = d["t"]
    fig = new_figure(10.0, 11.0)
    axes = fig.subplots(5, 1, sharex=True)
    labels = ("x", "y", "z")
    for k, lab in enumerate(labels):
        axes[0].plot(t, d["x_W"][:, k], label=lab)
        axes[1].plot(t, d["v_W"][:, k], label=lab)
    axes[0].set_ylabel("body position (m)")
    axes[1].set_ylabel("body velocity (m/s)")
    ctrl = traj.settings.control
    period = wingbeat_period_s(ctrl.flap_hz)
    pitch_deg = rad_to_deg(d["pitch"])
    axes[2].plot(t, pitch_deg, color="0.6", lw=0.8, label="pitch")
    if len(t) > 1:  # what the pitch criteria read (aerobat.metrics)
        axes[2].plot(t, wingbeat_mean(t, pitch_deg, period), color="k", label="wingbeat mean")
    if ctrl.controller == "pitch":
        axes[2].axhline(ctrl.pitch_ref_deg, color="tab:red", ls="--", label="reference")
    axes[2].set_ylabel("pitch θ_y (deg, nose-down)")
    axes[3].plot(t, rad_to_deg(d["theta_shoulder"][:, 0]), label="shoulder (left)")
    axes[3].plot(t, rad_to_deg(d["theta_elbow"][:, 0]), label="elbow (left)")
    axes[3].set_ylabel("wing angles (deg)")
    for k, lab in enumerate(labels):
        axes[4].plot(t, d["aero_force_W"][:, k], label=lab, lw=0.8)
    axes[4].set_ylabel("aero force (N)")
    axes[4].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncols=3)
    status = "" if traj.ok else f" — FAILED: {traj.reason}"
    # the report's number (aerobat.metrics.flight_metrics): the last ten wingbeats' mean
    mean_v = window_mean(t, d["v_W"], period, METRIC_BEATS)
    fig.suptitle(
        f"{traj.design}: {ctrl.controller} loop, {ctrl.flap_hz:g} Hz, wind "
        f"{list(traj.settings.aero.wind_m_s)} m/s; mean velocity (last {METRIC_BEATS} "
        f"wingbeats) [{mean_v[0]:.2f}, {mean_v[1]:.2f}, {mean_v[2]:.2f}] m/s{status}",
        fontsize=10,
    )
    return fig


def save_flight_figure(traj, path: str | os.PathLike) -> Path:
    """Draw :func:`flight_figure` and write it atomically."""
    return save_figure(flight_figure(traj), path)
