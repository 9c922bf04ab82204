"""The MuJoCo speed reference (benchmarks/mujoco_model.py); mujoco is a dev dependency, so these
run in ``make test`` (a missing mujoco fails them, it does not skip them)."""

import math

import mujoco
import numpy as np
import pytest
from benchmarks.mujoco_model import (
    build_mujoco_mimic,
    run,
    simulated_seconds_per_wall_second,
)

from aerobat.design.settings import Settings

#: how closely the servos follow the KS's wingbeat after a few cycles, rad
_TRACKING_RAD = math.radians(5.0)


@pytest.fixture(scope="module")
def mj():
    return build_mujoco_mimic()


def test_five_bodies_with_aerobats_masses(mj):
    ph = Settings().physical
    model = mj.model
    assert model.nbody == 6  # the world and five bodies
    assert model.nv == 10  # free body (6) and four hinges, as aerobat's v
    masses = {
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i): model.body_mass[i]
        for i in range(1, model.nbody)
    }
    expected = {
        "body": ph.body_mass_kg,
        "humerus_L": ph.humerus_mass_kg,
        "humerus_R": ph.humerus_mass_kg,
        "radius_L": ph.radius_mass_kg,
        "radius_R": ph.radius_mass_kg,
    }
    assert masses == pytest.approx(expected, rel=1e-12)
    assert sum(masses.values()) == pytest.approx(0.028, rel=1e-12)
    # MuJoCo stores principal moments and axes (body_iquat); rotate back to the body frame
    r = np.empty(9)
    mujoco.mju_quat2Mat(r, model.body_iquat[1])
    r = r.reshape(3, 3)
    inertia_b = r @ np.diag(model.body_inertia[1]) @ r.T
    np.testing.assert_allclose(inertia_b, np.diag(ph.body_inertia_kgm2), rtol=0, atol=1e-18)


def test_step_and_fluid_model_are_the_requested_ones(mj):
    opt = mj.model.opt
    assert opt.timestep == pytest.approx(1e-4)
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert opt.density == pytest.approx(1.225)
    assert opt.viscosity == pytest.approx(1.8e-5)
    assert np.all(mj.model.geom_fluid[:, 0] == 1.0)  # every geom has fluidshape="ellipsoid"


def test_wings_follow_the_ks_wingbeat_without_diverging(mj):
    n = 2000  # two wingbeats at 10 Hz
    data = run(mj, n)
    assert np.all(np.isfinite(data.qpos))
    # ctrl holds the last step's set point; the hinges lag it by at most a few degrees
    np.testing.assert_allclose(data.qpos[7:], data.ctrl, atol=_TRACKING_RAD)
    assert np.ptp(mj.setpoint_rad[:, 0]) > math.radians(90.0)  # a real wingbeat, not a twitch


def test_a_short_timing_run_gives_a_positive_finite_rate(mj):
    rate = simulated_seconds_per_wall_second(sim_s=0.01, repeats=1, warmup_s=0.001, mj=mj)
    assert math.isfinite(rate) and rate > 0.0
