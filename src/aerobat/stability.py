"""Stability of the wingbeat: the robot's wingbeat map, its periodic orbit, Floquet multipliers,
and the pitch stabiliser K_c designed on the linearised map (docs/stability.md).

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
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from aerobat import dynamics as dyn
from aerobat import floquet, lawdesign, limits
from aerobat import sim as S
from aerobat.design import Design, DesignError, load_design
from aerobat.design.settings import Settings
from aerobat.outcome import FlightFailed, NotStabilisable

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
PIECES = 20  # sub-sections per wingbeat of the lifted linearisation (synthesize_kc)
LINEAR_SHARE = 0.5  # of an FDC's room to its bound the law's swing on the orbit may use (the
# other half for the deviations it corrects: a few degrees of pitch)
GAIN_PATH = (0.1, 0.25, 0.5, 0.75, 1.0)  # the gain raised in these steps to follow the orbit
REFINED_GAIN = 0.01  # refinement stops when the gain moves less than this share of itself
AeroModel = Literal["seed", "smooth"]
#: the strip model of the analysis unless told otherwise: the smooth one, whose map can be
#: differentiated (docs/stability.md, What limits the orbit); flights keep the settings' (seed)
ANALYSIS_MODEL: AeroModel = "smooth"


class SettlingFailed(floquet.FloquetError, FlightFailed):
    """The flight that gives an orbit's first guess failed (a rod stretched, a tumble): an
    answer about the robot at these settings, not bad input."""


def euler_zyx(r: np.ndarray) -> tuple[float, float, float]:
    """(ψ, θ, φ) with R = R_z(ψ) R_y(θ) R_x(φ); θ is the pitch, positive nose-down."""
    # one home: aerobat.so3.euler_zyx (imported here so that only this body changes)
    from aerobat.so3 import euler_zyx as so3_euler_zyx

    return so3_euler_zyx(r)


def rotation_zyx(psi: float, theta: float, phi: float) -> np.ndarray:
    """R_z(ψ) R_y(θ) R_x(φ)."""
    cz, sz = math.cos(psi), math.sin(psi)
    cy, sy = math.cos(theta), math.sin(theta)
    cx, sx = math.cos(phi), math.sin(phi)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return rz @ ry @ rx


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
    """
    orbit = _find_orbit(
        wmap,
        settle_beats=settle_beats,
        search_beats=search_beats,
        step=FD_STEP[wmap.settings.aero.model] if step is None else step,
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
    h = (FD_STEP[wmap.settings.aero.model] if step is None else step) * wmap.scale
    mono = floquet.jacobian(p, fp.x, h)
    if not np.all(np.isfinite(mono)):
        raise floquet.FloquetError(
            f"the map fails within a difference step of the orbit (residual {fp.residual:.3g}):"
            " a perturbed rollout stopped, so there is no monodromy matrix"
        )
    a_end = mono * wmap.scale[None, :] / wmap.scale[:, None] - np.eye(wmap.n)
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


def _lateral_block(full: WingbeatMap, x_full: np.ndarray, step: float) -> tuple[np.ndarray, int]:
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
) -> _Solved | None:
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
class _Solved:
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
) -> _Solved:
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
        return _Solved(wmap, fp, orbit, None, method, orbit.evaluations)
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
    return _Solved(
        seed_map, fp_seed, orbit, search, method, orbit.evaluations + fp_seed.evaluations
    )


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
    design = design if isinstance(design, Design) else load_design(design)
    settings = with_aero_model(settings or Settings(), aero_model)
    model = settings.aero.model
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
        lat, n_eval = _lateral_block(full, x, FD_STEP[model] if step is None else step)
        evaluations += n_eval
        lat_values, lat_vectors = np.linalg.eig(lat)
        # the full monodromy, scaled: E M_s E⁺ + N M_a Nᵀ
        m_s = fp.monodromy * wmap.scale[None, :] / wmap.scale[:, None]
        m_full_s = e @ m_s @ np.linalg.pinv(e) + n_anti @ lat @ n_anti.T
        scale, names = full.scale, full.names
        monodromy = m_full_s * scale[:, None] / scale[None, :]  # back from scaled units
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
    step = FD_STEP[wmap.settings.aero.model] if step is None else step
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
Lifted = lawdesign.Lifted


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
) -> Lifted:
    """:class:`Lifted` about the orbit through the section state x: the orbit flown piece by
    piece (crank turns of 2π/pieces), each piece map's Jacobians by central differences, all
    pieces in one batch (as many wingbeats in all as one wingbeat Jacobian).

    A law that acts at every step, such as the pitch stabiliser, is the limit of many pieces
    with its input held over each: docs/stability.md measures the difference."""
    step = FD_STEP[wmap.settings.aero.model] if step is None else step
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
    return Lifted(
        a=a,
        b=b,
        x=x_starts,
        names=list(wmap.names),
        input_names=[inp.name for inp in inputs],
    )


# ---------------------------------------------------------------------------------------------
# K_c from the linearised wingbeat map


#: JSON keys of a synthesis result -> (units, description)
SYNTHESIS = {
    "kc_mm_per_deg": ("mm/deg", "K_c of l_ref = l_ref,zp + K_c (θ_y,ref − θ_y), by FDC"),
    "pitch_ref_deg": ("deg", "θ_y,ref: the open-loop orbit's wingbeat-mean pitch"),
    "model": ("", "the strip model of every number"),
    "map": ("", "longitudinal: the synthesis and its predictions are on the symmetric map"),
    "closed_loop_max_abs": (
        "1",
        "predicted largest |λ| with K_c: the kernel's closed loop linearised about the gain's "
        "own orbit (symmetric map), else the lifted model's",
    ),
    "closed_loop_multipliers": ("1", "predicted multipliers with K_c [re, im], largest first"),
    "held_max_abs": ("1", "the prediction of the per-wingbeat model (l_ref held a wingbeat)"),
    "lifted_max_abs": ("1", "the lifted model's prediction (l_ref held over each piece)"),
    "open_loop_max_abs": ("1", "largest |λ| of the open-loop map"),
    "lqr_max_abs": ("1", "largest |λ| with the full-state LQR gain (per-wingbeat model)"),
    "open_loop_residual": ("1", "scaled residual of the open-loop orbit linearised about"),
    "linearised_about": ("", "the orbit of the last linearisation: open loop, or closed loop"),
    "closed_loop_check": ("", "the kernel's closed loop with K_c: its orbit and multipliers"),
    "kc_limit_mm_per_deg": (
        "mm/deg",
        "the |K_c| bound by FDC: the given one, or less where "
        "the law's swing on the orbit would reach the FDC's bounds",
    ),
    "pitch_swing_deg": ("deg", "max |θ_y − θ_y,ref| within the open-loop orbit's wingbeat"),
    "projected": ("", "the last projection's gain and prediction, where K_c is not it"),
    "pieces": ("1", "sub-sections per wingbeat of the lifted linearisation"),
    "q_pitch": ("1", "LQR weight on pitch (rad²)"),
    "r_fdc": ("1", "LQR weight on each FDC reference (mm²)"),
    "dt_s": ("s", "RK4 step of the wingbeat map: sim.dt_s, or the automatic one"),
    "wall_s": ("s", "wall time"),
}


@dataclass(frozen=True)
class Synthesis:
    """K_c designed on the linearised wingbeat map (:data:`SYNTHESIS`)."""

    kc_mm_per_deg: dict[str, float]
    closed_loop_max_abs: float
    open_loop_max_abs: float
    lqr_max_abs: float
    pitch_ref_deg: float
    q_pitch: float
    r_fdc: float
    wall_s: float
    full_state_gain: np.ndarray = field(repr=False)
    model: str = "seed"
    map: str = "longitudinal"
    closed_loop_multipliers: list = field(default_factory=list)
    held_max_abs: float = float("nan")
    lifted_max_abs: float = float("nan")
    open_loop_residual: float = float("nan")
    linearised_about: str = "open loop"
    closed_loop_check: dict | None = None
    pieces: int = PIECES
    kc_limit_mm_per_deg: dict = field(default_factory=dict)
    pitch_swing_deg: float = float("nan")
    projected: dict | None = None
    dt_s: float = math.nan

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in SYNTHESIS}


_rho = lawdesign.rho
lqr = lawdesign.lqr


def project_pitch_gain(
    lifted: Lifted,
    q: np.ndarray,
    r_fdc: float,
    i_pitch: int,
    k0: np.ndarray,
    bound,
    k_base: np.ndarray | None = None,
):
    """The pitch-only gain k (input units per rad): :func:`aerobat.lawdesign.project` with the
    pitch as the one measurement (C = e_θᵀ), u_i = −(k − k_base) θ_i at every piece on top of
    the k_base the linearisation already closes; Powell from k0 within ±bound (scalar or per
    input). Returns (k, M)."""
    n = lifted.a.shape[1]
    c = np.eye(n)[i_pitch][None, :]
    bound = np.broadcast_to(np.asarray(bound, float), np.shape(k0))[:, None]
    base = None if k_base is None else np.asarray(k_base, float)[:, None]
    g, m_cl = lawdesign.project(
        lifted, c, q, r_fdc, np.asarray(k0, float)[:, None], bound, base, ftol=1e-12
    )
    return g[:, 0], m_cl


def synthesize_kc(
    design: Design | str,
    settings: Settings | None = None,
    *,
    q_pitch: float = 1.0,
    r_fdc: float = 1e-3,
    q_other: float = 1e-4,
    kc_bound_mm_per_deg: float = 2.0,
    aero_model: AeroModel | None = ANALYSIS_MODEL,
    settle_beats: int = SETTLE_BEATS,
    search_beats: int = SEARCH_BEATS,
    step: float | None = None,
    pieces: int = PIECES,
    refine: int = 3,
    check: bool = True,
    workers: int | None = None,
) -> Synthesis:
    """K_c for the seed's pitch stabiliser from the linearised wingbeat map (longitudinal).

    1. The open-loop orbit (:func:`solve_orbit` on the symmetric map) and its lifted
       linearisation (:func:`lifted_linearisation`, ``pieces`` per wingbeat), u = Δl_ref in mm.
    2. The discrete LQR gain K (scipy ``solve_discrete_are``) of the per-wingbeat model
       (l_ref held over a wingbeat) for the cost Σ q_pitch δθ² + q_other |x_s|² + r_fdc |u|²:
       full state feedback.
    3. Projected onto the seed's structure u = K_c (θ_y,ref − θ_y): the pitch-only gain that
       minimises the same cost of the lifted closed loop (the law acting on the pitch at every
       piece, as the kernel's acts on it at every step), from K's pitch column, within
       ±kc_bound_mm_per_deg. θ_y,ref is the orbit's mean pitch over the pieces (the
       wingbeat-mean pitch), so the law leaves the wingbeat-mean FDC references where they are.
    4. Up to ``refine`` times: the kernel's closed loop, its orbit followed from the last one
       as the gain is raised in steps (:data:`GAIN_PATH`) towards the projected gain, as far
       as the orbit goes (a fold ends it), the lifted linearisation about it (the law in the
       loop), and the projection again from there; until the gain moves less than
       :data:`REFINED_GAIN` of itself. The prediction is then made about the orbit of (nearly)
       the gain itself: the law moves the orbit (it swings l_ref with the wingbeat's pitch),
       which a linearisation about the open-loop orbit cannot see.
    5. ``check``: the kernel's closed loop with the final gain on the full map — its orbit, its
       longitudinal and lateral multipliers (what ``stability --controller pitch`` computes).

    Every number is of one strip model: ``aero_model`` (default :data:`ANALYSIS_MODEL`, the
    smooth one: the seed's map is too rough for the pieces' differences; None: the
    settings').

    The inputs u are the free FDCs' references (:func:`aerobat.sim.free_fdcs`): an FDC that
    shapes the massed humerus or radius is held (its column of B zeroed, its K_c bound 0).

    Raises
    ------
    DesignError
        Before any flight, for a design with no free FDC (:func:`aerobat.sim.pitch_inputs`).
    """
    from scipy.linalg import solve_discrete_lyapunov

    begin = time.perf_counter()
    design = design if isinstance(design, Design) else load_design(design)
    inputs = S.pitch_inputs(design)  # the free FDCs' indices; refuses a design with none
    base = with_aero_model(settings or Settings(), aero_model)
    open_settings = base.with_overrides(control={"controller": "open"})
    solved = solve_orbit(
        design,
        open_settings,
        symmetric=True,
        settle_beats=settle_beats,
        search_beats=search_beats,
        step=step,
        workers=workers,
    )
    if solved.orbit.period_beats != 1:
        raise floquet.FloquetError(
            "the open-loop flight has no period-1 orbit to linearise about (it locks into a "
            f"period-{solved.orbit.period_beats} one)"
        )
    wmap, fp = solved.wmap, solved.fp
    lifted = lifted_linearisation(wmap, fp.x, pieces=pieces, step=step)
    a_s, b_s = lifted.held()
    # the inputs: the free FDCs only; those that shape the massed humerus/radius are held at
    # l_ref,zp (K_c = 0, aerobat.sim.held_fdcs)
    held_in = np.ones(b_s.shape[1], dtype=bool)
    held_in[inputs] = False
    b_s = np.where(held_in[None, :], 0.0, b_s)
    n, m = b_s.shape
    i_pitch = wmap.names.index("pitch")
    q = q_other * np.eye(n)
    q[i_pitch, i_pitch] += q_pitch
    r = r_fdc * np.eye(m)
    k_full, _ = lqr(a_s, b_s, q, r)
    pitch = orbit_pitch(wmap, fp.x)
    pitch_ref = float(np.mean(pitch[:-1]))  # the wingbeat mean (every step of one wingbeat)
    # the law's swing on the orbit, |K_c| max |θ_y − θ_y,ref|, within LINEAR_SHARE of each
    # FDC's room from l_ref,zp to its nearer bound: the gain the linear model is valid for
    swing = float(np.max(np.abs(pitch - pitch_ref)))
    fdc = wmap.packed.model.fdc
    room_mm = 1e3 * np.minimum(
        fdc[dyn.FDC_ZP] - fdc[dyn.FDC_MIN], fdc[dyn.FDC_MAX] - fdc[dyn.FDC_ZP]
    )
    bound = np.minimum(kc_bound_mm_per_deg * 180.0 / math.pi, LINEAR_SHARE * room_mm / swing)
    bound = np.where(held_in, 0.0, bound)
    k, m_cl = project_pitch_gain(lifted, q, r_fdc, i_pitch, k_full[:, i_pitch], bound)
    e_p = np.eye(n)[i_pitch]
    held = _rho(a_s - np.outer(b_s @ k, e_p))
    about = "the open-loop orbit"
    x_closed = fp.x
    names = wmap.packed.fdc_names
    section, k_done = wmap, np.zeros_like(k)
    refined, converged = 0, False
    visited = []  # (gain, solved): the closed-loop orbits the refinement went through
    k_projected, rho_projected = k, _rho(m_cl)
    for _ in range(refine):
        # follow the closed loop's orbit from the gain linearised about towards the new one,
        # in steps; as far as it goes (a fold ends the branch): linearise there, project again
        reached, k_prev = None, k_done
        for frac in GAIN_PATH:
            k_step = k_done + frac * (k - k_done)
            c_solved = continue_orbit(
                design,
                [_closed_settings(open_settings, names, k_step, pitch_ref)],
                x_closed,
                section,
                symmetric=True,
                step=step,
                workers=workers,
                label="the open-loop orbit, continued along the gain",
                before=_closed_settings(open_settings, names, k_prev, pitch_ref),
            )
            if c_solved is None:
                break
            x_closed, section, reached, k_prev = c_solved.fp.x, c_solved.wmap, k_step, k_step
            visited.append((k_step, c_solved))
        if reached is None:
            break
        k_done = reached
        c_lifted = lifted_linearisation(section, x_closed, pieces=pieces, step=step)
        k, m_cl = project_pitch_gain(c_lifted, q, r_fdc, i_pitch, k_done, bound, k_base=k_done)
        k_projected, rho_projected = k, _rho(m_cl)
        refined += 1
        about = (
            f"the closed-loop orbit of K_c = {_mm_per_deg(k_done)} mm/deg (refinement {refined})"
        )
        if np.max(np.abs(k - k_done)) <= REFINED_GAIN * max(1e-12, np.max(np.abs(k))):
            converged = True
            break
    if visited and (not converged or rho_projected >= 1.0):
        # the projected gain is not one whose own orbit the linearisation was made about (or
        # it leaves the loop unstable): report the gain the refinement reached of least cost,
        # stable if one is, with its own orbit's multipliers (exact: the prediction is then
        # the linearisation about that very orbit)
        def exact(item):
            k_v, sv = item
            m_v = sv.fp.monodromy * sv.wmap.scale[None, :] / sv.wmap.scale[:, None]
            rho = _rho(m_v)
            if rho >= 1.0:
                return (1, rho, m_v)
            q_v = q + r_fdc * np.outer(e_p, e_p) * float(k_v @ k_v)
            return (0, float(np.trace(solve_discrete_lyapunov(m_v.T, q_v))), m_v)

        scored = [exact(v) for v in visited]
        best_i = min(range(len(scored)), key=lambda i: scored[i][:2])
        k_v, sv = visited[best_i]
        k, k_done, x_closed, section = k_v, k_v, sv.fp.x, sv.wmap
        h = (FD_STEP[section.settings.aero.model] if step is None else step) * section.scale
        mono = floquet.jacobian(section, x_closed, h)  # central, at the orbit itself
        m_cl = mono * section.scale[None, :] / section.scale[:, None]
        about = (
            f"the closed-loop orbit of K_c = {_mm_per_deg(k)} mm/deg itself, the "
            f"{'stable one of least cost' if scored[best_i][0] == 0 else 'least unstable'} "
            "of those the refinement reached (the projected gain "
            f"{_mm_per_deg(k_projected)} mm/deg, predicted |λ| = {rho_projected:.3f}, "
            + ("left the loop unstable)" if converged else "was not reached along the gain)")
        )
    elif not visited:
        about += "; the closed loop's orbit was not found along the gain: not refined"
    lifted_max_abs = _rho(m_cl)  # the lifted model's prediction (the law held over pieces)
    near = None
    if not np.array_equal(k, k_done):
        # the prediction about the gain's own orbit: the kernel's closed loop (the law at
        # every RK stage) linearised there, which the lifted model (the law held over each
        # piece) approximates to a few hundredths (docs/stability.md)
        near = continue_orbit(
            design,
            [_closed_settings(open_settings, names, k, pitch_ref)],
            x_closed,
            section,
            symmetric=True,
            step=step,
            workers=workers,
            label="the orbit of the gain before, continued",
            before=_closed_settings(open_settings, names, k_done, pitch_ref),
        )
        if near is not None:
            h = (FD_STEP[near.wmap.settings.aero.model] if step is None else step) * near.wmap.scale
            mono = floquet.jacobian(near.wmap, near.fp.x, h)
            if np.all(np.isfinite(mono)):
                m_cl = mono * near.wmap.scale[None, :] / near.wmap.scale[:, None]
                about += "; the prediction: the kernel's closed loop about the gain's own orbit"
                k_done, x_closed, section = k, near.fp.x, near.wmap
    values = np.linalg.eigvals(m_cl)
    values = values[np.argsort(-np.abs(values), kind="stable")]
    kc = k * math.pi / 180.0  # mm/rad -> mm/deg: u = −k δθ = K_c (θ_ref − θ)
    if float(np.max(np.abs(values))) >= 1.0:
        raise NotStabilisable(
            _no_pitch_gain(
                design,
                wmap,
                fp,
                a_s,
                b_s,
                k_full,
                held_in,
                bound,
                swing,
                float(np.max(np.abs(values))),
            )
        )
    check_json = None
    if check:
        closed = _closed_settings(open_settings, names, k, pitch_ref)
        if near is None or not np.array_equal(k, k_done):
            near = continue_orbit(
                design,
                [closed],
                x_closed,
                section,
                symmetric=True,
                step=step,
                workers=workers,
                label="the orbit of the gain before, continued",
                before=_closed_settings(open_settings, names, k_done, pitch_ref),
            )
        st = stability(
            design,
            closed,
            symmetric=False,
            aero_model=None,  # closed carries the synthesis's model
            settle_beats=settle_beats,
            search_beats=search_beats,
            step=step,
            workers=workers,
            start=None if near is None else _full_state(design, closed, near.fp.x, workers),
            section=None if near is None else near.wmap,
        )
        check_json = {
            "converged": st.converged,
            "orbit_residual": st.orbit_residual,
            "max_abs_longitudinal": st.max_abs_of("longitudinal"),
            "max_abs_lateral": st.max_abs_of("lateral"),
            "map": st.map,
            "saturation": st.saturation,
        }
    return Synthesis(
        kc_mm_per_deg={nm: float(v) for nm, v in zip(names, kc, strict=True)},
        closed_loop_max_abs=float(np.max(np.abs(values))),
        open_loop_max_abs=_rho(a_s),
        lqr_max_abs=_rho(a_s - b_s @ k_full),
        pitch_ref_deg=math.degrees(pitch_ref),
        q_pitch=q_pitch,
        r_fdc=r_fdc,
        wall_s=time.perf_counter() - begin,
        full_state_gain=k_full,
        model=model_label(base),
        map="longitudinal",
        closed_loop_multipliers=[[float(v.real), float(v.imag)] for v in values],
        lifted_max_abs=lifted_max_abs,
        held_max_abs=held,
        open_loop_residual=fp.residual,
        linearised_about=about,
        closed_loop_check=check_json,
        pieces=pieces,
        kc_limit_mm_per_deg={
            nm: float(v * math.pi / 180.0) for nm, v in zip(names, bound, strict=True)
        },
        pitch_swing_deg=math.degrees(swing),
        projected=None
        if np.array_equal(k, k_projected)
        else {
            "kc_mm_per_deg": {
                nm: float(v * math.pi / 180.0) for nm, v in zip(names, k_projected, strict=True)
            },
            "max_abs": rho_projected,
        },
        dt_s=wmap.packed.dt,
    )


def _no_pitch_gain(design, wmap, fp, a_s, b_s, k_full, held_in, bound, swing, best) -> str:
    """The one line that says why no pitch-only gain stabilises the orbit, with the evidence:
    the open loop's unstable multipliers and their PBH σ (0: no FDC moves the mode), what the
    full-state LQR reaches, and the bound the FDCs' travel sets on K_c."""
    values, sig = lawdesign.pbh(a_s, b_s)
    unstable = [(v, s_) for v, s_ in zip(values, sig, strict=True) if abs(v) >= 1.0 and v.imag >= 0]
    pbh_text = ", ".join(f"|λ| {abs(v):.3f} (PBH σ {s_:.2g})" for v, s_ in unstable) or "none"
    free = [n for n, h in zip(wmap.packed.fdc_names, held_in, strict=True) if not h]
    limit = ", ".join(
        f"{n} {v * math.pi / 180.0:.3g}"
        for n, v, h in zip(wmap.packed.fdc_names, bound, held_in, strict=True)
        if not h
    )
    lqr_rho = _rho(a_s - b_s @ k_full)
    pitch = math.degrees(fp.x[wmap.names.index("pitch")])
    if all(s_ < 1e-6 for _, s_ in unstable):
        why = "no FDC moves the unstable mode (uncontrollable)"
    elif lqr_rho < 1.0:
        why = (
            f"the mode is controllable (full-state LQR reaches |λ| {lqr_rho:.3f}), but not by "
            "feedback of the pitch alone within the travel: a law that measures more states "
            "(synthesize attitude) or wider FDC bounds may"
        )
    else:
        why = f"even full-state feedback reaches only |λ| {lqr_rho:.3f}"
    return (
        f"design {design.name}: no pitch-only K_c stabilises the longitudinal orbit (θ_y "
        f"{pitch:.1f}° at the section, open-loop unstable modes: {pbh_text}); the best gain "
        f"reaches |λ| {best:.3f} with |K_c| ≤ [{limit}] mm/deg by FDC, the bound that keeps the "
        f"law's swing over the wingbeat's ±{math.degrees(swing):.1f}° pitch oscillation within "
        f"half of each free FDC's room ({', '.join(free)}); {why}. No gain written."
    )


def _mm_per_deg(k_mm_per_rad: np.ndarray) -> str:
    return "[" + ", ".join(f"{v * math.pi / 180.0:+.4f}" for v in k_mm_per_rad) + "]"


def _full_state(design: Design, settings: Settings, x_sym: np.ndarray, workers) -> np.ndarray:
    """The full map's state of a symmetric map's state."""
    e, _, _ = WingbeatMap(design, settings, workers=workers).symmetry_bases()
    return e @ x_sym


def _closed_settings(open_settings: Settings, names, k_mm_per_rad, pitch_ref: float) -> Settings:
    kc = tuple(float(v) * math.pi / 180.0 for v in k_mm_per_rad)
    return open_settings.with_overrides(
        control={
            "controller": "pitch",
            "kc_mm_per_deg": kc,
            "pitch_ref_deg": math.degrees(pitch_ref),
        }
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
    design = design if isinstance(design, Design) else load_design(design)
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
