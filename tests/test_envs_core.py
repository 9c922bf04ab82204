"""The environments are shells over a pure step (aerobat.envs.core): PitchHold-v0's step_state
is the Gymnasium step, reads only the environment's constants and leaves the state it steps
from (and that state's Model) as it was."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aerobat import sim as S
from aerobat.envs import PitchHoldEnv  # gymnasium is in make test's extras: missing, it fails


@pytest.mark.parametrize("mode", ["references", "gains"])
def test_pitch_holds_gymnasium_step_is_its_pure_step(mode):
    env = PitchHoldEnv(episode_s=0.3, action_mode=mode)
    env.reset(seed=5)
    s0 = env.state
    before = {k: v.copy() for k, v in s0.model._asdict().items() if isinstance(v, np.ndarray)}
    a = np.clip(np.random.default_rng(0).uniform(-1, 1, env.action_space.shape), -1, 1)
    s1, again = env.step_state(s0, a), env.step_state(s0, a)
    assert np.array_equal(s1.observation, again.observation) and s1.reward == again.reward
    assert np.array_equal(s1.y, again.y) and np.array_equal(s1.r_wb, again.r_wb)
    for k, v in before.items():  # the state stepped from keeps its Model
        assert np.array_equal(getattr(s0.model, k), v), k
    assert s0.t == 0.0 and not s0.done
    assert np.array_equal(S.fdc_ref(s1.model)[0], env.lengths_from_action(a[: env.n_a]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s1.reward = 0.0
    obs, reward, terminated, truncated, info = env.step(a)
    assert np.array_equal(obs, s1.observation) and reward == s1.reward
    assert (terminated, truncated) == (s1.terminated, s1.truncated)
    assert info["pitch_deg"] == s1.info["pitch_deg"]
    assert env.packed.model is env.state.model  # the packed model as the episode flies it
