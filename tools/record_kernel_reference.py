"""Record the kernel's golden flights for tests/test_kernel_speedups.py (regenerate on purpose).

    .venv/bin/python tools/record_kernel_reference.py [--out tests/data/kernel_reference.npz]

Run it with the kernel a speed change must not alter (e.g. from a checkout of the commit
before it): the test then checks that the changed kernel flies the same two 0.5-s ``mimic``
flights, the default (symmetric: the mirror fast path) and a side wind (the general path,
both wings), to 1e-9 of each dataset's largest magnitude. Every ``SAMPLE_STRIDE``-th saved
sample of every dataset is kept.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from aerobat.design.settings import Settings
from aerobat.flight import simulate

ROOT = Path(__file__).resolve().parent.parent
T_END_S = 0.5
SIDE_WIND_M_S = (-2.0, 0.5, 0.0)
SAMPLE_STRIDE = 5  # of the saved samples (every 1 ms by default)
FLIGHTS = {
    "default": {"sim": {"t_end_s": T_END_S}},
    "side_wind": {"sim": {"t_end_s": T_END_S}, "aero": {"wind_m_s": SIDE_WIND_M_S}},
}


def fly(overrides: dict) -> dict[str, np.ndarray]:
    """The flight's datasets (aerobat.flight.DATASETS), every SAMPLE_STRIDE-th sample."""
    traj = simulate("mimic", Settings().with_overrides(**overrides))
    assert traj.ok, traj.reason
    return {name: values[::SAMPLE_STRIDE] for name, values in traj.data.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "tests/data/kernel_reference.npz")
    args = parser.parse_args()
    arrays = {
        f"{flight}/{name}": values
        for flight, overrides in FLIGHTS.items()
        for name, values in fly(overrides).items()
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    print(f"wrote {args.out} ({len(arrays)} arrays)")


if __name__ == "__main__":
    main()
