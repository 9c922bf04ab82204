"""The wingbeat core: the robot's wingbeat map, its periodic orbit, the orbit followed along a
parameter, and the map linearised with inputs, on which every analysis and control law is
built (:mod:`aerobat.stability`, :mod:`aerobat.pitchlaw`, :mod:`aerobat.attitude`;
docs/architecture.md, docs/stability.md).

The section
-----------
The crank speed loop drives the crank to ω_ref = 2π f, so a flapping flight is a periodic
system of period T = 1/f. The section is a fixed crank angle, and the wingbeat map P takes
the state there to the state one crank revolution later (the flow until the crank has turned
by exactly 2π: whole RK4 steps, then shorter steps onto the section,
:meth:`WingbeatMap.flow_to_crank`).
On the section the crank angle is fixed, so a crank phase shift — neutral, the speed loop
does not hold a phase — is not a state. One motor drives both wings (the seed's Aerobat), so
both cranks share one rate. The state at the section, with the cyclic coordinates removed
(:class:`WingbeatMap`):

    attitude   yaw ψ, pitch θ_y, roll φ (ZYX angles; ψ dropped where the heading is cyclic:
               no horizontal wind), rad
    wings      θsL, θeL, θsR, θeR and their rates
    body       ẋ_B (W; heading-relative where the heading is cyclic), ω_B (B)
    KS inputs  the crank rate, FDC lengths and rates

The position x_B is cyclic (nothing depends on it) and dropped. ``symmetric=True`` keeps only
the mirror-symmetric motions (both wings alike, no lateral motion): the longitudinal problem of
the seed, in half the dimension. On a mirror-symmetric orbit (no side wind) the full map's
monodromy splits into a longitudinal block (the symmetric map's) and a lateral block (the
antisymmetric motions: roll, yaw, side-slip, the wings' differences), which
:func:`stability` computes apart and labels.

The orbit
---------
:func:`find_orbit`: Levenberg–Marquardt shooting (:func:`aerobat.floquet.newton_fixed_point`)
from the state after ``settle_beats`` wingbeats, and where that has no orbit nearby (a flight
still drifting, or passing the ghost of a fold), from what the flight does next: the state it
settles to, the centre of the cycle it locks into, its closest return. The search runs on the
smooth strip model (:mod:`aerobat.aero`): the seed model's map jumps wherever a strip switches
inside a step, so an orbit of the seed model is the smooth one continued onto the seed's map.

One map evaluation is one wingbeat of the same compiled rollout as a flight
(:func:`aerobat.sim.rollout`), a batch of them runs on threads (one per core).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from aerobat import dynamics as dyn
from aerobat import floquet, lawdesign, limits
from aerobat import sim as S
from aerobat.design import Design, DesignError
from aerobat.design.settings import Settings
from aerobat.outcome import FlightFailed
from aerobat.so3 import euler_zyx, rotation_zyx

#: central-difference step (scaled) by strip model: the smooth model's map is smooth down to
#: its rounding (1e-13), the seed's jumps every ~5e-5 (docs/stability.md): a step that spans
#: several jumps averages them
FD_STEP = {"smooth": 1e-5, "seed": 1e-4}
NEWTON_TOL = 1e-8  # scaled residual of the periodic orbit
SETTLE_BEATS = 20  # the first guess of the orbit: the state after this many wingbeats
SEARCH_BEATS = 120  # then the flight this much longer, for the orbit it settles to or circles
MAX_PERIOD = 8  # period-k orbits tried (k ≤ this) where the flight locks into one
POLISH_BELOW = 1e-3  # a search attempt that ended below this residual is given a second go
SEED_ITER = 6  # difference Jacobians for continuing an orbit onto the seed model's map
CONTINUATION_ITER = 3  # difference Jacobians per continuation step (then the step is halved)
PIECES = 20  # sub-sections per wingbeat of the lifted linearisation (every law's synthesis)
GAIN_PATH = (0.1, 0.25, 0.5, 0.75, 1.0)  # the gain raised in these steps to follow the orbit
AeroModel = Literal["seed", "smooth"]
#: the strip model of the analysis unless told otherwise: the smooth one, whose map can be
#: differentiated (docs/stability.md, What limits the orbit); flights keep the settings' (seed)
ANALYSIS_MODEL: AeroModel = "smooth"


class SettlingFailed(floquet.FloquetError, FlightFailed):
    """The flight that gives an orbit's first guess failed (a rod stretched, a tumble): an
    answer about the robot at these settings, not bad input."""


def with_aero_model(settings: Settings, model: AeroModel | None) -> Settings:
    """The settings with ``aero.model`` replaced (None: unchanged)."""
    if model is None or model == settings.aero.model:
        return settings
    return settings.with_overrides(aero={"model": model})


def model_label(settings: Settings) -> str:
    """The strip model a result used: "seed", or "smooth (w = 0.01 m/s)"."""
    ae = settings.aero
    return "seed" if ae.model == "seed" else f"smooth (w = {ae.smooth_width_m_s:g} m/s)"


@dataclass
class WingbeatMap:
    """The map from one wingbeat to the next, for a design and settings (module docstring).

    Attributes
    ----------
    packed : aerobat.sim.Packed
    period_s : float
    n_steps : int
        RK4 steps per wingbeat (of ``packed.dt``).
    beats : int
        Wingbeats per map application: P^beats (a period-k orbit is a fixed point of P^k).
    names : list of str
        The section state's components; ``scale`` (n,) their scales.
    heading : bool or None
        Keep the heading ψ as a state of the full map. None (default): where it is not cyclic —
        a horizontal wind, or an attitude law that measures the heading (a non-zero heading
        column). True keeps it in still air too, where the open loop leaves it neutral (a
        multiplier exactly 1): the map a heading law is designed on.
    """

    design: Design
    settings: Settings
    symmetric: bool = False
    workers: int | None = None
    beats: int = 1
    heading: bool | None = None
    packed: S.Packed = field(init=False)

    def __post_init__(self):
        s = self.settings
        f = s.control.flap_hz
        if f <= 0:
            raise DesignError("the wingbeat map needs a flapping frequency > 0 Hz")
        self.packed = S.pack_model(self.design, s)
        dt = self.packed.dt
        limits.check_wingbeat(f, dt)  # a wingbeat not too long for the step
        self.period_s = 1.0 / f
        steps = self.period_s / dt
        self.n_steps = round(steps)
        if abs(steps - self.n_steps) > 1e-6 * steps:
            raise DesignError(
                f"a wingbeat of {self.period_s:g} s is not a whole number of steps of "
                f"dt = {dt:g} s: choose sim.dt_s so that 1/(f dt) is an integer"
            )
        wind = s.aero.wind_m_s
        m = self.packed.model
        measures_heading = m.ints[dyn.F_CLOSED_LOOP] == dyn.CTRL_ATTITUDE and bool(
            np.any(m.fdc[dyn.FDC_K + dyn.ATT_HEADING] != 0.0)
            or np.any(m.fdc[dyn.FDC_K + dyn.N_ATT + dyn.ATT_HEADING] != 0.0)
        )
        keep = measures_heading if self.heading is None else self.heading
        self.heading_cyclic = wind[0] == 0.0 and wind[1] == 0.0 and not keep
        self.mirror_symmetric = wind[1] == 0.0  # the design and the law are mirror-symmetric
        if self.symmetric and not self.mirror_symmetric:
            raise DesignError(
                f"the symmetric (longitudinal) map needs a flight without side wind; the wind "
                f"{list(wind)} m/s blows from the side: use the full map"
            )
        self.n_f = len(self.packed.fdc_names)
        self.q1_ref = self.packed.q1_0.copy()
        self.crank_ref = 0.0
        self.flight_state = None  # (y, R, q1) where the last settle/sections left the flight
        self._build_names()

    # -- the section coordinates ---------------------------------------------------------

    def _build_names(self):
        omega = 2 * math.pi / self.period_s
        names, scale = [], []

        def add(name, sc):
            names.append(name)
            scale.append(sc)

        if self.symmetric:
            add("pitch", 1.0)
            for k in ("shoulder", "elbow"):
                add(f"{k} angle", 1.0)
            for k in ("shoulder", "elbow"):
                add(f"{k} rate", omega)
            add("forward speed", 1.0)
            add("vertical speed", 1.0)
            add("pitch rate", 0.1 * omega)
            add("crank rate", omega)
            for n in self.packed.fdc_names:
                add(f"FDC {n}", 1e-3)
            for n in self.packed.fdc_names:
                add(f"FDC {n} rate", 1e-3 * omega)
        else:
            if not self.heading_cyclic:
                add("yaw", 1.0)
            add("pitch", 1.0)
            add("roll", 1.0)
            for side in ("left", "right"):
                for k in ("shoulder", "elbow"):
                    add(f"{k} angle {side}", 1.0)
            for side in ("left", "right"):
                for k in ("shoulder", "elbow"):
                    add(f"{k} rate {side}", omega)
            for k in ("forward speed", "lateral speed", "vertical speed"):
                add(k, 1.0)
            for k in ("roll rate", "pitch rate", "yaw rate"):
                add(k, 0.1 * omega)
            add("crank rate", omega)
            for side in ("left", "right"):
                for n in self.packed.fdc_names:
                    add(f"FDC {n} {side}", 1e-3)
            for side in ("left", "right"):
                for n in self.packed.fdc_names:
                    add(f"FDC {n} rate {side}", 1e-3 * omega)
        self.names = names
        self.scale = np.array(scale)

    @property
    def n(self) -> int:
        return len(self.names)

    def to_section(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The section state x (n,) of a kernel state (y, R_WB)."""
        psi, theta, phi = euler_zyx(r)
        v_w = y[dyn.Y_V + 4 : dyn.Y_V + 7].copy()
        if self.heading_cyclic:
            c, s = math.cos(-psi), math.sin(-psi)
            v_w[0], v_w[1] = c * v_w[0] - s * v_w[1], s * v_w[0] + c * v_w[1]
        th = y[dyn.Y_TH : dyn.Y_TH + 4]
        rates = y[dyn.Y_V : dyn.Y_V + 4]
        om = y[dyn.Y_V + 7 : dyn.Y_V + 10]
        crank_rate = y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 1]
        nf = self.n_f
        lengths = y[dyn.Y_FDC : dyn.Y_FDC + 2 * nf]
        length_rates = y[dyn.Y_FDC + 2 * nf : dyn.Y_FDC + 4 * nf]
        if self.symmetric:
            return np.concatenate(
                [
                    [theta],
                    th[0:2],
                    rates[0:2],
                    [v_w[0], v_w[2], om[1]],
                    crank_rate,
                    lengths[:nf],
                    length_rates[:nf],
                ]
            )
        att = [theta, phi] if self.heading_cyclic else [psi, theta, phi]
        return np.concatenate([att, th, rates, v_w, om, crank_rate, lengths, length_rates])

    def from_section(
        self, x: np.ndarray, crank: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The kernel state (y, R_WB) of a section state x (position at the origin; the crank
        at ``crank``, default the section's)."""
        y = self.packed.y0.copy()
        y[dyn.Y_X : dyn.Y_X + 3] = 0.0
        y[dyn.Y_CRANK : dyn.Y_CRANK + 2] = self.crank_ref if crank is None else crank
        nf = self.n_f
        if self.symmetric:
            theta = x[0]
            r = rotation_zyx(0.0, theta, 0.0)
            y[dyn.Y_TH : dyn.Y_TH + 4] = np.tile(x[1:3], 2)
            y[dyn.Y_V : dyn.Y_V + 4] = np.tile(x[3:5], 2)
            y[dyn.Y_V + 4 : dyn.Y_V + 7] = [x[5], 0.0, x[6]]
            y[dyn.Y_V + 7 : dyn.Y_V + 10] = [0.0, x[7], 0.0]
            y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] = x[8]
            y[dyn.Y_FDC : dyn.Y_FDC + 2 * nf] = np.tile(x[9 : 9 + nf], 2)
            y[dyn.Y_FDC + 2 * nf : dyn.Y_FDC + 4 * nf] = np.tile(x[9 + nf : 9 + 2 * nf], 2)
            return y, r
        k = 2 if self.heading_cyclic else 3
        psi, theta, phi = (0.0, x[0], x[1]) if self.heading_cyclic else (x[0], x[1], x[2])
        r = rotation_zyx(psi, theta, phi)
        y[dyn.Y_TH : dyn.Y_TH + 4] = x[k : k + 4]
        y[dyn.Y_V : dyn.Y_V + 4] = x[k + 4 : k + 8]
        y[dyn.Y_V + 4 : dyn.Y_V + 7] = x[k + 8 : k + 11]
        y[dyn.Y_V + 7 : dyn.Y_V + 10] = x[k + 11 : k + 14]
        y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] = x[k + 14]
        y[dyn.Y_FDC : dyn.Y_FDC + 4 * nf] = x[k + 15 : k + 15 + 4 * nf]
        return y, r

    # -- the map ---------------------------------------------------------------------------

    def flow(self, y, r, q1, n_beats: int = 1, model: dyn.Model | None = None):
        """(y, R, q1, status) after n_beats wingbeats of time from a kernel state."""
        n = self.n_steps * n_beats
        _, status, _, y1, r1, q11 = S.rollout(
            model or self.packed.model, y, r, q1, self.packed.dt, n, n, 0.0, False
        )
        return y1, r1, q11, status

    def flow_to_crank(self, y, r, q1, turn: float = 2 * math.pi, model: dyn.Model | None = None):
        """(y, R, q1, status) when the crank has turned by exactly ``turn`` (rad) from y's crank
        angle: whole steps while more than 1.5 steps remain, then steps of the remaining time
        by the crank rate until the crank lies on the section (to 1e-13 rad)."""
        m = model or self.packed.model
        dt = self.packed.dt
        target = y[dyn.Y_CRANK] + turn
        n_turn = round(self.n_steps * turn / (2 * math.pi))
        n = max(1, n_turn - 2)
        _, status, _, y, r, q1 = S.rollout(m, y, r, q1, dt, n, n, 0.0, False)
        for _ in range(n_turn):
            if status != dyn.STATUS_OK:
                break
            gap = target - y[dyn.Y_CRANK]
            if abs(gap) < 1e-13:
                break
            h = gap / y[dyn.Y_CRANK_RATE]
            h = dt if h > 1.5 * dt else h
            _, status, _, y, r, q1 = S.rollout(m, y, r, q1, h, 1, 1, 0.0, False)
        return y, r, q1, status

    def flow_to_section(self, y, r, q1, model: dyn.Model | None = None):
        """:meth:`flow_to_crank` over one revolution: one wingbeat onto the section."""
        return self.flow_to_crank(y, r, q1, 2 * math.pi, model)

    def _one(self, x: np.ndarray, model: dyn.Model | None = None) -> np.ndarray:
        y, r = self.from_section(x)
        q1 = self.q1_ref
        for _ in range(self.beats):
            y, r, q1, status = self.flow_to_section(y, r, q1, model)
            if status != dyn.STATUS_OK:
                return np.full(self.n, np.nan)
        return self.to_section(y, r)

    def _pool_map(self, fn, *args):
        tasks = len(args[0])
        with ThreadPoolExecutor(max(1, min(self.workers or os.cpu_count() or 1, tasks))) as pool:
            return list(pool.map(fn, *args))

    def __call__(self, xs: np.ndarray, models=None) -> np.ndarray:
        """P^beats on a batch (B, n) -> (B, n), in parallel; NaN rows for failed wingbeats."""
        xs = np.atleast_2d(xs)
        models = models or [None] * len(xs)
        return np.array(self._pool_map(self._one, xs, models))

    def settle(self, n_beats: int = SETTLE_BEATS) -> np.ndarray:
        """The section state after n_beats wingbeats from the settings' initial state (the
        orbit's first guess); it also fixes the KS warm start and the crank reference."""
        limits.refuse_above(
            self.n_steps * n_beats,
            "MAX_RK4_STEPS",
            unit="RK4 steps",
            what=f"a settling run of {n_beats} wingbeats of {self.n_steps} steps",
            way_out="give fewer settle beats (--settle-beats) or a higher control.flap_hz",
        )
        p = self.packed
        y, r, q1, status = self.flow(p.y0, p.r0, p.q1_0, n_beats)
        if status != dyn.STATUS_OK:
            raise SettlingFailed(
                f"the {n_beats}-wingbeat settling run failed: "
                f"{S.failure_reason(self.packed, status, y, q1)}"
            )
        self.q1_ref = q1.copy()
        self.crank_ref = float(y[dyn.Y_CRANK])
        self.flight_state = (y, r, q1)
        return self.to_section(y, r)

    def sections(self, n_beats: int) -> np.ndarray:
        """The flight continued from where :meth:`settle` (or the last call) left it: its
        section states, one per wingbeat (≤ n_beats rows: fewer if it fails)."""
        if self.flight_state is None:
            raise RuntimeError("WingbeatMap.sections continues a flight: call settle() first")
        y, r, q1 = self.flight_state
        out = []
        for _ in range(n_beats):
            y1, r1, q11, status = self.flow_to_section(y, r, q1)
            if status != dyn.STATUS_OK:
                break
            y, r, q1 = y1, r1, q11
            out.append(self.to_section(y, r))
        self.flight_state = (y, r, q1)
        return np.array(out).reshape(-1, self.n)

    def adopt(self, other: WingbeatMap) -> None:
        """Take another map's section reference (crank angle and KS warm start): the maps of
        two strip models, or the symmetric and the full map, of one design then share their
        section."""
        self.q1_ref = other.q1_ref.copy()
        self.crank_ref = other.crank_ref

    # -- the mirror symmetry ---------------------------------------------------------------

    def symmetry_bases(self) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """For the full map: E (n, n_s) with x = E x_s the full state of a symmetric map's state
        x_s (both wings alike), N (n, n − n_s) an orthonormal basis of the antisymmetric
        motions (scaled coordinates), and the names of N's columns.

        The mirror y → −y negates yaw, roll, the lateral speed and the roll and yaw rates and
        swaps the wings (their angles, rates and FDCs): E spans what it leaves alone, N what it
        negates.
        """
        if self.symmetric:
            raise ValueError("symmetry_bases is for the full map")
        sym_names = WingbeatMap._symmetric_names(self)
        index = {name: i for i, name in enumerate(self.names)}
        e = np.zeros((self.n, len(sym_names)))
        for j, name in enumerate(sym_names):
            pair = [index.get(f"{name} {side}") for side in ("left", "right")]
            if pair[0] is not None:
                e[pair, j] = 1.0
            else:
                e[index[name], j] = 1.0
        anti, anti_names = [], []
        for name in ("yaw", "roll", "lateral speed", "roll rate", "yaw rate"):
            if name in index:
                col = np.zeros(self.n)
                col[index[name]] = 1.0
                anti.append(col)
                anti_names.append(name)
        for name in sym_names:
            left, right = index.get(f"{name} left"), index.get(f"{name} right")
            if left is not None:
                col = np.zeros(self.n)
                col[left], col[right] = 1.0 / math.sqrt(2.0), -1.0 / math.sqrt(2.0)
                anti.append(col)
                anti_names.append(f"{name} left − right")
        return e, np.array(anti).T, anti_names

    @staticmethod
    def _symmetric_names(wmap: WingbeatMap) -> list[str]:
        names = ["pitch", "shoulder angle", "elbow angle", "shoulder rate", "elbow rate"]
        names += ["forward speed", "vertical speed", "pitch rate", "crank rate"]
        names += [f"FDC {n}" for n in wmap.packed.fdc_names]
        names += [f"FDC {n} rate" for n in wmap.packed.fdc_names]
        return names

    def longitudinal_share(self, vectors: np.ndarray) -> np.ndarray:
        """The share (0…1) of each (scaled) eigenvector column in the mirror-symmetric motions:
        1 for a longitudinal mode, 0 for a lateral one (full map; all 1 on the symmetric)."""
        if self.symmetric:
            return np.ones(vectors.shape[1])
        _, n_anti, _ = self.symmetry_bases()
        anti = np.sum(np.abs(n_anti.T @ vectors) ** 2, axis=0)
        return 1.0 - anti / np.sum(np.abs(vectors) ** 2, axis=0)


# ---------------------------------------------------------------------------------------------
# The orbit


@dataclass(frozen=True)
class Orbit:
    """A periodic orbit of a wingbeat map, and how it was found (:func:`find_orbit`).

    Attributes
    ----------
    fixed_point : aerobat.floquet.FixedPoint
        On the map P^period_beats.
    period_beats : int
    first_guess : str
        Which state the converged (or best) solve started from.
    flight : dict
        What the flight from the settings' initial state did: ``beats`` flown, ``settles``
        (its last wingbeat's scaled change below 1e-6), ``recurrence_beats`` (p ≥ 1 with the
        smallest scaled distance between its last state and the one p wingbeats before) and
        that ``recurrence`` distance.
    attempts : list of dict
        Every solve: first guess, period, status, residual.
    evaluations : int
        Wingbeat-map evaluations, the flight's wingbeats included.
    """

    fixed_point: floquet.FixedPoint
    period_beats: int
    first_guess: str
    flight: dict
    attempts: list
    evaluations: int = 0


def _recurrence(xs: np.ndarray, scale: np.ndarray) -> tuple[int, float]:
    """(p, d): the p ≥ 1 minimising the scaled distance d between the last state and the one
    p wingbeats before it."""
    last = xs[-1]
    d = np.max(np.abs(xs[-2::-1] - last) / scale, axis=1)
    p = int(np.argmin(d)) + 1
    return p, float(d[p - 1])


def find_orbit(
    wmap: WingbeatMap,
    *,
    settle_beats: int = SETTLE_BEATS,
    search_beats: int = SEARCH_BEATS,
    step: float | None = None,
    tol: float = NEWTON_TOL,
    max_iter: int = 8,
    max_period: int = MAX_PERIOD,
    start: np.ndarray | None = None,
    start_label: str = "the given state",
    section: WingbeatMap | None = None,
    search: bool = True,
    monodromy: bool = True,
) -> Orbit:
    """The periodic orbit of the wingbeat map nearest the settings' flight (module docstring).

    1. Shooting (Levenberg–Marquardt) from ``start``, or else from the state after
       ``settle_beats`` wingbeats of the settings' flight.
    2. If that does not converge: the flight continued ``search_beats`` wingbeats, and shooting
       from the state it reaches (a flight settling onto a stable orbit), from the mean of its
       last recurrence (the centre of a cycle it locks into: an unstable orbit it circles), and
       from its closest return (the smallest one-wingbeat change).
    3. If none converges and the flight recurs every p ≤ ``max_period`` wingbeats: shooting on
       P^p from its last state (a period-p orbit).

    ``monodromy``: the returned orbit's monodromy by central differences (else the solve's
    last Jacobian, good to O(step): enough to follow an orbit).

    ``section``: a map whose section (crank angle, KS warm start) to take, so that ``start``
    (a state of that map) need not wait for a settling flight; ``search=False`` stops after
    ``start`` (a continuation step).

    Returns
    -------
    Orbit
        The first converged solve, else the best (the smallest residual), with every attempt.

    Raises
    ------
    LimitError
        Before any flight, where the settling run and the search would fly more than
        :data:`aerobat.limits.MAX_RK4_STEPS`.
    """
    if search:
        limits.refuse_above(
            wmap.n_steps * (settle_beats + search_beats),
            "MAX_RK4_STEPS",
            unit="RK4 steps",
            what=f"an orbit search of {settle_beats} settling and {search_beats} search "
            f"wingbeats of {wmap.n_steps} steps",
            way_out="give fewer --settle-beats or --search-beats",
        )
    orbit = _find_orbit(
        wmap,
        settle_beats=settle_beats,
        search_beats=search_beats,
        step=fd_step(wmap.settings, step),
        tol=tol,
        max_iter=max_iter,
        max_period=max_period,
        start=start,
        start_label=start_label,
        section=section,
        search=search,
    )
    if not monodromy:
        return orbit
    p = wmap
    if orbit.period_beats != 1:
        p = WingbeatMap(
            wmap.design,
            wmap.settings,
            wmap.symmetric,
            wmap.workers,
            orbit.period_beats,
            heading=wmap.heading,
        )
        p.adopt(wmap)
    fp = orbit.fixed_point
    mono = central_monodromy(p, fp.x, step)
    if not np.all(np.isfinite(mono)):
        raise floquet.FloquetError(
            f"the map fails within a difference step of the orbit (residual {fp.residual:.3g}):"
            " a perturbed rollout stopped, so there is no monodromy matrix"
        )
    a_end = floquet.scaled(mono, wmap.scale) - np.eye(wmap.n)
    fp = replace(
        fp,
        monodromy=mono,
        evaluations=fp.evaluations + 2 * wmap.n,
        sigma_min=float(np.linalg.svd(a_end, compute_uv=False)[-1]),
    )
    return replace(
        orbit, fixed_point=fp, evaluations=orbit.evaluations + 2 * wmap.n * orbit.period_beats
    )


def _find_orbit(
    wmap: WingbeatMap,
    *,
    settle_beats: int,
    search_beats: int,
    step: float,
    tol: float,
    max_iter: int,
    max_period: int,
    start: np.ndarray | None,
    start_label: str,
    section: WingbeatMap | None,
    search: bool,
) -> Orbit:
    """:func:`find_orbit` without the final monodromy."""
    attempts: list[dict] = []
    best: tuple[floquet.FixedPoint, int, str] | None = None
    wingbeats = 0  # evaluations, in wingbeats

    first_iter = max(1, min(3, max_iter))  # the settled state: a short try before the search

    def solve(x0, label, period=1, max_iter=max_iter):
        nonlocal best, wingbeats
        p = wmap
        if period != 1:
            p = WingbeatMap(
                wmap.design, wmap.settings, wmap.symmetric, wmap.workers, period, wmap.heading
            )
            p.adopt(wmap)
        try:
            fp = floquet.newton_fixed_point(
                p, x0, wmap.scale, step=step, tol=tol, max_iter=max_iter, monodromy=False
            )
        except floquet.FloquetError as err:
            attempts.append({"first_guess": label, "period_beats": period, "error": str(err)})
            return None
        wingbeats += fp.evaluations * period
        attempts.append(
            {
                "first_guess": label,
                "period_beats": period,
                "status": fp.status,
                "residual": fp.residual,
                "jacobians": fp.iterations,
            }
        )
        if best is None or fp.residual < best[0].residual:
            best = (fp, period, label)
        return fp if fp.converged else None

    flight = {"beats": 0}
    if section is not None:
        wmap.adopt(section)
    if start is not None:
        if section is None:
            wmap.settle(settle_beats)  # the section (the crank angle) of the settled flight
            flight = {"beats": settle_beats}
        fp = solve(np.asarray(start, float), start_label)
        if fp is not None:
            return Orbit(fp, 1, start_label, flight, attempts, wingbeats)
        if not search:
            return _best_orbit(best, flight, attempts, wingbeats)
    x_settled = wmap.settle(settle_beats)
    wingbeats += settle_beats if flight["beats"] == 0 else 0
    flight = {"beats": settle_beats}
    label = f"the flight's state after {settle_beats} wingbeats"
    fp = solve(x_settled, label, max_iter=first_iter)
    if fp is not None:
        return Orbit(fp, 1, label, flight, attempts, wingbeats)
    xs = np.vstack([x_settled, wmap.sections(search_beats)])
    beats = settle_beats + len(xs) - 1
    wingbeats += len(xs) - 1
    steps = np.max(np.abs(np.diff(xs, axis=0)) / wmap.scale, axis=1)
    p, dist = _recurrence(xs, wmap.scale) if len(xs) > 2 else (1, float("inf"))
    flight = {
        "beats": beats,
        "settles": bool(steps.size and steps[-1] < 1e-6),
        "recurrence_beats": p,
        "recurrence": dist,
        "last_step": float(steps[-1]) if steps.size else float("nan"),
    }
    if len(xs) - 1 < search_beats:
        flight["failed_after_beats"] = beats
    guesses = [(xs[-1], f"the flight's state after {beats} wingbeats")]
    if p > 1 and len(xs) > p:
        guesses.append((xs[-p:].mean(axis=0), f"the centre of the flight's {p}-wingbeat cycle"))
    k = int(np.argmin(steps)) if steps.size else 0
    guesses.append((xs[k], f"the flight's closest return (after {settle_beats + k} wingbeats)"))
    for x0, label in guesses:
        fp = solve(x0, label)
        if fp is not None:
            return Orbit(fp, 1, label, flight, attempts, wingbeats)
    if best is not None and best[1] == 1 and best[0].residual < POLISH_BELOW:
        # the best attempt came close: give it a second budget from where it stopped
        label = best[2] + ", again"
        fp = solve(best[0].x, label)
        if fp is not None:
            return Orbit(fp, 1, label, flight, attempts, wingbeats)
    if 1 < p <= max_period and dist < 0.05:
        label = f"the flight's state after {beats} wingbeats, as a period-{p} orbit"
        fp = solve(xs[-1], label, period=p)
        if fp is not None:
            return Orbit(fp, p, label, flight, attempts, wingbeats)
    return _best_orbit(best, flight, attempts, wingbeats)


def _best_orbit(best, flight, attempts, wingbeats) -> Orbit:
    if best is None:
        raise floquet.FloquetError(
            "no first guess of the orbit gives a Jacobian: "
            + "; ".join(a.get("error", a.get("status", "")) for a in attempts)
        )
    fp, period, label = best
    return Orbit(fp, period, label, flight, attempts, wingbeats)


def fd_step(settings: Settings, step: float | None = None) -> float:
    """The central-difference step (scaled) of the settings' strip model (:data:`FD_STEP`),
    unless one is given."""
    return FD_STEP[settings.aero.model] if step is None else step


def central_monodromy(wmap: WingbeatMap, x: np.ndarray, step: float | None = None) -> np.ndarray:
    """∂P/∂x (n, n) in the section's units at the state x, by central differences in one
    batch of 2n wingbeats (:func:`aerobat.floquet.jacobian`); scaled: ``floquet.scaled``."""
    return floquet.jacobian(wmap, x, fd_step(wmap.settings, step) * wmap.scale)


def orbit_pitch(wmap: WingbeatMap, x: np.ndarray, beats: int = 1) -> np.ndarray:
    """The pitch θ_y (rad) at every RK4 step of ``beats`` wingbeats from the section state x
    (its first sample x's own)."""
    y, r = wmap.from_section(x)
    n = wmap.n_steps * beats
    samples, _, done, *_ = S.rollout(
        wmap.packed.model, y, r, wmap.q1_ref, wmap.packed.dt, n, 1, 0.0, True
    )
    return samples[: done + 1, S.C_PITCH]


def saturation(wmap: WingbeatMap, x: np.ndarray, beats: int = 1) -> dict | None:
    """The closed loop's saturation along ``beats`` wingbeats from the section state x: the
    share of RK4 steps at which l_ref,zp + K_c (θ_y,ref − θ_y) lies outside [l_min, l_max]
    for any FDC, and for each (None in open loop).

    The pitch is the kernel's at every step; the law's own clip is what this counts."""
    m = wmap.packed.model
    if m.ints[dyn.F_CLOSED_LOOP] == 0:
        return None
    pitch = orbit_pitch(wmap, x, beats)
    fdc = m.fdc
    l_free = fdc[dyn.FDC_ZP][None, :] + np.outer(m.s[dyn.S_PITCH_REF] - pitch, fdc[dyn.FDC_KC])
    out = (l_free < fdc[dyn.FDC_MIN][None, :]) | (l_free > fdc[dyn.FDC_MAX][None, :])
    names = wmap.packed.fdc_names
    return {
        "fraction": float(np.mean(np.any(out, axis=1))),
        "by_fdc": {n: float(v) for n, v in zip(names, out.mean(axis=0), strict=True)},
        "beats": beats,
    }


def lateral_block(full: WingbeatMap, x_full: np.ndarray, step: float) -> tuple[np.ndarray, int]:
    """The full map's monodromy restricted to the antisymmetric motions (scaled, in the basis
    of :meth:`WingbeatMap.symmetry_bases`) at a mirror-symmetric state, by central differences
    along the basis: P(x + h n) and P(x − h n) are each other's mirror images there, so their
    difference is exactly antisymmetric."""
    _, n_anti, _ = full.symmetry_bases()
    sc = full.scale
    d = n_anti * sc[:, None] * step  # (n, m) the steps, full units
    xs = np.vstack([x_full + d.T, x_full - d.T])
    out = full(xs)
    m = n_anti.shape[1]
    cols = (out[:m] - out[m:]) / (2.0 * step) / sc  # (m, n) scaled responses
    return n_anti.T @ cols.T, 2 * m


def continue_orbit(
    design: Design,
    path: list[Settings],
    x0: np.ndarray,
    section: WingbeatMap,
    *,
    symmetric: bool,
    step: float | None = None,
    tol: float = NEWTON_TOL,
    workers: int | None = None,
    label: str = "continued",
    depth: int = 1,
    before: Settings | None = None,
) -> Solved | None:
    """The orbit of ``path[-1]`` by continuation: each settings' orbit shot from the one
    before (``x0`` that of the settings before ``path[0]``, a state of ``section``'s map), a
    step halved up to ``depth`` times where it does not converge (None: it never did).

    For a gain raised in steps (``[K/4, K/2, 3K/4, K]``) the orbit moves a little each time,
    where the flight from rest may not find it at all. ``before``: the settings of x0 (for
    halving the first step)."""
    x, sec, solved = x0, section, None
    for i, settings in enumerate(path):
        solved = solve_orbit(
            design,
            settings,
            symmetric=symmetric,
            step=step,
            tol=tol,
            workers=workers,
            start=x,
            start_label=label,
            section=sec,
            search=False,
            max_iter=CONTINUATION_ITER,
            monodromy=False,
        )
        if not solved.fp.converged:
            if depth == 0:
                return None
            prev = path[i - 1] if i > 0 else before
            mid = _midway(prev, settings)
            if mid is None:
                return None
            sub = continue_orbit(
                design,
                [mid, settings],
                x,
                sec,
                symmetric=symmetric,
                step=step,
                tol=tol,
                workers=workers,
                label=label,
                depth=depth - 1,
                before=prev,
            )
            if sub is None:
                return None
            solved = sub
        x, sec = solved.fp.x, solved.wmap
    return solved


def _midway(a: Settings | None, b: Settings) -> Settings | None:
    """The settings halfway between two of a gain path (their K_c averaged: open loop's is
    0), else None."""
    kb = b.control.kc_mm_per_deg
    if a is None or kb is None or b.control.controller != "pitch":
        return None
    ka = a.control.kc_mm_per_deg if a.control.controller == "pitch" else None
    ka = (0.0,) * len(kb) if ka is None else ka
    kc = tuple(0.5 * (u + v) for u, v in zip(ka, kb, strict=True))
    return b.with_overrides(control={"kc_mm_per_deg": kc})


@dataclass
class Solved:
    """An orbit solved on the model the settings name (:func:`solve_orbit`)."""

    wmap: WingbeatMap  # the map of that model (P^period)
    fp: floquet.FixedPoint
    orbit: Orbit  # the search (on the smooth model)
    search: dict | None  # the smooth orbit the seed's was continued from (seed model)
    method: str
    evaluations: int


def solve_orbit(
    design: Design,
    settings: Settings,
    *,
    symmetric: bool,
    settle_beats: int = SETTLE_BEATS,
    search_beats: int = SEARCH_BEATS,
    step: float | None = None,
    tol: float = NEWTON_TOL,
    workers: int | None = None,
    start: np.ndarray | None = None,
    start_label: str = "the given state",
    section: WingbeatMap | None = None,
    search: bool = True,
    max_iter: int = 8,
    monodromy: bool = True,
) -> Solved:
    """The orbit of the settings' strip model: :func:`find_orbit` on the smooth model, and for
    the seed model that orbit continued onto the seed's map (shooting from it with the seed's
    difference step, :data:`FD_STEP`)."""
    model = settings.aero.model
    search_settings = with_aero_model(settings, "smooth")
    search_map = WingbeatMap(design, search_settings, symmetric=symmetric, workers=workers)
    h_search = FD_STEP["smooth"] if (step is None or model == "seed") else step
    orbit = find_orbit(
        search_map,
        settle_beats=settle_beats,
        search_beats=search_beats,
        step=h_search,
        tol=tol,
        start=start,
        start_label=start_label,
        section=section,
        search=search,
        max_iter=max_iter,
        monodromy=monodromy and model != "seed",
    )
    fp = orbit.fixed_point
    method = f"{fp.method} shooting, central differences h = {h_search:g} (scaled)"
    if model != "seed":
        wmap = search_map
        if orbit.period_beats != 1:
            wmap = WingbeatMap(design, settings, symmetric, workers, orbit.period_beats)
            wmap.adopt(search_map)
        return Solved(wmap, fp, orbit, None, method, orbit.evaluations)
    seed_map = WingbeatMap(design, settings, symmetric, workers, orbit.period_beats)
    seed_map.adopt(search_map)
    h_seed = FD_STEP["seed"] if step is None else step
    search = {
        "model": model_label(search_settings),
        "orbit_residual": fp.residual,
        "converged": fp.converged,
        "max_abs": float(np.max(np.abs(floquet.multipliers(fp.monodromy)[0]))),
        "monodromy": "the search's last Jacobian (forward differences)",
        "pitch_deg": math.degrees(fp.x[search_map.names.index("pitch")]),
    }
    fp_seed = floquet.newton_fixed_point(
        seed_map,
        fp.x,
        seed_map.scale,
        step=h_seed,
        tol=tol,
        max_iter=SEED_ITER,
        monodromy=monodromy,
    )
    method = (
        f"{fp.method} shooting on the smooth model (h = {h_search:g}), continued onto the "
        f"seed model's map (h = {h_seed:g}, scaled)"
    )
    return Solved(seed_map, fp_seed, orbit, search, method, orbit.evaluations + fp_seed.evaluations)


# ---------------------------------------------------------------------------------------------
# The linearised map with inputs


@dataclass(frozen=True)
class Input:
    """A constant input of the wingbeat map: ``apply(model, δ)`` is the Model with the input
    moved by δ (``si_per_unit`` × δ in SI), held over the map's time."""

    name: str
    unit: str
    si_per_unit: float
    apply: Callable[[dyn.Model, float], dyn.Model]


def _model_with_fdc_ref(model: dyn.Model, l_zp: np.ndarray) -> dyn.Model:
    fdc = model.fdc.copy()
    fdc[dyn.FDC_ZP] = l_zp
    return model._replace(fdc=fdc)


def fdc_reference_inputs(wmap: WingbeatMap) -> list[Input]:
    """The FDC references l_ref,zp, both wings alike (the seed's inputs), one per FDC, in mm.
    In closed loop the input moves l_ref,zp under the law: Δl_ref = Δl_ref,zp before the clip."""
    inputs = []
    for j, name in enumerate(wmap.packed.fdc_names):

        def apply(model, delta, j=j):
            l_zp = model.fdc[dyn.FDC_ZP].copy()
            l_zp[j] += 1e-3 * delta
            return _model_with_fdc_ref(model, l_zp)

        inputs.append(Input(f"l_ref {name}", "mm", 1e-3, apply))
    return inputs


def linearise(
    wmap: WingbeatMap, x: np.ndarray, step: float | None = None, inputs: list[Input] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """x⁺ = A x + B u about a section state x: A = ∂P/∂x, B (n, m) = ∂P/∂u (section units per
    input unit), u the ``inputs`` held over the wingbeat (default the FDC references, mm), by
    central differences in one batch."""
    step = fd_step(wmap.settings, step)
    inputs = fdc_reference_inputs(wmap) if inputs is None else inputs
    n, m = wmap.n, len(inputs)
    eye = np.eye(n)
    xs = [x + step * wmap.scale[j] * eye[j] for j in range(n)]
    xs += [x - step * wmap.scale[j] * eye[j] for j in range(n)]
    models = [None] * (2 * n)
    for sign in (1.0, -1.0):
        for inp in inputs:
            xs.append(x)
            models.append(inp.apply(wmap.packed.model, sign * step))
    out = wmap(np.array(xs), models)
    a = ((out[:n] - out[n : 2 * n]) / (2 * step * wmap.scale)[:, None]).T
    b = ((out[2 * n : 2 * n + m] - out[2 * n + m :]) / (2 * step)).T
    return a, b


#: the lifted model (aerobat.lawdesign), shared by every law


def piece_responses(
    wmap: WingbeatMap,
    x: np.ndarray,
    *,
    pieces: int,
    step: float,
    state_dirs: np.ndarray,
    models_at: Callable[[float], list],
) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of each piece map (a crank turn of 2π/pieces) about the orbit
    through the section state x, all pieces in one batch.

    Parameters
    ----------
    state_dirs : (n, k) array
        The state directions to perturb, in section units per unit of each direction.
    models_at : callable
        ``models_at(h)``: the Models with each input moved by h (its units).

    Returns
    -------
    x_starts : (pieces, n) array
        The orbit at the start of each piece (section units).
    diff : (pieces, k + n_inputs, n) array
        The scaled response (section state / scale) per unit of each direction, then of each
        input.
    """
    if wmap.n_steps % pieces:
        raise ValueError(f"{pieces} pieces do not divide a wingbeat of {wmap.n_steps} steps")
    turn = 2 * math.pi / pieces
    y, r = wmap.from_section(x)
    q1 = wmap.q1_ref
    starts = []  # (section state, crank angle, KS warm start) at the start of each piece
    for _ in range(pieces):
        starts.append((wmap.to_section(y, r), float(y[dyn.Y_CRANK]), q1.copy()))
        y, r, q1, status = wmap.flow_to_crank(y, r, q1, turn)
        if status != dyn.STATUS_OK:
            raise floquet.FloquetError("the orbit's rollout failed while linearising it")

    def piece(args):
        xi, i, model = args
        _, crank, q1i = starts[i]
        yi, ri = wmap.from_section(xi, crank=crank)
        y1, r1, _, st = wmap.flow_to_crank(yi, ri, q1i, turn, model)
        return wmap.to_section(y1, r1) if st == dyn.STATUS_OK else np.full(wmap.n, np.nan)

    tasks = []
    for i, (xi, _, _) in enumerate(starts):
        for sign in (1.0, -1.0):
            tasks.extend((xi + sign * step * d, i, None) for d in state_dirs.T)
            tasks.extend((xi, i, model) for model in models_at(sign * step))
    out = np.array(wmap._pool_map(piece, tasks)).reshape(pieces, 2, -1, wmap.n)
    if not np.all(np.isfinite(out)):
        raise floquet.FloquetError("a piece's difference rollout failed near the orbit")
    diff = (out[:, 0] - out[:, 1]) / (2 * step) / wmap.scale[None, None, :]
    return np.array([s[0] for s in starts]), diff


def lifted_linearisation(
    wmap: WingbeatMap,
    x: np.ndarray,
    *,
    pieces: int = PIECES,
    step: float | None = None,
    inputs: list[Input] | None = None,
) -> lawdesign.Lifted:
    """:class:`Lifted` about the orbit through the section state x: the orbit flown piece by
    piece (crank turns of 2π/pieces), each piece map's Jacobians by central differences, all
    pieces in one batch (as many wingbeats in all as one wingbeat Jacobian).

    A law that acts at every step, such as the pitch stabiliser, is the limit of many pieces
    with its input held over each: docs/stability.md measures the difference."""
    step = fd_step(wmap.settings, step)
    inputs = fdc_reference_inputs(wmap) if inputs is None else inputs
    n = wmap.n
    x_starts, diff = piece_responses(
        wmap,
        x,
        pieces=pieces,
        step=step,
        state_dirs=np.diag(wmap.scale),
        models_at=lambda h: [inp.apply(wmap.packed.model, h) for inp in inputs],
    )
    a = np.transpose(diff[:, :n], (0, 2, 1))  # column j: the response to state j (scaled)
    b = np.transpose(diff[:, n:], (0, 2, 1))  # per input unit
    return lawdesign.Lifted(
        a=a,
        b=b,
        x=x_starts,
        names=list(wmap.names),
        input_names=[inp.name for inp in inputs],
    )
