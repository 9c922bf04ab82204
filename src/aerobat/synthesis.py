"""Designing KS geometry with the solver: FDC ranges that assemble, and dimension fitting.

Above the linkage solver in the layer order (DESIGN.md §3): a design is data, and finding data
that works needs the solver.
"""

from __future__ import annotations

import itertools
import json

import numpy as np

from aerobat.design import Design
from aerobat.linkage import Linkage, LinkageError, build
from aerobat.units import mm_to_m


def revolves(lk: Linkage, fdc_m: np.ndarray, points: int = 180) -> bool:
    """Whether every loop assembles over a whole crank revolution on the design's branch."""
    try:
        lk.sweep(fdc_m, points=points)
    except LinkageError:
        return False
    return True


def corner_settings(design: Design) -> list[np.ndarray]:
    """All 3^m combinations of low/nominal/high FDC lengths (m)."""
    levels = [
        [mm_to_m(f.min_mm), mm_to_m(f.nominal_mm), mm_to_m(f.max_mm)] for f in design.fdcs.values()
    ]
    return [np.array(c) for c in itertools.product(*levels)]


def failing_corners(design: Design, system: str = "rigid", points: int = 180) -> list[np.ndarray]:
    """The low/nominal/high FDC corners at which the design does not revolve."""
    lk = build(design, system)
    return [c for c in corner_settings(design) if not revolves(lk, c, points)]


def feasible_fdc_bounds(
    design: Design,
    wanted_mm: dict[str, tuple[float, float]],
    system: str = "rigid",
    points: int = 180,
    tol_mm: float = 0.01,
    shrink: float = 0.95,
) -> dict[str, tuple[float, float]]:
    """The largest FDC ranges inside ``wanted_mm`` whose 3^m corners all revolve.

    First each FDC alone (others nominal) is bisected towards the wanted bound; then, while a
    low/nominal/high corner fails, the range of the FDC with the largest relative span among the
    failing corner's non-nominal entries is shrunk towards nominal by ``shrink``.

    Returns
    -------
    dict
        ``name -> (min_mm, max_mm)``.
    """
    lk = build(design, system)
    names = list(design.fdcs)
    nominal = np.array([design.fdcs[n].nominal_mm for n in names])
    bounds = {}
    for j, name in enumerate(names):
        lo_hi = []
        for want in wanted_mm[name]:
            good, bad = nominal[j], want
            trial = nominal.copy()
            trial[j] = want
            if revolves(lk, mm_to_m(trial), points):
                lo_hi.append(want)
                continue
            while abs(bad - good) > tol_mm:
                mid = 0.5 * (good + bad)
                trial[j] = mid
                if revolves(lk, mm_to_m(trial), points):
                    good = mid
                else:
                    bad = mid
            lo_hi.append(good)
        bounds[name] = (min(lo_hi), max(lo_hi))
    while True:
        levels = [[bounds[n][0], design.fdcs[n].nominal_mm, bounds[n][1]] for n in names]
        bad_corner = None
        for corner in itertools.product(*levels):
            if not revolves(lk, mm_to_m(np.array(corner)), points):
                bad_corner = np.array(corner)
                break
        if bad_corner is None:
            return bounds
        rel = np.abs(bad_corner - nominal) / nominal
        j = int(np.argmax(rel))
        lo, hi = bounds[names[j]]
        nom = nominal[j]
        if bad_corner[j] > nom:
            hi = nom + shrink * (hi - nom)
        else:
            lo = nom - shrink * (nom - lo)
        bounds[names[j]] = (lo, hi)


def dump_design_toml(raw: dict, header: str = "") -> str:
    """Write a TOML-shaped design dict (as :func:`aerobat.design.design_from_dict` takes) as TOML.

    Tables of tables become ``[a.b]`` sections, lists of tables ``[[a]]``; everything else is
    written inline. Floats are written with ``repr`` so a round trip is exact.
    """

    def inline(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float | np.floating | np.integer):
            return repr(float(v))
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {inline(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list | tuple):
            return "[" + ", ".join(inline(x) for x in v) + "]"
        raise TypeError(f"cannot write {v!r} as TOML")

    lines = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    for key, value in raw.items():
        if isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            for item in value:
                lines += ["", f"[[{key}]]"] + [f"{k} = {inline(x)}" for k, x in item.items()]
        elif isinstance(value, dict) and value and all(isinstance(x, dict) for x in value.values()):
            for sub, item in value.items():
                lines += ["", f"[{key}.{sub}]"]
                for k, x in item.items():
                    if isinstance(x, dict) and x and all(isinstance(y, list) for y in x.values()):
                        lines += [f"{k}.{pk} = {inline(pv)}" for pk, pv in x.items()]
                    else:
                        lines.append(f"{k} = {inline(x)}")
        elif isinstance(value, dict):
            lines += ["", f"[{key}]"] + [f"{k} = {inline(x)}" for k, x in value.items()]
        else:
            lines.append(f"{key} = {inline(value)}")
    return "\n".join(lines).lstrip("\n") + "\n"
