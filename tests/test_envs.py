"""``aerobat/PitchHold-v0``: the Gymnasium contract, the seed's K_c through the env against
``aerobat simulate --controller pitch``, seeding, episode ends, the vector form, no
recompilation."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

gym = pytest.importorskip("gymnasium")

from aerobat import sim as S  # noqa: E402
from aerobat.cli import app  # noqa: E402
from aerobat.design import DesignError, load_design  # noqa: E402
from aerobat.design.settings import Settings  # noqa: E402
from aerobat.envs import PITCH_HOLD_ID, PitchHoldEnv, PitchHoldVectorEnv  # noqa: E402  (registers it)
from aerobat.flight import Trajectory, simulate  # noqa: E402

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
    assert result.exit_code in (0, 1), result.output  # 1: a flight that failed, still written
    return Trajectory.load(out)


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
    n = min(len(pitch), len(reference))
    assert n == len(reference) or not traj.ok  # both ran the whole 4 s, or both failed
    assert (info["status"] == "failed") == (not traj.ok)
    assert np.max(np.abs(pitch[:n] - reference[:n])) < AGREEMENT_DEG


def test_a_held_reference_is_the_open_loop_flight_exactly():
    settings = closed_loop(1.0).with_overrides(control={"controller": "open"})
    traj = simulate("mimic", settings)
    env = PitchHoldEnv(settings=settings, episode_s=1.0, tumble_deg=None)
    action = env.action_from_lengths(env.l_zp)
    pitch, _ = run_policy(
        env, lambda obs: action, {"pitch_deg": PITCH_DEG, "wind_m_s": settings.aero.wind_m_s}
    )
    per_beat = round(env.control_period_s / (env.dt * env.packed.save_every))
    assert np.array_equal(pitch, np.degrees(traj["pitch"][::per_beat]))


def test_the_kc_policy_on_the_references_at_every_step_tracks_simulate():
    settings = closed_loop(SAMPLED_WINDOW_S)
    traj = simulate("mimic", settings)
    env = PitchHoldEnv(
        settings=settings,
        control_period_s=S.resolve_step(load_design("mimic"), settings)[0],
        episode_s=SAMPLED_WINDOW_S,
        tumble_deg=None,
    )
    pitch, _ = run_policy(
        env,
        env.stabiliser_policy(SEED_KC_MM_PER_DEG),
        {"pitch_deg": PITCH_DEG, "wind_m_s": settings.aero.wind_m_s},
    )
    reference = np.degrees(traj["pitch"])
    every = env.packed.save_every
    n = min(len(pitch[::every]), len(reference))
    assert np.max(np.abs(pitch[::every][:n] - reference[:n])) < AGREEMENT_DEG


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
    with pytest.raises(DesignError, match="massed"):
        PitchHoldEnv(design="ks7")
    env = PitchHoldEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.full(env.n_f, np.nan))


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
