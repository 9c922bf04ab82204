"""A virtual load cell: the bench test the lab runs on the real robot (issue "a wing that flaps
like the lab's").

The body is clamped at a given attitude (``Settings.sim.clamped``: the model with the body's
six degrees of freedom removed, in the same compiled kernel as a free flight), the wings flap,
the wind blows; after a spin-up the aerodynamic force and moment are averaged over whole
wingbeats. In a periodic steady state the wings' inertial forces and the moment of their weight
about the cycle-mean CoM average to zero over a wingbeat, so these means are what the clamp
feels from the air, the numbers that decide whether the robot can carry and trim itself::

    F̄_W  = mean of Σ df over N wingbeats                       (W; lift = F̄_z, thrust = F̄_x)
    M̄_B  = mean of Σ r × df − c̄_B × F̄_B                         (B, about the cycle-mean CoM c̄)

with r the strip points from the body origin and ``F̄_B = R_WBᵀ F̄_W``. Pitch moments are about
body y: with pitch positive nose-down (docs/model.md), M̄_B[1] > 0 pitches the nose down.

:func:`loadcell` measures one setting; :func:`loadcell_sweep` one variable over values, in
parallel (threads over the one compiled kernel, as :func:`aerobat.flight.simulate_batch`).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from aerobat import limits
from aerobat import sim as S
from aerobat.design import Design, DesignError, as_design
from aerobat.design.settings import Settings
from aerobat.dynamics import STATUS_OK
from aerobat.metrics import wingbeat_period_s, wingbeat_steps
from aerobat.outcome import FlightFailed
from aerobat.so3 import rot_y

SPINUP_BEATS = 5  # wingbeats before the measurement: the crank settles in ≈ 0.1 s (kd1 = 50/s)

#: name -> (units, description) of every number of a load-cell result (its JSON keys)
RESULTS = {
    "design": ("", "design name"),
    "pitch_deg": ("deg", "clamped pitch θ_y, positive nose-down"),
    "wind_m_s": ("m/s", "true wind v_∞, W"),
    "fdc_mm": ("mm", "FDC lengths by name (the references the FDC loops hold)"),
    "flap_hz": ("Hz", "flapping frequency"),
    "beats": ("1", "wingbeats averaged"),
    "spinup_s": ("s", "time flapped before the average"),
    "force_W": ("N", "cycle-mean aerodynamic force, W"),
    "moment_B": ("N m", "cycle-mean aerodynamic moment about the cycle-mean CoM, B"),
    "lift_N": ("N", "force_W z"),
    "thrust_N": ("N", "force_W x"),
    "weight_N": ("N", "robot weight, m g"),
    "com_B_m": ("m", "cycle-mean robot CoM from the body origin, B"),
    "dt_s": ("s", "RK4 step of the run: sim.dt_s, or the automatic one (aerobat.steps)"),
}


@dataclass(frozen=True)
class LoadCell:
    """One load-cell measurement (:data:`RESULTS`, SI units)."""

    design: str
    pitch_deg: float
    wind_m_s: tuple[float, float, float]
    fdc_mm: dict[str, float]
    flap_hz: float
    beats: int
    spinup_s: float
    force_W: np.ndarray
    moment_B: np.ndarray
    weight_N: float
    com_B_m: np.ndarray
    dt_s: float = math.nan

    @property
    def lift_N(self) -> float:
        return float(self.force_W[2])

    @property
    def thrust_N(self) -> float:
        return float(self.force_W[0])

    def to_json(self) -> dict:
        """The JSON object ``aerobat loadcell --json`` prints (keys: :data:`RESULTS`)."""
        out = {}
        for key in RESULTS:
            value = getattr(self, key)
            out[key] = value.tolist() if isinstance(value, np.ndarray) else value
        out["wind_m_s"] = list(self.wind_m_s)
        return out


def clamped_settings(
    settings: Settings,
    pitch_deg: float | None = None,
    wind_m_s=None,
    fdc_mm: dict[str, float] | None = None,
    flap_hz: float | None = None,
) -> Settings:
    """The settings of a clamped run: open loop at the FDC references, the given attitude,
    wind and frequency (None keeps the settings' own)."""
    control = {"controller": "open", "flap_hz": flap_hz}
    if fdc_mm:
        control["fdc_ref_mm"] = {**settings.control.fdc_ref_mm, **fdc_mm}
    return settings.with_overrides(
        sim={"clamped": True, "pitch_deg": pitch_deg},
        aero={"wind_m_s": None if wind_m_s is None else tuple(float(w) for w in wind_m_s)},
        control=control,
    )


def loadcell(
    design: Design | str,
    settings: Settings | None = None,
    *,
    pitch_deg: float | None = None,
    wind_m_s=None,
    fdc_mm: dict[str, float] | None = None,
    flap_hz: float | None = None,
    beats: int = 5,
    spinup_beats: int = SPINUP_BEATS,
) -> LoadCell:
    """Clamp the body, flap, and average the aerodynamic loads over ``beats`` wingbeats.

    Parameters
    ----------
    design
        A :class:`Design` or a shipped name / path.
    settings
        Everything else (default: the seed's conditions); ``pitch_deg``, ``wind_m_s`` (3,) m/s
        in W, ``fdc_mm`` ({name: mm}, within the design's bounds) and ``flap_hz`` override it.
    beats, spinup_beats
        Wingbeats averaged, after ``spinup_beats`` from rest.

    Raises
    ------
    DesignError
        For bad settings (an FDC outside its bounds, a non-positive beat count).
    FlightFailed
        If the clamped run fails (a KS loop that cannot close, a rod past its limit): an
        answer, not bad input (a ``RuntimeError``, :class:`aerobat.outcome.AnswerIsNo`).
    """
    if beats < 1 or spinup_beats < 0:
        raise DesignError(
            f"beats = {beats}, spinup_beats = {spinup_beats}: average over at least one "
            "wingbeat after a non-negative spin-up"
        )
    design = as_design(design)
    s = clamped_settings(settings or Settings(), pitch_deg, wind_m_s, fdc_mm, flap_hz)
    f = s.control.flap_hz
    # the wingbeat window of aerobat.metrics: whole wingbeats of steps, after the spin-up
    period = wingbeat_period_s(f)
    packed = S.pack_model(design, s)
    dt = packed.dt
    check_work(packed, beats, spinup_beats)
    n_spin = wingbeat_steps(period, dt, spinup_beats)
    n_avg = wingbeat_steps(period, dt, beats)
    m = packed.model
    _, status, _, y, r, q1 = S.rollout(
        m, packed.y0, packed.r0, packed.q1_0, dt, n_spin, max(n_spin, 1), 0.0, False
    )
    if status == STATUS_OK:
        samples, status, _, y, r, q1 = S.rollout(m, y, r, q1, dt, n_avg, 1, n_spin * dt, False)
    if status != STATUS_OK:
        raise FlightFailed(
            f"the clamped run of {design.name} failed: {S.failure_reason(packed, status, y, q1)} "
            f"(pitch {s.sim.pitch_deg:g}°, FDCs {s.control.fdc_ref_mm or 'nominal'})"
        )
    r_wb = rot_y(math.radians(s.sim.pitch_deg))
    force_w = samples[:, S.C_AERO : S.C_AERO + 3].mean(axis=0)
    force_b = r_wb.T @ force_w
    com_b = r_wb.T @ (
        samples[:, S.C_COM : S.C_COM + 3].mean(axis=0) - samples[0, S.C_X : S.C_X + 3]
    )
    moment_o = samples[:, S.C_AERO_M : S.C_AERO_M + 3].mean(axis=0)
    ph = s.physical
    mass = ph.body_mass_kg + 2 * (ph.humerus_mass_kg + ph.radius_mass_kg)
    fdc_m = m.fdc[0]
    return LoadCell(
        design=design.name,
        pitch_deg=float(s.sim.pitch_deg),
        wind_m_s=tuple(float(w) for w in s.aero.wind_m_s),
        fdc_mm={n: float(1e3 * v) for n, v in zip(packed.fdc_names, fdc_m, strict=True)},
        flap_hz=float(f),
        beats=int(beats),
        spinup_s=n_spin * dt,
        force_W=force_w,
        moment_B=moment_o - np.cross(com_b, force_b),
        weight_N=float(mass * ph.g_m_s2),
        com_B_m=com_b,
        dt_s=float(dt),
    )


def check_work(packed: S.Packed, beats: int, spinup_beats: int, runs: int = 1) -> int:
    """The RK4 steps of ``runs`` load-cell measurements of a packed clamped model, refused
    above the limits of :mod:`aerobat.limits` before any step: a wingbeat of at most
    ``MAX_WINGBEAT_STEPS`` (a frequency not too low for the step), all the wingbeats of all
    the runs at most ``MAX_RK4_STEPS``, the averaged samples (kept at every step) within
    ``MAX_MEMORY_BYTES``.

    Raises
    ------
    aerobat.limits.LimitError
        Naming ``control.flap_hz``, ``beats`` and ``spinup_beats``.
    """
    f = packed.settings.control.flap_hz
    if f > 0:
        per_beat = limits.check_wingbeat(f, packed.dt)
    else:
        per_beat = wingbeat_steps(wingbeat_period_s(f), packed.dt)
    steps = per_beat * (beats + spinup_beats) * runs
    of = f"{runs} measurements" if runs > 1 else "a measurement"
    limits.refuse_above(
        steps,
        "MAX_RK4_STEPS",
        unit="RK4 steps",
        what=f"{of} of spinup_beats = {spinup_beats} and beats = {beats} wingbeats of "
        f"{per_beat} steps (control.flap_hz = {f:g} Hz)",
        way_out="give fewer beats or spinup_beats, fewer sweep points, or a higher flap_hz",
    )
    columns = S.C_FDC + 2 * len(packed.fdc_names)
    limits.refuse_above(
        per_beat * beats * columns * 8 * 2,
        "MAX_MEMORY_BYTES",
        unit="of memory",
        what=f"keeping every step of beats = {beats} wingbeats of {per_beat} steps",
        way_out="give fewer beats or a higher flap_hz",
        shown=limits.gigabytes,
    )
    return steps


#: variables a sweep can change: pitch_deg, flap_hz, or any FDC of the design (mm)
SWEEP_SCALARS = ("pitch_deg", "flap_hz")


def loadcell_sweep(
    design: Design | str,
    settings: Settings | None,
    variable: str,
    values,
    workers: int | None = None,
    **kwargs,
) -> list[LoadCell]:
    """:func:`loadcell` at each value of one variable (``pitch_deg``, ``flap_hz`` or an FDC
    name, mm), the others as given in ``kwargs``; in parallel, one thread per core.

    Raises
    ------
    DesignError
        For a variable that is neither a sweepable setting nor an FDC of the design.
    """
    design = as_design(design)
    if variable not in SWEEP_SCALARS and variable not in design.fdcs:
        raise DesignError(
            f"cannot sweep {variable!r}: use one of {', '.join(SWEEP_SCALARS)} or an FDC of "
            f"{design.name} ({', '.join(design.fdcs)})"
        )

    def one(value: float) -> LoadCell:
        kw = dict(kwargs)
        if variable in SWEEP_SCALARS:
            kw[variable] = float(value)
        else:
            kw["fdc_mm"] = {**(kw.get("fdc_mm") or {}), variable: float(value)}
        return loadcell(design, settings, **kw)

    values = [float(v) for v in values]
    limits.refuse_above(
        len(values),
        "MAX_LOADCELL_POINTS",
        unit="points",
        what=f"a sweep of {variable}",
        way_out="give a larger step or a narrower range",
    )
    # the whole sweep's work, before any of it: the lowest frequency's wingbeat is the longest
    base = clamped_settings(settings or Settings(), kwargs.get("pitch_deg"), kwargs.get("wind_m_s"))
    slowest = {"flap_hz": min(values)} if variable == "flap_hz" else {}
    if "flap_hz" in kwargs and kwargs["flap_hz"] is not None and not slowest:
        slowest = {"flap_hz": kwargs["flap_hz"]}
    packed = S.pack_model(design, base.with_overrides(control=slowest))
    beats = kwargs.get("beats", 5)
    check_work(packed, beats, kwargs.get("spinup_beats", SPINUP_BEATS), runs=len(values))
    with ThreadPoolExecutor(min(workers or os.cpu_count() or 1, max(1, len(values)))) as pool:
        return list(pool.map(one, values))


def sweep_rows(variable: str, results: list[LoadCell]) -> list[dict]:
    """One flat row per measurement (a table: the swept value, forces, moments; SI)."""
    rows = []
    for r in results:
        value = r.fdc_mm[variable] if variable in r.fdc_mm else getattr(r, variable)
        rows.append(
            {
                variable: float(value),
                "lift_N": r.lift_N,
                "thrust_N": r.thrust_N,
                "side_N": float(r.force_W[1]),
                "roll_moment_Nm": float(r.moment_B[0]),
                "pitch_moment_Nm": float(r.moment_B[1]),
                "yaw_moment_Nm": float(r.moment_B[2]),
                "weight_N": r.weight_N,
            }
        )
    return rows


def write_sweep(path, variable: str, results: list[LoadCell], overwrite: bool = False):
    """Write a sweep as CSV (``.csv``: :func:`sweep_rows`) or JSON (``.json``: every result's
    :meth:`LoadCell.to_json` under ``results``), atomically.

    Raises
    ------
    ValueError
        For another suffix. :class:`aerobat.io.OutputExistsError` when the file exists and
        ``overwrite`` is False.
    """
    import csv
    import json
    from pathlib import Path

    from aerobat.io import atomic_output

    path = Path(path)
    if path.suffix.lower() not in (".csv", ".json"):
        raise ValueError(f"{path}: write a sweep as .csv or .json")
    rows = sweep_rows(variable, results)
    with atomic_output(path, overwrite=overwrite) as tmp:
        if path.suffix.lower() == ".csv":
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(rows)
        else:
            doc = {"variable": variable, "results": [r.to_json() for r in results]}
            tmp.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    return path


@dataclass(frozen=True)
class Following:
    """How closely the massed wing follows the KS pose on the clamped bench: the largest
    deviation (deg) of the massed shoulder angle and absolute radius angle from the rigid
    linkage's at the same crank angle and FDC lengths, after the spin-up."""

    fdc_mm: dict[str, float]
    shoulder_deg: float
    radius_deg: float
    status: str
    reason: str

    @property
    def worst_deg(self) -> float:
        return max(self.shoulder_deg, self.radius_deg)


def following(
    design: Design | str,
    settings: Settings | None = None,
    *,
    fdc_mm: dict[str, float] | None = None,
    pitch_deg: float = 0.0,
    t_end_s: float = 1.0,
    skip_s: float = 0.3,
) -> Following:
    """The massed wing against the KS pose, clamped, flapping ``t_end_s`` at a gait.

    The massed humerus and radius follow the massless KS through the rods (seed eq. 11); a
    rod whose torsional stiffness is too low lets the wing lag, or jump to the rod's other
    closure. The KS pose is the ``"rigid"`` linkage at the run's crank angle (interpolated on
    a 720-point revolution at the run's FDC lengths, which the FDC loops hold at the
    references).
    """
    from aerobat.analysis import sweep_wing, wing_linkages
    from aerobat.flight import simulate

    design = as_design(design)
    s = clamped_settings(settings or Settings(), pitch_deg=pitch_deg, fdc_mm=fdc_mm)
    s = s.with_overrides(sim={"t_end_s": t_end_s})
    traj = simulate(design, s)
    wl = wing_linkages(design)
    fdc_m = wl.fdc_vector(s.control.fdc_ref_mm)
    sw = sweep_wing(wl, fdc_m, points=720)
    keep = traj["t"] >= skip_s
    crank = traj["crank_angle"][keep, 0]
    period = 2 * math.pi
    c0 = sw.crank[0]
    grid = np.concatenate([sw.crank, [c0 + period]])

    def ks(values):
        return np.interp((crank - c0) % period + c0, grid, np.concatenate([values, [values[0]]]))

    shoulder_ks = ks(sw.shoulder)
    radius_ks = ks(sw.shoulder + sw.elbow)
    shoulder = traj["theta_shoulder"][keep, 0]
    radius = shoulder + traj["theta_elbow"][keep, 0]

    def worst(a, b):
        d = np.angle(np.exp(1j * (a - b)))  # wrapped to (−π, π]
        return float(np.degrees(np.max(np.abs(d)))) if d.size else float("nan")

    return Following(
        fdc_mm={n: float(1e3 * v) for n, v in zip(wl.index.fdcs, fdc_m, strict=True)},
        shoulder_deg=worst(shoulder, shoulder_ks),
        radius_deg=worst(radius, radius_ks),
        status=traj.status,
        reason=traj.reason,
    )


def following_at_corners(
    design: Design | str, settings: Settings | None = None, workers: int | None = None, **kw
) -> list[Following]:
    """:func:`following` at every low/nominal/high FDC corner (3^m), in parallel."""
    from aerobat.synthesis import corner_settings

    design = as_design(design)
    names = list(design.fdcs)
    corners = [dict(zip(names, 1e3 * c, strict=True)) for c in corner_settings(design)]
    with ThreadPoolExecutor(workers or os.cpu_count() or 1) as pool:
        return list(pool.map(lambda c: following(design, settings, fdc_mm=c, **kw), corners))
