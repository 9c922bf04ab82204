"""What every environment shares: the frozen :class:`State` of an episode, the kernel call of
one control period, and the checks of arguments, reset options and actions.

An environment is a shell over a pure step (STYLE.md, as brax's ``step(state, action) ->
State``): its ``step_state(state, action)`` reads only the environment's constants (set in
``__init__``, never changed after) and returns a new :class:`State`; it changes the packed
Model only through :mod:`aerobat.sim`'s named setters (``with_fdc_ref``, ``with_wind``, …),
which copy. The Gymnasium class validates its input (:func:`check_action`,
:func:`check_options`, :func:`check_running`), delegates, and keeps the state it returns.
"""

from __future__ import annotations

import difflib
import math
import numbers
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import numpy as np

from aerobat import dynamics as dyn
from aerobat import sim as S


@dataclass(frozen=True)
class State:
    """One moment of an episode, after a reset or a step.

    Attributes
    ----------
    model : aerobat.dynamics.Model
        The packed model as the episode's actions and reset set it (references, wind, gains).
    y : (n_state,) array
        The kernel's state (:mod:`aerobat.dynamics` ``Y_*``; read with :mod:`aerobat.sim`'s
        accessors).
    r_wb : (3, 3) array
        R_WB.
    q1 : (2, n_q) array
        The KS coordinates of both wings.
    t : float
        s since the reset.
    steps : int
        Control periods since the reset.
    action : array
        The last action applied (clipped to [−1, 1]; at reset the one holding the references).
    observation : float32 array
    reward : float
        The last step's (0 at reset).
    terminated, truncated : bool
        The Gymnasium episode ends.
    info : dict
        The last step's (or the reset's) info, ``status`` and ``reason`` included.
    """

    model: dyn.Model
    y: np.ndarray
    r_wb: np.ndarray
    q1: np.ndarray
    t: float
    steps: int
    action: np.ndarray
    observation: np.ndarray
    reward: float = 0.0
    terminated: bool = False
    truncated: bool = False
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def done(self) -> bool:
        """Terminated or truncated: the episode is over."""
        return self.terminated or self.truncated

    def why_ended(self, episode_s: float) -> str:
        """Why a step after this state is refused (a finished state only)."""
        if self.terminated:
            return f"the episode ended at t = {self.t:.4f} s ({self.info['status']})"
        return f"the episode reached its time limit episode_s = {episode_s:g} s"


class EpisodeView:
    """The episode's state as both environments show it: ``state``, ``packed``, ``t``, the
    kernel's y and R_WB by name (tests and notebooks set R_WB to try a state), and the
    observation of the current state. A host keeps ``_state`` (:class:`State`) and
    ``_packed`` (:class:`aerobat.sim.Packed`) and defines ``observation(y, r_wb)``."""

    @property
    def state(self) -> State:
        """The episode's current :class:`State`."""
        return self._state

    @property
    def packed(self):
        """The packed model and start, its Model as the episode's state flies it (the
        references and wind of the last step or reset)."""
        return replace(self._packed, model=self._state.model)

    @property
    def t(self) -> float:
        """Simulated time since the reset, s."""
        return self._state.t

    @property
    def _y(self) -> np.ndarray:
        return self._state.y

    @property
    def _r(self) -> np.ndarray:
        return self._state.r_wb

    @_r.setter
    def _r(self, r_wb: np.ndarray) -> None:
        self._state = replace(self._state, r_wb=r_wb)

    def _observe(self) -> np.ndarray:
        return self.observation(self._state.y, self._state.r_wb)


def stepped(
    model, y, r_wb, q1, t, steps, action, observation, reward, terminated, info, max_steps
) -> State:
    """The State after a step (:class:`State`'s fields in order); truncated where the episode
    reaches ``max_steps`` control periods without having ended."""
    return State(
        model=model,
        y=y,
        r_wb=r_wb,
        q1=q1,
        t=t,
        steps=steps,
        action=action,
        observation=observation,
        reward=float(reward),
        terminated=terminated,
        truncated=not terminated and steps >= max_steps,
        info=info,
    )


def fly(
    state: State, model: dyn.Model, dt: float, n_sub: int
) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray]:
    """One control period of n_sub RK4 steps of the kernel from ``state`` on ``model``:
    (status, steps done, y, R_WB, q1). No samples are saved (save_every beyond n_steps): the
    kernel's state is all an environment needs."""
    _, status, n_done, y, r, q1 = S.rollout(
        model, state.y, state.r_wb, state.q1, dt, n_sub, n_sub + 1, state.t, False
    )
    return status, n_done, y, r, q1


# ---------------------------------------------------------------------------------------------
# Checks: one ValueError naming where, the name and the value


def is_real(x) -> bool:
    """A real number (not a bool, a string or a complex)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)


def number(where: str, name: str, value, low: float, high: float, *, open_low=False) -> float:
    """value as a float if it is a finite real in [low, high] (or (low, high]), else one
    ValueError naming where, the name and the value."""
    ok = is_real(value) and math.isfinite(value)
    ok = ok and (low < value if open_low else low <= value) and value <= high
    if not ok:
        bound = f"{'(' if open_low else '['}{low:g}, {high:g}]"
        raise ValueError(f"{where}: {name} = {value!r}: needs a finite number in {bound}")
    return float(value)


def vector(where: str, name: str, value, n: int, low: float, high: float) -> np.ndarray:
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


def unknown_key(where: str, key, known: tuple[str, ...]) -> ValueError:
    """The ValueError for an unknown key, with the closest known one."""
    close = difflib.get_close_matches(str(key), known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ValueError(f"{where}: unknown key {key!r}{hint}; the keys are {', '.join(known)}")


@dataclass(frozen=True)
class Option:
    """A reset option: a number in [low, high], or a vector of ``size`` numbers."""

    low: float
    high: float
    size: int | None = None


def check_options(
    where: str, options, known: dict[str, Option], example: str
) -> dict[str, float | np.ndarray]:
    """reset's ``options`` checked against ``known``: None or a dict of known keys, each value
    inside its bounds; one ValueError naming the key and its value otherwise. Returns the
    given values (floats, or float arrays for vectors)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(
            f"{where}: options = {options!r}: needs a dict such as {example} (or None)"
        )
    for key in options:
        if key not in known:
            raise unknown_key(where, key, tuple(known))
    out: dict[str, float | np.ndarray] = {}
    for key, spec in known.items():
        if key in options:
            value, name = options[key], f"{key!r}"
            if spec.size is None:
                out[key] = number(where, name, value, spec.low, spec.high)
            else:
                out[key] = vector(where, name, value, spec.size, spec.low, spec.high)
    return out


def check_action(where: str, action, shape: tuple[int, ...]) -> np.ndarray:
    """The action as a float array of the action space's shape, clipped to [−1, 1]; one
    ValueError for anything else (no reshaping, no complex parts dropped, no NaN)."""
    arr = np.asarray(action) if not isinstance(action, str | bytes | dict) else None
    if arr is None or arr.shape != shape or arr.dtype.kind not in "fiu":
        got = "a string or dict" if arr is None else f"shape {arr.shape} of {arr.dtype}"
        raise ValueError(
            f"{where}: the action needs shape {shape} of real numbers in [−1, 1] "
            f"(action_space); got {got}: {action!r}"
        )
    a = arr.astype(float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: action {a.tolist()} is not finite")
    return np.clip(a, -1.0, 1.0)


def check_running(where: str, state: State | None, episode_s: float) -> None:
    """Raise ``gymnasium.error.ResetNeeded`` before the first reset and after an episode
    ended (terminated or truncated)."""
    if state is None:
        why = "no episode has started"
    elif state.done:
        why = state.why_ended(episode_s)
    else:
        return
    raise gym.error.ResetNeeded(f"{where}: {why}; call reset() to start an episode")
