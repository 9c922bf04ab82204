"""Reconstruct and fit the `mimic` design: the seed's 12-link / 17-joint kinetic sculpture.

The seed gives the topology (DESIGN.md §2 reading) but not the dimensions. This script

1. takes the ks7 values where roles coincide (crank axis j1 and crank length, shoulder j7,
   humerus and radius lengths) and fixes the FDC nominals so that the seed's optimum
   l_ref = [7.8, 10.5, 6.2, 7.2] mm lies inside [0.8, 1.2]·l0;
2. fits the remaining 24 dimensions by least squares so that the shoulder and elbow angles over a
   crank revolution (rods rigid) follow the target in ``tools/mimic_target.json`` — the ks7
   traces at nominal FDCs, allowing a crank phase offset — while every stationary joint stays
   inside the 25 mm radius drive capsule;
3. checks that every loop assembles over the whole revolution at all 81 low/nominal/high FDC
   corners, and writes ``src/aerobat/design/designs/mimic.toml``.

    .venv/bin/python tools/fit_mimic.py              # refit from the start point below
    .venv/bin/python tools/fit_mimic.py --target     # regenerate the target from ks7 first

To fit your own design: copy this file, change ``template`` (topology and fixed values), ``X0``
(the start) and the target file.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from aerobat.design import DesignError, design_from_dict, load_design
from aerobat.linkage import LinkageError, build, m1_matrix
from aerobat.synthesis import dump_design_toml, failing_corners, feasible_fdc_bounds

ROOT = Path(__file__).resolve().parent.parent
TARGET = ROOT / "tools" / "mimic_target.json"
OUT = ROOT / "src" / "aerobat" / "design" / "designs" / "mimic.toml"
N_POINTS = 72
MAX_NFEV = {"A": 100, "all": 40}  # least-squares iterations per stage (each costs 25 sweeps)
CAPSULE_RADIUS_MM = 25.0  # research/aerobat-parameters.md §1.6: 50 mm diameter drive capsule

KS7 = "ks7.toml (research/aerobat-parameters.md §1)"
FIXED = {
    "j1": ((-10.0, -9.8), f"ks7 P1, crank axis; {KS7}"),
    "j7": ((20.673237657289, 7.524443703387), f"ks7 P5, shoulder (lab CAD shoulder); {KS7}"),
    "l1": (7.5, f"ks7 L1, crank; {KS7}"),
    "l6": (7.5, "equal to l1: the two cranks are gear-coupled copies (seed §III-A)"),
    "l5a": (50.0, f"ks7 L3a, humerus shoulder -> elbow; {KS7}"),
    "l12a": (90.0, f"ks7 L7a, radius elbow -> tip; {KS7}"),
}
FDC_NOMINAL = {
    "l3b": 8.0,
    "l3c": 10.0,
    "l8b": 6.0,
    "l10b": 7.0,
}
FDC_NOTE = (
    "not public; chosen so the seed's optimum l_ref = [7.8, 10.5, 6.2, 7.2] mm lies inside "
    "[0.8, 1.2]·l0 (seed §IV-A)"
)
# name: (start, lower, upper); mm or deg
FREE = {
    # stage A: the rocker L3 plays ks7's humerus arm, pivoting at j4 next to the shoulder; the
    # rod L4 and the humerus arm l5b then form a drag link (ground |j4 - j7| ~ 3 mm shortest, so
    # it turns through for every l3c in its bounds) that copies L3's swing onto the humerus.
    # l3a >= 1.6 mm keeps the rocker l3a + l3b longer than the crank at l3b = 0.8 l0.
    "j4y": (18.2, -25.0, 25.0),
    "j4z": (6.0, -25.0, 25.0),
    "l2": (32.3, 8.0, 45.0),
    "l3a": (2.0, 1.6, 30.0),
    "phi3c": (164.4, -180.0, 360.0),
    "l4": (10.0, 2.0, 40.0),
    "l5b": (10.0, 3.0, 15.0),
    "phi5b": (137.6, -180.0, 360.0),
    # stage B: crank 2 drives the crank-rocker L8 (swing about ks7's radius swing, 115 deg),
    # loop 3 starts as a parallelogram (l9 = |j12 - j14|, l10a = l8b) and the rod L11 with the
    # radius arm |j17 - j8| = l10b as a near-parallelogram, so the radius copies L8's swing
    "j9y": (-9.0, -25.0, 25.0),
    "j9z": (17.0, -25.0, 25.0),
    "l7": (18.0, 8.0, 45.0),
    "j12y": (9.0, -25.0, 25.0),
    "j12z": (17.0, -25.0, 25.0),
    "l8a": (9.0, 4.0, 30.0),
    "phi8b": (0.0, -360.0, 360.0),
    "l9": (8.602325267, 3.0, 40.0),
    "j14y": (16.0, -25.0, 25.0),
    "j14z": (12.0, -25.0, 25.0),
    "l10a": (6.0, 3.0, 30.0),
    "phi10b": (6.5, -360.0, 360.0),
    "l11": (50.0, 20.0, 90.0),
    "l12b": (-3.66, -60.0, 60.0),
    "l12c": (5.97, -30.0, 30.0),
    "dphi": (0.0, -360.0, 360.0),
    "psi": (0.0, -360.0, 360.0),  # crank angle of the mimic sweep that matches ks7's start
}
NAMES = list(FREE)


def template(x: dict[str, float], guess_deg: dict[str, float], stage: str = "all") -> dict:
    """The mimic design as a TOML-shaped dict for free dimensions ``x`` (mm, deg).

    ``stage="A"`` keeps only the shoulder drive (loop 1 and rod L4), for the first fit stage.
    """
    fit = "fitted by tools/fit_mimic.py to tools/mimic_target.json (ks7 shoulder/elbow traces)"
    lengths = {
        name: {"value_mm": FIXED[name][0], "source": FIXED[name][1]}
        for name in ("l1", "l6", "l5a", "l12a")
    }
    for name in ("l2", "l3a", "l4", "l5b", "l7", "l8a", "l9", "l10a", "l11", "l12b", "l12c"):
        lengths[name] = {"value_mm": x[name], "source": fit}
    fdcs = {
        n: {
            "nominal_mm": v,
            "min_mm": round(0.8 * v, 6),
            "max_mm": round(1.2 * v, 6),
            "source": FDC_NOTE,
            "bounds_source": "seed §IV-A: l_min = 0.8 l0, l_max = 1.2 l0",
        }
        for n, v in FDC_NOMINAL.items()
    }
    stationary = {
        "j1": {"y_mm": FIXED["j1"][0][0], "z_mm": FIXED["j1"][0][1], "source": FIXED["j1"][1]},
        "j7": {"y_mm": FIXED["j7"][0][0], "z_mm": FIXED["j7"][0][1], "source": FIXED["j7"][1]},
    }
    for j in ("j4", "j9", "j12", "j14"):
        stationary[j] = {"y_mm": x[j + "y"], "z_mm": x[j + "z"], "source": fit}
    links = {
        "L1": ("theta1", "ks", {"j1": [], "j2": [["l1", 0.0]]}, "crank 1 (gear at joint 1)"),
        "L2": ("theta2", "ks", {"j2": [], "j3": [["l2", 0.0]]}, "coupler of loop 1"),
        "L3": (
            "theta4",
            "ks",
            {"j4": [], "j3": [["l3a", 180.0], ["l3b", 180.0]], "j5": [["l3c", x["phi3c"]]]},
            "ternary rocker: j4 -> j3 is l3a + l3b (seed eq. 1), arm l3c carries j5",
        ),
        "L4": ("theta5", "rod", {"j5": [], "j6": [["l4", 0.0]]}, "rod to the humerus (rigid)"),
        "L5": (
            "theta7",
            "massed",
            {"j7": [], "j8": [["l5a", 0.0]], "j6": [["l5b", x["phi5b"]]]},
            "humerus: x axis shoulder j7 -> elbow j8; arm l5b carries the rod joint j6",
        ),
        "L6": ("theta9", "ks", {"j9": [], "j10": [["l6", 0.0]]}, "crank 2 (gear at joint 9)"),
        "L7": ("theta10", "ks", {"j10": [], "j11": [["l7", 0.0]]}, "coupler of loop 2"),
        "L8": (
            "theta12",
            "ks",
            {"j12": [], "j11": [["l8a", 0.0]], "j13": [["l8b", x["phi8b"]]]},
            "ternary rocker of loop 2, arm l8b carries j13",
        ),
        "L9": ("theta13", "ks", {"j13": [], "j15": [["l9", 0.0]]}, "coupler of loop 3"),
        "L10": (
            "theta14",
            "ks",
            {"j14": [], "j15": [["l10a", 0.0]], "j16": [["l10b", x["phi10b"]]]},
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
    loops = [
        {"name": "loop1", "closes_at": "j3"},
        {"name": "loop2", "closes_at": "j11"},
        {"name": "loop3", "closes_at": "j15"},
        {"name": "rod_L4", "closes_at": "j6"},
        {"name": "rod_L11", "closes_at": "j17"},
    ]
    cranks = [
        {"link": "L1", "joint": "j1", "phase_deg": 0.0, "source": "input crank"},
        {
            "link": "L6",
            "joint": "j9",
            "phase_deg": -x["dphi"],
            "source": "theta1 - theta9 = dphi (seed eq. 2); dphi " + fit,
        },
    ]
    rods = [
        {
            "name": "L4",
            "ks_link": "L3",
            "ks_point": "j5",
            "massed_link": "L5",
            "massed_point": "j6",
            "link": "L4",
            "source": "seed eq. 11: rod j5 -> j6, rest length l4",
        },
        {
            "name": "L11",
            "ks_link": "L10",
            "ks_point": "j16",
            "massed_link": "L12",
            "massed_point": "j17",
            "link": "L11",
            "source": "seed eq. 11: rod j16 -> j17, rest length l11",
        },
    ]
    keep = None
    if stage == "A":
        keep = {"L1", "L2", "L3", "L4", "L5"}
        links["L5"][2]["tip"] = [["l5a", 0.0]]
        joints = {j: m for j, m in joints.items() if set(m) - {"ground"} <= keep}
        loops = [lp for lp in loops if lp["closes_at"] in joints]
        cranks = cranks[:1]
        rods = rods[:1]
        stationary = {j: v for j, v in stationary.items() if j in joints}
    links_out = {
        n: {"angle": a, "kind": k, "points": p, "source": s}
        for n, (a, k, p, s) in links.items()
        if keep is None or n in keep
    }
    angles = {v["angle"] for v in links_out.values()} - {"theta1"}
    return {
        "design": {
            "name": "mimic",
            "description": "the seed's 12-link / 17-joint armwing KS, reconstructed and fitted",
            "reference": "Sihite et al., MIMIC (seed); DESIGN.md §2; tools/fit_mimic.py",
        },
        "lengths": lengths,
        "fdcs": fdcs,
        "stationary": stationary,
        "links": links_out,
        "joints": joints,
        "loops": loops,
        "cranks": cranks,
        "assembly": {
            "crank_deg": 0.0,
            "guess_deg": {a: round(guess_deg.get(a, 0.0), 4) for a in sorted(angles)},
            "source": "the branch found by tools/fit_mimic.py: humerus and radius outward",
        },
        "wing": {
            "humerus": "L5",
            "radius": "L5" if stage == "A" else "L12",
            "tip": "tip",
        },
        "rods": rods,
    }


def make_target() -> dict:
    """ks7 shoulder and elbow over a revolution at nominal FDCs (deg), N_POINTS samples."""
    lk = build(load_design("ks7"), "rigid")
    cranks, qs = lk.sweep(points=N_POINTS)
    se = np.unwrap(np.array([lk.shoulder_elbow(q) for q in qs]), axis=0)
    return {
        "what": "ks7 shoulder and elbow (rods rigid) over one crank revolution, nominal FDCs",
        "made_by": "tools/fit_mimic.py --target",
        "crank_deg": np.degrees(cranks - cranks[0]).round(6).tolist(),
        "shoulder_deg": np.degrees(se[:, 0]).round(6).tolist(),
        "elbow_deg": np.degrees(se[:, 1]).round(6).tolist(),
    }


SIGMA_MARGIN_M = 1.0e-3  # smallest singular value of M1 to keep (ks7 has 0.7e-3 at nominal)
SIGMA_WEIGHT = 300.0


def margin_settings(design) -> list[np.ndarray]:
    """FDC settings (m) the fit keeps assembling: each FDC alone at each bound, and the four
    corners of each drive's pair (l3b, l3c: shoulder; l8b, l10b: elbow)."""
    names = list(design.fdcs)
    nominal = np.array([f.nominal_mm for f in design.fdcs.values()])
    low = np.array([f.min_mm for f in design.fdcs.values()])
    high = np.array([f.max_mm for f in design.fdcs.values()])
    out = []
    for j in range(len(names)):
        for bound in (low, high):
            mm = nominal.copy()
            mm[j] = bound[j]
            out.append(mm / 1000.0)
    for a, b in ((0, 1), (2, 3)):
        for ba in (low, high):
            for bb in (low, high):
                mm = nominal.copy()
                mm[a], mm[b] = ba[a], bb[b]
                out.append(mm / 1000.0)
    return out


def _sigma_shortfall(lk, qs) -> float:
    sigma = min(np.linalg.svd(m1_matrix(lk.packed, q), compute_uv=False)[-1] for q in qs)
    return SIGMA_WEIGHT * max(0.0, SIGMA_MARGIN_M - sigma)


class Fit:
    """Least-squares residuals of a candidate against the target, keeping its branch."""

    def __init__(self, target: dict, stage: str):
        self.stage = stage
        self.shoulder = np.radians(target["shoulder_deg"])
        self.elbow = np.radians(target["elbow_deg"])
        self.guess: dict[str, float] = {}
        self.penalty = 10.0

    def trace(self, x: dict, guess: dict):
        design = design_from_dict(template(x, guess, self.stage))
        lk = build(design, "rigid")
        _, qs = lk.sweep(points=N_POINTS, crank0_rad=math.radians(x["psi"]))
        angles = np.degrees(lk.q_ref[: len(lk.index.links)])
        se = np.unwrap(np.array([lk.shoulder_elbow(q) for q in qs]), axis=0)
        return se, dict(zip(lk.index.angles, angles, strict=True)), self.margins(lk, qs)

    def margins(self, lk, qs) -> np.ndarray:
        """Keep away from lock/toggle points: a residual per setting (nominal, then the settings
        of :func:`margin_settings`) that grows as the smallest singular value of M1 over the
        revolution falls below SIGMA_MARGIN_M, and is 1 where the setting does not revolve."""
        out = [_sigma_shortfall(lk, qs)]
        for fdc in margin_settings(lk.design):
            try:
                _, qs_b = lk.sweep(fdc, points=N_POINTS // 2)
            except LinkageError:
                out.append(1.0)
                continue
            out.append(_sigma_shortfall(lk, qs_b))
        return np.array(out)

    def residuals(self, xv: np.ndarray) -> np.ndarray:
        x = dict(zip(NAMES, xv, strict=True))
        n_res = N_POINTS * (1 if self.stage == "A" else 2) + 4 + 1 + 16
        try:
            se, guess, margins = self.trace(x, self.guess)
        except (LinkageError, DesignError):
            return np.full(n_res, self.penalty)
        self.guess = guess
        out = [se[:, 0] - self.shoulder]
        if self.stage != "A":
            out.append(0.5 * (se[:, 1] - self.elbow))
        for j in ("j4", "j9", "j12", "j14"):
            r = math.hypot(x[j + "y"], x[j + "z"])
            out.append([0.05 * max(0.0, r - CAPSULE_RADIUS_MM + 2.0)])
        out.append(margins)
        return np.concatenate([np.atleast_1d(o) for o in out])


def consistent_start(x: dict, target: dict, stage: str) -> tuple[dict, dict]:
    """Complete the start point: phases (psi, dphi, phi8b, phi10b) from the target, the rod
    L11 length from the near-parallelogram, and an assembly guess (deg) at crank 0 on the branch
    where the rods copy the rockers' swings."""
    x = dict(x)
    parallel = 26.8  # deg: theta7 ~ theta4 + 26.8 puts L3 where ks7's humerus arm is
    lead = 60.0  # deg: the humerus arm leads the L3 arm so the rod spans about l3c
    x["phi5b"] = x["phi3c"] - parallel + lead
    ks = build(design_from_dict(template(x, _ks_guess(x), stage)), "ks")
    x = align_phases(x, ks, target, stage)
    ks = build(design_from_dict(template(x, _ks_guess(x), stage)), "ks")
    q = ks.q_ref
    p = {j: 1000 * v for j, v in ks.joint_positions(q).items()}
    guess = dict(zip(ks.index.angles, np.degrees(q[: len(ks.index.links)]), strict=True))
    ts = guess["theta4"] + parallel
    j6 = np.array(FIXED["j7"][0]) + x["l5b"] * _u(ts + x["phi5b"])
    guess["theta7"] = ts
    guess["theta5"] = _dir(j6 - p["j5"])
    x["l4"] = float(np.hypot(*(j6 - p["j5"])))
    if stage != "A":
        j7 = np.array(FIXED["j7"][0])
        mean_s = float(np.mean(target["shoulder_deg"]))
        x["l11"] = float(np.hypot(*(j7 + x_l5a() * _u(mean_s) - p["j14"])))
        arm = math.degrees(math.atan2(x["l12c"], x["l12b"]))
        tr = guess["theta14"] + x["phi10b"] - arm
        j8 = j7 + x_l5a() * _u(ts)
        j17 = j8 + x["l12b"] * _u(tr) + x["l12c"] * _u(tr + 90.0)
        guess["theta8"] = tr
        guess["theta16"] = _dir(j17 - p["j16"])
    return x, guess


def _u(deg: float) -> np.ndarray:
    return np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])


def _dir(v: np.ndarray) -> float:
    return math.degrees(math.atan2(v[1], v[0]))


def _ks_guess(x: dict) -> dict:
    """A KS assembly guess for the start geometry: the loops solved one at a time by circle
    intersection would do; the branch of the start point is the one below (found once)."""
    return {
        "theta2": 40.0,
        "theta4": -80.0,
        "theta9": -x["dphi"],
        "theta10": -40.0,
        "theta12": 120.0,
        "theta13": 0.0,
        "theta14": 120.0 + x["phi8b"],
    }


def _phase(crank: np.ndarray, trace: np.ndarray) -> float:
    """Phase (rad) of the first crank harmonic of a trace."""
    return float(np.angle(np.sum((trace - trace.mean()) * np.exp(-1j * crank))))


def align_phases(x: dict, ks, target: dict, stage: str) -> dict:
    """Choose psi (and phi8b, dphi) so the rocker swings L3 and L10 line up with the target's
    shoulder and radius traces in phase and mean (the start of the fit)."""
    x = dict(x)
    crank_t = np.radians(target["crank_deg"])
    shoulder_t = np.radians(target["shoulder_deg"])
    cranks, qs = ks.sweep(points=len(crank_t), crank0_rad=0.0)
    th4 = np.unwrap(qs[:, ks.index.links.index("L3")])
    # _phase is minus the crank angle of the peak; the sweep from psi should peak where the
    # target does: peak_m - psi = peak_t
    x["psi"] = math.degrees(_phase(crank_t, shoulder_t) - _phase(cranks, th4))
    if stage == "A":
        return x
    radius_t = shoulder_t + np.radians(target["elbow_deg"])
    th12 = np.unwrap(qs[:, ks.index.links.index("L8")])
    # theta14 = theta12 + phi8b (loop 3 parallelogram) should have mean 54.5 deg (arms kept
    # perpendicular to the ground line j14 -> j12 on average)
    x["phi8b"] = 54.5 - math.degrees(th12.mean())
    lag = _phase(cranks, th12) - _phase(crank_t, radius_t) + math.radians(x["psi"])
    x["dphi"] = x["dphi"] + math.degrees(lag)  # theta9 = theta1 - dphi delays stage B by dphi
    radius_mean = float(radius_t.mean())
    arm = math.degrees(math.atan2(x["l12c"], x["l12b"]))
    x["phi10b"] = math.degrees(radius_mean) + arm - 54.5
    return x


def x_l5a() -> float:
    return FIXED["l5a"][0]


def search_stage_b(x: dict, target: dict, rng, samples: int) -> tuple[dict, dict]:
    """Random search over the elbow drive (loop 3, rod L11 and the radius arm) for a start that
    revolves on the outward branch; the best of ``samples`` by the fit residual."""
    fit = Fit(target, "all")
    best = (np.inf, None, None)
    for _ in range(samples):
        trial = dict(x)
        trial["l12b"], trial["l12c"] = rng.uniform(-40, 40), rng.uniform(-30, 30)
        trial["j14y"], trial["j14z"] = rng.uniform(-20, 20, 2)
        trial["j12y"], trial["j12z"] = rng.uniform(-20, 20, 2)
        trial["l10a"], trial["l9"], trial["l8a"] = (
            rng.uniform(4, 15),
            rng.uniform(5, 25),
            rng.uniform(6, 15),
        )
        try:
            trial, guess = consistent_start(trial, target, "all")
        except (LinkageError, DesignError):
            continue
        trial["phi10b"] += rng.uniform(-180, 180)
        fit.guess = guess
        rms = float(np.sqrt(np.mean(fit.residuals(np.array([trial[n] for n in NAMES])) ** 2)))
        if rms < best[0]:
            best = (rms, trial, fit.guess)
    if best[1] is None:
        raise SystemExit("stage B: no revolving start found; widen the search")
    print(f"stage B search: best start rms {best[0]:.4f} rad")
    return best[1], best[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--target", action="store_true", help="regenerate the target from ks7")
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--samples", type=int, default=300, help="stage B random starts")
    parser.add_argument("--out", type=Path, default=OUT, help="where to write the design")
    args = parser.parse_args()
    if args.target or not TARGET.exists():
        TARGET.write_text(json.dumps(make_target(), indent=1) + "\n")
    target = json.loads(TARGET.read_text())
    rng = np.random.default_rng(args.seed)
    lo = np.array([FREE[n][1] for n in NAMES])
    hi = np.array([FREE[n][2] for n in NAMES])

    def solve(stage, x, guess):
        fit = Fit(target, stage)
        fit.guess = guess
        x0 = np.clip(np.array([x[n] for n in NAMES]), lo + 1e-9, hi - 1e-9)
        sol = least_squares(
            fit.residuals,
            x0,
            bounds=(lo, hi),
            x_scale="jac",
            max_nfev=MAX_NFEV[stage],
            diff_step=1e-4,
        )
        print(f"stage {stage}: rms {np.sqrt(np.mean(sol.fun**2)):.4f} rad")
        return dict(zip(NAMES, sol.x, strict=True)), fit.guess

    x, guess = consistent_start({n: v[0] for n, v in FREE.items()}, target, "A")
    x, _ = solve("A", x, guess)
    x, guess = search_stage_b(x, target, rng, args.samples)
    x, guess = solve("all", x, guess)
    raw = template(x, guess, "all")
    design = design_from_dict(raw)
    print(f"failing FDC corners at 0.8–1.2 l0: {len(failing_corners(design))} of 81")
    # as for ks7: the design's bounds are the largest ranges inside the seed's 0.8–1.2 l0 whose
    # 81 corners all revolve; the seed's bounds are kept beside them
    wanted = {n: (f.min_mm, f.max_mm) for n, f in design.fdcs.items()}
    bounds = feasible_fdc_bounds(design, wanted)
    for name, (lo_mm, hi_mm) in bounds.items():
        entry = raw["fdcs"][name]
        entry["source_min_mm"], entry["source_max_mm"] = wanted[name]
        entry["min_mm"] = math.ceil(lo_mm * 1000) / 1000
        entry["max_mm"] = math.floor(hi_mm * 1000) / 1000
        entry["bounds_source"] = (
            "seed §IV-A: 0.8–1.2 l0 (source_*); narrowed by tools/fit_mimic.py to the range "
            "whose 81 low/nominal/high corners all revolve"
        )
    design = design_from_dict(raw)
    bad = failing_corners(design)
    print(f"bounds {bounds}; failing FDC corners: {len(bad)} of 81")
    header = "The mimic KS design, written by tools/fit_mimic.py: regenerate it, do not edit.\n"
    args.out.write_text(dump_design_toml(raw, header=header + __doc__.split("\n\n")[0]))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
