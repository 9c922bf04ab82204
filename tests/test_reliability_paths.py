"""Output paths: a path that cannot take a file is refused before any work, and what is there
(a folder, a device, a FIFO, a symbolic link's target) is left as it was; writes reach the disk."""

from __future__ import annotations

import os
import stat
import sys

import pytest
from typer.testing import CliRunner

from aerobat.cli import EXIT_BAD_INPUT, app
from aerobat.io import (
    OutputExistsError,
    OutputPathError,
    atomic_output,
    check_output_folder,
    check_output_path,
)

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="aerobat")


def fifo(tmp_path, suffix=".h5"):
    path = tmp_path / f"pipe{suffix}"
    os.mkfifo(path)
    return path


def null_device(tmp_path, suffix=".h5"):
    """A character device like /dev/null, made in tmp_path (so a failing test cannot replace the
    machine's own /dev/null)."""
    if os.geteuid() != 0:
        pytest.skip("making a device node needs root")
    path = tmp_path / f"null{suffix}"
    os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    return path


def symlink(tmp_path, suffix=".h5"):
    target = tmp_path / f"target{suffix}"
    target.write_bytes(b"the target")
    path = tmp_path / f"link{suffix}"
    path.symlink_to(target)
    return path


def folder(tmp_path, suffix=".h5"):
    path = tmp_path / f"folder{suffix}"
    path.mkdir()
    return path


def unwritable_folder(tmp_path):
    """A folder that does not take new files, even for root (who passes permission checks):
    /sys on Linux, else a folder without write permission."""
    if os.geteuid() == 0:
        if not sys.platform.startswith("linux"):
            pytest.skip("no folder refuses root here")
        return "/sys"
    path = tmp_path / "locked"
    path.mkdir()
    path.chmod(0o500)
    return path


NOT_REGULAR = {
    "folder": (folder, "is a folder"),
    "FIFO": (fifo, "is a FIFO"),
    "device": (null_device, "is a character device"),
    "symbolic link": (symlink, "symbolic link"),
}


def unchanged(kind: str, path) -> bool:
    if kind == "symbolic link":
        return path.is_symlink() and path.resolve().read_bytes() == b"the target"
    mode = os.lstat(path).st_mode
    return {"folder": stat.S_ISDIR, "FIFO": stat.S_ISFIFO, "device": stat.S_ISCHR}[kind](mode)


@pytest.mark.parametrize("kind", list(NOT_REGULAR))
def test_check_output_path_refuses_what_a_rename_would_replace(tmp_path, kind):
    make, message = NOT_REGULAR[kind]
    path = make(tmp_path)
    with pytest.raises(OutputPathError, match=message):
        check_output_path(path, overwrite=True)
    assert unchanged(kind, path)


def test_check_output_path_refuses_an_empty_path():
    with pytest.raises(OutputPathError, match="empty"):
        check_output_path("")


@pytest.mark.parametrize("command", ["simulate", "linkage sweep", "plot wingbeat"])
def test_an_empty_out_is_refused(command):
    result = invoke(*writing_commands("")[command])
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "output path is empty" in result.stderr


def test_check_output_path_refuses_a_parent_that_is_a_file(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_path(tmp_path / "notes.txt" / "run.h5")


def test_check_output_path_refuses_a_missing_parent_unless_parents_are_made(tmp_path):
    path = tmp_path / "a" / "b" / "run.h5"
    with pytest.raises(OutputPathError, match="does not exist"):
        check_output_path(path, make_parents=False)
    assert check_output_path(path) == path
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # checked, nothing created


def test_check_output_path_refuses_a_folder_that_takes_no_files(tmp_path):
    locked = unwritable_folder(tmp_path)
    with pytest.raises(OutputPathError, match="does not take new files"):
        check_output_path(os.path.join(locked, "run.h5"))
    with pytest.raises(OutputPathError, match="does not take new files"):
        check_output_path(os.path.join(locked, "new", "deeper", "run.h5"))


def test_check_output_path_accepts_an_existing_file_only_with_overwrite(tmp_path):
    path = tmp_path / "run.h5"
    path.write_bytes(b"old")
    with pytest.raises(OutputExistsError):
        check_output_path(path)
    assert check_output_path(path, overwrite=True) == path
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["run.h5"]  # the probe is gone


def test_check_output_folder_refuses_a_file_and_non_regular_members(tmp_path):
    (tmp_path / "run").write_text("a file")
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_folder(tmp_path / "run")
    out = tmp_path / "opt"
    out.mkdir()
    os.mkfifo(out / "result.json")
    with pytest.raises(OutputPathError, match="FIFO"):
        check_output_folder(out, files=("result.json", "history.jsonl"))
    assert check_output_folder(tmp_path / "new" / "opt", files=("result.json",))


def test_atomic_output_flushes_the_file_and_its_folder_to_disk(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync

    def fsync(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    if not os.path.isdir("/proc/self/fd"):
        pytest.skip("needs /proc to name file descriptors")
    monkeypatch.setattr(os, "fsync", fsync)
    path = tmp_path / "f.txt"
    with atomic_output(path) as tmp:
        tmp.write_text("data")
        name = str(tmp)
    assert synced == [name, str(tmp_path)]
    assert path.read_text() == "data"


def test_atomic_output_refuses_a_fifo_before_the_body_runs(tmp_path):
    path = fifo(tmp_path)
    ran = []
    with pytest.raises(OutputPathError), atomic_output(path) as tmp:
        ran.append(tmp)
    assert not ran and stat.S_ISFIFO(os.lstat(path).st_mode)


# ---------------------------------------------------------------------------------------------
# every command that writes: exit 2 before any work, the path left as it was, no temporary


def writing_commands(out) -> dict[str, list[str]]:
    o = str(out)
    return {
        "simulate": ["simulate", "-d", "mimic", "--t-end", "2", "--out", o, "--force"],
        "linkage sweep": ["linkage", "sweep", "-d", "ks7", "--points", "12", "-o", o, "--force"],
        "plot wingbeat": ["plot", "wingbeat", "-d", "ks7", "--out", o],
        "plot sensitivity": ["plot", "sensitivity", "-d", "ks7", "--points", "12", "--out", o],
    }


@pytest.mark.parametrize("command", ["simulate", "linkage sweep", "plot wingbeat"])
@pytest.mark.parametrize("kind", list(NOT_REGULAR))
def test_every_writing_command_refuses_a_non_regular_output_before_any_work(
    tmp_path, command, kind
):
    make, message = NOT_REGULAR[kind]
    out = make(tmp_path, ".png" if command.startswith("plot") else ".h5")
    before = sorted(p.name for p in tmp_path.iterdir())
    result = invoke(*writing_commands(out)[command])
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert message in result.stderr and "Traceback" not in result.output
    assert unchanged(kind, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("command", ["simulate", "linkage sweep", "plot sensitivity"])
def test_every_writing_command_refuses_an_unwritable_folder(tmp_path, command):
    locked = unwritable_folder(tmp_path)
    out = os.path.join(locked, "out.png" if command.startswith("plot") else "out.h5")
    result = invoke(*writing_commands(out)[command])
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "does not take new files" in result.stderr


def test_plot_flight_refuses_a_fifo_as_its_figure(tmp_path):
    run = tmp_path / "run.h5"
    assert invoke("simulate", "-d", "mimic", "--t-end", "0.01", "--out", str(run)).exit_code == 0
    out = fifo(tmp_path, ".png")
    result = invoke("plot", "flight", str(run), "--out", str(out))
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "is a FIFO" in result.stderr
    assert stat.S_ISFIFO(os.lstat(out).st_mode)


def optimize_gait(out) -> list[str]:
    return ["optimize", "gait", "-d", "mimic", "--budget", "8", "--workers", "1", "--out", str(out)]


def test_optimize_refuses_an_output_folder_that_is_a_file_or_holds_a_fifo(tmp_path):
    (tmp_path / "run").write_text("a file")
    result = invoke(*optimize_gait(tmp_path / "run"))
    assert result.exit_code == EXIT_BAD_INPUT and "is not a folder" in result.stderr
    out = tmp_path / "gait"
    out.mkdir()
    os.mkfifo(out / "result.json")
    result = invoke(*optimize_gait(out))
    assert result.exit_code == EXIT_BAD_INPUT and "is a FIFO" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]


def test_optimize_refuses_an_unwritable_folder_before_any_rollout(tmp_path):
    locked = unwritable_folder(tmp_path)
    result = invoke(*optimize_gait(os.path.join(locked, "gait")))
    assert result.exit_code == EXIT_BAD_INPUT and "does not take new files" in result.stderr
