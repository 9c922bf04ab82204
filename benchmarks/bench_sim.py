"""Speed at a stated accuracy, beside MuJoCo on the same bodies (issue 22). A script, not a test.

    .venv/bin/python benchmarks/bench_sim.py [--json] [--quick] [--runs N] [--no-cold]
    make bench

For the full two-wing ``mimic`` model with aerodynamics on (10 spanwise strips per segment,
10 chordwise strips per radius) flying the seed's gait (the design's ``[reference]``: its FDC
references and initial pitch 33°, 4 s), at the step and with the integrator a user gets, it
measures in one run:

- the kernel: simulated seconds per wall second and µs per step, one rollout on one core
  (``sim.rollout``, no Python per step), best of 3, for the symmetric flight (the seed's wind:
  the mirror fast path computes one wing), the general path (a side wind of 0.5 m/s: both
  wings) and the closed loop (the seed's K_c);
- each flight's accuracy (:mod:`aerobat.accuracy`): the largest error over pitch, position and
  velocity relative to each signal's range, against the same flight by fixed-step RK4 at
  ``--reference-dt`` (3.125e-6 s: converged to about 2e-5);
- one-second rollouts per second for a batch of 32 on all cores (``simulate_batch``: threads
  over the one compiled kernel), symmetric and general, best of 3;
- MuJoCo on the same five bodies (``benchmarks/mujoco_model.py``: the rods' stiffness as hinge
  servos following the KS's wingbeat, its fluid model, RK4 at the seed's 1e-4 s) through its
  own C rollout (``mujoco.rollout``): one rollout on one thread, and the same batch size on
  the same threads; each kernel figure is printed beside it with the ratio;
- the first run on an empty numba cache (``aerobat simulate --t-end 0.2``: its wall time with
  the compilation, its peak memory, the second run), cached start-up, the peak memory of a 4-s
  run, and ``aerobat simulate`` timed from outside ((w(4 s) − w(1 s)) / 3 s, the CLI's rate).

The machine is often shared: within a run every figure is the best of its repeats, over
``--runs N`` runs the median (with the range), and the load average is recorded before and
after each run (``load_average``). ``--json`` prints one JSON object (the keys of
issue 22: ``kernel_sim_s_per_s_symmetric``, ``kernel_sim_s_per_s_general``,
``mujoco_sim_s_per_s``, ``batch_rollouts_per_s_general``, ``mujoco_batch_rollouts_per_s``,
``dt_s``, ``relative_error``, and the rest); ``--runs N`` repeats the measurement and reports each
figure's median (the JSON gives all runs under ``runs``).

Targets (issue 22): kernel general ≥ 2 × MuJoCo's one-thread rate, symmetric ≥ 2.5 ×, the
general batch ≥ 1.5 × MuJoCo's batch, each at a relative error no larger than today's
(``TARGET_ERROR``); the first run
≤ 60 s (issue 11: second run ≤ 3 s, compile peak ≤ 1 GB, 4-s run ≤ 500 MB).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import statistics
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

#: the flights measured: (name, closed loop, side wind)
CASES = (("symmetric", False, False), ("general", False, True), ("closed", True, False))
#: issue 22's targets: kernel / MuJoCo ratios and the error bound
TARGET_RATIO = {"symmetric": 2.5, "general": 2.0, "batch_general": 1.5}
#: each case's error at the shipped settings (RK4, dt = 1e-4 s, 4 s) against the reference at
#: aerobat.accuracy.REFERENCE_DT_S, measured 2026-12-17 with tools/accuracy_study.py at 41c91ef
#: (docs/performance.md): issue 22's "no larger than today's" (its 4.3e-4 was measured against
#: a reference at 2.5e-5 s, itself off by about 3e-4)
TARGET_ERROR = {"symmetric": 7.5244e-4, "general": 3.4796e-4, "closed": 2.2380e-4}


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


def case_settings(closed: bool, wind: bool, t_end_s: float):
    from aerobat.accuracy import seed_flight

    return seed_flight("mimic", closed_loop=closed, side_wind=wind, t_end_s=t_end_s)


def kernel_case(
    closed: bool, wind: bool, t_end_s: float, reference_dt_s: float, errors: dict, timer
) -> dict:
    """One flight: its kernel rate (best of 3 rollouts, no Python per step), MuJoCo's C
    rollout of the same simulated time timed in alternation with it (``timer``: a
    ``mujoco_model.RolloutTimer``, or None), and its error against the reference
    (deterministic: measured once per case and kept in ``errors``)."""
    from aerobat import accuracy, sim
    from aerobat.design import load_design
    from aerobat.flight import simulate

    settings = case_settings(closed, wind, t_end_s)
    p = sim.pack_model(load_design("mimic"), settings)
    sim.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 10, 10, 0.0, True)
    best = best_mj = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        _, status, n_done, *_ = sim.rollout(
            p.model, p.y0, p.r0, p.q1_0, p.dt, p.n_steps, p.save_every, 0.0, True
        )
        best = min(best, time.perf_counter() - t0)
        assert status == 0 and n_done == p.n_steps, sim.STATUS_TEXT[status]
        if timer is not None:  # paired: the same load for both
            best_mj = min(best_mj, timer.one(t_end_s))
    key = (closed, wind, t_end_s, reference_dt_s)
    if key not in errors:
        flight = simulate("mimic", settings)
        reference = simulate("mimic", accuracy.reference_settings(settings, reference_dt_s))
        errors[key] = accuracy.relative_error(flight, reference)
    error = errors[key]
    out = {
        "sim_s_per_s": p.n_steps * p.dt / best,
        "us_per_step": best / p.n_steps * 1e6,
        "steps": p.n_steps,
        "dt_s": p.dt,
        "relative_error": error["max"],
        "error_by_signal": {k: v for k, v in error.items() if k != "max"},
    }
    if timer is not None:
        out["mujoco_sim_s_per_s"] = t_end_s / best_mj
        out["ratio_to_mujoco"] = out["sim_s_per_s"] / out["mujoco_sim_s_per_s"]
    return out


def batch_rates(batch: int, batch_t: float, timer) -> dict:
    """Rollouts of ``batch_t`` s per second (× batch_t: one-second rollouts per second) of a
    batch, best of 3, each timing followed by MuJoCo's batch of the same size on the same
    threads (``timer``, or None)."""
    from aerobat.flight import simulate_batch

    out = {}
    for label, wind in (("symmetric", False), ("general", True)):
        base = case_settings(False, wind, batch_t)
        population = [base.with_overrides(sim={"pitch_deg": 20.0 + i}) for i in range(batch)]
        simulate_batch("mimic", population[:2])
        wall = wall_mj = float("inf")
        for _ in range(3):  # best of 3: the machine is shared
            t0 = time.perf_counter()
            trajs = simulate_batch("mimic", population)
            wall = min(wall, time.perf_counter() - t0)
            assert all(t.ok for t in trajs), [t.reason for t in trajs if not t.ok]
            if timer is not None:
                wall_mj = min(wall_mj, timer.batch(batch, batch_t))
        out[label] = batch / wall * batch_t
        if timer is not None:
            out[f"mujoco_{label}"] = batch / wall_mj * batch_t
    return out


def mujoco_timer(threads: int):
    """A ``mujoco_model.RolloutTimer`` (warmed up), or the reason MuJoCo is not measured."""
    try:
        from benchmarks.mujoco_model import RolloutTimer
    except ImportError as err:  # mujoco not installed
        return None, f"not measured ({err})"
    try:
        timer = RolloutTimer(threads=threads)
        timer.one(10 * timer.mj.dt)
        timer.batch(2, 10 * timer.mj.dt)
    except Exception as err:  # a mujoco build that cannot run here
        return None, f"not measured ({type(err).__name__}: {err})"
    return timer, None


def measure(args, errors: dict) -> dict:
    env = dict(os.environ)
    t_end = 1.0 if args.quick else 4.0
    batch, batch_t = (8, 0.2) if args.quick else (32, 1.0)
    threads = os.cpu_count() or 1
    fig = {"load_average_before": os.getloadavg()[0], "t_end_s": t_end}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.h5"
        if not args.no_cold:
            fig["cold"] = cold_first_run(env, out)
        run_python(SNIPPET_STARTUP, env)  # warm the default cache
        fig["startup_s"] = min(run_python(SNIPPET_STARTUP, env) for _ in range(3))
        if not args.no_cli:
            fig["cli"] = {
                "symmetric": cli_rate(env, out, None),
                "general": cli_rate(env, out, (-2.0, 0.5, 0.0)),
            }
    timer, why = mujoco_timer(threads)
    try:
        fig["kernel"] = {
            name: kernel_case(closed, wind, t_end, args.reference_dt, errors, timer)
            for name, closed, wind in CASES
        }
        fig["batch"] = batch_rates(batch, batch_t, timer)
    finally:
        if timer is not None:
            timer.close()
    if why is not None:
        fig["mujoco_error"] = why
    else:
        fig["mujoco_dt_s"] = timer.mj.dt
    fig["memory_mb"] = run_python(SNIPPET_MEMORY, env)
    fig["load_average_after"] = os.getloadavg()[0]
    fig["batch_size"], fig["threads"] = batch, threads
    return fig


def summary(runs: list[dict]) -> dict:
    """The figures of issue 22 (each the median over the runs) as one flat object."""
    median = statistics.median

    def kernel(case: str) -> float:
        return median(r["kernel"][case]["sim_s_per_s"] for r in runs)

    out = {
        "kernel_sim_s_per_s_symmetric": kernel("symmetric"),
        "kernel_sim_s_per_s_general": kernel("general"),
        "kernel_sim_s_per_s_closed": kernel("closed"),
        "batch_rollouts_per_s_symmetric": median(r["batch"]["symmetric"] for r in runs),
        "batch_rollouts_per_s_general": median(r["batch"]["general"] for r in runs),
        "dt_s": {case: runs[-1]["kernel"][case]["dt_s"] for case, _, _ in CASES},
        "relative_error": {
            case: runs[-1]["kernel"][case]["relative_error"] for case, _, _ in CASES
        },
        "relative_error_bound": dict(TARGET_ERROR),
        "batch_size": runs[-1]["batch_size"],
        "threads": runs[-1]["threads"],
        "load_average": [[r["load_average_before"], r["load_average_after"]] for r in runs],
    }
    if "mujoco_error" not in runs[-1]:
        # each run's MuJoCo figures were timed in alternation with the kernel's: the ratios
        # are per run (the same load on both), then the median over the runs
        def paired(case: str) -> float:
            return median(r["kernel"][case]["ratio_to_mujoco"] for r in runs)

        def paired_batch(case: str) -> float:
            return median(r["batch"][case] / r["batch"][f"mujoco_{case}"] for r in runs)

        out["mujoco_sim_s_per_s"] = median(
            r["kernel"][c]["mujoco_sim_s_per_s"] for r in runs for c, _, _ in CASES
        )
        out["mujoco_batch_rollouts_per_s"] = median(
            r["batch"][f"mujoco_{c}"] for r in runs for c in ("symmetric", "general")
        )
        out["mujoco_dt_s"] = runs[-1]["mujoco_dt_s"]
        out["ratio_to_mujoco"] = {
            **{case: paired(case) for case, _, _ in CASES},
            "batch_general": paired_batch("general"),
            "batch_symmetric": paired_batch("symmetric"),
        }
    else:
        out["mujoco_sim_s_per_s"] = out["mujoco_batch_rollouts_per_s"] = None
        out["mujoco_error"] = runs[-1]["mujoco_error"]
    for key in ("cold", "cli"):
        if key in runs[-1]:
            out[key] = runs[-1][key]
    out["startup_s"] = min(r["startup_s"] for r in runs)
    out["memory_mb"] = max(r["memory_mb"] for r in runs)
    return out


def print_human(runs: list[dict], s: dict) -> None:
    import numba

    def rng(values, fmt="{:.2f}") -> str:
        values = list(values)
        text = fmt.format(statistics.median(values))
        if len(values) > 1:
            text += f" ({fmt.format(min(values))}–{fmt.format(max(values))})"
        return text

    loads = ", ".join(f"{a:.1f}→{b:.1f}" for a, b in s["load_average"])
    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, {len(runs)} run(s)")
    print(f"load average (1 min) before→after each run: {loads}")
    print("model: mimic, both wings, aero on, the seed's gait (pitch 33°), 10 Hz")
    mj = s["mujoco_sim_s_per_s"]
    mjb = s["mujoco_batch_rollouts_per_s"]
    print("ratio: the median over the runs of each run's paired ratio (timed in alternation)")
    head = f"{'figure':<50}{'aerobat':<22}{'MuJoCo':<22}{'ratio':<8}{'target':<8}error"
    print(head)
    for case in ("symmetric", "general", "closed"):
        k = runs[-1]["kernel"][case]
        value = rng(r["kernel"][case]["sim_s_per_s"] for r in runs)
        ratio = "" if mj is None else f"{s['ratio_to_mujoco'][case]:.2f}"
        target = f"≥ {TARGET_RATIO[case]:g}" if case in TARGET_RATIO else ""
        label = f"kernel sim-s/s, {case} (dt {k['dt_s']:.3g} s)"
        mj_case = "" if mj is None else rng(r["kernel"][case]["mujoco_sim_s_per_s"] for r in runs)
        print(f"{label:<50}{value:<22}{mj_case:<22}{ratio:<8}{target:<8}{k['relative_error']:.1e}")
    for case in ("symmetric", "general"):
        value = rng(r["batch"][case] for r in runs)
        ratio = "" if mjb is None else f"{s['ratio_to_mujoco'][f'batch_{case}']:.2f}"
        key = f"batch_{case}"
        target = f"≥ {TARGET_RATIO[key]:g}" if key in TARGET_RATIO else ""
        label = f"batch {s['batch_size']}, 1-s rollouts/s, {case}, {s['threads']} thr."
        mj_case = "" if mjb is None else rng(r["batch"][f"mujoco_{case}"] for r in runs)
        print(
            f"{label:<50}{value:<22}{mj_case:<22}{ratio:<8}"
            f"{target:<8}{runs[-1]['kernel'][case]['relative_error']:.1e}"
        )
    for case in ("symmetric", "general", "closed"):
        value = rng((r["kernel"][case]["us_per_step"] for r in runs), "{:.1f}")
        print(f"{f'kernel µs per step, {case}':<50}{value}")
    quick = (
        ""
        if runs[-1]["t_end_s"] == 4.0
        else f" ({runs[-1]['t_end_s']:g}-s flights: the bounds are 4-s)"
    )
    print(f"relative error by signal (bound: today's, at the shipped settings){quick}:")
    for case in ("symmetric", "general", "closed"):
        parts = runs[-1]["kernel"][case]["error_by_signal"]
        print(
            f"  {case:<10}"
            + "  ".join(f"{n} {v:.1e}" for n, v in parts.items())
            + f"   bound {TARGET_ERROR[case]:.2e}"
        )
    if mj is None:
        print(f"MuJoCo: {s['mujoco_error']}")
    if "cli" in s:
        print(
            f"{'CLI sim-s/s (external), symmetric / general':<50}"
            f"{s['cli']['symmetric']:.2f} / {s['cli']['general']:.2f}"
        )
    rows = [
        ("cached start-up, s", s["startup_s"], "≤ 2"),
        ("peak memory, 4-s run, cached, MB", s["memory_mb"], "≤ 500"),
    ]
    if "cold" in s:
        rows = [
            ("first `simulate --t-end 0.2`, empty cache, s", s["cold"]["first_s"], "≤ 60"),
            ("  its peak memory, MB", s["cold"]["first_peak_mb"], "≤ 1000"),
            ("second run, s", s["cold"]["second_s"], "≤ 3"),
            *rows,
        ]
    for name, value, target in rows:
        print(f"{name:<48}{value:<10.1f}target {target}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (smoke check)")
    parser.add_argument("--runs", type=int, default=1, help="repeat; report medians")
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object (the table goes to stderr)"
    )
    parser.add_argument("--no-cold", action="store_true", help="skip the empty-cache first run")
    parser.add_argument("--no-cli", action="store_true", help="skip the CLI timed from outside")
    parser.add_argument(
        "--reference-dt",
        type=float,
        default=None,
        help="the reference's RK4 step, s [aerobat.accuracy.REFERENCE_DT_S]",
    )
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    if args.reference_dt is None:
        from aerobat.accuracy import REFERENCE_DT_S

        args.reference_dt = REFERENCE_DT_S
    errors: dict = {}
    runs = [measure(args, errors) for _ in range(args.runs)]
    s = summary(runs)
    if args.json:  # the JSON on stdout, the table on stderr
        with contextlib.redirect_stdout(sys.stderr):
            print_human(runs, s)
        print(json.dumps({**s, "runs": runs}, indent=1))
    else:
        print_human(runs, s)


if __name__ == "__main__":
    main()
