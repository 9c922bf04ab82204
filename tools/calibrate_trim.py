"""Calibrate the values the seed leaves open so that the robot flies and trims as the seed's.

The seed gives its robot's gait and what its open-loop flight does, but not the masses and
their placement. We choose the open values the way an aircraft designer trims a new airframe,
openly, against the seed's own statements:

- **the seed's open-loop flight** (§IV-A): with its gait l_ref = [7.8, 10.5, 6.2, 7.2] mm,
  from rest at θ_y = 33° nose-down in its wind [−2, 0, 0] m/s, the robot settles into a
  periodic, approximately constant-velocity descent with the pitch drifting slowly. Criterion
  (the issue's, for 4 s): no tumble, |θ − 33°| ≤ 30°; a bounded descent, mean v_z over the
  last 10 wingbeats ≥ −2 m/s; periodic, the last 10 wingbeats' mean velocity within 0.2 m/s of
  the 10 before (:func:`aerobat.metrics.open_loop_verdict`);
- **trim at its own flight**: clamped in the relative wind of that flight (v_∞ − v̄, v̄ its
  mean velocity over the last 10 wingbeats), with the seed's gait, the robot trims at
  θ* = 33° ± 2° nose-down with a restoring stiffness (``aerobat trim``).

Calibrated, each inside its documented range:

- ``planform.leading_edge_fraction``: the rectangle's leading edge ahead of the bones, within
  the lab's data (its leading edge lies 64–118 mm ahead: 0.32–0.59 of the seed's 20 cm chord;
  research/aerobat-parameters.md §2.1);
- the body's own mass distribution along x (where its battery sits, within its 100 mm length),
  which sets the body's pitch (and yaw) inertia: from all of its 16 g at the centre of its
  r = 25 mm section, m r²/4 = 2.5e-6 kg·m², to half of it at each end, m (r²/4 + L²/4) =
  4.25e-5 kg·m² (the uniform cylinder: 1.58e-5). It does not move the static trim (the KS offset
  is measured from the body's CoM), only how fast the pitch answers a moment.

Kept at their documented values, inside their ranges: body 16 g (15–20 g), humerus 2 g
(1.25–2 g), radius 4 g (3.7–4 g) (research §2, §4), the segment masses on the bone line (the
lab's code), and the seed's stated values (KS offset −10 cm, chord 20 cm, 10 Hz, wind, fits).

Method: a grid over both values; the candidates that meet the flight criterion are trimmed in
their own relative wind; the one that trims nearest 33° (restoring) and flies with the most
margin is chosen. The seed's steady relative wind [−0.48, 0, 0.96] is reported too: it is not
our airframe's flight condition (our robot flies faster forward), so the trim there is a
measurement, not the criterion. Sensitivity: the criterion's numbers at the neighbours of the
chosen values on the grid.

    .venv/bin/python tools/calibrate_trim.py            # calibrate, print, write the JSON
    .venv/bin/python tools/calibrate_trim.py --check    # the shipped settings against it

Writes ``tools/trim_calibration.json``; the values go into the defaults of
``aerobat.design.settings`` and the table into docs/designs.md.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate
from aerobat.metrics import flight_metrics, open_loop_verdict, relative_wind_m_s
from aerobat.trim import trim

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "tools" / "trim_calibration.json"
DESIGN = "mimic"
#: the seed's gait and θ_y: data of the design (its [reference] table)
REFERENCE = load_design(DESIGN).reference
SEED_GAIT_MM = dict(REFERENCE.fdc_ref_mm)
SEED_PITCH_DEG = REFERENCE.pitch_deg
#: the seed's steady relative wind: its wind minus its mean velocity (m/s, W)
SEED_RELATIVE_WIND = relative_wind_m_s(Settings().aero.wind_m_s, REFERENCE.mean_velocity_m_s)
TOLERANCE_DEG = 2.0
PITCH_RANGE_DEG = (-10.0, 80.0)
LE_GRID = np.round(np.arange(0.45, 0.5901, 0.01), 3)  # inside the lab's 0.32–0.59
BODY_MASS_KG, BODY_R_M, BODY_L_M = 0.016, 0.025, 0.10
I_CENTRE = BODY_MASS_KG * BODY_R_M**2 / 4  # all of the body at its centre section
I_ENDS = BODY_MASS_KG * (BODY_R_M**2 / 4 + BODY_L_M**2 / 4)  # half at each end
I_GRID = np.round(np.linspace(1.0e-5, 4.0e-5, 7), 9)  # kg m², inside [I_CENTRE, I_ENDS]
I_ROLL = 5.0e-6  # about body x: the cylinder's m r²/2 (unchanged by moving mass along x)


#: the kept values and their documented ranges (research §2, §4): the sensitivity table
KEPT_RANGES = {
    "body_mass_kg": (0.015, 0.020),
    "humerus_mass_kg": (0.00125, 0.002),
    "radius_mass_kg": (0.0037, 0.004),
}


def settings_for(le_fraction: float, i_pitch: float, **physical) -> Settings:
    return Settings().with_overrides(
        planform={"leading_edge_fraction": float(le_fraction)},
        physical={"body_inertia_kgm2": (I_ROLL, float(i_pitch), float(i_pitch)), **physical},
    )


def seed_flight(design: str, settings: Settings) -> dict:
    """The seed's open-loop flight (4 s) and its metrics and verdict."""
    traj = simulate(
        design,
        settings.with_overrides(
            control={"controller": "open", "fdc_ref_mm": SEED_GAIT_MM},
            sim={"t_end_s": 4.0, "pitch_deg": SEED_PITCH_DEG},
        ),
    )
    m = flight_metrics(traj)
    return {"metrics": m, "verdict": open_loop_verdict(m)}


def trim_in(design: str, settings: Settings, wind) -> dict:
    r = trim(
        design,
        settings,
        wind_m_s=tuple(float(w) for w in wind),
        fdc_mm=SEED_GAIT_MM,
        pitch_range_deg=PITCH_RANGE_DEG,
        fdc_bounds=False,
    )
    return {"trim_pitch_deg": r.trim_pitch_deg, "dM_dpitch_Nm_per_deg": r.dM_dpitch_Nm_per_deg}


def evaluate(design: str, le_fraction: float, i_pitch: float, **physical) -> dict:
    """Both criteria at one candidate."""
    s = settings_for(le_fraction, i_pitch, **physical)
    flight = seed_flight(design, s)
    out = {"le_fraction": float(le_fraction), "i_pitch_kgm2": float(i_pitch), **flight}
    if all(flight["verdict"].values()):
        v = np.asarray(flight["metrics"]["mean_velocity_last_10_beats_m_s"])
        wind = np.asarray(s.aero.wind_m_s) - v
        out["own_relative_wind_m_s"] = wind.tolist()
        out["trim_own_wind"] = trim_in(design, s, wind)
    return out


def score(c: dict) -> float:
    """Smaller is better: the trim's distance from 33° (own wind), then the flight's margin."""
    t = c.get("trim_own_wind", {})
    theta, k = t.get("trim_pitch_deg"), t.get("dM_dpitch_Nm_per_deg")
    if theta is None or k is None or k >= 0:
        return np.inf
    return abs(theta - SEED_PITCH_DEG) + 0.01 * c["metrics"]["max_pitch_excursion_deg"]


def calibrate(design: str = DESIGN, workers: int | None = None) -> dict:
    grid = [(a, i) for a in LE_GRID for i in I_GRID]
    with ThreadPoolExecutor(workers or os.cpu_count() or 1) as pool:
        cands = list(pool.map(lambda ai: evaluate(design, *ai), grid))
    for c in cands:
        ok = all(c["verdict"].values())
        t = c.get("trim_own_wind", {}).get("trim_pitch_deg")
        print(f"  a {c['le_fraction']:.2f} I {c['i_pitch_kgm2']:.1e}: flight {ok} trim {t}")
    best = min(cands, key=score)
    if not np.isfinite(score(best)):
        raise SystemExit("no candidate meets the flight criterion and trims: see the scan above")
    s = settings_for(best["le_fraction"], best["i_pitch_kgm2"])
    best["trim_seed_relative_wind"] = trim_in(design, s, SEED_RELATIVE_WIND)
    jobs = [(k, v) for k, ends in KEPT_RANGES.items() for v in ends]
    with ThreadPoolExecutor(workers or os.cpu_count() or 1) as pool:
        ends = list(
            pool.map(
                lambda kv: evaluate(
                    design, best["le_fraction"], best["i_pitch_kgm2"], **{kv[0]: kv[1]}
                ),
                jobs,
            )
        )
    sensitivity = {}
    for (k, v), c in zip(jobs, ends, strict=True):
        sensitivity.setdefault(k, []).append(
            {
                "value": v,
                "flight_ok": all(c["verdict"].values()),
                "trim_own_wind_deg": c.get("trim_own_wind", {}).get("trim_pitch_deg"),
                "pitch_excursion_deg": c["metrics"]["max_pitch_excursion_deg"],
            }
        )
    return {
        "criterion": {
            "design": design,
            "gait_mm": SEED_GAIT_MM,
            "initial_pitch_deg": SEED_PITCH_DEG,
            "flight": "aerobat.metrics.open_loop_verdict of the 4-s open-loop flight",
            "trim": f"{SEED_PITCH_DEG} ± {TOLERANCE_DEG} deg in the flight's own relative wind",
        },
        "calibrated": {
            "planform.leading_edge_fraction": best["le_fraction"],
            "physical.body_inertia_kgm2": [I_ROLL, best["i_pitch_kgm2"], best["i_pitch_kgm2"]],
        },
        "ranges": {
            "planform.leading_edge_fraction": [0.32, 0.59],
            "physical.body_inertia_kgm2[1]": [I_CENTRE, I_ENDS],
        },
        "chosen": best,
        "sensitivity_to_kept_values": sensitivity,
        "scan": cands,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="check the shipped settings")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--design", default=DESIGN, help="design name or path [mimic]")
    args = parser.parse_args()
    start = time.perf_counter()
    if args.check:
        s = Settings()
        c = evaluate(args.design, s.planform.leading_edge_fraction, s.physical.body_inertia_kgm2[1])
        ok = np.isfinite(score(c)) and abs(c["trim_own_wind"]["trim_pitch_deg"] - 33.0) <= 2.0
        print(json.dumps({k: c[k] for k in ("verdict", "trim_own_wind") if k in c}, indent=1))
        print("shipped settings:", "ok" if ok else "FAIL")
        raise SystemExit(0 if ok else 1)
    result = calibrate(args.design)
    result["wall_s"] = time.perf_counter() - start
    args.out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(json.dumps(result["calibrated"]), json.dumps(result["chosen"].get("trim_own_wind")))
    print(f"wrote {args.out} ({result['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
