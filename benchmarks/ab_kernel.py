"""Old against new kernel in one process: paired rollout timings on a shared machine.

    .venv/bin/python benchmarks/ab_kernel.py [--base main] [--rounds 20] [--t-end 0.5]

On a machine that other jobs share, two benchmark runs minutes apart differ by more than a
kernel change of a few per cent (docs/performance.md, issue 22 item 3: the paired ratio to
MuJoCo of the same code moved by ±0.15 between runs). This script copies the package as it is
at ``--base`` (a git revision) into ``$XDG_CACHE_HOME/aerobat/ab/<commit>/aerobat_base``
(its imports renamed), imports it beside the working tree's ``aerobat``, and alternates their
rollouts of the symmetric and the general (side-wind) flight, keeping each one's fastest: both
see the same load. It prints µs per step and new / old per case. With ``--base HEAD`` and a
clean tree it is an A/A run, the resolution of the comparison (0.98–1.02 under load 2–10).
The first run compiles the base copy (one to four minutes, by the load). A tool for
performance work, not a test.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_RENAME = re.compile(r"\baerobat(?=[.\s]|$)")


def base_copy(rev: str) -> Path:
    """The package at ``rev`` as ``aerobat_base`` in a directory of its own (made once)."""
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", rev], capture_output=True, text=True, check=True
    ).stdout.strip()
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    home = cache / "aerobat" / "ab" / commit
    if (home / "aerobat_base" / "__init__.py").exists():
        return home
    with tempfile.TemporaryDirectory() as tmp:
        archive = Path(tmp) / "src.tar"
        subprocess.run(
            ["git", "-C", str(ROOT), "archive", "-o", str(archive), commit, "src/aerobat"],
            check=True,
        )
        with tarfile.open(archive) as tar:
            tar.extractall(tmp, filter="data")
        package = home / "aerobat_base"
        package.parent.mkdir(parents=True, exist_ok=True)
        Path(tmp, "src", "aerobat").rename(package)
    for path in package.rglob("*.py"):
        path.write_text(_RENAME.sub("aerobat_base", path.read_text()))
    return home


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--base", default="main", help="git revision of the old kernel [main]")
    parser.add_argument("--rounds", type=int, default=20, help="alternations [20]")
    parser.add_argument("--t-end", type=float, default=0.5, help="s per rollout [0.5]")
    args = parser.parse_args()
    sys.path.insert(0, str(base_copy(args.base)))
    import aerobat_base.accuracy
    import aerobat_base.design
    import aerobat_base.sim

    import aerobat.accuracy
    import aerobat.design
    import aerobat.sim

    kernels = {
        "old": (aerobat_base.sim, aerobat_base.accuracy, aerobat_base.design),
        "new": (aerobat.sim, aerobat.accuracy, aerobat.design),
    }
    cases = []
    for name, wind in (("symmetric", False), ("general", True)):
        for tag, (sim, acc, des) in kernels.items():
            settings = acc.seed_flight(
                "mimic", closed_loop=False, side_wind=wind, t_end_s=args.t_end
            )
            p = sim.pack_model(des.load_design("mimic"), settings)
            sim.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 10, 10, 0.0, True)  # compile, load
            cases.append((name, tag, sim, p))
    best: dict = {}
    for k in range(args.rounds):
        # old, new, then new, old: the order alternates, so neither always runs second
        for name, tag, sim, p in cases if k % 2 == 0 else cases[::-1]:
            t0 = time.perf_counter()
            _, status, *_ = sim.rollout(
                p.model, p.y0, p.r0, p.q1_0, p.dt, p.n_steps, p.save_every, 0.0, True
            )
            wall = time.perf_counter() - t0
            assert status == 0, sim.STATUS_TEXT[status]
            key = (name, tag)
            best[key] = min(best.get(key, float("inf")), wall / p.n_steps * 1e6)
    load = os.getloadavg()[0]
    print(f"base {args.base}, {args.rounds} rounds of {args.t_end:g}-s rollouts, load {load:.1f}")
    for name in ("symmetric", "general"):
        old, new = best[(name, "old")], best[(name, "new")]
        print(f"{name:<10} old {old:6.2f} µs/step  new {new:6.2f} µs/step  new/old {new / old:.3f}")


if __name__ == "__main__":
    main()
