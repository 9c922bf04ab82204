"""Designing KS geometry with the solver: FDC ranges that assemble, margins, and mechanism
synthesis (a design's dimensions fitted to a wingbeat: :func:`wingbeat_target`,
:func:`fit_design`, :func:`check_fit`; the commands ``aerobat design target`` and
``aerobat design fit``).

Above the linkage solver in the layer order (DESIGN.md §3): a design is data, and finding data
that works needs the solver. The wingbeats are compared by :mod:`aerobat.analysis` (same layer,
imported: it knows nothing of this module).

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

import copy
import fnmatch
import itertools
import json
import math
import os
import textwrap
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aerobat.analysis import (
    Wingbeat,
    compare_wingbeats,
    elbow_joint,
    shoulder_joint,
    sweep_wing,
    wing_linkages,
    wingbeat_errors,
)
from aerobat.design import Design, DesignError, design_from_dict, tree_order
from aerobat.design.schema import MAX_SIZE_MM, NESTED_TOO_DEEP
from aerobat.io import atomic_output
from aerobat.linkage import (
    CONTINUATION_STEP_RAD,
    STATUS_OK,
    Linkage,
    LinkageError,
    PackedLinkage,
    assemble_many,
    build,
    continue_to,
    pack,
    point_positions,
    sensitivities,
    vector_pairs,
    wrap_angle,
)
from aerobat.linkage import sweep as sweep_kernel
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
    return point_positions(lk.packed, qs)


def _parent_joint(lk: Linkage, link: str) -> str:
    """The joint through which ``link`` hangs from the ground in ``lk``'s system."""
    return tree_order(lk.design, lk.system)[link][1]


def loop_arm_points(lk: Linkage) -> np.ndarray:
    """Packed point indices (K, 4) of each loop's two arms at its closing joint J, in the order
    of ``lk.index.loops``: [J on link A, A's parent joint, J on link B, B's parent joint]."""
    rows = []
    for joint in lk.index.loop_joints:
        row = []
        for link in lk.design.joints[joint]:
            row += [lk.index.point(link, joint), lk.index.point(link, _parent_joint(lk, link))]
        rows.append(row)
    return np.array(rows, dtype=np.int64).reshape(-1, 4)


def signed_transmission(p: np.ndarray, arms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sin and cos of the angle from arm A to arm B of every loop (see :func:`loop_arm_points`).

    Parameters
    ----------
    p : (..., P, 2) array
        Point positions, m.
    arms : (K, 4) int array

    Returns
    -------
    sin, cos : (..., K) arrays
        Of the signed angle from (J − parent) of link A to that of link B. The sign of the sine
        is the loop's assembly branch (it changes only through a lock or toggle, where the arms
        are collinear); the transmission angle is atan2(|sin|, |cos|).
    """
    u = p[..., arms[:, 0], :] - p[..., arms[:, 1], :]
    v = p[..., arms[:, 2], :] - p[..., arms[:, 3], :]
    norm = np.hypot(u[..., 0], u[..., 1]) * np.hypot(v[..., 0], v[..., 1])
    cross = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    dot = u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]
    return cross / norm, dot / norm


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
    sin, cos = signed_transmission(_point_paths(lk, qs), loop_arm_points(lk))
    return np.arctan2(np.abs(sin), np.abs(cos)).T


def rod_lever_points(lk: Linkage, rods: list[str] | None = None) -> np.ndarray:
    """Packed point indices (R, 3) [P, Q, O] of rods (default: all, in design order): the KS
    point P, the massed point Q and the pivot O of the massed link (see
    :func:`rod_lever_arms`). ``lk`` must be the ``"rigid"`` system.

    Raises
    ------
    ValueError
        For a rod without a rod link (zero rest length, as ks7's), whose direction is undefined.
    """
    if lk.system != "rigid":
        raise ValueError("rod lever arms need the 'rigid' system, where the massed links are")
    rows = []
    for rod in lk.design.rods:
        if rods is not None and rod.name not in rods:
            continue
        if rod.link is None:
            raise ValueError(
                f"design {lk.design.name}: rod {rod.name} has no rod link (zero rest length); "
                "its lever arm is undefined"
            )
        pivot = _parent_joint(lk, rod.massed_link)
        rows.append(
            [
                lk.index.point(rod.ks_link, rod.ks_point),
                lk.index.point(rod.massed_link, rod.massed_point),
                lk.index.point(rod.massed_link, pivot),
            ]
        )
    return np.array(rows, dtype=np.int64).reshape(-1, 3)


def lever_arms(p: np.ndarray, rod_points: np.ndarray) -> np.ndarray:
    """Lever arms |OQ| sin γ (..., R) m from point positions p (..., P, 2) and
    :func:`rod_lever_points`."""
    rod_dir = p[..., rod_points[:, 1], :] - p[..., rod_points[:, 0], :]
    arm = p[..., rod_points[:, 1], :] - p[..., rod_points[:, 2], :]
    cross = np.abs(rod_dir[..., 0] * arm[..., 1] - rod_dir[..., 1] * arm[..., 0])
    return cross / np.hypot(rod_dir[..., 0], rod_dir[..., 1])


def rod_lever_arms(
    lk: Linkage, qs: np.ndarray, rods: list[str] | None = None
) -> dict[str, np.ndarray]:
    """Lever arm |OQ| sin γ (m) of every rod of the design (or of ``rods``) at each
    configuration.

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
    points = rod_lever_points(lk, rods)
    names = [r.name for r in lk.design.rods if rods is None or r.name in rods]
    arms = lever_arms(_point_paths(lk, qs), points)
    return {name: arms[:, k] for k, name in enumerate(names)}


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


# =============================================================================================
# Mechanism synthesis: fitting a design's dimensions to a wingbeat (issue 18 item 5)
#
#   wingbeat_target(design)            the shoulder and absolute radius angle of a design over
#       -> Target                      a crank revolution at nominal FDCs (a JSON file)
#   fit_design(template, target, ...)  the template's free dimensions fitted so its wingbeat
#       -> FitResult                   follows the target while every corner revolves
#   check_fit(design, target)          the criteria, measured with the solver
#       -> FitCheck
#
# The traces are compared by analysis.compare_wingbeats (its errors: analysis.wingbeat_errors),
# the assembly is the solver's (aerobat.linkage), the margins are the ones above.

#: ``format`` of a wingbeat target file and the version this aerobat reads and writes
TARGET_FORMAT = "aerobat.wingbeat_target"
TARGET_FORMAT_VERSION = 1
#: fewest samples a target may have (a crank step of 30°)
MIN_TARGET_POINTS = 12
#: samples of a target made by :func:`wingbeat_target` (1° steps, as ``linkage sweep``)
TARGET_POINTS = 360


class FitInputError(ValueError):
    """A fit or target input that cannot be used: names the value and the way out."""


@dataclass(frozen=True)
class Target:
    """A wingbeat to fit a design to: shoulder and elbow angle over one crank revolution.

    Attributes
    ----------
    design : str
        The design it was taken from.
    crank0_deg : float
        Input crank angle of the first sample, degrees (the samples are evenly spaced).
    shoulder_deg, elbow_deg : (N,) arrays
        Shoulder angle θ_s and elbow angle θ_e (radius relative to humerus), degrees,
        continuous; the absolute radius angle is θ_r = θ_s + θ_e.
    fdc_mm : dict
        The FDC lengths it was taken at, mm.
    system : str
        The linkage system (``"rigid"``: rods rigid, the pose the KS imposes on the wing).
    made_by : str
        How it was made (a command line).
    """

    design: str
    crank0_deg: float
    shoulder_deg: np.ndarray
    elbow_deg: np.ndarray
    fdc_mm: dict[str, float] = field(default_factory=dict)
    system: str = "rigid"
    made_by: str = ""

    @property
    def n(self) -> int:
        """Number of samples N."""
        return self.shoulder_deg.shape[0]

    @property
    def crank_deg(self) -> np.ndarray:
        """Crank angle of each sample from the first, degrees: 360° i / N."""
        return np.arange(self.n) * (360.0 / self.n)

    @property
    def radius_deg(self) -> np.ndarray:
        """Absolute radius angle θ_r = θ_s + θ_e (N,), degrees."""
        return self.shoulder_deg + self.elbow_deg

    @property
    def radius_swing_deg(self) -> float:
        """Peak to peak of θ_r, degrees."""
        return float(np.ptp(self.radius_deg))

    def wingbeat(self, points: int | None = None) -> Wingbeat:
        """The target as an :class:`aerobat.analysis.Wingbeat` of ``points`` samples (default N),
        read between its samples by trigonometric interpolation (the traces are periodic).

        Parameters
        ----------
        points : int, optional
            Samples over the revolution, from the target's first crank angle.
        """
        m = self.n if points is None else int(points)
        shoulder = _resample(self.shoulder_deg, m)
        elbow = _resample(self.elbow_deg, m)
        crank = np.radians(self.crank0_deg) + np.arange(m) * (2.0 * math.pi / m)
        return Wingbeat(self.design, crank, np.radians(shoulder), np.radians(elbow))

    def to_json(self) -> dict:
        """The JSON-ready target file (see :func:`load_target` for the format)."""
        return {
            "format": TARGET_FORMAT,
            "format_version": TARGET_FORMAT_VERSION,
            "what": (
                f"{self.design} shoulder and elbow angles ({self.system} system: rods rigid) over "
                "one crank revolution at the FDC lengths fdc_mm; radius = shoulder + elbow"
            ),
            "design": self.design,
            "made_by": self.made_by,
            "system": self.system,
            "fdc_mm": {k: float(v) for k, v in self.fdc_mm.items()},
            "points": self.n,
            "crank0_deg": float(self.crank0_deg),
            "crank_deg": [float(v) for v in self.crank_deg],
            "shoulder_deg": [float(v) for v in self.shoulder_deg],
            "elbow_deg": [float(v) for v in self.elbow_deg],
            "radius_swing_deg": self.radius_swing_deg,
        }


def _resample(trace: np.ndarray, m: int) -> np.ndarray:
    """A periodic trace (N,) sampled evenly, at m even samples of the same revolution (the
    trigonometric interpolation: its Fourier series, truncated when m < N)."""
    n = trace.shape[0]
    if m == n:
        return np.array(trace, dtype=float)
    coeffs = np.fft.rfft(trace)
    out = np.zeros(m // 2 + 1, dtype=complex)
    k = min(coeffs.shape[0], out.shape[0])
    out[:k] = coeffs[:k]
    if n % 2 == 0 and m > n:
        out[n // 2] *= 0.5  # N's Nyquist term stands for +N/2 and −N/2: split it
    if m % 2 == 0 and m < n:
        out[m // 2] = 2.0 * out[m // 2].real  # m's Nyquist term: both halves, real
    return np.fft.irfft(out, n=m) * (m / n)


def wingbeat_target(
    design: Design, points: int = TARGET_POINTS, fdc_mm: dict[str, float] | None = None
) -> Target:
    """The wingbeat of a design as a fit target: shoulder and elbow over a crank revolution.

    The ``"rigid"`` system (rods rigid: the pose the KS imposes on the wing) is swept from the
    design's reference crank angle (``[assembly] crank_deg``) at ``points`` evenly spaced
    samples (:func:`aerobat.analysis.sweep_wing`).

    Parameters
    ----------
    design : Design
    points : int
        Samples N per revolution (≥ MIN_TARGET_POINTS).
    fdc_mm : dict, optional
        FDC lengths, mm (default nominal; bounds checked).

    Raises
    ------
    FitInputError
        For fewer than MIN_TARGET_POINTS samples.
    LinkageError
        When the design does not revolve at these FDCs, or an FDC is unknown or out of bounds.
    """
    if points < MIN_TARGET_POINTS:
        raise FitInputError(
            f"--points {points}: a target needs at least {MIN_TARGET_POINTS} samples per revolution"
        )
    wl = wing_linkages(design)
    fdc_m = wl.fdc_vector(fdc_mm or {})
    sw = sweep_wing(wl, fdc_m, points=points, crank0_rad=wl.rigid.crank_ref)
    return Target(
        design=design.name,
        crank0_deg=float(design.assembly.crank_deg),
        shoulder_deg=np.degrees(sw.shoulder),
        elbow_deg=np.degrees(sw.elbow),
        fdc_mm={n: float(v) * 1000.0 for n, v in zip(wl.index.fdcs, fdc_m, strict=True)},
        system="rigid",
        made_by=f"aerobat design target --design {design.name} --points {points}",
    )


#: a target's angles lie within ± this (ten turns), deg: 1e308 overflowed the fit's residuals
MAX_TARGET_ANGLE_DEG = 3600.0


def target_from_json(raw, where: str = "<target>") -> Target:
    """Validate a target file's content (see :func:`load_target`). Raises FitInputError."""

    def fail(key: str, why: str):
        raise FitInputError(f"{where}: {key}: {why}; make the file with `aerobat design target`")

    if not isinstance(raw, dict):
        fail("<top>", f"a JSON object is needed, not {type(raw).__name__}")
    if raw.get("format") != TARGET_FORMAT:
        fail("format", f"{raw.get('format')!r} is not {TARGET_FORMAT!r} (not a wingbeat target)")
    if raw.get("format_version") != TARGET_FORMAT_VERSION:
        fail(
            "format_version",
            f"{raw.get('format_version')!r}: this aerobat reads version {TARGET_FORMAT_VERSION}",
        )
    points = raw.get("points")
    if not isinstance(points, int) or isinstance(points, bool) or points < MIN_TARGET_POINTS:
        fail("points", f"{points!r} is not a whole number ≥ {MIN_TARGET_POINTS}")
    arrays = {}
    for key in ("crank_deg", "shoulder_deg", "elbow_deg"):
        value = raw.get(key)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            fail(key, "not a list of numbers")
        if arr.ndim != 1 or arr.shape[0] != points:
            got = arr.shape[0] if arr.ndim == 1 else f"shape {arr.shape}"
            fail(key, f"{got} values for points = {points}")
        if not np.all(np.isfinite(arr)):
            fail(key, "holds a value that is not finite")
        if np.max(np.abs(arr), initial=0.0) > MAX_TARGET_ANGLE_DEG:
            fail(
                key,
                f"holds {np.max(np.abs(arr)):.3g}°, beyond ±{MAX_TARGET_ANGLE_DEG:g}° (ten turns: "
                "a wingbeat's angles, continuous, stay within a turn or two)",
            )
        arrays[key] = arr
    if not np.allclose(arrays["crank_deg"], np.arange(points) * (360.0 / points), atol=1e-6):
        fail("crank_deg", f"not evenly spaced from 0° in steps of 360°/{points}")
    crank0 = raw.get("crank0_deg", 0.0)
    if (
        not isinstance(crank0, int | float)
        or not math.isfinite(crank0)
        or abs(crank0) > MAX_TARGET_ANGLE_DEG
    ):
        fail("crank0_deg", f"{crank0!r} is not a number within ±{MAX_TARGET_ANGLE_DEG:g}°")
    fdc = raw.get("fdc_mm", {})
    if not isinstance(fdc, dict) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) and 0 < v <= MAX_SIZE_MM
        for v in fdc.values()
    ):
        fail("fdc_mm", f"not a table of lengths in mm (each > 0 and ≤ {MAX_SIZE_MM:g})")
    design = raw.get("design")
    if not isinstance(design, str) or not design:
        fail("design", f"{design!r} is not a design name")
    return Target(
        design=design,
        crank0_deg=float(crank0),
        shoulder_deg=arrays["shoulder_deg"],
        elbow_deg=arrays["elbow_deg"],
        fdc_mm={str(k): float(v) for k, v in fdc.items()},
        system=str(raw.get("system", "rigid")),
        made_by=str(raw.get("made_by", "")),
    )


def load_target(path: str | os.PathLike) -> Target:
    """Read a wingbeat target file.

    Format (JSON, as :func:`wingbeat_target` and ``aerobat design target`` write it)::

        format          "aerobat.wingbeat_target"
        format_version  1
        design          name of the design the wingbeat comes from
        made_by         the command that made it
        system          "rigid" (rods rigid)
        fdc_mm          {FDC: mm}, the FDC lengths of the wingbeat
        points          N, samples per crank revolution (≥ 12)
        crank0_deg      input crank angle of the first sample, deg
        crank_deg       [N] crank angle from the first sample, deg: 360 i / N
        shoulder_deg    [N] shoulder angle θ_s, deg, continuous
        elbow_deg       [N] elbow angle θ_e (radius relative to humerus), deg, continuous
        radius_swing_deg  peak to peak of θ_s + θ_e, deg (informative)

    Raises
    ------
    FitInputError
        For a file that cannot be read, is not JSON, or not a target of this format.
    """
    path = Path(path)
    if not path.is_file():  # a folder or FIFO would fail, or block, when read
        what = "does not exist" if not path.exists() else "is not a regular file"
        raise FitInputError(
            f"{path}: the target file {what}; give a file from `aerobat design target`"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise FitInputError(f"{path}: cannot read the target file: {err}") from None
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as err:
        raise FitInputError(
            f"{path}: not JSON ({err}); make the file with `aerobat design target`"
        ) from None
    except RecursionError:
        raise FitInputError(f"{path}: {NESTED_TOO_DEEP}") from None
    return target_from_json(raw, where=str(path))


def write_target(target: Target, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write a target file atomically (:func:`aerobat.io.atomic_output`); returns the path.

    Raises
    ------
    OutputExistsError
        When ``path`` exists and ``overwrite`` is False.
    """
    text = json.dumps(target.to_json(), indent=1) + "\n"
    with atomic_output(path, overwrite=overwrite) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


# ---------------------------------------------------------------------------------------------
# Free parameters


@dataclass(frozen=True)
class FitParameter:
    """A number of a design the fit may change.

    Names (the TOML keys they change)::

        lengths.NAME              [lengths.NAME] value_mm                         mm
        fdcs.NAME                 [fdcs.NAME] nominal_mm; min_mm and max_mm keep  mm
                                  their ratios to it
        stationary.J.y_mm         [stationary.J] y_mm                             mm
        stationary.J.z_mm         [stationary.J] z_mm                             mm
        cranks.K.phase_deg        [[cranks]] K's phase_deg (K ≥ 1; the input      deg
                                  crank's is 0)
        links.L.P.LENGTH          the direction_deg of segment LENGTH of point P  deg
                                  on link L (links.L.P.LENGTH.I when LENGTH
                                  appears twice in P)

    Attributes
    ----------
    name : str
    unit : str
        ``"mm"`` or ``"deg"``.
    value : float
        The template's value.
    lower, upper : float
        The range the fit searches (:data:`FIT_RANGE`).
    """

    name: str
    unit: str
    value: float
    lower: float
    upper: float


#: how far the fit may move each kind of number from the template's value (the search box):
#: lengths by the larger of a fraction of their value and a distance (positive lengths stay
#: above 10 % of their value: a bar does not pass through zero length), FDC nominals by a
#: fraction, stationary joints and angles by a distance
FIT_RANGE = {
    "length_fraction": 0.5,
    "length_mm": 5.0,
    "length_floor_fraction": 0.1,
    "fdc_fraction": 0.3,
    "stationary_mm": 10.0,
    "phase_deg": 180.0,
    "direction_deg": 180.0,
}


def _length_range(v: float) -> tuple[float, float]:
    r = max(FIT_RANGE["length_fraction"] * abs(v), FIT_RANGE["length_mm"])
    lower = v - r
    if v > 0.0:
        lower = max(lower, FIT_RANGE["length_floor_fraction"] * v)
    return lower, v + r


def fit_parameters(design: Design) -> list[FitParameter]:
    """Every number of a design that :func:`fit_design` can free (see :class:`FitParameter`)."""
    out = []
    for name, ln in design.lengths.items():
        out.append(FitParameter(f"lengths.{name}", "mm", ln.value_mm, *_length_range(ln.value_mm)))
    for name, f in design.fdcs.items():
        frac = FIT_RANGE["fdc_fraction"]
        out.append(
            FitParameter(
                f"fdcs.{name}",
                "mm",
                f.nominal_mm,
                (1 - frac) * f.nominal_mm,
                (1 + frac) * f.nominal_mm,
            )
        )
    for name, st in design.stationary.items():
        r = FIT_RANGE["stationary_mm"]
        for key in ("y_mm", "z_mm"):
            v = getattr(st, key)
            out.append(FitParameter(f"stationary.{name}.{key}", "mm", v, v - r, v + r))
    for k, c in enumerate(design.cranks):
        if k >= 1:
            r = FIT_RANGE["phase_deg"]
            out.append(
                FitParameter(
                    f"cranks.{k}.phase_deg", "deg", c.phase_deg, c.phase_deg - r, c.phase_deg + r
                )
            )
    for lname, link in design.links.items():
        for pname, segments in link.points.items():
            for i, (length, phi) in enumerate(segments):
                name = f"links.{lname}.{pname}.{length}"
                if sum(1 for s in segments if s[0] == length) > 1:
                    name += f".{i}"
                r = FIT_RANGE["direction_deg"]
                out.append(FitParameter(name, "deg", phi, phi - r, phi + r))
    return out


def _bone_points(design: Design) -> dict[str, str]:
    """The wing's bones: link -> the point that sets its axis (the elbow on the humerus, the
    tip on the radius)."""
    return {design.wing.humerus: elbow_joint(design), design.wing.radius: design.wing.tip}


def default_free(design: Design) -> list[str]:
    """The free parameters of a fit when none are named: the mechanism, not the wing or drive.

    Free: every length, FDC nominal, stationary joint and the phase of every crank after the
    input, and the direction of every single-segment point of a link with three or more points
    but one (a link's shape: one direction per link is its own angle), except

    - the wing's bones: the segments that place the elbow on the humerus and the tip on the
      radius, and their directions (they define the shoulder and radius angles);
    - the shoulder joint (where the humerus meets the body) and the input crank's joint (the
      motor axis);
    - the lengths of the crank links (the drive's throw).

    For ``mimic`` these are the 28 numbers the reconstruction fitted (docs/designs.md).
    """
    bones = _bone_points(design)
    fixed_lengths = set()
    for link, point in bones.items():
        fixed_lengths |= {seg[0] for seg in design.links[link].points[point]}
    crank_links = {c.link for c in design.cranks}
    for link in crank_links:
        for segments in design.links[link].points.values():
            fixed_lengths |= {seg[0] for seg in segments}
    fixed_joints = {shoulder_joint(design), design.cranks[0].joint}
    out = [f"lengths.{n}" for n in design.lengths if n not in fixed_lengths]
    out += [f"fdcs.{n}" for n in design.fdcs if n not in fixed_lengths]
    for name in design.stationary:
        if name not in fixed_joints:
            out += [f"stationary.{name}.y_mm", f"stationary.{name}.z_mm"]
    out += [f"cranks.{k}.phase_deg" for k in range(1, len(design.cranks))]
    for lname, link in design.links.items():
        if len(link.points) < 3 or lname in crank_links:
            continue
        axis = bones.get(lname)
        if axis is None:  # the first point with segments sets the link's axis
            axis = next((p for p, segs in link.points.items() if segs), None)
        for pname, segments in link.points.items():
            if pname == axis or len(segments) != 1:
                continue
            out.append(f"links.{lname}.{pname}.{segments[0][0]}")
    return out


def select_parameters(design: Design, patterns: list[str] | None = None) -> list[FitParameter]:
    """The free parameters named by ``patterns`` (default :func:`default_free`).

    A pattern names a parameter (``lengths.l2``), a group by its prefix (``stationary.j4``:
    both coordinates; ``links.L3``: every direction on L3) or a shell glob (``lengths.*``).

    Raises
    ------
    FitInputError
        For a pattern that matches nothing (naming it and the kinds of names there are).
    """
    every = fit_parameters(design)
    names = [p.name for p in every]
    if patterns is None:
        wanted = set(default_free(design))
    else:
        wanted = set()
        for pattern in patterns:
            hit = [
                n for n in names if fnmatch.fnmatchcase(n, pattern) or n.startswith(pattern + ".")
            ]
            if not hit:
                sample = ", ".join(names[:6])
                raise FitInputError(
                    f"--free {pattern!r}: no such parameter of design {design.name}; names are "
                    "lengths.NAME, fdcs.NAME, stationary.JOINT[.y_mm|.z_mm], cranks.K.phase_deg "
                    f"(K ≥ 1), links.LINK.POINT.LENGTH, or globs of them (e.g. {sample})"
                )
            wanted |= set(hit)
    out = [p for p in every if p.name in wanted]
    if not out:
        raise FitInputError(
            f"design {design.name}: no free parameter to fit; name some with --free"
        )
    return out


def _set_parameter(raw: dict, p: FitParameter, value: float) -> None:
    """Write a parameter's value into a TOML-shaped design dict (in place)."""
    kind, *rest = p.name.split(".")
    if kind == "lengths":
        raw["lengths"][rest[0]]["value_mm"] = value
    elif kind == "fdcs":
        f = raw["fdcs"][rest[0]]
        scale = value / f["nominal_mm"]
        f["nominal_mm"] = value
        f["min_mm"] *= scale
        f["max_mm"] *= scale
    elif kind == "stationary":
        raw["stationary"][rest[0]][rest[1]] = value
    elif kind == "cranks":
        raw["cranks"][int(rest[0])]["phase_deg"] = value
    elif kind == "links":
        segments = raw["links"][rest[0]]["points"][rest[1]]
        index = int(rest[3]) if len(rest) > 3 else [s[0] for s in segments].index(rest[2])
        segments[index] = (segments[index][0], value)
    else:  # select_parameters makes only the kinds above
        raise AssertionError(p.name)


def _raw(design: Design) -> dict:
    """A design as a TOML-shaped dict (no None values, which TOML cannot hold)."""
    raw = design.model_dump(exclude_none=True)
    for link in raw["links"].values():
        link["points"] = {k: [tuple(s) for s in v] for k, v in link["points"].items()}
    return raw


# ---------------------------------------------------------------------------------------------
# Criteria


#: a rod's reference axial stiffness and the torsional stiffness it must give its massed link
#: (docs/designs.md, "Rods"): K = k (r sin γ)² ≥ 3 N·m/rad at k = 3e5 N/m, so r sin γ ≥ 3.16 mm
K_ROD_REFERENCE_N_PER_M = 3.0e5
ROD_STIFFNESS_MIN_NM_PER_RAD = 3.0
LEVER_MIN_MM = 1000.0 * math.sqrt(ROD_STIFFNESS_MIN_NM_PER_RAD / K_ROD_REFERENCE_N_PER_M)


@dataclass(frozen=True)
class Criteria:
    """What a fitted design must meet (besides following the target as closely as it can).

    Attributes
    ----------
    transmission_min_deg : float
        Smallest transmission angle of every loop (rods included) at every low/nominal/high
        FDC corner over the revolution, deg (5°: docs/designs.md).
    lever_min_mm : float
        Smallest lever arm r sin γ of every rod with a rod link, mm (:data:`LEVER_MIN_MM`).
        Zero-length rods (bushings, as ks7's) act in both directions and have none.
    radius_swing_min_deg : float or None
        Smallest peak to peak of the absolute radius angle at nominal, deg (None: no bound;
        the mimic reconstruction asks 100°, DESIGN.md §2).
    fdc_ref_mm : dict or None
        FDC lengths (mm) that must lie inside the design's FDC bounds (None: the design's
        reference table's ``fdc_ref_mm``, if it has one).
    """

    transmission_min_deg: float = 5.0
    lever_min_mm: float = LEVER_MIN_MM
    radius_swing_min_deg: float | None = None
    fdc_ref_mm: dict[str, float] | None = None

    def reference_fdc_mm(self, design: Design) -> dict[str, float]:
        """The FDC lengths that must lie inside the bounds of ``design``, mm (may be empty).

        Raises
        ------
        FitInputError
            For a name that is not one of the design's FDCs.
        """
        ref = _reference_fdc_mm(design) if self.fdc_ref_mm is None else dict(self.fdc_ref_mm)
        unknown = sorted(set(ref) - set(design.fdcs))
        if unknown:
            raise FitInputError(
                f"reference FDC lengths {unknown} are not FDCs of design {design.name} "
                f"({', '.join(design.fdcs)})"
            )
        return {k: float(v) for k, v in ref.items()}


def _reference_fdc_mm(design: Design) -> dict[str, float]:
    """The design's reference FDC lengths (its ``[reference]`` table's fdc_ref_mm), mm, or {}."""
    reference = getattr(design, "reference", None)
    fdc_ref = getattr(reference, "fdc_ref_mm", None) or {}
    return {str(k): float(v) for k, v in dict(fdc_ref).items()}


@dataclass(frozen=True)
class FitCheck:
    """The criteria of a design against a target, measured with the solver (:func:`check_fit`).

    Attributes
    ----------
    design : str
    numbers : dict
        JSON-ready measurements: ``shoulder_rms_deg``, ``radius_rms_deg`` (after the best
        crank shift, :func:`aerobat.analysis.compare_wingbeats` refined), ``shift_deg``,
        ``radius_swing_deg``, ``points``, ``corners_total``, ``corners_ok``,
        ``failed_corners`` (list of ``fdc_mm``, ``system``, ``error``),
        ``min_transmission_deg`` and ``min_transmission_at`` (loop, fdc_mm, crank_deg),
        ``min_rod_lever_mm`` (rod -> lever_mm, fdc_mm, crank_deg; rods with a rod link),
        ``reference_inside_bounds`` (None without a reference).
    ok : dict
        Criterion -> met: ``corners_revolve``, ``transmission``, ``rod_levers`` (where rods
        have a rod link), ``reference_inside_bounds`` (where there is a reference),
        ``radius_swing`` (where one is asked); :meth:`describe` says each in words.
    criteria : Criteria
    """

    design: str
    numbers: dict
    ok: dict
    criteria: Criteria = field(default_factory=lambda: Criteria())

    def describe(self, key: str) -> str:
        """A criterion of :attr:`ok` in words, with its threshold."""
        c = self.criteria
        return {
            "corners_revolve": "every low/nominal/high FDC corner revolves (both systems)",
            "transmission": f"transmission angles ≥ {c.transmission_min_deg:g}°",
            "rod_levers": f"rod levers ≥ {c.lever_min_mm:.3g} mm",
            "reference_inside_bounds": "the reference FDC lengths inside the bounds",
            "radius_swing": f"radius swing ≥ {c.radius_swing_min_deg or 0:g}°",
        }[key]

    @property
    def passes(self) -> bool:
        """Whether every criterion is met."""
        return all(self.ok.values())

    @property
    def rms_deg(self) -> float:
        """The combined RMS error, hypot(shoulder, radius), degrees."""
        return math.hypot(self.numbers["shoulder_rms_deg"], self.numbers["radius_rms_deg"])


#: samples per revolution of the solver check: the nominal wingbeat, each corner's sweep
CHECK_POINTS = 360
CHECK_CORNER_POINTS = 360
#: samples of the check that the massless KS ("ks" system) revolves at each corner
CHECK_KS_POINTS = 180


def check_fit(
    design: Design,
    target: Target,
    criteria: Criteria = Criteria(),
    points: int = CHECK_POINTS,
    corner_points: int = CHECK_CORNER_POINTS,
) -> FitCheck:
    """Measure a design against a target and the fit criteria with the solver.

    The nominal wingbeat (:func:`aerobat.analysis.sweep_wing`, ``points`` samples from crank 0)
    is compared with the target (interpolated to ``points``) by
    :func:`aerobat.analysis.compare_wingbeats` with the shift refined. At every one of the 3^m
    low/nominal/high FDC corners both systems must revolve on the design's branch
    (:meth:`aerobat.linkage.Linkage.sweep`, continuation); the rigid sweep
    (``corner_points``) gives the transmission angles (:func:`transmission_angles`) and rod
    levers (:func:`rod_lever_arms`). The design's reference FDC lengths, if it has them, must
    lie inside its bounds.

    Raises
    ------
    LinkageError
        When the design does not assemble or revolve at nominal.
    """
    wl = wing_linkages(design)
    sw = sweep_wing(wl, points=points)
    cmp = compare_wingbeats(sw, target.wingbeat(points), refine=True)
    n = {k: cmp[k] for k in ("shoulder_rms_deg", "radius_rms_deg", "shift_deg", "radius_swing_deg")}
    n["target_radius_swing_deg"] = cmp["reference_radius_swing_deg"]
    n["points"] = points
    rods = [r.name for r in design.rods if r.link is not None]
    failed = []
    worst_mu = {"deg": math.inf}
    worst_lever = {r: {"lever_mm": math.inf} for r in rods}
    corners = corner_settings(design)
    for fdc in corners:
        where = {name: float(v) * 1000.0 for name, v in zip(design.fdcs, fdc, strict=True)}
        try:
            crank, qs = wl.rigid.sweep(fdc, points=corner_points, crank0_rad=0.0)
        except LinkageError as err:
            failed.append({"fdc_mm": where, "system": "rigid", "error": str(err)})
            continue
        try:
            wl.ks.sweep(fdc, points=CHECK_KS_POINTS, crank0_rad=0.0)
        except LinkageError as err:
            failed.append({"fdc_mm": where, "system": "ks", "error": str(err)})
            continue
        mu = np.degrees(transmission_angles(wl.rigid, qs))
        k, i = np.unravel_index(np.argmin(mu), mu.shape)
        if mu[k, i] < worst_mu["deg"]:
            worst_mu = {
                "deg": float(mu[k, i]),
                "loop": wl.rigid.index.loops[k],
                "fdc_mm": where,
                "crank_deg": float(np.degrees(crank[i])),
            }
        for rod, lever in rod_lever_arms(wl.rigid, qs, rods).items():
            i = int(np.argmin(lever))
            if 1000.0 * lever[i] < worst_lever[rod]["lever_mm"]:
                worst_lever[rod] = {
                    "lever_mm": float(1000.0 * lever[i]),
                    "fdc_mm": where,
                    "crank_deg": float(np.degrees(crank[i])),
                }
    n["corners_total"] = len(corners)
    n["corners_ok"] = len(corners) - len(failed)
    n["failed_corners"] = failed
    n["min_transmission_deg"] = worst_mu["deg"] if math.isfinite(worst_mu["deg"]) else None
    n["min_transmission_at"] = {k: v for k, v in worst_mu.items() if k != "deg"}
    n["min_rod_lever_mm"] = {
        r: (v if math.isfinite(v["lever_mm"]) else None) for r, v in worst_lever.items()
    }
    ref = criteria.reference_fdc_mm(design)
    n["reference_fdc_mm"] = ref or None
    n["reference_inside_bounds"] = (
        all(design.fdcs[k].min_mm <= v <= design.fdcs[k].max_mm for k, v in ref.items())
        if ref
        else None
    )
    ok = {
        "corners_revolve": not failed,
        "transmission": (
            n["min_transmission_deg"] is not None
            and n["min_transmission_deg"] >= criteria.transmission_min_deg
        ),
    }
    if rods:  # zero-length rods (bushings) have no lever
        ok["rod_levers"] = not failed and all(
            v is not None and v["lever_mm"] >= criteria.lever_min_mm
            for v in n["min_rod_lever_mm"].values()
        )
    if ref:
        ok["reference_inside_bounds"] = bool(n["reference_inside_bounds"])
    if criteria.radius_swing_min_deg is not None:
        ok["radius_swing"] = n["radius_swing_deg"] >= criteria.radius_swing_min_deg
    return FitCheck(design=design.name, numbers=n, ok=ok, criteria=criteria)


# ---------------------------------------------------------------------------------------------
# The objective: a fast evaluation of the criteria with warm-started assembly
#
# One evaluation assembles the rigid system at FIT_POINTS crank angles at nominal FDCs (the
# traces) and at FIT_CORNER_POINTS crank angles at each of the 3^m FDC corners (the margins),
# every configuration by Newton from the same configuration of the best geometry so far
# (linkage.assemble_many): a small change of the geometry moves each configuration a little, so
# no path has to be followed. The branch is checked at every sample (the sign of each loop's
# transmission sine, signed_transmission, is the template's); where a warm start fails or lands
# on another branch the setting is swept again by continuation from nominal (linkage.sweep), and
# what still fails counts as a violated margin. The final candidates are checked with the full
# solver (check_fit): the objective only has to lead there.

#: crank samples of the objective: the nominal traces, and each FDC corner's margins
FIT_POINTS = 72
FIT_CORNER_POINTS = 36
#: how far past each threshold the objective aims, so the finer check passes
FIT_MARGIN = {"transmission_deg": 1.0, "lever_mm": 0.25, "swing_deg": 2.0, "reference": 0.01}
PENALTY_WEIGHT = 10.0  # residual per degree (or per % of nominal) a margin is violated by
LEVER_WEIGHT = 10.0  # residual per mm of lever arm short of its floor
FAILED_FACTOR = 2.0  # a sample that does not assemble counts as a margin missed twice over
FAILED_TRACE_DEG = 180.0  # trace error of a nominal sample that does not assemble


class _BudgetSpent(Exception):
    """Raised inside least squares when a start has used its evaluations."""


def _packed_arrays(pk: PackedLinkage) -> dict[str, np.ndarray]:
    return {k: getattr(pk, k) for k in ("lengths0", "point_ground", "term_phi", "crank_phase")}


class _Objective:
    """The fit's residuals over the free parameters of a template (see the section comment)."""

    def __init__(
        self,
        template: Design,
        target: Target,
        params: list[FitParameter],
        criteria: Criteria,
        points: int,
        corner_points: int,
    ):
        self.template = template
        self.params = params
        self.criteria = criteria
        self.rigid = build(template, "rigid")
        lk = self.rigid
        self.pk0 = lk.packed
        self.base = _packed_arrays(self.pk0)
        self.x0 = np.array([p.value for p in params])
        self.lower = np.array([p.lower for p in params])
        self.upper = np.array([p.upper for p in params])
        self.maps = self._linear_maps()
        names = list(template.fdcs)
        self.fdc_col = {n: i for i, n in enumerate(names)}
        self.fdc_param = [
            (k, self.fdc_col[p.name.split(".", 1)[1]])
            for k, p in enumerate(params)
            if p.name.startswith("fdcs.")
        ]
        nominal = np.array([template.fdcs[n].nominal_mm for n in names])
        self.nominal_mm0 = nominal
        ratios = [
            [
                template.fdcs[n].min_mm / template.fdcs[n].nominal_mm,
                1.0,
                template.fdcs[n].max_mm / template.fdcs[n].nominal_mm,
            ]
            for n in names
        ]
        self.ratios = np.array(list(itertools.product(*ratios)))  # (B, m)
        crank_ref = lk.crank_ref
        self.crank_nom = crank_ref + np.arange(points) * (2 * math.pi / points)
        self.crank_cor = crank_ref + np.arange(corner_points) * (2 * math.pi / corner_points)
        self.target_wb = target.wingbeat(points)
        arms = loop_arm_points(lk)
        self.rod_names = [r.name for r in template.rods if r.link is not None]
        rod = rod_lever_points(lk, self.rod_names)  # [P, Q, O]: u = Q − P, v = Q − O
        self.pairs = np.concatenate([arms, rod[:, [1, 0, 1, 2]]])
        self.n_loops = arms.shape[0]
        self.col_humerus = lk.index.links.index(template.wing.humerus)
        self.col_radius = lk.index.links.index(template.wing.radius)
        sin, _, _ = self._margins(self.pk0, lk.q_ref[None, :])
        self.branch = np.sign(sin[0])  # (K,): the template's assembly branch, loop by loop
        self.reference = [
            (self.fdc_col[k], v, ratios[self.fdc_col[k]][0], ratios[self.fdc_col[k]][2])
            for k, v in criteria.reference_fdc_mm(template).items()
        ]
        self.n_b, self.n_m = self.ratios.shape[0], corner_points
        self.n_r = len(self.rod_names)
        # the analytic Jacobian: the packed arrays' and FDC lengths' change per unit of each
        # parameter
        self.last: tuple[np.ndarray, dict] | None = None
        if self.maps is not None:
            n_j = len(params)
            self.d_packed = {n: np.zeros((n_j, *v.shape)) for n, v in self.base.items()}
            for k, deltas in self.maps.items():
                for n, d in deltas.items():
                    self.d_packed[n][k] = d
            d_fdc = np.zeros((n_j, len(names)))
            for k, col in self.fdc_param:
                d_fdc[k, col] = 1e-3  # m per mm of nominal
            self.d_fdc_nom = np.broadcast_to(d_fdc, (points, *d_fdc.shape))
            self.d_fdc_cor = np.repeat(self.ratios[:, None, :] * d_fdc[None], corner_points, 0)
        self.evaluations = 0
        self.limit = math.inf
        self.best: tuple[float, np.ndarray, dict] | None = None
        self.on_evaluation = None
        # warm starts: the template itself, swept by continuation
        state = self.evaluate(self.x0, warm=None)
        if not state["ok_nom"].all():
            raise LinkageError(
                f"design {template.name}: the template does not revolve at nominal FDCs over "
                f"{points} crank samples on its branch; check it with `aerobat linkage sweep`"
            )
        self.template_state = state

    # -- geometry of a parameter vector --------------------------------------------------

    def _linear_maps(self) -> dict[int, dict[str, np.ndarray]] | None:
        """Each non-FDC parameter's effect on the packed arrays, per unit (the packing is
        linear in every number it copies: sub-lengths, stationary coordinates, directions,
        crank phases). None when a change alters the packing's structure (then each
        evaluation packs the design again)."""
        raw0 = _raw(self.template)
        maps = {}
        for k, p in enumerate(self.params):
            if p.name.startswith("fdcs."):
                continue
            raw = copy.deepcopy(raw0)
            _set_parameter(raw, p, p.value + 1.0)
            pk = pack(Design.model_validate(raw), "rigid")[0]
            for field_name in PackedLinkage._fields:
                a, b = getattr(pk, field_name), getattr(self.pk0, field_name)
                if a.shape != b.shape or (a.dtype.kind == "i" and not np.array_equal(a, b)):
                    return None
            maps[k] = {
                n: getattr(pk, n) - v for n, v in self.base.items() if np.any(getattr(pk, n) != v)
            }
        return maps

    def packed_at(self, x: np.ndarray) -> PackedLinkage:
        """The rigid system's packed arrays for parameters x."""
        if self.maps is None:
            raw = _raw(self.template)
            for p, v in zip(self.params, x, strict=True):
                _set_parameter(raw, p, float(v))
            return pack(Design.model_validate(raw), "rigid")[0]
        arrays = {n: v.copy() for n, v in self.base.items()}
        dx = x - self.x0
        for k, deltas in self.maps.items():
            if dx[k] != 0.0:
                for n, d in deltas.items():
                    arrays[n] += dx[k] * d
        return self.pk0._replace(**arrays)

    def nominal_mm(self, x: np.ndarray) -> np.ndarray:
        out = self.nominal_mm0.copy()
        for k, col in self.fdc_param:
            out[col] = x[k]
        return out

    # -- one evaluation --------------------------------------------------------------------

    def _margins(self, pk: PackedLinkage, qs: np.ndarray):
        """sin and cos (B, K) of each loop's signed transmission angle
        (:func:`signed_transmission`) and each rod's lever (B, R), mm, at configurations qs."""
        v = vector_pairs(pk, qs, self.pairs)
        k = self.n_loops
        with np.errstate(invalid="ignore", divide="ignore"):  # samples that did not assemble
            norm = v[:, :k, 2] * v[:, :k, 3]
            lever_mm = 1000.0 * np.abs(v[:, k:, 0]) / v[:, k:, 2]
            return v[:, :k, 0] / norm, v[:, :k, 1] / norm, lever_mm

    def evaluate(self, x: np.ndarray, warm: dict | None) -> dict:
        """Assemble at every sample; returns the configurations and margins.

        Keys: ``q_nom`` (N, n_q) and ``q_cor`` (B, M, n_q) configurations, ``ok_nom`` (N,) and
        ``ok_cor`` (B, M) where they assembled on the branch, ``mu_deg`` (B, M, K)
        transmission angles, ``lever_mm`` (B, M, R) rod levers, ``nominal_mm`` (m,).
        """
        pk = self.packed_at(x)
        nominal_m = self.nominal_mm(x) / 1000.0
        fdc_cor = self.ratios * nominal_m[None, :]  # (B, m)
        n_q = self.rigid.q_ref.shape[0]
        n_n, n_b, n_m = self.crank_nom.shape[0], self.n_b, self.n_m
        n_all = n_n + n_b * n_m
        if warm is None:
            qs = np.zeros((n_all, n_q))
            ok = np.zeros(n_all, dtype=bool)
        else:
            q0s = np.concatenate([warm["q_nom"], warm["q_cor"].reshape(-1, n_q)])
            cranks = np.concatenate([self.crank_nom, np.tile(self.crank_cor, n_b)])
            fdcs = np.concatenate(
                [np.broadcast_to(nominal_m, (n_n, nominal_m.size)), np.repeat(fdc_cor, n_m, 0)]
            )
            qs, status = assemble_many(pk, q0s, cranks, fdcs)
            ok = status == STATUS_OK
        sin, cos, lever = self._margins(pk, qs)
        ok &= np.all(np.sign(sin) == self.branch, axis=-1)
        q_nom, ok_nom = qs[:n_n], ok[:n_n]
        q_cor, ok_cor = qs[n_n:].reshape(n_b, n_m, n_q), ok[n_n:].reshape(n_b, n_m)
        sin, cos = sin[n_n:].reshape(n_b, n_m, -1), cos[n_n:].reshape(n_b, n_m, -1)
        lever = lever[n_n:].reshape(n_b, n_m, -1)
        if not ok_nom.all():
            q0 = q_nom[0] if ok_nom[0] else self._homotopy_start(x)
            q_nom, ok_nom, _ = self._cold(pk, nominal_m, nominal_m, self.crank_nom, q0)
        for b in np.flatnonzero(~ok_cor.all(axis=1)):
            if ok_nom[0]:
                q_cor[b], ok_cor[b], (sin[b], cos[b], lever[b]) = self._cold(
                    pk, nominal_m, fdc_cor[b], self.crank_cor, q_nom[0]
                )
        return {
            "q_nom": q_nom,
            "q_cor": q_cor,
            "ok_nom": ok_nom,
            "ok_cor": ok_cor,
            "mu_deg": np.degrees(np.arctan2(np.abs(sin), np.abs(cos))),
            "lever_mm": lever,
            "nominal_mm": nominal_m * 1000.0,
        }

    def _homotopy_start(self, x: np.ndarray, steps: int = 16) -> np.ndarray | None:
        """The nominal assembly at the reference crank angle for parameters x, followed from
        the template's (Newton at ``steps`` points on the straight line from the template's
        parameters to x, each on the template's branch); None where it is lost."""
        q = self.rigid.q_ref
        crank = self.crank_nom[:1]
        for t in np.arange(1, steps + 1) / steps:
            xt = self.x0 + t * (x - self.x0)
            pk = self.packed_at(xt)
            nominal_m = self.nominal_mm(xt)[None, :] / 1000.0
            qs, st = assemble_many(pk, q[None, :], crank, nominal_m)
            sin, _, _ = self._margins(pk, qs)
            if st[0] != STATUS_OK or not np.all(np.sign(sin[0]) == self.branch):
                return None
            q = qs[0]
        return q

    def revolves_at_nominal(self, x: np.ndarray) -> bool:
        """Whether the geometry x revolves at nominal FDCs on the template's branch (the
        assembly followed from the template's, then swept by continuation)."""
        q0 = self._homotopy_start(x)
        if q0 is None:
            return False
        nominal_m = self.nominal_mm(x) / 1000.0
        _, ok, _ = self._cold(self.packed_at(x), nominal_m, nominal_m, self.crank_nom, q0)
        return bool(ok.all())

    def _cold(self, pk, nominal_m, fdc_m, cranks, q_start):
        """A setting swept by continuation (linkage.continue_to, linkage.sweep) from the
        nominal assembly q_start at the first crank angle (None: not assembled): its
        configurations, where they are on the branch (the samples past a failure stay failed)
        and their margins (:meth:`_margins`)."""
        n_q = self.rigid.q_ref.shape[0]
        qs = np.zeros((cranks.shape[0], n_q))
        ok = np.zeros(cranks.shape[0], dtype=bool)
        if q_start is not None:
            q, st, _ = continue_to(
                pk, q_start, cranks[0], nominal_m, cranks[0], fdc_m, CONTINUATION_STEP_RAD
            )
            if st == STATUS_OK:
                rest, _, n_done = sweep_kernel(
                    pk, q, cranks[0], cranks[1:], fdc_m, CONTINUATION_STEP_RAD
                )
                qs[0] = q
                qs[1 : 1 + n_done] = rest[:n_done]
                ok[: 1 + n_done] = True
        margins = self._margins(pk, qs)
        ok &= np.all(np.sign(margins[0]) == self.branch, axis=-1)
        if not ok.all():  # a sample off the branch ends the revolution there
            ok[int(np.argmin(ok)) :] = False
        return qs, ok, margins

    # -- residuals ---------------------------------------------------------------------------

    def residuals_of(self, x: np.ndarray, state: dict) -> np.ndarray:
        c = self.criteria
        n_n = self.crank_nom.shape[0]
        out = []
        if state["ok_nom"].all():
            q = state["q_nom"]
            shoulder = np.unwrap(q[:, self.col_humerus])
            elbow = np.unwrap(q[:, self.col_radius] - q[:, self.col_humerus])
            wb = Wingbeat(self.template.name, self.crank_nom, shoulder, elbow)
            _, errors = wingbeat_errors(wb, self.target_wb, refine=True)
            out.append(errors.ravel() / math.sqrt(n_n))
            swing = float(np.degrees(np.ptp(shoulder + elbow)))
        else:
            out.append(np.full(2 * n_n, FAILED_TRACE_DEG / math.sqrt(n_n)))
            swing = 0.0
        failed = ~state["ok_cor"][..., None]
        mu_floor = c.transmission_min_deg + FIT_MARGIN["transmission_deg"]
        mu = np.where(failed, -FAILED_FACTOR * mu_floor + mu_floor, state["mu_deg"])
        out.append(PENALTY_WEIGHT * np.maximum(0.0, mu_floor - mu).ravel())
        if self.n_r:
            lever_floor = c.lever_min_mm + FIT_MARGIN["lever_mm"]
            lever = np.where(failed, -FAILED_FACTOR * lever_floor + lever_floor, state["lever_mm"])
            out.append(LEVER_WEIGHT * np.maximum(0.0, lever_floor - lever).ravel())
        nominal_mm = state["nominal_mm"]
        m = FIT_MARGIN["reference"]
        for col, ref, lo, hi in self.reference:
            # the reference inside [lo, hi]·nominal with a margin, in % of nominal
            out.append(
                PENALTY_WEIGHT
                * 100.0
                * np.array(
                    [
                        max(0.0, (lo + m) - ref / nominal_mm[col]),
                        max(0.0, ref / nominal_mm[col] - (hi - m)),
                    ]
                )
            )
        if c.radius_swing_min_deg is not None:
            floor = c.radius_swing_min_deg + FIT_MARGIN["swing_deg"]
            out.append(np.array([PENALTY_WEIGHT * max(0.0, floor - swing)]))
        return np.concatenate(out)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The residuals at x (one evaluation of the budget)."""
        if self.evaluations >= self.limit:
            raise _BudgetSpent
        x = np.array(x, dtype=float)
        warm = self.best[2] if self.best is not None else self.template_state
        state = self.evaluate(x, warm)
        r = self.residuals_of(x, state)
        self.evaluations += 1
        self.last = (x, state)
        cost = float(r @ r)
        if self.best is None or cost < self.best[0]:
            self.best = (cost, x, state)
        if self.on_evaluation is not None:
            self.on_evaluation(self.best[0])
        return r

    @np.errstate(invalid="ignore", divide="ignore")  # samples that did not assemble: masked
    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """d residuals / dx (R, J) from the assembly's sensitivities (one evaluation of the
        budget): :func:`aerobat.linkage.sensitivities` for the configurations, the chain rule
        through the traces (with the best shift's own change), the transmission angles, the
        levers and the hinges."""
        if self.evaluations >= self.limit:
            raise _BudgetSpent
        x = np.array(x, dtype=float)
        if self.last is not None and np.array_equal(self.last[0], x):
            state = self.last[1]
        else:
            warm = self.best[2] if self.best is not None else self.template_state
            state = self.evaluate(x, warm)
        self.evaluations += 1
        if self.on_evaluation is not None:
            self.on_evaluation(None if self.best is None else self.best[0])
        c = self.criteria
        pk = self.packed_at(x)
        n_j = x.shape[0]
        n_n = self.crank_nom.shape[0]
        rows = []
        radius_d = None
        if state["ok_nom"].all():
            q = state["q_nom"]
            dq, _ = sensitivities(pk, q, self.d_packed, self.d_fdc_nom)
            da = np.degrees(np.stack([dq[:, :, self.col_humerus], dq[:, :, self.col_radius]]))
            shoulder = np.unwrap(q[:, self.col_humerus])
            elbow = np.unwrap(q[:, self.col_radius] - q[:, self.col_humerus])
            wb = Wingbeat(self.template.name, self.crank_nom, shoulder, elbow)
            shift_deg, errors = wingbeat_errors(wb, self.target_wb, refine=True)
            shifted, g1, g2 = _shifted_reference(self.target_wb, math.radians(shift_deg))
            a = errors + shifted  # the traces as compared (whole turns moved)
            curvature = float((a * g2).sum())
            ds = -np.einsum("tn,tnj->j", g1, da) / curvature if curvature < 0 else np.zeros(n_j)
            de = da - g1[:, :, None] * ds[None, None, :]
            rows.append(de.reshape(2 * n_n, n_j) / math.sqrt(n_n))
            radius_d = (np.degrees(shoulder + elbow), da[1])
        else:
            rows.append(np.zeros((2 * n_n, n_j)))
        n_b, n_m, k = self.n_b, self.n_m, self.n_loops
        q_cor = state["q_cor"].reshape(n_b * n_m, -1)
        _, dpair = sensitivities(pk, q_cor, self.d_packed, self.d_fdc_cor, self.pairs)
        v = vector_pairs(pk, q_cor, self.pairs)  # (BM, K+R, 4): u × v, u · v, |u|, |v|
        ok = state["ok_cor"].reshape(n_b * n_m)
        # μ = atan2(|u × v|, |u · v|) (the norms cancel)
        mu_floor = c.transmission_min_deg + FIT_MARGIN["transmission_deg"]
        cl, dl = v[:, None, :k, 0], v[:, None, :k, 1]
        dmu = np.degrees(
            (
                np.abs(dl) * np.sign(cl) * dpair[:, :, :k, 0]
                - np.abs(cl) * np.sign(dl) * dpair[:, :, :k, 1]
            )
            / (cl**2 + dl**2)
        )  # (BM, J, K)
        active = (state["mu_deg"].reshape(n_b * n_m, k) < mu_floor) & ok[:, None]
        rows.append(
            np.where(active[:, None, :], -PENALTY_WEIGHT * dmu, 0.0)
            .transpose(0, 2, 1)
            .reshape(-1, n_j)
        )
        if self.n_r:
            # lever = |u × v| / |u| (u = Q − P the rod, v = Q − O the arm)
            lever_floor = c.lever_min_mm + FIT_MARGIN["lever_mm"]
            cr, nu = v[:, None, k:, 0], v[:, None, k:, 2]
            dlever = 1000.0 * (
                np.sign(cr) * dpair[:, :, k:, 0] / nu - np.abs(cr) * dpair[:, :, k:, 2] / nu**2
            )  # (BM, J, R)
            active = (state["lever_mm"].reshape(n_b * n_m, -1) < lever_floor) & ok[:, None]
            rows.append(
                np.where(active[:, None, :], -LEVER_WEIGHT * dlever, 0.0)
                .transpose(0, 2, 1)
                .reshape(-1, n_j)
            )
        nominal_mm = state["nominal_mm"]
        m = FIT_MARGIN["reference"]
        for col, ref, lo, hi in self.reference:
            row = np.zeros((2, n_j))
            d = PENALTY_WEIGHT * 100.0 * ref / nominal_mm[col] ** 2  # d(ref/nominal)/dnominal
            for kk, fcol in self.fdc_param:
                if fcol == col:
                    if (lo + m) - ref / nominal_mm[col] > 0:
                        row[0, kk] = d
                    if ref / nominal_mm[col] - (hi - m) > 0:
                        row[1, kk] = -d
            rows.append(row)
        if c.radius_swing_min_deg is not None:
            row = np.zeros((1, n_j))
            if radius_d is not None:
                radius, d_radius = radius_d
                floor = c.radius_swing_min_deg + FIT_MARGIN["swing_deg"]
                if floor - np.ptp(radius) > 0:
                    i_max, i_min = int(np.argmax(radius)), int(np.argmin(radius))
                    row[0] = -PENALTY_WEIGHT * (d_radius[i_max] - d_radius[i_min])
            rows.append(row)
        # a configuration exactly at a lock has no sensitivity (a zero pivot): no direction
        return np.nan_to_num(np.concatenate(rows), nan=0.0, posinf=0.0, neginf=0.0)


def _shifted_reference(ref: Wingbeat, shift_rad: float):
    """A reference wingbeat's traces θ_s, θ_r (2, N) deg at c − s by trigonometric interpolation
    (as :func:`aerobat.analysis.wingbeat_errors` reads them), and their first and second
    derivatives in s."""
    b = np.degrees(np.stack([ref.shoulder, ref.shoulder + ref.elbow]))
    n = b.shape[1]
    fb = np.fft.rfft(b, axis=1)
    j = np.arange(fb.shape[1])
    rot = fb * np.exp(-1j * j * shift_rad)[None, :]
    return (
        np.fft.irfft(rot, n=n, axis=1),
        np.fft.irfft(-1j * j * rot, n=n, axis=1),
        np.fft.irfft(-(j**2) * rot, n=n, axis=1),
    )


# ---------------------------------------------------------------------------------------------
# The fit


#: objective evaluations of a fit (all starts together; a residual vector or a Jacobian each
#: count one), starts, and how far the starts after the first (the template's own values) are
#: drawn from the template: a fraction of each parameter's range (FIT_RANGE) on either side
DEFAULT_BUDGET = 400
DEFAULT_STARTS = 4
DEFAULT_SPREAD = 0.2
#: draws of a perturbed start before giving it up, and the fractions of a draw tried in turn:
#: a start must revolve at nominal FDCs on the template's branch
START_TRIES = 20
START_SHRINK = (1.0, 0.5, 0.25, 0.125)
FIT_DIFF_STEP = 1e-6  # least squares' relative finite-difference step


@dataclass(frozen=True)
class FitProgress:
    """Where a fit is, for a progress callback.

    Attributes
    ----------
    phase : str
        ``"fitting"`` (``done`` of ``total`` objective evaluations) or ``"checking"``
        (``done`` of ``total`` candidates checked with the solver).
    done, total : int
    start, starts : int
        The start being fitted (from 0) and how many there are.
    best_cost : float or None
        The objective's smallest sum of squares in this start so far.
    """

    phase: str
    done: int
    total: int
    start: int
    starts: int
    best_cost: float | None = None


@dataclass(frozen=True)
class FitCandidate:
    """The result of one start: its objective and its solver check (or why it has none)."""

    start: int
    kind: str  # "template" (the template's values) or "perturbed"
    evaluations: int
    cost: float
    check: FitCheck | None
    error: str | None = None


@dataclass(frozen=True)
class FitResult:
    """A fitted design and how it was found (:func:`fit_design`).

    Attributes
    ----------
    design : Design or None
        The chosen candidate: the smallest combined RMS among those that meet every criterion
        (None when no start gave a design that assembles).
    toml : str or None
        Its TOML text, every fitted number with its source.
    check : FitCheck or None
        Its solver check.
    template_check : FitCheck
        The template's, against the same target and criteria (the "before").
    candidates : tuple of FitCandidate
    free : tuple of str
        The free parameters.
    seed, budget, evaluations : int
    wall_s : float
        Wall time of the whole fit, checks included, s.
    """

    design: Design | None
    toml: str | None
    check: FitCheck | None
    template_check: FitCheck
    candidates: tuple[FitCandidate, ...]
    free: tuple[str, ...]
    seed: int
    budget: int
    evaluations: int
    wall_s: float
    target: str

    @property
    def ok(self) -> bool:
        """Whether the chosen design meets every criterion."""
        return self.check is not None and self.check.passes

    def summary(self) -> dict:
        """The JSON-ready report (``aerobat design fit --json``).

        Keys: ``template``, ``target``, ``free``, ``seed``, ``budget``, ``evaluations``,
        ``ok``, ``criteria`` (criterion -> met), the chosen design's measurements
        (:class:`FitCheck`: ``shoulder_rms_deg``, ``radius_rms_deg``, ``radius_swing_deg``,
        ``corners_ok``, ``corners_total``, ``min_transmission_deg``, ``min_rod_lever_mm``, …),
        ``template_check`` (the same for the template), ``candidates`` and ``wall_s``.
        """
        out = {
            "template": self.template_check.design,
            "target": self.target,
            "free": list(self.free),
            "seed": self.seed,
            "budget": self.budget,
            "evaluations": self.evaluations,
            "ok": self.ok,
            "criteria": dict(self.check.ok) if self.check else {},
        }
        if self.check is not None:
            out |= self.check.numbers
        out["template_check"] = {**self.template_check.numbers, "ok": self.template_check.passes}
        out["candidates"] = [
            {
                "start": c.start,
                "kind": c.kind,
                "evaluations": c.evaluations,
                "cost": c.cost,
                "shoulder_rms_deg": c.check.numbers["shoulder_rms_deg"] if c.check else None,
                "radius_rms_deg": c.check.numbers["radius_rms_deg"] if c.check else None,
                "ok": c.check.passes if c.check else False,
                "failed": [k for k, v in c.check.ok.items() if not v] if c.check else None,
                "error": c.error,
            }
            for c in self.candidates
        ]
        out["wall_s"] = self.wall_s
        return out


#: the largest budget and number of starts a fit takes (a run that stays finite: ~1e6
#: evaluations are days of work on one core)
MAX_BUDGET = 1_000_000
MAX_STARTS = 1000


def check_fit_options(budget: int, starts: int, spread: float, seed: int = 0) -> None:
    """Refuse a budget or number of starts outside [1, MAX_BUDGET] and [1, MAX_STARTS], a spread
    outside [0, 1] or a negative seed (FitInputError, naming the value)."""
    if not isinstance(budget, int) or not 1 <= budget <= MAX_BUDGET:
        raise FitInputError(
            f"--budget {budget}: give at least 1 and at most {MAX_BUDGET} evaluations"
        )
    if not isinstance(starts, int) or not 1 <= starts <= MAX_STARTS:
        raise FitInputError(f"--starts {starts}: give at least 1 and at most {MAX_STARTS} starts")
    if not (0.0 <= spread <= 1.0):  # NaN fails too
        raise FitInputError(f"--spread {spread:g}: give a fraction of each range in [0, 1]")
    if not isinstance(seed, int) or seed < 0:
        raise FitInputError(f"--seed {seed}: give a whole number ≥ 0")


def fit_design(
    template: Design,
    target: Target,
    free: list[str] | None = None,
    seed: int = 0,
    budget: int = DEFAULT_BUDGET,
    starts: int = DEFAULT_STARTS,
    spread: float = DEFAULT_SPREAD,
    criteria: Criteria = Criteria(),
    progress: Callable[[FitProgress], None] | None = None,
    provenance: str | None = None,
    points: int = FIT_POINTS,
    corner_points: int = FIT_CORNER_POINTS,
    check_points: int = CHECK_POINTS,
) -> FitResult:
    """Fit a template design's free dimensions so its wingbeat follows a target.

    Least squares (scipy's trust-region reflective, bounded by :data:`FIT_RANGE`) over the
    free parameters (:func:`select_parameters`) of the shoulder and absolute radius errors
    after the best crank shift (:func:`aerobat.analysis.wingbeat_errors`, refined) at
    ``points`` crank samples at nominal FDCs, with every criterion as a hinge residual at the
    3^m low/nominal/high FDC corners (``corner_points`` samples each): the transmission angle
    of every loop, the lever of every rod with a rod link, the design's reference FDC lengths
    inside the bounds (which keep their ratios to a fitted nominal), the radius swing. See the
    objective's section comment for the warm-started assembly that makes an evaluation cheap.

    Starts: the template's own values, then ``starts − 1`` draws from
    ``numpy.random.default_rng(seed)``, each parameter moved by up to ``spread`` of its range
    (a draw, or the first of its halvings towards the template that does, must revolve at
    nominal FDCs on the template's branch). Each start has an equal share of ``budget``
    objective evaluations (a residual vector or a Jacobian each count one; where the analytic
    Jacobian is not available, the finite-difference evaluations count). Each start's best is
    written as a design and checked with the solver (:func:`check_fit`, ``check_points``); the
    one with the smallest combined RMS that meets every criterion is returned.

    Deterministic for a seed: runs are bit-identical on one BLAS thread (``tools/fit_mimic.py``
    sets ``OPENBLAS_NUM_THREADS=1`` before numpy loads; with several BLAS threads the least
    squares' linear algebra may round differently).

    Parameters
    ----------
    template : Design
        The topology and the starting values; every number not freed is kept.
    target : Target
    free : list of str, optional
        Parameter names or patterns (:func:`select_parameters`; default
        :func:`default_free`).
    seed, budget, starts, spread
        See above; budget and starts ≥ 1, spread in [0, 1].
    criteria : Criteria
    progress : callable, optional
        Called with a :class:`FitProgress` after every evaluation and every check.
    provenance : str, optional
        The source written beside every fitted number (default: names the target and seed).

    Returns
    -------
    FitResult
        The chosen design (``ok`` when it meets every criterion), the template's check and
        every start's candidate.

    Raises
    ------
    FitInputError
        For an unknown free parameter, a budget or number of starts outside [1, MAX_BUDGET]
        and [1, MAX_STARTS], a spread outside [0, 1], a negative seed, too few samples or
        reference FDC lengths naming no FDC.
    LinkageError
        When the template does not assemble or revolve at nominal FDCs.
    """
    from scipy.optimize import least_squares  # here: importing synthesis stays light (CLI)

    t0 = time.perf_counter()
    check_fit_options(budget, starts, spread, seed)
    for name, value in (("points", points), ("corner points", corner_points)):
        if value < MIN_TARGET_POINTS:
            raise FitInputError(f"{name} {value}: at least {MIN_TARGET_POINTS} are needed")
    params = select_parameters(template, free)
    provenance = provenance or (
        f"fitted by aerobat design fit to the {target.design} wingbeat (seed {seed})"
    )
    objective = _Objective(template, target, params, criteria, points, corner_points)
    rng = np.random.default_rng(seed)
    xs = [("template", objective.x0)]
    for _ in range(starts - 1):
        for _ in range(START_TRIES):
            u = rng.uniform(-1.0, 1.0, objective.x0.shape[0])
            reach = np.where(u > 0, objective.upper - objective.x0, objective.x0 - objective.lower)
            step = spread * u * reach
            # the draw, or the nearest of its halvings towards the template that revolves
            for t in START_SHRINK:
                x = objective.x0 + t * step
                if objective.revolves_at_nominal(x):
                    break
            else:
                continue
            xs.append((f"perturbed ×{t:g}" if t < 1.0 else "perturbed", x))
            break
    shares = [budget // len(xs) + (1 if k < budget % len(xs) else 0) for k in range(len(xs))]
    lower, upper = objective.lower, objective.upper
    inside = 1e-9 * np.maximum(1.0, upper - lower)
    done = 0
    found = []
    for k, ((kind, x_start), share) in enumerate(zip(xs, shares, strict=True)):
        objective.best, objective.evaluations, objective.limit = None, 0, share
        if progress is not None:

            def report(best_cost, k=k, done=done):
                progress(
                    FitProgress(
                        "fitting", done + objective.evaluations, budget, k, len(xs), best_cost
                    )
                )

            objective.on_evaluation = report
        if share >= 1:
            try:
                least_squares(
                    objective,
                    np.clip(x_start, lower + inside, upper - inside),
                    jac=objective.jacobian if objective.maps is not None else "2-point",
                    bounds=(lower, upper),
                    method="trf",
                    diff_step=FIT_DIFF_STEP,
                    max_nfev=10 * share + 10,
                )
            except _BudgetSpent:
                pass
        done += objective.evaluations
        found.append((k, kind, objective.evaluations, objective.best))
    template_check = check_fit(template, target, criteria, check_points)
    candidates = []
    texts = {}
    for n_checked, (k, kind, evaluations, best) in enumerate(found):
        if progress is not None:
            progress(FitProgress("checking", n_checked, len(found), k, len(xs)))
        if best is None:
            candidates.append(FitCandidate(k, kind, evaluations, math.inf, None, "no evaluation"))
            continue
        cost, x, state = best
        try:
            raw = _fitted_raw(template, params, x, state, provenance)
            text = dump_design_toml(raw, header=_fit_header(template, target, seed, budget, params))
            design = design_from_dict(tomllib.loads(text), where=f"candidate of start {k}")
            check = check_fit(design, target, criteria, check_points)
        except (DesignError, LinkageError) as err:
            candidates.append(FitCandidate(k, kind, evaluations, cost, None, str(err)))
            continue
        texts[k] = (design, text)
        candidates.append(FitCandidate(k, kind, evaluations, cost, check))
    if progress is not None:
        progress(FitProgress("checking", len(found), len(found), len(xs) - 1, len(xs)))
    checked = [c for c in candidates if c.check is not None]
    chosen = min(
        checked,
        key=lambda c: (
            not c.check.passes,
            sum(not v for v in c.check.ok.values()),
            c.check.rms_deg,
        ),
        default=None,
    )
    design, text = texts[chosen.start] if chosen is not None else (None, None)
    return FitResult(
        design=design,
        toml=text,
        check=chosen.check if chosen is not None else None,
        template_check=template_check,
        candidates=tuple(candidates),
        free=tuple(p.name for p in params),
        seed=seed,
        budget=budget,
        evaluations=done,
        wall_s=time.perf_counter() - t0,
        target=target.design,
    )


def write_design(result: FitResult, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Write a fit's design (its TOML text) atomically (:func:`aerobat.io.atomic_output`).

    Raises
    ------
    ValueError
        When the fit has no design (no start gave one that assembles).
    OutputExistsError
        When ``path`` exists and ``overwrite`` is False.
    """
    if result.toml is None:
        raise ValueError("the fit has no design to write: no start gave one that assembles")
    with atomic_output(path, overwrite=overwrite) as tmp:
        tmp.write_text(result.toml, encoding="utf-8")
    return Path(path)


def _fit_header(template: Design, target: Target, seed: int, budget: int, params) -> str:
    free = textwrap.wrap(", ".join(p.name for p in params), 92)
    return (
        f"The {template.name} KS design, written by aerobat design fit: regenerate it, do not "
        "edit.\n"
        f"Template {template.name}, target: the {target.design} wingbeat ({target.n} samples), "
        f"seed {seed}, budget {budget} evaluations, {len(params)} free parameters:\n"
        + "\n".join("  " + line for line in free)
    )


def _fitted_raw(
    template: Design, params: list[FitParameter], x: np.ndarray, state: dict, provenance: str
) -> dict:
    """The template as a TOML-shaped dict with the fitted values, each with its source, and the
    assembly guess of the fitted geometry (its nominal configuration at the reference crank)."""
    raw = _raw(template)
    for p, value in zip(params, x, strict=True):
        value = float(value)
        _set_parameter(raw, p, value)
        kind, *rest = p.name.split(".")
        was = f"from {p.value:.6g} {p.unit}"
        if kind == "lengths":
            entry = raw["lengths"][rest[0]]
            entry["source"] = f"{provenance}, {was} (template: {entry['source']})"
        elif kind == "fdcs":
            entry = raw["fdcs"][rest[0]]
            f = template.fdcs[rest[0]]
            entry["source"] = f"nominal {provenance}, {was} (template: {entry['source']})"
            entry["bounds_source"] = (
                f"the template's bounds scaled with the fitted nominal (min/nominal "
                f"{f.min_mm / f.nominal_mm:.4g}, max/nominal {f.max_mm / f.nominal_mm:.4g})"
                + (f"; template: {entry['bounds_source']}" if entry.get("bounds_source") else "")
            )
        elif kind == "stationary":
            entry = raw["stationary"][rest[0]]
            entry["source"] = f"{rest[1]} {provenance}, {was}; " + entry["source"]
        elif kind == "cranks":
            entry = raw["cranks"][int(rest[0])]
            entry["source"] = f"phase {provenance}, {was}" + (
                f" (template: {entry['source']})" if entry.get("source") else ""
            )
        elif kind == "links":
            entry = raw["links"][rest[0]]
            entry["source"] = (
                f"{entry['source']}; direction of {rest[1]} {rest[2]} {provenance}, {was}"
            )
    lk_index = build(template, "rigid").index
    q = state["q_nom"][0]
    crank_angle = template.links[template.cranks[0].link].angle
    raw["assembly"]["guess_deg"] = {
        angle: round(math.degrees(wrap_angle(float(q[k]))), 4)
        for k, angle in enumerate(lk_index.angles)
        if angle != crank_angle
    }
    raw["assembly"]["source"] = (
        "the template's branch, followed to the fitted geometry by aerobat design fit"
    )
    return raw
