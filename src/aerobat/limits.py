"""The bounds that keep every run finite: work and memory estimated before a command starts.

Every command that computes estimates, from its options and settings alone, the work it will
do (RK4 steps, crank samples, video frames, rollouts) and the memory it will hold, and refuses
above the limits below with :class:`LimitError`: one line naming the option (or settings key),
the estimate, the limit and the way out. Nothing is computed or written first. The limits are
far above every use documented in the project (the seed's pipeline, the figures, the tests):
they exist to turn a slip of the keyboard (``--dt 1e-300``, ``--speed 1e-9``) into a message
instead of a run with no end or a machine out of memory.

docs/reliability.md §7 lists them (tests/test_limits.py checks that table against this module).

This module imports nothing of aerobat, so any layer may use it (as :mod:`aerobat.units`).
"""

from __future__ import annotations

import math

#: RK4 steps of one run: a flight, a load-cell measurement (spin-up and averaged wingbeats,
#: summed over a sweep's points), a settling run of the wingbeat map. 600 s (the longest
#: flight the settings allow) at a tenth of the default 1e-4-s step; about 11 minutes of one
#: core at the kernel's 94 000 steps/s (docs/performance.md)
MAX_RK4_STEPS = 60_000_000
#: RK4 steps of one wingbeat of an analysis that flies whole wingbeats (load cell, trim,
#: stability, K_c synthesis): a wingbeat of 10 s at the default step, i.e. 0.1 Hz
MAX_WINGBEAT_STEPS = 100_000
#: memory one command plans to hold for its results, bytes (a quarter of an 8-GB laptop)
MAX_MEMORY_BYTES = 2 * 1024**3
#: bytes held per saved sample of a flight and per column: 8 (a double) times the copies alive
#: at once at the end of a run (the kernel's pieces, their concatenation, the named arrays,
#: the HDF5 image written from memory)
FLIGHT_SAMPLE_COPIES = 4
#: crank samples of one revolution (linkage sweep and plot sensitivity --points, the
#: wingbeat animation's --crank-deg-step): 0.01° between samples
MAX_SWEEP_POINTS = 36_000
#: frames of one animation: 20 minutes of video at 25 frames per second
MAX_FRAMES = 30_000
#: pixels of one animation frame (width × height): 4K UHD, 3840 × 2160
MAX_FRAME_PIXELS = 3840 * 2160
#: frames per second of an animation: GIF stores each frame's delay in centiseconds (at most
#: 655 s) and video players expect at most a few hundred
MIN_FPS = 0.1
MAX_FPS = 240.0
#: rollouts of one optimisation (--budget plus --refine)
MAX_ROLLOUTS = 100_000
#: points of a load-cell sweep (--sweep START:STOP:STEP)
MAX_LOADCELL_POINTS = 1000
#: low/nominal/high FDC corners a design's checks visit (3^n for n FDCs: 7 FDCs, each corner a
#: crank revolution; 20 FDCs were 3.5e9 corners, running past a minute with no end)
MAX_FDC_CORNERS = 3**7
#: an LQR weight (--q-pitch, --r-fdc, …) lies within these: 18 decades, beyond which the
#: discrete Riccati equation of a wingbeat map loses every digit (1e308 found no solution)
MIN_LQR_WEIGHT = 1e-9
MAX_LQR_WEIGHT = 1e9

#: every limit, by name (the docs table and its test read this)
LIMITS = {
    "MAX_RK4_STEPS": MAX_RK4_STEPS,
    "MAX_WINGBEAT_STEPS": MAX_WINGBEAT_STEPS,
    "MAX_MEMORY_BYTES": MAX_MEMORY_BYTES,
    "MAX_SWEEP_POINTS": MAX_SWEEP_POINTS,
    "MAX_FRAMES": MAX_FRAMES,
    "MAX_FRAME_PIXELS": MAX_FRAME_PIXELS,
    "MIN_FPS": MIN_FPS,
    "MAX_FPS": MAX_FPS,
    "MAX_ROLLOUTS": MAX_ROLLOUTS,
    "MAX_LOADCELL_POINTS": MAX_LOADCELL_POINTS,
    "MAX_FDC_CORNERS": MAX_FDC_CORNERS,
    "MIN_LQR_WEIGHT": MIN_LQR_WEIGHT,
    "MAX_LQR_WEIGHT": MAX_LQR_WEIGHT,
}


class LimitError(ValueError):
    """Work or memory above a limit of this module: the message names the option, the
    estimate, the limit and the way out."""


def amount(value: float) -> str:
    """A count as people read it: 36000, 60,000,000, 1.5e+10."""
    if not math.isfinite(value):
        return str(value)
    if value == int(value) and abs(value) < 1e10:
        return f"{int(value):,}" if abs(value) >= 1e5 else f"{int(value)}"
    return f"{value:.3g}"


def gigabytes(n_bytes: float) -> str:
    return f"{n_bytes / 1e9:.3g} GB" if math.isfinite(n_bytes) else str(n_bytes)


def refuse_above(
    needed: float, limit_name: str, *, unit: str, what: str, way_out: str, shown=amount
) -> None:
    """Raise :class:`LimitError` when ``needed`` (NaN too) exceeds the limit ``limit_name``.

    The message reads: ``{what} needs {needed} {unit}, above the limit of {limit} {unit}
    (aerobat.limits.{limit_name}): {way_out}``.
    """
    limit = LIMITS[limit_name]
    if not needed <= limit:
        raise LimitError(
            f"{what} needs {shown(needed)} {unit}, above the limit of {shown(limit)} {unit} "
            f"(aerobat.limits.{limit_name}): {way_out}"
        )


def step_count(t_end_s: float, dt_s: float) -> int:
    """RK4 steps that cover ``t_end_s``: t_end / dt rounded to the nearest whole number when it
    is one within floating-point rounding (4 s / 1e-4 s = 39999.999999999996 is 40000 steps),
    else rounded up, so that a run never stops short of its t_end (0.00015 s at 1e-4 s is 2
    steps, to 0.0002 s; :func:`stops_at` says where).
    """
    x = t_end_s / dt_s
    if not math.isfinite(x):
        return math.inf if x > 0 else 0
    n = round(x)
    return n if abs(x - n) <= 1e-9 * max(1.0, x) else math.ceil(x)


def stops_at(t_end_s: float, dt_s: float) -> float | None:
    """The time a run of t_end_s at steps of dt_s ends, when that is not t_end_s (within
    rounding), else None."""
    n = step_count(t_end_s, dt_s)
    end = n * dt_s
    return None if abs(end - t_end_s) <= 1e-9 * max(1.0, t_end_s) else end


def check_flight(
    t_end_s: float,
    dt_s: float,
    save_every: int,
    columns: int,
    *,
    t_end: str = "sim.t_end_s",
    dt: str = "sim.dt_s",
    save: str = "sim.save_every",
) -> int:
    """The RK4 steps of a flight, after refusing one above :data:`MAX_RK4_STEPS` or whose
    saved samples (``columns`` doubles each) would take more than :data:`MAX_MEMORY_BYTES`.

    ``t_end``, ``dt`` and ``save`` name the values in the message (settings keys by default;
    the CLI gives its flags).

    Raises
    ------
    LimitError
    """
    steps = step_count(t_end_s, dt_s)
    refuse_above(
        steps,
        "MAX_RK4_STEPS",
        unit="RK4 steps",
        what=f"a flight of {t_end} = {t_end_s:g} s at {dt} = {dt_s:g} s",
        way_out=f"give a larger {dt} or a shorter {t_end}",
    )
    samples = steps // save_every + 2  # the first and the final state
    refuse_above(
        samples * columns * 8 * FLIGHT_SAMPLE_COPIES,
        "MAX_MEMORY_BYTES",
        unit="of memory",
        what=f"keeping every {save} = {save_every} of its {amount(steps)} steps "
        f"({amount(samples)} samples of {columns} numbers)",
        way_out=f"give a larger {save}, a larger {dt} or a shorter {t_end}",
        shown=gigabytes,
    )
    return steps


def check_wingbeat(flap_hz: float, dt_s: float, *, f: str = "control.flap_hz") -> int:
    """RK4 steps of one wingbeat (1 / (flap_hz dt)), after refusing one above
    :data:`MAX_WINGBEAT_STEPS` (a frequency too low for the step).

    Raises
    ------
    LimitError
    """
    steps = 1.0 / (flap_hz * dt_s) if flap_hz > 0 else math.inf
    lowest = 1.0 / (MAX_WINGBEAT_STEPS * dt_s)
    refuse_above(
        steps,
        "MAX_WINGBEAT_STEPS",
        unit="RK4 steps",
        what=f"a wingbeat at {f} = {flap_hz:g} Hz with {dt_s:g}-s steps",
        way_out=f"give a {f} of at least {lowest:.3g} Hz",
    )
    return round(steps)


def check_points(points: int, option: str = "--points") -> int:
    """``points`` crank samples of a revolution, refused above :data:`MAX_SWEEP_POINTS`."""
    refuse_above(
        points,
        "MAX_SWEEP_POINTS",
        unit="crank samples",
        what=f"{option} {points}",
        way_out=f"give at most {MAX_SWEEP_POINTS} (0.01° apart)",
    )
    return points


def check_fps(fps: float, option: str = "fps") -> float:
    """A frame rate within [:data:`MIN_FPS`, :data:`MAX_FPS`]."""
    if not (math.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise LimitError(
            f"{option} {fps:g}: give a frame rate from {MIN_FPS:g} to {MAX_FPS:g} frames per "
            "second (aerobat.limits.MIN_FPS, MAX_FPS)"
        )
    return fps


def check_frame_size(width: int, height: int, option: str = "size") -> None:
    refuse_above(
        width * height,
        "MAX_FRAME_PIXELS",
        unit="pixels per frame",
        what=f"{option} {width}x{height}",
        way_out="give a smaller frame, e.g. 1920x1088",
    )


def check_frames(
    frames: float, width: int, height: int, gif: bool, *, what: str, way_out: str
) -> int:
    """The frames of an animation, refused above :data:`MAX_FRAMES`, or, for a GIF (whose
    frames are held until it is written, a byte per pixel), above :data:`MAX_MEMORY_BYTES`.
    """
    refuse_above(frames, "MAX_FRAMES", unit="frames", what=what, way_out=way_out)
    if gif:
        refuse_above(
            frames * width * height,
            "MAX_MEMORY_BYTES",
            unit="of memory",
            what=f"{what} as a GIF of {width}x{height} (a byte per pixel of every frame until "
            "it is written)",
            way_out=f"{way_out}, a smaller --size, or write an .mp4 (streamed)",
            shown=gigabytes,
        )
    return int(frames)
