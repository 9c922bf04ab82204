"""Find the ks7 FDC bounds: the largest ranges inside the source's FDC_scale for which all 81
low/nominal/high corners assemble over a whole crank revolution on the reference branch.

    .venv/bin/python tools/ks7_fdc_bounds.py

prints the ranges rounded inwards to 0.001 mm; they are recorded in
src/aerobat/design/designs/ks7.toml beside the source's bounds (source_min_mm, source_max_mm).
"""

from __future__ import annotations

import math

from aerobat.design import load_design
from aerobat.synthesis import failing_corners, feasible_fdc_bounds


def main() -> None:
    design = load_design("ks7")
    wanted = {n: (f.source_min_mm, f.source_max_mm) for n, f in design.fdcs.items()}
    bounds = feasible_fdc_bounds(design, wanted)
    for name, (lo, hi) in bounds.items():
        lo_r, hi_r = math.ceil(lo * 1000) / 1000, math.floor(hi * 1000) / 1000
        src_lo, src_hi = wanted[name]
        print(f"{name}: min_mm = {lo_r:.3f}, max_mm = {hi_r:.3f}   (source {src_lo}–{src_hi})")
    print("failing corners with the shipped bounds:", len(failing_corners(design)))


if __name__ == "__main__":
    main()
