"""Fit the `mimic` KS design so its wing flaps like ks7's: multi-start least squares.

The seed gives the topology of its 12-link / 17-joint kinetic sculpture (DESIGN.md §2 reading)
but not the dimensions. This script takes the ks7 values where roles coincide (crank axis j1,
crank length l1 = l6, shoulder j7, humerus l5a, radius l12a) and fits 28 parameters (BOUNDS):
the stationary joints j4, j9, j12, j14, eleven link lengths, four arm angles, the crank phase
Δφ and the four FDC nominals l0, so that with the rods rigid the shoulder angle θs (θ7) and
the absolute radius angle θr = θs + θe (θ8) over a crank revolution follow ks7's
(``tools/mimic_target.json``) while every acceptance criterion holds at all 81
low/nominal/high FDC corners (FDCs at 0.8, 1 and 1.2 l0):

1. RMS error of θs ≤ SHOULDER_RMS_MAX_DEG and of θr ≤ RADIUS_RMS_MAX_DEG after the best crank
   phase shift (:meth:`Target.errors`), θr peak to peak ≥ RADIUS_SWING_MIN_DEG; the wing at
   full span at mid-downstroke, folded through the upstroke, its elbow opening no further than
   ks7's (:func:`wing_shape`);
2. the seed's optimum L_REF_MM inside the FDC bounds, which are [0.8, 1.2] l0;
3. every corner revolves on the design's branch, every loop's transmission angle (at its
   closing joint, :func:`aerobat.synthesis.transmission_angles`) ≥ TRANSMISSION_MIN_DEG;
4. both rods hold their massed link with torsional stiffness K = k_rod (|OQ| sin γ)² ≥
   ROD_STIFFNESS_MIN_NM_PER_RAD at k_rod = K_ROD_N_PER_M;
5. each FDC alone, from 0.8 to 1.2 l0, moves the peak-to-peak amplitude or first-harmonic phase
   of θs or θr by ≥ FDC_SENSITIVITY_MIN_DEG (the seed's Fig. 2D);
7. every stationary joint inside the CAPSULE_RADIUS_MM drive capsule (research §1.6).

Method. The fit runs on closed-form kinematics: each loop and rod closes as a dyad (two circles
meeting on a fixed side: the branch), so a revolution at all 81 corners is one vectorised
evaluation. Criteria are hinge residuals with margins (FIT_MARGIN) beside the trace errors, and
the crank phase shift against the target is profiled out. Four stages follow the drive chain,
their starts drawn from ``numpy.random.default_rng(seed)``:

A. shoulder drive (loop 1, rod L4, humerus arm) to θs at nominal, with loop 1 and rod L4
   margins at the nine (l3b, l3c) corners and l3b's and l3c's effects on θs between
   FDC_SENSITIVITY_MIN_DEG and SHOULDER_EFFECT_MAX_DEG; random crank-rockers as starts;
R. rod L11 and the radius arm to θr at nominal, the direction of L10's arm (j14 → j16) a free
   periodic trace; starts by inverse kinematics (:func:`rod_starts`);
L. loops 2 and 3 so that L10's arm follows the trace of R; starts by inverse kinematics and a
   circle fit for crank 2 (:func:`loops23_starts`);
F. all 28 parameters, every criterion, the corners opened from nominal to (1 ± 0.2) l0 in
   steps (WING_SCHEDULE).

Each candidate of F is checked with the solver (``aerobat.linkage``, as ``--check`` does) and
the one with the smallest combined RMS error that meets every criterion is written.

    .venv/bin/python tools/fit_mimic.py               # fit (seed 0), write mimic.toml
    .venv/bin/python tools/fit_mimic.py --check       # the criteria of the shipped design
    .venv/bin/python tools/fit_mimic.py --check F.toml
    .venv/bin/python tools/fit_mimic.py --target      # regenerate the target from ks7 first
"""

from __future__ import annotations

import os

# one BLAS thread: the fit runs on one core (the machine is shared) and bit-identically
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import itertools
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from aerobat.design import Design, DesignError, design_from_dict, load_design
from aerobat.linkage import LinkageError, build
from aerobat.synthesis import (
    corner_settings,
    dump_design_toml,
    revolves,
    rod_lever_arms,
    transmission_angles,
)

ROOT = Path(__file__).resolve().parent.parent
TARGET = ROOT / "tools" / "mimic_target.json"
OUT = ROOT / "src" / "aerobat" / "design" / "designs" / "mimic.toml"

# --- acceptance criteria ---------------------------------------------------------------------
SHOULDER_RMS_MAX_DEG = 6.0
RADIUS_RMS_MAX_DEG = 8.0
RADIUS_SWING_MIN_DEG = 100.0
SPAN_EXTENDED_MIN = 0.95  # span |tip − j7| at mid-downstroke / (l5a + l12a)
SPAN_FOLDED_MAX = 0.80  # smallest span in the upstroke / (l5a + l12a)
ELBOW_OPENING_TOLERANCE_DEG = 5.0  # largest elbow angle ≤ ks7's largest + this
L_REF_MM = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}  # seed §IV-A optimum
FDC_SPAN = (0.8, 1.2)  # l_min, l_max = 0.8 l0, 1.2 l0 (seed §IV-A)
TRANSMISSION_MIN_DEG = 5.0
K_ROD_N_PER_M = 3.0e5  # rod axial stiffness of the flight model
ROD_STIFFNESS_MIN_NM_PER_RAD = 3.0
LEVER_MIN_MM = 1000.0 * math.sqrt(ROD_STIFFNESS_MIN_NM_PER_RAD / K_ROD_N_PER_M)  # 3.16 mm
FDC_SENSITIVITY_MIN_DEG = 5.0
CAPSULE_RADIUS_MM = 25.0  # research/aerobat-parameters.md §1.6: 50 mm diameter drive capsule

# --- the fit ----------------------------------------------------------------------------------
N_POINTS = 72  # crank samples per revolution (the target's)
CHECK_POINTS = 360  # crank samples of the solver check
L0_MARGIN = 0.03  # the fit keeps L_REF_MM inside [0.8 + m, 1.2 − m] l0
# stage A keeps l3b's and l3c's effects on θs below this: it keeps the shoulder of the 81
# corners near nominal, where the radius drive has to follow it
SHOULDER_EFFECT_MAX_DEG = 15.0
FIT_MARGIN = {  # the fit aims past each threshold by these, so the finer check passes
    "transmission_deg": 1.0,
    "lever_mm": 0.25,
    "sensitivity_deg": 1.0,
    "swing_deg": 2.0,
    "capsule_mm": 1.0,
    "span": 0.01,
    "elbow_deg": 1.0,
}
# stage F weighs each RMS error by its bound (7° / bound: ≈ 1 per degree)
TRACE_WEIGHT = {"shoulder": 7.0 / SHOULDER_RMS_MAX_DEG, "radius": 7.0 / RADIUS_RMS_MAX_DEG}
PENALTY_WEIGHT = 10.0  # residual per degree (or 1 % of span) by which a constraint is violated
LEVER_WEIGHT = 10.0  # residual per mm of lever arm short of its floor
GAP_WEIGHT = 100.0  # residual per mm by which a dyad fails to close
HARMONICS = 6  # Fourier harmonics of the free L10 trace in stage R
ROD_ARM_RANGE_MM = (5.0, 15.0)  # stage R starts: radius arm |j8 j17|
L10_SWING_MAX_DEG = 150.0  # stage R: largest swing of L10 that loops 2 and 3 are asked for
FULL_SPAN = FDC_SPAN[1] - 1.0  # the corners are at (1 ± FULL_SPAN) l0
# stage F: (fraction of FULL_SPAN, crank samples, iterations): the corners opened gradually
WING_SCHEDULE = ((0.0, 72, 300), (0.25, 72, 300), (0.5, 72, 300), (0.75, 72, 300), (1.0, 72, 300))
STARTS = {"A": 20, "R": 6, "L": 10}  # random starts per stage (per parent candidate)
KEEP = {"A": 3, "R": 2, "L": 1}  # best candidates of a stage carried to the next
MAX_NFEV = {"A": 400, "R": 400, "L": 400}

KS7 = "ks7.toml (research/aerobat-parameters.md §1)"
FIXED = {
    "j1": ((-10.0, -9.8), f"ks7 P1, crank axis; {KS7}"),
    "j7": ((20.673237657289, 7.524443703387), f"ks7 P5, shoulder (lab CAD shoulder); {KS7}"),
    "l1": (7.5, f"ks7 L1, crank; {KS7}"),
    "l6": (7.5, "equal to l1: the two cranks are gear-coupled copies (seed §III-A)"),
    "l5a": (50.0, f"ks7 L3a, humerus shoulder -> elbow; {KS7}"),
    "l12a": (90.0, f"ks7 L7a, radius elbow -> tip; {KS7}"),
}
J1 = complex(*FIXED["j1"][0])
J7 = complex(*FIXED["j7"][0])
FDCS = tuple(L_REF_MM)
LOOPS = ("loop1", "loop2", "loop3", "rod_L4", "rod_L11")  # the design's loops, in order
RODS = ("L4", "L11")
FIT_SOURCE = "fitted by tools/fit_mimic.py to tools/mimic_target.json (ks7 shoulder/radius traces)"

# Free parameters (mm, deg): name -> (lower, upper). l0 of each FDC is named "<fdc>0".
# dphi = θ1 − θ9 (seed eq. 2).
_L0_BOUNDS = {
    n: (v / (FDC_SPAN[1] - L0_MARGIN), v / (FDC_SPAN[0] + L0_MARGIN)) for n, v in L_REF_MM.items()
}
# l3b's range must reach 8.5 mm: tests/test_control.py flies the crank-speed loop there
L3B_REACHED_MM = 8.5
_L0_BOUNDS["l3b"] = (max(_L0_BOUNDS["l3b"][0], L3B_REACHED_MM / FDC_SPAN[1]), _L0_BOUNDS["l3b"][1])
_CAP = (-CAPSULE_RADIUS_MM, CAPSULE_RADIUS_MM)
_PHASE = (-720.0, 720.0)
BOUNDS = {
    # shoulder drive: loop 1 (crank l1 at j1, coupler l2, rocker L3 at j4), rod L4, humerus arm
    "j4y": _CAP,
    "j4z": _CAP,
    "l2": (5.0, 60.0),
    "l3a": (0.5, 30.0),
    "phi3c": _PHASE,
    "l4": (1.0, 60.0),
    "l5b": (3.0, 30.0),
    "phi5b": _PHASE,
    "l3b0": _L0_BOUNDS["l3b"],
    "l3c0": _L0_BOUNDS["l3c"],
    # elbow drive: loop 2 (crank l6 at j9, coupler l7, rocker L8 at j12), loop 3 (L8's arm
    # l8b, coupler l9, rocker L10 at j14), rod L11, radius arm (l12b, l12c)
    "j9y": _CAP,
    "j9z": _CAP,
    "l7": (5.0, 60.0),
    "j12y": _CAP,
    "j12z": _CAP,
    "l8a": (3.0, 30.0),
    "phi8b": _PHASE,
    "l9": (2.0, 60.0),
    "j14y": _CAP,
    "j14z": _CAP,
    "l10a": (2.0, 30.0),
    "phi10b": _PHASE,
    "l11": (5.0, 120.0),
    "l12b": (-40.0, 40.0),
    "l12c": (-40.0, 40.0),
    "dphi": _PHASE,
    "l8b0": _L0_BOUNDS["l8b"],
    "l10b0": _L0_BOUNDS["l10b"],
}
SHOULDER_NAMES = list(BOUNDS)[: list(BOUNDS).index("j9y")]
ELBOW_NAMES = list(BOUNDS)[len(SHOULDER_NAMES) :]
ROD_NAMES = ["j14y", "j14z", "l11", "l12b", "l12c", "l10b0"]
LOOPS23_NAMES = [n for n in ELBOW_NAMES if n not in ROD_NAMES]


# ---------------------------------------------------------------------------------------------
# Target


def make_target() -> dict:
    """ks7 shoulder and elbow over a revolution at nominal FDCs (deg), N_POINTS samples."""
    lk = build(load_design("ks7"), "rigid")
    cranks, qs = lk.sweep(points=N_POINTS)
    se = np.unwrap(np.array([lk.shoulder_elbow(q) for q in qs]), axis=0)
    return {
        "what": (
            "ks7 shoulder and elbow angles (rods rigid) over one crank revolution, nominal FDCs"
        ),
        "made_by": "tools/fit_mimic.py --target",
        "crank_deg": np.degrees(cranks - cranks[0]).round(6).tolist(),
        "shoulder_deg": np.degrees(se[:, 0]).round(6).tolist(),
        "elbow_deg": np.degrees(se[:, 1]).round(6).tolist(),
    }


class Target:
    """ks7's wing over a revolution (tools/mimic_target.json): crank angle from ks7's reference,
    θs and θr = θs + θe (deg), evenly sampled, with the trigonometric interpolation of the
    traces and the best crank phase shift of a wingbeat against them."""

    SHIFT_STEP_DEG = 0.5  # grid of the shift search (refined by a parabola)

    def __init__(self, crank_deg, shoulder_deg, radius_deg):
        self.crank_deg = np.asarray(crank_deg, dtype=float)
        self.shoulder_deg = np.asarray(shoulder_deg, dtype=float)
        self.radius_deg = np.asarray(radius_deg, dtype=float)
        n = self.crank_deg.shape[0]
        self.k = np.arange(n // 2 + 1)
        coeffs = np.fft.rfft(np.stack([self.shoulder_deg, self.radius_deg]), axis=1) / n
        coeffs[:, 1 : (n + 1) // 2] *= 2.0  # one-sided: trace(c) = Re Σ_k t_k e^{ikc}
        self.coeffs = coeffs * np.exp(-1j * self.k * np.radians(self.crank_deg[0]))
        shifts = np.arange(0.0, 360.0, self.SHIFT_STEP_DEG)
        self.shift_grid = np.exp(-1j * np.outer(np.radians(shifts), self.k))

    @classmethod
    def load(cls, path: Path = TARGET) -> Target:
        raw = json.loads(path.read_text())
        shoulder = np.array(raw["shoulder_deg"])
        return cls(raw["crank_deg"], shoulder, shoulder + np.array(raw["elbow_deg"]))

    @property
    def elbow_max_deg(self) -> float:
        """ks7's largest elbow angle (its widest opening), deg."""
        return float(np.max(self.radius_deg - self.shoulder_deg))

    def at(self, crank_deg) -> np.ndarray:
        """θs, θr (2, N) deg at any crank angles (ks7's crank from its reference)."""
        phase = np.exp(1j * np.outer(self.k, np.radians(crank_deg)))
        return (self.coeffs @ phase).real

    def errors(self, crank_deg, shoulder_deg, radius_deg=None):
        """The best crank phase shift s (deg) of a wingbeat sampled evenly over a revolution at
        crank_deg, and its errors θs(c) − θs,ks7(c − s), θr(c) − θr,ks7(c − s) (deg).

        s minimises the summed mean squared errors of both traces (of θs alone without
        ``radius_deg``): it maximises their summed correlation with the shifted target, which
        the Fourier coefficients give on a SHIFT_STEP_DEG grid, refined by a parabola. The
        traces are made continuous and moved by whole turns to the target's mean first.
        """
        traces = [shoulder_deg] if radius_deg is None else [shoulder_deg, radius_deg]
        means = self.coeffs[: len(traces), 0].real
        traces = np.stack([_continuous(t, m) for t, m in zip(traces, means, strict=True)])
        crank = np.radians(crank_deg)
        moments = traces @ np.exp(1j * np.outer(crank, self.k)) / crank.shape[0]
        corr = (self.shift_grid @ (self.coeffs[: len(traces)] * moments).T).real.sum(axis=1)
        g = int(np.argmax(corr))
        c_m, c_0, c_p = corr[g - 1], corr[g], corr[(g + 1) % corr.shape[0]]
        curvature = c_m - 2.0 * c_0 + c_p
        step = 0.5 * (c_m - c_p) / curvature if curvature < 0.0 else 0.0
        shift = (g + step) * self.SHIFT_STEP_DEG
        errors = traces - self.at(np.asarray(crank_deg) - shift)[: len(traces)]
        return shift % 360.0, errors


def _continuous(trace_deg, mean_deg: float) -> np.ndarray:
    """A trace unwrapped along its last axis and moved by whole turns to about ``mean_deg``."""
    t = np.degrees(np.unwrap(np.radians(trace_deg), axis=-1))
    return t - 360.0 * np.round((t.mean(axis=-1, keepdims=True) - mean_deg) / 360.0)


def wrap_deg(a):
    """Wrap angles (deg) to [−180, 180)."""
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def first_harmonic_phase_deg(trace_deg: np.ndarray, crank_deg: np.ndarray) -> np.ndarray:
    """Phase (deg) of the first crank harmonic of traces (..., N) sampled at crank_deg (N,)."""
    centred = trace_deg - trace_deg.mean(axis=-1, keepdims=True)
    return np.degrees(np.angle(centred @ np.exp(-1j * np.radians(crank_deg))))


# ---------------------------------------------------------------------------------------------
# Closed-form kinematics of the mimic topology (positions complex, y + i z, mm)


def _u(angle_deg):
    return np.exp(1j * np.radians(angle_deg))


def _angle_deg(z):
    return np.degrees(np.angle(z))


class Dyad(NamedTuple):
    """A closed dyad: the joint P, sin μ (μ the transmission angle at P, between P − A and
    P − B) and the gap (mm) by which the two circles miss each other (0 when they meet)."""

    p: np.ndarray
    sin_mu: np.ndarray
    gap_mm: np.ndarray


def dyad(a, r_a, b, r_b, side: int) -> Dyad:
    """The point P with |P − a| = r_a and |P − b| = r_b, left (side = +1) or right (−1) of
    a → b. Where the circles do not meet, P is the nearest point of the circle about a (the
    configuration stays continuous) and the gap says by how much."""
    ab = b - a
    d = np.abs(ab)
    cos_alpha = (r_a * r_a + d * d - r_b * r_b) / (2.0 * r_a * d)
    gap = np.maximum(np.maximum(d - r_a - r_b, np.abs(r_a - r_b) - d), 0.0)
    c = np.clip(cos_alpha, -1.0, 1.0)
    s = np.sqrt(1.0 - c * c)
    p = a + r_a * (ab / d) * (c + 1j * side * s)
    return Dyad(p, d * s / r_b, gap)  # law of sines: sin μ / d = sin α / r_b


class Shoulder(NamedTuple):
    theta7_deg: np.ndarray  # shoulder angle θs
    j8: np.ndarray  # elbow joint
    loop1: Dyad  # closes at j3
    rod_l4: Dyad  # closes at j6
    joints: dict


def shoulder_chain(x: dict, l3b, l3c, crank_deg, sides) -> Shoulder:
    """Loop 1 and rod L4 (rods rigid): θ4 from the crank, then the humerus θ7."""
    j2 = J1 + FIXED["l1"][0] * _u(crank_deg)
    j4 = complex(x["j4y"], x["j4z"])
    loop1 = dyad(j2, x["l2"], j4, x["l3a"] + l3b, sides[0])
    theta4 = _angle_deg(loop1.p - j4) - 180.0  # j4 -> j3 is (l3a + l3b) at 180° on L3
    j5 = j4 + l3c * _u(theta4 + x["phi3c"])
    rod = dyad(j5, x["l4"], J7, x["l5b"], sides[3])
    theta7 = _angle_deg(rod.p - J7) - x["phi5b"]
    j8 = J7 + FIXED["l5a"][0] * _u(theta7)
    return Shoulder(theta7, j8, loop1, rod, {"j2": j2, "j3": loop1.p, "j5": j5, "j6": rod.p})


class L10Drive(NamedTuple):
    arm_deg: np.ndarray  # direction of L10's arm j14 -> j16: θ14 + phi10b
    loop2: Dyad  # closes at j11
    loop3: Dyad  # closes at j15
    joints: dict


def l10_chain(x: dict, l8b, crank_deg, sides) -> L10Drive:
    """Loops 2 and 3: crank 2 (θ9 = θ1 − Δφ) drives L8, whose arm l8b drives L10."""
    j10 = complex(x["j9y"], x["j9z"]) + FIXED["l6"][0] * _u(crank_deg - x["dphi"])
    j12 = complex(x["j12y"], x["j12z"])
    loop2 = dyad(j10, x["l7"], j12, x["l8a"], sides[1])
    j13 = j12 + l8b * _u(_angle_deg(loop2.p - j12) + x["phi8b"])
    j14 = complex(x["j14y"], x["j14z"])
    loop3 = dyad(j13, x["l9"], j14, x["l10a"], sides[2])
    arm = _angle_deg(loop3.p - j14) + x["phi10b"]
    return L10Drive(arm, loop2, loop3, {"j10": j10, "j11": loop2.p, "j13": j13, "j15": loop3.p})


class Radius(NamedTuple):
    theta8_deg: np.ndarray  # absolute radius angle θr
    rod_l11: Dyad  # closes at j17
    joints: dict


def radius_chain(x: dict, j8, l10_arm_deg, l10b, side: int) -> Radius:
    """Rod L11 from L10's arm (j16) to the radius arm (j17), the radius pivoting at j8."""
    j16 = complex(x["j14y"], x["j14z"]) + l10b * _u(l10_arm_deg)
    rod = dyad(j16, x["l11"], j8, math.hypot(x["l12b"], x["l12c"]), side)
    theta8 = _angle_deg(rod.p - j8) - math.degrees(math.atan2(x["l12c"], x["l12b"]))
    return Radius(theta8, rod, {"j16": j16, "j17": rod.p})


def fdc_levels(x: dict, name: str, span: float = FULL_SPAN) -> np.ndarray:
    """An FDC's low, nominal and high lengths (3,) mm: (1 − span, 1, 1 + span) l0."""
    return x[name + "0"] * (1.0 + span * np.array([-1.0, 0.0, 1.0]))


def corner_levels(x: dict, span: float = FULL_SPAN) -> list[np.ndarray]:
    """FDC lengths (mm) at the 3^4 corners as four arrays broadcasting to (3, 3, 3, 3, 1): the
    axes are l3b, l3c, l8b, l10b at (1 − span, 1, 1 + span) l0 (the order of
    synthesis.corner_settings)."""
    out = []
    for k, name in enumerate(FDCS):
        shape = [1] * 5
        shape[k] = 3
        out.append(fdc_levels(x, name, span).reshape(shape))
    return out


NOMINAL = (1, 1, 1, 1)  # index of the nominal setting in the corner grid


class Wing(NamedTuple):
    """The whole chain over the corner grid: angles (3, 3, 3, 3, N) deg, and per loop (LOOPS
    order) sin μ and the closure gap, and per rod (RODS order) the lever arm |OQ| sin γ, mm."""

    shoulder_deg: np.ndarray
    radius_deg: np.ndarray
    sin_mu: list
    gap_mm: list
    lever_mm: list


def wing_chain(x: dict, crank_deg, sides, span: float = FULL_SPAN) -> Wing:
    l3b, l3c, l8b, l10b = corner_levels(x, span)
    sh = shoulder_chain(x, l3b, l3c, crank_deg, sides)
    drive = l10_chain(x, l8b, crank_deg, sides)
    rad = radius_chain(x, sh.j8, drive.arm_deg, l10b, sides[4])
    dyads = [sh.loop1, drive.loop2, drive.loop3, sh.rod_l4, rad.rod_l11]
    return Wing(
        np.broadcast_to(sh.theta7_deg, rad.theta8_deg.shape),
        rad.theta8_deg,
        [d.sin_mu for d in dyads],
        [d.gap_mm for d in dyads],
        [x["l5b"] * sh.rod_l4.sin_mu, math.hypot(x["l12b"], x["l12c"]) * rad.rod_l11.sin_mu],
    )


def link_angles_deg(x: dict, crank_deg: float, sides) -> dict[str, float]:
    """Every link angle (deg) at nominal FDCs and one crank angle: the [assembly] guess."""
    nominal = {n: x[n + "0"] for n in FDCS}
    sh = shoulder_chain(x, nominal["l3b"], nominal["l3c"], crank_deg, sides)
    drive = l10_chain(x, nominal["l8b"], crank_deg, sides)
    rad = radius_chain(x, sh.j8, drive.arm_deg, nominal["l10b"], sides[4])
    j = sh.joints | drive.joints | rad.joints
    j4, j12, j14 = (complex(x[n + "y"], x[n + "z"]) for n in ("j4", "j12", "j14"))
    return {
        "theta1": crank_deg,
        "theta2": _angle_deg(j["j3"] - j["j2"]),
        "theta4": _angle_deg(j["j3"] - j4) - 180.0,
        "theta5": _angle_deg(j["j6"] - j["j5"]),
        "theta7": float(sh.theta7_deg),
        "theta9": crank_deg - x["dphi"],
        "theta10": _angle_deg(j["j11"] - j["j10"]),
        "theta12": _angle_deg(j["j11"] - j12),
        "theta13": _angle_deg(j["j15"] - j["j13"]),
        "theta14": _angle_deg(j["j15"] - j14),
        "theta16": _angle_deg(j["j17"] - j["j16"]),
        "theta8": float(rad.theta8_deg),
    }


# ---------------------------------------------------------------------------------------------
# Residuals


def hinge(value, floor: float, weight: float = PENALTY_WEIGHT) -> np.ndarray:
    """weight × how far value falls below floor (0 above it)."""
    return weight * np.maximum(0.0, floor - np.asarray(value, dtype=float)).ravel()


def folded_deg(sin_mu) -> np.ndarray:
    """Transmission angle (deg, folded to [0, 90]) from its sine."""
    return np.degrees(np.arcsin(np.clip(sin_mu, 0.0, 1.0)))


def peak_to_peak_deg(trace_deg) -> np.ndarray:
    unwrapped = np.degrees(np.unwrap(np.radians(trace_deg), axis=-1))
    return unwrapped.max(axis=-1) - unwrapped.min(axis=-1)


def fdc_effect_deg(shoulder, radius, crank_deg, lo_hi) -> float:
    """Largest change of peak-to-peak amplitude or first-harmonic phase of θs or θr (deg)
    between two settings ``lo_hi`` (indices into the traces' leading axes)."""
    changes = []
    for trace in (shoulder, radius):
        if trace is None:
            continue
        lo, hi = trace[lo_hi[0]], trace[lo_hi[1]]
        changes.append(abs(peak_to_peak_deg(hi) - peak_to_peak_deg(lo)))
        phases = first_harmonic_phase_deg(np.stack([lo, hi]), crank_deg)
        changes.append(abs(wrap_deg(phases[1] - phases[0])))
    return max(changes)


def single_fdc_settings(k: int, ndim: int = 4) -> tuple[tuple, tuple]:
    """Indices of FDC k alone at 0.8 and 1.2 l0 (others nominal) in the corner grid."""
    lo, hi = [1] * ndim, [1] * ndim
    lo[k], hi[k] = 0, 2
    return tuple(lo), tuple(hi)


def wing_shape_residuals(shoulder_deg, radius_deg, target: Target) -> list[np.ndarray]:
    """Hinges of the wing-shape criteria at nominal: span at mid-downstroke, fold in the
    upstroke, elbow opening (see :func:`wing_shape`)."""
    shape = wing_shape(shoulder_deg, radius_deg)
    elbow_max_deg = target.elbow_max_deg + ELBOW_OPENING_TOLERANCE_DEG
    return [
        hinge(100 * shape["span_mid_downstroke"], 100 * (SPAN_EXTENDED_MIN + FIT_MARGIN["span"])),
        hinge(-100 * shape["span_folded"], -100 * (SPAN_FOLDED_MAX - FIT_MARGIN["span"])),
        hinge(
            -shape["elbow_max_deg"],
            -(elbow_max_deg - FIT_MARGIN["elbow_deg"]),
        ),
    ]


def wing_shape(shoulder_deg: np.ndarray, radius_deg: np.ndarray) -> dict[str, float]:
    """Span fractions and elbow opening of a wingbeat (deg traces over one revolution).

    The span is |tip − j7| / (l5a + l12a). The downstroke is where θs decreases; its middle is
    the sample where θs is nearest the mean of its extremes while decreasing. The fold is the
    smallest span while θs increases.
    """
    s = np.degrees(np.unwrap(np.radians(shoulder_deg)))
    elbow = wrap_deg(radius_deg - shoulder_deg)
    l5a, l12a = FIXED["l5a"][0], FIXED["l12a"][0]
    span = np.abs(l5a + l12a * _u(elbow)) / (l5a + l12a)
    down = np.roll(s, -1) < s
    mid = 0.5 * (s.max() + s.min())
    i_mid = np.flatnonzero(down)[np.argmin(np.abs(s[down] - mid))]
    return {
        "span_mid_downstroke": float(span[i_mid]),
        "span_folded": float(span[~down].min()),
        "elbow_max_deg": float(elbow.max()),
        "elbow_min_deg": float(elbow.min()),
    }


def _capsule_residuals(x: dict, joints) -> np.ndarray:
    radii = [math.hypot(x[j + "y"], x[j + "z"]) for j in joints]
    return hinge(-np.array(radii), -(CAPSULE_RADIUS_MM - FIT_MARGIN["capsule_mm"]))


def _margin_residuals(sin_mu, gap_mm, lever_mm=None) -> list[np.ndarray]:
    """Transmission, closure and lever hinges at every crank sample of every setting."""
    out = [
        hinge(folded_deg(sin_mu), TRANSMISSION_MIN_DEG + FIT_MARGIN["transmission_deg"]),
        GAP_WEIGHT * np.asarray(gap_mm).ravel(),
    ]
    if lever_mm is not None:
        out.append(hinge(lever_mm, LEVER_MIN_MM + FIT_MARGIN["lever_mm"], LEVER_WEIGHT))
    return out


def _effect_residuals(shoulder, radius, crank_deg, fdcs, ndim=4, scale=1.0, cap=None):
    """Hinges keeping each FDC's effect (:func:`fdc_effect_deg`) at least
    FDC_SENSITIVITY_MIN_DEG (plus margin) and at most ``cap``, both × ``scale`` (the fraction
    of the FDC span the corners are at)."""
    out = []
    for k in fdcs:
        effect = fdc_effect_deg(shoulder, radius, crank_deg, single_fdc_settings(k, ndim))
        wanted = FDC_SENSITIVITY_MIN_DEG + FIT_MARGIN["sensitivity_deg"]
        out.append(hinge(effect, wanted * scale))
        if cap is not None:
            out.append(hinge(-effect, -cap * scale))
    return out


class Problem:
    """A fit stage: residuals over the free parameters ``names``, others held in ``base``."""

    def __init__(self, target, names: list[str], base: dict, sides: tuple, points=N_POINTS):
        self.target = target
        self.names = names
        self.base = dict(base)
        self.sides = sides
        self.lower = np.array([BOUNDS[n][0] for n in names])
        self.upper = np.array([BOUNDS[n][1] for n in names])
        self.crank_deg = np.arange(points) * (360.0 / points)  # crank samples from crank 0

    def x(self, v: np.ndarray) -> dict:
        return self.base | dict(zip(self.names, v, strict=True))

    def residuals(self, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def solve(self, x0: dict, max_nfev: int) -> tuple[dict, float]:
        """Bounded least squares from x0; returns the solution and its cost (sum of squares)."""
        v0 = np.clip([x0[n] for n in self.names], self.lower + 1e-9, self.upper - 1e-9)
        sol = least_squares(
            self.residuals,
            v0,
            bounds=(self.lower, self.upper),
            max_nfev=max_nfev,
            diff_step=1e-6,
        )
        return self.x(sol.x), float(np.sum(sol.fun**2))


def _rms_terms(error_deg: np.ndarray) -> np.ndarray:
    """Errors (deg) as residuals whose sum of squares is their mean square."""
    return error_deg / math.sqrt(error_deg.shape[-1])


class ShoulderProblem(Problem):
    """Stage A: θs at nominal; loop 1 and rod L4 margins at the 9 (l3b, l3c) settings; l3b and
    l3c each visibly change θs; j4 in the capsule."""

    def residuals(self, v):
        x = self.x(v)
        l3b, l3c = fdc_levels(x, "l3b")[:, None, None], fdc_levels(x, "l3c")[None, :, None]
        sh = shoulder_chain(x, l3b, l3c, self.crank_deg, self.sides)
        theta7 = sh.theta7_deg  # (3, 3, N)
        crank = self.crank_deg
        _, errors = self.target.errors(crank, theta7[1, 1])
        return np.concatenate(
            [
                _rms_terms(errors[0]),
                *_margin_residuals(sh.loop1.sin_mu, sh.loop1.gap_mm),
                *_margin_residuals(sh.rod_l4.sin_mu, sh.rod_l4.gap_mm, x["l5b"] * sh.rod_l4.sin_mu),
                *_effect_residuals(theta7, None, crank, range(2), 2, cap=SHOULDER_EFFECT_MAX_DEG),
                _capsule_residuals(x, ["j4"]),
            ]
        )


def fourier_basis(crank_deg: np.ndarray, harmonics: int = HARMONICS) -> np.ndarray:
    c = np.radians(crank_deg)
    cols = [np.ones_like(c)]
    for h in range(1, harmonics + 1):
        cols += [np.cos(h * c), np.sin(h * c)]
    return np.array(cols).T


class RodProblem(Problem):
    """Stage R, at nominal: θr, with the direction of L10's arm a free Fourier trace (its
    coefficients follow the named parameters); rod L11 margins; θr swing; L10 swings at most
    L10_SWING_MAX_DEG; j14 in the capsule."""

    def __init__(self, target, names, base, sides, basis):
        super().__init__(target, names, base, sides)
        self.basis = basis
        sh = shoulder_chain(base, base["l3b0"], base["l3c0"], self.crank_deg, sides)
        self.j8, self.theta7_deg = sh.j8, sh.theta7_deg
        n_c = basis.shape[1]
        self.lower = np.concatenate([self.lower, np.full(n_c, -np.inf)])
        self.upper = np.concatenate([self.upper, np.full(n_c, np.inf)])

    def split(self, v) -> tuple[dict, np.ndarray]:
        """Parameters and L10's arm trace (deg) of a parameter vector."""
        n = len(self.names)
        return self.x(v[:n]), self.basis @ v[n:]

    def solve(self, x0: dict, max_nfev: int, coefficients=None):
        v0 = np.concatenate([[x0[n] for n in self.names], coefficients])
        v0 = np.clip(v0, self.lower + 1e-9, self.upper - 1e-9)
        sol = least_squares(
            self.residuals, v0, bounds=(self.lower, self.upper), max_nfev=max_nfev, diff_step=1e-6
        )
        x, arm = self.split(sol.x)
        return x, arm, float(np.sum(sol.fun**2))

    def residuals(self, v):
        x, arm = self.split(v)
        rad = radius_chain(x, self.j8, arm, x["l10b0"], self.sides[4])
        lever = math.hypot(x["l12b"], x["l12c"]) * rad.rod_l11.sin_mu
        _, errors = self.target.errors(self.crank_deg, self.theta7_deg, rad.theta8_deg)
        return np.concatenate(
            [
                _rms_terms(errors[1]),
                *_margin_residuals(rad.rod_l11.sin_mu, rad.rod_l11.gap_mm, lever),
                hinge(
                    peak_to_peak_deg(rad.theta8_deg),
                    RADIUS_SWING_MIN_DEG + FIT_MARGIN["swing_deg"],
                ),
                hinge(-peak_to_peak_deg(arm), -L10_SWING_MAX_DEG),
                _capsule_residuals(x, ["j14"]),
            ]
        )


class Loops23Problem(Problem):
    """Stage L: L10's arm direction follows the trace of stage R; loop 2 and 3 margins at the
    three l8b settings; j9, j12 in the capsule."""

    def __init__(self, target, names, base, sides, arm_deg):
        super().__init__(target, names, base, sides)
        self.arm_deg = arm_deg

    def residuals(self, v):
        x = self.x(v)
        l8b = fdc_levels(x, "l8b")[:, None]
        drive = l10_chain(x, l8b, self.crank_deg, self.sides)
        return np.concatenate(
            [
                _rms_terms(drive.arm_deg[1] - self.arm_deg),
                *_margin_residuals(drive.loop2.sin_mu, drive.loop2.gap_mm),
                *_margin_residuals(drive.loop3.sin_mu, drive.loop3.gap_mm),
                _capsule_residuals(x, ["j9", "j12"]),
            ]
        )


class WingProblem(Problem):
    """Stage F: every criterion at all 81 corners, the corners at (1 ± span) l0 (the FDC
    sensitivity asked for in proportion to span)."""

    def __init__(self, target, names, base, sides, span=FULL_SPAN, points=N_POINTS):
        super().__init__(target, names, base, sides, points)
        self.span = span

    def residuals(self, v):
        x = self.x(v)
        w = wing_chain(x, self.crank_deg, self.sides, self.span)
        crank = self.crank_deg
        s_nom, r_nom = w.shoulder_deg[NOMINAL], w.radius_deg[NOMINAL]
        _, (err_s, err_r) = self.target.errors(crank, s_nom, r_nom)
        err_s = TRACE_WEIGHT["shoulder"] * _rms_terms(err_s)
        err_r = TRACE_WEIGHT["radius"] * _rms_terms(err_r)
        out = [
            err_s,
            err_r,
            hinge(peak_to_peak_deg(r_nom), RADIUS_SWING_MIN_DEG + FIT_MARGIN["swing_deg"]),
            *wing_shape_residuals(s_nom, r_nom, self.target),
            _capsule_residuals(x, ["j4", "j9", "j12", "j14"]),
        ]
        for k in range(len(LOOPS)):
            lever = w.lever_mm[RODS.index(LOOPS[k][4:])] if LOOPS[k].startswith("rod") else None
            out += _margin_residuals(w.sin_mu[k], w.gap_mm[k], lever)
        fraction = self.span / FULL_SPAN
        out += _effect_residuals(w.shoulder_deg, w.radius_deg, crank, range(len(FDCS)), 4, fraction)
        return np.concatenate(out)


# ---------------------------------------------------------------------------------------------
# Starts and stages


def _disc(rng, radius_mm: float = CAPSULE_RADIUS_MM - 2.0) -> tuple[float, float]:
    """A point drawn uniformly from a disc about the body axis (mm)."""
    r = radius_mm * math.sqrt(rng.uniform())
    t = rng.uniform(0.0, 2.0 * math.pi)
    return r * math.cos(t), r * math.sin(t)


def _side(a, b, p) -> int:
    """+1 if p is left of a → b, else −1."""
    return 1 if ((b - a).conjugate() * (p - a)).imag > 0 else -1


def _circular_mean_deg(a) -> float:
    return float(np.degrees(np.angle(np.mean(_u(a)))))


def _draw(make, rng, *args, tries: int = 10000):
    """The first start ``make(rng, *args)`` returns (it returns None for a rejected draw)."""
    for _ in range(tries):
        start = make(rng, *args)
        if start is not None:
            return start
    raise SystemExit(f"{make.__name__}: no start in {tries} draws; widen the start distribution")


def _uniform_l0(rng, name: str) -> float:
    return rng.uniform(*_L0_BOUNDS[name])


def shoulder_start(rng, target: Target) -> tuple[dict, tuple] | None:
    """A random crank-rocker (loop 1) and rod L4 that close over the revolution at nominal,
    the humerus offset phi5b matching the target's mean shoulder angle."""
    x = {"l3b0": _uniform_l0(rng, "l3b"), "l3c0": _uniform_l0(rng, "l3c")}
    x["j4y"], x["j4z"] = _disc(rng)
    j4 = complex(x["j4y"], x["j4z"])
    ground = abs(j4 - J1)
    rocker = rng.uniform(9.0, 14.0)
    x["l3a"] = rocker - x["l3b0"]
    if ground < 14.0 or x["l3a"] < 0.5 or x["l3a"] + FDC_SPAN[0] * x["l3b0"] < 8.5:
        return None
    x["l2"] = ground + rng.uniform(-0.7, 0.7) * (rocker - FIXED["l1"][0])
    x["phi3c"] = rng.uniform(0.0, 360.0)
    x["l5b"] = rng.uniform(5.0, 14.0)
    sides = (int(rng.choice([-1, 1])), 1, 1, 1, 1)
    loop1 = dyad(J1 + FIXED["l1"][0] * _u(target.crank_deg), x["l2"], j4, rocker, sides[0])
    if loop1.gap_mm.max() > 0.0:
        return None
    theta4 = _angle_deg(loop1.p - j4) - 180.0
    j5 = j4 + x["l3c0"] * _u(_circular_mean_deg(theta4) + x["phi3c"])
    j6 = J7 + x["l5b"] * _u(rng.uniform(0.0, 360.0))
    x["l4"] = abs(j6 - j5)
    if x["l4"] < 1.5:
        return None
    sides = (sides[0], 1, 1, _side(j5, J7, j6), 1)
    x["phi5b"] = 0.0
    sh = shoulder_chain(x, x["l3b0"], x["l3c0"], target.crank_deg, sides)
    if sh.rod_l4.gap_mm.max() > 0.0:
        return None
    x["phi5b"] = float(np.mean(target.errors(target.crank_deg, sh.theta7_deg)[1]))
    return x, sides


def fit_shoulder(rng, target: Target) -> list[tuple[float, dict, tuple]]:
    """Stage A: STARTS["A"] random starts, the KEEP["A"] best (cost, x, sides)."""
    out = []
    for _ in range(STARTS["A"]):
        x0, sides = _draw(shoulder_start, rng, target)
        x, cost = ShoulderProblem(target, SHOULDER_NAMES, x0, sides).solve(x0, MAX_NFEV["A"])
        out.append((cost, x, sides))
    return _best(out, KEEP["A"])


def _best(candidates: list, keep: int) -> list:
    """The ``keep`` lowest-cost candidates (cost first in each tuple), distinct costs."""
    out = []
    for c in sorted(candidates, key=lambda c: c[0]):
        if all(abs(c[0] - o[0]) > 1e-6 * max(1.0, o[0]) for o in out):
            out.append(c)
    return out[:keep]


def rod_starts(rng, target: Target, shoulder: tuple, samples: int = 20000, screened: int = 1000):
    """Stage R starts by inverse kinematics: random L10 pivots j14, radius arms |j8 j17| and
    l10b, and the rod L11 length that lets j16 on L10's arm reach the target radius over the
    revolution at nominal (the middle of the band L10's arm can span). Of the ``screened`` with
    the largest nominal lever arm |OQ| sin γ, the STARTS["R"] with the largest worst lever arm
    over 81 stand-in corners: the shoulder at its nine (l3b, l3c) corners, L10's swing scaled by
    0.8, 1, 1.2 for l8b, and l10b at 0.8, 1, 1.2 l0. Returns (x, L10 arm trace (deg), rod side).
    """
    _, xa, sides_a = shoulder
    crank = target.crank_deg
    sh = shoulder_chain(xa, xa["l3b0"], xa["l3c0"], crank, sides_a)
    j8 = sh.j8
    radius_deg = target.at(crank - target.errors(crank, sh.theta7_deg)[0])[1]
    l3b = fdc_levels(xa, "l3b").reshape(3, 1, 1, 1, 1)
    l3c = fdc_levels(xa, "l3c").reshape(1, 3, 1, 1, 1)
    j8_corners = shoulder_chain(xa, l3b, l3c, crank, sides_a).j8
    relative = np.array([FDC_SPAN[0], 1.0, FDC_SPAN[1]])
    r = (CAPSULE_RADIUS_MM - 2.0) * np.sqrt(rng.uniform(size=samples))
    j14 = r * _u(rng.uniform(0.0, 360.0, samples))
    arm = rng.uniform(*ROD_ARM_RANGE_MM, samples)
    arm_dir = rng.uniform(0.0, 360.0, samples)
    l10b = rng.uniform(*_L0_BOUNDS["l10b"], samples)
    j17 = j8[None, :] + (arm * _u(arm_dir))[:, None] * _u(radius_deg)[None, :]
    dist = np.abs(j17 - j14[:, None])
    ok = dist.max(axis=1) - dist.min(axis=1) < 1.9 * l10b
    l11 = 0.5 * (dist.max(axis=1) + dist.min(axis=1))
    found = []
    for side in (1, -1):
        j16 = dyad(j17, l11[:, None], j14[:, None], l10b[:, None], side).p
        cross = ((j8[None, :] - j16).conjugate() * (j17 - j16)).imag
        fwd = np.sign(cross[:, 0])
        one_branch = np.all(np.sign(cross) == fwd[:, None], axis=1)
        sin_gamma = np.abs(np.sin(np.angle((j17 - j16) / (j17 - j8[None, :]))))
        lever = arm * sin_gamma.min(axis=1)
        l10_arm = np.degrees(np.unwrap(np.angle(j16 - j14[:, None]), axis=1))
        swing = l10_arm.max(axis=1) - l10_arm.min(axis=1)
        good = ok & one_branch & (swing < L10_SWING_MAX_DEG + 20.0)
        found += [(lever[i], i, l10_arm[i], int(fwd[i])) for i in np.flatnonzero(good)]
    found.sort(key=lambda f: -f[0])
    scored = []
    for _, i, l10_arm, fwd in found[:screened]:
        mean = l10_arm.mean()
        trace = mean + relative.reshape(1, 1, 3, 1, 1) * (l10_arm - mean)
        j16 = j14[i] + l10b[i] * relative.reshape(1, 1, 1, 3, 1) * _u(trace)
        rod = dyad(j16, l11[i], j8_corners, arm[i], fwd)
        worst = arm[i] * rod.sin_mu.min() - 10.0 * rod.gap_mm.max()
        scored.append((worst, i, l10_arm, fwd))
    scored.sort(key=lambda f: -f[0])
    out = []
    for _, i, l10_arm, fwd in scored[: STARTS["R"]]:
        x = {
            "j14y": j14[i].real,
            "j14z": j14[i].imag,
            "l11": l11[i],
            "l12b": arm[i] * math.cos(math.radians(arm_dir[i])),
            "l12c": arm[i] * math.sin(math.radians(arm_dir[i])),
            "l10b0": l10b[i],
        }
        out.append((x, l10_arm, fwd))
    return out


def fit_rod(rng, target: Target, shoulder: tuple) -> list[tuple[float, dict, np.ndarray, int]]:
    """Stage R for one stage-A candidate: the KEEP["R"] best (cost, x, L10 arm trace, side)."""
    _, xa, sides_a = shoulder
    basis = fourier_basis(target.crank_deg)
    out = []
    for x0, l10_arm, side in rod_starts(rng, target, shoulder):
        sides = (*sides_a[:4], side)
        problem = RodProblem(target, ROD_NAMES, xa | x0, sides, basis)
        coefficients = np.linalg.lstsq(basis, l10_arm, rcond=None)[0]
        x, arm, cost = problem.solve(xa | x0, MAX_NFEV["R"], coefficients)
        out.append((cost, x, arm, side))
    return _best(out, KEEP["R"])


def circle_fit(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares circles (Kåsa) through rows of points (..., N) complex: centres, radii and
    the RMS radial deviation of the points (same leading shape)."""
    a = np.stack([points.real, points.imag, np.ones(points.shape)], axis=-1)
    b = np.abs(points) ** 2
    ata = np.einsum("...ni,...nj->...ij", a, a)
    atb = np.einsum("...ni,...n->...i", a, b)
    sol = np.linalg.solve(ata, atb[..., None])[..., 0]
    centre = 0.5 * (sol[..., 0] + 1j * sol[..., 1])
    radius = np.sqrt(np.maximum(sol[..., 2] + np.abs(centre) ** 2, 0.0))
    deviation = np.sqrt(np.mean((np.abs(points - centre[..., None]) - radius[..., None]) ** 2, -1))
    return centre, radius, deviation


DPHI_GRID_DEG = np.arange(0.0, 360.0, 5.0)
L8_PIVOT_REACH_MM = 15.0  # stage L starts: L8's pivot j12 within this of L10's j14


def loops23_starts(rng, target: Target, rod: tuple, sides_a: tuple, samples: int = 3000):
    """Stage L starts by inverse kinematics, from L10's arm trace: random L10 arm l10a (with
    phi10b), L8 pivot j12, arm l8b and coupler l9 (the middle of what loop 3 can reach) give
    L8's rotation; random l8a (with phi8b) then give j11's path, and crank 2 (j9, l7, Δφ) is
    the circle through j11 − l6 u(θ1 − Δφ) that fits best over Δφ (loop 2 closes exactly when
    those points are concyclic). The STARTS["L"] with the lowest stage-L cost, as (x, sides).
    """
    _, x, arm_deg, side_r = rod
    crank = target.crank_deg
    j14 = complex(x["j14y"], x["j14z"])
    l6 = FIXED["l6"][0]
    crank2 = _u(crank[None, :] - DPHI_GRID_DEG[:, None])  # (dphi grid, N)
    found = []
    for _ in range(samples):
        xl = dict(x)
        xl["l10a"], xl["phi10b"] = rng.uniform(4.0, 20.0), rng.uniform(0.0, 360.0)
        j12 = j14 + rng.uniform(0.0, L8_PIVOT_REACH_MM) * _u(rng.uniform(0.0, 360.0))
        if abs(j12) > CAPSULE_RADIUS_MM - 1.0:
            continue
        xl["j12y"], xl["j12z"] = j12.real, j12.imag
        xl["l8b0"] = _uniform_l0(rng, "l8b")
        xl["l8a"], xl["phi8b"] = rng.uniform(l6 + 0.5, 16.0), rng.uniform(0.0, 360.0)
        side13 = int(rng.choice([-1, 1]))
        j15 = j14 + xl["l10a"] * _u(arm_deg - xl["phi10b"])
        dist = np.abs(j15 - j12)
        if np.ptp(dist) > 1.9 * xl["l8b0"]:
            continue
        xl["l9"] = 0.5 * (dist.max() + dist.min())
        j13 = dyad(j15, xl["l9"], j12, xl["l8b0"], side13).p
        side3 = np.sign(((j14 - j13).conjugate() * (j15 - j13)).imag)
        if not np.all(side3 == side3[0]):
            continue
        j11 = j12 + xl["l8a"] * _u(_angle_deg(j13 - j12) - xl["phi8b"])
        centre, radius, deviation = circle_fit(j11[None, :] - l6 * crank2)
        g = int(np.argmin(deviation))
        xl["j9y"], xl["j9z"], xl["l7"] = centre[g].real, centre[g].imag, radius[g]
        xl["dphi"] = DPHI_GRID_DEG[g]
        j10 = centre[g] + l6 * crank2[g]
        side2 = np.sign(((j12 - j10).conjugate() * (j11 - j10)).imag)
        if abs(centre[g]) > CAPSULE_RADIUS_MM or not np.all(side2 == side2[0]):
            continue
        sides = (sides_a[0], int(side2[0]), int(side3[0]), sides_a[3], side_r)
        problem = Loops23Problem(target, LOOPS23_NAMES, xl, sides, arm_deg)
        cost = float(np.sum(problem.residuals(np.array([xl[n] for n in LOOPS23_NAMES])) ** 2))
        found.append((cost, xl, sides))
    found.sort(key=lambda f: f[0])
    return [(xl, sides) for _, xl, sides in found[: STARTS["L"]]]


def fit_loops23(rng, target: Target, rod: tuple, sides_a: tuple) -> list:
    """Stage L for one stage-R candidate: the KEEP["L"] best (cost, x, sides)."""
    arm_deg = rod[2]
    out = []
    for x0, sides in loops23_starts(rng, target, rod, sides_a):
        problem = Loops23Problem(target, LOOPS23_NAMES, x0, sides, arm_deg)
        x, cost = problem.solve(x0, MAX_NFEV["L"])
        out.append((cost, x, sides))
    return _best(out, KEEP["L"])


def fit_wing(target: Target, x0: dict, sides: tuple) -> tuple[float, dict, tuple]:
    """Stage F: every parameter, every criterion at the 81 corners, opened gradually
    (WING_SCHEDULE)."""
    x = x0
    for fraction, points, max_nfev in WING_SCHEDULE:
        problem = WingProblem(target, list(BOUNDS), x, sides, fraction * FULL_SPAN, points)
        x, cost = problem.solve(x, max_nfev)
    return cost, x, sides


# ---------------------------------------------------------------------------------------------
# The design file


def template(x: dict, guess_deg: dict[str, float]) -> dict:
    """The mimic design as a TOML-shaped dict for the parameters ``x`` (mm, deg) and the
    [assembly] guess (deg) at crank 0 (angles written in [−180°, 180°))."""
    phase = {n: float(wrap_deg(x[n])) for n in ("phi3c", "phi5b", "phi8b", "phi10b", "dphi")}
    lengths = {n: {"value_mm": FIXED[n][0], "source": FIXED[n][1]} for n in ("l1", "l6")}
    lengths |= {n: {"value_mm": FIXED[n][0], "source": FIXED[n][1]} for n in ("l5a", "l12a")}
    for name in ("l2", "l3a", "l4", "l5b", "l7", "l8a", "l9", "l10a", "l11", "l12b", "l12c"):
        lengths[name] = {"value_mm": x[name], "source": FIT_SOURCE}
    fdcs = {}
    for n, ref in L_REF_MM.items():
        l0 = x[n + "0"]
        fdcs[n] = {
            "nominal_mm": l0,
            "min_mm": FDC_SPAN[0] * l0,
            "max_mm": FDC_SPAN[1] * l0,
            "source": (
                f"not public; l0 {FIT_SOURCE}, kept so the seed's optimum l_ref = {ref} mm lies "
                f"inside [{FDC_SPAN[0]}, {FDC_SPAN[1]}]·l0 ({ref / l0:.3f} l0; seed §IV-A)"
            ),
            "bounds_source": f"seed §IV-A: l_min = {FDC_SPAN[0]} l0, l_max = {FDC_SPAN[1]} l0",
        }
    stationary = {
        j: {"y_mm": FIXED[j][0][0], "z_mm": FIXED[j][0][1], "source": FIXED[j][1]}
        for j in ("j1", "j7")
    }
    for j in ("j4", "j9", "j12", "j14"):
        stationary[j] = {"y_mm": x[j + "y"], "z_mm": x[j + "z"], "source": FIT_SOURCE}
    links = {
        "L1": ("theta1", "ks", {"j1": [], "j2": [["l1", 0.0]]}, "crank 1 (gear at joint 1)"),
        "L2": ("theta2", "ks", {"j2": [], "j3": [["l2", 0.0]]}, "coupler of loop 1"),
        "L3": (
            "theta4",
            "ks",
            {"j4": [], "j3": [["l3a", 180.0], ["l3b", 180.0]], "j5": [["l3c", phase["phi3c"]]]},
            "ternary rocker: j4 -> j3 is l3a + l3b (seed eq. 1), arm l3c carries j5",
        ),
        "L4": ("theta5", "rod", {"j5": [], "j6": [["l4", 0.0]]}, "rod to the humerus (rigid)"),
        "L5": (
            "theta7",
            "massed",
            {"j7": [], "j8": [["l5a", 0.0]], "j6": [["l5b", phase["phi5b"]]]},
            "humerus: x axis shoulder j7 -> elbow j8; arm l5b carries the rod joint j6",
        ),
        "L6": ("theta9", "ks", {"j9": [], "j10": [["l6", 0.0]]}, "crank 2 (gear at joint 9)"),
        "L7": ("theta10", "ks", {"j10": [], "j11": [["l7", 0.0]]}, "coupler of loop 2"),
        "L8": (
            "theta12",
            "ks",
            {"j12": [], "j11": [["l8a", 0.0]], "j13": [["l8b", phase["phi8b"]]]},
            "ternary rocker of loop 2, arm l8b carries j13",
        ),
        "L9": ("theta13", "ks", {"j13": [], "j15": [["l9", 0.0]]}, "coupler of loop 3"),
        "L10": (
            "theta14",
            "ks",
            {"j14": [], "j15": [["l10a", 0.0]], "j16": [["l10b", phase["phi10b"]]]},
            "ternary rocker of loop 3, arm l10b carries j16",
        ),
        "L11": ("theta16", "rod", {"j16": [], "j17": [["l11", 0.0]]}, "rod to the radius (rigid)"),
        "L12": (
            "theta8",
            "massed",
            {"j8": [], "tip": [["l12a", 0.0]], "j17": [["l12b", 0.0], ["l12c", 90.0]]},
            "radius: x axis elbow j8 -> tip; rod joint j17 on its arm",
        ),
    }
    joints = {
        "j1": ["ground", "L1"],
        "j2": ["L1", "L2"],
        "j3": ["L2", "L3"],
        "j4": ["ground", "L3"],
        "j5": ["L3", "L4"],
        "j6": ["L4", "L5"],
        "j7": ["ground", "L5"],
        "j8": ["L5", "L12"],
        "j9": ["ground", "L6"],
        "j10": ["L6", "L7"],
        "j11": ["L7", "L8"],
        "j12": ["ground", "L8"],
        "j13": ["L8", "L9"],
        "j14": ["ground", "L10"],
        "j15": ["L9", "L10"],
        "j16": ["L10", "L11"],
        "j17": ["L11", "L12"],
    }
    closing = dict(zip(LOOPS, ("j3", "j11", "j15", "j6", "j17"), strict=True))
    rods = [
        {
            "name": name,
            "ks_link": ks_link,
            "ks_point": p,
            "massed_link": massed,
            "massed_point": q,
            "link": name,
            "source": f"seed eq. 11: rod {p} -> {q}, rest length {name.lower()}",
        }
        for name, ks_link, p, massed, q in (
            ("L4", "L3", "j5", "L5", "j6"),
            ("L11", "L10", "j16", "L12", "j17"),
        )
    ]
    return {
        "design": {
            "name": "mimic",
            "description": "the seed's 12-link / 17-joint armwing KS, reconstructed and fitted",
            "reference": "Sihite et al., MIMIC (seed); DESIGN.md §2; tools/fit_mimic.py",
        },
        "lengths": lengths,
        "fdcs": fdcs,
        "stationary": stationary,
        "links": {
            n: {"angle": a, "kind": k, "points": p, "source": s}
            for n, (a, k, p, s) in links.items()
        },
        "joints": joints,
        "loops": [{"name": n, "closes_at": j} for n, j in closing.items()],
        "cranks": [
            {"link": "L1", "joint": "j1", "phase_deg": 0.0, "source": "input crank"},
            {
                "link": "L6",
                "joint": "j9",
                "phase_deg": -phase["dphi"],
                "source": "theta1 - theta9 = dphi (seed eq. 2); dphi " + FIT_SOURCE,
            },
        ],
        "assembly": {
            "crank_deg": 0.0,
            "guess_deg": {
                a: round(float(wrap_deg(v)), 4)
                for a, v in sorted(guess_deg.items())
                if a != "theta1"
            },
            "source": "the branch found by tools/fit_mimic.py: humerus and radius outward",
        },
        "wing": {"humerus": "L5", "radius": "L12", "tip": "tip"},
        "rods": rods,
    }


def parameters_of(design: Design) -> tuple[dict, tuple]:
    """The fit parameters (mm, deg) and dyad sides of a design written by :func:`template`: the
    inverse of :func:`design_of`, the sides read from the solver's assembly at crank 0."""
    length = {n: v.value_mm for n, v in design.lengths.items()}
    x = {n: length[n] for n in ("l2", "l3a", "l4", "l5b", "l7", "l8a", "l9", "l10a", "l11")}
    x |= {"l12b": length["l12b"], "l12c": length["l12c"]}
    x |= {n + "0": f.nominal_mm for n, f in design.fdcs.items()}
    for j in ("j4", "j9", "j12", "j14"):
        x[j + "y"], x[j + "z"] = design.stationary[j].y_mm, design.stationary[j].z_mm
    for name, link, point in (
        ("phi3c", "L3", "j5"),
        ("phi5b", "L5", "j6"),
        ("phi8b", "L8", "j13"),
        ("phi10b", "L10", "j16"),
    ):
        x[name] = design.links[link].points[point][0][1]
    x["dphi"] = -design.cranks[1].phase_deg
    lk = build(design, "rigid")
    p = {j: complex(*(1000.0 * v)) for j, v in lk.joint_positions(lk.q_ref).items()}
    dyads = (("j2", "j4", "j3"), ("j10", "j12", "j11"), ("j13", "j14", "j15"))
    dyads += (("j5", "j7", "j6"), ("j16", "j8", "j17"))
    return x, tuple(_side(p[a], p[b], p[q]) for a, b, q in dyads)


def design_of(x: dict, sides: tuple) -> tuple[dict, Design]:
    """The TOML-shaped dict and the validated design of a fit result."""
    raw = template(x, link_angles_deg(x, 0.0, sides))
    return raw, design_from_dict(raw)


# ---------------------------------------------------------------------------------------------
# The acceptance check, with the solver


@dataclass
class Check:
    """Acceptance criteria of a design, measured with the solver (see :func:`check`)."""

    numbers: dict = field(default_factory=dict)  # name -> measured value (JSON-ready)
    ok: dict = field(default_factory=dict)  # criterion -> bool

    @property
    def passes(self) -> bool:
        return all(self.ok.values())

    def update(self, other: Check) -> Check:
        self.numbers |= other.numbers
        self.ok |= other.ok
        return self

    def report(self) -> str:
        lines = [json.dumps(self.numbers, indent=1, ensure_ascii=False)]
        lines += [f"{'ok  ' if v else 'FAIL'} {k}" for k, v in self.ok.items()]
        lines.append("all criteria met" if self.passes else "criteria NOT met")
        return "\n".join(lines)


def _wing_angles_deg(lk, qs) -> tuple[np.ndarray, np.ndarray]:
    """θs and θr (deg, continuous) of solver configurations (N, n_q)."""
    links = lk.index.links
    return (
        np.degrees(qs[:, links.index(lk.design.wing.humerus)]),
        np.degrees(qs[:, links.index(lk.design.wing.radius)]),
    )


def check_wingbeat(design: Design, target: Target, points: int = CHECK_POINTS) -> Check:
    """Criterion 1 at nominal FDCs, rods rigid: RMS errors after the best crank phase shift
    (:meth:`Target.errors`), radius swing, wing shape (:func:`wing_shape`)."""
    out = Check()
    n = out.numbers
    rigid = build(design, "rigid")
    crank, qs = rigid.sweep(points=points, crank0_rad=0.0)
    crank_deg = np.degrees(crank)
    shoulder, radius = _wing_angles_deg(rigid, qs)
    shift, errors = target.errors(crank_deg, shoulder, radius)
    rms_s, rms_r = (float(v) for v in np.sqrt(np.mean(errors**2, axis=1)))
    swing = float(radius.max() - radius.min())
    shape = wing_shape(shoulder, radius)
    n["shoulder_rms_deg"], n["radius_rms_deg"] = rms_s, rms_r
    n["phase_shift_deg"] = shift
    n["shoulder_range_deg"] = [float(shoulder.min()), float(shoulder.max())]
    n["radius_range_deg"] = [float(radius.min()), float(radius.max())]
    n["radius_swing_deg"] = swing
    n["wing_shape"] = shape
    n["ks7_elbow_max_deg"] = target.elbow_max_deg
    out.ok["1 shoulder RMS"] = rms_s <= SHOULDER_RMS_MAX_DEG
    out.ok["1 radius RMS"] = rms_r <= RADIUS_RMS_MAX_DEG
    out.ok["1 radius swing"] = swing >= RADIUS_SWING_MIN_DEG
    out.ok["1 full span at mid-downstroke"] = shape["span_mid_downstroke"] >= SPAN_EXTENDED_MIN
    out.ok["1 folded in the upstroke"] = shape["span_folded"] <= SPAN_FOLDED_MAX
    out.ok["1 elbow opens no further than ks7"] = (
        shape["elbow_max_deg"] <= target.elbow_max_deg + ELBOW_OPENING_TOLERANCE_DEG
    )
    return out


def check_fdc_bounds(design: Design) -> Check:
    """Criterion 2: the seed's optimum inside the bounds, the bounds [0.8, 1.2] l0."""
    out = Check()
    out.numbers["fdc_mm"] = {
        name: {"l0": f.nominal_mm, "min": f.min_mm, "max": f.max_mm, "l_ref/l0": ref / f.nominal_mm}
        for (name, f), ref in zip(design.fdcs.items(), L_REF_MM.values(), strict=True)
    }
    out.ok["2 seed l_ref inside the bounds"] = all(
        design.fdcs[name].min_mm <= ref <= design.fdcs[name].max_mm
        for name, ref in L_REF_MM.items()
    )
    out.ok["2 bounds = [0.8, 1.2] l0"] = all(
        math.isclose(f.min_mm, FDC_SPAN[0] * f.nominal_mm, rel_tol=1e-12)
        and math.isclose(f.max_mm, FDC_SPAN[1] * f.nominal_mm, rel_tol=1e-12)
        for f in design.fdcs.values()
    )
    return out


def _fdc_text(design: Design, fdc_m) -> str:
    return ", ".join(f"{n} {1000 * v:.3f}" for n, v in zip(design.fdcs, fdc_m, strict=True))


def check_corners(design: Design, points: int = CHECK_POINTS) -> Check:
    """Criteria 3, 4 and 5 over the 3^4 low/nominal/high FDC corners, each swept from crank 0:
    both systems revolve; the worst transmission angle and rod stiffness, and where; each
    FDC's effect between its bounds (others nominal) on the amplitude (peak to peak) and
    first-harmonic phase of θs and θr."""
    out = Check()
    n = out.numbers
    ks, rigid = build(design, "ks"), build(design, "rigid")
    failing, sweeps = [], {}
    worst_mu = {"deg": math.inf}
    worst_k = {rod.name: {"N_m_per_rad": math.inf} for rod in design.rods}
    levels = itertools.product(range(3), repeat=len(design.fdcs))
    for index, fdc in zip(levels, corner_settings(design), strict=True):
        where = _fdc_text(design, fdc)
        try:
            crank, qs = rigid.sweep(fdc, points=points, crank0_rad=0.0)
        except LinkageError as err:
            failing.append(f"rigid at {where}: {err}")
            continue
        if not revolves(ks, fdc, points):
            failing.append(f"ks at {where}")
        sweeps[index] = (np.degrees(crank), qs)
        mu = np.degrees(transmission_angles(rigid, qs))
        k, i = np.unravel_index(np.argmin(mu), mu.shape)
        if mu[k, i] < worst_mu["deg"]:
            worst_mu = {
                "deg": float(mu[k, i]),
                "loop": rigid.index.loops[k],
                "fdc_mm": where,
                "crank_deg": float(np.degrees(crank[i])),
            }
        for rod, lever in rod_lever_arms(rigid, qs).items():
            stiffness = K_ROD_N_PER_M * lever**2
            i = int(np.argmin(stiffness))
            if stiffness[i] < worst_k[rod]["N_m_per_rad"]:
                worst_k[rod] = {
                    "N_m_per_rad": float(stiffness[i]),
                    "lever_mm": float(1000 * lever[i]),
                    "fdc_mm": where,
                    "crank_deg": float(np.degrees(crank[i])),
                }
    n["failing_corners"] = failing
    n["transmission_min"] = worst_mu
    n["rod_stiffness_min"] = worst_k
    n["k_rod_n_per_m"] = K_ROD_N_PER_M
    out.ok["3 all 81 corners revolve (ks, rigid)"] = not failing and len(sweeps) == 81
    out.ok["3 transmission angles"] = worst_mu["deg"] >= TRANSMISSION_MIN_DEG
    out.ok["4 rod stiffness"] = all(
        v["N_m_per_rad"] >= ROD_STIFFNESS_MIN_NM_PER_RAD for v in worst_k.values()
    )
    sensitivity = {}
    for k, name in enumerate(design.fdcs):
        ends = [tuple(level if j == k else 1 for j in range(len(design.fdcs))) for level in (0, 2)]
        if not all(e in sweeps for e in ends):
            sensitivity[name] = None
            continue
        crank_deg = sweeps[ends[0]][0]
        angles = np.array([_wing_angles_deg(rigid, sweeps[e][1]) for e in ends])  # (2, 2, N)
        change = {}
        for j, part in enumerate(("shoulder", "radius")):
            change[f"{part}_pp_deg"] = float(np.ptp(angles[1, j]) - np.ptp(angles[0, j]))
            phases = first_harmonic_phase_deg(angles[:, j], crank_deg)
            change[f"{part}_phase_deg"] = float(wrap_deg(phases[1] - phases[0]))
        sensitivity[name] = change
    n["fdc_sensitivity_low_to_high"] = sensitivity
    out.ok["5 FDC sensitivity"] = all(
        s is not None and max(abs(v) for v in s.values()) >= FDC_SENSITIVITY_MIN_DEG
        for s in sensitivity.values()
    )
    return out


def check_layout(design: Design) -> Check:
    """Criterion 7: stationary joints inside the drive capsule, the ks7 values kept."""
    out = Check()
    radii = {j: math.hypot(s.y_mm, s.z_mm) for j, s in design.stationary.items()}
    out.numbers["stationary_radius_mm"] = radii
    out.ok["7 stationary joints in the capsule"] = max(radii.values()) <= CAPSULE_RADIUS_MM
    ks7 = load_design("ks7")
    same = {  # mimic name -> ks7 name
        "j1": "j1",
        "j7": "j5",
        "l1": "L1",
        "l6": "L1",
        "l5a": "L3a",
        "l12a": "L7a",
    }
    kept = {}
    for mine, theirs in same.items():
        if mine.startswith("j"):
            a, b = design.stationary[mine], ks7.stationary[theirs]
            kept[mine] = (a.y_mm, a.z_mm) == (b.y_mm, b.z_mm)
        else:
            kept[mine] = design.lengths[mine].value_mm == ks7.lengths[theirs].value_mm
    out.numbers["ks7_values_kept"] = kept
    out.ok["7 ks7 values kept"] = all(kept.values())
    return out


def check(design: Design, target: Target, points: int = CHECK_POINTS) -> Check:
    """Every acceptance criterion of a mimic-topology design, measured with the solver."""
    return (
        check_wingbeat(design, target, points)
        .update(check_fdc_bounds(design))
        .update(check_corners(design, points))
        .update(check_layout(design))
    )


# ---------------------------------------------------------------------------------------------
# Main


def fit(target: Target, seed: int) -> list[tuple[float, dict, tuple]]:
    """Stages A, R, L, F from ``default_rng(seed)``: the stage-F candidates, best first."""
    rng = np.random.default_rng(seed)
    candidates = []
    t0 = time.perf_counter()
    for shoulder in fit_shoulder(rng, target):
        print(f"A: cost {shoulder[0]:.4g}  ({time.perf_counter() - t0:.0f} s)", flush=True)
        for rod in fit_rod(rng, target, shoulder):
            print(f"  R: cost {rod[0]:.4g}  ({time.perf_counter() - t0:.0f} s)", flush=True)
            for loops in fit_loops23(rng, target, rod, shoulder[2]):
                wing = fit_wing(target, loops[1], loops[2])
                print(
                    f"    L: cost {loops[0]:.4g} -> F: cost {wing[0]:.4g}  "
                    f"({time.perf_counter() - t0:.0f} s)",
                    flush=True,
                )
                candidates.append(wing)
    return sorted(candidates, key=lambda c: c[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--check",
        nargs="?",
        const=OUT,
        type=Path,
        metavar="FILE",
        help="only evaluate the criteria on a design file (default: the shipped mimic.toml)",
    )
    parser.add_argument("--target", action="store_true", help="regenerate the target from ks7")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    parser.add_argument("--out", type=Path, default=OUT, help="where to write the design")
    args = parser.parse_args(argv)
    if args.target:
        TARGET.write_text(json.dumps(make_target(), indent=1) + "\n")
    target = Target.load()
    if args.check is not None:
        result = check(load_design(args.check), target)
        print(result.report())
        return 0 if result.passes else 1
    t0 = time.perf_counter()
    best = None
    for cost, x, sides in fit(target, args.seed):
        try:
            raw, design = design_of(x, sides)
            result = check(design, target)
        except (DesignError, LinkageError) as err:
            print(f"candidate cost {cost:.4g}: not assembled: {err}")
            continue
        rms = math.hypot(result.numbers["shoulder_rms_deg"], result.numbers["radius_rms_deg"])
        failed = [k for k, v in result.ok.items() if not v]
        print(f"candidate cost {cost:.4g}: rms {rms:.3f} deg, failing {failed or 'none'}")
        if result.passes and (best is None or rms < best[0]):
            best = (rms, raw, result)
    print(f"fit: {time.perf_counter() - t0:.0f} s")
    if best is None:
        print("no candidate meets every criterion; nothing written")
        return 1
    _, raw, result = best
    print(result.report())
    header = "The mimic KS design, written by tools/fit_mimic.py: regenerate it, do not edit.\n"
    args.out.write_text(dump_design_toml(raw, header=header + __doc__.split("\n")[0]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
