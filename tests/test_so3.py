"""The body's attitude as angles has one home, aerobat.so3: the ZYX angles of rotations built
from known angles, the documented signs, the vectorised shapes, and the kernel's compiled
pitch and roll equal to them bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat import so3
from aerobat.control import pitch_angle, roll_angle

_TOLERANCE = 1e-12  # double precision through asin/atan2 of a product of three rotations


def random_rotations(n: int, seed: int) -> np.ndarray:
    """n uniformly random rotations (n, 3, 3), from normalised Gaussian quaternions."""
    q = np.random.default_rng(seed).normal(size=(n, 4))
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def test_the_zyx_angles_of_a_rotation_built_from_known_angles():
    rng = np.random.default_rng(0)
    for yaw, pitch, roll in rng.uniform([-3.1, -1.5, -3.1], [3.1, 1.5, 3.1], (50, 3)):
        r = so3.rot_z(yaw) @ so3.rot_y(pitch) @ so3.rot_x(roll)
        got = so3.euler_zyx(r)
        assert got == pytest.approx((yaw, pitch, roll), abs=_TOLERANCE)
        assert all(isinstance(v, float) for v in got)  # one rotation: floats
        assert so3.yaw_of(r) == got[0] and so3.pitch_of(r) == got[1] and so3.roll_of(r) == got[2]
        assert np.array_equal(so3.rotation_zyx(yaw, pitch, roll), r)


def test_the_signs_are_the_documented_conventions():
    nose_down = so3.rot_y(math.radians(10.0))  # about body y, right-handed
    assert (nose_down @ [1.0, 0.0, 0.0])[2] < 0.0  # the nose (body x) below the horizon
    assert so3.pitch_of(nose_down) == pytest.approx(math.radians(10.0), abs=_TOLERANCE)
    right_wing_down = so3.rot_x(math.radians(10.0))
    assert (right_wing_down @ [0.0, -1.0, 0.0])[2] < 0.0  # the right wing (−y_B) lowered
    assert so3.roll_of(right_wing_down) == pytest.approx(math.radians(10.0), abs=_TOLERANCE)
    nose_left = so3.rot_z(math.radians(10.0))
    assert (nose_left @ [1.0, 0.0, 0.0])[1] > 0.0
    assert so3.yaw_of(nose_left) == pytest.approx(math.radians(10.0), abs=_TOLERANCE)


def test_the_angles_are_vectorised_over_leading_axes():
    r = random_rotations(24, seed=1)
    flat = so3.euler_zyx(r)
    assert all(a.shape == (24,) for a in flat)
    stacked = so3.euler_zyx(r.reshape(2, 3, 4, 3, 3))
    for a, b in zip(flat, stacked, strict=True):
        assert b.shape == (2, 3, 4) and np.array_equal(a, b.reshape(24))
    one = [so3.euler_zyx(x) for x in r]
    assert np.array_equal(np.array(one).T, np.array(flat))
    strided = np.swapaxes(np.swapaxes(r, 1, 2).copy(), 1, 2)  # not C-contiguous
    assert not strided.flags.c_contiguous and np.array_equal(so3.pitch_of(strided), flat[1])
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        so3.euler_zyx(np.eye(4))


def test_the_kernels_compiled_pitch_and_roll_equal_so3_bit_for_bit():
    r = random_rotations(4000, seed=2)
    pitch, roll = so3.pitch_of(r), so3.roll_of(r)
    assert np.array_equal(pitch, [pitch_angle(np.ascontiguousarray(x)) for x in r])
    assert np.array_equal(roll, [roll_angle(np.ascontiguousarray(x)) for x in r])
    # past the clip: a rounding that leaves |R[2, 0]| > 1 gives ±π/2, as in the kernel
    over = np.eye(3)
    over[2, 0] = -(1.0 + 1e-15)
    assert so3.pitch_of(over) == pitch_angle(over) == math.pi / 2
