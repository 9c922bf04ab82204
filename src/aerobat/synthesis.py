"""Designing KS geometry with the solver: FDC ranges that assemble, margins, dimension fitting.

Above the linkage solver in the layer order (DESIGN.md §3): a design is data, and finding data
that works needs the solver.

Margins of an assembled linkage, evaluated on solver configurations q1:

- the *transmission angle* of a loop: at its closing joint J, the angle between the two links
  meeting there, each taken as the vector from that link's parent joint (in its chain from the
  ground) to J, folded to [0, π/2]. It is 0 at a lock or toggle point, where the loop cannot
  drive through;
- the *lever arm* of a rod from KS point P to massed point Q on a massed link pivoting at O:
  |OQ| sin γ, γ the angle between the rod direction Q − P and the arm Q − O. A rod of axial
  stiffness k holds the massed link with torsional stiffness K = k (|OQ| sin γ)² about O.
"""

from __future__ import annotations

import itertools
import json

import numpy as np

from aerobat.design import Design, tree_order
from aerobat.linkage import Linkage, LinkageError, build
from aerobat.sim import fdc_corners
from aerobat.units import mm_to_m


def revolves(lk: Linkage, fdc_m: np.ndarray, points: int = 180) -> bool:
    """Whether every loop assembles over a whole crank revolution on the design's branch."""
    try:
        lk.sweep(fdc_m, points=points)
    except LinkageError:
        return False
    return True


def corner_settings(design: Design) -> list[np.ndarray]:
    """All 3^m combinations of low/nominal/high FDC lengths (m): :func:`aerobat.sim.fdc_corners`,
    the corners the step rule and the flights' check sweep."""
    return fdc_corners(design)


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


def _point_paths(lk: Linkage, qs: np.ndarray) -> np.ndarray:
    """Positions (N, P, 2) m of every packed point over configurations qs (N, n_q)."""
    return np.array([lk.points(q)[0] for q in np.atleast_2d(qs)])


def _parent_joint(lk: Linkage, link: str) -> str:
    """The joint through which ``link`` hangs from the ground in ``lk``'s system."""
    return tree_order(lk.design, lk.system)[link][1]


def transmission_angles(lk: Linkage, qs: np.ndarray) -> np.ndarray:
    """Transmission angle (rad, in [0, π/2]) of every loop of ``lk`` at each configuration.

    Parameters
    ----------
    lk : Linkage
    qs : (N, n_q) array
        Assembled configurations q1, e.g. from :meth:`Linkage.sweep`.

    Returns
    -------
    (K, N) array
        In the order of ``lk.index.loops``: at each loop's closing joint J the angle between the
        vectors (parent joint → J) of the two links that meet at J, folded to [0, π/2].
    """
    p = _point_paths(lk, qs)
    out = np.empty((len(lk.index.loops), p.shape[0]))
    for k, joint in enumerate(lk.index.loop_joints):
        arms = []
        for link in lk.design.joints[joint]:
            parent = _parent_joint(lk, link)
            arms.append(p[:, lk.index.point(link, joint)] - p[:, lk.index.point(link, parent)])
        (ax, ay), (bx, by) = arms[0].T, arms[1].T
        out[k] = np.arctan2(np.abs(ax * by - ay * bx), np.abs(ax * bx + ay * by))
    return out


def rod_lever_arms(lk: Linkage, qs: np.ndarray) -> dict[str, np.ndarray]:
    """Lever arm |OQ| sin γ (m) of every rod of the design at each configuration.

    P is the rod's KS point, Q its massed point and O the pivot of its massed link (the joint the
    massed link hangs from); γ is the angle between Q − P and Q − O. ``lk`` must be the
    ``"rigid"`` system, where the massed links are assembled.

    Returns
    -------
    dict
        Rod name -> (N,) array, m.

    Raises
    ------
    ValueError
        For a rod without a rod link (zero rest length, as ks7's), whose direction is undefined.
    """
    if lk.system != "rigid":
        raise ValueError("rod lever arms need the 'rigid' system, where the massed links are")
    p = _point_paths(lk, qs)
    out = {}
    for rod in lk.design.rods:
        if rod.link is None:
            raise ValueError(
                f"design {lk.design.name}: rod {rod.name} has no rod link (zero rest length); "
                "its lever arm is undefined"
            )
        pivot = _parent_joint(lk, rod.massed_link)
        q = p[:, lk.index.point(rod.massed_link, rod.massed_point)]
        rod_dir = q - p[:, lk.index.point(rod.ks_link, rod.ks_point)]
        arm = q - p[:, lk.index.point(rod.massed_link, pivot)]
        cross = np.abs(rod_dir[:, 0] * arm[:, 1] - rod_dir[:, 1] * arm[:, 0])
        out[rod.name] = cross / np.hypot(rod_dir[:, 0], rod_dir[:, 1])
    return out


def rod_stiffness(lk: Linkage, qs: np.ndarray, k_rod_n_per_m: float) -> dict[str, np.ndarray]:
    """Torsional stiffness K = k (|OQ| sin γ)² (N·m/rad) of every rod about its massed link's
    pivot, for rods of axial stiffness ``k_rod_n_per_m`` (see :func:`rod_lever_arms`)."""
    return {n: k_rod_n_per_m * arm**2 for n, arm in rod_lever_arms(lk, qs).items()}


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
