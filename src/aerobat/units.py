"""Unit conversions at the edges of the package.

Everything inside ``aerobat`` is SI (metres, seconds, kilograms) and radians. Config files, the
CLI and plots speak millimetres, degrees and hertz, always with the unit in the key or flag name
(``crank_deg``, ``min_mm``). These helpers are the only place the factors live.
"""

from __future__ import annotations

import math

MM_PER_M = 1000.0
DEG_PER_RAD = 180.0 / math.pi


def mm_to_m(value_mm):
    """Millimetres to metres (works on floats and arrays)."""
    return value_mm / MM_PER_M


def m_to_mm(value_m):
    """Metres to millimetres (works on floats and arrays)."""
    return value_m * MM_PER_M


def deg_to_rad(value_deg):
    """Degrees to radians (works on floats and arrays)."""
    return value_deg / DEG_PER_RAD


def rad_to_deg(value_rad):
    """Radians to degrees (works on floats and arrays)."""
    return value_rad * DEG_PER_RAD
