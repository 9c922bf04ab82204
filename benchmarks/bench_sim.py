"""Speed and memory of the flight kernel as users meet it. A script, not a test.

    .venv/bin/python benchmarks/bench_sim.py [--quick] [--runs N]

For the full two-wing ``mimic`` model with aerodynamics on (10 spanwise strips per segment,
10 chordwise strips per radius) at dt = 1e-4 s, flapping at 10 Hz in the seed's wind, it prints:

- the kernel: µs per RK4 step and simulated seconds per wall second, one rollout on one core,
  for a symmetric flight (the mirror fast path computes one wing) and a side wind (the general
  path: both wings), best of 3;
- the CLI as a user times it: (wall(4 s) − wall(1 s)) / 3 s of ``aerobat simulate`` (new
  processes, kernel cached, each wall the best of 5), for the default flight and with
  ``--wind-ms -2,0.5,0``;
- one-second rollouts per second for a batch of 32 on all cores (``simulate_batch``: threads
  over the one compiled kernel), both paths, best of 3;
- the first run on an empty numba cache: ``aerobat simulate --t-end 0.2`` wall time with the
  compilation, its peak memory, and the second run's wall time;
- cached start-up (import, pack, first step) and the peak memory of a 4-s run;
- a side-by-side row for MuJoCo (``benchmarks/mujoco_model.py``: the five bodies, the rods'
  stiffness as hinge servos following the KS's wingbeat, its fluid model, RK4 at the same dt),
  when the ``mujoco`` package imports (``pip install -e '.[bench]'``).

Targets (issue "first run in under a minute"): first ``simulate --t-end 0.2`` ≤ 60 s, second
≤ 3 s, compile peak ≤ 1 GB; CLI rate ≥ 5 (symmetric) and ≥ 6 (side wind); batch ≥ 12/s
(general). ``--runs N`` repeats the whole measurement and prints each figure's range.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
AEROBAT = [sys.executable, "-m", "aerobat"]

SNIPPET_STARTUP = """
import time
t0 = time.perf_counter()
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat import sim
p = sim.pack_model(load_design("mimic"), Settings())
sim.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 10, 10, 0.0, True)
print(time.perf_counter() - t0)
"""

SNIPPET_MEMORY = """
import resource
from aerobat.design.settings import Settings
from aerobat.flight import simulate
traj = simulate("mimic", Settings().with_overrides(sim={"t_end_s": 4.0}))
assert traj.ok, traj.reason
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
"""

SIDE_WIND = (-2.0, 0.5, 0.0)


def run_python(code: str, env: dict) -> float:
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def timed_cli(args: list[str], env: dict) -> tuple[float, float]:
    """Wall time (s) and peak memory (MB, max RSS of the child) of one ``aerobat`` command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    subprocess.run(AEROBAT + args, env=env, capture_output=True, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(after, before) / 1024.0


def cold_first_run(env: dict, out: Path) -> dict:
    """``aerobat simulate --t-end 0.2`` twice on an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        fresh = {**env, "NUMBA_CACHE_DIR": cache}
        args = ["simulate", "--design", "mimic", "--t-end", "0.2", "--out", str(out), "--force"]
        # ru_maxrss of children is the largest so far: measure the first in its own process
        code = (
            "import resource, subprocess, sys, time\n"
            f"t0 = time.perf_counter(); subprocess.run({AEROBAT + args!r}, check=True, "
            "capture_output=True)\n"
            "print(time.perf_counter() - t0, "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0)"
        )
        res = subprocess.run(
            [sys.executable, "-c", code], env=fresh, capture_output=True, text=True, check=True
        )
        first_s, first_mb = (float(v) for v in res.stdout.split())
        second_s, _ = timed_cli(args, fresh)
    return {"first_s": first_s, "first_peak_mb": first_mb, "second_s": second_s}


def cli_rate(env: dict, out: Path, wind: tuple[float, float, float] | None) -> float:
    """Simulated s per wall s of ``aerobat simulate`` timed from outside: (w(4) − w(1)) / 3,
    each wall the best of 5, the 1-s and 4-s runs alternating (a process start varies by a
    few tenths of a second here, as much as the 3 s of flight take: one slow start among
    three made a run print 30 sim-s/s)."""
    extra = [] if wind is None else ["--wind-ms", ",".join(str(w) for w in wind)]

    def wall(t_end: float) -> float:
        args = ["simulate", "--design", "mimic", "--t-end", str(t_end), "--out", str(out)]
        return timed_cli([*args, "--force", *extra], env)[0]

    wall(0.1)  # warm the cache and the file system
    best = {1.0: float("inf"), 4.0: float("inf")}
    for _ in range(5):
        for t_end in best:
            best[t_end] = min(best[t_end], wall(t_end))
    return 3.0 / (best[4.0] - best[1.0])


def kernel_rates(sim_s: float) -> dict:
    from aerobat import sim
    from aerobat.design import load_design
    from aerobat.design.settings import Settings

    out = {}
    for label, wind in (("symmetric", None), ("general", SIDE_WIND)):
        aero = {} if wind is None else {"wind_m_s": wind}
        settings = Settings().with_overrides(sim={"t_end_s": sim_s, "pitch_deg": 33.0}, aero=aero)
        p = sim.pack_model(load_design("mimic"), settings)
        sim.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 10, 10, 0.0, True)
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            _, status, n_done, *_ = sim.rollout(
                p.model, p.y0, p.r0, p.q1_0, p.dt, p.n_steps, p.save_every, 0.0, True
            )
            best = min(best, time.perf_counter() - t0)
            assert status == 0 and n_done == p.n_steps, sim.STATUS_TEXT[status]
        out[label] = best / p.n_steps * 1e6
    return out


def batch_rates(batch: int, batch_t: float) -> dict:
    from aerobat.design.settings import Settings
    from aerobat.flight import simulate_batch

    out = {}
    for label, wind in (("symmetric", None), ("general", SIDE_WIND)):
        aero = {} if wind is None else {"wind_m_s": wind}
        base = Settings().with_overrides(sim={"t_end_s": batch_t}, aero=aero)
        population = [base.with_overrides(sim={"pitch_deg": 20.0 + i}) for i in range(batch)]
        simulate_batch("mimic", population[:2])
        wall = float("inf")
        for _ in range(3):  # best of 3: the machine is shared
            t0 = time.perf_counter()
            trajs = simulate_batch("mimic", population)
            wall = min(wall, time.perf_counter() - t0)
            assert all(t.ok for t in trajs), [t.reason for t in trajs if not t.ok]
        out[label] = batch / wall * batch_t
    return out


def mujoco_row(sim_s: float) -> str:
    """MuJoCo on the same five bodies: one side-by-side figure (sim-s per wall s), or why not."""
    try:
        from benchmarks.mujoco_model import simulated_seconds_per_wall_second
    except ImportError as err:  # mujoco not installed
        return f"not measured ({err})"
    try:
        return f"{simulated_seconds_per_wall_second(sim_s):.2f} sim-s/s"
    except Exception as err:  # a mujoco build that cannot run here
        return f"not measured ({type(err).__name__}: {err})"


def measure(args) -> dict:
    env = dict(os.environ)
    sim_s = 0.2 if args.quick else 2.0
    batch, batch_t = (8, 0.2) if args.quick else (32, 1.0)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.h5"
        fig = {"cold": cold_first_run(env, out)}
        run_python(SNIPPET_STARTUP, env)  # warm the default cache
        fig["startup_s"] = min(run_python(SNIPPET_STARTUP, env) for _ in range(3))
        fig["cli"] = {
            "symmetric": cli_rate(env, out, None),
            "general": cli_rate(env, out, SIDE_WIND),
        }
    fig["kernel_us"] = kernel_rates(sim_s)
    fig["batch"] = batch_rates(batch, batch_t)
    fig["memory_mb"] = run_python(SNIPPET_MEMORY, env)
    fig["mujoco"] = mujoco_row(sim_s)
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (smoke check)")
    parser.add_argument("--runs", type=int, default=1, help="repeat and print ranges")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    runs = [measure(args) for _ in range(args.runs)]

    def cell(get, fmt="{:.2f}") -> str:
        values = [get(r) for r in runs]
        first = fmt.format(values[-1])
        if len(values) == 1:
            return first
        return f"{first} ({fmt.format(min(values))}–{fmt.format(max(values))})"

    import numba

    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, {len(runs)} run(s)")
    print("model: mimic, both wings, aero on, dt = 1e-4 s, 10 Hz, wind [−2, 0, 0] m/s")
    print("figure                                    symmetric         general (side wind)")
    for name, get, fmt in (
        ("kernel µs per RK4 step, one core", lambda r, k: r["kernel_us"][k], "{:.1f}"),
        ("kernel sim-s per wall s, one core", lambda r, k: 1e2 / r["kernel_us"][k], "{:.2f}"),
        ("CLI sim-s per wall s (external)", lambda r, k: r["cli"][k], "{:.2f}"),
        ("1-s rollouts per s, batch, 2 cores", lambda r, k: r["batch"][k], "{:.2f}"),
    ):
        sym = cell(lambda r, get=get: get(r, "symmetric"), fmt)
        gen = cell(lambda r, get=get: get(r, "general"), fmt)
        print(f"{name:<42}{sym:<18}{gen}")
    rows = (
        ("first `simulate --t-end 0.2`, empty cache, s", lambda r: r["cold"]["first_s"], "≤ 60"),
        ("  its peak memory, MB", lambda r: r["cold"]["first_peak_mb"], "≤ 1000"),
        ("second run, s", lambda r: r["cold"]["second_s"], "≤ 3"),
        ("cached start-up, s", lambda r: r["startup_s"], "≤ 2"),
        ("peak memory, 4-s run, cached, MB", lambda r: r["memory_mb"], "≤ 500"),
    )
    for name, get, target in rows:
        print(f"{name:<48}{cell(get, '{:.1f}'):<22}target {target}")
    print(f"MuJoCo, same bodies:                        {runs[-1]['mujoco']}")


if __name__ == "__main__":
    main()
