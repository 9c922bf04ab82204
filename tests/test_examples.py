"""The examples run end to end (so they cannot rot): ``examples/quickstart.py``, the
quick-start notebook in jupytext's percent format, executed as a plain script."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium  # noqa: F401  (the notebook's last section; make test installs the gym extra)
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "examples" / "quickstart.py"


@pytest.mark.slow
def test_the_quickstart_notebook_runs_and_writes_its_figures(tmp_path):
    env = dict(os.environ)
    # this checkout's package first, whatever the installed one points to
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), *filter(None, [env.get("PYTHONPATH")])])
    env["AEROBAT_QUICKSTART_OUT"] = str(tmp_path / "out")
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run(
        [sys.executable, str(QUICKSTART)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    out = tmp_path / "out"
    for name in ("wingbeat.png", "flight.png", "flight.h5", "gait/result.json"):
        assert (out / name).stat().st_size > 0, name
    with Image.open(out / "flight.gif") as gif:
        assert gif.n_frames == round(0.3 / 0.25 * 25)  # 0.3 s at the default speed and fps
    assert "largest pitch gap to simulate" in proc.stdout


def test_the_quickstart_is_a_jupytext_percent_notebook():
    text = QUICKSTART.read_text(encoding="utf-8")
    assert "format_name: percent" in text
    cells = [ln for ln in text.splitlines() if ln.startswith("# %%")]
    assert sum(ln.startswith("# %% [markdown]") for ln in cells) >= 7  # one per section
    assert len(cells) >= 14
