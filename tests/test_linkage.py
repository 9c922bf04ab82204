"""The KS solver: closed-form four-bar, residuals, Jacobians, rates, mirror symmetry, corners."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from aerobat.design import design_from_dict, design_path, load_design, mirror_design, tree_order
from aerobat.linkage import (
    LinkageError,
    assembly_residual,
    build,
    loop_order,
    m1_matrix,
    singular_loop,
)
from aerobat.synthesis import corner_settings, revolves, transmission_angles

DESIGNS = ["ks7", "mimic"]
SYSTEMS = ["ks", "rigid"]
FD_TOL = 1e-6  # central differences with h = 1e-6 on O(1) quantities


def four_bar(ground_mm=40.0, crank_mm=10.0, coupler_mm=35.0, rocker_mm=30.0) -> dict:
    """A crank-rocker: ground joints A (origin) and D (ground_mm, 0)::

        B ---- coupler ---- C
        |                    \\
      crank                 rocker
        |                      \\
        A ==================== D
    """
    src = "test"
    return {
        "design": {"name": "fourbar"},
        "lengths": {
            "a": {"value_mm": crank_mm, "source": src},
            "b": {"value_mm": coupler_mm, "source": src},
        },
        "fdcs": {
            "c": {"nominal_mm": rocker_mm, "min_mm": 28.0, "max_mm": 32.0, "source": src},
        },
        "stationary": {
            "A": {"y_mm": 0.0, "z_mm": 0.0, "source": src},
            "D": {"y_mm": ground_mm, "z_mm": 0.0, "source": src},
        },
        "links": {
            "crank": {"angle": "t1", "points": {"A": [], "B": [["a", 0.0]]}, "source": src},
            "coupler": {"angle": "t2", "points": {"B": [], "C": [["b", 0.0]]}, "source": src},
            "rocker": {
                "angle": "t3",
                "points": {"D": [], "C": [["c", 0.0]], "tip": [["c", 90.0]]},
                "source": src,
            },
        },
        "joints": {
            "A": ["ground", "crank"],
            "B": ["crank", "coupler"],
            "C": ["coupler", "rocker"],
            "D": ["ground", "rocker"],
        },
        "loops": [{"name": "loop1", "closes_at": "C"}],
        "cranks": [{"link": "crank", "joint": "A"}],
        "assembly": {"crank_deg": 90.0, "guess_deg": {"t2": 0.0, "t3": 90.0}},
        "wing": {"humerus": "crank", "radius": "rocker", "tip": "tip"},
    }


def rocker_closed_form(t1, g, a, b, c):
    """Rocker angle of a four-bar, elbow-up branch (circle intersection)."""
    bx, by = a * math.cos(t1), a * math.sin(t1)
    dx, dy = g - bx, -by
    e = math.hypot(dx, dy)
    # angle at D between D->B and D->C from the law of cosines
    gamma = math.acos((c * c + e * e - b * b) / (2 * c * e))
    return math.atan2(-dy, -dx) - gamma


@pytest.fixture(scope="module", params=[(d, s) for d in DESIGNS for s in SYSTEMS])
def linkage(request):
    name, system = request.param
    return build(load_design(name), system)


def test_four_bar_matches_closed_form_rocker_angle():
    lk = build(design_from_dict(four_bar()), "ks")
    for crank_deg in (90.0, 135.0, 200.0, 300.0, 359.0, 450.0):
        q = lk.assemble(math.radians(crank_deg))
        expected = rocker_closed_form(math.radians(crank_deg), 40.0, 10.0, 35.0, 30.0)
        got = lk.angle(q, "rocker")
        assert abs(math.remainder(got - expected, 2 * math.pi)) < 1e-10


def test_four_bar_fdc_changes_rocker_as_closed_form():
    lk = build(design_from_dict(four_bar()), "ks")
    q = lk.assemble(math.radians(150.0), lk.fdc_vector({"c": 31.5}))
    expected = rocker_closed_form(math.radians(150.0), 40.0, 10.0, 35.0, 31.5)
    assert abs(math.remainder(lk.angle(q, "rocker") - expected, 2 * math.pi)) < 1e-10


def test_loop_residual_below_1e9_m_over_a_revolution(linkage):
    _, qs = linkage.sweep(points=360)
    assert max(linkage.residual(q) for q in qs) <= 1e-9


def test_sweep_is_periodic_and_starts_at_reference(linkage):
    cranks, qs = linkage.sweep(points=90)
    assert cranks[0] == pytest.approx(linkage.crank_ref)
    assert np.allclose(qs[0], linkage.q_ref, atol=1e-9)
    assert np.all(np.diff(cranks) > 0)


def test_m1_matches_central_differences_of_the_residual(linkage):
    _, qs = linkage.sweep(points=7)
    h = 1e-6
    fdc = linkage.fdc_nominal_m
    for q in qs:
        crank = q[linkage.packed.crank_link[0]]
        numeric = np.empty((q.size, q.size))
        for k in range(q.size):
            dq = np.zeros(q.size)
            dq[k] = h
            fp = assembly_residual(linkage.packed, q + dq, crank, fdc)
            fm = assembly_residual(linkage.packed, q - dq, crank, fdc)
            numeric[:, k] = (fp - fm) / (2 * h)
        assert np.allclose(m1_matrix(linkage.packed, q), numeric, atol=FD_TOL)


def test_velocities_match_central_differences_of_assembly(linkage):
    # h large enough that Newton's 1e-12 m tolerance (≈1e-10 rad) is not amplified by 1/2h
    h = 1e-4
    rng = np.random.default_rng(1)
    fdc_rate = rng.normal(size=len(linkage.index.fdcs)) * 1e-3  # m per rad of crank
    fdc0 = linkage.fdc_nominal_m
    for crank in np.radians([10.0, 130.0, 250.0]):
        q = linkage.assemble(crank, fdc0)
        qp = linkage.assemble(crank + h, fdc0 + h * fdc_rate)
        qm = linkage.assemble(crank - h, fdc0 - h * fdc_rate)
        numeric = (qp - qm) / (2 * h)
        assert np.allclose(linkage.velocities(q, 1.0, fdc_rate), numeric, atol=1e-6)


def test_accelerations_match_second_differences_of_assembly(linkage):
    # crank(t) = c0 + ω t, l(t) = l0 + v t + a t²/2: q̈ from seed eq. 5 against q(t) twice
    h = 1e-4
    omega = 2 * math.pi * 10.0
    v = np.full(len(linkage.index.fdcs), 0.01)
    a = np.full(len(linkage.index.fdcs), -3.0)
    fdc0 = linkage.fdc_nominal_m
    for crank in np.radians([40.0, 200.0]):

        def q_at(t, crank=crank):
            return linkage.assemble(crank + omega * t, fdc0 + v * t + 0.5 * a * t * t)

        q = q_at(0.0)
        qd = linkage.velocities(q, omega, v)
        numeric = (q_at(h) - 2 * q + q_at(-h)) / h**2
        qdd = linkage.accelerations(q, qd, 0.0, a)
        assert np.allclose(qdd, numeric, rtol=1e-4, atol=1e-2 * np.max(np.abs(qdd)) * 1e-2)


def test_point_velocities_and_accelerations_match_differences(linkage):
    h = 1e-5
    omega = 3.0
    crank = math.radians(75.0)
    q = linkage.assemble(crank)
    qd = linkage.velocities(q, omega)
    qdd = linkage.accelerations(q, qd, 0.0)
    pts = linkage.points(q, qd, qdd)
    pp = linkage.points(linkage.assemble(crank + omega * h))[0]
    pm = linkage.points(linkage.assemble(crank - omega * h))[0]
    assert np.allclose(pts[1], (pp - pm) / (2 * h), atol=1e-7)
    assert np.allclose(pts[2], (pp - 2 * pts[0] + pm) / h**2, atol=1e-3)


def test_packed_points_match_a_walk_over_link_frames(linkage):
    """The packing (chains of terms) against an independent walk over link frames."""
    d = linkage.design
    q = linkage.assemble(math.radians(33.0))
    lengths = {n: v.value_mm / 1000 for n, v in d.lengths.items()}
    lengths.update({n: q[len(linkage.index.links) + j] for j, n in enumerate(d.fdcs)})

    def local(link, point):
        return sum(
            (
                lengths[ln] * np.array([math.cos(math.radians(p)), math.sin(math.radians(p))])
                for ln, p in d.links[link].points[point]
            ),
            np.zeros(2),
        )

    def rot(t):
        return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])

    origin = {}
    for link, (parent, joint) in tree_order(d, linkage.system).items():
        theta = linkage.angle(q, link)
        if parent == "ground":
            p_joint = np.array([d.stationary[joint].y_mm, d.stationary[joint].z_mm]) / 1000
        else:
            p_joint = origin[parent] + rot(linkage.angle(q, parent)) @ local(parent, joint)
        origin[link] = p_joint - rot(theta) @ local(link, joint)
    packed = linkage.points(q)[0]
    for i, (link, point) in enumerate(linkage.index.points):
        walked = origin[link] + rot(linkage.angle(q, link)) @ local(link, point)
        assert np.allclose(packed[i], walked, atol=1e-15)


@pytest.mark.parametrize("name", DESIGNS)
def test_mirrored_design_gives_mirrored_joints(name):
    """The right wing is the left mirrored (y -> -y): solving the mirrored design independently
    gives mirrored joint positions and shoulder π − θs, elbow −θe."""
    d = load_design(name)
    left = build(d, "rigid")
    right = build(mirror_design(d), "rigid")
    for crank_deg in (0.0, 77.0, 190.0, 300.0):
        ql = left.assemble(math.radians(crank_deg))
        qr = right.assemble(math.pi - math.radians(crank_deg))
        pl, pr = left.joint_positions(ql), right.joint_positions(qr)
        for joint in pl:
            assert np.allclose(pr[joint], [-pl[joint][0], pl[joint][1]], atol=1e-12)
        sl, el = left.shoulder_elbow(ql)
        sr, er = right.shoulder_elbow(qr)
        assert abs(math.remainder(sr - (math.pi - sl), 2 * math.pi)) < 1e-9
        assert abs(math.remainder(er + el, 2 * math.pi)) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
@pytest.mark.parametrize("system", SYSTEMS)
def test_all_81_fdc_corners_revolve(name, system):
    d = load_design(name)
    lk = build(d, system)
    corners = corner_settings(d)
    assert len(corners) == 3 ** len(d.fdcs) == 81
    failing = [c for c in corners if not revolves(lk, c, points=120)]
    assert failing == []


def test_locked_four_bar_names_loop_crank_and_gap():
    # coupler + rocker shorter than the farthest ground distance: a crank angle with no closure
    lk = build(design_from_dict(four_bar(coupler_mm=15.0)), "ks")
    with pytest.raises(LinkageError) as err:
        lk.sweep(points=72)
    text = str(err.value)
    assert "loop1" in text and "crank" in text and ("mm" in text or "lock" in text)


def test_fdc_outside_bounds_is_refused_with_the_bounds():
    d = load_design("mimic")
    lk = build(d, "ks")
    lo = d.fdcs["l3b"].min_mm
    with pytest.raises(LinkageError, match=rf"l3b = 20 mm is outside .*{lo:g}–"):
        lk.fdc_vector({"l3b": 20.0})
    with pytest.raises(LinkageError, match="unknown FDC"):
        lk.fdc_vector({"nope": 1.0})


def test_gap_is_reported_in_mm_when_geometry_cannot_close():
    lk = build(design_from_dict(four_bar()), "ks")
    raw = four_bar(coupler_mm=5.0)  # coupler far too short: never closes
    raw["assembly"]["guess_deg"] = {"t2": 0.0, "t3": 90.0}
    with pytest.raises(LinkageError, match=r"closest gap \d+\.\d+ mm"):
        build(design_from_dict(raw), "ks")
    assert lk.residual(lk.q_ref) < 1e-12


def _mimic_with_longer_rod_l11(extra_mm: float):
    raw = tomllib.loads(design_path("mimic").read_text())
    raw["lengths"]["l11"]["value_mm"] += extra_mm
    return design_from_dict(raw)


def test_loops_close_in_dependency_order():
    lk = build(load_design("mimic"), "rigid")
    order = [lk.index.loops[i] for i, _ in loop_order(lk.packed)]
    assert order.index("loop1") < order.index("rod_L4") < order.index("rod_L11")
    assert order.index("loop2") < order.index("loop3") < order.index("rod_L11")
    assert all(len(own) == 2 for _, own in loop_order(lk.packed))


def test_rod_that_cannot_reach_is_named_not_the_loop_it_hangs_from():
    # only rod L11 depends on l11: whatever fails when it is too long is rod_L11
    for extra_mm in np.arange(1.0, 60.0, 1.0):
        try:
            lk = build(_mimic_with_longer_rod_l11(extra_mm), "rigid")
        except LinkageError as err:
            assert "rod_L11" in str(err)
            continue
        try:
            lk.sweep(points=72)
        except LinkageError as err:
            assert "rod_L11 (closing at j17)" in str(err)
            return
    pytest.fail("lengthening rod L11 never broke the mimic linkage")


def test_lock_is_blamed_on_the_loop_whose_transmission_vanishes():
    # just before rod L11 is too long to close, its transmission angle nearly vanishes
    good = None
    for extra_mm in np.arange(0.5, 60.0, 0.5):
        lk = build(_mimic_with_longer_rod_l11(extra_mm), "rigid")
        try:
            lk.sweep(points=72)
        except LinkageError:
            break
        good = extra_mm
    lo, hi = good, good + 0.5
    for _ in range(30):  # bisect to the last length that still revolves
        mid = 0.5 * (lo + hi)
        try:
            build(_mimic_with_longer_rod_l11(mid), "rigid").sweep(points=720)
            lo = mid
        except LinkageError:
            hi = mid
    lk = build(_mimic_with_longer_rod_l11(lo), "rigid")
    _, qs = lk.sweep(points=720)
    mu = transmission_angles(lk, qs)
    k = lk.index.loops.index("rod_L11")
    i = int(np.argmin(mu[k]))
    assert math.degrees(mu[k, i]) < 2.0
    assert lk.index.loops[singular_loop(lk, qs[i])] == "rod_L11"


def test_warm_started_assembly_is_the_continuations(linkage):
    """assemble_many from nearby configurations lands where the continuation does, and
    point_positions are the points' positions."""
    from aerobat.linkage import STATUS_OK, assemble_many, point_positions

    cranks, qs = linkage.sweep(points=24)
    fdc = np.broadcast_to(linkage.fdc_nominal_m, (24, linkage.fdc_nominal_m.size))
    starts = qs + 1e-3 * np.sin(np.arange(qs.size)).reshape(qs.shape)  # a little off
    starts[:, len(linkage.index.links) :] = qs[:, len(linkage.index.links) :]
    got, status = assemble_many(linkage.packed, starts, cranks, fdc)
    assert np.all(status == STATUS_OK)
    assert np.allclose(got, qs, atol=1e-10)
    p = point_positions(linkage.packed, qs)
    for k in (0, 11):
        assert np.allclose(p[k], linkage.points(qs[k])[0], atol=1e-15)
