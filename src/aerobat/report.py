"""``aerobat reproduce``: the seed's whole MIMIC pipeline, and its report.

gait optimisation (seed eq. 21) → 4-s open-loop flight → pitch-gain optimisation (eq. 23)
→ 4-s and 10-s closed-loop flights → figures (seed Figs. 2C, 2D, 4, 5) → ``report.md`` with
the seed's numbers beside ours. What the flights show is measured and reported, never asserted
into the model.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory, simulate
from aerobat.optimize import Budget, gait_problem, make_evaluator, pitch_problem, run_cmaes

SEED = {
    "l_ref_mm": [7.8, 10.5, 6.2, 7.2],
    "pitch_deg": 33.0,
    "mean_velocity_m_s": [-1.52, 0.0, -0.96],
    "k_c": [0.42, -0.26, -0.38, -0.097],
    "settling_s": 2.0,
}
SETTLE_BAND_DEG = 5.0  # "settles within a few degrees of θ_y,ref"


@dataclass(frozen=True)
class Budgets:
    gait: int = 600
    pitch: int = 400


QUICK = Budgets(gait=16, pitch=16)


def cycle_mean(t: np.ndarray, x: np.ndarray, period: float) -> np.ndarray:
    """Trailing average of x over one wingbeat (``period`` s; shorter windows at the start)."""
    dt = float(t[1] - t[0])
    n = max(1, round(period / dt))
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - n, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float | None:
    """The time after which err stays within band to the end; None if it never does."""
    outside = np.nonzero(err > band)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def flight_metrics(traj: Trajectory, pitch_ref_deg: float | None = None) -> dict:
    """The numbers the report compares: mean velocity over the last ten wingbeats, pitch drift,
    mean lift and thrust, and (closed loop) settling time and pitch error after it."""
    t = traj["t"]
    period = 1.0 / traj.settings.control.flap_hz
    last = t >= t[-1] - 10 * period
    pitch = np.degrees(traj["pitch"])
    smooth = cycle_mean(t, pitch, period)
    aero = traj["aero_force_W"]
    out = {
        "t_end_s": float(t[-1]),
        "status": traj.status,
        "reason": traj.reason,
        "mean_velocity_last_10_beats_m_s": traj["v_W"][last].mean(axis=0).tolist(),
        "mean_lift_N": float(aero[last, 2].mean()),
        "mean_thrust_N": float(aero[last, 0].mean()),
        "pitch_start_deg": float(pitch[0]),
        "pitch_end_deg": float(smooth[last].mean()),
        "pitch_drift_deg": float(smooth[last].mean() - pitch[0]),
    }
    if pitch_ref_deg is not None:
        err = np.abs(smooth - pitch_ref_deg)
        t_settle = settling_time(t, err, SETTLE_BAND_DEG)
        after = t >= (t_settle if t_settle is not None else t[-1])
        out["settling_s"] = t_settle
        out["pitch_error_after_transient_deg"] = float(np.sqrt(np.mean(err[after] ** 2)))
    return out


def run_pipeline(
    out_dir: str | Path,
    design: str = "mimic",
    budgets: Budgets | None = None,
    workers: int | None = None,
    ray: str | None = None,
    seed: int = 1,
    base: Settings | None = None,
    log: Callable[[str], None] = print,
) -> dict:
    """Run every stage and write figures, results and ``report.md`` into ``out_dir``."""
    from aerobat import analysis
    from aerobat.plots import save_figure, sensitivity_figure, wingbeat_figure
    from aerobat.plots.flight import flight_figure

    budgets = budgets or Budgets()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = base or Settings()
    walls: dict[str, float] = {}
    evaluator = make_evaluator(workers, ray)
    try:
        start = time.perf_counter()
        log(f"gait optimisation: {budgets.gait} rollouts")
        gait = run_cmaes(
            gait_problem(design, base.with_overrides(control={"controller": "open"})),
            evaluator,
            out / "gait",
            Budget(evaluations=budgets.gait),
            seed=seed,
        )
        walls["gait optimisation"] = time.perf_counter() - start
        params = dict(gait["parameters"])
        pitch0 = params.pop("pitch_deg")
        gait_settings = base.with_overrides(
            control={"controller": "open", "fdc_ref_mm": params}, sim={"pitch_deg": pitch0}
        )
        start = time.perf_counter()
        log("open-loop flight, 4 s")
        open4 = simulate(design, gait_settings.with_overrides(sim={"t_end_s": 4.0}))
        open4.save(out / "open_loop_4s.h5", overwrite=True)
        walls["open-loop flight (4 s)"] = time.perf_counter() - start
        start = time.perf_counter()
        log(f"pitch-gain optimisation: {budgets.pitch} rollouts")
        pitch_base = gait_settings.with_overrides(control={"pitch_ref_deg": pitch0})
        pitch = run_cmaes(
            pitch_problem(design, pitch_base),
            evaluator,
            out / "pitch",
            Budget(evaluations=budgets.pitch),
            seed=seed,
        )
        walls["pitch-gain optimisation"] = time.perf_counter() - start
        kc = tuple(pitch["parameters"].values())
        closed = {}
        for t_end in (4.0, 10.0):
            start = time.perf_counter()
            log(f"closed-loop flight, {t_end:g} s")
            traj = simulate(
                design,
                pitch_base.with_overrides(
                    control={"controller": "pitch", "kc_mm_per_deg": kc}, sim={"t_end_s": t_end}
                ),
            )
            traj.save(out / f"closed_loop_{t_end:g}s.h5", overwrite=True)
            closed[t_end] = traj
            walls[f"closed-loop flight ({t_end:g} s)"] = time.perf_counter() - start
    finally:
        evaluator.close()
    start = time.perf_counter()
    wl = analysis.wing_linkages(load_design(design))
    save_figure(wingbeat_figure(analysis.sweep_wing(wl)), out / "fig2c_wingbeat.png")
    save_figure(sensitivity_figure(analysis.fdc_sensitivity(wl)), out / "fig2d_sensitivity.png")
    save_figure(flight_figure(open4), out / "fig4_open_loop.png")
    save_figure(flight_figure(closed[10.0]), out / "fig5_closed_loop.png")
    walls["figures"] = time.perf_counter() - start
    summary = {
        "design": design,
        "seed": seed,
        "budgets": {"gait": budgets.gait, "pitch": budgets.pitch},
        "gait": gait,
        "pitch": pitch,
        "open_loop_4s": flight_metrics(open4),
        "closed_loop_4s": flight_metrics(closed[4.0], pitch0),
        "closed_loop_10s": flight_metrics(closed[10.0], pitch0),
        "wall_time_s": walls,
        "weight_N": float(
            base.physical.g_m_s2
            * (
                base.physical.body_mass_kg
                + 2 * base.physical.humerus_mass_kg
                + 2 * base.physical.radius_mass_kg
            )
        ),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "report.md").write_text(render_report(summary))
    return summary


def _fmt(v, digits=2) -> str:
    if v is None:
        return "—"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"
    return f"{v:.{digits}f}"


def render_report(s: dict) -> str:
    """The markdown report of a pipeline summary."""
    g, p = s["gait"]["parameters"], s["pitch"]["parameters"]
    l_ref = [v for k, v in g.items() if k != "pitch_deg"]
    o, c10 = s["open_loop_4s"], s["closed_loop_10s"]
    rows = [
        ("l_ref (mm)", _fmt(SEED["l_ref_mm"], 1), _fmt(l_ref, 2)),
        ("initial pitch θ_y (deg)", f"{SEED['pitch_deg']:.0f}", _fmt(g["pitch_deg"], 1)),
        (
            "mean velocity, last 10 wingbeats, open loop (m/s)",
            _fmt(SEED["mean_velocity_m_s"]),
            _fmt(o["mean_velocity_last_10_beats_m_s"]),
        ),
        ("open-loop pitch drift over 4 s (deg)", "slowly upwards", _fmt(o["pitch_drift_deg"], 1)),
        ("K_c (mm/deg)", _fmt(SEED["k_c"], 3), _fmt(list(p.values()), 3)),
        (
            "closed-loop settling time, 10 s (s)",
            f"≈ {SEED['settling_s']:.0f}",
            _fmt(c10.get("settling_s"), 2),
        ),
        (
            "closed-loop pitch error after the transient (deg rms)",
            "near 0 (pitch ≈ 33°)",
            _fmt(c10.get("pitch_error_after_transient_deg"), 1),
        ),
    ]
    lines = [
        f"# MIMIC reproduction: {s['design']}",
        "",
        "Made by `aerobat reproduce` (seed "
        f"{s['seed']}; budgets: gait {s['budgets']['gait']}, pitch {s['budgets']['pitch']} "
        "rollouts). Our KS geometry is a reconstruction (docs/designs.md), so our optimum differs "
        "from the seed's in value; nothing in the model is tuned to print the seed's numbers.",
        "",
        "| quantity | seed | ours |",
        "|---|---|---|",
        *[f"| {a} | {b} | {c} |" for a, b, c in rows],
        "",
        "## What the flights show",
        "",
    ]
    weight = s["weight_N"]
    lines += [
        f"- Open loop, 4 s ({o['status']}): mean lift {o['mean_lift_N']:.3f} N against a weight "
        f"of {weight:.3f} N, mean thrust (aero force along +x, W) {o['mean_thrust_N']:.3f} N; "
        f"pitch from {o['pitch_start_deg']:.1f}° to {o['pitch_end_deg']:.1f}° (wingbeat mean).",
        f"- Closed loop, 10 s ({c10['status']}): pitch settles within ±{SETTLE_BAND_DEG:g}° of "
        f"θ_y,ref = {g['pitch_deg']:.1f}° "
        + (
            f"after {c10['settling_s']:.2f} s"
            if c10.get("settling_s") is not None
            else "— it does not settle"
        )
        + f"; rms error after that {_fmt(c10.get('pitch_error_after_transient_deg'), 1)}°.",
    ]
    verdicts = []
    if o["mean_lift_N"] <= 0 or o["mean_thrust_N"] <= 0:
        verdicts.append(
            "the optimised open-loop gait does not give positive mean lift and "
            "thrust in our reconstruction"
        )
    if c10.get("settling_s") is None or c10["settling_s"] > 3.0:
        verdicts.append(
            "the closed loop does not hold the pitch within a few degrees of the "
            "reference within about 2 s"
        )
    if verdicts:
        lines += [
            "",
            "**Not reproduced:** " + "; ".join(verdicts) + ". These are reported as "
            "measured, not bent into the model.",
        ]
    lines += ["", "## Wall time", "", "| stage | s |", "|---|---|"]
    lines += [f"| {k} | {v:.1f} |" for k, v in s["wall_time_s"].items()]
    lines += [
        "",
        "Figures: `fig2c_wingbeat.png`, `fig2d_sensitivity.png`, `fig4_open_loop.png`, "
        "`fig5_closed_loop.png`; trajectories `*.h5`; optimiser folders `gait/`, `pitch/`.",
        "",
    ]
    return "\n".join(lines)
