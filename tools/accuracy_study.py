"""The accuracy of the seed's gait at fixed RK4 steps, against the converged reference (issue 22).

    .venv/bin/python tools/accuracy_study.py [--t-end 4] [--steps 1.25e-4,1e-4,5e-5,2.5e-5]

For each case of :mod:`aerobat.accuracy` (open loop symmetric, side wind, closed loop) it
prints :func:`aerobat.accuracy.relative_error` of the flight at each step against the same
flight at ``aerobat.accuracy.REFERENCE_DT_S``; docs/performance.md records the table.
"""

from __future__ import annotations

import argparse
import time

from aerobat import accuracy

CASES = (("symmetric", False, False), ("general", False, True), ("closed", True, False))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--design", default="mimic")
    parser.add_argument("--t-end", type=float, default=accuracy.FLIGHT_T_END_S)
    parser.add_argument("--steps", default="1.25e-4,1e-4,5e-5,2.5e-5")
    parser.add_argument("--reference-dt", type=float, default=accuracy.REFERENCE_DT_S)
    args = parser.parse_args()
    steps = [float(s) for s in args.steps.split(",")]
    for name, closed, wind in CASES:
        settings = accuracy.seed_flight(
            args.design, closed_loop=closed, side_wind=wind, t_end_s=args.t_end
        )
        t0 = time.perf_counter()
        errors, _ = accuracy.step_study(
            args.design, settings, steps, reference_dt_s=args.reference_dt
        )
        print(f"{name} ({time.perf_counter() - t0:.0f} s):")
        for dt, e in errors.items():
            if isinstance(e, str):
                print(f"  dt {dt:.3e} s: {e}")
            else:
                parts = "  ".join(f"{k} {v:.2e}" for k, v in e.items() if k != "max")
                print(f"  dt {dt:.3e} s: max {e['max']:.2e}   {parts}")


if __name__ == "__main__":
    main()
