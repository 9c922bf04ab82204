"""aerobat: simulate, analyse and design flight control for KS-driven flapping-wing robots."""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from pathlib import Path

__version__ = "0.1.0"
KEEP_CACHES = 3  # numba caches of older source versions kept (see _numba_cache_dir)


def _numba_cache_dir() -> str:
    """A numba cache folder keyed by a hash of this package's sources.

    numba's own cache checks only the timestamp of the file of each cached function, not of
    the functions it calls in other modules: after an edit of aero.py, a cached kernel in
    dynamics.py would keep running the old aero code. Keying the folder by the whole package's
    source makes any edit start a fresh cache.
    """
    digest = hashlib.sha256(__version__.encode())
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text:  # only the modules with compiled code (edits elsewhere keep the cache)
            digest.update(path.name.encode() + text)
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "aerobat" / "numba"
    here = base / digest.hexdigest()[:16]
    if not here.exists() and base.is_dir():
        # a new version of the sources: keep the caches of the few most recent others only
        try:
            old = sorted(base.iterdir(), key=lambda p: p.stat().st_mtime, reverse=True)
            for stale in old[KEEP_CACHES - 1 :]:
                shutil.rmtree(stale, ignore_errors=True)
        except OSError:
            pass
    return str(here)


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()
    if "numba" in sys.modules:  # imported before us: tell its config too
        sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
