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


# ---------------------------------------------------------------------------------------------
# Checked as PitchHold-v0 (the shared aerobat.envs.core)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"roll_deg": float("nan")}, "'roll_deg' = nan: needs a finite number in [-89, 89]"),
        ({"roll_deg": 120.0}, "'roll_deg' = 120.0"),
        ({"pitch_deg": float("inf")}, "'pitch_deg' = inf"),
        ({"yaw_rate_rad_s": "1"}, "'yaw_rate_rad_s' = '1': needs a finite number in [-50, 50]"),
        ({"wind_m_s": (0.0, float("nan"), 0.0)}, "'wind_m_s' = (0.0, nan, 0.0): needs 3 finite"),
        ({"wind_m_s": (-2.0, 0.0)}, "'wind_m_s' = (-2.0, 0.0): needs 3 finite"),
        ({"roll": 3.0}, "unknown key 'roll' (did you mean 'roll_deg'?)"),
        ([1, 2], "options = [1, 2]: needs a dict"),
    ],
    ids=lambda v: repr(v) if not isinstance(v, str) else "",
)
def test_reset_refuses_bad_options_naming_the_key_and_value(options, message):
    env = AttitudeHoldEnv("mimic", **SHORT)
    env.reset(seed=0)
    before = env.step(env.action_from_lengths(env.l_zp))[0]
    with pytest.raises(ValueError) as err:
        env.reset(options=options)
    text = str(err.value)
    assert message in text and "AttitudeHold-v0 reset(options=...)" in text and "\n" not in text
    # refused before anything changed: the running episode goes on
    assert np.array_equal(env._observe(), before) and env.t == pytest.approx(0.01)
    env.step(env.action_from_lengths(env.l_zp))


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros(4), "got shape (4,) of float64"),
        (np.zeros((1, 8)), "got shape (1, 8)"),
        (np.full(8, 0.1 + 0.2j), "of complex128"),
        ("0 0 0 0 0 0 0 0", "got a string or dict"),
        (np.array([0.0] * 7 + [np.nan]), "is not finite"),
    ],
    ids=["(4,)", "(1, 8)", "complex", "str", "nan"],
)
def test_step_refuses_an_action_outside_the_action_space(action, message):
    env = AttitudeHoldEnv("mimic", **SHORT)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused, not accepted with a ComplexWarning
        with pytest.raises(ValueError) as err:
            env.step(action)
    assert message in str(err.value) and "AttitudeHold-v0 step" in str(err.value)
    assert env.t == 0.0  # nothing happened
    env.step([0.0] * 8)  # a list of the right length is an action


def test_step_after_the_end_raises_until_reset():
    env = AttitudeHoldEnv("mimic", **SHORT)  # five control periods
    hold = env.action_from_lengths(env.l_zp)
    with pytest.raises(gym.error.ResetNeeded, match=r"no episode has started.*reset\(\)"):
        env.step(hold)
    env.reset(options={"roll_deg": 0.0, "pitch_deg": 33.0, "yaw_rate_rad_s": 0.0})
    ends = [env.step(hold)[3] for _ in range(5)]
    assert ends == [False] * 4 + [True]
    t_end = env.t
    with pytest.raises(gym.error.ResetNeeded, match=r"time limit episode_s = 0.05 s"):
        env.step(hold)
    assert env.t == t_end  # nothing was integrated past the end
    env.reset(seed=0)
    assert env.step(hold)[3] is False
    tumbling = AttitudeHoldEnv("mimic", tumble_deg=0.5, **SHORT)
    tumbling.reset(options={"roll_deg": 5.0, "pitch_deg": 33.0})
    *_, terminated, _, info = tumbling.step(hold)
    assert terminated and info["status"] == "tumbled"
    with pytest.raises(gym.error.ResetNeeded, match=r"ended at t = 0.0100 s \(tumbled\)"):
        tumbling.step(hold)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"action_weight": float("nan")}, "action_weight = nan: needs a finite number"),
        ({"yaw_rate_weight": -1.0}, "yaw_rate_weight = -1.0"),
        ({"tumble_deg": 0.0}, "tumble_deg = 0.0: needs a finite number in (0, 180]"),
        ({"episode_s": float("inf")}, "episode_s = inf"),
        ({"control_period_s": 10.0}, "control_period_s = 10.0: needs a finite number in (0, 4]"),
        ({"wind_half_range_m_s": (-0.1, 0, 0)}, "wind_half_range_m_s = (-0.1, 0, 0)"),
    ],
    ids=lambda v: ",".join(f"{k}={v[k]!r}" for k in v) if isinstance(v, dict) else "",
)
def test_make_refuses_bad_keyword_arguments_naming_them(kwargs, message):
    with pytest.raises(ValueError) as err:
        gym.make(ATTITUDE_HOLD_ID, **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_step_is_pure_and_the_state_frozen():
    """step_state reads the environment's constants only: the same state and action give the
    same next state, and the state stepped from (its Model included) is unchanged."""
    import dataclasses

    env = AttitudeHoldEnv("mimic", **SHORT)
    env.reset(seed=3)
    s0 = env.state
    fdc0 = s0.model.fdc.copy()
    a = np.linspace(-0.5, 0.5, 2 * env.n_f)
    s1, again = env.step_state(s0, a), env.step_state(s0, a)
    assert np.array_equal(s1.observation, again.observation) and s1.reward == again.reward
    assert np.array_equal(s0.model.fdc, fdc0) and s0.t == 0.0 and s1.t == pytest.approx(0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s1.t = 1.0
    obs, reward, *_ = env.step(a)  # the Gymnasium step is that pure step
    assert np.array_equal(obs, s1.observation) and reward == s1.reward
