"""What a path names, in words, for the messages about the files a user gives.

One home for "is a folder", "is a FIFO (named pipe)" …, shared by the input checks (a design,
a config, a trajectory, a gait result) and the output checks (:mod:`aerobat.io`). It imports
nothing of aerobat, so any layer may use it.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

#: what a file that is not a regular one is, by its stat mode
FILE_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def kind_of(path: str | os.PathLike) -> str | None:
    """``"a folder"``, ``"a FIFO (named pipe)"``, … for a path that exists and is not a
    regular file (symbolic links followed); None for a regular file or nothing."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    for is_kind, kind in FILE_KINDS:
        if is_kind(mode):
            return kind
    return None


def input_problem(path: str | os.PathLike, what: str) -> str | None:
    """Why ``path`` cannot be read as ``what`` (e.g. ``"trajectory file"``), or None when it is
    a regular file: it does not exist, or is a folder, a FIFO (reading would wait for a
    writer), a device or a socket."""
    path = Path(path)
    if os.fspath(path) in ("", "."):
        return f"the path of the {what} is empty (or '.', the current folder); give a file"
    kind = kind_of(path)
    if kind is not None:
        return f"{path} is {kind}, not a {what}" + (
            ": give the path of a file inside it" if kind == "a folder" else ""
        )
    if not path.exists():
        if path.is_symlink():
            return f"{path} is a symbolic link to {os.readlink(path)}, which does not exist"
        return f"{path}: no such {what}"
    return None
