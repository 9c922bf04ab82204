"""Where a rollout's time goes, by compiled function: names for numba's code in ``perf``.

    perf record -o /tmp/perf.data .venv/bin/python benchmarks/profile_kernel.py [--side-wind]
    perf report -i /tmp/perf.data --no-children --sort dso,sym

numba compiles into memory, where ``perf`` sees addresses without names. This script compiles
the kernel afresh (into a temporary ``NUMBA_CACHE_DIR``, so that the LLVM modules, which a
cached load does not have, exist), writes ``/tmp/perf-<pid>.map`` (the file ``perf report``
reads for just-in-time code) with the address of every compiled function, then flies the
default ``mimic`` flight (or the side wind of the general path) for ``--t-end`` seconds. Read
the ``[JIT]`` rows: their shares are of the whole process, compilation included. Functions
that LLVM inlined are counted in their caller; ``NRT_incref``/``NRT_decref`` are numba's
reference counts (docs/performance.md). A tool for performance work, not a test.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import tempfile
from pathlib import Path


def write_perf_map(path: Path) -> int:
    """Write a perf map of every function numba has compiled in this process; returns their
    number. A function's size is taken as the distance to the next one."""
    from numba.core.dispatcher import Dispatcher
    from numba.core.registry import cpu_target

    engine = cpu_target.target_context.codegen()._engine
    names = {}
    for obj in gc.get_objects():
        if not isinstance(obj, Dispatcher):
            continue
        for cres in obj.overloads.values():
            module = getattr(cres.library, "_final_module", None)
            if module is None:
                continue
            for fn in module.functions:
                if not fn.is_declaration:
                    address = engine.get_function_address(fn.name)
                    if address:
                        names[address] = fn.name
    starts = sorted(names)
    with path.open("w") as fh:
        for here, after in zip(starts, [*starts[1:], starts[-1] + 4096], strict=True):
            fh.write(f"{here:x} {min(after - here, 1 << 20):x} {names[here]}\n")
    return len(starts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--side-wind", action="store_true", help="the general path")
    parser.add_argument("--t-end", type=float, default=10.0, help="simulated seconds [10]")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["NUMBA_CACHE_DIR"] = cache  # before numba is imported
        from aerobat import sim
        from aerobat.design import load_design
        from aerobat.design.settings import Settings

        aero = {"wind_m_s": (-2.0, 0.5, 0.0)} if args.side_wind else {}
        settings = Settings().with_overrides(sim={"t_end_s": args.t_end}, aero=aero)
        p = sim.pack_model(load_design("mimic"), settings)
        sim.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 10, 10, 0.0, True)  # compile
        n = write_perf_map(Path(f"/tmp/perf-{os.getpid()}.map"))
        print(f"{n} compiled functions named in /tmp/perf-{os.getpid()}.map", file=sys.stderr)
        sim.rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, p.n_steps, p.save_every, 0.0, True)


if __name__ == "__main__":
    main()
