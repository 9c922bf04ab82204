"""How accurately a flight is computed: its error against a converged reference (issue 22).

The measure (:func:`relative_error`)::

    e = max over the signals s ∈ {pitch θ_y, position x_W, velocity v_W} and their components
        of  max_t |s(t) − s_ref(t)| / range(s_ref)

over the saved samples (every 1 ms by default), range being the reference's peak to peak over
the flight. The reference (:func:`reference_settings`) is the same flight by the seed's
fixed-step RK4 at :data:`REFERENCE_DT_S`, far below any step a flight takes.

Why that small a step: the seed's strip model switches (a strip's lift changes sign where its
normal velocity does, its point of action jumps where its in-plane velocity does, several
times per strip per wingbeat), and a fixed-step method loses its order across each one. On
the seed's gait (4 s) the error of RK4 is not even monotone in the step between 2.5e-5 and
1.25e-4 s (docs/performance.md, "Issue 22"), and a reference at 2.5e-5 s is itself off by up
to 4e-4, as much as the errors it is meant to measure; at 3.125e-6 s it is within about 5e-5
(the closed loop: 5.1e-5 from halving it once more, measured 2026-12-17).

The flights :func:`seed_flight` names are the measure's cases: the design's published gait
(its ``[reference]`` table: FDC references and initial pitch) for 4 s, open loop, and closed
loop with the published K_c holding the initial pitch; a side wind puts it on the general
path (both wings computed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aerobat.design import Design, as_design
from aerobat.design.settings import NOMINAL_DT_S, Settings
from aerobat.flight import Trajectory, simulate

#: the signals of the measure: (dataset, its name in reports)
SIGNALS = ("pitch", "x_W", "v_W")
#: the reference's fixed RK4 step, s (module docstring: converged to about 2e-5 of the range)
REFERENCE_DT_S = 3.125e-6
#: the flight the measure is taken over, s (issue 22: "the error of a 4-s flight")
FLIGHT_T_END_S = 4.0
#: the side wind of the general-path case, m/s, W (the seed's wind plus 0.5 m/s from the side,
#: as the benchmarks and the golden flights use)
SIDE_WIND_M_S = (-2.0, 0.5, 0.0)
#: the samples of a flight and of its reference are at the same times to this, s
TIME_TOL_S = 1e-9


def relative_error(traj: Trajectory, reference: Trajectory, signals=SIGNALS) -> dict[str, float]:
    """The error of a flight against a reference, per signal, relative to the reference's range.

    Parameters
    ----------
    traj, reference : Trajectory
        Two flights saved at the same sample times (both ``ok``; :func:`reference_settings`
        gives a reference with the flight's sample spacing).
    signals : sequence of str
        Datasets compared (default :data:`SIGNALS`).

    Returns
    -------
    dict
        Per signal, max over its components of max_t |x − x_ref| / (peak to peak of x_ref)
        (a component that does not move, range 0, is compared absolutely), and ``"max"``, the
        largest of them: the accuracy of the flight.

    Raises
    ------
    ValueError
        When either flight failed or their sample times differ.
    """
    for name, t in (("flight", traj), ("reference", reference)):
        if not t.ok:
            raise ValueError(f"the {name} did not fly ({t.status}: {t.reason}); no error to take")
    ta, tb = traj["t"], reference["t"]
    if ta.shape != tb.shape or np.max(np.abs(ta - tb), initial=0.0) > TIME_TOL_S:
        raise ValueError(
            f"the flight's samples ({ta.size}, every {_spacing(ta):g} s) are not the "
            f"reference's ({tb.size}, every {_spacing(tb):g} s); fly the reference with "
            "accuracy.reference_settings(settings)"
        )
    out = {}
    for name in signals:
        a = np.asarray(traj[name], float).reshape(ta.size, -1)
        b = np.asarray(reference[name], float).reshape(tb.size, -1)
        span = np.ptp(b, axis=0)
        scale = np.where(span > 0.0, span, 1.0)
        out[name] = float(np.max(np.abs(a - b) / scale))
    out["max"] = max(out[name] for name in signals)
    return out


def _spacing(t: np.ndarray) -> float:
    return float(t[1] - t[0]) if t.size > 1 else float("nan")


def sample_spacing_s(settings: Settings) -> float:
    """The time between saved samples of a flight with these settings, s (``sim.save_every``
    counts steps of the given ``sim.dt_s``, or of 1e-4 s when the step is automatic)."""
    sm = settings.sim
    return sm.save_every * (NOMINAL_DT_S if sm.dt_s is None else sm.dt_s)


def reference_settings(settings: Settings, dt_s: float = REFERENCE_DT_S) -> Settings:
    """The same flight at the fixed step ``dt_s`` (the seed's RK4), saving at the same times.

    Raises
    ------
    ValueError
        When the sample spacing is not a whole number of reference steps.
    """
    spacing = sample_spacing_s(settings)
    every = round(spacing / dt_s)
    if every < 1 or abs(every * dt_s - spacing) > 1e-9 * spacing:
        raise ValueError(
            f"the samples are {spacing:g} s apart, not a whole number of reference steps of "
            f"{dt_s:g} s; choose a reference step that divides it"
        )
    return settings.with_overrides(sim={"dt_s": dt_s, "save_every": every})


def seed_flight(
    design: Design | str,
    closed_loop: bool = False,
    side_wind: bool = False,
    t_end_s: float = FLIGHT_T_END_S,
    base: Settings | None = None,
) -> Settings:
    """The settings of a case of the measure: the design's published gait.

    Parameters
    ----------
    design : Design or str
        Its ``[reference]`` table gives the FDC references and the initial pitch (and, closed
        loop, K_c); a design without one flies its nominal FDCs at ``base``'s initial pitch.
    closed_loop : bool
        The pitch stabiliser with the published K_c (a design without a published K_c: the
        base's) holding the initial pitch.
    side_wind : bool
        The wind :data:`SIDE_WIND_M_S`: the general path (both wings computed).
    t_end_s : float
        s.
    base : Settings, optional
        Everything else (default: the shipped defaults).
    """
    d = as_design(design)
    base = Settings() if base is None else base
    ref = d.reference
    if ref is not None:
        fdc = {n: ref.fdc_ref_mm[n] for n in d.fdcs}
        pitch = ref.pitch_deg
    else:
        fdc = {n: f.nominal_mm for n, f in d.fdcs.items()}
        pitch = base.sim.pitch_deg
    control: dict = {"fdc_ref_mm": fdc}
    if closed_loop:
        control.update(controller="pitch", pitch_ref_deg=pitch)
        if ref is not None and ref.kc_mm_per_deg is not None:
            control["kc_mm_per_deg"] = tuple(ref.kc_mm_per_deg[n] for n in d.fdcs)
    aero = {"wind_m_s": SIDE_WIND_M_S} if side_wind else {}
    return base.with_overrides(
        sim={"t_end_s": t_end_s, "pitch_deg": pitch}, control=control, aero=aero
    )


@dataclass(frozen=True)
class FlightError:
    """A flight, its reference and the error between them (:func:`flight_error`)."""

    error: dict[str, float]
    flight: Trajectory
    reference: Trajectory

    @property
    def relative_error(self) -> float:
        """The measure: the largest relative error over the signals."""
        return self.error["max"]


def flight_error(
    design: Design | str,
    settings: Settings,
    reference: Trajectory | None = None,
    reference_dt_s: float = REFERENCE_DT_S,
) -> FlightError:
    """Fly ``settings`` and its reference (unless given) and measure the error.

    Parameters
    ----------
    design : Design or str
    settings : Settings
        The flight as a user flies it (its own step and method).
    reference : Trajectory, optional
        A reference already flown (:func:`reference_settings` of the same settings).
    reference_dt_s : float
        The reference's step when it is flown here, s.
    """
    d = as_design(design)
    flight = simulate(d, settings)
    if reference is None:
        reference = simulate(d, reference_settings(settings, reference_dt_s))
    return FlightError(relative_error(flight, reference), flight, reference)


def step_study(
    design: Design | str,
    settings: Settings,
    steps_s,
    reference: Trajectory | None = None,
    reference_dt_s: float = REFERENCE_DT_S,
) -> tuple[dict[float, dict[str, float] | str], Trajectory]:
    """The error of one flight flown at each fixed RK4 step of ``steps_s``.

    Parameters
    ----------
    design : Design or str
    settings : Settings
        The flight (its own ``sim.dt_s`` is replaced by each step in turn; the samples keep
        their spacing, which every step must divide).
    steps_s : sequence of float
        Steps, s.
    reference : Trajectory, optional
        The flight at ``reference_dt_s`` (:func:`reference_settings`), flown here when not given.
    reference_dt_s : float
        s.

    Returns
    -------
    errors : dict
        Per step, :func:`relative_error` against the reference, or one line saying why there is
        none (the step refused by the rods' limit, :mod:`aerobat.steps`, or the flight failed).
    reference : Trajectory
    """
    d = as_design(design)
    if reference is None:
        reference = simulate(d, reference_settings(settings, reference_dt_s))
    out: dict[float, dict[str, float] | str] = {}
    for dt in steps_s:
        try:
            flight = simulate(d, reference_settings(settings, dt))
        except ValueError as err:  # DesignError: the step is above a rod's limit
            out[dt] = f"refused: {err}"
            continue
        out[dt] = relative_error(flight, reference) if flight.ok else f"failed: {flight.reason}"
    return out, reference
