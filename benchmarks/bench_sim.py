"""Speed and memory of the flight kernel (issue 3 targets). A script, not a test.

    .venv/bin/python benchmarks/bench_sim.py [--quick]

Prints, for the full two-wing ``mimic`` model with aerodynamics on (10 spanwise strips per
segment, 10 chordwise strips per radius) at dt = 1e-4 s:

- µs per RK4 step and simulated seconds per wall second, one rollout on one core;
- one-second rollouts per second for a batch of 32 on all cores (best of 3 batches);

both for the symmetric (longitudinal) flights of the seed, where the mirror fast path computes
one wing and mirrors it (Settings.sim.mirror_fast_path), and with it off, which is what any
asymmetric flight (side wind, roll, yaw, unequal wings) costs;
- first-call compile time (a fresh numba cache) and cached start-up time (new process:
  import, pack, first step);
- peak memory (max RSS) of a process that runs a 4-s simulation.

Targets (issue 3): ≥ 5 sim-s/s on one core (aim 10), ≥ 10 one-second rollouts/s for the batch
on 2 cores (aim 20), cached start-up ≤ 2 s, peak memory ≤ 500 MB for a 4-s run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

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


def run_python(code: str, env: dict) -> float:
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (smoke check)")
    args = parser.parse_args()
    sim_s = 0.2 if args.quick else 2.0
    batch, batch_t = (8, 0.2) if args.quick else (32, 1.0)

    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        env_fresh = {**env, "NUMBA_CACHE_DIR": cache}
        t0 = time.perf_counter()
        run_python(SNIPPET_STARTUP, env_fresh)
        compile_s = time.perf_counter() - t0
        batch_compile = (
            "import numpy as np\nfrom aerobat.design.settings import Settings\n"
            "from aerobat.flight import simulate_batch\nimport time\nt=time.perf_counter()\n"
            "simulate_batch('mimic', [Settings().with_overrides(sim={'t_end_s': 0.001})] * 2)\n"
            "print(time.perf_counter()-t)"
        )
        batch_compile_s = run_python(batch_compile, env_fresh)
    # warm the default cache, then time a cached start-up in a new process
    run_python(SNIPPET_STARTUP, env)
    startup_s = min(run_python(SNIPPET_STARTUP, env) for _ in range(3))

    from aerobat import sim
    from aerobat.design import load_design
    from aerobat.design.settings import Settings
    from aerobat.flight import simulate_batch

    def single_us_per_step(mirror: bool) -> float:
        settings = Settings().with_overrides(
            sim={"t_end_s": sim_s, "pitch_deg": 33.0, "mirror_fast_path": mirror}
        )
        p = sim.pack_model(load_design("mimic"), settings)
        sim.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 10, 10, 0.0, True)
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            _, status, n_done, *_ = sim.rollout(
                p.model, p.y0, p.r0, p.q1_0, p.dt, p.n_steps, p.save_every, 0.0, True
            )
            best = min(best, time.perf_counter() - t0)
            assert status == 0 and n_done == p.n_steps
        return best / p.n_steps * 1e6

    def batch_rollouts_per_s(mirror: bool) -> float:
        base = Settings().with_overrides(sim={"t_end_s": batch_t, "mirror_fast_path": mirror})
        population = [base.with_overrides(sim={"pitch_deg": 20.0 + i}) for i in range(batch)]
        simulate_batch("mimic", population[:2])
        wall = float("inf")
        for _ in range(3):  # best of 3, as for the single rollout: the machine is shared
            t0 = time.perf_counter()
            trajs = simulate_batch("mimic", population)
            wall = min(wall, time.perf_counter() - t0)
            assert all(t.ok for t in trajs)
        return batch / wall * batch_t

    # symmetric flapping in still symmetric air: the seed's longitudinal flights, where the
    # mirror fast path computes one wing; "general" computes both, as any asymmetric flight
    figures = {
        mirror: (single_us_per_step(mirror), batch_rollouts_per_s(mirror))
        for mirror in (True, False)
    }

    # the first run may compile (its peak is LLVM's); the figure is a run with the kernel cached
    compile_memory_mb = run_python(SNIPPET_MEMORY, env)
    memory_mb = run_python(SNIPPET_MEMORY, env)

    import numba

    print(
        f"machine: {os.cpu_count()} cores, numba {numba.__version__}, "
        f"{numba.config.NUMBA_NUM_THREADS} threads"
    )
    print(
        "model: mimic, both wings, aero on (10 spanwise strips/segment, 10 chordwise/radius), "
        "dt = 1e-4 s, flapping from pitch 33° (single) and 20–51° (batch), wind [−2, 0, 0] m/s"
    )
    for mirror, label in ((True, "symmetric flight (mirror fast path)"), (False, "general")):
        us_per_step, batch_rate = figures[mirror]
        print(f"{label}:")
        print(f"  µs per RK4 step (one core):          {us_per_step:8.1f}")
        print(f"  simulated s per wall s (one core):   {1e6 / us_per_step / 1e4:8.2f}   target ≥ 5")
        print(
            f"  {batch_t:g}-s rollouts per second, batch {batch}:  "
            f"{batch_rate:8.2f}   target ≥ 10 (one-second rollouts)"
        )
    print(
        f"first-call compile (fresh cache), s: {compile_s:8.1f}  (+ batch kernel "
        f"{batch_compile_s:.1f})"
    )
    print(f"cached start-up, s:                  {startup_s:8.2f}   target ≤ 2")
    print(f"peak memory, 4-s run, MB:            {memory_mb:8.1f}   target ≤ 500")
    print(f"  (its first run, compiling if the cache was cold: {compile_memory_mb:.0f} MB)")


if __name__ == "__main__":
    main()
