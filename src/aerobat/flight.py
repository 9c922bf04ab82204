"""Flight simulation for notebooks and the CLI: ``simulate(design, settings) -> Trajectory``.

A :class:`Trajectory` holds named arrays (the ``aerobat simulate`` HDF5 layout, fixed so that
other tools can rely on it), the fully resolved settings, and a status (``ok``, or ``failed`` or
``interrupted`` with the reason and time). ``save``/``load`` write and read the HDF5 file;
``plot`` draws the seed's Fig. 4 panels.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aerobat import __version__, limits
from aerobat import sim as S
from aerobat.design import Design, as_design
from aerobat.design.settings import Settings, settings_from_dict
from aerobat.dynamics import STATUS_OK
from aerobat.io import Signal, read_h5, write_h5

#: name -> (units, description) of every dataset of a trajectory file
DATASETS = {
    "t": ("s", "time"),
    "x_W": ("m", "body CoM position, W"),
    "v_W": ("m/s", "body CoM velocity, W"),
    "R_WB": ("1", "body rotation (B to W)"),
    "omega_B": ("rad/s", "body angular velocity, B"),
    "pitch": ("rad", "pitch θ_y = asin(−R_WB[2, 0]), positive nose-down (the lab's convention)"),
    "theta_shoulder": ("rad", "shoulder angles (left, right), each in its own KS plane"),
    "theta_elbow": ("rad", "elbow angles (left, right), radius relative to humerus"),
    "crank_angle": ("rad", "input crank angles (left, right), continuous"),
    "fdc_length": ("m", "FDC lengths (side: left, right; FDC in design order)"),
    "com_W": ("m", "robot CoM, W"),
    "momentum_W": ("kg m/s", "total linear momentum, W"),
    "angular_momentum_W": ("kg m^2/s", "angular momentum about the CoM (seed eq. 20), W"),
    "energy": ("J", "kinetic + gravity + joint-spring + rod-spring energy"),
    "loop_residual": ("m", "largest KS loop gap of both wings"),
    "aero_force_W": ("N", "total aerodynamic force, W"),
    "aero_moment_B": ("N m", "total aerodynamic moment about the body origin (its CoM), B"),
}

#: the shape of each dataset after its first axis (the N samples); "f": the number of FDCs
SHAPES = {
    "t": (),
    "x_W": (3,),
    "v_W": (3,),
    "R_WB": (3, 3),
    "omega_B": (3,),
    "pitch": (),
    "theta_shoulder": (2,),
    "theta_elbow": (2,),
    "crank_angle": (2,),
    "fdc_length": (2, "f"),
    "com_W": (3,),
    "momentum_W": (3,),
    "angular_momentum_W": (3,),
    "energy": (),
    "loop_residual": (),
    "aero_force_W": (3,),
    "aero_moment_B": (3,),
}
STATUSES = ("ok", "failed", "interrupted")
#: the largest magnitude a trajectory's numbers may have, SI units: far beyond any flight (a
#: million km, km/s, N), below where a plot's axes overflow; a file beyond it was edited or
#: damaged
MAX_MAGNITUDE = 1e9


@dataclass(frozen=True)
class Trajectory:
    """A simulated flight: named arrays (see :data:`DATASETS`), N samples.

    Attributes
    ----------
    data : dict
        Dataset name -> array (N, ...), SI units (:data:`DATASETS`).
    design : str
    settings : Settings
        The fully resolved settings the run used.
    fdc_names : tuple of str
    status : str
        ``"ok"``, ``"failed"`` or ``"interrupted"``.
    reason : str
        Why and when a failed or interrupted run stopped ("" when ok).
    dt_s : float
        The RK4 step the run took, s: ``settings.sim.dt_s`` or, when that is None, the
        automatic step of :func:`aerobat.sim.resolve_step` (HDF5 attribute ``dt_s``).
    """

    data: dict[str, np.ndarray]
    design: str
    settings: Settings
    fdc_names: tuple[str, ...]
    status: str = "ok"
    reason: str = ""
    wall_time_s: float = 0.0
    design_json: str = ""  # the whole validated design, so a file is self-contained
    extra: dict = field(default_factory=dict)
    dt_s: float = math.nan

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def __getattr__(self, name: str):
        data = self.__dict__.get("data", {})
        if name in data:
            return data[name]
        raise AttributeError(name)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the HDF5 file (atomically; refuses to overwrite unless ``overwrite``)."""
        signals = {k: Signal(self.data[k], *DATASETS[k]) for k in DATASETS}
        attrs = {
            "design": self.design,
            "config": self.settings.model_dump_json(),
            "units": json.dumps({k: v[0] for k, v in DATASETS.items()}),
            "fdc_names": list(self.fdc_names),
            "version": __version__,
            "status": self.status,
            "reason": self.reason,
            "wall_time_s": self.wall_time_s,
            "design_json": self.design_json,
            "dt_s": self.dt_s,
        }
        return write_h5(path, signals, attrs, overwrite=overwrite)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save`.

        Raises
        ------
        ValueError
            Naming the file and what is wrong: not HDF5, a dataset or attribute missing, a
            dataset of the wrong shape (:data:`SHAPES`), no samples, a number that is not
            finite or beyond :data:`MAX_MAGNITUDE`, times that do not increase, settings that
            do not validate.
        """
        try:
            signals, attrs = read_h5(path)
        except OSError as err:
            raise ValueError(f"{path}: not a readable HDF5 file ({err})") from None
        missing = sorted(set(DATASETS) - set(signals))
        if missing:
            raise ValueError(
                f"{path}: not an aerobat trajectory file (datasets {', '.join(missing)} missing)"
            )
        for key in ("design", "config", "fdc_names", "status"):
            if key not in attrs:
                raise ValueError(
                    f"{path}: attribute '{key}' missing: not a file written by aerobat simulate"
                )
        names = attrs["fdc_names"]
        fdc_names = [names] if isinstance(names, str) else [str(n) for n in names]
        n = signals["t"].data.shape[0] if np.ndim(signals["t"].data) else 0
        for name, tail in SHAPES.items():
            expected = (n, *(len(fdc_names) if d == "f" else d for d in tail))
            if np.shape(signals[name].data) != expected:
                raise ValueError(
                    f"{path}: dataset '{name}' has shape {np.shape(signals[name].data)}, expected "
                    f"{expected} ({n} samples, {len(fdc_names)} FDCs)"
                )
        if n == 0:
            raise ValueError(
                f"{path}: the trajectory has no samples (aerobat simulate writes at least the "
                "initial state): nothing to plot or animate"
            )
        for name in DATASETS:
            values = np.asarray(signals[name].data, dtype=float)
            bad = ~np.isfinite(values) | (np.abs(values) > MAX_MAGNITUDE)
            if bad.any():
                where = tuple(np.argwhere(bad)[0])
                k = int(where[0])
                raise ValueError(
                    f"{path}: dataset '{name}' holds {values[where]:g} "
                    f"({DATASETS[name][0]}) at sample {k}: not finite or beyond "
                    f"±{MAX_MAGNITUDE:g}, which no flight reaches (an edited or damaged file)"
                )
        if np.any(np.diff(signals["t"].data) <= 0):
            raise ValueError(f"{path}: dataset 't' does not increase: not a trajectory in time")
        if attrs["status"] not in STATUSES:
            raise ValueError(
                f"{path}: attribute 'status' = {attrs['status']!r}, not one of {STATUSES}"
            )
        try:
            config = json.loads(attrs["config"])
        except (TypeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: attribute 'config' is not settings JSON ({err})") from None
        settings = settings_from_dict(config, where=f"{path} (attribute 'config')")
        # files from before the automatic step carry their step in the config only
        dt_s = attrs.get("dt_s", settings.sim.dt_s)
        return cls(
            data={k: signals[k].data for k in DATASETS},
            design=str(attrs["design"]),
            settings=settings,
            fdc_names=tuple(fdc_names),
            status=str(attrs["status"]),
            reason=str(attrs.get("reason", "")),
            wall_time_s=float(attrs.get("wall_time_s", 0.0)),
            design_json=str(attrs.get("design_json", "")),
            dt_s=math.nan if dt_s is None else float(dt_s),
        )

    def plot(self, out: str | Path | None = None):
        """The seed's Fig. 4 panels (:func:`aerobat.plots.flight.flight_figure`)."""
        from aerobat.plots.flight import flight_figure, save_flight_figure

        if out is None:
            return flight_figure(self)
        return save_flight_figure(self, out)

    def animate(self, out: str | Path, **options) -> Path:
        """The flight as an MP4 or GIF (:func:`aerobat.plots.animation.animate_trajectory`:
        ``fps``, ``speed``, ``view``, ``follow``, ``forces``, ``links``, ``t_start``,
        ``t_end``, ``size_px``, ``progress``)."""
        from aerobat.plots.animation import animate_trajectory

        return animate_trajectory(self, out, **options)


def _split(samples: np.ndarray, n_f: int) -> dict[str, np.ndarray]:
    """The kernel's sample columns (``sim.C_*``) as named arrays."""
    n = samples.shape[0]
    return {
        "t": samples[:, S.C_T].copy(),
        "x_W": samples[:, S.C_X : S.C_X + 3].copy(),
        "v_W": samples[:, S.C_V : S.C_V + 3].copy(),
        "R_WB": samples[:, S.C_R : S.C_R + 9].reshape(n, 3, 3).copy(),
        "omega_B": samples[:, S.C_W : S.C_W + 3].copy(),
        "pitch": samples[:, S.C_PITCH].copy(),
        "theta_shoulder": samples[:, S.C_SHOULDER : S.C_SHOULDER + 2].copy(),
        "theta_elbow": samples[:, S.C_ELBOW : S.C_ELBOW + 2].copy(),
        "crank_angle": samples[:, S.C_CRANK : S.C_CRANK + 2].copy(),
        "fdc_length": samples[:, S.C_FDC : S.C_FDC + 2 * n_f].reshape(n, 2, n_f).copy(),
        "com_W": samples[:, S.C_COM : S.C_COM + 3].copy(),
        "momentum_W": samples[:, S.C_P : S.C_P + 3].copy(),
        "angular_momentum_W": samples[:, S.C_PI : S.C_PI + 3].copy(),
        "energy": samples[:, S.C_E].copy(),
        "loop_residual": samples[:, S.C_RES].copy(),
        "aero_force_W": samples[:, S.C_AERO : S.C_AERO + 3].copy(),
        "aero_moment_B": samples[:, S.C_AERO_M : S.C_AERO_M + 3].copy(),
    }


#: the longest piece of a run between two progress reports and stop requests, RK4 steps (0.1 to
#: 0.15 s of wall time on one core: docs/performance.md), so that Ctrl-C is answered promptly
MAX_CHUNK_STEPS = 10_000


def check_work(packed: S.Packed, **names: str) -> int:
    """The RK4 steps of a packed flight, refused above the limits of :mod:`aerobat.limits`
    (steps, and the memory of its saved samples) before it starts; ``names`` name the values
    in the message (``t_end="--t-end"``; settings keys by default).

    Raises
    ------
    aerobat.limits.LimitError
    """
    columns = S.C_FDC + 2 * len(packed.fdc_names)
    sm = packed.settings.sim
    return limits.check_flight(sm.t_end_s, packed.dt, packed.save_every, columns, **names)


def simulate(
    design: Design | str,
    settings: Settings | None = None,
    progress: Callable[[float], None] | None = None,
    chunks: int = 50,
    should_stop: Callable[[], str | None] | None = None,
) -> Trajectory:
    """Simulate a flight.

    Parameters
    ----------
    design
        A :class:`Design` or a shipped name / path.
    settings
        Physical parameters, forces, control and numerics (default: the seed's conditions).
    progress
        Called with the fraction done (0…1) after each of ``chunks`` pieces of the run (more
        for long runs: a piece is at most :data:`MAX_CHUNK_STEPS` steps).
    should_stop
        Asked after each piece: a reason (e.g. ``"interrupted by SIGINT"``) stops the run,
        None goes on.

    Raises
    ------
    ValueError
        (DesignError, LinkageError) before the run, for settings the design cannot take: a
        ``sim.dt_s`` above what its rods allow, a design that does not revolve at its FDC
        bounds (:func:`aerobat.sim.pack_model`).

    Returns
    -------
    Trajectory
        Its ``dt_s`` is the step the run took. With status ``"failed"`` and the reason when the
        run blew up (NaN, a KS loop that
        could not close, a rod past its stretch limit), or ``"interrupted"`` and the reason
        when ``should_stop`` gave one; the samples up to then are kept. The last sample is the
        final state, also when ``t_end`` is not a multiple of ``dt × save_every``; when it is
        not a whole number of steps the run covers it, to the next whole step
        (:func:`aerobat.limits.step_count`).

    Raises
    ------
    aerobat.limits.LimitError
        Before any step, for a run above the limits (:func:`check_work`).
    """
    design = as_design(design)
    settings = Settings() if settings is None else settings
    packed = S.pack_model(design, settings)
    check_work(packed)
    n_f = len(packed.fdc_names)
    start = time.perf_counter()
    k = packed.save_every
    per_chunk = max(1, math.ceil(packed.n_steps / chunks / k)) * k
    per_chunk = min(per_chunk, max(1, MAX_CHUNK_STEPS // k) * k)  # both multiples of k
    y, r, q1 = packed.y0, packed.r0, packed.q1_0
    pieces = []
    done = 0
    status = STATUS_OK
    stopped = None
    while done < packed.n_steps:
        n = min(per_chunk, packed.n_steps - done)
        samples, status, n_done, y, r, q1 = S.rollout(
            packed.model, y, r, q1, packed.dt, n, k, done * packed.dt, done == 0
        )
        pieces.append(samples)
        done += n_done
        if progress is not None:
            progress(done / packed.n_steps)
        if status != STATUS_OK:
            break
        stopped = should_stop() if should_stop is not None and done < packed.n_steps else None
        if stopped:
            break
    if status == STATUS_OK and done % k:
        # the final state falls between saved steps: observe it (a rollout of no steps)
        final = S.rollout(packed.model, y, r, q1, packed.dt, 0, k, done * packed.dt, True)
        pieces.append(final[0])
    samples = np.concatenate(pieces, axis=0)
    reason = ""
    outcome = "ok"
    t_stop = f"stopped at t = {done * packed.dt:.4f} s"
    if status != STATUS_OK:
        outcome, reason = "failed", f"{t_stop}: {S.failure_reason(packed, status, y, q1)}"
    elif stopped:
        outcome, reason = "interrupted", f"{t_stop} of {settings.sim.t_end_s:g} s: {stopped}"
    return Trajectory(
        data=_split(samples, n_f),
        design=design.name,
        settings=settings,
        fdc_names=packed.fdc_names,
        status=outcome,
        reason=reason,
        wall_time_s=time.perf_counter() - start,
        design_json=design.model_dump_json(),
        dt_s=packed.dt,
    )


def simulate_batch(
    design: Design | str, settings: list[Settings], workers: int | None = None
) -> list[Trajectory]:
    """Many rollouts of one design in parallel, one thread per core.

    The compiled rollout releases the GIL, so the threads run the very kernel
    :func:`simulate` runs (no second compiled copy): each result equals ``simulate(design, s)``
    bit for bit. The settings may differ in anything.

    Parameters
    ----------
    settings
        One :class:`Settings` per rollout.
    workers
        Threads (default: the number of cores).
    """
    design = as_design(design)
    if not settings:
        return []
    workers = workers or os.cpu_count() or 1
    with ThreadPoolExecutor(min(workers, len(settings))) as pool:
        return list(pool.map(lambda s: simulate(design, s, chunks=1), settings))
