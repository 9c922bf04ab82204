"""Animations: the robot as it flew (from a trajectory) and the wingbeat alone (from a design).

Reads results, never recomputes physics: a flight is drawn from the saved samples of a
:class:`aerobat.flight.Trajectory` (body pose, shoulder and elbow angles, crank and FDC lengths,
aero force), the wingbeat from :func:`aerobat.analysis.sweep_wing`. Frames are drawn on an Agg
canvas (no pyplot) and written as MP4 (H.264 through imageio-ffmpeg, whose wheel carries ffmpeg)
or GIF (Pillow), atomically: a failed or interrupted render leaves no file.

The robot (docs/model.md, segment frames; left side σ = +1, the right one mirrored y → −y)::

              LE(f)                      a segment's membrane: points f·l_end + x·e_x of its
      x_B  ^  _____________               frame, the bone from the pivot (f = 0) to the end
           | |             |              (f = 1), x from TE(f) to LE(f) (aerobat.planform);
    bone   o-+------o------+--o tip       the humerus frame turned by R_x(σ θs) about the
      shoulder   elbow       |            shoulder, the radius by R_x(σ (θs + θe)) about the
           |_____________|   |            elbow; the body an ellipsoid about its CoM, a keel
              TE(f)                       from its tail to the shoulders (the KS plane x_ks)

Views are orthographic, in the world frame W (z up; the seed's wind blows along −x, so the
robot flies towards +x through the air)::

    side   screen (x_W, z_W), seen from the robot's right (−y_W)
    front  screen (y_W, z_W), seen from ahead (+x_W)
    top    screen (x_W, y_W), seen from above (+z_W)
    3d     azimuth −60°, elevation 25° (matplotlib's default 3-D view)

Overlapping parts are painted far to near (each part's mean depth along the view direction).
Frames sample the trajectory at ``speed`` × real time: frame k shows the saved sample nearest
to t0 + k · speed / fps, so a window of T seconds gives round(T / speed · fps) frames and the
video lasts T / speed seconds. The cycle-mean aero force is the saved aero force averaged
over one wingbeat centred on the frame's time; its arrow is drawn to the scale of the weight
arrow (m g): an arrow as long as the weight's carries the robot.
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, Polygon

from aerobat import dynamics as dyn
from aerobat import limits
from aerobat.analysis import WingSweep, link_outlines
from aerobat.io import atomic_output
from aerobat.linkage import CONTINUATION_STEP_RAD, Linkage, LinkageError, continue_to
from aerobat.linkage import STATUS_OK as KS_OK
from aerobat.metrics import centred_wingbeat_mean, wingbeat_period_s
from aerobat.planform import Outline
from aerobat.plots.common import (
    DOWNSTROKE_COLOR,
    UPSTROKE_COLOR,
    draw_linkage,
    extent_mm,
    style_plane_axes,
)
from aerobat.units import m_to_mm, mm_to_m, rad_to_deg

VIEWS = ("3d", "side", "front", "top")
FORMATS = ("mp4", "gif")
FPS = 25  # frames per second: a whole number of GIF centiseconds (40 ms) per frame
SPEED = 0.25  # simulated seconds per video second: a 10 Hz wingbeat spans 10 frames at 25 fps
SIZE_PX = (640, 480)  # multiples of 16: H.264's macro block
WINGBEAT_SIZE_PX = (640, 640)
DPI = 100
AZIMUTH_DEG, ELEVATION_DEG = -60.0, 25.0  # the 3-D view
# the body: the 16 g cylinder of Physical.body_inertia_kgm2 (r 25 mm, 100 mm), drawn as an
# ellipsoid about the body origin (its CoM)
BODY_HALF_LENGTH_M = 0.05
BODY_RADIUS_M = 0.025
ELLIPSE_POINTS = 48
WEIGHT_ARROW_REACHES = 0.5  # --forces: the weight arrow's length in robot reaches
FOLLOW_MARGIN = 1.35  # --follow: the view's half-size in robot reaches
FOOTER_PX_PER_CHAR = 5.6  # the footer's 7-point text: wrapped to the frame's width
FOOTER_LINE_PX = 11
GIF_COLORS = 128  # the GIF palette (anti-aliased lines on white need few)
MP4_QUALITY = 7  # imageio-ffmpeg's 0–10 scale (libx264 crf)
LEFT_COLOR, RIGHT_COLOR = "tab:red", "tab:green"  # port and starboard, as navigation lights
MEMBRANE_ALPHA = 0.45
BONE_COLOR = "0.15"
BODY_COLOR = "0.78"
TRAIL_COLOR = "0.55"
KS_COLOR = "0.35"
AERO_COLOR = "tab:purple"
WEIGHT_COLOR = "0.45"
#: every colour the animations draw with (each gets GIF palette entries of its own)
KEY_COLORS = (
    LEFT_COLOR,
    RIGHT_COLOR,
    BONE_COLOR,
    BODY_COLOR,
    TRAIL_COLOR,
    KS_COLOR,
    AERO_COLOR,
    WEIGHT_COLOR,
    DOWNSTROKE_COLOR,
    UPSTROKE_COLOR,
    "k",
    "tab:green",
    "0.3",
    "0.75",
)
KEY_BLENDS = (1.0, 0.7, MEMBRANE_ALPHA, 0.25)  # the colours' opacities over white


class AnimationError(ValueError):
    """An animation that cannot be made as asked (format, view, size, missing package)."""


# ---------------------------------------------------------------------------------------------
# Input checks (before any work)


def check_animation_path(path: str | os.PathLike) -> str:
    """The format (``"mp4"`` or ``"gif"``) of an animation file from its suffix.

    Raises
    ------
    AnimationError
        For any other suffix, or for .mp4 without the optional imageio-ffmpeg package.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise AnimationError(
            f"{path}: cannot write an animation as {path.suffix or 'a file without a suffix'}; "
            "use .mp4 or .gif"
        )
    if fmt == "mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise AnimationError(
                f"{path}: MP4 needs the optional imageio-ffmpeg package: "
                "pip install 'aerobat[anim]' (or write a .gif)"
            ) from None
    return fmt


def check_view(view: str) -> str:
    """``view`` if it is one of :data:`VIEWS`; raises AnimationError otherwise."""
    if view not in VIEWS:
        raise AnimationError(f"unknown view {view!r}: use one of {', '.join(VIEWS)}")
    return view


def check_size(size_px: tuple[int, int]) -> tuple[int, int]:
    """(width, height) in pixels, multiples of 16 (H.264 macro blocks), at least 160 × 160."""
    w, h = (int(v) for v in size_px)
    if w % 16 or h % 16 or w < 160 or h < 160:
        raise AnimationError(
            f"size {w}x{h} px: width and height must be multiples of 16, at least 160 "
            f"(e.g. {SIZE_PX[0]}x{SIZE_PX[1]})"
        )
    limits.check_frame_size(w, h)
    return w, h


def _check_rate(fps: float, speed: float) -> None:
    limits.check_fps(fps, "fps")
    if not (math.isfinite(speed) and speed > 0):
        raise AnimationError(f"speed {speed!r}: must be positive (simulated s per video s)")


def frame_count(t: np.ndarray, fps: float, speed: float, t_start=None, t_end=None) -> float:
    """Frames of the window [t_start, t_end] of samples at times t (s): max(1, round((t_end −
    t_start) / speed · fps)), as a float (it may be huge: :func:`check_frame_count`).

    Raises
    ------
    AnimationError
        For a flight without samples, or a window outside the samples or empty (naming the
        window as given).
    """
    _check_rate(fps, speed)
    if len(t) == 0:
        raise AnimationError("the flight has no samples: nothing to animate")
    first, last = float(t[0]), float(t[-1])
    t0 = first if t_start is None else float(t_start)
    t1 = last if t_end is None else min(float(t_end), last)
    if not first <= t0 <= last or (t1 <= t0 and last > first):
        given = f"[{'start' if t_start is None else f'{t_start:g}'}, " + (
            "end]" if t_end is None else f"{t_end:g}]"
        )
        raise AnimationError(
            f"time window {given} s is empty or outside the flight ({first:g}–{last:g} s)"
        )
    n = (t1 - t0) / speed * fps
    return max(1.0, float(round(n))) if math.isfinite(n) else math.inf


def check_frame_count(frames: float, size_px, gif: bool, what: str, way_out: str) -> int:
    """``frames`` within :data:`aerobat.limits.MAX_FRAMES` and, for a GIF (held in memory until
    written), :data:`aerobat.limits.MAX_MEMORY_BYTES`."""
    w, h = size_px
    limits.check_frame_size(w, h)
    return limits.check_frames(frames, w, h, gif, what=what, way_out=way_out)


# ---------------------------------------------------------------------------------------------
# Geometry (numpy, SI)


@dataclass(frozen=True)
class RobotShape:
    """What the drawing needs of a packed design: the left side's geometry (SI, B and segment
    frames; the right side is its mirror image).

    Attributes
    ----------
    p_shoulder_B : (3,) array
        Left shoulder in B, m (its x is the KS plane's, x_ks).
    l_elbow : (3,) array
        Elbow in the humerus frame, m: the humerus span vector.
    l_tip : (3,) array
        Tip in the radius frame, m: the radius span vector.
    membranes : tuple of (K, 3) arrays
        Humerus and radius membrane polygons in their segment frames, m: LE from pivot to
        end, then TE back.
    ks : Linkage or None
        The massless KS, to draw its links (None: not drawn).
    reach_m : float
        Largest distance of any drawn point from the body origin, m.
    weight_N : float
        Robot weight m g.
    flap_hz : float
    """

    p_shoulder_B: np.ndarray
    l_elbow: np.ndarray
    l_tip: np.ndarray
    membranes: tuple[np.ndarray, np.ndarray]
    ks: Linkage | None
    reach_m: float
    weight_N: float
    flap_hz: float

    @classmethod
    def from_packed(cls, packed) -> RobotShape:
        """From a :class:`aerobat.sim.Packed` model (its FDC references shape the segments)."""
        m, settings = packed.model, packed.settings
        ph = settings.physical
        p_s = m.vec[dyn.V_P_SHOULDER].copy()
        l_e = m.vec[dyn.V_L_ELBOW].copy()
        l_t = m.vec[dyn.V_L_TIP].copy()
        membranes = tuple(
            membrane_polygon(
                Outline(
                    np.asarray(seg.span_fraction, float),
                    mm_to_m(np.asarray(seg.leading_edge_mm, float)),
                    mm_to_m(np.asarray(seg.trailing_edge_mm, float)),
                ),
                end,
            )
            for seg, end in zip(
                settings.planform.outlines_mm(1000.0 * ph.chord_m), (l_e, l_t), strict=True
            )
        )
        # the farthest point: any membrane corner of the outstretched wing, or the body
        span = np.hypot(l_e[1], l_e[2]) + np.hypot(l_t[1], l_t[2])
        chord = max(float(np.max(np.abs(poly[:, 0]))) for poly in membranes)
        reach = math.hypot(abs(p_s[0]) + chord, np.hypot(p_s[1], p_s[2]) + span)
        mass = ph.body_mass_kg + 2 * (ph.humerus_mass_kg + ph.radius_mass_kg)
        return cls(
            p_shoulder_B=p_s,
            l_elbow=l_e,
            l_tip=l_t,
            membranes=membranes,
            ks=packed.ks_linkage,
            reach_m=max(reach, BODY_HALF_LENGTH_M),
            weight_N=mass * ph.g_m_s2,
            flap_hz=settings.control.flap_hz,
        )


def membrane_polygon(outline: Outline, l_end: np.ndarray) -> np.ndarray:
    """A segment's membrane outline (2K, 3) in its frame, m: LE(f) from f = 0 to 1, then TE
    back (points f·l_end + x·e_x, aerobat.planform)."""
    f = outline.f[:, None]
    le = f * l_end + outline.le[:, None] * np.array([1.0, 0.0, 0.0])
    te = f * l_end + outline.te[:, None] * np.array([1.0, 0.0, 0.0])
    return np.vstack([le, te[::-1]])


def _rot_x(phi: float, p: np.ndarray) -> np.ndarray:
    """R_x(φ) p for points p (..., 3)."""
    c, s = math.cos(phi), math.sin(phi)
    out = p.copy()
    out[..., 1] = c * p[..., 1] - s * p[..., 2]
    out[..., 2] = s * p[..., 1] + c * p[..., 2]
    return out


def _mirror(p: np.ndarray, sigma: float) -> np.ndarray:
    """M_σ p = (p_x, σ p_y, p_z)."""
    out = np.array(p, dtype=float, copy=True)
    out[..., 1] *= sigma
    return out


@dataclass(frozen=True)
class WingPose:
    """Both wings at one instant, in B (m): side 0 left, 1 right.

    Attributes
    ----------
    bones : (2, 3, 3) array
        Shoulder, elbow and tip of each side.
    membranes : list of list of (K, 3) arrays
        ``membranes[side][seg]``: humerus (0) and radius (1) membrane polygons.
    """

    bones: np.ndarray
    membranes: list[list[np.ndarray]]


def wing_pose(shape: RobotShape, theta: np.ndarray) -> WingPose:
    """The wings in B at joint angles theta = [θsL, θeL, θsR, θeR] (rad), docs/model.md:
    r = M_σ p_S + R_x(σθs) M_σ a + R_x(σ(θs + θe)) M_σ b."""
    bones = np.empty((2, 3, 3))
    membranes = []
    for side, sigma in enumerate((1.0, -1.0)):
        phi_h = sigma * theta[2 * side]
        phi_r = sigma * (theta[2 * side] + theta[2 * side + 1])
        shoulder = _mirror(shape.p_shoulder_B, sigma)
        elbow = shoulder + _rot_x(phi_h, _mirror(shape.l_elbow, sigma))
        tip = elbow + _rot_x(phi_r, _mirror(shape.l_tip, sigma))
        bones[side] = shoulder, elbow, tip
        membranes.append(
            [
                shoulder + _rot_x(phi_h, _mirror(shape.membranes[0], sigma)),
                elbow + _rot_x(phi_r, _mirror(shape.membranes[1], sigma)),
            ]
        )
    return WingPose(bones, membranes)


class KsTracker:
    """The KS of both sides, followed from frame to frame along the design's branch.

    The first frame assembles each side at its crank angle and FDC lengths
    (``Linkage.assemble``); later frames continue from the last one
    (``linkage.continue_to``), ten times cheaper than assembling from the reference. A side
    that cannot be followed (it moved in flight through the integrated state; a static
    continuation may stop at a toggle point) is left out of that frame and assembled afresh at
    the next.
    """

    def __init__(self, shape: RobotShape):
        self.shape = shape
        self.last: list[tuple | None] = [None, None]

    def _follow(self, side: int, crank: float, fdc: np.ndarray) -> np.ndarray | None:
        lk = self.shape.ks
        last = self.last[side]
        if last is not None:
            q, status, _ = continue_to(
                lk.packed, last[0], last[1], last[2], crank, fdc, CONTINUATION_STEP_RAD
            )
            if status == KS_OK:
                self.last[side] = (q, crank, fdc)
                return q
        try:
            q = lk.assemble(crank, fdc)
        except LinkageError:
            self.last[side] = None
            return None
        self.last[side] = (q, crank, fdc)
        return q

    def segments_B(self, crank: np.ndarray, fdc: np.ndarray) -> np.ndarray:
        """The KS links of both sides as line segments (S, 2, 3) in B, m; a link with three or
        more points as its outline.

        Parameters
        ----------
        crank : (2,) array
            Crank angles (left, right), rad, continuous.
        fdc : (2, n_f) array
            FDC lengths, m.
        """
        lk = self.shape.ks
        x_ks = self.shape.p_shoulder_B[0]
        segments = []
        for side, sigma in enumerate((1.0, -1.0)):
            q = self._follow(side, float(crank[side]), np.array(fdc[side], dtype=float))
            if q is None:
                continue
            p = lk.points(q)[0]
            for pts in link_outlines(lk.index, p).values():
                ring = np.vstack([pts, pts[:1]]) if len(pts) >= 3 else pts
                b = np.column_stack([np.full(len(ring), x_ks), sigma * ring[:, 0], ring[:, 1]])
                segments.extend(np.stack([b[:-1], b[1:]], axis=1))
        return np.array(segments) if segments else np.zeros((0, 2, 3))


# ---------------------------------------------------------------------------------------------
# The camera


def view_basis(view: str) -> np.ndarray:
    """Rows (3, 3): the world directions of screen right, screen up and towards the viewer
    (right × up = towards the viewer: a right-handed screen)."""
    check_view(view)
    if view == "side":
        right, up = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    elif view == "front":
        right, up = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    elif view == "top":
        right, up = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    else:
        az, el = math.radians(AZIMUTH_DEG), math.radians(ELEVATION_DEG)
        out = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        right = np.array([-math.sin(az), math.cos(az), 0.0])
        up = np.cross(out, right)
    return np.array([right, up, np.cross(right, up)])


AXIS_LABELS = {
    "side": ("world x (m)", "world z (m)"),
    "front": ("world y (m)", "world z (m)"),
    "top": ("world x (m)", "world y (m)"),
}


# ---------------------------------------------------------------------------------------------
# One frame


@dataclass(frozen=True)
class FrameState:
    """What one frame shows (SI, W unless noted).

    Attributes
    ----------
    t : float
        Time, s.
    x_W : (3,) array
        Body CoM position.
    R_WB : (3, 3) array
    theta : (4,) array
        [θsL, θeL, θsR, θeR], rad.
    v_W : (3,) array
        Body velocity, m/s.
    pitch : float
        rad, positive nose-down.
    trail_W : (k, 3) array
        The body's path so far.
    aero_W : (3,) array or None
        Cycle-mean aero force, N (None: no force arrows).
    crank : (2,) array or None
        Crank angles (left, right), rad (None: no KS links).
    fdc : (2, n_f) array or None
        FDC lengths, m.
    """

    t: float
    x_W: np.ndarray
    R_WB: np.ndarray
    theta: np.ndarray
    v_W: np.ndarray
    pitch: float
    trail_W: np.ndarray
    aero_W: np.ndarray | None = None
    crank: np.ndarray | None = None
    fdc: np.ndarray | None = None


def _body_outline_B() -> np.ndarray:
    """The body ellipsoid's principal semi-axes as the columns of diag(a, b, b) (3, 3)."""
    return np.diag([BODY_HALF_LENGTH_M, BODY_RADIUS_M, BODY_RADIUS_M])


def projected_ellipse(center_s: np.ndarray, a_s: np.ndarray) -> np.ndarray:
    """The outline (ELLIPSE_POINTS, 2) of the ellipsoid {c + A u : |u| ≤ 1} seen through a
    projection: with A_s (2, 3) the projected map, the outline is L (cos t, sin t), L L^T =
    A_s A_s^T (Cholesky)."""
    gram = a_s @ a_s.T + 1e-18 * np.eye(2)
    low = np.linalg.cholesky(gram)
    t = np.linspace(0.0, 2 * math.pi, ELLIPSE_POINTS, endpoint=False)
    return center_s + (low @ np.array([np.cos(t), np.sin(t)])).T


class RobotRenderer:
    """An Agg figure with the robot's artists, updated in place frame by frame.

    Parameters
    ----------
    shape : RobotShape
    view : str
        One of :data:`VIEWS`.
    limits : ((x0, x1), (y0, y1)) or None
        Fixed screen limits, m (None: follow the body).
    size_px : (int, int)
    title : str
        A line at the bottom of every frame.
    forces, links : bool
        Draw the force arrows, the KS links.
    """

    def __init__(
        self,
        shape: RobotShape,
        view: str = "3d",
        limits=None,
        size_px: tuple[int, int] = SIZE_PX,
        title: str = "",
        forces: bool = False,
        links: bool = False,
        pitch_ref: float | None = None,
        speed: float | None = None,
    ):
        self.shape = shape
        self.view = check_view(view)
        self.basis = view_basis(view)
        self.limits = limits
        self.size_px = check_size(size_px)
        self.forces = forces
        self.links = links and shape.ks is not None
        self.pitch_ref = pitch_ref
        self.speed = speed
        w, h = self.size_px
        self.fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        footer = title
        if forces:
            footer += ("\n" if footer else "") + (
                "arrows: cycle-mean aero force (purple), weight m g (grey), to scale"
            )
        chars = int(w / FOOTER_PX_PER_CHAR)
        footer = "\n".join(textwrap.fill(line, chars) for line in footer.splitlines())
        if view == "3d":
            ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
        else:
            # margins in pixels: tick labels and axis labels, and the footer's lines below
            left, right, top = 62, 12, 8
            bottom = 46 + FOOTER_LINE_PX * (footer.count("\n") + 1)
            ax = self.fig.add_axes(
                (left / w, bottom / h, 1 - (left + right) / w, 1 - (bottom + top) / h)
            )
            ax.set_xlabel(AXIS_LABELS[view][0], fontsize=8)
            ax.set_ylabel(AXIS_LABELS[view][1], fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, color="0.92", lw=0.6)
            ax.set_axisbelow(True)
        ax.set_aspect("equal", adjustable="datalim")
        self.ax = ax
        self.trail = ax.plot([], [], color=TRAIL_COLOR, lw=1.0, zorder=1)[0]
        self.body = Polygon(
            np.zeros((3, 2)), closed=True, fc=BODY_COLOR, ec=BONE_COLOR, lw=0.8, zorder=3
        )
        ax.add_patch(self.body)
        self.nose = ax.plot([], [], "o", color=BONE_COLOR, ms=3.5, zorder=3)[0]
        self.keel = ax.plot([], [], color=BONE_COLOR, lw=1.6, zorder=3)[0]
        self.membranes = []
        self.bones = []
        for color in (LEFT_COLOR, RIGHT_COLOR):
            for _ in range(2):
                patch = Polygon(
                    np.zeros((3, 2)),
                    closed=True,
                    fc=color,
                    ec=color,
                    alpha=MEMBRANE_ALPHA,
                    lw=0.8,
                    zorder=2,
                )
                ax.add_patch(patch)
                self.membranes.append(patch)
            self.bones.append(
                ax.plot([], [], color=BONE_COLOR, lw=2.2, solid_capstyle="round", zorder=4)[0]
            )
        self.ks_lines = None
        self.ks = KsTracker(shape) if self.links else None
        if self.links:
            self.ks_lines = LineCollection([], colors=KS_COLOR, linewidths=0.9, zorder=4)
            ax.add_collection(self.ks_lines)
        self.arrows = []
        if forces:
            for color in (AERO_COLOR, WEIGHT_COLOR):
                arrow = FancyArrowPatch(
                    (0, 0), (0, 0), arrowstyle="-|>", mutation_scale=12, color=color, lw=1.8
                )
                arrow.set_zorder(50)
                ax.add_patch(arrow)
                self.arrows.append(arrow)
        self.text = ax.text(
            0.015,
            0.985,
            "",
            transform=ax.transAxes,
            va="top",
            ha="left",
            fontsize=8,
            family="monospace",
            zorder=100,
            bbox={"fc": "white", "ec": "none", "alpha": 0.75, "pad": 2},
        )
        self.fig.text(0.01, 0.01, footer, fontsize=7, color="0.3", va="bottom")
        if view == "3d":
            self._draw_triad()
        if limits is not None:
            self._set_limits(*limits)

    # -- drawing helpers --------------------------------------------------------------------

    def project(self, p_W: np.ndarray) -> np.ndarray:
        """Screen coordinates (..., 2), m."""
        return np.asarray(p_W) @ self.basis[:2].T

    def depth(self, p_W: np.ndarray) -> float:
        """Mean distance towards the viewer, m (larger is nearer)."""
        return float(np.mean(np.asarray(p_W).reshape(-1, 3) @ self.basis[2]))

    def _set_limits(self, xlim, ylim) -> None:
        # equal aspect: widen the shorter side to the figure's aspect ratio
        w, h = self.size_px
        bbox = self.ax.get_position()
        aspect = (h * bbox.height) / (w * bbox.width)
        cx, cy = 0.5 * (xlim[0] + xlim[1]), 0.5 * (ylim[0] + ylim[1])
        half_x = 0.5 * (xlim[1] - xlim[0])
        half_y = 0.5 * (ylim[1] - ylim[0])
        half_x = max(half_x, half_y / aspect)
        half_y = half_x * aspect
        self.ax.set_xlim(cx - half_x, cx + half_x)
        self.ax.set_ylim(cy - half_y, cy + half_y)

    def _draw_triad(self) -> None:
        """World axes in the bottom-right corner of the 3-D view."""
        origin = np.array([0.9, 0.12])
        for k, name in enumerate("xyz"):
            d = self.basis[:2, k] * 0.06
            self.fig.add_artist(
                FancyArrowPatch(
                    origin,
                    origin + d,
                    transform=self.fig.transFigure,
                    arrowstyle="-|>",
                    mutation_scale=8,
                    color="0.3",
                    lw=1.0,
                )
            )
            self.fig.text(*(origin + 1.35 * d), name, fontsize=7, color="0.3", ha="center")

    # -- one frame ---------------------------------------------------------------------------

    def update(self, s: FrameState) -> None:
        """Move every artist to the state s."""
        r_wb, x_w = s.R_WB, s.x_W

        def to_w(p_b):
            return x_w + np.asarray(p_b) @ r_wb.T

        pose = wing_pose(self.shape, s.theta)
        depths = []
        self.trail.set_data(*self.project(s.trail_W).T)
        # the body: its projected ellipsoid, the nose, the keel to the shoulders
        a_w = r_wb @ _body_outline_B()
        self.body.set_xy(projected_ellipse(self.project(x_w), self.basis[:2] @ a_w))
        depths.append((self.body, self.depth(x_w)))
        nose = self.project(to_w([BODY_HALF_LENGTH_M, 0.0, 0.0]))
        self.nose.set_data([nose[0]], [nose[1]])
        depths.append((self.nose, self.depth(to_w([BODY_HALF_LENGTH_M, 0.0, 0.0]))))
        sh = pose.bones[:, 0]
        keel_b = np.array([sh[0], [-BODY_HALF_LENGTH_M, 0.0, 0.0], sh[1]])
        self.keel.set_data(*self.project(to_w(keel_b)).T)
        depths.append((self.keel, self.depth(to_w(keel_b))))
        for side in range(2):
            for seg in range(2):
                poly_w = to_w(pose.membranes[side][seg])
                patch = self.membranes[2 * side + seg]
                patch.set_xy(self.project(poly_w))
                depths.append((patch, self.depth(poly_w)))
            bone_w = to_w(pose.bones[side])
            self.bones[side].set_data(*self.project(bone_w).T)
            depths.append((self.bones[side], self.depth(bone_w) + 1e-4))
        if self.ks_lines is not None and s.crank is not None and s.fdc is not None:
            segs_b = self.ks.segments_B(s.crank, s.fdc)
            if len(segs_b):
                segs_w = to_w(segs_b.reshape(-1, 3)).reshape(segs_b.shape)
                self.ks_lines.set_segments(list(self.project(segs_w)))
                depths.append((self.ks_lines, self.depth(segs_w) + 2e-4))
            else:
                self.ks_lines.set_segments([])
        # painter's order: far to near
        for rank, (artist, _) in enumerate(sorted(depths, key=lambda item: item[1])):
            artist.set_zorder(2 + 0.01 * rank)
        if self.forces and s.aero_W is not None:
            # the weight arrow half the robot's reach long
            scale = WEIGHT_ARROW_REACHES * self.shape.reach_m / self.shape.weight_N
            c = self.project(x_w)
            self.arrows[0].set_positions(c, c + self.project(scale * s.aero_W))
            weight = np.array([0.0, 0.0, -self.shape.weight_N])
            self.arrows[1].set_positions(c, c + self.project(scale * weight))
        if self.limits is None:
            c = self.project(x_w)
            half = FOLLOW_MARGIN * self.shape.reach_m
            self._set_limits((c[0] - half, c[0] + half), (c[1] - half, c[1] + half))
        speed = float(np.linalg.norm(s.v_W))
        ref = "" if self.pitch_ref is None else f" (ref {rad_to_deg(self.pitch_ref):.0f}°)"
        # asin(−R[2, 0]) cannot tell a robot pitched past 90° from an upright one: say so
        ref += ", body inverted" if r_wb[2, 2] < 0.0 else ", nose-down +"
        rate = "" if self.speed is None else f"   ×{self.speed:g} real time"
        self.text.set_text(
            f"t = {s.t:6.3f} s{rate}\n"
            f"pitch θ = {rad_to_deg(s.pitch):6.1f}°{ref}\n"
            f"|v| = {speed:5.2f} m/s  "
            f"(x {s.v_W[0]:+.2f}, y {s.v_W[1]:+.2f}, z {s.v_W[2]:+.2f})"
        )

    def render(self, s: FrameState) -> np.ndarray:
        """The frame (h, w, 3) uint8 RGB of the state s."""
        self.update(s)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


# ---------------------------------------------------------------------------------------------
# Writers


class GifPalette:
    """One palette for every frame of a GIF: white (the background), the drawing's colours
    (:data:`KEY_COLORS`) and their blends with white (anti-aliased edges, translucent
    membranes), then the first frame's most common other colours by Pillow's median cut. Every
    pixel takes its nearest palette colour, exactly (Pillow's own mapping onto a given palette
    is approximate: it would tint the white background). A shared palette makes the file
    about a third smaller than a palette per frame, and colours that appear only later (the
    upstroke's) are in it from the start."""

    def __init__(self, first: np.ndarray):
        from matplotlib.colors import to_rgb
        from PIL import Image

        keys = np.array([to_rgb(c) for c in KEY_COLORS])
        blends = [1.0 - a * (1.0 - keys) for a in KEY_BLENDS]  # a of the colour over white
        fixed = np.round(255 * np.vstack([[1.0, 1.0, 1.0], *blends])).astype(np.int32)
        fixed = np.unique(fixed, axis=0)
        q = Image.fromarray(first).quantize(
            colors=GIF_COLORS - len(fixed), dither=Image.Dither.NONE
        )
        n = int(np.asarray(q).max()) + 1
        rgb = np.array(q.getpalette()[: 3 * n], dtype=np.int32).reshape(n, 3)
        self.colors = np.vstack([fixed, rgb])
        self._lut = np.full(1 << 24, 255, dtype=np.uint8)  # 24-bit colour -> index (255: new)

    def indices(self, frame: np.ndarray) -> np.ndarray:
        """Palette indices (h, w) uint8 of a frame (h, w, 3) uint8."""
        f = frame.astype(np.int32)
        key = (f[..., 0] << 16) | (f[..., 1] << 8) | f[..., 2]
        idx = self._lut[key]
        new = np.unique(key[idx == 255])
        if new.size:
            rgb = np.stack([(new >> 16) & 255, (new >> 8) & 255, new & 255], axis=-1)
            dist = np.sum((rgb[:, None, :] - self.colors[None, :, :]) ** 2, axis=-1)
            self._lut[new] = np.argmin(dist, axis=1)
            idx = self._lut[key]
        return idx

    def image(self, frame: np.ndarray):
        """The frame as a Pillow "P" image on this palette."""
        from PIL import Image

        h, w = frame.shape[:2]
        img = Image.frombytes("P", (w, h), self.indices(frame).tobytes())
        img.putpalette(self.colors.astype(np.uint8).ravel().tolist())
        return img


@contextmanager
def frame_writer(
    path: str | os.PathLike, fps: float, size_px: tuple[int, int], overwrite: bool = True
) -> Iterator:
    """A function ``write(frame)`` for (h, w, 3) uint8 frames, writing ``path`` (.mp4 or .gif)
    atomically when the block ends without an error (nothing is left behind otherwise)."""
    fmt = check_animation_path(path)
    w, h = check_size(size_px)
    with atomic_output(path, overwrite=overwrite) as tmp:
        if fmt == "mp4":
            import imageio_ffmpeg

            gen = imageio_ffmpeg.write_frames(
                str(tmp),
                (w, h),
                fps=fps,
                codec="libx264",
                quality=MP4_QUALITY,
                macro_block_size=16,
                ffmpeg_log_level="error",
                output_params=["-f", "mp4", "-movflags", "+faststart"],
            )
            gen.send(None)
            try:
                yield lambda frame: gen.send(np.ascontiguousarray(frame))
            finally:
                gen.close()
        else:
            frames: list = []
            palette: list = []

            def add(frame):
                if not palette:
                    palette.append(GifPalette(frame))
                frames.append(palette[0].image(frame))

            yield add
            if not frames:
                raise AnimationError(f"{path}: no frames to write")
            frames[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=frames[1:],
                duration=round(1000.0 / fps),
                loop=0,
                disposal=1,
                optimize=False,
            )


# ---------------------------------------------------------------------------------------------
# A flight


def frame_times(t: np.ndarray, fps: float, speed: float, t_start=None, t_end=None) -> np.ndarray:
    """Times (n,) of the frames of the window [t_start, t_end] of samples at times t (s):
    n = max(1, round((t_end − t_start) / speed · fps)), spaced speed / fps.

    Raises
    ------
    AnimationError
        For a window outside the samples or empty.
    """
    n = frame_count(t, fps, speed, t_start, t_end)
    limits.refuse_above(
        n,
        "MAX_FRAMES",
        unit="frames",
        what=f"speed {speed:g} at fps {fps:g}",
        way_out="give a larger speed, a lower fps or a shorter window",
    )
    t0 = float(t[0]) if t_start is None else float(t_start)
    return t0 + np.arange(int(n)) * (speed / fps)


def nearest_samples(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index (n,) of the sample of t (N,), increasing, nearest to each time."""
    hi = np.clip(np.searchsorted(t, times), 1, len(t) - 1) if len(t) > 1 else np.zeros(len(times))
    hi = hi.astype(int)
    if len(t) == 1:
        return hi
    lo = hi - 1
    return np.where(np.abs(times - t[lo]) <= np.abs(t[hi] - times), lo, hi)


def _design_of(traj):
    from aerobat.design import load_design
    from aerobat.design.loader import design_from_dict

    if traj.design_json:
        import json

        return design_from_dict(json.loads(traj.design_json), where=f"design {traj.design}")
    return load_design(traj.design)


def flight_title(traj) -> str:
    """The footer line of a flight animation: design, controller, frequency, wind, status."""
    c = traj.settings.control
    loop = {
        "open": "open loop",
        "pitch": "pitch stabiliser (seed eq. 22)",
        "attitude": "attitude law (per-wing FDCs)",
    }.get(c.controller, c.controller)
    wind = ", ".join(f"{w:g}" for w in traj.settings.aero.wind_m_s)
    status = "" if traj.ok else f" — FAILED {traj.reason}"
    return f"{traj.design}: {loop}, {c.flap_hz:g} Hz, wind [{wind}] m/s{status}"


def animate_trajectory(
    traj,
    out: str | os.PathLike,
    fps: float = FPS,
    speed: float = SPEED,
    view: str = "3d",
    follow: bool = False,
    forces: bool = False,
    links: bool = False,
    t_start: float | None = None,
    t_end: float | None = None,
    size_px: tuple[int, int] = SIZE_PX,
    progress: Callable[[float], None] | None = None,
    overwrite: bool = True,
) -> Path:
    """Render a flight to an MP4 or GIF file (by the suffix of ``out``).

    Parameters
    ----------
    traj : Trajectory
        A flight (:func:`aerobat.flight.simulate` or ``Trajectory.load``).
    out
        ``.mp4`` or ``.gif``; written atomically, parents created (replaced if ``overwrite``).
    fps
        Frames per video second.
    speed
        Simulated seconds per video second (0.25: four times slower than real time).
    view
        One of :data:`VIEWS`.
    follow
        Keep the body in the middle of the frame (else one fixed frame for the whole flight).
    forces
        Draw the cycle-mean aero force and the weight as arrows from the CoM.
    links
        Draw the KS links (each side assembled at its crank angle and FDC lengths).
    t_start, t_end
        The window of the flight to show, s (default: all of it).
    size_px
        (width, height), multiples of 16.
    progress
        Called with the fraction of frames done (0…1).
    overwrite
        Replace an existing file (else :class:`aerobat.io.OutputExistsError`).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    AnimationError
        For an unknown view, a suffix other than .mp4/.gif, a bad size, fps, speed or window.
    aerobat.limits.LimitError
        For more frames, or a GIF of more memory, than :mod:`aerobat.limits` allows.
    """
    from aerobat import sim as S

    fmt = check_animation_path(out)
    check_view(view)
    check_size(size_px)
    d = traj.data
    t = d["t"]
    n = frame_count(t, fps, speed, t_start, t_end)
    check_frame_count(
        n,
        size_px,
        fmt == "gif",
        what=f"speed {speed:g} at fps {fps:g}",
        way_out="give a larger speed, a lower fps or a shorter window",
    )
    times = frame_times(t, fps, speed, t_start, t_end)
    idx = nearest_samples(t, times)
    shape = RobotShape.from_packed(S.pack_model(_design_of(traj), traj.settings))
    renderer = RobotRenderer(
        shape,
        view=view,
        limits=None if follow else _fixed_limits(view, d["x_W"][idx], shape.reach_m),
        size_px=size_px,
        title=flight_title(traj),
        forces=forces,
        links=links,
        pitch_ref=(
            math.radians(traj.settings.control.pitch_ref_deg)
            if traj.settings.control.controller == "pitch"
            else None
        ),
        speed=speed,
    )
    period = wingbeat_period_s(shape.flap_hz)
    aero = centred_wingbeat_mean(t, d["aero_force_W"], period, t[idx]) if forces else None
    start = int(idx[0])
    with frame_writer(out, fps, size_px, overwrite=overwrite) as write:
        for k, i in enumerate(idx):
            state = FrameState(
                t=float(t[i]),
                x_W=d["x_W"][i],
                R_WB=d["R_WB"][i],
                theta=np.array(
                    [
                        d["theta_shoulder"][i, 0],
                        d["theta_elbow"][i, 0],
                        d["theta_shoulder"][i, 1],
                        d["theta_elbow"][i, 1],
                    ]
                ),
                v_W=d["v_W"][i],
                pitch=float(d["pitch"][i]),
                trail_W=d["x_W"][start : i + 1],
                aero_W=None if aero is None else aero[k],
                crank=d["crank_angle"][i] if links else None,
                fdc=d["fdc_length"][i] if links else None,
            )
            write(renderer.render(state))
            if progress is not None:
                progress((k + 1) / len(idx))
    return Path(out)


def _fixed_limits(view: str, x_w: np.ndarray, reach: float):
    """Screen limits enclosing a path (n, 3) and the robot's reach around it."""
    basis = view_basis(view)
    xy = x_w @ basis[:2].T
    lo, hi = xy.min(axis=0) - 1.1 * reach, xy.max(axis=0) + 1.1 * reach
    return (lo[0], hi[0]), (lo[1], hi[1])


# ---------------------------------------------------------------------------------------------
# The wingbeat alone (seed Fig. 2C as motion)


def animate_wingbeat(
    sw: WingSweep,
    out: str | os.PathLike,
    fps: float = FPS,
    cycles: int = 1,
    size_px: tuple[int, int] = WINGBEAT_SIZE_PX,
    progress: Callable[[float], None] | None = None,
    overwrite: bool = True,
) -> Path:
    """One frame per sample of a crank revolution (:func:`aerobat.analysis.sweep_wing`): the
    linkage in the KS plane (mm), the elbow and tip paths, and below it the shoulder and elbow
    angles with the crank angle marked; the wing is coloured by stroke (downstroke: the shoulder
    angle falling), as :func:`aerobat.plots.wingbeat.wingbeat_figure`.

    Parameters
    ----------
    sw : WingSweep
    out
        ``.mp4`` or ``.gif``.
    fps
        Frames per second (one frame per sweep sample).
    cycles
        Revolutions shown (≥ 1).

    Raises
    ------
    AnimationError
        For a suffix other than .mp4/.gif, a bad size, fps or cycle count.
    aerobat.limits.LimitError
        For more frames, or a GIF of more memory, than :mod:`aerobat.limits` allows.
    """
    fmt = check_animation_path(out)
    w, h = check_size(size_px)
    _check_rate(fps, 1.0)
    if cycles < 1:
        raise AnimationError(f"cycles {cycles}: show at least one revolution")
    check_frame_count(
        sw.n * cycles,
        (w, h),
        fmt == "gif",
        what=f"cycles {cycles} of {sw.n} frames",
        way_out="give fewer cycles or fewer samples per revolution",
    )
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.1, 0.36, 0.86, 0.53))
    ax_angles = fig.add_axes((0.1, 0.07, 0.86, 0.2))
    xlim, ylim = extent_mm([sw.p])
    tip_mm, elbow_mm = m_to_mm(sw.radius_path), m_to_mm(sw.humerus_path)
    crank_deg = rad_to_deg(sw.crank)
    ax_angles.plot(crank_deg, rad_to_deg(sw.shoulder), color="k", lw=1.4, label="shoulder θ_s")
    ax_angles.plot(crank_deg, rad_to_deg(sw.elbow), color="tab:green", lw=1.4, label="elbow θ_e")
    ax_angles.set_xlim(crank_deg[0], crank_deg[0] + 360.0)
    ax_angles.set_xlabel("crank angle (deg)", fontsize=8)
    ax_angles.set_ylabel("angle (deg)", fontsize=8)
    ax_angles.tick_params(labelsize=7)
    ax_angles.grid(True, color="0.9", lw=0.6)
    ax_angles.legend(fontsize=7, loc="upper right")
    cursor = ax_angles.axvline(crank_deg[0], color="0.3", lw=1.0)
    fdcs = ", ".join(f"{n} {m_to_mm(v):.2f}" for n, v in zip(sw.index.fdcs, sw.fdc, strict=True))
    fig.suptitle(f"{sw.design}: wingbeat (FDCs {fdcs} mm)", fontsize=10, y=0.985)
    down = sw.downstroke
    n = sw.n * cycles
    with frame_writer(out, fps, (w, h), overwrite=overwrite) as write:
        for k in range(n):
            i = k % sw.n
            color = DOWNSTROKE_COLOR if down[i] else UPSTROKE_COLOR
            ax.cla()
            ax.plot(*tip_mm.T, color="0.75", lw=0.8, ls="--", zorder=1)
            ax.plot(*elbow_mm.T, color="0.75", lw=0.8, ls="--", zorder=1)
            draw_linkage(ax, sw, i, wing_color=color)
            style_plane_axes(ax, xlim, ylim)
            stroke = "downstroke" if down[i] else "upstroke"
            ax.set_title(
                f"crank {crank_deg[i] % 360:5.1f}°, {stroke}",
                fontsize=9,
                color=color,
                fontweight="bold",
            )
            cursor.set_xdata([crank_deg[i], crank_deg[i]])
            canvas.draw()
            write(np.asarray(canvas.buffer_rgba())[..., :3].copy())
            if progress is not None:
                progress((k + 1) / n)
    return Path(out)
