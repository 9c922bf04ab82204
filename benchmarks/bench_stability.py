"""Wall time of ``aerobat stability`` and ``aerobat synthesize kc`` as users meet them (issue 19
item 6: ≤ 20 s and ≤ 60 s on 2 cores). A script, not a test.

    .venv/bin/python benchmarks/bench_stability.py [--runs N] [--case seed|defaults|...]

Each case runs the command in a fresh process (``python -m aerobat … --json``), so the time
includes start-up and loading the numba cache (compile it first: any flight); it prints the
wall time (best of ``--runs``, default 1), the CPU time of the process and its children, the
load average before the run (the machine may be shared: CPU time over the number of cores we
got is the honest figure then), and the JSON's own ``wall_s`` (the library call alone).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

SEED = ["--fdc", "l3b=7.8", "--fdc", "l3c=10.5", "--fdc", "l8b=6.2", "--fdc", "l10b=7.2"]
SEED += ["--pitch-deg", "33"]
CASES = {
    "stability, the seed's gait": ["stability", "--design", "mimic", *SEED],
    "stability, the defaults": ["stability", "--design", "mimic"],
    "synthesize kc, the seed's gait": ["synthesize", "kc", "--design", "mimic", *SEED],
    "synthesize kc, the defaults": ["synthesize", "kc", "--design", "mimic"],
}


def run(args: list[str]) -> tuple[float, float, float]:
    """(wall s, CPU s of the child, the JSON's wall_s) of one run of ``aerobat args --json``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "aerobat", *args, "--json"], capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)}: exit {proc.returncode}: {proc.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, float(json.loads(proc.stdout)["wall_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--case", action="append", help="a substring of the cases to run")
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}")
    for name, cmd in CASES.items():
        if args.case and not any(c in name for c in args.case):
            continue
        best = None
        for _ in range(args.runs):
            load = os.getloadavg()[0]
            wall, cpu, inner = run(cmd)
            if best is None or wall < best[0]:
                best = (wall, cpu, inner, load)
        wall, cpu, inner, load = best
        print(
            f"{name}: {wall:.1f} s wall ({inner:.1f} s in the library), {cpu:.1f} s CPU, "
            f"load average {load:.1f} before it",
            flush=True,
        )


if __name__ == "__main__":
    main()
