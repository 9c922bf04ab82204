"""The suite's order: the files that cost most run first.

``make test`` runs pytest on two workers, a file per worker at a time (``--dist loadfile``),
handing each worker the next file as it finishes (``--no-loadscope-reorder`` keeps this
order). Started first, the long files end while the short ones fill in around them; started
last (xdist's own order, by number of tests, puts the one-test files last), one worker would
run a long file alone at the end. The order changes nothing else: every test still runs.
"""

from __future__ import annotations

from pathlib import Path

#: the most expensive files, most expensive first (CPU seconds measured with a warm numba
#: cache, 2026-12-17; the first two added 2026-12-24, about 55 s and 50 s): a stale entry only
#: costs balance
FIRST = (
    "test_control_on_every_design.py",
    "test_attitude_heading.py",
    "test_reproduce.py",
    "test_pipeline.py",
    "test_reliability_signals.py",
    "test_optimize.py",
    "test_loadcell.py",
    "test_stability.py",
    "test_attitude_analysis.py",
    "test_envs.py",
    "test_reference_model.py",
    "test_mujoco_referee.py",
    "test_reliability_signals_any_moment.py",
    "test_animate.py",
    "test_plots.py",
    "test_dynamics.py",
    "test_linkage.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(FIRST)}
    items.sort(key=lambda item: rank.get(Path(str(item.fspath)).name, len(FIRST)))
