"""Wing membranes as data: a segment's planform, its strips, area centroid and plate inertia.

A segment (humerus or radius) is a thin plate in its segment frame (docs/model.md): the bone
runs from the pivot (span fraction f = 0) to the end point (f = 1) along the span vector
``l_end``, and the membrane extends along x (body x, + forward) from the trailing edge TE(f) to
the leading edge LE(f), both piecewise linear in f between the planform's stations::

          x (body forward)
          ^   LE(f)  ____________
          |   ______/            \\__
    bone  +--o---------------------o----> span (f from 0 to 1)
          |   \\___                 /
          |        \\_____________/  TE(f)
             pivot                end

A point of the plate is ``f·l_end + x·e_x``. Everything here is plain numpy, run once when the
model is packed (:func:`aerobat.sim.pack_model`); the compiled kernel reads the strips it makes.

Strips (seed eqs. 14–19, the quarter-chord rule of research/aerobat-parameters.md §3):

- spanwise strips: n equal widths in f, each at its mid-span fraction f_i with the local chord
  c_i = LE(f_i) − TE(f_i), area c_i s / n (midpoint rule), applied a quarter chord behind the
  leading edge, x = LE − c/4 (when the strip moves forward through the air, v_t ≥ 0), or a
  quarter chord ahead of the trailing edge, x = TE + c/4 (when the trailing edge leads);
- chordwise strips (the radius): n equal depths δ across the membrane's chord extent
  [min TE, max LE], each at its mid-depth x_j with the local span [f_in, f_out] — the span
  fractions where the membrane covers x_j — area δ (f_out − f_in) s, applied a quarter of
  that span from the end that leads: f_out − (f_out − f_in)/4 when moving outwards (the tip
  leads), f_in + (f_out − f_in)/4 otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Gauss–Legendre nodes on [0, 1]: exact for the cubic-in-f moments of one linear piece
_GL_X, _GL_W = np.polynomial.legendre.leggauss(3)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W
_E_X = np.array([1.0, 0.0, 0.0])
_XX = np.outer(_E_X, _E_X)


@dataclass(frozen=True)
class Outline:
    """A segment's membrane: stations f (k,) from 0 to 1 and edge offsets LE, TE (k,) in m
    along the segment's x (+ forward), LE ≥ TE; piecewise linear in between."""

    f: np.ndarray
    le: np.ndarray
    te: np.ndarray

    def at(self, f) -> tuple[np.ndarray, np.ndarray]:
        """(LE, TE) at span fractions f, m."""
        return np.interp(f, self.f, self.le), np.interp(f, self.f, self.te)

    def span_interval(self, x: float) -> tuple[float, float]:
        """(f_in, f_out): the smallest and largest span fraction where the membrane covers the
        chord offset x (TE(f) ≤ x ≤ LE(f)), exactly, piece by piece; (nan, nan) if nowhere.
        Where the membrane covers x in separate pieces this is their hull."""
        lo, hi = np.inf, -np.inf
        for k in range(len(self.f) - 1):
            a, b = _interval_where_le(self.te[k] - x, self.te[k + 1] - x)  # TE − x ≤ 0
            c, d = _interval_where_le(x - self.le[k], x - self.le[k + 1])  # x − LE ≤ 0
            u, w = max(a, c), min(b, d)
            if u <= w:
                span = self.f[k + 1] - self.f[k]
                lo = min(lo, self.f[k] + u * span)
                hi = max(hi, self.f[k] + w * span)
        return (lo, hi) if lo <= hi else (np.nan, np.nan)


def _interval_where_le(g0: float, g1: float) -> tuple[float, float]:
    """The sub-interval of s ∈ [0, 1] where the linear g0 + s (g1 − g0) ≤ 0 (empty: (1, 0))."""
    if g0 <= 0.0 and g1 <= 0.0:
        return 0.0, 1.0
    if g0 > 0.0 and g1 > 0.0:
        return 1.0, 0.0
    root = g0 / (g0 - g1)
    return (0.0, root) if g0 <= 0.0 else (root, 1.0)


@dataclass(frozen=True)
class PlateProperties:
    """Area (m²), area centroid (3,) and the central inertia per unit mass (3, 3) of a plate,
    segment frame (m, m²)."""

    area: float
    centroid: np.ndarray
    inertia_per_kg: np.ndarray


def plate_properties(outline: Outline, l_end: np.ndarray) -> PlateProperties:
    """A thin uniform plate's area, centroid and inertia about its centroid (per kg).

    Exact: per linear piece of the outline the moments are polynomials of degree ≤ 3 in f,
    integrated by 3-point Gauss–Legendre quadrature.
    """
    span_len = float(np.hypot(l_end[1], l_end[2]))
    area = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))  # ∫ p pᵀ dA
    for k in range(len(outline.f) - 1):
        df = outline.f[k + 1] - outline.f[k]
        for x_gl, w_gl in zip(_GL_X, _GL_W, strict=True):
            f = outline.f[k] + x_gl * df
            le, te = outline.at(f)
            w = w_gl * df * span_len  # dA = dx · s df
            c = le - te
            m0 = c  # ∫ dx, ∫ x dx, ∫ x² dx over [TE, LE]
            m1 = 0.5 * (le**2 - te**2)
            m2 = (le**3 - te**3) / 3.0
            bone = f * l_end  # the bone point (0, y, z) at this span fraction
            area += w * m0
            first += w * (m0 * bone + m1 * _E_X)
            cross = np.outer(bone, _E_X)
            second += w * (m0 * np.outer(bone, bone) + m1 * (cross + cross.T) + m2 * _XX)
    centroid = first / area
    cov = second / area - np.outer(centroid, centroid)  # ∫ (p − c)(p − c)ᵀ dA / A
    inertia = np.trace(cov) * np.eye(3) - cov
    return PlateProperties(area, centroid, inertia)


@dataclass(frozen=True)
class SpanwiseStrips:
    """n spanwise strips of a segment: span fraction (n,), application x when the leading
    edge leads (n,) and when the trailing edge leads (n,), m, and area (n,), m²."""

    f: np.ndarray
    x_le_leads: np.ndarray
    x_te_leads: np.ndarray
    area: np.ndarray


def spanwise_strips(outline: Outline, span_len: float, n: int) -> SpanwiseStrips:
    """Midpoint-rule spanwise strips (see the module docstring)."""
    f = (np.arange(n) + 0.5) / n
    le, te = outline.at(f)
    c = le - te
    return SpanwiseStrips(f, le - 0.25 * c, te + 0.25 * c, c * span_len / n)


@dataclass(frozen=True)
class ChordwiseStrips:
    """n chordwise strips: chord offset x (n,) m, application span fraction when the tip leads
    (n,) and when the pivot end leads (n,), and area (n,), m²."""

    x: np.ndarray
    f_tip_leads: np.ndarray
    f_pivot_leads: np.ndarray
    area: np.ndarray


def chordwise_strips(outline: Outline, span_len: float, n: int) -> ChordwiseStrips:
    """Midpoint-rule chordwise strips across the membrane's chord extent (module docstring)."""
    x_max, x_min = float(outline.le.max()), float(outline.te.min())
    depth = (x_max - x_min) / n
    x = x_max - (np.arange(n) + 0.5) * depth
    inner, outer = np.array([outline.span_interval(xj) for xj in x]).T
    local = outer - inner
    return ChordwiseStrips(x, outer - 0.25 * local, inner + 0.25 * local, depth * local * span_len)
