"""``aerobat reproduce``: the seed's whole MIMIC pipeline on the trimmed robot, and its report.

trim at the seed's gait (load cell) → gait optimisation (seed eq. 21) → 4-s open-loop flight
→ its Floquet multipliers → pitch-gain optimisation (eq. 23) and K_c synthesis on the
linearised wingbeat map → 4-s and 10-s closed-loop flights with each K_c and their multipliers
→ figures (seed Figs. 2C, 2D, 4, 5; trim; multipliers) → ``report.md`` with the seed's numbers
beside ours. What the flights show is measured and reported, never asserted into the model.

Every stage writes its result into the output folder (atomically); ``resume=True`` reuses the
stages that are there (``aerobat reproduce --resume``), and continues an interrupted
optimisation from its checkpoint. ``should_stop`` (a signal handler's callback) stops the run
at the end of the stage in hand, with what was finished saved (:class:`PipelineInterrupted`).
"""

from __future__ import annotations

import cmath
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory, simulate
from aerobat.io import atomic_output, check_output_folder
from aerobat.optimize import Budget, gait_problem, make_evaluator, pitch_problem, run_cmaes
from aerobat.optimize.cmaes import Interrupted
from aerobat.optimize.problems import Weights

SEED = {
    "l_ref_mm": [7.8, 10.5, 6.2, 7.2],
    "pitch_deg": 33.0,
    "mean_velocity_m_s": [-1.52, 0.0, -0.96],
    "k_c": [0.42, -0.26, -0.38, -0.097],
    "settling_s": 2.0,
}
#: the seed's steady relative wind: its wind [−2, 0, 0] minus its mean velocity (m/s, W)
SEED_RELATIVE_WIND = (-0.48, 0.0, 0.96)
#: what the report checks (issue "Trim, and the seed's two results in kind")
CRITERIA = {
    "tumble_deg": 30.0,  # open loop: |θ − θ_y| stays below this all the way
    "descent_m_s": -2.0,  # open loop: mean v_z over the last 10 wingbeats at least this
    "periodic_m_s": 0.2,  # open loop: last 10 wingbeats' mean velocity vs the 10 before
    "rms_after_2s_deg": 3.0,  # closed loop: wingbeat-mean pitch error rms from 2 s on
    "max_after_3s_deg": 5.0,  # closed loop: wingbeat-mean pitch error from 3 s on
}
SETTLE_BAND_DEG = 5.0


@dataclass(frozen=True)
class Budgets:
    """Rollouts of each optimisation and the rollout lengths they cost."""

    gait: int = 320  # 0: no search, the seed's published gait and θ_y
    pitch: int = 240
    # the seed optimises over 1 s (§IV-A); on the calibrated robot the 1-s optimum (θ_y ≈ 0,
    # barely moving yet) tumbles after 2 s, so the gait is scored over the 4 s it must fly
    gait_t_end_s: float = 4.0
    # eq. 21's weights for the gait: Π·Π weighted 10× the scale match (w1 = 1e5, not 1e4) so
    # that a slow pitch/speed oscillation costs what a steady descent does; with 1e4 the optimum
    # is a near-hover whose forward speed swings 0.3 m/s over 3 s (not periodic over 4 s)
    gait_weights: Weights = field(default_factory=lambda: Weights(w1=1.0e5))
    pitch_t_end_s: float = 3.0  # long enough to see the transient settle (seed: ≈ 2 s)
    trim_fdc_bounds: bool = True  # also trim with each FDC at its bounds (8 more trims)
    trim_curves: bool = True  # the moment-against-pitch figure with each FDC at its bounds
    settle_beats: int = 20  # wingbeats before the Floquet analysis's Newton shooting
    # |K_c| bound of the pitch-gain search: the trimmed robot's FDC authority needs ≈ 2 mm/deg
    # (the seed's own K_c stays below 0.5 and leaves the calibrated robot ≈ 30° off θ_y,ref)
    kc_bound_mm_per_deg: float = 3.0
    # start both searches from the seed's published optimum (l_ref, θ_y; K_c) instead of the
    # middle of their boxes: what a short run needs to end anywhere useful
    start_at_seed: bool = False


#: a smoke run of every stage in about a minute: no gait search (the seed's published gait
#: and θ_y), 16 pitch-gain rollouts started at the seed's K_c
QUICK = Budgets(
    gait=0,
    pitch=16,
    gait_t_end_s=0.5,
    pitch_t_end_s=3.0,
    trim_fdc_bounds=False,
    trim_curves=False,
    settle_beats=5,
    start_at_seed=True,
)


# ---------------------------------------------------------------------------------------------
# What a flight shows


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


def _beats(traj: Trajectory, n: int, skip: int = 0) -> np.ndarray:
    """Mask of the samples in the n wingbeats that end ``skip`` wingbeats before the end."""
    t = traj["t"]
    period = 1.0 / traj.settings.control.flap_hz
    end = t[-1] - skip * period
    return (t > end - n * period + 1e-12) & (t <= end + 1e-12)


def flight_metrics(traj: Trajectory, pitch_ref_deg: float | None = None) -> dict:
    """What the report compares: mean velocity over the last ten wingbeats and the ten before,
    lift and thrust, pitch excursion and drift, and (closed loop) the pitch error."""
    t = traj["t"]
    period = 1.0 / traj.settings.control.flap_hz
    last, before = _beats(traj, 10), _beats(traj, 10, skip=10)
    pitch = np.degrees(traj["pitch"])
    smooth = cycle_mean(t, pitch, period)
    aero = traj["aero_force_W"]
    v = traj["v_W"]
    out = {
        "t_end_s": float(t[-1]),
        "status": traj.status,
        "reason": traj.reason,
        "mean_velocity_last_10_beats_m_s": v[last].mean(axis=0).tolist(),
        "mean_velocity_10_beats_before_m_s": v[before].mean(axis=0).tolist()
        if before.any()
        else None,
        "mean_lift_N": float(aero[last, 2].mean()),
        "mean_thrust_N": float(aero[last, 0].mean()),
        "pitch_start_deg": float(pitch[0]),
        "pitch_end_deg": float(smooth[last].mean()),
        "pitch_drift_deg": float(smooth[last].mean() - pitch[0]),
        "max_pitch_excursion_deg": float(np.max(np.abs(pitch - pitch[0]))),
    }
    if before.any():
        out["periodicity_m_s"] = float(
            np.linalg.norm(v[last].mean(axis=0) - v[before].mean(axis=0))
        )
    if pitch_ref_deg is not None:
        err = np.abs(smooth - pitch_ref_deg)
        t_settle = settling_time(t, err, SETTLE_BAND_DEG)
        out["settling_s"] = t_settle
        after2, after3 = t >= 2.0, t >= 3.0

        def rms(x):
            return (
                float(np.sqrt(np.mean((x[after2] - pitch_ref_deg) ** 2))) if after2.any() else None
            )

        # the criterion's: the wingbeat-mean pitch, what the stabiliser regulates; the raw pitch
        # adds the body's oscillation at the flapping frequency (± 8° at 10 Hz, open loop too)
        out["pitch_rms_after_2s_deg"] = rms(smooth)
        out["pitch_rms_after_2s_raw_deg"] = rms(pitch)
        out["pitch_max_after_3s_deg"] = float(err[after3].max()) if after3.any() else None
    return out


def open_loop_verdict(m: dict) -> dict[str, bool]:
    """The open-loop criteria (:data:`CRITERIA`) of a 4-s flight's metrics."""
    return {
        "no tumble": m["status"] == "ok" and m["max_pitch_excursion_deg"] <= CRITERIA["tumble_deg"],
        "bounded descent": m["mean_velocity_last_10_beats_m_s"][2] >= CRITERIA["descent_m_s"],
        "periodic": m.get("periodicity_m_s") is not None
        and m["periodicity_m_s"] <= CRITERIA["periodic_m_s"],
    }


def closed_loop_verdict(m: dict) -> dict[str, bool]:
    """The closed-loop criteria (:data:`CRITERIA`) of a 10-s flight's metrics."""
    rms, worst = m.get("pitch_rms_after_2s_deg"), m.get("pitch_max_after_3s_deg")
    return {
        "within 3° rms from 2 s": m["status"] == "ok"
        and rms is not None
        and rms <= CRITERIA["rms_after_2s_deg"],
        "within 5° from 3 s": m["status"] == "ok"
        and worst is not None
        and worst <= CRITERIA["max_after_3s_deg"],
    }


def drift_per_wingbeat(traj: Trajectory, pitch_orbit_deg: float, skip: int = 5) -> dict:
    """The flight's own multiplier: the pitch deviation from the orbit at the section (once
    per wingbeat), fitted after ``skip`` wingbeats by the second-order linear prediction
    d[k+2] = a d[k+1] + b d[k] (least squares), whose roots z² − a z − b = 0 are the multiplier
    pair of the mode that dominates the drift (a slow oscillatory mode gives a complex pair):
    what the Floquet analysis predicts as its dominant λ."""
    t = traj["t"]
    period = 1.0 / traj.settings.control.flap_hz
    k = np.arange(1, int(t[-1] / period + 1e-9) + 1)
    idx = np.searchsorted(t, k * period - 1e-9)
    idx = idx[idx < len(t)]
    dev = np.degrees(traj["pitch"][idx]) - pitch_orbit_deg
    out: dict = {"deviation_deg": dev.tolist()}
    d = dev[skip:]
    if len(d) >= 8 and np.ptp(d) > 0.0:
        (a, b), *_ = np.linalg.lstsq(np.c_[d[1:-1], d[:-2]], d[2:], rcond=None)
        z = np.roots([1.0, -a, -b])
        lam = complex(z[np.argmax(np.abs(z))])
        out["fitted_multiplier"] = [lam.real, abs(lam.imag)]
        out["fitted_abs"] = abs(lam)
        out["fitted_period_beats"] = (
            2 * math.pi / abs(cmath.phase(lam)) if abs(lam.imag) > 1e-12 else None
        )
    return out


# ---------------------------------------------------------------------------------------------
# The pipeline


class PipelineInterrupted(Exception):
    """A stop was asked for (a signal); the stages finished so far are saved in the folder."""


def _write_text(path: Path, text: str) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _stage(out: Path, name: str, resume: bool, compute: Callable[[], dict], log, stop) -> dict:
    """Run a stage, or reuse its saved result (``name``.json in out) when resuming."""
    path = out / f"{name}.json"
    if resume and path.is_file():
        log(f"{name}: reusing {path}")
        return json.loads(path.read_text())
    _check_stop(stop)
    start = time.perf_counter()
    result = compute()
    result["wall_s"] = time.perf_counter() - start
    _write_text(path, json.dumps(result, indent=2, default=float))
    return result


def _stability_json(design: str, settings: Settings, settle_beats: int) -> dict:
    """The longitudinal stability result as JSON, or ``{"error": why}`` when the wingbeat map
    fails near the orbit (a tumbling flight has no periodic orbit to linearise about)."""
    from aerobat.floquet import FloquetError
    from aerobat.stability import stability

    try:
        return stability(design, settings, symmetric=True, settle_beats=settle_beats).to_json()
    except FloquetError as err:
        return {"error": str(err)}


def _check_stop(stop) -> None:
    reason = stop() if stop is not None else None
    if reason:
        raise PipelineInterrupted(reason)


def _flight(out: Path, name: str, resume: bool, design: str, settings: Settings, log, stop):
    path = out / f"{name}.h5"
    if resume and path.is_file():
        log(f"{name}: reusing {path}")
        return Trajectory.load(path), None  # reused: no wall time of its own
    _check_stop(stop)
    start = time.perf_counter()
    traj = simulate(design, settings, should_stop=stop)
    if traj.status == "interrupted":
        raise PipelineInterrupted(traj.reason)
    traj.save(path, overwrite=True)
    return traj, time.perf_counter() - start


def _seed_gait(names: list[str]) -> dict:
    """The gait stage's result without a search: the seed's published l_ref and θ_y."""
    return {
        "status": "ok",
        "parameters": {
            **dict(zip(names, SEED["l_ref_mm"], strict=True)),
            "pitch_deg": SEED["pitch_deg"],
        },
        "cost": None,
        "evaluations": 0,
        "wall_time_s": 0.0,
        "source": "the seed's published optimum (no search)",
    }


def _optimise(
    problem, evaluator, folder: Path, budget: int, seed: int, resume: bool, stop, x0=None
) -> dict:
    """CMA-ES into ``folder``: reuse a finished result when resuming, continue an interrupted
    run from its checkpoint, or start afresh."""
    result = folder / "result.json"
    if resume and result.is_file():
        done = json.loads(result.read_text())
        if done.get("status", "ok") == "ok":
            return done
    _check_stop(stop)
    try:
        return run_cmaes(
            problem,
            evaluator,
            folder,
            Budget(evaluations=budget),
            seed=seed,
            x0=x0,
            resume=resume and (folder / "run.json").is_file(),
            should_stop=stop,
            overwrite=True,
        )
    except Interrupted as err:
        raise PipelineInterrupted(str(err) or "interrupted") from None


#: what the pipeline writes into its folder (a fresh run with --force removes these first)
ARTEFACTS = ("gait", "pitch", "*.json", "*.h5", "*.png", "report.md")


def clear_artefacts(out: Path) -> None:
    """Remove a previous run's files from ``out`` (only those the pipeline writes)."""
    import shutil

    for pattern in ARTEFACTS:
        for path in Path(out).glob(pattern):
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()


def run_pipeline(
    out_dir: str | Path,
    design: str = "mimic",
    budgets: Budgets | None = None,
    workers: int | None = None,
    ray: str | None = None,
    seed: int = 1,
    base: Settings | None = None,
    log: Callable[[str], None] = print,
    resume: bool = False,
    should_stop: Callable[[], str | None] | None = None,
) -> dict:
    """Run every stage (or reuse the saved ones when ``resume``) and write the figures, the
    results and ``report.md`` into ``out_dir``.

    Raises
    ------
    PipelineInterrupted
        When ``should_stop`` gives a reason: at the end of the stage in hand (a generation of
        an optimisation, a piece of a flight), with the finished stages saved.
    """
    from aerobat import analysis
    from aerobat.stability import synthesize_kc
    from aerobat.trim import trim

    budgets = budgets or Budgets()
    out = Path(out_dir)
    check_output_folder(out, ("summary.json", "report.md"))
    out.mkdir(parents=True, exist_ok=True)
    base = base or Settings()
    names = list(load_design(design).fdcs)
    seed_gait = dict(zip(names, SEED["l_ref_mm"], strict=True))
    walls: dict[str, float] = {}
    stop = should_stop

    def timed(label, fn):
        start = time.perf_counter()
        value = fn()
        # a stage reused by --resume keeps the wall time it was computed in
        saved = value.get("wall_s", value.get("wall_time_s")) if isinstance(value, dict) else None
        walls[label] = saved if saved is not None else time.perf_counter() - start
        return value

    log("the seed's gait, open loop 4 s (the calibration's flight)")
    seed_flight, walls["the seed's gait, open loop (4 s)"] = _flight(
        out,
        "seed_gait_open_loop_4s",
        resume,
        design,
        base.with_overrides(
            control={"controller": "open", "fdc_ref_mm": seed_gait},
            sim={"t_end_s": 4.0, "pitch_deg": SEED["pitch_deg"]},
        ),
        log,
        stop,
    )
    seed_metrics = flight_metrics(seed_flight)
    own_wind = tuple(
        float(w)
        for w in np.asarray(base.aero.wind_m_s) - seed_metrics["mean_velocity_last_10_beats_m_s"]
    )
    log("trim at the seed's gait in the relative wind of its own flight (load cell)")
    trim_seed = timed(
        "trim (seed's gait, its flight's wind)",
        lambda: _stage(
            out,
            "trim_seed_gait",
            resume,
            lambda: trim(
                design,
                base,
                wind_m_s=own_wind,
                fdc_mm=seed_gait,
                fdc_bounds=budgets.trim_fdc_bounds,
            ).to_json(),
            log,
            stop,
        ),
    )
    log("trim at the seed's gait in the seed's relative wind (load cell)")
    trim_seed_wind = timed(
        "trim (seed's gait, seed's wind)",
        lambda: _stage(
            out,
            "trim_seed_gait_seed_wind",
            resume,
            lambda: trim(
                design, base, wind_m_s=SEED_RELATIVE_WIND, fdc_mm=seed_gait, fdc_bounds=False
            ).to_json(),
            log,
            stop,
        ),
    )
    evaluator = make_evaluator(workers, ray)
    try:
        if budgets.gait == 0:
            log("gait: the seed's published l_ref and θ_y (no search)")
        else:
            log(f"gait optimisation: {budgets.gait} rollouts of {budgets.gait_t_end_s:g} s")
        gait_base = base.with_overrides(
            control={"controller": "open"}, sim={"t_end_s": budgets.gait_t_end_s}
        )
        gait = timed(
            "gait optimisation",
            lambda: (
                _seed_gait(names)
                if budgets.gait == 0
                else _optimise(
                    gait_problem(design, gait_base, budgets.gait_weights),
                    evaluator,
                    out / "gait",
                    budgets.gait,
                    seed,
                    resume,
                    stop,
                    x0=[*SEED["l_ref_mm"], SEED["pitch_deg"]] if budgets.start_at_seed else None,
                )
            ),
        )
        params = dict(gait["parameters"])
        pitch0 = params.pop("pitch_deg")
        gait_settings = base.with_overrides(
            control={"controller": "open", "fdc_ref_mm": params}, sim={"pitch_deg": pitch0}
        )
        log("open-loop flight, 4 s")
        open4, walls["open-loop flight (4 s)"] = _flight(
            out,
            "open_loop_4s",
            resume,
            design,
            gait_settings.with_overrides(sim={"t_end_s": 4.0}),
            log,
            stop,
        )
        log("Floquet multipliers of the open-loop gait")
        stab_open = timed(
            "stability (open loop)",
            lambda: _stage(
                out,
                "stability_open",
                resume,
                lambda: _stability_json(design, gait_settings, budgets.settle_beats),
                log,
                stop,
            ),
        )
        log(f"pitch-gain optimisation: {budgets.pitch} rollouts of {budgets.pitch_t_end_s:g} s")
        pitch_base = gait_settings.with_overrides(control={"pitch_ref_deg": pitch0})
        pitch = timed(
            "pitch-gain optimisation (CMA-ES)",
            lambda: _optimise(
                pitch_problem(
                    design,
                    pitch_base.with_overrides(sim={"t_end_s": budgets.pitch_t_end_s}),
                    kc_bound_mm_per_deg=budgets.kc_bound_mm_per_deg,
                ),
                evaluator,
                out / "pitch",
                budgets.pitch,
                seed,
                resume,
                stop,
                x0=SEED["k_c"] if budgets.start_at_seed else None,
            ),
        )
    finally:
        evaluator.close()
    log("K_c synthesis on the linearised wingbeat map")
    synth = timed(
        "K_c synthesis (LQR)",
        lambda: _stage(
            out,
            "synthesis",
            resume,
            lambda: synthesize_kc(
                design, gait_settings, settle_beats=budgets.settle_beats
            ).to_json(),
            log,
            stop,
        ),
    )
    gains = {
        "CMA-ES": tuple(pitch["parameters"].values()),
        "synthesis": tuple(synth["kc_mm_per_deg"].values()),
    }
    closed: dict[str, dict] = {}
    for label, kc in gains.items():
        tag = "cmaes" if label == "CMA-ES" else "synth"
        loop = pitch_base.with_overrides(control={"controller": "pitch", "kc_mm_per_deg": kc})
        if tag == "synth":  # the synthesis designed K_c about its own θ_y,ref: fly it there
            loop = loop.with_overrides(control={"pitch_ref_deg": synth["pitch_ref_deg"]})
        for t_end in (4.0, 10.0):
            log(f"closed-loop flight, {t_end:g} s, K_c by {label}")
            traj, walls[f"closed-loop flight ({t_end:g} s, {label})"] = _flight(
                out,
                f"closed_loop_{tag}_{t_end:g}s",
                resume,
                design,
                loop.with_overrides(sim={"t_end_s": t_end}),
                log,
                stop,
            )
            closed[f"{tag}_{t_end:g}"] = {"traj": traj}
        log(f"Floquet multipliers of the closed loop, K_c by {label}")
        closed[f"{tag}_stability"] = timed(
            f"stability (closed loop, {label})",
            lambda loop=loop, tag=tag: _stage(
                out,
                f"stability_closed_{tag}",
                resume,
                lambda: _stability_json(design, loop, budgets.settle_beats),
                log,
                stop,
            ),
        )
    log("figures")
    _check_stop(stop)
    start = time.perf_counter()
    _figures(out, design, base, seed_gait, own_wind, open4, closed, stab_open, analysis, budgets)
    walls["figures"] = time.perf_counter() - start
    ph = base.physical
    summary = {
        "design": design,
        "seed": seed,
        "budgets": asdict(budgets),
        "criteria": CRITERIA,
        "settings": {
            "body_mass_kg": ph.body_mass_kg,
            "humerus_mass_kg": ph.humerus_mass_kg,
            "radius_mass_kg": ph.radius_mass_kg,
            "planform": base.planform.model_dump(exclude_none=True),
            "body_inertia_kgm2": list(ph.body_inertia_kgm2),
        },
        "seed_gait_open_loop_4s": seed_metrics,
        "trim_seed_gait": trim_seed,
        "trim_seed_gait_seed_wind": trim_seed_wind,
        "gait": gait,
        "open_loop_4s": flight_metrics(open4),
        "stability_open": stab_open,
        "drift": (
            drift_per_wingbeat(open4, stab_open["orbit"]["pitch_deg"])
            if "orbit" in stab_open
            else {}
        ),
        "pitch": pitch,
        "synthesis": synth,
        "closed_loop": {
            tag: {
                "k_c_mm_per_deg": list(gains[label]),
                "pitch_ref_deg": closed[f"{tag}_10"]["traj"].settings.control.pitch_ref_deg,
                "flight_4s": flight_metrics(
                    closed[f"{tag}_4"]["traj"],
                    closed[f"{tag}_4"]["traj"].settings.control.pitch_ref_deg,
                ),
                "flight_10s": flight_metrics(
                    closed[f"{tag}_10"]["traj"],
                    closed[f"{tag}_10"]["traj"].settings.control.pitch_ref_deg,
                ),
                "stability": closed[f"{tag}_stability"],
            }
            for label, tag in (("CMA-ES", "cmaes"), ("synthesis", "synth"))
        },
        "pitch_ref_deg": pitch0,
        "wall_time_s": walls,
        "weight_N": float(
            ph.g_m_s2 * (ph.body_mass_kg + 2 * (ph.humerus_mass_kg + ph.radius_mass_kg))
        ),
    }
    _write_text(out / "summary.json", json.dumps(summary, indent=2, default=float))
    _write_text(out / "report.md", render_report(summary))
    return summary


def _figures(
    out, design, base, seed_gait, wind, open4, closed, stab_open, analysis, budgets
) -> None:
    from aerobat.plots import save_figure, sensitivity_figure, wingbeat_figure
    from aerobat.plots.flight import flight_figure
    from aerobat.plots.stability import multipliers_figure
    from aerobat.plots.trim import trim_figure
    from aerobat.trim import moment_curves

    wl = analysis.wing_linkages(load_design(design))
    save_figure(wingbeat_figure(analysis.sweep_wing(wl)), out / "fig2c_wingbeat.png")
    save_figure(sensitivity_figure(analysis.fdc_sensitivity(wl)), out / "fig2d_sensitivity.png")
    save_figure(flight_figure(open4), out / "fig4_open_loop.png")
    save_figure(flight_figure(closed["cmaes_10"]["traj"]), out / "fig5_closed_loop.png")
    save_figure(flight_figure(closed["synth_10"]["traj"]), out / "fig5_closed_loop_synthesis.png")
    curves = moment_curves(
        design, base, wind_m_s=wind, fdc_mm=seed_gait, bounds=budgets.trim_curves
    )
    save_figure(
        trim_figure(curves, f"{design}: the seed's gait, relative wind {_fmt(list(wind))} m/s"),
        out / "fig_trim.png",
    )
    save_figure(
        multipliers_figure(
            {
                label: res
                for label, res in (
                    ("open loop", stab_open),
                    ("K_c by CMA-ES", closed["cmaes_stability"]),
                    ("K_c by synthesis", closed["synth_stability"]),
                )
                if "error" not in res
            }
        ),
        out / "fig_multipliers.png",
    )


# ---------------------------------------------------------------------------------------------
# The report


def _drift_text(so: dict, dr: dict) -> str:
    """The open-loop multipliers against the 4-s flight's own (``drift_per_wingbeat``)."""
    if "error" in so:
        return "Open loop: no periodic orbit to linearise about."
    lam = complex(*so["multipliers"][0])
    period = 2 * math.pi / abs(cmath.phase(lam)) if abs(lam.imag) > 1e-12 else None
    text = (
        f"Open loop, the dominant multiplier is λ = {lam.real:.4f} ± {abs(lam.imag):.4f}i "
        f"(|λ| = {abs(lam):.4f}"
        + (f", a period of {period:.1f} wingbeats" if period else "")
        + f"; mode: {so['modes'][0]}); the mode with most pitch has |λ| = "
        f"{so['pitch_mode']['abs']:.4f}. "
    )
    if "fitted_abs" not in dr:
        return text + "The 4-s flight is too short to fit its own multiplier."
    fp = dr.get("fitted_period_beats")
    return text + (
        "The 4-s flight's pitch deviations from the orbit, once per wingbeat, fit "
        f"λ = {dr['fitted_multiplier'][0]:.4f} ± {dr['fitted_multiplier'][1]:.4f}i "
        f"(|λ| = {dr['fitted_abs']:.4f}"
        + (f", a period of {fp:.1f} wingbeats" if fp else "")
        + "): over 10 wingbeats the envelope grows by "
        f"{dr['fitted_abs'] ** 10:.3f} in flight against {abs(lam) ** 10:.3f} predicted."
    )


def _st(result: dict, text: Callable[[dict], str]) -> str:
    """A stability result's table cell: ``text(result)``, or "—" when it was not computed."""
    return "—" if "error" in result else text(result)


def _fmt(v, digits=2) -> str:
    if v is None:
        return "—"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"
    return f"{v:.{digits}f}"


def _yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def render_report(s: dict) -> str:
    """The markdown report of a pipeline summary."""
    g = s["gait"]["parameters"]
    b = s["budgets"]
    l_ref = [v for k, v in g.items() if k != "pitch_deg"]
    o = s["open_loop_4s"]
    cm, sy = s["closed_loop"]["cmaes"], s["closed_loop"]["synth"]
    c10 = cm["flight_10s"]
    tr, trw = s["trim_seed_gait"], s["trim_seed_gait_seed_wind"]
    sf = s["seed_gait_open_loop_4s"]
    sv = open_loop_verdict(sf)
    rows = [
        ("l_ref (mm)", _fmt(SEED["l_ref_mm"], 1), _fmt(l_ref, 2)),
        ("initial pitch θ_y (deg, nose-down)", f"{SEED['pitch_deg']:.0f}", _fmt(g["pitch_deg"], 1)),
        (
            "mean velocity, last 10 wingbeats, open loop (m/s)",
            _fmt(SEED["mean_velocity_m_s"]),
            _fmt(o["mean_velocity_last_10_beats_m_s"]),
        ),
        ("open-loop pitch drift over 4 s (deg)", "slowly drifting", _fmt(o["pitch_drift_deg"], 1)),
        ("K_c (mm/deg), CMA-ES", _fmt(SEED["k_c"], 3), _fmt(cm["k_c_mm_per_deg"], 3)),
        ("K_c (mm/deg), synthesis", "—", _fmt(sy["k_c_mm_per_deg"], 3)),
        (
            "closed-loop settling time, 10 s (s)",
            f"≈ {SEED['settling_s']:.0f}",
            _fmt(c10.get("settling_s"), 2),
        ),
        (
            "closed-loop pitch error from 2 s (deg rms, wingbeat mean)",
            "near 0 (pitch ≈ 33°)",
            _fmt(c10.get("pitch_rms_after_2s_deg"), 2),
        ),
    ]
    lines = [
        f"# MIMIC reproduction: {s['design']}",
        "",
        f"Made by `aerobat reproduce` (seed {s['seed']}; budgets: gait "
        + (
            f"{b['gait']} rollouts of {b['gait_t_end_s']:g} s with eq. 21's weights w1 = "
            f"{b['gait_weights']['w1']:g}, w2 = {b['gait_weights']['w2']:g}"
            if b["gait"]
            else "none, the seed's published l_ref and θ_y"
        )
        + f"; pitch {b['pitch']} rollouts of {b['pitch_t_end_s']:g} s, "
        f"|K_c| ≤ {b['kc_bound_mm_per_deg']:g} mm/deg). Our KS geometry is a "
        "reconstruction "
        "(docs/designs.md) and the masses and planform placement the seed leaves open are "
        "calibrated to trim (below), so our optimum differs from the seed's in value; nothing "
        "in the model is tuned to print the seed's numbers. Pitch is positive nose-down.",
        "",
        "| quantity | seed | ours |",
        "|---|---|---|",
        *[f"| {a} | {b} | {c} |" for a, b, c in rows],
        "",
        "## The seed's gait on the calibrated robot",
        "",
        f"Open loop, 4 s from θ_y = {SEED['pitch_deg']:.0f}° (the calibration's flight, "
        "tools/calibrate_trim.py): pitch "
        f"{sf['pitch_start_deg']:.1f}° → {sf['pitch_end_deg']:.1f}° (wingbeat mean), largest "
        f"excursion {sf['max_pitch_excursion_deg']:.1f}°, mean velocity over the last 10 "
        f"wingbeats {_fmt(sf['mean_velocity_last_10_beats_m_s'])} m/s (seed "
        f"{_fmt(SEED['mean_velocity_m_s'])}), periodic to "
        f"{_fmt(sf.get('periodicity_m_s'), 3)} m/s. "
        f"No tumble: {_yes(sv['no tumble'])}; bounded descent: {_yes(sv['bounded descent'])}; "
        f"periodic: {_yes(sv['periodic'])}.",
        "",
        "**Trim** (load cell: clamped, wingbeat-mean moments about the CoM, `aerobat trim`; "
        f"fig_trim.png) at the seed's gait in that flight's relative wind {_fmt(tr['wind_m_s'])} "
        f"m/s; in the seed's own steady relative wind {list(SEED_RELATIVE_WIND)} m/s (its wind "
        "minus its mean velocity) the trim pitch is "
        + (
            f"{trw['trim_pitch_deg']:.1f}°."
            if trw["trim_pitch_deg"] is not None
            else f"not found in [{trw['pitch_range_deg'][0]:g}°, {trw['pitch_range_deg'][1]:g}°]."
        ),
        "",
        "| quantity | value |",
        "|---|---|",
        f"| trim pitch θ* (deg, nose-down) | {_fmt(tr['trim_pitch_deg'], 2)} |",
        f"| stiffness dM/dθ (N·m/deg, negative restores) | {_fmt(tr['dM_dpitch_Nm_per_deg'], 6)} |",
        f"| lift / weight at θ* (N) | {_fmt(tr['lift_N'], 4)} / {tr['weight_N']:.4f} |",
        f"| thrust at θ* (N) | {_fmt(tr['thrust_N'], 4)} |",
    ]
    for name, a in tr["dM_dfdc_Nm_per_mm"].items():
        lo, hi = tr["trim_at_fdc_bounds_deg"].get(name, [None, None])
        lines.append(
            f"| FDC {name}: authority dM/dl (N·m/mm); trim at its min … max (deg) | "
            f"{a:.3e}; {_fmt(lo, 1)} … {_fmt(hi, 1)} |"
        )
    st = s["settings"]
    lines += [
        "",
        "Calibrated values (tools/calibrate_trim.py, docs/designs.md): "
        f"body {1e3 * st['body_mass_kg']:.2f} g, "
        f"humerus {1e3 * st['humerus_mass_kg']:.2f} g, radius {1e3 * st['radius_mass_kg']:.2f} g, "
        f"planform {st['planform']}, body inertia {st['body_inertia_kgm2']} kg·m².",
        "",
        "## What the flights show",
        "",
    ]
    weight = s["weight_N"]
    ov = open_loop_verdict(o)
    lines += [
        f"- **Open loop, 4 s** ({o['status']}): pitch from {o['pitch_start_deg']:.1f}° to "
        f"{o['pitch_end_deg']:.1f}° (wingbeat mean), largest excursion "
        f"{o['max_pitch_excursion_deg']:.1f}°; mean velocity over the last 10 wingbeats "
        f"{_fmt(o['mean_velocity_last_10_beats_m_s'])} m/s, the 10 before "
        f"{_fmt(o['mean_velocity_10_beats_before_m_s'])} m/s; mean lift {o['mean_lift_N']:.3f} N "
        f"(weight {weight:.3f} N), thrust {o['mean_thrust_N']:.3f} N.",
        f"  No tumble (|θ − θ_y| ≤ {CRITERIA['tumble_deg']:g}°): {_yes(ov['no tumble'])}; bounded "
        f"descent (v_z ≥ {CRITERIA['descent_m_s']:g} m/s): {_yes(ov['bounded descent'])}; "
        f"periodic (within {CRITERIA['periodic_m_s']:g} m/s): {_yes(ov['periodic'])}.",
    ]
    for label, c in (("CMA-ES", cm), ("synthesis", sy)):
        f10 = c["flight_10s"]
        cv = closed_loop_verdict(f10)
        lines.append(
            f"- **Closed loop, 10 s, K_c by {label}** ({f10['status']}): settles within "
            f"±{SETTLE_BAND_DEG:g}° of θ_y,ref = {c.get('pitch_ref_deg', s['pitch_ref_deg']):.1f}° "
            + (
                f"after {f10['settling_s']:.2f} s"
                if f10.get("settling_s") is not None
                else "— never"
            )
            + f"; error from 2 s {_fmt(f10.get('pitch_rms_after_2s_deg'), 2)}° rms of the "
            f"wingbeat mean ({_fmt(f10.get('pitch_rms_after_2s_raw_deg'), 2)}° of the raw pitch, "
            "which adds the body's oscillation at the flapping frequency), "
            f"from 3 s at most "
            f"{_fmt(f10.get('pitch_max_after_3s_deg'), 2)}° (wingbeat mean). "
            f"Within 3° rms from 2 s: {_yes(cv['within 3° rms from 2 s'])}; within 5° from 3 s: "
            f"{_yes(cv['within 5° from 3 s'])}."
        )
    so = s["stability_open"]
    stabs = (so, cm["stability"], sy["stability"])
    dr = s["drift"]
    lines += [
        "",
        "## Stability of the wingbeat (Floquet multipliers)",
        "",
        "Longitudinal (symmetric) wingbeat map, periodic orbit by Levenberg–Marquardt "
        "shooting from the flight (docs/stability.md; fig_multipliers.png).",
        "",
        "| | open loop | K_c by CMA-ES | K_c by synthesis |",
        "|---|---|---|---|",
        "| strip model | "
        + " | ".join(_st(x, lambda r: r.get("model", "seed")) for x in stabs)
        + " |",
        "| orbit residual (scaled) | "
        + " | ".join(_st(x, lambda r: f"{r['orbit_residual']:.1e}") for x in stabs)
        + " |",
        "| orbit converged (to 1e-8) | "
        + " | ".join(_st(x, lambda r: "yes" if r["converged"] else "no") for x in stabs)
        + " |",
        "| first guess (method: docs/stability.md) | "
        + " | ".join(_st(x, lambda r: r.get("first_guess", "—")) for x in stabs)
        + " |",
        "| l_ref at an FDC bound (share of the orbit) | "
        + " | ".join(
            _st(
                x,
                lambda r: (
                    "—"
                    if r.get("saturation") is None
                    else f"{100 * r['saturation']['fraction']:.0f} %"
                ),
            )
            for x in stabs
        )
        + " |",
        "| max abs(λ) | "
        + " | ".join(_st(x, lambda r: f"{r['max_abs']:.4f}") for x in stabs)
        + " |",
        "| pitch mode λ | "
        + " | ".join(
            _st(x, lambda r: "{:+.4f} {:+.4f}i".format(*r["pitch_mode"]["multiplier"]))
            for x in stabs
        )
        + " |",
        "| wall time (s) | " + " | ".join(f"{x['wall_s']:.1f}" for x in stabs) + " |",
        "",
        *[
            f"Not computed ({label}): {x['error']}."
            for label, x in zip(
                ("open loop", "K_c by CMA-ES", "K_c by synthesis"), stabs, strict=True
            )
            if "error" in x
        ],
        "",
        _drift_text(so, dr),
        "",
        "## K_c: synthesis against CMA-ES",
        "",
        "| | CMA-ES (`optimize pitch`) | synthesis (`synthesize kc`) |",
        "|---|---|---|",
        f"| K_c (mm/deg) | {_fmt(cm['k_c_mm_per_deg'], 3)} | {_fmt(sy['k_c_mm_per_deg'], 3)} |",
        "| closed-loop max abs(λ) (kernel) | "
        + " | ".join(_st(x["stability"], lambda r: f"{r['max_abs']:.4f}") for x in (cm, sy))
        + " |",
        f"| 10-s settling (s) | {_fmt(cm['flight_10s'].get('settling_s'))} | "
        f"{_fmt(sy['flight_10s'].get('settling_s'))} |",
        "| pitch error from 2 s (deg rms) | "
        f"{_fmt(cm['flight_10s'].get('pitch_rms_after_2s_deg'))} | "
        f"{_fmt(sy['flight_10s'].get('pitch_rms_after_2s_deg'))} |",
        f"| wall time (s) | {s['pitch'].get('wall_time_s', 0.0):.1f} | "
        f"{s['synthesis']['wall_s']:.1f} |",
        "",
        "## Wall time",
        "",
        "| stage | s |",
        "|---|---|",
        *[
            f"| {k} | {'reused' if v is None else f'{v:.1f}'} |"
            for k, v in s["wall_time_s"].items()
        ],
        "",
        "Figures: `fig2c_wingbeat.png`, `fig2d_sensitivity.png`, `fig4_open_loop.png`, "
        "`fig5_closed_loop.png` (K_c by CMA-ES), `fig5_closed_loop_synthesis.png`, "
        "`fig_trim.png`, `fig_multipliers.png`; trajectories `*.h5`; optimiser folders "
        "`gait/`, `pitch/`; every stage's numbers in `*.json` and `summary.json`.",
        "",
    ]
    return "\n".join(lines)
