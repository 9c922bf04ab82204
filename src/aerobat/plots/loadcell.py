"""The load-cell sweep figure: cycle-mean lift, thrust and pitch moment against one variable."""

from __future__ import annotations

from matplotlib.figure import Figure

from aerobat.loadcell import LoadCell, sweep_rows
from aerobat.plots.common import new_figure

UNITS = {"pitch_deg": "pitch θ_y (deg, nose-down)", "flap_hz": "flapping frequency (Hz)"}


def loadcell_sweep_figure(variable: str, results: list[LoadCell]) -> Figure:
    """Two panels: force (lift, thrust, weight; N) and pitch moment (mN·m, + nose-down)."""
    rows = sweep_rows(variable, results)
    x = [r[variable] for r in rows]
    fig = new_figure(6.0, 5.0)
    ax_f, ax_m = fig.subplots(2, 1, sharex=True)
    ax_f.plot(x, [r["lift_N"] for r in rows], "o-", label="lift (F_W z)")
    ax_f.plot(x, [r["thrust_N"] for r in rows], "s-", label="thrust (F_W x)")
    ax_f.axhline(rows[0]["weight_N"], color="k", ls="--", lw=1, label="weight")
    ax_f.set_ylabel("cycle-mean force (N)")
    ax_f.legend(fontsize="small")
    ax_f.set_title(f"{results[0].design}: clamped, {results[0].beats} wingbeats", fontsize="medium")
    ax_m.plot(x, [1e3 * r["pitch_moment_Nm"] for r in rows], "o-", color="tab:red")
    ax_m.axhline(0.0, color="k", lw=0.8)
    ax_m.set_ylabel("pitch moment about CoM\n(mN·m, + nose-down)")
    ax_m.set_xlabel(UNITS.get(variable, f"FDC {variable} (mm)"))
    for ax in (ax_f, ax_m):
        ax.grid(alpha=0.3)
    return fig
