"""Fit the `mimic` KS design to ks7's wingbeat: a thin call of :func:`aerobat.synthesis.fit_design`.

The seed gives the topology of its 12-link / 17-joint kinetic sculpture (DESIGN.md §2 reading)
but not the dimensions: they are fitted so that, rods rigid, the shoulder angle and the
absolute radius angle over a crank revolution at nominal FDCs follow ks7's
(``tools/mimic_target.json``, made by ``aerobat design target --design ks7 --points 72``) after
the best crank shift, while every low/nominal/high FDC corner revolves with transmission ≥ 5°
and rod levers ≥ 3.16 mm, and the radius swings ≥ 100° (DESIGN.md §2). The free parameters are
the library's default for the template (:func:`aerobat.synthesis.default_free`: for mimic the
28 of docs/designs.md). This is ``aerobat design fit --template mimic --target
tools/mimic_target.json --min-radius-swing-deg 100``.

    .venv/bin/python tools/fit_mimic.py --out /tmp/mimic_fit.toml [--seed S] [--budget N]
    .venv/bin/python tools/fit_mimic.py --check [FILE.toml]   # the criteria (default: shipped)
    .venv/bin/python tools/fit_mimic.py --target              # tools/mimic_target.json from ks7

It never writes the shipped ``mimic.toml`` (the trim calibration rests on it): ``--out`` is
required and an existing file is kept unless ``--force``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one BLAS thread: bit-identical runs

import argparse
import json
import sys
from pathlib import Path

from aerobat import synthesis
from aerobat.design import load_design
from aerobat.io import check_output_path

TARGET = Path(__file__).resolve().parent / "mimic_target.json"
#: the seed's optimum l_ref (§IV-A) must lie inside the FDC bounds; the library reads it from
#: the design's [reference] table, given here while mimic.toml does not carry one
SEED_L_REF_MM = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
MIMIC = load_design("mimic")
CRITERIA = synthesis.Criteria(
    radius_swing_min_deg=100.0,  # DESIGN.md §2
    fdc_ref_mm=None if getattr(MIMIC, "reference", None) is not None else SEED_L_REF_MM,
)
BUDGET, STARTS = 1600, 8  # the run of docs/designs.md
PROVENANCE = "fitted by tools/fit_mimic.py to tools/mimic_target.json (ks7 shoulder/radius traces)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, help="where to write the fitted design")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    parser.add_argument("--check", nargs="?", const="mimic", metavar="FILE", help="only check")
    parser.add_argument("--target", action="store_true", help="regenerate the target from ks7")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", type=int, default=BUDGET)
    parser.add_argument("--starts", type=int, default=STARTS)
    args = parser.parse_args(argv)
    if args.target:
        synthesis.write_target(
            synthesis.wingbeat_target(load_design("ks7"), points=72), TARGET, overwrite=True
        )
    target = synthesis.load_target(TARGET)
    if args.check is not None:
        check = synthesis.check_fit(load_design(args.check), target, CRITERIA)
        print(json.dumps(check.numbers | {"ok": check.ok}, indent=1, ensure_ascii=False))
        return 0 if check.passes else 1
    if args.out is None:
        return 0 if args.target else parser.error("give --out FILE.toml (or --check, --target)")
    check_output_path(args.out, overwrite=args.force)
    result = synthesis.fit_design(
        MIMIC,
        target,
        seed=args.seed,
        budget=args.budget,
        starts=args.starts,
        criteria=CRITERIA,
        provenance=PROVENANCE,
    )
    print(json.dumps(result.summary(), indent=1, ensure_ascii=False))
    if not result.ok:
        print("no candidate meets every criterion; nothing written", file=sys.stderr)
        return 1
    synthesis.write_design(result, args.out, overwrite=args.force)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
