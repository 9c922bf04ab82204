"""Gymnasium environments on the flight kernel; importing this package registers them.

``aerobat/PitchHold-v0`` (:class:`~aerobat.envs.pitch_hold.PitchHoldEnv`): hold the body's pitch
with the FDC length references. ``gymnasium.make("aerobat/PitchHold-v0", **kwargs)`` makes one;
``gymnasium.make_vec("aerobat/PitchHold-v0", num_envs=N)`` makes N stepped on threads
(:class:`~aerobat.envs.pitch_hold.PitchHoldVectorEnv`). ``aerobat/AttitudeHold-v0``
(:class:`~aerobat.envs.attitude_hold.AttitudeHoldEnv`): hold roll, pitch and yaw rate with
per-wing FDC references. Needs the optional ``gymnasium``
package: ``pip install 'aerobat[gym]'``.
"""

from __future__ import annotations

try:
    import gymnasium as gym
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "aerobat.envs needs the optional gymnasium package: pip install 'aerobat[gym]'"
    ) from err

from aerobat.envs.attitude_hold import ENV_ID as ATTITUDE_HOLD_ID
from aerobat.envs.attitude_hold import AttitudeHoldEnv
from aerobat.envs.pitch_hold import ENV_ID, OBSERVATION, PitchHoldEnv, PitchHoldVectorEnv

PITCH_HOLD_ID = ENV_ID

if ATTITUDE_HOLD_ID not in gym.envs.registry:
    gym.register(id=ATTITUDE_HOLD_ID, entry_point="aerobat.envs.attitude_hold:AttitudeHoldEnv")

if PITCH_HOLD_ID not in gym.envs.registry:
    gym.register(
        id=PITCH_HOLD_ID,
        entry_point="aerobat.envs.pitch_hold:PitchHoldEnv",
        vector_entry_point="aerobat.envs.pitch_hold:PitchHoldVectorEnv",
    )

__all__ = [
    "ATTITUDE_HOLD_ID",
    "OBSERVATION",
    "PITCH_HOLD_ID",
    "AttitudeHoldEnv",
    "PitchHoldEnv",
    "PitchHoldVectorEnv",
]
