"""The step-size study behind the default dt (DESIGN.md §4): halve dt until the 1-s trajectory
changes by less than a tolerance.

    .venv/bin/python tools/dt_study.py [--t-end 1.0] [--design mimic] [--no-aero]

For each dt it prints the largest change, relative to the run's range, of the body position,
velocity, pitch and wing angles between dt and dt/2 over the whole run (samples every 1 ms).
The results are recorded in docs/performance.md. Steps above what the design's rods allow
(aerobat.steps: 1.39e-4 s for mimic) are refused by the kernel and skipped here.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from aerobat.design.settings import Settings
from aerobat.flight import simulate

KEYS = ("x_W", "v_W", "pitch", "theta_shoulder", "theta_elbow")


def change(a, b) -> float:
    worst = 0.0
    for key in KEYS:
        x, y = a[key], b[key]
        scale = max(np.ptp(y), 1e-12)
        worst = max(worst, float(np.max(np.abs(x - y)) / scale))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--design", default="mimic")
    parser.add_argument("--t-end", type=float, default=1.0)
    parser.add_argument("--pitch-deg", type=float, default=33.0)
    parser.add_argument("--no-aero", action="store_true")
    args = parser.parse_args()
    runs = {}
    for dt in (2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5):  # 1 ms is a whole number of steps
        settings = Settings().with_overrides(
            sim={
                "t_end_s": args.t_end,
                "dt_s": dt,
                "save_every": round(1e-3 / dt),
                "pitch_deg": args.pitch_deg,
            },
            aero={"enabled": not args.no_aero},
        )
        t0 = time.perf_counter()
        try:
            traj = simulate(args.design, settings)
        except ValueError as err:  # the rods' limit (aerobat.steps)
            print(f"dt {dt:.3e} s: refused: {err}")
            continue
        runs[dt] = traj
        print(f"dt {dt:.3e} s: {traj.status} {traj.reason} ({time.perf_counter() - t0:.1f} s)")
    dts = sorted(runs, reverse=True)
    for coarse, fine in itertools.pairwise(dts):
        a, b = runs[coarse], runs[fine]
        if not (a.ok and b.ok):
            continue
        print(f"dt {coarse:.3e} -> {fine:.3e}: largest relative change {change(a, b):.2e}")


if __name__ == "__main__":
    main()
