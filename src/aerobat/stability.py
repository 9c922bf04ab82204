"""Stability of the wingbeat: the periodic orbit of the settings' flight and its Floquet
multipliers, on the longitudinal (symmetric) or the full map, modes labelled, and a perturbed
flight against them (docs/stability.md). The map and the orbit search are
:mod:`aerobat.wingbeat`'s.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from aerobat import floquet
from aerobat.design import Design, as_design
from aerobat.design.settings import Settings
from aerobat.wingbeat import (
    ANALYSIS_MODEL,
    NEWTON_TOL,
    SEARCH_BEATS,
    SETTLE_BEATS,
    AeroModel,
    WingbeatMap,
    fd_step,
    lateral_block,
    model_label,
    saturation,
    solve_orbit,
    with_aero_model,
)

# ---------------------------------------------------------------------------------------------
# Results


MODE_SHARE = 0.2  # a state names a mode when it holds this share of the eigenvector's norm


def mode_label(vector: np.ndarray, names: list[str]) -> str:
    """The states that dominate a (scaled) eigenvector, largest first: "pitch, forward speed"."""
    share = np.abs(vector) ** 2
    share = share / share.sum()
    order = np.argsort(-share)
    picked = [names[i] for i in order[:3] if share[i] >= MODE_SHARE] or [names[order[0]]]
    return ", ".join(picked)


#: JSON keys of a stability result -> (units, description)
RESULTS = {
    "design": ("", "design name"),
    "controller": ("", "open or pitch"),
    "model": ("", "the strip model of every number: seed, or smooth with its width"),
    "map": ("", "longitudinal (the symmetric map) or full (both wings, lateral motions too)"),
    "period_s": ("s", "the wingbeat period T = 1/f"),
    "period_beats": ("1", "wingbeats per period of the orbit (1, or k of a period-k orbit)"),
    "orbit_residual": ("1", "max |P(x) − x| / scale at the periodic orbit"),
    "converged": ("", "whether the orbit's residual reached the tolerance"),
    "tolerance": ("1", "the residual tolerance"),
    "method": ("", "how the orbit was solved (shooting method, difference step, search)"),
    "status": ("", "how the solve ended: converged, stalled, iterations, domain"),
    "first_guess": ("", "the state the solve started from"),
    "sigma_min": ("1", "smallest singular value of P' − I (scaled): near 0, a multiplier near 1"),
    "multipliers": ("1", "Floquet multipliers [re, im], largest |λ| first"),
    "max_abs": ("1", "the largest |λ| (< 1: the orbit attracts)"),
    "max_abs_longitudinal": ("1", "the largest |λ| of the longitudinal (symmetric) modes"),
    "max_abs_lateral": ("1", "the largest |λ| of the lateral modes (full map; else null)"),
    "modes": ("", "the dominant states of each multiplier's eigenvector"),
    "mode_kinds": ("", "longitudinal or lateral, by the eigenvector's mirror symmetry"),
    "orbit": ("", "the orbit at the section: pitch_deg, velocity_W_m_s"),
    "state_names": ("", "the section state's components (symmetric: longitudinal only)"),
    "pitch_mode": ("", "the mode with the largest pitch share: multiplier, |λ|, |eigenvector|"),
    "flight": ("", "what the settings' flight did (beats flown, recurrence, settles)"),
    "search": ("", "the smooth model's orbit the seed model's was continued from (seed only)"),
    "saturation": ("", "closed loop: time share of the orbit with l_ref at an FDC bound"),
    "evaluations": ("1", "wingbeat-map evaluations (each one wingbeat of the kernel)"),
    "dt_s": ("s", "RK4 step of the wingbeat map: sim.dt_s, or the automatic one"),
    "wall_s": ("s", "wall time"),
}


@dataclass(frozen=True)
class Stability:
    """A periodic orbit and its Floquet multipliers (:data:`RESULTS`)."""

    design: str
    controller: str
    period_s: float
    orbit_residual: float
    converged: bool
    values: np.ndarray
    vectors: np.ndarray
    names: list[str]
    x: np.ndarray
    monodromy: np.ndarray
    scale: np.ndarray
    wall_s: float
    model: str = "seed"
    map: str = "longitudinal"
    kinds: tuple = ()
    period_beats: int = 1
    tolerance: float = NEWTON_TOL
    method: str = ""
    status: str = ""
    first_guess: str = ""
    sigma_min: float = float("nan")
    flight: dict = field(default_factory=dict)
    search: dict | None = None
    saturation: dict | None = None
    evaluations: int = 0
    crank_ref: float = field(default=0.0, repr=False)  # the section's crank angle, rad
    q1_ref: np.ndarray | None = field(default=None, repr=False)  # its KS warm start
    dt_s: float = math.nan

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.values)))

    def max_abs_of(self, kind: str) -> float | None:
        """The largest |λ| of the ``"longitudinal"`` or ``"lateral"`` modes (None: none)."""
        picked = [abs(v) for v, k in zip(self.values, self.kinds, strict=True) if k == kind]
        return float(max(picked)) if picked else None

    @property
    def modes(self) -> list[str]:
        return [mode_label(self.vectors[:, k], self.names) for k in range(len(self.values))]

    def mode(self, name: str) -> int:
        """Index of the multiplier whose eigenvector holds the largest share of state ``name``
        (``mode("pitch")``: the pitch mode)."""
        if name not in self.names:
            raise KeyError(f"no state {name!r}: the states are {', '.join(self.names)}")
        i = self.names.index(name)
        share = np.abs(self.vectors[i, :]) ** 2 / np.sum(np.abs(self.vectors) ** 2, axis=0)
        return int(np.argmax(share))

    def dominant(self, kind: str | None = None) -> int:
        """Index of the largest |λ| (of the modes of ``kind``, "longitudinal" or "lateral")."""
        ok = [i for i, k in enumerate(self.kinds) if kind is None or k == kind]
        if not ok:
            raise KeyError(f"no {kind} mode on the {self.map} map")
        return max(ok, key=lambda i: abs(self.values[i]))

    def orbit(self) -> dict:
        i_pitch = self.names.index("pitch")
        speeds = [
            n for n in ("forward speed", "lateral speed", "vertical speed") if n in self.names
        ]
        v = {n: float(self.x[self.names.index(n)]) for n in speeds}
        return {
            "pitch_deg": math.degrees(self.x[i_pitch]),
            "velocity_W_m_s": [
                v.get("forward speed", 0.0),
                v.get("lateral speed", 0.0),
                v.get("vertical speed", 0.0),
            ],
        }

    def to_json(self) -> dict:
        k = self.mode("pitch")
        return {
            "design": self.design,
            "controller": self.controller,
            "model": self.model,
            "map": self.map,
            "period_s": self.period_s,
            "period_beats": self.period_beats,
            "orbit_residual": self.orbit_residual,
            "converged": self.converged,
            "tolerance": self.tolerance,
            "method": self.method,
            "status": self.status,
            "first_guess": self.first_guess,
            "sigma_min": self.sigma_min,
            "multipliers": [[float(v.real), float(v.imag)] for v in self.values],
            "max_abs": self.max_abs,
            "max_abs_longitudinal": self.max_abs_of("longitudinal"),
            "max_abs_lateral": self.max_abs_of("lateral"),
            "modes": self.modes,
            "mode_kinds": list(self.kinds),
            "orbit": self.orbit(),
            "state_names": self.names,
            "pitch_mode": {
                "multiplier": [float(self.values[k].real), float(self.values[k].imag)],
                "abs": float(abs(self.values[k])),
                "eigenvector_abs": np.abs(self.vectors[:, k]).tolist(),
            },
            "flight": self.flight,
            "search": self.search,
            "saturation": self.saturation,
            "evaluations": self.evaluations,
            "dt_s": self.dt_s,
            "wall_s": self.wall_s,
        }


def stability(
    design: Design | str,
    settings: Settings | None = None,
    *,
    symmetric: bool = False,
    aero_model: AeroModel | None = ANALYSIS_MODEL,
    settle_beats: int = SETTLE_BEATS,
    search_beats: int = SEARCH_BEATS,
    step: float | None = None,
    tol: float = NEWTON_TOL,
    workers: int | None = None,
    start: np.ndarray | None = None,
    section: WingbeatMap | None = None,
) -> Stability:
    """The periodic orbit near the settings' flight (:func:`find_orbit`) and its Floquet
    multipliers.

    Parameters
    ----------
    symmetric
        The longitudinal (symmetric) map only. Otherwise the full map: on a mirror-symmetric
        flight (no side wind) the orbit is the symmetric map's (the flight stays exactly
        symmetric) and the full monodromy is that map's, the longitudinal block, plus the
        lateral block by differences along the antisymmetric motions; with a side wind, the
        full map throughout.
    aero_model
        The strip model (default :data:`ANALYSIS_MODEL`, the smooth one; None: the settings').
        The orbit search runs on the smooth model; for the seed model its orbit is then
        continued onto the seed's map (:func:`solve_orbit`), and ``search`` reports the smooth
        orbit.
    step
        Central-difference step, scaled (None: :data:`FD_STEP` of the model).
    start
        A first guess of the orbit (a state of the map: the full map's unless ``symmetric``)
        tried before the flight's.
    section
        With ``start``: the map whose section (crank angle, KS warm start) ``start`` is on, so
        that no flight from the settings' initial state is needed to find the section (the
        closed loop of a new gain from rest may not fly at all).

    Returns
    -------
    Stability
        ``converged`` is False when the residual did not reach ``tol``: the multipliers are then
        those at the best state found (see ``status`` and ``flight``).
    """
    begin = time.perf_counter()
    design = as_design(design)
    settings = with_aero_model(settings or Settings(), aero_model)
    full_symmetric = not symmetric and settings.aero.wind_m_s[1] == 0.0
    sym_start = start
    if start is not None and full_symmetric:  # a full-map state: its symmetric part
        e, _, _ = WingbeatMap(design, settings, workers=workers).symmetry_bases()
        sym_start = np.linalg.lstsq(e, np.asarray(start, float), rcond=None)[0]
    solved = solve_orbit(
        design,
        settings,
        symmetric=symmetric or full_symmetric,
        settle_beats=settle_beats,
        search_beats=search_beats,
        step=step,
        tol=tol,
        workers=workers,
        start=sym_start,
        section=section if start is not None else None,
    )
    wmap, fp = solved.wmap, solved.fp
    evaluations = solved.evaluations
    period = solved.orbit.period_beats
    sat = saturation(wmap, fp.x, beats=period)
    values, vectors = floquet.multipliers(fp.monodromy, wmap.scale)
    x, names, scale, monodromy = fp.x, wmap.names, wmap.scale, fp.monodromy
    kinds: tuple = ("longitudinal",) * len(values)
    crank_ref, q1_ref = wmap.crank_ref, wmap.q1_ref
    if full_symmetric:
        full = WingbeatMap(design, settings, workers=workers, beats=period)
        full.adopt(wmap)
        e, n_anti, _ = full.symmetry_bases()
        x = e @ fp.x
        lat, n_eval = lateral_block(full, x, fd_step(settings, step))
        evaluations += n_eval
        lat_values, lat_vectors = np.linalg.eig(lat)
        # the full monodromy, scaled: E M_s E⁺ + N M_a Nᵀ
        m_s = floquet.scaled(fp.monodromy, wmap.scale)
        m_full_s = e @ m_s @ np.linalg.pinv(e) + n_anti @ lat @ n_anti.T
        scale, names = full.scale, full.names
        monodromy = floquet.unscaled(m_full_s, scale)  # back from scaled units
        values = np.concatenate([values, lat_values])
        vectors = np.hstack([e @ vectors, n_anti @ lat_vectors])
        kinds = ("longitudinal",) * len(kinds) + ("lateral",) * len(lat_values)
        order = np.argsort(-np.abs(values), kind="stable")
        values, vectors = values[order], vectors[:, order]
        vectors = vectors / np.linalg.norm(vectors, axis=0, keepdims=True)
        kinds = tuple(kinds[i] for i in order)
    elif not symmetric:
        kinds = (None,) * len(values)  # a side wind: no mirror symmetry to sort the modes by
    return Stability(
        design=design.name,
        controller=settings.control.controller,
        period_s=wmap.period_s,
        orbit_residual=fp.residual,
        converged=fp.converged,
        values=values,
        vectors=vectors,
        names=names,
        x=x,
        monodromy=monodromy,
        scale=scale,
        wall_s=time.perf_counter() - begin,
        model=model_label(settings),
        map="longitudinal" if symmetric else "full",
        kinds=kinds,
        period_beats=period,
        tolerance=tol,
        method=solved.method,
        status=fp.status,
        first_guess=solved.orbit.first_guess,
        sigma_min=fp.sigma_min,
        flight=solved.orbit.flight,
        search=solved.search,
        saturation=sat,
        evaluations=evaluations,
        crank_ref=crank_ref,
        q1_ref=q1_ref,
        dt_s=wmap.packed.dt,
    )


# ---------------------------------------------------------------------------------------------
# A perturbed flight against the multipliers


def perturbation_check(
    design: Design | str,
    settings: Settings,
    result: Stability,
    *,
    state: str = "pitch",
    delta: float = math.radians(2.0),
    beats: int = 10,
    workers: int | None = None,
    stay_linear: bool = True,
) -> dict:
    """Fly from the orbit of ``result`` with ``state`` moved by ``delta`` (its section units:
    rad for pitch or roll) and compare the deviation's growth over ``beats`` wingbeats with
    the dominant multiplier of the modes it excites.

    ``stay_linear``: where that multiplier grows the deviation (|λ| > 1), δ is divided by
    |λ|^beats, so that it ends no larger than it began (a lateral mode of |λ| = 1.8 grows
    a deviation 360-fold in 10 wingbeats: 2° of roll would end a tumble, not a linear mode).

    The flight is the map iterated (one wingbeat of the kernel each, the result's section and
    strip model). Its deviation δ_k = (x_k − x*)/scale is projected on the dominant mode by the
    left eigenvector w (w·v = 1): a_k = w δ_k, so a_k = λ^k a_0 on the linearisation. Lateral
    states (roll, yaw, side-slip, a wing's difference) excite the lateral modes, the others the
    longitudinal ones.

    Returns
    -------
    dict
        ``multiplier`` [re, im] and ``abs`` of the dominant mode, ``predicted_growth``
        |λ|^beats, ``measured_growth`` |a_beats| / |a_0|, their ``ratio``, the whole deviation's
        growth against the linear map's (``norm_growth``, ``linear_norm_growth``), the per-beat
        ``mode_amplitude`` and ``deviation`` (scaled max norm), and the model and map.
    """
    design = as_design(design)
    symmetric = result.map == "longitudinal"
    wmap = WingbeatMap(
        design, settings, symmetric=symmetric, workers=workers, beats=result.period_beats
    )
    if list(wmap.names) != list(result.names):
        raise ValueError("the settings do not make the result's map (its states differ)")
    wmap.crank_ref = result.crank_ref
    wmap.q1_ref = result.q1_ref
    i = wmap.names.index(state)
    lateral = state in ("yaw", "roll", "lateral speed", "roll rate", "yaw rate") or (
        state.endswith(" right")
    )
    kind = "lateral" if lateral else "longitudinal"
    if result.kinds and result.kinds[0] is None:
        kind = None
    k = result.dominant(kind)
    lam = result.values[k]
    left = np.linalg.inv(result.vectors)[k]
    if stay_linear and abs(lam) > 1.0:
        delta = delta / abs(lam) ** beats
    x = result.x.copy()
    x[i] += delta
    sc = result.scale
    devs = [(x - result.x) / sc]
    for _ in range(beats):
        x = wmap(x[None])[0]
        if not np.all(np.isfinite(x)):
            raise floquet.FloquetError("the perturbed flight failed")
        devs.append((x - result.x) / sc)
    devs = np.array(devs)
    amp = np.abs(devs @ left)
    m_s = result.monodromy * sc[None, :] / sc[:, None]
    lin = devs[0].copy()
    for _ in range(beats):
        lin = m_s @ lin
    predicted = float(abs(lam) ** beats)
    measured = float(amp[-1] / amp[0])
    return {
        "state": state,
        "delta": delta,
        "beats": beats,
        "mode_kind": kind,
        "multiplier": [float(lam.real), float(lam.imag)],
        "abs": float(abs(lam)),
        "predicted_growth": predicted,
        "measured_growth": measured,
        "ratio": measured / predicted,
        "norm_growth": float(np.linalg.norm(devs[-1]) / np.linalg.norm(devs[0])),
        "linear_norm_growth": float(np.linalg.norm(lin) / np.linalg.norm(devs[0])),
        "mode_amplitude": amp.tolist(),
        "deviation": np.max(np.abs(devs), axis=1).tolist(),
        "model": result.model,
        "map": result.map,
    }
