"""``aerobat/AttitudeHold-v0``: hold roll, pitch and yaw rate with per-wing FDC references.

The same compiled kernel as every flight (:func:`aerobat.sim.rollout`), packed once with the
attitude controller (:func:`aerobat.control.fdc_references`): an action writes each wing's
l_ref,zp into the Model's rows ``FDC_ZP`` (left) and ``FDC_ZP_R`` (right), and the kernel
integrates one control period. With ``gains`` (an :class:`~aerobat.gains.AttitudeGains`) the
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
``options`` (``roll_deg``, ``pitch_deg``, ``yaw_rate_rad_s``, ``wind_m_s``).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat.control import pitch_angle, roll_angle
from aerobat.design import Design, DesignError, load_design
from aerobat.design.settings import Settings
from aerobat.gains import AttitudeGains
from aerobat.stability import rotation_zyx
from aerobat.units import deg_to_rad, rad_to_deg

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


class AttitudeHoldEnv(gym.Env):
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
        Time between actions, a whole number of RK4 steps (default one wingbeat).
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
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: AttitudeHold-v0 does not render")
        self.render_mode = None
        self.design = design if isinstance(design, Design) else load_design(design)
        base = Settings() if settings is None else settings
        n_f = len(self.design.fdcs)
        if gains is None:
            zero = tuple((0.0,) * len(S.ATTITUDE_STATES) for _ in range(2 * n_f))
            base = base.with_overrides(control={"controller": "attitude", "attitude_gain": zero})
        else:
            if gains.design != self.design.name or gains.fdc_names != tuple(self.design.fdcs):
                raise DesignError(
                    f"the gain is for design {gains.design!r}, not {self.design.name!r}"
                )
            keep = dict(base.control.fdc_ref_mm)
            base = gains.apply(base).with_overrides(control={"fdc_ref_mm": keep})
        self.settings = base
        try:
            self.packed = S.pack_model(self.design, base)
        except DesignError as err:
            raise DesignError(f"aerobat/AttitudeHold-v0: {err}") from None
        m = self.packed.model
        self.fdc_names = self.packed.fdc_names
        self.n_f = n_f
        self.dt = float(self.packed.dt)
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
        self.action_weight = float(action_weight)
        self.yaw_rate_weight = float(yaw_rate_weight)
        self.tumble = deg_to_rad(float(tumble_deg))
        self.refs = (deg_to_rad(ct.roll_ref_deg), deg_to_rad(ct.pitch_ref_deg))
        self.yaw_rate_ref = ct.yaw_rate_ref_rad_s
        self.wind0 = np.asarray(base.aero.wind_m_s, float)
        self.wind_half_range = np.asarray(wind_half_range_m_s, float)
        self.l_min = m.fdc[dyn.FDC_MIN].copy()
        self.l_max = m.fdc[dyn.FDC_MAX].copy()
        self.l_zp = np.concatenate([m.fdc[dyn.FDC_ZP], m.fdc[dyn.FDC_ZP_R]])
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
        self._reset_state(self.packed.r0)

    def _reset_state(self, r0):
        self._y = self.packed.y0.copy()
        self._r = np.ascontiguousarray(r0)
        self._q1 = self.packed.q1_0.copy()
        self._steps = 0
        self._t = 0.0
        self._a_prev = self.action_from_lengths(self.l_zp)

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

    # -- state ----------------------------------------------------------------------------------

    def _errors(self) -> tuple[float, float, float]:
        r = self._r
        e_roll = roll_angle(r) - self.refs[0]
        e_pitch = pitch_angle(r) - self.refs[1]
        e_r = self._y[dyn.Y_V + 9] - self.yaw_rate_ref
        return e_roll, e_pitch, e_r

    def _observe(self) -> np.ndarray:
        y, r = self._y, self._r
        v = y[dyn.Y_V : dyn.Y_V + 10]
        obs = np.empty(len(OBSERVATION) + 2 * self.n_f, dtype=np.float32)
        obs[0] = roll_angle(r)
        obs[1] = pitch_angle(r)
        obs[2:5] = v[7:10]
        obs[5:8] = r.T @ v[4:7]
        obs[8] = math.sin(y[dyn.Y_CRANK])
        obs[9] = math.cos(y[dyn.Y_CRANK])
        lengths = y[dyn.Y_FDC : dyn.Y_FDC + 2 * self.n_f]
        obs[10:] = np.clip(self.action_from_lengths(lengths), -1.0, 1.0)
        return obs

    def _info(self, status: str, reason: str = "") -> dict[str, Any]:
        e_roll, e_pitch, e_r = self._errors()
        return {
            "t_s": self._t,
            "roll_error_deg": rad_to_deg(e_roll),
            "pitch_error_deg": rad_to_deg(e_pitch),
            "yaw_rate_error_rad_s": e_r,
            "status": status,
            "reason": reason,
        }

    # -- the Gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """At rest at the FDC references, the attitude, yaw rate and wind drawn (or given)."""
        super().reset(seed=seed)
        o = options or {}
        rng = self.np_random
        roll = float(o.get("roll_deg", rng.uniform(-ROLL_HALF_RANGE_DEG, ROLL_HALF_RANGE_DEG)))
        pitch_ref_deg = rad_to_deg(self.refs[1])
        pitch = float(
            o.get(
                "pitch_deg",
                pitch_ref_deg + rng.uniform(-PITCH_HALF_RANGE_DEG, PITCH_HALF_RANGE_DEG),
            )
        )
        yaw_rate = float(
            o.get(
                "yaw_rate_rad_s", rng.uniform(-YAW_RATE_HALF_RANGE_RAD_S, YAW_RATE_HALF_RANGE_RAD_S)
            )
        )
        if "wind_m_s" in o:
            wind = np.asarray(o["wind_m_s"], float).reshape(3)
        else:
            wind = self.wind0 + rng.uniform(-1.0, 1.0, 3) * self.wind_half_range
        m = self.packed.model
        m.vec[dyn.V_V_INF, :] = wind
        m.fdc[dyn.FDC_ZP, :] = self.l_zp[: self.n_f]
        m.fdc[dyn.FDC_ZP_R, :] = self.l_zp[self.n_f :]
        self._reset_state(rotation_zyx(0.0, deg_to_rad(pitch), deg_to_rad(roll)))
        self._y[dyn.Y_V + 9] = yaw_rate
        info = self._info("ok")
        info.update({"wind_m_s": wind.copy(), "initial_roll_deg": roll, "initial_pitch_deg": pitch})
        return self._observe(), info

    def step(self, action):
        """Apply the per-wing references for one control period."""
        a = np.asarray(action, dtype=float).reshape(self.action_space.shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action {a.tolist()} is not finite")
        a = np.clip(a, -1.0, 1.0)
        lengths = self.lengths_from_action(a)
        m = self.packed.model
        m.fdc[dyn.FDC_ZP, :] = lengths[: self.n_f]
        m.fdc[dyn.FDC_ZP_R, :] = lengths[self.n_f :]
        _, status, n_done, y, r, q1 = S.rollout(
            m, self._y, self._r, self._q1, self.dt, self.n_sub, self.n_sub + 1, self._t, False
        )
        self._y, self._r, self._q1 = y, r, q1
        self._t += n_done * self.dt
        self._steps += 1
        e_roll, e_pitch, e_r = self._errors()
        reward = -(e_roll**2) - e_pitch**2 - self.yaw_rate_weight * e_r**2
        reward -= self.action_weight * float(np.sum((a - self._a_prev) ** 2))
        self._a_prev = a
        terminated = True
        if status != dyn.STATUS_OK:
            info = self._info(
                "failed",
                f"stopped at t = {self._t:.4f} s: {S.failure_reason(self.packed, status, y, q1)}",
            )
        elif max(abs(e_roll), abs(e_pitch)) > self.tumble:
            info = self._info(
                "tumbled",
                f"roll or pitch error beyond {rad_to_deg(self.tumble):g}° at t = {self._t:.4f} s",
            )
        elif r[2, 2] < 0.0:
            info = self._info("tumbled", f"the body turned over at t = {self._t:.4f} s")
        else:
            terminated = False
            info = self._info("ok")
        if terminated:
            reward -= (self.max_steps - self._steps) * 2.0 * self.tumble**2
        truncated = not terminated and self._steps >= self.max_steps
        return self._observe(), float(reward), terminated, truncated, info
