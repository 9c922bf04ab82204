"""Figures: the plot commands write PNGs; figure functions lay out the panels they promise."""

from __future__ import annotations

import subprocess
import sys
import tempfile

import numpy as np
import pytest
from matplotlib.figure import Figure
from typer.testing import CliRunner

from aerobat import analysis
from aerobat.cli import app
from aerobat.design import load_design
from aerobat.plots import save_figure, sensitivity_figure, wingbeat_figure
from aerobat.plots.common import new_figure
from aerobat.plots.wingbeat import frame_samples, stroke_runs

DESIGN = "ks7"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MIN_PNG_BYTES = 20_000  # a blank figure of this size is far smaller

runner = CliRunner()


@pytest.fixture(scope="module")
def wl():
    return analysis.wing_linkages(load_design(DESIGN))


@pytest.fixture(scope="module")
def sweep(wl):
    return analysis.sweep_wing(wl, points=120)


def png_size(path) -> tuple[int, int]:
    """(width, height) in pixels from the PNG header."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


@pytest.mark.parametrize("figure", ["wingbeat", "sensitivity"])
def test_plot_command_writes_a_non_empty_png_in_new_folders(tmp_path, figure):
    out = tmp_path / "figures" / "new" / f"{figure}.png"
    result = runner.invoke(app, ["plot", figure, "--design", DESIGN, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > MIN_PNG_BYTES
    width, height = png_size(out)
    assert width > 1000 and height > 800
    assert sorted(p.name for p in out.parent.iterdir()) == [out.name]  # no temporary left


def test_plot_wingbeat_takes_fdcs_and_frames(tmp_path):
    out = tmp_path / "w.png"
    args = ["plot", "wingbeat", "-d", DESIGN, "-o", str(out), "--fdc", "L5a=11.5", "--frames", "4"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > MIN_PNG_BYTES


def test_plot_replaces_an_existing_figure_only_with_force(tmp_path):
    out = tmp_path / "w.png"
    out.write_bytes(b"old")
    # the fewest frames: the figure is not what this checks
    args = ["plot", "wingbeat", "-d", DESIGN, "-o", str(out), "--frames", "2"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "pass --force" in result.output
    assert out.read_bytes() == b"old"
    result = runner.invoke(app, [*args, "--force"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == PNG_SIGNATURE


def test_save_figure_is_atomic_and_leaves_no_temporary(tmp_path):
    fig = new_figure(2, 2)
    fig.add_subplot().plot([0, 1], [0, 1])
    out = save_figure(fig, tmp_path / "a" / "f.png")
    assert png_size(out) == (300, 300)  # 2 in at the default 150 dpi
    assert [p.name for p in out.parent.iterdir()] == ["f.png"]


@pytest.mark.parametrize("frames", [2, 5, 8])
def test_wingbeat_figure_has_a_panel_per_frame_and_an_angle_panel(sweep, frames):
    fig = wingbeat_figure(sweep, frames=frames)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == frames + 1


def test_wingbeat_frames_start_at_the_top_of_the_stroke_and_are_evenly_spaced(sweep):
    idx = frame_samples(sweep, 8)
    assert idx[0] == np.argmax(sweep.shoulder)
    steps = np.diff(np.concatenate([idx, [idx[0] + sweep.n]])) % sweep.n
    assert np.all(steps == sweep.n // 8)


def test_wingbeat_frame_titles_name_the_stroke_by_the_shoulder_direction(sweep):
    fig = wingbeat_figure(sweep, frames=8)
    idx = frame_samples(sweep, 8)
    for ax, i in zip(fig.axes[:8], idx, strict=True):
        falling = sweep.shoulder[(i + 1) % sweep.n] < sweep.shoulder[i]
        assert ax.get_title().endswith("downstroke" if falling else "upstroke")


def test_wingbeat_stick_panels_are_equal_aspect_in_mm(sweep):
    fig = wingbeat_figure(sweep, frames=4)
    for ax in fig.axes[:4]:
        assert ax.get_aspect() == 1.0
        assert ax.get_xlabel() in ("", "body y (mm)")
        assert ax.get_ylabel() in ("", "body z (mm)")
        lo, hi = ax.get_xlim()
        assert hi - lo > 100.0  # the ks7 wing spans ~170 mm: the axes are in mm, not m


def test_stroke_runs_find_every_true_run():
    mask = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    assert [tuple(map(int, r)) for r in stroke_runs(mask)] == [(0, 2), (4, 5), (6, 9)]


def test_sensitivity_figure_has_a_panel_per_fdc_with_three_levels(wl):
    cases = analysis.fdc_sensitivity(wl, points=60)
    fig = sensitivity_figure(cases)
    assert len(fig.axes) == len(wl.design.fdcs)
    for ax, name in zip(fig.axes, wl.design.fdcs, strict=True):
        assert name in ax.get_title()
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert [label.split("(")[-1].rstrip(")") for label in labels] == list(analysis.FDC_LEVELS)
        assert all("mm" in label for label in labels)


def test_plots_never_load_pyplot():
    # figures live on their own Agg canvas, so a notebook's pyplot backend and state are untouched
    code = (
        "import sys\n"
        "from aerobat.plots import save_figure\n"
        "from aerobat.plots.common import new_figure\n"
        "fig = new_figure(1, 1)\n"
        "fig.add_subplot().plot([0, 1])\n"
        "save_figure(fig, sys.argv[1])\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            [sys.executable, "-c", code, f"{tmp}/f.png"],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert proc.returncode == 0, proc.stderr
