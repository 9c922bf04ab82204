"""``aerobat/AttitudeHold-v0``: hold roll, pitch and yaw rate with per-wing FDC references.

The same compiled kernel as every flight (:func:`aerobat.sim.rollout`), packed once with the
attitude controller (:func:`aerobat.control.fdc_references`). The class is a shell over a pure
step (:meth:`AttitudeHoldEnv.step_state`, ``(State, action) -> State``,
:mod:`aerobat.envs.core`), as ``aerobat/PitchHold-v0``: an action gives each wing its
l_ref,zp through :func:`aerobat.sim.with_fdc_ref`, and the kernel integrates one control
period. With ``gains`` (an :class:`~aerobat.gains.AttitudeGains`) the
kernel's attitude law acts at every RK stage on top of the action (a policy then learns a
correction to the synthesised law); without, the gain is zero and the action is the
references.

Spaces (``n_f`` FDCs per wing, four for ``mimic``)::

    action       (2 n_f,) float32 in [−1, 1]: the left wing's FDC references, then the
                 right's, each mapped affinely onto its bounds (−1 → l_min, +1 → l_max),
                 held over the control period
    observation  (10 + 2 n_f,) float32 (:data:`OBSERVATION`): what an IMU and the FDC
                 encoders give — roll φ and pitch θ_y (rad, ZYX; φ positive right wing
                 down, θ_y nose-down), the body rates p, q, r (rad/s, B), the body velocity
                 in B (m/s, 3), sin and cos of the crank, the FDC lengths mapped as the
                 actions (left, then right)

Reward per control step, at its end, e_φ = φ − φ_ref, e_θ = θ_y − θ_y,ref (rad),
e_r = r − r_ref (rad/s), Δa the change of the action::

    r = −e_φ² − e_θ² − w_r e_r² − w ‖Δa‖²     (w_r = ``yaw_rate_weight``, w = ``action_weight``)

Episodes end (``terminated``) on a tumble (|e_φ| or |e_θ| > ``tumble_deg``, or the body's z
axis below the horizon) or a failed step, with the cost of the remaining steps at the tumble
limit added; ``truncated`` after ``episode_s``. ``reset`` draws the initial roll, pitch, yaw rate
and wind (the side component included) within the stated ranges, or takes them from
``options`` (``roll_deg``, ``pitch_deg``, ``yaw_rate_rad_s``, ``wind_m_s``). Every argument,
reset option and action is checked as ``aerobat/PitchHold-v0``'s (finite, inside its bounds, of
the action space's shape: one ValueError naming the one that is not), and ``step()`` raises
``gymnasium.error.ResetNeeded`` before the first reset and once an episode has ended.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat.design import Design, DesignError, as_design
from aerobat.design.settings import Settings
from aerobat.envs.core import (
    EpisodeView,
    Option,
    State,
    check_action,
    check_options,
    check_running,
    fly,
    number,
    stepped,
    vector,
)
from aerobat.gains import AttitudeGains
from aerobat.so3 import pitch_of, roll_of, rotation_zyx
from aerobat.units import deg_to_rad, rad_to_deg

ENV_ID = "aerobat/AttitudeHold-v0"
OBSERVATION = (
    "roll_rad",
    "pitch_rad",
    "roll_rate_rad_s",
    "pitch_rate_rad_s",
    "yaw_rate_rad_s",
    "u_B_m_s",
    "v_B_m_s",
    "w_B_m_s",
    "sin_crank",
    "cos_crank",
)
ROLL_HALF_RANGE_DEG = 10.0
PITCH_HALF_RANGE_DEG = 5.0
YAW_RATE_HALF_RANGE_RAD_S = 1.0
WIND_HALF_RANGE_M_S = (0.5, 0.5, 0.2)
TUMBLE_DEG = 60.0
EPISODE_S = 4.0
ACTION_WEIGHT = 0.01
YAW_RATE_WEIGHT = 0.1
#: the longest episode, s (as PitchHold-v0's)
MAX_EPISODE_S = 3600.0
#: the keys ``reset(options=...)`` reads and their bounds: those of ``Settings.sim``'s
#: initial roll, pitch and yaw rate (deg, deg, rad/s), the wind (3,) m/s, W
RESET_OPTION_BOUNDS = {
    "roll_deg": Option(-89.0, 89.0),
    "pitch_deg": Option(-89.0, 89.0),
    "yaw_rate_rad_s": Option(-50.0, 50.0),
    "wind_m_s": Option(-math.inf, math.inf, size=3),
}
RESET_OPTIONS = tuple(RESET_OPTION_BOUNDS)


class AttitudeHoldEnv(EpisodeView, gym.Env):
    """Hold φ_ref, θ_y,ref and r_ref with per-wing FDC references (module docstring).

    Parameters
    ----------
    design
        A :class:`Design` or a shipped name / path (default ``mimic``).
    settings
        Physics, numerics, the references (``control.pitch_ref_deg``, ``roll_ref_deg``,
        ``yaw_rate_ref_rad_s``) and the references at reset (``control.fdc_ref_mm``).
    gains
        The attitude law acting in the kernel on top of the actions (None: no law). Its
        references replace the settings'; its gait does not (the settings' FDC references
        are the reset's).
    control_period_s
        Time between actions, s, in (0, ``episode_s``], a whole number of RK4 steps (default
        one wingbeat).
    episode_s
        Time limit, s, in (0, :data:`MAX_EPISODE_S`].
    action_weight, yaw_rate_weight
        w and w_r of the reward, ≥ 0.
    tumble_deg
        |e_φ| or |e_θ| beyond which the episode ends, deg, in (0, 180].
    wind_half_range_m_s
        Half-widths (3,) ≥ 0 of the initial wind about the settings' wind, m/s, W.

    Raises
    ------
    DesignError
        For a gain of another design, or a control period that is not a whole number of steps.
    ValueError
        For any other argument outside the bounds above (NaN and infinity included): one
        line naming the argument, its value and the bound.
    """

    metadata: ClassVar[dict] = {"render_modes": [], "render_fps": 25}

    def __init__(
        self,
        design: Design | str = "mimic",
        settings: Settings | None = None,
        gains: AttitudeGains | None = None,
        control_period_s: float | None = None,
        episode_s: float = EPISODE_S,
        action_weight: float = ACTION_WEIGHT,
        yaw_rate_weight: float = YAW_RATE_WEIGHT,
        tumble_deg: float = TUMBLE_DEG,
        wind_half_range_m_s: tuple[float, float, float] = WIND_HALF_RANGE_M_S,
        render_mode: str | None = None,
    ):
        where = ENV_ID
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: AttitudeHold-v0 does not render")
        episode_s = number(where, "episode_s", episode_s, 0.0, MAX_EPISODE_S, open_low=True)
        if control_period_s is not None:
            control_period_s = number(
                where, "control_period_s", control_period_s, 0.0, episode_s, open_low=True
            )
        action_weight = number(where, "action_weight", action_weight, 0.0, math.inf)
        yaw_rate_weight = number(where, "yaw_rate_weight", yaw_rate_weight, 0.0, math.inf)
        tumble_deg = number(where, "tumble_deg", tumble_deg, 0.0, 180.0, open_low=True)
        wind_half_range_m_s = vector(
            where, "wind_half_range_m_s", wind_half_range_m_s, 3, 0.0, math.inf
        )
        self.render_mode = None
        self.design = as_design(design)
        base = Settings() if settings is None else settings
        n_f = len(self.design.fdcs)
        if gains is None:
            zero = tuple((0.0,) * len(S.ATTITUDE_STATES) for _ in range(2 * n_f))
            base = base.attitude_law(zero, base.control.pitch_ref_deg)
        else:
            if gains.design != self.design.name or gains.fdc_names != tuple(self.design.fdcs):
                raise DesignError(
                    f"the gain is for design {gains.design!r}, not {self.design.name!r}"
                )
            keep = dict(base.control.fdc_ref_mm)
            base = gains.apply(base).with_overrides(control={"fdc_ref_mm": keep})
        self.settings = base
        try:
            self._packed = S.pack_model(self.design, base)
        except DesignError as err:
            raise DesignError(f"aerobat/AttitudeHold-v0: {err}") from None
        m = self._packed.model
        self.fdc_names = self._packed.fdc_names
        self.n_f = n_f
        self.dt = float(self._packed.dt)
        ct = base.control
        period = control_period_s if control_period_s is not None else 1.0 / ct.flap_hz
        n_sub = round(period / self.dt)
        if n_sub < 1 or abs(n_sub * self.dt - period) > 1e-9 * max(1.0, period):
            raise DesignError(
                f"control_period_s = {period:g} s is not a whole number of RK4 steps of "
                f"{self.dt:g} s"
            )
        self.n_sub = int(n_sub)
        self.control_period_s = self.n_sub * self.dt
        self.max_steps = max(1, round(episode_s / self.control_period_s))
        self.episode_s = self.max_steps * self.control_period_s
        self.action_weight = action_weight
        self.yaw_rate_weight = yaw_rate_weight
        self.tumble = deg_to_rad(tumble_deg)
        self.refs = (deg_to_rad(ct.roll_ref_deg), deg_to_rad(ct.pitch_ref_deg))
        self.yaw_rate_ref = ct.yaw_rate_ref_rad_s
        self.wind0 = np.asarray(base.aero.wind_m_s, float)
        self.wind_half_range = wind_half_range_m_s
        self.l_min = m.fdc[dyn.FDC_MIN].copy()
        self.l_max = m.fdc[dyn.FDC_MAX].copy()
        self.l_zp = np.concatenate(S.fdc_ref(m))  # left, then right
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2 * n_f,), dtype=np.float32)
        n_obs = len(OBSERVATION) + 2 * n_f
        high = np.full(n_obs, np.inf, dtype=np.float32)
        high[0] = np.float32(math.pi)
        high[1] = np.float32(math.pi / 2)
        high[8:] = 1.0
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.observation_names = OBSERVATION + tuple(
            f"fdc_{n}_{side}" for side in ("left", "right") for n in self.fdc_names
        )
        # the packed start until the first reset, which starts an episode (step() refuses
        # to go on before)
        self._state = self._state_at(m, self._packed.y0.copy(), self._packed.r0)
        self._started = False

    # -- the action mapping ---------------------------------------------------------------------

    def lengths_from_action(self, action) -> np.ndarray:
        """Per-wing FDC references (2 n_f,) m (left, then right) of an action in [−1, 1]."""
        a = np.clip(np.asarray(action, dtype=float).reshape(2 * self.n_f), -1.0, 1.0)
        lo, hi = np.tile(self.l_min, 2), np.tile(self.l_max, 2)
        return lo + 0.5 * (a + 1.0) * (hi - lo)

    def action_from_lengths(self, lengths_m) -> np.ndarray:
        """The action (2 n_f,) that sets the per-wing references lengths_m (2 n_f,), m."""
        lo, hi = np.tile(self.l_min, 2), np.tile(self.l_max, 2)
        return 2.0 * (np.asarray(lengths_m, float).reshape(2 * self.n_f) - lo) / (hi - lo) - 1.0

    def model_for(self, model: dyn.Model, a: np.ndarray) -> dyn.Model:
        """The Model flying an action (clipped to [−1, 1]): each wing's FDC references."""
        lengths = self.lengths_from_action(a)
        return S.with_fdc_ref(model, lengths[: self.n_f], lengths[self.n_f :])

    # -- state (the episode's: EpisodeView) ----------------------------------------------------

    def errors(self, y: np.ndarray, r_wb: np.ndarray) -> tuple[float, float, float]:
        """e_φ, e_θ (rad) and e_r (rad/s) of a kernel state y, R_WB."""
        e_roll = roll_of(r_wb) - self.refs[0]
        e_pitch = pitch_of(r_wb) - self.refs[1]
        e_r = S.omega_B(y)[2] - self.yaw_rate_ref
        return float(e_roll), float(e_pitch), float(e_r)

    def observation(self, y: np.ndarray, r_wb: np.ndarray) -> np.ndarray:
        """The observation (:data:`OBSERVATION`, then the FDCs) of a kernel state y, R_WB."""
        pitch, roll = pitch_of(r_wb), roll_of(r_wb)
        obs = np.empty(len(OBSERVATION) + 2 * self.n_f, dtype=np.float32)
        obs[0] = roll
        obs[1] = pitch
        obs[2:5] = S.omega_B(y)
        obs[5:8] = r_wb.T @ S.velocity_W(y)
        crank = S.crank_angle(y)
        obs[8] = math.sin(crank)
        obs[9] = math.cos(crank)
        lengths = S.fdc_lengths(y, self.n_f).reshape(2 * self.n_f)
        obs[10:] = np.clip(self.action_from_lengths(lengths), -1.0, 1.0)
        return obs

    def _info(self, t: float, y, r_wb, status: str, reason: str = "") -> dict[str, Any]:
        e_roll, e_pitch, e_r = self.errors(y, r_wb)
        return {
            "t_s": t,
            "roll_error_deg": rad_to_deg(e_roll),
            "pitch_error_deg": rad_to_deg(e_pitch),
            "yaw_rate_error_rad_s": e_r,
            "status": status,
            "reason": reason,
        }

    def _state_at(self, model: dyn.Model, y: np.ndarray, r_wb: np.ndarray) -> State:
        r_wb = np.ascontiguousarray(r_wb)
        return State(
            model=model,
            y=y,
            r_wb=r_wb,
            q1=self._packed.q1_0.copy(),
            t=0.0,
            steps=0,
            action=self.action_from_lengths(self.l_zp),
            observation=self.observation(y, r_wb),
            info=self._info(0.0, y, r_wb, "ok"),
        )

    # -- the pure step --------------------------------------------------------------------------

    def initial_state(
        self, roll_deg: float, pitch_deg: float, yaw_rate_rad_s: float, wind_m_s
    ) -> State:
        """The episode's start: at rest at the FDC references but for the yaw rate (rad/s),
        attitude R_z(0) R_y(θ) R_x(φ) (deg), the wind (3,) m/s, W. Pure: reads only the
        environment's constants."""
        model = S.with_wind(self._packed.model, wind_m_s)
        model = S.with_fdc_ref(model, self.l_zp[: self.n_f], self.l_zp[self.n_f :])
        y = self._packed.y0.copy()
        y[dyn.Y_OMEGA + 2] = yaw_rate_rad_s  # r, body z
        r0 = rotation_zyx(0.0, deg_to_rad(pitch_deg), deg_to_rad(roll_deg))
        state = self._state_at(model, y, r0)
        info = {
            **state.info,
            "wind_m_s": S.wind_W(model),
            "initial_roll_deg": roll_deg,
            "initial_pitch_deg": pitch_deg,
        }
        return replace(state, info=info)

    def step_state(self, state: State, a: np.ndarray) -> State:
        """The state one control period after ``state`` under the action a (checked, clipped:
        :func:`~aerobat.envs.core.check_action`): the module docstring's reward and episode
        ends. Pure: reads only the environment's constants; the Model changes through
        :mod:`aerobat.sim`'s setters."""
        model = self.model_for(state.model, a)
        status, n_done, y, r, q1 = fly(state, model, self.dt, self.n_sub)
        t = state.t + n_done * self.dt
        steps = state.steps + 1
        e_roll, e_pitch, e_r = self.errors(y, r)
        reward = -(e_roll**2) - e_pitch**2 - self.yaw_rate_weight * e_r**2
        reward -= self.action_weight * float(np.sum((a - state.action) ** 2))
        terminated = True
        if status != dyn.STATUS_OK:
            info = self._info(
                t,
                y,
                r,
                "failed",
                f"stopped at t = {t:.4f} s: {S.failure_reason(self._packed, status, y, q1)}",
            )
        elif max(abs(e_roll), abs(e_pitch)) > self.tumble:
            info = self._info(
                t,
                y,
                r,
                "tumbled",
                f"roll or pitch error beyond {rad_to_deg(self.tumble):g}° at t = {t:.4f} s",
            )
        elif r[2, 2] < 0.0:
            info = self._info(t, y, r, "tumbled", f"the body turned over at t = {t:.4f} s")
        else:
            terminated = False
            info = self._info(t, y, r, "ok")
        if terminated:
            reward -= (self.max_steps - steps) * 2.0 * self.tumble**2
        observation = self.observation(y, r)
        return stepped(
            model, y, r, q1, t, steps, a, observation, reward, terminated, info, self.max_steps
        )

    # -- the Gymnasium API: checks, then the pure step ------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """At rest at the FDC references, the attitude, yaw rate and wind drawn (or given).

        Raises
        ------
        ValueError
            For options that are not a dict, an unknown key (:data:`RESET_OPTIONS`), or a
            value outside :data:`RESET_OPTION_BOUNDS` (NaN included). Nothing changes then: a
            running episode goes on.
        """
        given = check_options(  # before anything changes
            f"{ENV_ID} reset(options=...)",
            options,
            RESET_OPTION_BOUNDS,
            "{'roll_deg': 3.0, 'pitch_deg': 33.0, 'yaw_rate_rad_s': 0.0, "
            "'wind_m_s': (-2.0, 0.0, 0.0)}",
        )
        super().reset(seed=seed)
        rng = self.np_random
        # roll, pitch and yaw rate are drawn whether given or not: a seed's draws stay the same
        roll = rng.uniform(-ROLL_HALF_RANGE_DEG, ROLL_HALF_RANGE_DEG)
        pitch_ref_deg = rad_to_deg(self.refs[1])
        pitch = pitch_ref_deg + rng.uniform(-PITCH_HALF_RANGE_DEG, PITCH_HALF_RANGE_DEG)
        yaw_rate = rng.uniform(-YAW_RATE_HALF_RANGE_RAD_S, YAW_RATE_HALF_RANGE_RAD_S)
        roll = float(given.get("roll_deg", roll))
        pitch = float(given.get("pitch_deg", pitch))
        yaw_rate = float(given.get("yaw_rate_rad_s", yaw_rate))
        if "wind_m_s" in given:
            wind = given["wind_m_s"]
        else:
            wind = self.wind0 + rng.uniform(-1.0, 1.0, 3) * self.wind_half_range
        self._state = self.initial_state(roll, pitch, yaw_rate, wind)
        self._started = True
        return self._state.observation, dict(self._state.info)

    def step(self, action):
        """Apply the per-wing references for one control period (:meth:`step_state`).

        Raises
        ------
        gymnasium.error.ResetNeeded
            Before the first :meth:`reset` and after an episode ended (terminated or
            truncated): call ``reset()``.
        ValueError
            For an action that is not of the action space's shape and real
            (:func:`~aerobat.envs.core.check_action`).
        """
        where = f"{ENV_ID} step"
        check_running(where, self._state if self._started else None, self.episode_s)
        a = check_action(where, action, self.action_space.shape)
        s = self._state = self.step_state(self._state, a)
        return s.observation, s.reward, s.terminated, s.truncated, dict(s.info)
