"""``aerobat/PitchHold-v0``: the Gymnasium contract, the seed's K_c through the env against
``aerobat simulate --controller pitch``, seeding, episode ends, the vector form, no
recompilation."""

from __future__ import annotations

import math
import warnings

# gymnasium is in the extras make test installs: a missing one fails here, it does not skip
import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

from aerobat import sim as S
from aerobat.cli import app
from aerobat.design import DesignError, load_design
from aerobat.design.settings import Settings
from aerobat.envs import PITCH_HOLD_ID, PitchHoldEnv, PitchHoldVectorEnv  # (registers it)
from aerobat.flight import Trajectory, simulate

SEED_KC_MM_PER_DEG = (0.42, -0.26, -0.38, -0.097)
PITCH_DEG = 33.0
AGREEMENT_DEG = 0.5  # the bound on the K_c policy against aerobat simulate
# a policy on the references holds them over its control period; the kernel's stabiliser acts
# at every RK stage: over the first 0.3 s (from rest, before the closed loop's sensitivity
# grows) the hold at one step per action stays well inside the bound
SAMPLED_WINDOW_S = 0.3

runner = CliRunner()


def closed_loop(t_end_s: float) -> Settings:
    return Settings().with_overrides(
        sim={"t_end_s": t_end_s, "pitch_deg": PITCH_DEG},
        control={"controller": "pitch", "kc_mm_per_deg": SEED_KC_MM_PER_DEG},
    )


def run_policy(env: PitchHoldEnv, policy, options: dict) -> tuple[np.ndarray, dict]:
    """Pitch (deg) at the reset and after every step, and the last info."""
    obs, info = env.reset(options=options)
    pitch = [info["pitch_deg"]]
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        pitch.append(info["pitch_deg"])
        done = terminated or truncated
    return np.array(pitch), info


@pytest.fixture(scope="module")
def simulated_pitch_loop(tmp_path_factory):
    """``aerobat simulate --controller pitch`` with the seed's K_c, 4 s, read back."""
    out = tmp_path_factory.mktemp("env") / "pitch.h5"
    kc = ",".join(str(k) for k in SEED_KC_MM_PER_DEG)
    result = runner.invoke(
        app,
        ["simulate", "--design", "mimic", "--t-end", "4", "--pitch-deg", str(PITCH_DEG),
         "--controller", "pitch", "--kc-mm-per-deg", kc, "--out", str(out)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output  # the seed's K_c holds the flight for 4 s
    traj = Trajectory.load(out)
    assert traj.ok
    return traj


def test_check_env_passes():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the unbounded rates and velocities are warned about
        check_env(gym.make(PITCH_HOLD_ID).unwrapped)
        check_env(gym.make(PITCH_HOLD_ID, action_mode="gains").unwrapped)


def test_check_env_passes_with_rendering():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(PITCH_HOLD_ID, render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env)
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8


def test_the_seed_kc_policy_flies_the_flight_of_simulate_pitch(simulated_pitch_loop):
    traj = simulated_pitch_loop
    settings = traj.settings
    env = gym.make(
        PITCH_HOLD_ID, settings=settings, action_mode="gains", episode_s=4.0, tumble_deg=None
    ).unwrapped
    policy = env.stabiliser_policy(SEED_KC_MM_PER_DEG)
    pitch, info = run_policy(
        env, policy, {"pitch_deg": PITCH_DEG, "wind_m_s": settings.aero.wind_m_s}
    )
    per_beat = round(env.control_period_s / (env.dt * env.packed.save_every))
    reference = np.degrees(traj["pitch"][::per_beat])
    # both flew the whole 4 s: every wingbeat compared, none dropped
    assert info["status"] == "ok" and env.t == pytest.approx(4.0)
    assert len(pitch) == len(reference) == 41
    assert np.max(np.abs(pitch - reference)) < AGREEMENT_DEG


def test_a_held_reference_is_the_open_loop_flight_exactly():
    settings = closed_loop(1.0).with_overrides(control={"controller": "open"})
    traj = simulate("mimic", settings)
    env = PitchHoldEnv(settings=settings, episode_s=1.0, tumble_deg=None)
    action = env.action_from_lengths(env.l_zp)
    pitch, _ = run_policy(
        env, lambda obs: action, {"pitch_deg": PITCH_DEG, "wind_m_s": settings.aero.wind_m_s}
    )
    per_beat = round(env.control_period_s / (env.dt * env.packed.save_every))
    assert traj.ok and len(pitch) == 11
    assert np.array_equal(pitch, np.degrees(traj["pitch"][::per_beat]))


def test_the_kc_policy_on_the_references_at_every_step_tracks_simulate():
    settings = closed_loop(SAMPLED_WINDOW_S)
    traj = simulate("mimic", settings)
    env = PitchHoldEnv(
        settings=settings,
        control_period_s=S.pack_model(load_design("mimic"), settings).dt,  # one RK4 step
        episode_s=SAMPLED_WINDOW_S,
        tumble_deg=None,
    )
    assert env.n_sub == 1
    pitch, info = run_policy(
        env,
        env.stabiliser_policy(SEED_KC_MM_PER_DEG),
        {"pitch_deg": PITCH_DEG, "wind_m_s": settings.aero.wind_m_s},
    )
    reference = np.degrees(traj["pitch"])
    sampled = pitch[:: env.packed.save_every]
    assert traj.ok and info["status"] == "ok" and len(sampled) == len(reference)
    assert np.max(np.abs(sampled - reference)) < AGREEMENT_DEG


def test_stepping_never_compiles_the_kernel_again():
    env = PitchHoldEnv(episode_s=0.3)
    env.reset(seed=1)
    env.step(env.action_space.sample())
    before = list(S.rollout.signatures)
    for mode in ("references", "gains"):
        e = PitchHoldEnv(episode_s=0.3, action_mode=mode, control_period_s=0.001)
        e.reset(seed=2)
        for _ in range(3):
            e.step(e.action_space.sample())
    assert list(S.rollout.signatures) == before


# ---------------------------------------------------------------------------------------------
# The contract


def test_the_observation_is_the_state():
    env = PitchHoldEnv()
    obs, info = env.reset(seed=4)
    for _ in range(3):
        obs, *_, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert obs[0] == pytest.approx(math.radians(info["pitch_deg"]), abs=1e-6)
    assert obs[5] ** 2 + obs[6] ** 2 == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.abs(obs[7:]) <= 1.0)
    assert len(env.observation_names) == obs.shape[0]


def test_actions_map_onto_the_fdc_bounds():
    env = PitchHoldEnv()
    assert np.allclose(env.lengths_from_action(-np.ones(env.n_f)), env.l_min)
    assert np.allclose(env.lengths_from_action(np.ones(env.n_f)), env.l_max)
    assert np.allclose(env.lengths_from_action(5 * np.ones(env.n_f)), env.l_max)  # clipped
    lengths = 0.5 * (env.l_min + env.l_max)
    assert np.allclose(env.lengths_from_action(env.action_from_lengths(lengths)), lengths)
    gains = PitchHoldEnv(action_mode="gains")
    a = gains.action_from_gains(gains.l_zp, SEED_KC_MM_PER_DEG)
    assert a.shape == gains.action_space.shape
    gains.reset(seed=0)
    _, _, _, _, info = gains.step(a)
    assert np.allclose(info["kc_mm_per_deg"], SEED_KC_MM_PER_DEG)
    assert np.allclose(info["fdc_ref_m"], gains.l_zp)


def test_seeding_draws_the_initial_pitch_and_wind_within_their_ranges():
    env = PitchHoldEnv()
    draws = []
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        again, info2 = env.reset(seed=seed)
        assert np.array_equal(obs, again) and np.array_equal(info["wind_m_s"], info2["wind_m_s"])
        lo, hi = env.pitch_range_deg
        assert lo <= info["initial_pitch_deg"] <= hi
        assert np.all(np.abs(info["wind_m_s"] - env.wind0) <= env.wind_half_range + 1e-12)
        assert info["wind_m_s"][1] == 0.0  # no side wind: the flight stays longitudinal
        draws.append(info["initial_pitch_deg"])
    assert len(set(draws)) == len(draws)


def test_a_tumble_terminates_with_the_reason_and_the_remaining_cost():
    env = PitchHoldEnv(tumble_deg=0.5, episode_s=1.0)
    env.reset(options={"pitch_deg": PITCH_DEG + 1.0})
    _, reward, terminated, truncated, info = env.step(env.action_from_lengths(env.l_zp))
    assert terminated and not truncated
    assert info["status"] == "tumbled" and "θ_ref" in info["reason"]
    assert reward < -(env.max_steps - 1) * math.radians(0.5) ** 2


def test_turning_over_is_a_tumble_that_the_pitch_alone_would_miss():
    env = PitchHoldEnv()
    env.reset(options={"pitch_deg": PITCH_DEG})
    # upside down at the same asin pitch: R_WB = R_y(θ) R_x(π) (the state, set for the test)
    env._r = np.ascontiguousarray(env._r @ np.diag([1.0, -1.0, -1.0]))
    assert env.pitch == pytest.approx(math.radians(PITCH_DEG))
    _, _, terminated, _, info = env.step(env.action_from_lengths(env.l_zp))
    assert terminated and info["status"] == "tumbled" and "turned over" in info["reason"]
    replay = PitchHoldEnv(tumble_deg=None)
    replay.reset(options={"pitch_deg": PITCH_DEG})
    replay._r = np.ascontiguousarray(replay._r @ np.diag([1.0, -1.0, -1.0]))
    assert not replay.step(replay.action_from_lengths(replay.l_zp))[2]


def test_a_failed_step_terminates_with_the_kernels_reason():
    settings = Settings().with_overrides(springs={"rod_stretch_limit_m": 1e-9})
    env = PitchHoldEnv(settings=settings)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(env.action_space.sample())
    assert terminated and info["status"] == "failed"
    assert "rod" in info["reason"]


def test_the_time_limit_truncates():
    env = PitchHoldEnv(episode_s=0.3)  # three wingbeats
    env.reset(seed=0)
    ends = [env.step(env.action_from_lengths(env.l_zp))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
    assert env.t == pytest.approx(0.3)


def test_bad_arguments_are_refused():
    with pytest.raises(DesignError, match="whole number"):
        PitchHoldEnv(control_period_s=1.5e-4)
    with pytest.raises(ValueError, match="action_mode"):
        PitchHoldEnv(action_mode="torques")
    env = PitchHoldEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.full(env.n_f, np.nan))


def test_step_after_the_end_raises_until_reset():
    env = PitchHoldEnv(episode_s=0.2)  # two wingbeats
    hold = env.action_from_lengths(env.l_zp)
    with pytest.raises(gym.error.ResetNeeded, match=r"no episode has started.*reset\(\)"):
        env.step(hold)
    env.reset(seed=0)
    assert env.step(hold)[3:4] == (False,)
    assert env.step(hold)[3] is True  # truncated at the time limit
    t_end = env.t
    with pytest.raises(gym.error.ResetNeeded, match=r"time limit episode_s = 0.2 s.*reset\(\)"):
        env.step(hold)
    assert env.t == t_end  # nothing was integrated past the end
    env.reset(seed=0)
    assert env.step(hold)[3] is False  # a new episode steps again
    # terminated (a tumble): the status stays the tumble's, not a later "ok"
    tumbling = PitchHoldEnv(tumble_deg=0.5, episode_s=1.0)
    tumbling.reset(options={"pitch_deg": PITCH_DEG + 1.0})
    *_, terminated, _, info = tumbling.step(hold)
    assert terminated and info["status"] == "tumbled"
    with pytest.raises(gym.error.ResetNeeded, match=r"ended at t = 0.1000 s \(tumbled\)"):
        tumbling.step(hold)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"pitch_deg": math.nan}, "'pitch_deg' = nan: needs a finite number in [-89, 89]"),
        ({"pitch_deg": 1e308}, "'pitch_deg' = 1e+308"),
        ({"pitch_deg": math.inf}, "'pitch_deg' = inf"),
        ({"pitch_deg": "33"}, "'pitch_deg' = '33'"),
        ({"pitch_deg": 33.0 + 1j}, "'pitch_deg' = (33+1j)"),
        ({"wind_m_s": (math.nan, 0.0, 0.0)}, "'wind_m_s' = (nan, 0.0, 0.0): needs 3 finite"),
        ({"wind_m_s": (-2.0, 0.0)}, "'wind_m_s' = (-2.0, 0.0): needs 3 finite"),
        ({"pitch": 33.0}, "unknown key 'pitch' (did you mean 'pitch_deg'?)"),
        ({"wind": (0, 0, 0)}, "unknown key 'wind' (did you mean 'wind_m_s'?)"),
        ([33.0], "options = [33.0]: needs a dict"),
    ],
    ids=lambda v: repr(v) if not isinstance(v, str) else "",
)
def test_reset_refuses_bad_options_naming_the_key_and_value(options, message):
    env = PitchHoldEnv()
    env.reset(seed=0)
    before = env.step(env.action_from_lengths(env.l_zp))[0]
    with pytest.raises(ValueError) as err:
        env.reset(options=options)
    assert message in str(err.value) and "reset(options=...)" in str(err.value)
    assert "\n" not in str(err.value)
    # refused before anything changed: the running episode goes on
    assert np.array_equal(env._observe(), before) and env.t == pytest.approx(0.1)
    env.step(env.action_from_lengths(env.l_zp))


def test_reset_takes_the_options_inside_their_bounds():
    env = PitchHoldEnv()
    _, info = env.reset(options={"pitch_deg": -89.0, "wind_m_s": np.array([1.0, 0.0, -0.5])})
    assert info["initial_pitch_deg"] == -89.0 and info["pitch_deg"] == pytest.approx(-89.0)
    assert info["wind_m_s"].tolist() == [1.0, 0.0, -0.5]
    _, info = env.reset(options={})
    assert env.pitch_range_deg[0] <= info["initial_pitch_deg"] <= env.pitch_range_deg[1]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"action_weight": math.nan}, "action_weight = nan: needs a finite number in [0, inf]"),
        ({"action_weight": -1.0}, "action_weight = -1.0"),
        ({"tumble_deg": math.nan}, "tumble_deg = nan: needs a finite number in (0, 180]"),
        ({"tumble_deg": 0.0}, "tumble_deg = 0.0"),
        ({"episode_s": 0.0}, "episode_s = 0.0: needs a finite number in (0, 3600]"),
        ({"episode_s": -1.0}, "episode_s = -1.0"),
        ({"episode_s": math.inf}, "episode_s = inf"),
        ({"episode_s": 0.05}, "episode_s = 0.05 s is shorter than one control period (0.1 s)"),
        ({"control_period_s": math.nan}, "control_period_s = nan: needs a finite number"),
        ({"control_period_s": 5.0}, "control_period_s = 5.0: needs a finite number in (0, 4]"),
        ({"pitch_range_deg": (40.0, 30.0)}, "pitch_range_deg = (40.0, 30.0): needs (low, high)"),
        ({"pitch_range_deg": (math.nan, 30.0)}, "pitch_range_deg = (nan, 30.0): needs 2 finite"),
        ({"pitch_range_deg": (0.0, 120.0)}, "in [-89, 89]"),
        ({"wind_half_range_m_s": (math.nan, 0, 0)}, "wind_half_range_m_s = (nan, 0, 0)"),
        ({"wind_half_range_m_s": (-0.1, 0, 0)}, "needs 3 finite numbers in [0, inf]"),
        ({"kc_bound_mm_per_deg": math.nan}, "kc_bound_mm_per_deg = nan"),
        ({"kc_bound_mm_per_deg": 0.0}, "kc_bound_mm_per_deg = 0.0"),
        ({"render_mode": "rgb_array", "render_view": "sideways"}, "render_view = 'sideways'"),
    ],
    ids=lambda v: ",".join(f"{k}={v[k]!r}" for k in v) if isinstance(v, dict) else "",
)
def test_make_refuses_bad_keyword_arguments_naming_them(kwargs, message):
    with pytest.raises(ValueError) as err:
        gym.make(PITCH_HOLD_ID, **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.full(4, 0.1 + 0.2j), "got shape (4,) of complex128"),
        (np.zeros((1, 4)), "got shape (1, 4) of float64"),
        (np.zeros((4, 1)), "got shape (4, 1)"),
        (np.zeros(3), "got shape (3,)"),
        (np.zeros(8), "got shape (8,)"),
        (np.ones(4, dtype=bool), "of bool"),
        ("0 0 0 0", "got a string or dict"),
        (np.array([0.0, np.nan, 0.0, 0.0]), "is not finite"),
    ],
    ids=["complex", "(1, 4)", "(4, 1)", "(3,)", "(8,)", "bool", "str", "nan"],
)
def test_step_refuses_an_action_outside_the_action_space(action, message):
    env = PitchHoldEnv()
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused, not accepted with a ComplexWarning
        with pytest.raises(ValueError) as err:
            env.step(action)
    assert message in str(err.value)
    if message != "is not finite":
        assert "needs shape (4,) of real numbers" in str(err.value)
    assert env.t == 0.0  # nothing happened
    env.step([0.0, 0.0, 0.0, 0.0])  # a list of the right length is an action


def test_the_step_is_the_packed_models():
    """The control period is counted in the packed model's RK4 steps (``Packed.dt``): a step
    of 5e-5 s gives twice the steps a wingbeat; a step that does not divide the wingbeat (an
    automatic one may not) gives the nearest whole number by default, and an explicit period
    must be whole."""
    fine = Settings().with_overrides(sim={"dt_s": 5e-5})
    env = PitchHoldEnv(settings=fine)
    assert env.dt == env.packed.dt
    assert env.n_sub == round(0.1 / env.packed.dt) == 2000
    assert env.control_period_s == pytest.approx(0.1)
    odd = PitchHoldEnv(settings=Settings().with_overrides(sim={"dt_s": 7e-5}), episode_s=0.3)
    assert odd.n_sub == 1429 and odd.control_period_s == pytest.approx(0.10003)
    assert odd.max_steps == 3
    with pytest.raises(DesignError, match="whole number of RK4 steps of 7e-05 s"):
        PitchHoldEnv(settings=odd.settings, control_period_s=0.1)


# ---------------------------------------------------------------------------------------------
# The vector form


def test_make_vec_builds_the_threaded_vector_env():
    envs = gym.make_vec(PITCH_HOLD_ID, num_envs=3, episode_s=0.2)
    assert isinstance(envs.unwrapped, PitchHoldVectorEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, *envs.single_observation_space.shape)
    envs.close()


def test_threads_give_what_the_serial_vector_env_gives():
    kwargs = {"episode_s": 0.2, "control_period_s": 0.05}  # 4 steps an episode: autoresets
    threaded = PitchHoldVectorEnv(3, workers=2, **kwargs)
    serial = gym.vector.SyncVectorEnv([lambda: PitchHoldEnv(**kwargs) for _ in range(3)])
    rng = np.random.default_rng(0)
    out_t, out_s = threaded.reset(seed=7), serial.reset(seed=7)
    assert np.array_equal(out_t[0], out_s[0])
    for _ in range(6):
        actions = rng.uniform(-1, 1, threaded.action_space.shape).astype(np.float32)
        a, b = threaded.step(actions), serial.step(actions)
        for x, y in zip(a[:4], b[:4], strict=True):
            assert np.array_equal(x, y)
    threaded.close()
    serial.close()
