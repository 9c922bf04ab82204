"""``aerobat/PitchHold-v0``: hold the body's pitch with the four FDC length references.

A Gymnasium environment on the compiled flight kernel (:func:`aerobat.sim.rollout`): one packed
model per environment, packed once. The class is a shell over a pure step
(:meth:`PitchHoldEnv.step_state`, ``(State, action) -> State``, :mod:`aerobat.envs.core`): it
checks its input and delegates. An action gives the Model its FDC references through
:func:`aerobat.sim.with_fdc_ref` (both wings track the same references; in the ``gains`` mode
K_c through :func:`aerobat.sim.with_pitch_gain`), and the kernel integrates one control period
from the last state. The argument types never change between calls, so nothing is recompiled
after the first rollout of the process.

Spaces (``n_f`` FDCs, four for ``mimic``; ``n_a`` of them free, :func:`aerobat.sim.free_fdcs`:
all four for ``mimic``, L5a and L5b for ``ks7``, whose L3b and L3c shape the massed humerus and
stay at their reference at reset)::

    action       action_mode "references" (default): (n_a,) float32 in [−1, 1], each free FDC's
                 reference mapped affinely onto its bounds, −1 → l_min, +1 → l_max
                 (:meth:`PitchHoldEnv.lengths_from_action`), held over the control period;
                 action_mode "gains": (2 n_a,): l_ref,zp so mapped, then K_c in units of
                 ``kc_bound_mm_per_deg`` — the seed's stabiliser (eq. 22), which the kernel
                 evaluates at every RK stage of the control period: a policy that schedules
                 the seed's controller, wingbeat by wingbeat
    observation  (7 + n_f,) float32 (:data:`OBSERVATION`):
                 θ (rad, positive nose-down), θ̇ (rad/s), body velocity in body axes (m/s, 3),
                 sin and cos of the left crank angle, the FDC lengths mapped as the actions
                 (bounds: ±π/2 for θ, ±1 for the last 2 + n_f, unbounded otherwise)

Reward per control step, with e = θ − θ_ref (rad) at the end of the step and Δa the change of
the action since the last step (penalises chattering FDCs)::

    r = −e² − w ‖Δa‖²                                      (w = ``action_weight``)

An episode ends (``terminated``) on a tumble — |e| > ``tumble_deg``, or the body turned over
(its z axis below the horizon, R_WB[2, 2] < 0: θ = asin(−R_WB[2, 0]) cannot tell a robot
pitched past 90° from an upright one, so within an episode it is unambiguous) — or on a failed
step (a KS loop that cannot close, a rod past its limit, a NaN); the reason is in
``info["reason"]``. The last reward then also carries the cost of the remaining steps at the
tumble limit, −e_max² each, so that ending early never pays. It is ``truncated`` after
``episode_s`` seconds. ``tumble_deg=None`` never ends on a tumble (to replay whole flights).
Once an episode has ended (and before the first reset) ``step()`` raises
``gymnasium.error.ResetNeeded``: call ``reset()``. Every argument, reset option and action is
checked (finite, inside its stated bounds, of the action space's shape): a ValueError names
the one that is not.

``reset(seed=...)`` draws the initial pitch uniformly within ``pitch_range_deg`` (default θ_ref
± :data:`PITCH_HALF_RANGE_DEG`) and the wind within the settings' wind ± :data:`WIND_HALF_RANGE_M_S`
(x and z; no side wind, so the flight stays longitudinal and the kernel's mirror-symmetric fast
path applies); ``reset(options={"pitch_deg": …, "wind_m_s": (…)})`` sets them. The robot starts
at rest at the settings' FDC references.

A policy acting on the references holds them over its control period (a sampled-data
controller), while the kernel's own stabiliser (``aerobat simulate --controller pitch``) acts
at every RK stage: even at a control period of one step the two differ by O(dt), and a chaotic
closed loop amplifies that (README, "See it fly, and learn on it"). The ``gains`` mode runs the
kernel's own law, so the seed's K_c through it is the simulated flight exactly.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from copy import deepcopy
from dataclasses import replace
from functools import partial
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import concatenate, iterate

from aerobat import dynamics as dyn
from aerobat import sim as S
from aerobat.control import fdc_reference_np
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
from aerobat.metrics import wingbeat_period_s
from aerobat.so3 import pitch_of, roll_of, rot_y
from aerobat.units import deg_to_rad, rad_to_deg

ENV_ID = "aerobat/PitchHold-v0"
PITCH_HALF_RANGE_DEG = 5.0  # initial pitch: θ_ref ± this, unless pitch_range_deg is given
WIND_HALF_RANGE_M_S = (0.5, 0.0, 0.2)  # initial wind: the settings' ± this, per W axis
TUMBLE_DEG = 60.0
EPISODE_S = 4.0
ACTION_WEIGHT = 0.01
KC_BOUND_MM_PER_DEG = 1.0  # the "gains" mode's K_c range, as aerobat.optimize.pitch_problem
ACTION_MODES = ("references", "gains")
TRAIL_POINTS = 2000  # body positions kept for rendering
#: the initial pitch's bound, deg, as ``Settings.sim.pitch_deg``'s: θ = asin(−R_WB[2, 0]) cannot
#: tell a robot pitched past 90° from an upright one
PITCH_LIMIT_DEG = 89.0
#: the longest episode, s: 3.6e7 RK4 steps at dt = 1e-4 s, minutes of compute
MAX_EPISODE_S = 3600.0
#: the keys ``reset(options=...)`` reads, and their bounds
RESET_OPTION_BOUNDS = {
    "pitch_deg": Option(-PITCH_LIMIT_DEG, PITCH_LIMIT_DEG),
    "wind_m_s": Option(-math.inf, math.inf, size=3),
}
RESET_OPTIONS = tuple(RESET_OPTION_BOUNDS)
#: the observation's entries (the FDC entries follow, one per FDC: ``fdc_<name>``)
OBSERVATION = (
    "pitch_rad",
    "pitch_rate_rad_s",
    "u_B_m_s",
    "v_B_m_s",
    "w_B_m_s",
    "sin_crank",
    "cos_crank",
)


def _design(design: Design | str) -> Design:
    return as_design(design)


class PitchHoldEnv(EpisodeView, gym.Env):
    """Hold θ_ref with the FDC references (module docstring: spaces, reward, episodes).

    Parameters
    ----------
    design
        A :class:`Design` or a shipped name / path (default ``mimic``).
    settings
        Physics, numerics and the references (default: the seed's conditions); its controller
        is replaced by the environment's actions, ``control.pitch_ref_deg`` is θ_ref and
        ``control.fdc_ref_mm`` the FDC references at reset.
    control_period_s
        Time between actions, s, in (0, ``episode_s``], a whole number of RK4 steps of the
        packed model's step ``Packed.dt`` (default: one wingbeat, 1 / ``control.flap_hz``,
        rounded to the nearest whole number of steps).
    episode_s
        Time limit, s, in (0, :data:`MAX_EPISODE_S`] and at least one control period; the
        episode lasts the nearest whole number of control periods (``self.episode_s``).
    action_mode
        ``"references"`` (the FDC references) or ``"gains"`` (l_ref,zp and K_c of the seed's
        stabiliser); see the module docstring.
    kc_bound_mm_per_deg
        The ``gains`` mode: K_c = action × this, mm/deg, > 0.
    action_weight
        w of the reward, ≥ 0.
    tumble_deg
        |θ − θ_ref| beyond which the episode ends, deg, in (0, 180] (None: no tumble ends it,
        neither does turning over; the reward's terminal cost then uses 60°).
    pitch_range_deg
        (low, high) of the initial pitch, deg, low ≤ high, within ±:data:`PITCH_LIMIT_DEG`
        (default θ_ref ± 5°).
    wind_half_range_m_s
        Half-widths (3,) ≥ 0 of the initial wind about the settings' wind, m/s, W.
    render_mode
        None or ``"rgb_array"`` (the :mod:`aerobat.plots.animation` renderer, following the
        body).
    render_view
        ``3d``, ``side``, ``front`` or ``top``.

    Raises
    ------
    DesignError
        For a design whose every FDC shapes the massed humerus or radius (the model cannot
        reshape a rigid body in flight, :func:`aerobat.sim.held_fdcs`: no free FDC to act
        through), or a control period that is not a whole number of steps.
    ValueError
        For any other argument outside the bounds above (NaN and infinity included): one
        line naming the argument, its value and the bound.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        design: Design | str = "mimic",
        settings: Settings | None = None,
        control_period_s: float | None = None,
        episode_s: float = EPISODE_S,
        action_mode: str = "references",
        kc_bound_mm_per_deg: float = KC_BOUND_MM_PER_DEG,
        action_weight: float = ACTION_WEIGHT,
        tumble_deg: float | None = TUMBLE_DEG,
        pitch_range_deg: tuple[float, float] | None = None,
        wind_half_range_m_s: tuple[float, float, float] = WIND_HALF_RANGE_M_S,
        render_mode: str | None = None,
        render_view: str = "3d",
    ):
        where = ENV_ID
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode {action_mode!r}: use one of {', '.join(ACTION_MODES)}")
        if settings is not None and not isinstance(settings, Settings):
            raise TypeError(
                f"{where}: settings must be an aerobat Settings (aerobat.design.settings), "
                f"got {type(settings).__name__}"
            )
        kc_bound_mm_per_deg = number(
            where, "kc_bound_mm_per_deg", kc_bound_mm_per_deg, 0.0, math.inf, open_low=True
        )
        self.action_mode = action_mode
        self.kc_bound = kc_bound_mm_per_deg * 1e-3 * (180.0 / math.pi)  # m/rad
        self.action_weight = number(where, "action_weight", action_weight, 0.0, math.inf)
        if tumble_deg is not None:
            tumble_deg = number(where, "tumble_deg", tumble_deg, 0.0, 180.0, open_low=True)
        episode_s = number(where, "episode_s", episode_s, 0.0, MAX_EPISODE_S, open_low=True)
        if control_period_s is not None:
            control_period_s = number(
                where, "control_period_s", control_period_s, 0.0, episode_s, open_low=True
            )
        if pitch_range_deg is not None:
            pitch_range_deg = vector(
                where, "pitch_range_deg", pitch_range_deg, 2, -PITCH_LIMIT_DEG, PITCH_LIMIT_DEG
            )
            if pitch_range_deg[0] > pitch_range_deg[1]:
                raise ValueError(
                    f"{where}: pitch_range_deg = {tuple(pitch_range_deg.tolist())}: needs "
                    "(low, high) with low ≤ high"
                )
        wind_half_range_m_s = vector(
            where, "wind_half_range_m_s", wind_half_range_m_s, 3, 0.0, math.inf
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: use None or 'rgb_array'")
        if render_mode is not None:
            from aerobat.plots.animation import VIEWS

            if render_view not in VIEWS:
                raise ValueError(
                    f"{where}: render_view = {render_view!r}: use one of {', '.join(VIEWS)}"
                )
        self.design = _design(design)
        base = Settings() if settings is None else settings
        # packed as the pitch stabiliser, which makes pack_model refuse designs without a
        # free FDC (every FDC reshapes the rigid wing); the references mode then switches to
        # the open loop. The actions move only the free FDCs (sim.free_fdcs)
        self.settings = base.with_overrides(control={"controller": "pitch", "kc_mm_per_deg": None})
        try:
            packed = S.pack_model(self.design, self.settings)
        except DesignError as err:
            raise DesignError(
                f"aerobat/PitchHold-v0 moves the FDC references in flight: {err}"
            ) from None
        # the references mode flies the open loop, the gains mode the pitch law, its K_c the
        # actions' (0 at reset)
        model = S.with_controller(packed.model, "pitch" if action_mode == "gains" else "open")
        model = S.with_pitch_gain(model, np.zeros(len(packed.fdc_names)))
        self._packed = replace(packed, model=model)
        m = self._packed.model
        self.fdc_names = self._packed.fdc_names
        self.n_f = len(self.fdc_names)
        self.free = S.pitch_inputs(self.design)  # indices of the FDCs the actions move
        self.free_names = tuple(self.fdc_names[i] for i in self.free)
        self.n_a = len(self.free)
        self.dt = float(self._packed.dt)
        ctrl = self.settings.control
        period = control_period_s
        if period is None:
            # one wingbeat, as the nearest whole number of the packed model's steps (the step
            # may be the design's automatic one, which need not divide a wingbeat)
            period = wingbeat_period_s(ctrl.flap_hz)
            period = max(1, round(period / self.dt)) * self.dt
        n_sub = round(period / self.dt)
        if n_sub < 1 or abs(n_sub * self.dt - period) > 1e-9 * max(1.0, period):
            raise DesignError(
                f"control_period_s = {period:g} s is not a whole number of RK4 steps of "
                f"{self.dt:g} s; use e.g. {max(1, n_sub) * self.dt:g}"
            )
        self.n_sub = int(n_sub)
        self.control_period_s = self.n_sub * self.dt
        if episode_s < self.control_period_s * (1.0 - 1e-9):
            raise ValueError(
                f"{where}: episode_s = {episode_s:g} s is shorter than one control period "
                f"({self.control_period_s:g} s); give a longer episode or a shorter "
                "control_period_s"
            )
        # a whole number of control periods, the nearest
        self.max_steps = max(1, round(episode_s / self.control_period_s))
        self.episode_s = self.max_steps * self.control_period_s
        self.end_on_tumble = tumble_deg is not None
        self.tumble = deg_to_rad(TUMBLE_DEG if tumble_deg is None else tumble_deg)
        self.pitch_ref = deg_to_rad(ctrl.pitch_ref_deg)
        ref_deg = ctrl.pitch_ref_deg
        self.pitch_range_deg = (
            (ref_deg - PITCH_HALF_RANGE_DEG, ref_deg + PITCH_HALF_RANGE_DEG)
            if pitch_range_deg is None
            else (float(pitch_range_deg[0]), float(pitch_range_deg[1]))
        )
        self.wind_half_range = wind_half_range_m_s
        self.l_min = m.fdc[dyn.FDC_MIN].copy()
        self.l_max = m.fdc[dyn.FDC_MAX].copy()
        self.l_zp = m.fdc[dyn.FDC_ZP].copy()  # the references at reset
        self.wind0 = np.asarray(self.settings.aero.wind_m_s, float)
        n_act = self.n_a * (2 if action_mode == "gains" else 1)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        n_obs = len(OBSERVATION) + self.n_f
        # finite where the quantity is bounded (pitch, sin, cos, the mapped FDC lengths), the
        # rates and velocities unbounded
        high = np.full(n_obs, np.inf, dtype=np.float32)
        high[0] = np.float32(math.pi / 2)
        high[5:] = 1.0
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.observation_names = OBSERVATION + tuple(f"fdc_{n}" for n in self.fdc_names)
        self.render_mode = render_mode
        self.render_view = render_view
        self._renderer = None
        # the packed start until the first reset, which starts an episode (step() refuses
        # to go on before)
        self._state = self._state_at(self._packed.model, self._packed.r0)
        self._started = False
        self._trail: list[np.ndarray] = []

    # -- the action mapping -------------------------------------------------------------------

    def lengths_from_action(self, action) -> np.ndarray:
        """FDC references (n_f,) m of an action (n_a,) in [−1, 1] (clipped): −1 → l_min,
        +1 → l_max for each free FDC; a held FDC keeps its reference at reset."""
        a = np.clip(np.asarray(action, dtype=float).reshape(self.n_a), -1.0, 1.0)
        out = self.l_zp.copy()
        lo, hi = self.l_min[self.free], self.l_max[self.free]
        out[self.free] = lo + 0.5 * (a + 1.0) * (hi - lo)
        return out

    def _normalised(self, lengths_m) -> np.ndarray:
        """FDC lengths (n_f,) m mapped as the actions: l_min → −1, l_max → +1."""
        lengths = np.asarray(lengths_m, dtype=float).reshape(self.n_f)
        return 2.0 * (lengths - self.l_min) / (self.l_max - self.l_min) - 1.0

    def action_from_lengths(self, lengths_m) -> np.ndarray:
        """The action (n_a,) float64 that sets the free FDCs' references to those of
        lengths_m (n_f,), m (a held FDC's entry is not an action)."""
        return self._normalised(lengths_m)[self.free]

    def action_from_gains(self, l_zp_m, kc_mm_per_deg) -> np.ndarray:
        """The ``gains`` action (2 n_a,) of l_ref,zp (n_f,) m and K_c (n_f,) mm/deg.

        Raises
        ------
        DesignError
            For a non-zero K_c of a held FDC (:func:`aerobat.sim.check_gains`).
        """
        kc_mm = np.asarray(kc_mm_per_deg, float).reshape(self.n_f)
        S.check_gains(self.design, kc_mm)
        kc = kc_mm[self.free] * 1e-3 * (180.0 / math.pi)
        return np.concatenate([self.action_from_lengths(l_zp_m), kc / self.kc_bound])

    def _initial_action(self) -> np.ndarray:
        """The action that holds the reset's references (and K_c = 0)."""
        if self.action_mode == "gains":
            return self.action_from_gains(self.l_zp, np.zeros(self.n_f))
        return self.action_from_lengths(self.l_zp)

    def model_for(self, model: dyn.Model, a: np.ndarray) -> dyn.Model:
        """The Model flying an action (clipped to [−1, 1]): its FDC references, and in the
        ``gains`` mode its K_c (a held FDC's stays 0)."""
        model = S.with_fdc_ref(model, self.lengths_from_action(a[: self.n_a]))
        if self.action_mode == "gains":
            kc = np.zeros(self.n_f)
            kc[self.free] = a[self.n_a :] * self.kc_bound
            model = S.with_pitch_gain(model, kc)
        return model

    # -- state --------------------------------------------------------------------------------

    @property
    def pitch(self) -> float:
        """θ = asin(−R_WB[2, 0]), rad, positive nose-down (:func:`aerobat.so3.pitch_of`)."""
        return float(pitch_of(self._state.r_wb))

    def observation(self, y: np.ndarray, r_wb: np.ndarray) -> np.ndarray:
        """The observation (:data:`OBSERVATION`, then the FDCs) of a kernel state y, R_WB."""
        omega_b = S.omega_B(y)
        roll = roll_of(r_wb)
        # the ZYX Euler rate of θ from the body rates: θ̇ = q cos φ − r sin φ
        pitch_rate = omega_b[1] * math.cos(roll) - omega_b[2] * math.sin(roll)
        v_b = r_wb.T @ S.velocity_W(y)
        crank = S.crank_angle(y)
        fdc = self._normalised(S.fdc_lengths(y, self.n_f)[0])
        obs = np.empty(len(OBSERVATION) + self.n_f, dtype=np.float32)
        obs[0] = pitch_of(r_wb)
        obs[1] = pitch_rate
        obs[2:5] = v_b
        obs[5] = math.sin(crank)
        obs[6] = math.cos(crank)
        obs[7:] = np.clip(fdc, -1.0, 1.0)  # the FDC loops do not overshoot; rounding might
        return obs

    def _info(
        self, model: dyn.Model, t: float, r_wb: np.ndarray, status: str, reason: str = ""
    ) -> dict[str, Any]:
        pitch = float(pitch_of(r_wb))
        return {
            "t_s": t,
            "pitch_deg": rad_to_deg(pitch),
            "pitch_error_deg": rad_to_deg(pitch - self.pitch_ref),
            "fdc_ref_m": S.fdc_ref(model)[0],
            "kc_mm_per_deg": S.pitch_gain(model) * (1e3 * math.pi / 180.0),
            "status": status,
            "reason": reason,
        }

    def _state_at(self, model: dyn.Model, r_wb: np.ndarray) -> State:
        """At rest at the packed start (the references of ``model``), attitude R_WB."""
        y = self._packed.y0.copy()
        return State(
            model=model,
            y=y,
            r_wb=np.ascontiguousarray(r_wb),
            q1=self._packed.q1_0.copy(),
            t=0.0,
            steps=0,
            action=self._initial_action(),
            observation=self.observation(y, r_wb),
            info=self._info(model, 0.0, r_wb, "ok"),
        )

    # -- the pure step --------------------------------------------------------------------------

    def initial_state(self, pitch_deg: float, wind_m_s) -> State:
        """The episode's start: at rest at the FDC references, pitch θ (deg), the wind (3,)
        m/s, W. Pure: reads only the environment's constants."""
        model = S.with_wind(self._packed.model, wind_m_s)
        model = S.with_pitch_gain(S.with_fdc_ref(model, self.l_zp), np.zeros(self.n_f))
        state = self._state_at(model, rot_y(deg_to_rad(pitch_deg)))
        info = {**state.info, "wind_m_s": S.wind_W(model), "initial_pitch_deg": pitch_deg}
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
        error = float(pitch_of(r)) - self.pitch_ref
        reward = -(error**2) - self.action_weight * float(np.sum((a - state.action) ** 2))
        terminated = True
        if status != dyn.STATUS_OK:
            info = self._info(
                model,
                t,
                r,
                "failed",
                f"stopped at t = {t:.4f} s: {S.failure_reason(self._packed, status, y, q1)}",
            )
        elif self.end_on_tumble and abs(error) > self.tumble:
            info = self._info(
                model,
                t,
                r,
                "tumbled",
                f"|θ − θ_ref| = {abs(rad_to_deg(error)):.1f}° > {rad_to_deg(self.tumble):g}° at "
                f"t = {t:.4f} s",
            )
        elif self.end_on_tumble and r[2, 2] < 0.0:
            info = self._info(
                model,
                t,
                r,
                "tumbled",
                f"the body turned over (its z axis {math.degrees(math.asin(-r[2, 2])):.0f}° "
                f"below the horizon) at t = {t:.4f} s",
            )
        else:
            terminated = False
            info = self._info(model, t, r, "ok")
        if terminated:
            reward -= (self.max_steps - steps) * self.tumble**2
        observation = self.observation(y, r)
        return stepped(
            model, y, r, q1, t, steps, a, observation, reward, terminated, info, self.max_steps
        )

    # -- the Gymnasium API: checks, then the pure step ------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start at rest at the FDC references; the initial pitch and wind drawn from the
        stated ranges (or given in ``options``: ``pitch_deg``, ``wind_m_s``).

        Raises
        ------
        ValueError
            For options that are not a dict, an unknown key (:data:`RESET_OPTIONS`), a pitch
            that is not a finite angle within ±:data:`PITCH_LIMIT_DEG`, or a wind that is not
            three finite numbers (m/s, W). Nothing changes then: a running episode goes on.
        """
        given = check_options(  # before anything changes
            f"{ENV_ID} reset(options=...)",
            options,
            RESET_OPTION_BOUNDS,
            "{'pitch_deg': 33.0, 'wind_m_s': (-2.0, 0.0, 0.0)}",
        )
        super().reset(seed=seed)
        pitch_deg = given.get("pitch_deg")
        wind = given.get("wind_m_s")
        if pitch_deg is None:
            pitch_deg = float(self.np_random.uniform(*self.pitch_range_deg))
        if wind is None:
            wind = self.wind0 + self.np_random.uniform(-1.0, 1.0, 3) * self.wind_half_range
        self._state = self.initial_state(pitch_deg, wind)
        self._started = True
        self._trail = [S.position_W(self._state.y).copy()]
        return self._state.observation, dict(self._state.info)

    def step(self, action):
        """Apply the action for one control period (:meth:`step_state`).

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
        self._trail.append(S.position_W(s.y).copy())
        del self._trail[:-TRAIL_POINTS]
        return s.observation, s.reward, s.terminated, s.truncated, dict(s.info)

    def render(self):
        """The current frame (h, w, 3) uint8 (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        from aerobat.plots import animation as A

        if self._renderer is None:
            self._renderer = A.RobotRenderer(
                A.RobotShape.from_packed(self._packed),
                view=self.render_view,
                title=f"{self.design.name}: aerobat/PitchHold-v0",
                pitch_ref=self.pitch_ref,
            )
        s = self._state
        state = A.FrameState(
            t=s.t,
            x_W=S.position_W(s.y).copy(),
            R_WB=s.r_wb,
            theta=S.joint_angles(s.y).copy(),
            v_W=S.velocity_W(s.y).copy(),
            pitch=self.pitch,
            trail_W=np.array(self._trail),
        )
        return self._renderer.render(state)

    def close(self):
        self._renderer = None

    # -- the seed's stabiliser as a policy --------------------------------------------------------

    def stabiliser_policy(self, kc_mm_per_deg, l_zp_m=None, lead_s: float = 0.0):
        """The seed's pitch stabiliser (eq. 22) as a policy ``obs -> action``.

        In the ``references`` mode: l_ref = clip(l_ref,zp + K_c (θ_ref − θ'), l_min, l_max),
        θ' = θ + lead_s θ̇ from the observation (lead_s = half the control period makes up
        for most of the hold's delay); in the ``gains`` mode the constant action
        (l_ref,zp, K_c), which the kernel evaluates at every RK stage.

        Parameters
        ----------
        kc_mm_per_deg : (n_f,) array
            K_c, mm of FDC length per degree of pitch error (0 for a held FDC).
        l_zp_m : (n_f,) array, optional
            l_ref,zp, m (default: the settings' FDC references).
        lead_s
            The references mode: predict the pitch this far ahead, s.
        """
        kc_mm = np.asarray(kc_mm_per_deg, float)
        if kc_mm.shape != (self.n_f,):
            raise ValueError(f"K_c needs {self.n_f} values, one per FDC; got {kc_mm.size}")
        S.check_gains(self.design, kc_mm)  # a held FDC's K_c is 0
        kc = kc_mm * 1e-3 * (180.0 / math.pi)  # m/rad
        l_zp = self.l_zp if l_zp_m is None else np.asarray(l_zp_m, float)
        if self.action_mode == "gains":
            if np.any(np.abs(kc) > self.kc_bound):
                raise ValueError(
                    f"K_c {kc_mm.tolist()} mm/deg is outside the gains mode's "
                    f"±{self.kc_bound * 1e3 * math.pi / 180.0:g} mm/deg (kc_bound_mm_per_deg)"
                )
            action = self.action_from_gains(l_zp, kc_mm)
            return lambda obs: action

        def policy(obs):
            pitch = float(obs[0]) + lead_s * float(obs[1])
            l_ref = fdc_reference_np(l_zp, kc, self.l_min, self.l_max, self.pitch_ref, pitch, True)
            return self.action_from_lengths(l_ref)

        return policy


class PitchHoldVectorEnv(SyncVectorEnv):
    """N :class:`PitchHoldEnv` stepped on threads: the compiled rollout releases the GIL, so
    the environments run in parallel, one per core, on the one compiled kernel (as
    :func:`aerobat.flight.simulate_batch`). The semantics are :class:`SyncVectorEnv`'s
    (autoreset modes included); only the stepping is parallel.

    Parameters
    ----------
    num_envs
        Number of environments.
    workers
        Threads (default: the number of cores).
    autoreset_mode
        As :class:`SyncVectorEnv` (default ``NEXT_STEP``).
    **kwargs
        Passed to every :class:`PitchHoldEnv`.
    """

    def __init__(
        self,
        num_envs: int,
        workers: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        **kwargs,
    ):
        super().__init__(
            [partial(PitchHoldEnv, **kwargs) for _ in range(num_envs)],
            copy=copy,
            autoreset_mode=autoreset_mode,
        )
        self._pool = ThreadPoolExecutor(min(num_envs, workers or os.cpu_count() or 1))

    def _transition(self, i: int, action):
        env = self.envs[i]
        mode = self.autoreset_mode
        if mode == AutoresetMode.NEXT_STEP and self._autoreset_envs[i]:
            obs, info = env.reset()
            return obs, 0.0, False, False, info, None
        if mode == AutoresetMode.DISABLED and self._autoreset_envs[i]:
            raise RuntimeError(f"environment {i} ended: reset it first (autoreset disabled)")
        obs, reward, terminated, truncated, info = env.step(action)
        final = None
        if mode == AutoresetMode.SAME_STEP and (terminated or truncated):
            final = {"final_obs": obs, "final_info": info}
            obs, info = env.reset()
        return obs, reward, terminated, truncated, info, final

    def step(self, actions):
        """Step every environment (in parallel) and batch the results."""
        per_env = list(iterate(self.action_space, actions))
        results = list(self._pool.map(self._transition, range(self.num_envs), per_env))
        infos: dict = {}
        for i, (obs, reward, terminated, truncated, info, final) in enumerate(results):
            self._env_obs[i] = obs
            self._rewards[i] = reward
            self._terminations[i] = terminated
            self._truncations[i] = truncated
            if final is not None:
                infos = self._add_info(infos, final, i)
            infos = self._add_info(infos, info, i)
        self._observations = concatenate(
            self.single_observation_space, self._env_obs, self._observations
        )
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (
            deepcopy(self._observations) if self.copy else self._observations,
            np.copy(self._rewards),
            np.copy(self._terminations),
            np.copy(self._truncations),
            infos,
        )

    def close_extras(self, **kwargs) -> None:
        self._pool.shutdown(wait=True)
        super().close_extras(**kwargs)
