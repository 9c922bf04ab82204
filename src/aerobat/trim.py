"""Trim on the load cell: the clamped pitch at which the cycle-mean pitch moment vanishes.

A flapping robot trims where the wingbeat-mean aerodynamic pitch moment about its CoM is zero
(:mod:`aerobat.loadcell`: body clamped, the relative wind blowing, whole wingbeats averaged).
Around a trim θ* the static stiffness dM/dθ says whether a pitch disturbance is pushed back
(negative: restoring, with pitch positive nose-down and M_y positive nose-down) and the FDC
authority dM/dl_i how hard each FDC can move the moment — the lever MIMIC's pitch stabiliser
uses (seed eq. 22). The trim an FDC alone reaches at its bounds says how far it can move θ*.

Method: the moment on a pitch grid (in parallel), every sign change refined by Brent's method
to ``PITCH_TOL_DEG``; the reported trim is the restoring root nearest the middle of the range
(or the only root); derivatives by central differences (``DPITCH_DEG``, ``DFDC_FRACTION`` of
each FDC's nominal length, kept inside its bounds).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from aerobat import sim as S
from aerobat.design import Design, as_design
from aerobat.design.settings import Settings
from aerobat.loadcell import LoadCell, loadcell

PITCH_RANGE_DEG = (-89.0, 89.0)
GRID_STEP_DEG = 10.0
PITCH_TOL_DEG = 0.01
DPITCH_DEG = 1.0
DFDC_FRACTION = 0.02
BOUNDS_WINDOW_DEG = 40.0  # the trims at the FDC bounds are looked for this near θ* first

#: JSON keys of a trim result -> (units, description)
RESULTS = {
    "design": ("", "design name"),
    "wind_m_s": ("m/s", "the relative wind (true wind on the clamped body), W"),
    "fdc_mm": ("mm", "the gait: FDC lengths by name"),
    "trim_pitch_deg": ("deg", "θ* (positive nose-down); null: no trim in the range"),
    "dM_dpitch_Nm_per_deg": ("N m/deg", "static stiffness at θ* (negative restores)"),
    "dM_dfdc_Nm_per_mm": ("N m/mm", "FDC authority at θ*, by FDC"),
    "trim_at_fdc_bounds_deg": ("deg", "θ* with one FDC at its [min, max], by FDC (null: none)"),
    "lift_N": ("N", "cycle-mean lift at θ*"),
    "thrust_N": ("N", "cycle-mean thrust at θ*"),
    "weight_N": ("N", "robot weight"),
    "roots_deg": ("deg", "every pitch in the range where the moment vanishes"),
    "pitch_range_deg": ("deg", "the range searched"),
    "dt_s": ("s", "RK4 step of the load-cell runs: sim.dt_s, or the automatic one"),
}


@dataclass(frozen=True)
class Trim:
    """A trim result (:data:`RESULTS`)."""

    design: str
    wind_m_s: tuple[float, float, float]
    fdc_mm: dict[str, float]
    trim_pitch_deg: float | None
    dM_dpitch_Nm_per_deg: float | None
    dM_dfdc_Nm_per_mm: dict[str, float]
    trim_at_fdc_bounds_deg: dict[str, list[float | None]]
    lift_N: float | None
    thrust_N: float | None
    weight_N: float
    roots_deg: list[float]
    pitch_range_deg: tuple[float, float]
    grid_deg: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    grid_moment_Nm: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    dt_s: float = math.nan

    @property
    def trimmed(self) -> bool:
        return self.trim_pitch_deg is not None

    def to_json(self) -> dict:
        out = {k: getattr(self, k) for k in RESULTS}
        out["wind_m_s"] = list(self.wind_m_s)
        out["pitch_range_deg"] = list(self.pitch_range_deg)
        return out

    def summary(self) -> str:
        """One line: the trim, or why there is none."""
        if not self.trimmed:
            lo, hi = self.pitch_range_deg
            return f"no trim in [{lo:g}°, {hi:g}°]: the pitch moment keeps one sign"
        kind = "restoring" if self.dM_dpitch_Nm_per_deg < 0 else "diverging"
        return (
            f"trim at θ* = {self.trim_pitch_deg:.2f}° nose-down, {kind} "
            f"(dM/dθ = {self.dM_dpitch_Nm_per_deg:.3e} N·m/deg)"
        )


class _Moment:
    """The cycle-mean pitch moment M_y (N·m) as a function of pitch, for one gait."""

    def __init__(self, design: Design, settings: Settings, wind, fdc_mm, beats, spinup_beats):
        self.args = (design, settings)
        self.kw = {
            "wind_m_s": wind,
            "fdc_mm": fdc_mm,
            "beats": beats,
            "spinup_beats": spinup_beats,
        }

    def cell(self, pitch_deg: float, fdc_mm: dict | None = None) -> LoadCell:
        kw = dict(self.kw)
        if fdc_mm is not None:
            kw["fdc_mm"] = {**(kw["fdc_mm"] or {}), **fdc_mm}
        return loadcell(*self.args, pitch_deg=float(pitch_deg), **kw)

    def __call__(self, pitch_deg: float, fdc_mm: dict | None = None) -> float:
        return float(self.cell(pitch_deg, fdc_mm).moment_B[1])


def _roots(moment, grid: np.ndarray, values: np.ndarray, fdc_mm=None) -> list[float]:
    out = []
    for a, b, ma, mb in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True):
        if ma == 0.0:
            out.append(float(a))
        elif ma * mb < 0.0:
            out.append(float(brentq(lambda p: moment(p, fdc_mm), a, b, xtol=PITCH_TOL_DEG)))
    if values[-1] == 0.0:
        out.append(float(grid[-1]))
    return out


def _pick(roots: list[float], stiffness: list[float], middle: float) -> int | None:
    """The restoring root nearest the middle of the range, else the root nearest it."""
    if not roots:
        return None
    order = sorted(range(len(roots)), key=lambda i: abs(roots[i] - middle))
    stable = [i for i in order if stiffness[i] < 0]
    return stable[0] if stable else order[0]


def trim(
    design: Design | str,
    settings: Settings | None = None,
    *,
    wind_m_s=None,
    fdc_mm: dict[str, float] | None = None,
    pitch_range_deg: tuple[float, float] = PITCH_RANGE_DEG,
    grid_step_deg: float = GRID_STEP_DEG,
    beats: int = 5,
    spinup_beats: int = 5,
    fdc_bounds: bool = True,
    workers: int | None = None,
) -> Trim:
    """Trim the clamped robot in a relative wind with a gait (FDC lengths).

    Parameters
    ----------
    design, settings
        As for :func:`aerobat.loadcell.loadcell`.
    wind_m_s : (3,) m/s, optional
        The relative wind on the clamped body (W); default the settings' wind.
    fdc_mm
        The gait, {FDC name: mm} (the others nominal).
    pitch_range_deg, grid_step_deg
        Where to look, and the grid the sign changes are found on.
    fdc_bounds
        Also trim with each FDC alone at its bounds (``trim_at_fdc_bounds_deg``).

    Returns
    -------
    Trim
        ``trim_pitch_deg`` is None when the moment keeps one sign over the range.
    """
    design = as_design(design)
    settings = settings or Settings()
    moment = _Moment(design, settings, wind_m_s, fdc_mm, beats, spinup_beats)
    lo, hi = pitch_range_deg
    n = max(2, int(np.ceil((hi - lo) / grid_step_deg)) + 1)
    grid = np.linspace(lo, hi, n)
    pool = ThreadPoolExecutor(workers or os.cpu_count() or 1)
    try:
        values = np.array(list(pool.map(moment, grid)))
        roots = _roots(moment, grid, values)

        def slope(p):
            a, b = max(lo, p - DPITCH_DEG), min(hi, p + DPITCH_DEG)
            return (moment(b) - moment(a)) / (b - a)

        stiffness = list(pool.map(slope, roots))
        pick = _pick(roots, stiffness, 0.5 * (lo + hi))
        cell0 = moment.cell(roots[pick]) if pick is not None else None
        gait = dict(cell0.fdc_mm if cell0 else moment.cell(0.0).fdc_mm)
        authority: dict[str, float] = {}
        at_bounds: dict[str, list[float | None]] = {}
        if pick is not None:
            theta = roots[pick]

            def dm_dl(name):
                f = design.fdcs[name]
                h = DFDC_FRACTION * f.nominal_mm
                a, b = max(f.min_mm, gait[name] - h), min(f.max_mm, gait[name] + h)
                return (moment(theta, {name: b}) - moment(theta, {name: a})) / (b - a)

            authority = dict(zip(design.fdcs, pool.map(dm_dl, design.fdcs), strict=True))
        if fdc_bounds:
            # each FDC alone at each bound: its moment curve and its trim nearest θ*
            jobs = [(name, bound) for name in design.fdcs for bound in ("min_mm", "max_mm")]

            near = roots[pick] if pick is not None else 0.5 * (lo + hi)

            def trim_at(job):
                name, bound = job
                setting = {name: getattr(design.fdcs[name], bound)}
                # first a window around θ*, then the whole range
                for g in (grid[np.abs(grid - near) <= BOUNDS_WINDOW_DEG], grid):
                    vals = np.array([moment(p, setting) for p in g])
                    rts = _roots(moment, g, vals, setting)
                    if rts:
                        return min(rts, key=lambda r: abs(r - near))
                return None

            found = list(pool.map(trim_at, jobs))
            for (name, _), theta_b in zip(jobs, found, strict=True):
                at_bounds.setdefault(name, []).append(theta_b)
    finally:
        pool.shutdown()
    weight = moment.cell(0.0).weight_N if cell0 is None else cell0.weight_N
    wind = tuple(float(w) for w in (settings.aero.wind_m_s if wind_m_s is None else wind_m_s))
    return Trim(
        design=design.name,
        wind_m_s=wind,
        fdc_mm=gait,
        trim_pitch_deg=None if pick is None else roots[pick],
        dM_dpitch_Nm_per_deg=None if pick is None else stiffness[pick],
        dM_dfdc_Nm_per_mm=authority,
        trim_at_fdc_bounds_deg=at_bounds,
        lift_N=None if cell0 is None else cell0.lift_N,
        thrust_N=None if cell0 is None else cell0.thrust_N,
        weight_N=weight,
        roots_deg=roots,
        pitch_range_deg=(float(lo), float(hi)),
        grid_deg=grid,
        grid_moment_Nm=values,
        dt_s=S.resolve_step(design, settings)[0],
    )


def moment_curves(
    design: Design | str,
    settings: Settings | None = None,
    *,
    wind_m_s=None,
    fdc_mm: dict[str, float] | None = None,
    pitch_deg=None,
    beats: int = 5,
    spinup_beats: int = 5,
    bounds: bool = True,
    workers: int | None = None,
) -> dict[str, np.ndarray]:
    """The cycle-mean pitch moment against pitch for the gait and (``bounds``) for each FDC
    alone at its bounds (the picture of MIMIC's authority).

    Returns
    -------
    dict
        ``"pitch_deg"`` (P,), ``"gait"`` (P,) N·m, and ``"<fdc> min"``, ``"<fdc> max"`` (P,).
    """
    design = as_design(design)
    moment = _Moment(design, settings or Settings(), wind_m_s, fdc_mm, beats, spinup_beats)
    pitch = np.arange(-60.0, 60.1, 10.0) if pitch_deg is None else np.asarray(pitch_deg, float)
    cases: dict[str, dict | None] = {"gait": None}
    for name, f in design.fdcs.items() if bounds else ():
        cases[f"{name} min"] = {name: f.min_mm}
        cases[f"{name} max"] = {name: f.max_mm}
    jobs = [(label, p) for label in cases for p in pitch]
    with ThreadPoolExecutor(workers or os.cpu_count() or 1) as pool:
        values = list(pool.map(lambda job: moment(job[1], cases[job[0]]), jobs))
    out = {"pitch_deg": pitch}
    for k, label in enumerate(cases):
        out[label] = np.array(values[k * len(pitch) : (k + 1) * len(pitch)])
    return out
