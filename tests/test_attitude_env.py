"""``aerobat/AttitudeHold-v0``: the Gymnasium contract and per-wing actions on the kernel."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from aerobat.design import load_design  # noqa: E402
from aerobat.design.settings import Settings  # noqa: E402
from aerobat.envs import ATTITUDE_HOLD_ID, AttitudeHoldEnv  # noqa: E402  (registers it)
from aerobat.flight import simulate  # noqa: E402
from aerobat.gains import AttitudeGains  # noqa: E402

SHORT = {"control_period_s": 0.01, "episode_s": 0.05}


def test_check_env_passes():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error", category=UserWarning)
        # the rates and velocities are unbounded (as PitchHold-v0's), which the checker warns of
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(gym.make(ATTITUDE_HOLD_ID, **SHORT).unwrapped)


def test_a_held_action_at_the_references_is_the_open_loop_flight():
    """The references held, no gain: the attitude kernel with zero gain is the open loop."""
    design = load_design("mimic")
    settings = Settings().with_overrides(sim={"t_end_s": 0.05, "save_every": 100})
    env = AttitudeHoldEnv(design, settings, **SHORT)
    env.reset(options={"roll_deg": 3.0, "pitch_deg": 30.0, "yaw_rate_rad_s": 0.5,
                                 "wind_m_s": (-2.0, 0.5, 0.0)})  # fmt: skip
    a = env.action_from_lengths(env.l_zp)
    for _ in range(5):
        env.step(a)
    flown = simulate(
        design,
        settings.with_overrides(
            sim={"roll_deg": 3.0, "pitch_deg": 30.0, "yaw_rate_rad_s": 0.5},
            aero={"wind_m_s": (-2.0, 0.5, 0.0)},
        ),
    )
    np.testing.assert_allclose(env._r, flown["R_WB"][-1], atol=1e-12)
    np.testing.assert_allclose(env._y[:3], flown["x_W"][-1], atol=1e-12)


def test_different_wing_actions_give_different_wing_lengths():
    env = AttitudeHoldEnv("mimic", **SHORT)
    env.reset(seed=1)
    n_f = env.n_f
    a = np.concatenate([np.full(n_f, 0.8), np.full(n_f, -0.8)])
    for _ in range(3):
        obs, *_ = env.step(a)
    left, right = obs[10 : 10 + n_f], obs[10 + n_f :]
    assert np.all(left > right + 0.5)


def test_the_gain_acts_in_the_kernel_on_top_of_the_action():
    design = load_design("mimic")
    n_f = len(design.fdcs)
    k = np.zeros((2 * n_f, 5))
    k[:n_f, 0], k[n_f:, 0] = 0.05, -0.05  # roll column, opposite on the wings
    g = AttitudeGains(design.name, "", tuple(design.fdcs), k, pitch_ref_deg=33.0)
    env = AttitudeHoldEnv(design, gains=g, **SHORT)
    env.reset(options={"roll_deg": 5.0, "pitch_deg": 33.0, "yaw_rate_rad_s": 0.0})
    a = env.action_from_lengths(env.l_zp)
    obs, *_ = env.step(a)
    left, right = obs[10 : 10 + n_f], obs[10 + n_f :]
    assert np.all(left < right)  # roll +5°: e_roll < 0, the left wing's lengths shortened


def test_seeding_draws_the_start_within_its_ranges():
    env = AttitudeHoldEnv("mimic", **SHORT)
    _, i1 = env.reset(seed=7)
    _, i2 = env.reset(seed=7)
    assert i1["initial_roll_deg"] == i2["initial_roll_deg"]
    assert abs(i1["initial_roll_deg"]) <= 10.0
    assert abs(i1["wind_m_s"][1]) <= 0.5
