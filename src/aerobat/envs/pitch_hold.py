"""``aerobat/PitchHold-v0``: hold the body's pitch with the four FDC length references.

A Gymnasium environment on the compiled flight kernel (:func:`aerobat.sim.rollout`): one packed
model per environment, packed once; an action sets the FDC rows of the model in place
(``Model.fdc``: both wings track the same references), and the kernel integrates one control
period from the last state. The argument types never change between calls, so nothing is
recompiled after the first rollout of the process.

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

import difflib
import math
import numbers
import os
from concurrent.futures import ThreadPoolExecutor
from copy import deepcopy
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
from aerobat.design import Design, DesignError, load_design
from aerobat.design.settings import Settings
from aerobat.metrics import wingbeat_period_s
from aerobat.so3 import rot_y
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
#: the keys ``reset(options=...)`` reads
RESET_OPTIONS = ("pitch_deg", "wind_m_s")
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
    return design if isinstance(design, Design) else load_design(design)


def _is_real(x) -> bool:
    """A real number (not a bool, a string or a complex)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)


def _number(where: str, name: str, value, low: float, high: float, *, open_low=False) -> float:
    """value as a float if it is a finite real in [low, high] (or (low, high]), else one
    ValueError naming where, the name and the value."""
    ok = _is_real(value) and math.isfinite(value)
    ok = ok and (low < value if open_low else low <= value) and value <= high
    if not ok:
        bound = f"{'(' if open_low else '['}{low:g}, {high:g}]"
        raise ValueError(f"{where}: {name} = {value!r}: needs a finite number in {bound}")
    return float(value)


def _vector(where: str, name: str, value, n: int, low: float, high: float) -> np.ndarray:
    """value as a float array (n,) of finite reals in [low, high], else one ValueError."""
    arr = np.asarray(value) if not isinstance(value, str | bytes | dict) else None
    ok = (
        arr is not None
        and arr.shape == (n,)
        and arr.dtype.kind in "fiu"
        and bool(np.all(np.isfinite(arr)))
        and bool(np.all((arr >= low) & (arr <= high)))
    )
    if not ok:
        raise ValueError(
            f"{where}: {name} = {value!r}: needs {n} finite numbers in [{low:g}, {high:g}]"
        )
    return arr.astype(float)


def _unknown_key(where: str, key, known: tuple[str, ...]) -> ValueError:
    close = difflib.get_close_matches(str(key), known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ValueError(f"{where}: unknown key {key!r}{hint}; the keys are {', '.join(known)}")


class PitchHoldEnv(gym.Env):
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
        kc_bound_mm_per_deg = _number(
            where, "kc_bound_mm_per_deg", kc_bound_mm_per_deg, 0.0, math.inf, open_low=True
        )
        self.action_mode = action_mode
        self.kc_bound = kc_bound_mm_per_deg * 1e-3 * (180.0 / math.pi)  # m/rad
        self.action_weight = _number(where, "action_weight", action_weight, 0.0, math.inf)
        if tumble_deg is not None:
            tumble_deg = _number(where, "tumble_deg", tumble_deg, 0.0, 180.0, open_low=True)
        episode_s = _number(where, "episode_s", episode_s, 0.0, MAX_EPISODE_S, open_low=True)
        if control_period_s is not None:
            control_period_s = _number(
                where, "control_period_s", control_period_s, 0.0, episode_s, open_low=True
            )
        if pitch_range_deg is not None:
            pitch_range_deg = _vector(
                where, "pitch_range_deg", pitch_range_deg, 2, -PITCH_LIMIT_DEG, PITCH_LIMIT_DEG
            )
            if pitch_range_deg[0] > pitch_range_deg[1]:
                raise ValueError(
                    f"{where}: pitch_range_deg = {tuple(pitch_range_deg.tolist())}: needs "
                    "(low, high) with low ≤ high"
                )
        wind_half_range_m_s = _vector(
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
            self.packed = S.pack_model(self.design, self.settings)
        except DesignError as err:
            raise DesignError(
                f"aerobat/PitchHold-v0 moves the FDC references in flight: {err}"
            ) from None
        m = self.packed.model
        m.ints[dyn.F_CLOSED_LOOP] = int(action_mode == "gains")
        m.fdc[dyn.FDC_KC, :] = 0.0
        self.fdc_names = self.packed.fdc_names
        self.n_f = len(self.fdc_names)
        self.free = S.pitch_inputs(self.design)  # indices of the FDCs the actions move
        self.free_names = tuple(self.fdc_names[i] for i in self.free)
        self.n_a = len(self.free)
        self.dt = float(self.packed.dt)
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
        self._y = self.packed.y0.copy()
        self._r = self.packed.r0.copy()
        self._q1 = self.packed.q1_0.copy()
        self._steps = 0
        self._t = 0.0
        self._a_prev = self._initial_action()
        self._trail: list[np.ndarray] = []
        # why step() refuses to go on (None: an episode is running): reset() starts one
        self._ended: str | None = "no episode has started"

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

    def _apply(self, a: np.ndarray) -> None:
        """Write an action (clipped to [−1, 1]) into the model's FDC rows."""
        m = self.packed.model
        m.fdc[dyn.FDC_ZP, :] = self.lengths_from_action(a[: self.n_a])
        if self.action_mode == "gains":
            m.fdc[dyn.FDC_KC, self.free] = a[self.n_a :] * self.kc_bound  # held: stay 0

    # -- state --------------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Simulated time since the reset, s."""
        return self._t

    @property
    def pitch(self) -> float:
        """θ = asin(−R_WB[2, 0]), rad, positive nose-down."""
        return math.asin(min(1.0, max(-1.0, -self._r[2, 0])))

    def _observe(self) -> np.ndarray:
        y, r = self._y, self._r
        v = y[dyn.Y_V : dyn.Y_V + 10]
        omega_b = v[7:10]
        roll = math.atan2(r[2, 1], r[2, 2])
        # the ZYX Euler rate of θ from the body rates: θ̇ = q cos φ − r sin φ
        pitch_rate = omega_b[1] * math.cos(roll) - omega_b[2] * math.sin(roll)
        v_b = r.T @ v[4:7]
        crank = y[dyn.Y_CRANK]
        fdc = self._normalised(y[dyn.Y_FDC : dyn.Y_FDC + self.n_f])
        obs = np.empty(len(OBSERVATION) + self.n_f, dtype=np.float32)
        obs[0] = self.pitch
        obs[1] = pitch_rate
        obs[2:5] = v_b
        obs[5] = math.sin(crank)
        obs[6] = math.cos(crank)
        obs[7:] = np.clip(fdc, -1.0, 1.0)  # the FDC loops do not overshoot; rounding might
        return obs

    def _info(self, status: str, reason: str = "") -> dict[str, Any]:
        return {
            "t_s": self._t,
            "pitch_deg": rad_to_deg(self.pitch),
            "pitch_error_deg": rad_to_deg(self.pitch - self.pitch_ref),
            "fdc_ref_m": self.packed.model.fdc[dyn.FDC_ZP].copy(),
            "kc_mm_per_deg": self.packed.model.fdc[dyn.FDC_KC] * (1e3 * math.pi / 180.0),
            "status": status,
            "reason": reason,
        }

    # -- the Gymnasium API ----------------------------------------------------------------------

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
        pitch_deg, wind = self._options(options)  # before anything changes
        super().reset(seed=seed)
        if pitch_deg is None:
            pitch_deg = float(self.np_random.uniform(*self.pitch_range_deg))
        if wind is None:
            wind = self.wind0 + self.np_random.uniform(-1.0, 1.0, 3) * self.wind_half_range
        m = self.packed.model
        m.vec[dyn.V_V_INF, :] = wind
        m.fdc[dyn.FDC_ZP, :] = self.l_zp
        m.fdc[dyn.FDC_KC, :] = 0.0
        self._y = self.packed.y0.copy()
        self._r = np.ascontiguousarray(rot_y(deg_to_rad(pitch_deg)))
        self._q1 = self.packed.q1_0.copy()
        self._steps = 0
        self._t = 0.0
        self._a_prev = self._initial_action()
        self._trail = [self._y[dyn.Y_X : dyn.Y_X + 3].copy()]
        self._ended = None
        info = self._info("ok")
        info["wind_m_s"] = wind.copy()
        info["initial_pitch_deg"] = pitch_deg
        return self._observe(), info

    def _options(self, options) -> tuple[float | None, np.ndarray | None]:
        """The initial pitch (deg) and wind (3,) m/s W of reset's options (None: draw it)."""
        where = f"{ENV_ID} reset(options=...)"
        if options is None:
            return None, None
        if not isinstance(options, dict):
            raise ValueError(
                f"{where}: options = {options!r}: needs a dict such as "
                "{'pitch_deg': 33.0, 'wind_m_s': (-2.0, 0.0, 0.0)} (or None)"
            )
        for key in options:
            if key not in RESET_OPTIONS:
                raise _unknown_key(where, key, RESET_OPTIONS)
        pitch_deg = wind = None
        if "pitch_deg" in options:
            pitch_deg = _number(
                where, "'pitch_deg'", options["pitch_deg"], -PITCH_LIMIT_DEG, PITCH_LIMIT_DEG
            )
        if "wind_m_s" in options:
            wind = _vector(where, "'wind_m_s'", options["wind_m_s"], 3, -math.inf, math.inf)
        return pitch_deg, wind

    def _action(self, action) -> np.ndarray:
        """The action as a float array of the action space's shape, clipped to [−1, 1]; one
        ValueError for anything else (no reshaping, no complex parts dropped, no NaN)."""
        shape = self.action_space.shape
        arr = np.asarray(action) if not isinstance(action, str | bytes | dict) else None
        if arr is None or arr.shape != shape or arr.dtype.kind not in "fiu":
            got = "a string or dict" if arr is None else f"shape {arr.shape} of {arr.dtype}"
            raise ValueError(
                f"{ENV_ID} step: the action needs shape {shape} of real numbers in [−1, 1] "
                f"(action_space); got {got}: {action!r}"
            )
        a = arr.astype(float)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{ENV_ID} step: action {a.tolist()} is not finite")
        return np.clip(a, -1.0, 1.0)

    def step(self, action):
        """Apply the action for one control period.

        Raises
        ------
        gymnasium.error.ResetNeeded
            Before the first :meth:`reset` and after an episode ended (terminated or
            truncated): call ``reset()``.
        ValueError
            For an action that is not of the action space's shape and real (:meth:`_action`).
        """
        if self._ended is not None:
            raise gym.error.ResetNeeded(
                f"{ENV_ID} step: {self._ended}; call reset() to start an episode"
            )
        a = self._action(action)
        self._apply(a)
        m = self.packed.model
        # save_every beyond n_steps: no samples, the kernel's state is all the env needs
        _, status, n_done, y, r, q1 = S.rollout(
            m, self._y, self._r, self._q1, self.dt, self.n_sub, self.n_sub + 1, self._t, False
        )
        self._y, self._r, self._q1 = y, r, q1
        self._t += n_done * self.dt
        self._steps += 1
        self._trail.append(y[dyn.Y_X : dyn.Y_X + 3].copy())
        del self._trail[:-TRAIL_POINTS]
        error = self.pitch - self.pitch_ref
        reward = -(error**2) - self.action_weight * float(np.sum((a - self._a_prev) ** 2))
        self._a_prev = a
        terminated = True
        if status != dyn.STATUS_OK:
            info = self._info(
                "failed",
                f"stopped at t = {self._t:.4f} s: {S.failure_reason(self.packed, status, y, q1)}",
            )
        elif self.end_on_tumble and abs(error) > self.tumble:
            info = self._info(
                "tumbled",
                f"|θ − θ_ref| = {abs(rad_to_deg(error)):.1f}° > {rad_to_deg(self.tumble):g}° at "
                f"t = {self._t:.4f} s",
            )
        elif self.end_on_tumble and r[2, 2] < 0.0:
            info = self._info(
                "tumbled",
                f"the body turned over (its z axis {math.degrees(math.asin(-r[2, 2])):.0f}° "
                f"below the horizon) at t = {self._t:.4f} s",
            )
        else:
            terminated = False
            info = self._info("ok")
        if terminated:
            reward -= (self.max_steps - self._steps) * self.tumble**2
            self._ended = f"the episode ended at t = {self._t:.4f} s ({info['status']})"
        truncated = not terminated and self._steps >= self.max_steps
        if truncated:
            self._ended = f"the episode reached its time limit episode_s = {self.episode_s:g} s"
        return self._observe(), float(reward), terminated, truncated, info

    def render(self):
        """The current frame (h, w, 3) uint8 (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        from aerobat.plots import animation as A

        if self._renderer is None:
            self._renderer = A.RobotRenderer(
                A.RobotShape.from_packed(self.packed),
                view=self.render_view,
                title=f"{self.design.name}: aerobat/PitchHold-v0",
                pitch_ref=self.pitch_ref,
            )
        y = self._y
        theta = y[dyn.Y_TH : dyn.Y_TH + 4].copy()
        state = A.FrameState(
            t=self._t,
            x_W=y[dyn.Y_X : dyn.Y_X + 3].copy(),
            R_WB=self._r,
            theta=theta,
            v_W=y[dyn.Y_V + 4 : dyn.Y_V + 7].copy(),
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
