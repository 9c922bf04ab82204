"""Speed of mechanism synthesis (aerobat.synthesis.fit_design) as users meet it. A script, not a
test.

    .venv/bin/python benchmarks/bench_fit.py [--fit] [--runs N]

For the ``mimic`` template and ks7's wingbeat (tools/mimic_target.json), its 28 default free
parameters and the default grids (72 nominal crank samples, 81 FDC corners × 36), it prints,
best of ``--runs`` (default 3), one core:

- the fit's objective: ms per residual evaluation (warm-started Newton at 72 + 81 × 36
  configurations, margins, traces) and per analytic Jacobian (the sensitivities of every
  configuration), and what one Jacobian by forward differences would cost instead
  (29 evaluations);
- what the slow way would cost: one evaluation with every configuration swept by continuation
  (linkage.sweep) at 81 corners × 180 crank samples, as the brief's "too slow" objective;
- the solver check of one candidate (check_fit: 360 nominal samples, 81 corners × 360 rigid
  and × 180 ks samples);
- with ``--fit``: the whole default fit's wall time (``tools/fit_mimic.py``'s settings, seed 0),
  once.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path

import numpy as np

from aerobat import synthesis
from aerobat.design import load_design

ROOT = Path(__file__).resolve().parent.parent


def best_of(runs: int, fn, repeat: int = 1) -> float:
    """Smallest wall time of ``fn`` per call over ``runs`` rounds of ``repeat`` calls, s."""
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        out.append((time.perf_counter() - t0) / repeat)
    return min(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fit", action="store_true", help="also time a whole default fit")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    mimic = load_design("mimic")
    target = synthesis.load_target(ROOT / "tools" / "mimic_target.json")
    criteria = synthesis.Criteria(radius_swing_min_deg=100.0)
    params = synthesis.select_parameters(mimic)
    obj = synthesis._Objective(
        mimic, target, params, criteria, synthesis.FIT_POINTS, synthesis.FIT_CORNER_POINTS
    )
    rng = np.random.default_rng(0)
    x = obj.x0 + 1e-4 * rng.uniform(-1, 1, obj.x0.size)
    obj(x), obj.jacobian(x)  # compiled
    n_conf = synthesis.FIT_POINTS + obj.n_b * obj.n_m
    t_eval = best_of(args.runs, lambda: obj(x), 5)
    t_jac = best_of(args.runs, lambda: (setattr(obj, "last", None), obj.jacobian(x)), 2)
    print(f"objective: {len(params)} parameters, {n_conf} configurations per evaluation")
    print(f"  residuals          {1e3 * t_eval:8.1f} ms")
    print(
        f"  analytic Jacobian  {1e3 * t_jac:8.1f} ms  (forward differences: "
        f"{1e3 * t_eval * (len(params) + 1):.0f} ms)"
    )

    def continuation_evaluation():
        rigid = obj.rigid
        for fdc in synthesis.corner_settings(mimic):
            rigid.sweep(fdc, points=180)

    t_slow = best_of(1, continuation_evaluation)
    print(f"  continuation sweeps at 81 corners × 180 samples: {1e3 * t_slow:.0f} ms")
    t_check = best_of(1, lambda: synthesis.check_fit(mimic, target, criteria))
    print(f"solver check of one candidate: {t_check:.1f} s")
    if args.fit:
        t0 = time.perf_counter()
        result = synthesis.fit_design(mimic, target, criteria=criteria)
        wall = time.perf_counter() - t0
        n = result.check.numbers
        print(
            f"default fit: {wall:.0f} s wall ({result.evaluations} evaluations), shoulder "
            f"{n['shoulder_rms_deg']:.2f}°, radius {n['radius_rms_deg']:.2f}°, ok {result.ok}"
        )


if __name__ == "__main__":
    main()
