"""The machine's faults are not the user's input: a full disk, an I/O error, a file-size limit or
a folder that vanishes mid-run give one line and exit 1 (2 stays for bad input), the earlier
file is kept, no temporary file is left, and no result is marked ok that was not written.

The full disk is injected (a write that raises ENOSPC) in process, and met for real in a child
process under a file-size limit (RLIMIT_FSIZE: the write fails with EFBIG), which needs no
mount; HDF5 itself used to crash the process there (h5py/h5py#914)."""

from __future__ import annotations

import errno
import json
import os
import pathlib
import resource
import subprocess
import sys

import pytest
import typer
from typer.testing import CliRunner

from aerobat import analysis
from aerobat.cli import EXIT_BAD_INPUT, EXIT_MACHINE_FAULT, app
from aerobat.cli.common import bad_input_exits
from aerobat.design import load_design
from aerobat.io import WriteError, atomic_output, is_input_error, write_h5
from aerobat.optimize import Budget, SerialEvaluator, SphereProblem, run_cmaes

runner = CliRunner()
SPHERE = SphereProblem(centre=(0.3, -0.2), lower=(-1.0, -1.0), upper=(1.0, 1.0))


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def leftovers(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def disk_full(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


# ---------------------------------------------------------------------------------------------
# one mapping: the user's input or the machine's fault


@pytest.mark.parametrize(
    ("err", "input_error"),
    [
        (FileNotFoundError(errno.ENOENT, "No such file or directory"), True),
        (NotADirectoryError(errno.ENOTDIR, "Not a directory"), True),
        (IsADirectoryError(errno.EISDIR, "Is a directory"), True),
        (PermissionError(errno.EACCES, "Permission denied"), True),
        (OSError(errno.ENOSPC, "No space left on device"), False),
        (OSError(errno.EDQUOT, "Disk quota exceeded"), False),
        (OSError(errno.EFBIG, "File too large"), False),
        (OSError(errno.EIO, "Input/output error"), False),
        (OSError("an internal I/O fault without an errno"), False),
        (WriteError("x.h5", FileNotFoundError(errno.ENOENT, "the folder vanished")), False),
    ],
)
def test_an_os_error_is_bad_input_only_when_it_is_about_a_path_the_user_gave(err, input_error):
    assert is_input_error(err) is input_error
    with pytest.raises(typer.Exit) as stop, bad_input_exits():
        raise err
    assert stop.value.exit_code == (EXIT_BAD_INPUT if input_error else EXIT_MACHINE_FAULT)


def test_a_failed_write_keeps_the_earlier_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "result.json"
    path.write_text("the earlier result")
    with pytest.raises(WriteError) as err, atomic_output(path) as tmp:
        tmp.write_text("half")
        disk_full()
    assert err.value.kept and err.value.errno == errno.ENOSPC
    assert str(err.value) == (
        f"cannot write {path}: No space left on device; the earlier file is kept"
    )
    assert path.read_text() == "the earlier result" and leftovers(tmp_path) == []


def test_a_folder_that_vanishes_mid_write_is_the_machines_fault(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    with pytest.raises(WriteError, match=r"cannot write .*x\.json: No such file"):
        with atomic_output(folder / "x.json") as tmp:
            tmp.write_text("{}")
            tmp.unlink()
            folder.rmdir()


def test_hdf5_files_are_built_in_memory_so_a_full_disk_is_an_oserror(tmp_path, monkeypatch):
    monkeypatch.setattr(pathlib.Path, "write_bytes", disk_full)
    from aerobat.io import Signal

    with pytest.raises(WriteError, match="No space left on device; nothing was written"):
        write_h5(tmp_path / "x.h5", {"a": Signal([1.0, 2.0], "m")}, {"k": "v"})
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# the commands


def test_simulate_on_a_full_disk_says_so_in_one_line_exit_1(tmp_path, monkeypatch):
    out = tmp_path / "flight.h5"
    out.write_bytes(b"the earlier flight")
    monkeypatch.setattr(pathlib.Path, "write_bytes", disk_full)
    result = invoke("simulate", "-d", "mimic", "--t-end", "0.002", "--out", str(out), "--force")
    assert result.exit_code == EXIT_MACHINE_FAULT, result.output
    err = result.stderr.strip()
    assert err == (f"failed: cannot write {out}: No space left on device; the earlier file is kept")
    assert out.read_bytes() == b"the earlier flight" and leftovers(tmp_path) == []


def test_simulate_refuses_before_flying_when_the_disk_has_no_room(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**9, 10**9 - 1000, 1000))
    out = tmp_path / "flight.h5"
    result = invoke("simulate", "-d", "mimic", "--t-end", "60", "--out", str(out))
    assert result.exit_code == EXIT_MACHINE_FAULT, result.output
    assert "has 1 kB free" in result.stderr and "free some space" in result.stderr
    assert not out.exists()


@pytest.mark.parametrize("fault", ["best", "checkpoint"])
def test_optimize_on_a_full_disk_exits_1_and_no_result_says_ok(tmp_path, monkeypatch, fault):
    """best.h5 is written before result.json says ok: when it cannot be, result.json says
    failed (or is not written at all when the disk is full for it too)."""
    if fault == "best":  # the HDF5 image of best.h5 is the run's only write_bytes
        monkeypatch.setattr(pathlib.Path, "write_bytes", disk_full)
    else:
        monkeypatch.setattr("aerobat.optimize.cmaes.np.savez", disk_full)
    cfg = tmp_path / "short.toml"
    cfg.write_text("[sim]\nt_end_s = 0.002\n")
    out = tmp_path / "gait"
    result = invoke(
        "optimize", "gait", "-d", "mimic", "--config", str(cfg), "--budget", "8",
        "--workers", "1", "--out", str(out),
    )  # fmt: skip
    assert result.exit_code == EXIT_MACHINE_FAULT, result.output
    assert "No space left on device" in result.stderr and "Traceback" not in result.output
    assert "continue with:" in result.stderr
    assert not (out / "best.h5").exists() and leftovers(out) == []
    if fault == "best":
        assert json.loads((out / "result.json").read_text())["status"] == "failed"
    else:
        assert not (out / "result.json").exists()


def test_run_cmaes_marks_the_result_failed_when_finishing_it_cannot_be_written(tmp_path):
    def finish(result):
        raise WriteError(tmp_path / "best.h5", OSError(errno.ENOSPC, "No space left on device"))

    with pytest.raises(WriteError):
        run_cmaes(SPHERE, SerialEvaluator(), tmp_path, Budget(evaluations=12), finish=finish)
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "failed" and "No space left on device" in result["reason"]


def file_size_limit(n_bytes: int):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, n_bytes))

    return limit


def test_a_real_file_size_limit_is_one_line_exit_1_not_a_crash(tmp_path):
    """The child may write 64 kB per file; the sweep's file needs more (about 360 kB at 720
    points): write() fails with EFBIG (Python ignores SIGXFSZ). HDF5 writing to the disk itself
    crashed here with a segfault (exit 139) after pages of h5py traceback; now the file is
    built in memory."""
    analysis.sweep_wing(analysis.wing_linkages(load_design("mimic")), points=720)  # cache
    out = tmp_path / "sweep.h5"
    out.write_bytes(b"the earlier sweep")
    args = ["linkage", "sweep", "-d", "mimic", "--points", "720", "--out", str(out), "--force"]
    proc = subprocess.run(
        [sys.executable, "-m", "aerobat", *args],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=file_size_limit(64_000),
    )
    assert proc.returncode == EXIT_MACHINE_FAULT, proc.stderr
    assert proc.stderr.strip() == (
        f"failed: cannot write {out}: File too large; the earlier file is kept"
    )
    assert out.read_bytes() == b"the earlier sweep" and leftovers(tmp_path) == []


def test_a_pipeline_on_a_full_disk_names_what_was_kept_and_the_command_that_resumes(
    tmp_path, monkeypatch
):
    """Issue 28 item 17: the message named neither what was kept nor the resume command."""
    import aerobat.pipeline

    monkeypatch.setattr(aerobat.pipeline, "run_pipeline", disk_full)
    out = tmp_path / "run"
    result = invoke("pipeline", "--design", "mimic", "--quick", "--out", str(out))
    assert result.exit_code == EXIT_MACHINE_FAULT, result.output
    text = " ".join(result.output.split())
    assert "No space left on device" in text and f"saved in {out}" in text
    assert f"aerobat pipeline --design mimic --out {out} --resume --quick" in text
