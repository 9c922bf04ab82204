"""Calibrate the values the seed leaves open so that the clamped robot trims at the seed's pitch.

The seed gives its robot's gait and steady flight but not its masses and their placement. An
aircraft designer trims a CG; we choose the open values the same way, openly:

- **criterion**: with the seed's gait l_ref = [7.8, 10.5, 6.2, 7.2] mm, in the seed's steady
  relative wind v_∞ − v̄ = [−0.48, 0, 0.96] m/s (its wind minus its mean velocity), the clamped
  robot trims at θ* = 33° ± 2° nose-down (``aerobat trim``), with a restoring stiffness;
- **calibrated**: where the membrane lies relative to the bones, the rectangle's
  ``planform.leading_edge_fraction``, inside the lab's data (leading edge 64–118 mm ahead of
  the bones: 0.32–0.59 of the seed's 20 cm chord; research/aerobat-parameters.md §2.1);
- **kept** at their documented values, inside their ranges: body 16 g (15–20 g), humerus 2 g
  (1.25–2 g), radius 4 g (3.7–4 g) (research §2, §4); the segment masses on the bone line (the
  lab's code). The body's own mass distribution along x changes its pitch inertia only, not the
  static trim, so it is not a trim knob.

Method: θ*(a) on a grid over the range, then Brent's method on θ*(a) − 33° inside the bracket.
The sensitivity of θ* to each value is θ* at the two ends of its documented range, the others
at their calibrated values.

    .venv/bin/python tools/calibrate_trim.py            # calibrate, print, write the JSON
    .venv/bin/python tools/calibrate_trim.py --check    # the shipped settings against the criterion

Writes ``tools/trim_calibration.json``; the calibrated value goes into the defaults of
``aerobat.design.settings`` and the table into docs/designs.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from aerobat.design.settings import Settings
from aerobat.trim import trim

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "tools" / "trim_calibration.json"
DESIGN = "mimic"
SEED_GAIT_MM = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
SEED_RELATIVE_WIND = (-0.48, 0.0, 0.96)
TARGET_DEG = 33.0
TOLERANCE_DEG = 2.0
PITCH_RANGE_DEG = (-10.0, 80.0)  # where the trim is looked for (a 10° grid)
#: the calibrated value and the ones kept, with their documented ranges and sources
LE_RANGE = (0.32, 0.59)
RANGES = {
    ("planform", "leading_edge_fraction"): (LE_RANGE, "lab planform: LE 64–118 mm ahead (§2.1)"),
    ("physical", "body_mass_kg"): ((0.015, 0.020), "research §4: body 15–20 g"),
    ("physical", "humerus_mass_kg"): ((0.00125, 0.002), "research §4: humerus 1.25–2 g"),
    ("physical", "radius_mass_kg"): ((0.0037, 0.004), "research §4: radius 3.7–4 g"),
}


def trim_pitch(settings: Settings) -> tuple[float | None, float | None]:
    """(θ*, dM/dθ) of the clamped robot at the seed's gait and relative wind."""
    r = trim(
        DESIGN,
        settings,
        wind_m_s=SEED_RELATIVE_WIND,
        fdc_mm=SEED_GAIT_MM,
        pitch_range_deg=PITCH_RANGE_DEG,
        fdc_bounds=False,
    )
    return r.trim_pitch_deg, r.dM_dpitch_Nm_per_deg


def with_value(settings: Settings, key: tuple[str, str], value: float) -> Settings:
    return settings.with_overrides(**{key[0]: {key[1]: value}})


def calibrate(base: Settings, grid_points: int = 7) -> dict:
    """The leading-edge fraction that trims the robot at 33°, and the sensitivity table."""
    key = ("planform", "leading_edge_fraction")
    grid = np.linspace(*LE_RANGE, grid_points)
    scan = []
    for a in grid:
        theta, stiffness = trim_pitch(with_value(base, key, float(a)))
        scan.append({"value": float(a), "trim_pitch_deg": theta, "dM_dpitch": stiffness})
        print(f"  a = {a:.3f}: θ* = {theta}", flush=True)

    def gap(a):
        theta, _ = trim_pitch(with_value(base, key, float(a)))
        return np.nan if theta is None else theta - TARGET_DEG

    bracket = None
    for lo, hi in itertools.pairwise(scan):
        ta, tb = lo["trim_pitch_deg"], hi["trim_pitch_deg"]
        if ta is not None and tb is not None and (ta - TARGET_DEG) * (tb - TARGET_DEG) <= 0:
            bracket = (lo["value"], hi["value"])
            break
    if bracket is None:
        raise SystemExit(
            f"no leading-edge fraction in {LE_RANGE} trims the robot at {TARGET_DEG}°: "
            f"{[(s['value'], s['trim_pitch_deg']) for s in scan]}"
        )
    a_star = round(float(brentq(gap, *bracket, xtol=1e-3)), 3)
    calibrated = with_value(base, key, a_star)
    theta, stiffness = trim_pitch(calibrated)
    sensitivity = {}
    for k, ((lo, hi), source) in RANGES.items():
        ends = [trim_pitch(with_value(calibrated, k, v))[0] for v in (lo, hi)]
        sensitivity[".".join(k)] = {"range": [lo, hi], "trim_pitch_deg": ends, "source": source}
        print(f"  {'.'.join(k)} {lo:g} … {hi:g}: θ* {ends}", flush=True)
    return {
        "criterion": {
            "design": DESIGN,
            "gait_mm": SEED_GAIT_MM,
            "relative_wind_m_s": list(SEED_RELATIVE_WIND),
            "target_deg": TARGET_DEG,
            "tolerance_deg": TOLERANCE_DEG,
        },
        "calibrated": {"planform.leading_edge_fraction": a_star},
        "trim_pitch_deg": theta,
        "dM_dpitch_Nm_per_deg": stiffness,
        "scan": scan,
        "sensitivity": sensitivity,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="check the shipped settings")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    start = time.perf_counter()
    if args.check:
        theta, stiffness = trim_pitch(Settings())
        ok = theta is not None and abs(theta - TARGET_DEG) <= TOLERANCE_DEG and stiffness < 0
        print(f"shipped settings: θ* = {theta}, dM/dθ = {stiffness}: {'ok' if ok else 'FAILS'}")
        raise SystemExit(0 if ok else 1)
    base = Settings()
    result = calibrate(base)
    result["wall_s"] = time.perf_counter() - start
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["calibrated"]), f"θ* = {result['trim_pitch_deg']:.2f}°")
    print(f"wrote {args.out} ({result['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
