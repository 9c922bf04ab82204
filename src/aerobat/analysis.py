"""Wing kinematics of a design over a crank revolution: the numbers behind the CLI and figures.

Above the linkage solver and the results files in the layer order (DESIGN.md §3)::

    cli -> plots -> analysis -> io, linkage -> design

Everything wing-related uses the ``"rigid"`` system (rods taken as rigid links), whose humerus
and radius take the pose the KS imposes; the ``"ks"`` system is solved beside it only for its
loop residual. For ``ks7`` the two systems are the same linkage.

Wing points and angles (KS plane: x = body +y, outward; y = body +z, up; metres)::

                                     tip  (radius end effector, design.wing.tip)
                                    /
                       elbow joint o        (humerus end effector: the joint the
                      /   radius            humerus and radius links share)
            humerus  /
                    /  shoulder angle θ_s = humerus link angle from body +y
        shoulder   o - - - - - -> body +y
                                elbow angle θ_e = radius angle − humerus angle

The *downstroke* is the part of the cycle where θ_s decreases (the wing moves down).

SI units and radians throughout, except the JSON-ready reports of :func:`pose_report` and
:func:`sweep_summary`, which are what the CLI prints and keep the CLI thin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aerobat import limits
from aerobat.design import GROUND, Design, DesignError, tree_order
from aerobat.io import Signal
from aerobat.linkage import Linkage, LinkageIndex, build, wrap_angle
from aerobat.units import mm_to_m, rad_to_deg

SWEEP_POINTS = 360  # default samples per crank revolution: 1° steps
FDC_LEVELS = ("min", "nominal", "max")


# ---------------------------------------------------------------------------------------------
# The wing of a design


def elbow_joint(design: Design) -> str:
    """The joint the humerus and radius links share (the humerus end effector).

    Raises
    ------
    DesignError
        If the design's ``[joints]`` has no joint, or several, joining both wing links.
    """
    hum, rad = design.wing.humerus, design.wing.radius
    shared = [j for j, members in design.joints.items() if hum in members and rad in members]
    if len(shared) != 1:
        raise DesignError(
            f"design {design.name}: the elbow is the joint shared by the humerus {hum} and the "
            f"radius {rad}, but [joints] has {len(shared)} such joints ({shared}); list exactly one"
        )
    return shared[0]


def shoulder_joint(design: Design) -> str:
    """The humerus joint the rest of the linkage reaches it through (its shoulder).

    The humerus's stationary joint when it has one, otherwise its parent joint in the tree of
    the ``"rigid"`` system.
    """
    hum = design.wing.humerus
    grounded = [j for j, members in design.joints.items() if hum in members and GROUND in members]
    return grounded[0] if grounded else tree_order(design, "rigid")[hum][1]


@dataclass(frozen=True)
class WingLinkages:
    """A design's two linkage systems, assembled on the design's branch.

    Attributes
    ----------
    design : Design
    ks : Linkage
        The massless KS (``"ks"``), for its loop residual.
    rigid : Linkage
        All links with rods rigid (``"rigid"``): the wing pose.
    elbow_joint, shoulder_joint : str
        Joint names, see :func:`elbow_joint` and :func:`shoulder_joint`.
    """

    design: Design
    ks: Linkage
    rigid: Linkage
    elbow_joint: str
    shoulder_joint: str

    @property
    def index(self) -> LinkageIndex:
        """Names of the rigid system's coordinates and points."""
        return self.rigid.index

    def fdc_vector(self, fdc_mm: dict[str, float] | None = None) -> np.ndarray:
        """FDC lengths (m,) in m: nominal, overridden by ``{name: mm}`` (bounds checked).

        Raises
        ------
        LinkageError
            For an unknown FDC name or a value outside the design's bounds.
        """
        return self.rigid.fdc_vector(fdc_mm)


def wing_linkages(design: Design) -> WingLinkages:
    """Build the ``"ks"`` and ``"rigid"`` systems of a design.

    Raises
    ------
    DesignError
        If the wing's elbow joint is not defined (see :func:`elbow_joint`).
    LinkageError
        If a system cannot assemble at the design's reference crank angle.
    """
    return WingLinkages(
        design=design,
        ks=build(design, "ks"),
        rigid=build(design, "rigid"),
        elbow_joint=elbow_joint(design),
        shoulder_joint=shoulder_joint(design),
    )


# ---------------------------------------------------------------------------------------------
# One configuration


@dataclass(frozen=True)
class Pose:
    """The linkage assembled at one crank angle.

    Attributes
    ----------
    design : str
    crank : float
        Input crank angle asked for, rad.
    fdc : (m,) array
        FDC lengths, m.
    q : (n_q,) array
        Coordinates of the rigid system (link angles rad, continuous; then FDC lengths m).
    index : LinkageIndex
        Names of ``q``.
    shoulder, elbow : float
        Shoulder and elbow angles, rad, wrapped to (−π, π].
    residual : float
        Largest loop gap of the ks and rigid systems, m.
    """

    design: str
    crank: float
    fdc: np.ndarray
    q: np.ndarray
    index: LinkageIndex
    shoulder: float
    elbow: float
    residual: float


def solve_pose(wl: WingLinkages, crank_rad: float, fdc_m: np.ndarray | None = None) -> Pose:
    """Assemble both systems at a crank angle (on the design's branch).

    Parameters
    ----------
    crank_rad
        Input crank angle, rad.
    fdc_m : (m,) array, optional
        FDC lengths, m (default nominal); see :meth:`WingLinkages.fdc_vector`.

    Raises
    ------
    LinkageError
        When a loop cannot close or the path from the reference crosses a lock/toggle point.
    """
    fdc = wl.rigid.fdc_nominal_m if fdc_m is None else np.asarray(fdc_m, dtype=float)
    q_ks = wl.ks.assemble(crank_rad, fdc)
    q = wl.rigid.assemble(crank_rad, fdc)
    shoulder, elbow = wl.rigid.shoulder_elbow(q)
    return Pose(
        design=wl.design.name,
        crank=float(crank_rad),
        fdc=fdc,
        q=q,
        index=wl.index,
        shoulder=shoulder,
        elbow=elbow,
        residual=max(wl.ks.residual(q_ks), wl.rigid.residual(q)),
    )


def pose_report(pose: Pose, crank_deg: float | None = None) -> dict:
    """The JSON-ready report of a pose, as ``aerobat linkage solve --json`` prints it.

    Parameters
    ----------
    crank_deg
        The crank angle as the user gave it, echoed unchanged (default: ``pose.crank`` in
        degrees, which a degree-radian round trip may perturb in the last digit).

    Returns
    -------
    dict
        ``design``, ``crank_deg``, ``angles_rad`` (every link angle of the rigid system by its
        coordinate name, wrapped to (−π, π]), ``lengths_m`` (FDC lengths by name),
        ``shoulder_rad``, ``elbow_rad``, ``residual_m``.
    """
    n = len(pose.index.links)
    return {
        "design": pose.design,
        "crank_deg": float(rad_to_deg(pose.crank) if crank_deg is None else crank_deg),
        "angles_rad": {
            name: wrap_angle(float(pose.q[k])) for k, name in enumerate(pose.index.angles)
        },
        "lengths_m": {name: float(pose.q[n + j]) for j, name in enumerate(pose.index.fdcs)},
        "shoulder_rad": pose.shoulder,
        "elbow_rad": pose.elbow,
        "residual_m": pose.residual,
    }


# ---------------------------------------------------------------------------------------------
# One crank revolution


@dataclass(frozen=True)
class WingSweep:
    """The linkage over one crank revolution (N samples, evenly spaced in crank angle).

    Attributes
    ----------
    design : str
    index : LinkageIndex
        Names of the rigid system's coordinates and points.
    humerus, radius, tip : str
        The wing's links and the tip point on the radius (``design.wing``).
    elbow_joint, shoulder_joint : str
    stationary : tuple of str
        The joints fixed in the body (ground joints).
    fdc : (m,) array
        FDC lengths, m.
    crank : (N,) array
        Input crank angle, rad, increasing, starting in [0, 2π).
    q : (N, n_q) array
        Coordinates of the rigid system (continuous link angles rad, FDC lengths m).
    p : (N, P, 2) array
        Every packed point of the rigid system (``index.points``), KS plane, m.
    shoulder, elbow : (N,) arrays
        Shoulder and elbow angles, rad, unwrapped (continuous; the first in (−π, π]).
    residual : (N,) array
        Largest loop gap of the ks and rigid systems, m.
    """

    design: str
    index: LinkageIndex
    humerus: str
    radius: str
    tip: str
    elbow_joint: str
    shoulder_joint: str
    stationary: tuple[str, ...]
    fdc: np.ndarray
    crank: np.ndarray
    q: np.ndarray
    p: np.ndarray
    shoulder: np.ndarray
    elbow: np.ndarray
    residual: np.ndarray

    @property
    def n(self) -> int:
        """Number of samples N."""
        return self.crank.shape[0]

    def point_path(self, link: str, point: str) -> np.ndarray:
        """Path (N, 2) of a point of a link, KS plane, m."""
        return self.p[:, self.index.point(link, point)]

    def joint_paths(self) -> dict[str, np.ndarray]:
        """Joint name -> path (N, 2), KS plane, m."""
        return {j: self.p[:, i] for j, i in self.index.joints.items()}

    @property
    def humerus_path(self) -> np.ndarray:
        """Humerus end effector (the elbow joint on the humerus) path (N, 2), KS plane, m."""
        return self.point_path(self.humerus, self.elbow_joint)

    @property
    def radius_path(self) -> np.ndarray:
        """Radius end effector (the wing tip) path (N, 2), KS plane, m."""
        return self.point_path(self.radius, self.tip)

    def coordinates(self) -> dict[str, np.ndarray]:
        """Coordinate name -> (N,) values: link angles (rad), then FDC lengths (m)."""
        names = self.index.angles + self.index.fdcs
        return {name: self.q[:, k] for k, name in enumerate(names)}

    @property
    def downstroke(self) -> np.ndarray:
        """(N,) bool: samples in the downstroke (see :func:`downstroke_mask`)."""
        return downstroke_mask(self.shoulder)


def sweep_wing(
    wl: WingLinkages,
    fdc_m: np.ndarray | None = None,
    points: int = SWEEP_POINTS,
    crank0_rad: float = 0.0,
) -> WingSweep:
    """Both systems over one crank revolution from ``crank0_rad``.

    Parameters
    ----------
    fdc_m : (m,) array, optional
        FDC lengths, m (default nominal).
    points
        Samples N per revolution (crank step 2π/N).
    crank0_rad
        Crank angle of the first sample, rad.

    Raises
    ------
    LinkageError
        When a loop cannot close somewhere in the revolution, or the assembly changes branch.
    aerobat.limits.LimitError
        For more than ``MAX_SWEEP_POINTS`` points.
    """
    limits.check_points(points, "points")
    rigid, ks = wl.rigid, wl.ks
    fdc = rigid.fdc_nominal_m if fdc_m is None else np.asarray(fdc_m, dtype=float)
    crank, qs = rigid.sweep(fdc, points=points, crank0_rad=crank0_rad)
    crank_ks, qs_ks = ks.sweep(fdc, points=points, crank0_rad=crank0_rad)
    if not np.allclose(crank, crank_ks, rtol=0.0, atol=1e-12):
        # both start from the same reference, so this is a solver bug, not bad input
        raise AssertionError("the ks and rigid sweeps sampled different crank angles")
    residual = np.array(
        [max(rigid.residual(q), ks.residual(qk)) for q, qk in zip(qs, qs_ks, strict=True)]
    )
    angles = np.array([rigid.shoulder_elbow(q) for q in qs])
    turns = math.floor(crank[0] / (2 * math.pi))
    return WingSweep(
        design=wl.design.name,
        index=wl.index,
        humerus=wl.design.wing.humerus,
        radius=wl.design.wing.radius,
        tip=wl.design.wing.tip,
        elbow_joint=wl.elbow_joint,
        shoulder_joint=wl.shoulder_joint,
        stationary=tuple(j for j in wl.design.stationary if j in wl.index.joints),
        fdc=fdc,
        crank=crank - 2 * math.pi * turns,
        q=qs,
        p=np.array([rigid.points(q)[0] for q in qs]),
        shoulder=np.unwrap(angles[:, 0]),
        elbow=np.unwrap(angles[:, 1]),
        residual=residual,
    )


def downstroke_mask(shoulder: np.ndarray) -> np.ndarray:
    """Samples of a periodic cycle in which the shoulder angle decreases (the wing moves down).

    Parameters
    ----------
    shoulder : (N,) array
        Continuous shoulder angle over one revolution, rad (sample N wraps to sample 0).

    Returns
    -------
    (N,) bool array
        True where the forward difference θ_s[i+1] − θ_s[i] is negative.
    """
    shoulder = np.asarray(shoulder, dtype=float)
    return (np.roll(shoulder, -1) - shoulder) < 0.0


def sweep_summary(sw: WingSweep) -> dict:
    """The JSON-ready summary of a sweep, as ``aerobat linkage sweep --json`` prints it.

    Returns
    -------
    dict
        ``design``, ``points`` (N), ``max_residual_m``, ``shoulder_deg`` and ``elbow_deg``
        (``[min, max]`` of the unwrapped angles, degrees, as people read wing ranges),
        ``lengths_m`` (FDC lengths by name).
    """
    return {
        "design": sw.design,
        "points": sw.n,
        "max_residual_m": float(np.max(sw.residual)),
        "shoulder_deg": [
            float(rad_to_deg(sw.shoulder.min())),
            float(rad_to_deg(sw.shoulder.max())),
        ],
        "elbow_deg": [float(rad_to_deg(sw.elbow.min())), float(rad_to_deg(sw.elbow.max()))],
        "lengths_m": {name: float(v) for name, v in zip(sw.index.fdcs, sw.fdc, strict=True)},
    }


@dataclass(frozen=True)
class Wingbeat:
    """A wingbeat without its linkage: the shoulder and elbow angles over one crank revolution.

    What :func:`compare_wingbeats` reads; a :class:`WingSweep` has the same attributes, and a
    wingbeat target (:class:`aerobat.synthesis.Target`) gives one.

    Attributes
    ----------
    design : str
        Name of the design it comes from.
    crank : (N,) array
        Input crank angle, rad, evenly spaced over one revolution.
    shoulder, elbow : (N,) arrays
        Shoulder and elbow angles, rad, continuous.
    """

    design: str
    crank: np.ndarray
    shoulder: np.ndarray
    elbow: np.ndarray

    @property
    def n(self) -> int:
        """Number of samples N."""
        return self.crank.shape[0]


#: Newton iterations of the sub-sample shift (:func:`wingbeat_errors` with ``refine``)
SHIFT_NEWTON_ITER = 20


def wingbeat_errors(
    sw: WingSweep | Wingbeat, ref: WingSweep | Wingbeat, refine: bool = False
) -> tuple[float, np.ndarray]:
    """The best crank phase shift of one wingbeat against another and the errors after it.

    The traces compared are the shoulder angle θ_s and the absolute radius angle
    θ_r = θ_s + θ_e; ``sw``'s are first moved by whole turns to ``ref``'s means. The shift s
    (``sw`` at crank c against ``ref`` at c − s) minimises the summed mean squared error of both
    traces: over the samples' grid (s = 360° k / N), and with ``refine`` then continuously,
    ``ref`` being read between its samples by trigonometric interpolation (the trace of a
    periodic motion sampled evenly is its Fourier series). The refinement is Newton on the
    correlation of the traces, a trigonometric polynomial in s, from the best grid shift; a
    shift on the grid is kept exactly (the correlation is stationary there).

    Parameters
    ----------
    sw, ref : WingSweep or Wingbeat
        Wingbeats of the same number of samples N, both evenly spaced over a revolution.
    refine : bool
        Refine the shift between grid points (default: the grid's best).

    Returns
    -------
    shift_deg : float
        s in [0, 360), degrees.
    errors_deg : (2, N) array
        θ_s(c) − θ_s,ref(c − s) and θ_r(c) − θ_r,ref(c − s) at ``sw``'s samples, degrees.

    Raises
    ------
    ValueError
        When the wingbeats have different numbers of samples.
    """
    if sw.n != ref.n:
        raise ValueError(f"sweeps of {sw.n} and {ref.n} samples: sweep both with the same points")
    n = sw.n
    a = np.degrees(np.stack([sw.shoulder, sw.shoulder + sw.elbow]))
    b = np.degrees(np.stack([ref.shoulder, ref.shoulder + ref.elbow]))
    a = a + 360.0 * np.round((b.mean(axis=1) - a.mean(axis=1)) / 360.0)[:, None]  # whole turns
    # summed correlation of the traces at every grid shift k: Σ_i a[i] b[i − k] (circular)
    fa, fb = np.fft.rfft(a, axis=1), np.fft.rfft(b, axis=1)
    corr = np.fft.irfft((fa * np.conj(fb)).sum(axis=0), n=n)
    k = int(np.argmax(corr))
    if not refine:
        shifted = np.roll(b, k, axis=1)
        return 360.0 * k / n, a - shifted
    # one-sided weights of the real Fourier series (the Nyquist bin, for even N, counted once)
    j = np.arange(fa.shape[1])
    weight = np.full(j.shape, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    cross = weight * (fa * np.conj(fb)).sum(axis=0)  # C(s) = Re Σ_j cross_j e^{i j s} / N
    step = 2.0 * math.pi / n
    s = k * step
    for _ in range(SHIFT_NEWTON_ITER):
        phase = np.exp(1j * j * s)
        d1 = float(np.real(1j * j * cross * phase).sum())
        d2 = float(np.real(-(j**2) * cross * phase).sum())
        if d2 >= 0.0:  # not a maximum: keep the grid's best
            s = k * step
            break
        ds = -d1 / d2
        s_new = min(max(s + ds, (k - 1) * step), (k + 1) * step)
        if s_new == s:
            break
        s = s_new
    shifted_fb = fb * np.exp(-1j * j * s)[None, :]
    shifted = np.fft.irfft(shifted_fb, n=n, axis=1)
    return math.degrees(s) % 360.0, a - shifted


def compare_wingbeats(
    sw: WingSweep | Wingbeat, ref: WingSweep | Wingbeat, refine: bool = False
) -> dict:
    """How closely one wingbeat follows another: the shoulder angle and the absolute radius
    angle (shoulder + elbow) of ``sw`` against ``ref`` over the revolution, after the crank
    phase shift that minimises their summed mean squared error (:func:`wingbeat_errors`: on
    the samples' grid, or with ``refine`` between them).

    Parameters
    ----------
    sw, ref : WingSweep or Wingbeat
        Wingbeats with the same number of samples, both evenly spaced over a revolution
        (:func:`sweep_wing` with the same ``points``).
    refine : bool
        Refine the shift between the samples' grid points.

    Returns
    -------
    dict
        ``reference`` (design name), ``shift_deg`` (s: ``sw`` at crank c against ``ref`` at
        c − s), ``shoulder_rms_deg``, ``radius_rms_deg``, ``radius_swing_deg`` and
        ``reference_radius_swing_deg`` (peak to peak of the absolute radius angle), degrees.

    Raises
    ------
    ValueError
        When the sweeps have different numbers of samples.
    """
    shift_deg, errors = wingbeat_errors(sw, ref, refine=refine)
    rms = np.sqrt((errors**2).mean(axis=1))
    return {
        "reference": ref.design,
        "shift_deg": shift_deg,
        "shoulder_rms_deg": float(rms[0]),
        "radius_rms_deg": float(rms[1]),
        "radius_swing_deg": float(np.ptp(np.degrees(sw.shoulder + sw.elbow))),
        "reference_radius_swing_deg": float(np.ptp(np.degrees(ref.shoulder + ref.elbow))),
    }


def sweep_signals(sw: WingSweep) -> tuple[dict[str, Signal], dict]:
    """The datasets and file attributes of a sweep's results file (see :func:`aerobat.io.write_h5`).

    Layout (N samples; vectors are (N, 2) in the KS plane, columns body y, body z)::

        crank                      rad   input crank angle
        coordinates/<name>         rad   every link angle of the rigid system (continuous)
                                   m     every FDC length
        joints/<joint>             m     every joint position
        end_effectors/humerus      m     the elbow joint on the humerus
        end_effectors/radius       m     the wing tip on the radius
        shoulder_angle             rad   humerus link angle (unwrapped)
        elbow_angle                rad   radius angle relative to the humerus (unwrapped)
        loop_residual              m     largest loop gap of the ks and rigid systems

    File attributes: ``design``, ``system``, ``points``, ``fdc_names`` and ``fdc_<name>_m`` for
    every FDC, ``elbow_joint``, ``humerus``, ``radius``, ``tip``.
    """
    vec = "KS plane, columns (body y, body z)"
    n_links = len(sw.index.links)
    signals = {"crank": Signal(sw.crank, "rad", "input crank angle")}
    for k, (name, values) in enumerate(sw.coordinates().items()):
        if k < n_links:
            signals[f"coordinates/{name}"] = Signal(
                values, "rad", f"absolute angle of link {sw.index.links[k]} from body +y"
            )
        else:
            signals[f"coordinates/{name}"] = Signal(values, "m", f"length of FDC {name}")
    for joint, path in sw.joint_paths().items():
        signals[f"joints/{joint}"] = Signal(path, "m", f"position of joint {joint}, {vec}")
    signals["end_effectors/humerus"] = Signal(
        sw.humerus_path, "m", f"humerus end effector (joint {sw.elbow_joint}), {vec}"
    )
    signals["end_effectors/radius"] = Signal(
        sw.radius_path, "m", f"radius end effector (point {sw.tip} of {sw.radius}), {vec}"
    )
    signals["shoulder_angle"] = Signal(
        sw.shoulder, "rad", f"shoulder angle: link {sw.humerus} from body +y, unwrapped"
    )
    signals["elbow_angle"] = Signal(
        sw.elbow, "rad", f"elbow angle: link {sw.radius} relative to {sw.humerus}, unwrapped"
    )
    signals["loop_residual"] = Signal(
        sw.residual, "m", "largest loop gap of the ks and rigid systems"
    )
    attrs = {
        "design": sw.design,
        "system": sw.index.system,
        "points": sw.n,
        "fdc_names": list(sw.index.fdcs),
        **{f"fdc_{name}_m": float(v) for name, v in zip(sw.index.fdcs, sw.fdc, strict=True)},
        "elbow_joint": sw.elbow_joint,
        "humerus": sw.humerus,
        "radius": sw.radius,
        "tip": sw.tip,
    }
    return signals, attrs


# ---------------------------------------------------------------------------------------------
# FDC sensitivity (seed Fig. 2D)


@dataclass(frozen=True)
class FdcCase:
    """One FDC at one level, the others nominal, over a crank revolution."""

    fdc: str
    level: str  # one of FDC_LEVELS
    value: float  # m
    sweep: WingSweep


def fdc_sensitivity(wl: WingLinkages, points: int = SWEEP_POINTS) -> dict[str, list[FdcCase]]:
    """Each FDC at its min, nominal and max length (others nominal), over a revolution.

    Returns
    -------
    dict
        FDC name -> its three :class:`FdcCase` in :data:`FDC_LEVELS` order (the nominal sweep
        is computed once and shared).

    Raises
    ------
    LinkageError
        If a design's FDC bound does not assemble over a whole revolution.
    """
    nominal = sweep_wing(wl, points=points)
    out: dict[str, list[FdcCase]] = {}
    for name, f in wl.design.fdcs.items():
        cases = []
        for level in FDC_LEVELS:
            value_mm = getattr(f, f"{level}_mm")
            sw = (
                nominal
                if level == "nominal"
                else sweep_wing(wl, wl.fdc_vector({name: value_mm}), points=points)
            )
            cases.append(FdcCase(name, level, mm_to_m(value_mm), sw))
        out[name] = cases
    return out


# ---------------------------------------------------------------------------------------------
# Geometry for drawing


def link_outlines(index: LinkageIndex, p: np.ndarray) -> dict[str, np.ndarray]:
    """Each link's points at one configuration, ordered around the link for drawing.

    Parameters
    ----------
    index : LinkageIndex
    p : (P, 2) array
        Positions of the packed points (``index.points``), KS plane, m.

    Returns
    -------
    dict
        Link name -> (k, 2) positions, m; for k >= 3 in angular order about their centroid,
        so they outline a convex polygon (ternary links and up).
    """
    out: dict[str, np.ndarray] = {}
    for link in index.links:
        pts = np.array([p[i] for i, (lk, _) in enumerate(index.points) if lk == link])
        if len(pts) >= 3:
            d = pts - pts.mean(axis=0)
            pts = pts[np.argsort(np.arctan2(d[:, 1], d[:, 0]))]
        out[link] = pts
    return out
