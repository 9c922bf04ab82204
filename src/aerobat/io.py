"""Results files: self-describing HDF5 (h5py) and atomic writes of any output file.

A results file is a tree of named arrays (*signals*), each with its unit (``units``) and a
one-line ``description`` as dataset attributes, plus file attributes for what produced it
(design name, settings). Names are paths: ``"joints/j4"`` is the dataset ``j4`` in the group
``joints``. SI units throughout (DESIGN.md §3: results are self-describing files).

Files are written to a temporary name in the destination folder, flushed to disk
(:func:`os.fsync` of the file, then of its folder once it is renamed) and moved into place with
:func:`os.replace`, so a reader never sees a half-written file, and an interrupted run or a
power cut leaves the previous file intact. :func:`check_output_path` refuses, before any long
work, a path that cannot take a file: one that names a folder, a device, a FIFO or a symbolic
link (which the rename would replace), or lies in a folder that cannot be written.

A write that fails once these checks passed (a full disk, an I/O error, a file-size limit, a
folder removed meanwhile) raises :class:`WriteError`: the machine's fault, not the user's input
(:func:`is_input_error` is the one mapping the command line uses: exit 1 against exit 2). HDF5
files are built in memory and written with plain file I/O, because HDF5 itself does not survive
a failed write: h5py raises, then the process crashes when the half-closed file is released
(h5py/h5py#914, "bug-in-external-lib": a segfault after "Can't decrement id ref count … errno
= 28, no space left on device").

This module knows nothing of the physics: :mod:`aerobat.analysis` decides what a sweep holds.
"""

from __future__ import annotations

import errno
import io
import os
import secrets
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import h5py
import numpy as np

from aerobat.files import FILE_KINDS


class Signal(NamedTuple):
    """A named array of a results file with its unit.

    Attributes
    ----------
    data : array
        Any shape; the first axis is the sample axis by convention (e.g. crank angles).
    units : str
        ``"rad"``, ``"m"``, ``"1"`` (dimensionless), ...
    description : str
        One line: what the array is and, for vectors, its frame and column order.
    """

    data: np.ndarray
    units: str
    description: str = ""


class OutputExistsError(FileExistsError):
    """The output file exists and overwriting was not asked for; ``path`` names it."""

    def __init__(self, path: str | os.PathLike):
        super().__init__(f"{path} already exists; refusing to overwrite it")
        self.path = Path(path)


class OutputPathError(ValueError):
    """A path that cannot take an output file; the message says why and what to give instead."""


class WriteError(OSError):
    """Writing an output failed after its checks passed: the machine's fault (a full disk, an
    I/O error, a file-size limit, a folder removed meanwhile), not the user's input.

    Attributes
    ----------
    path : Path
        The output file.
    kept : bool
        Whether an earlier file at ``path`` is still there, unchanged.
    """

    def __init__(self, path: str | os.PathLike, cause: BaseException, kept: bool = False):
        why = getattr(cause, "strerror", None) or str(cause) or type(cause).__name__
        super().__init__(getattr(cause, "errno", None), why)
        self.path = Path(path)
        self.kept = kept
        self.why = why

    def __str__(self) -> str:
        earlier = "the earlier file is kept" if self.kept else "nothing was written there"
        return f"cannot write {self.path}: {self.why}; {earlier}"


#: errno values of an OSError about a path the user gave that cannot be used as asked (a file
#: or folder that does not exist, is not a folder, or may not be read or written): bad input
INPUT_ERRNOS = frozenset(
    {
        errno.ENOENT,
        errno.ENOTDIR,
        errno.EISDIR,
        errno.EACCES,
        errno.EPERM,
        errno.ENAMETOOLONG,
        errno.ELOOP,
        errno.EEXIST,
        errno.ENXIO,
    }
)


def is_input_error(err: OSError) -> bool:
    """Whether an OSError is the user's input (exit 2) rather than the machine's fault (exit 1).

    A :class:`WriteError` (a write that failed after the checks) is always the machine's; any
    other OSError is the user's when its errno says the path given cannot be used
    (:data:`INPUT_ERRNOS`), and the machine's otherwise (ENOSPC, EDQUOT, EFBIG, EIO, ENOMEM,
    no errno at all: an internal I/O fault must not read as the user's mistake).
    """
    return not isinstance(err, WriteError) and err.errno in INPUT_ERRNOS


@contextmanager
def writing(path: str | os.PathLike, kept: bool = False) -> Iterator[None]:
    """Turn an OSError inside the block, which writes ``path``, into a :class:`WriteError`."""
    try:
        yield
    except WriteError:
        raise
    except OSError as err:
        raise WriteError(path, err, kept=kept) from err


def check_output_path(
    path: str | os.PathLike, overwrite: bool = False, make_parents: bool = True
) -> Path:
    """Check, before any long work, that an output file can be written at ``path``.

    Results are written by renaming a temporary file onto ``path`` (:func:`atomic_output`), which
    would *replace* whatever is there: so only a regular file, or nothing, is accepted, and the
    folder must take new files (tried by creating and removing an empty probe file, since
    :func:`os.access` says yes to root even where writing fails).

    Parameters
    ----------
    path
        The output file.
    overwrite
        Accept an existing regular file (else :class:`OutputExistsError`).
    make_parents
        Missing parent folders will be created: check the nearest existing one instead.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputPathError
        For an empty path, a folder, device, FIFO, socket or symbolic link, a missing parent
        folder (with ``make_parents`` False), a parent that is a file, or a folder that cannot
        be written.
    OutputExistsError
        When ``path`` is an existing regular file and ``overwrite`` is False.
    """
    # Path("") is Path("."): an empty --out reaches here as the current folder
    if os.fspath(path) in ("", "."):
        raise OutputPathError("the output path is empty (or '.', the current folder); give a file")
    path = Path(path)
    if path.is_symlink():
        raise OutputPathError(
            f"{path} is a symbolic link (to {os.readlink(path)}); writing would replace the "
            f"link, not its target: give the target's path ({path.resolve()}) or another name"
        )
    if path.exists():
        mode = path.stat().st_mode
        for is_kind, kind in FILE_KINDS:
            if is_kind(mode):
                raise OutputPathError(
                    f"{path} is {kind}, not a regular file: give the path of a file "
                    + ("inside it" if kind == "a folder" else "to write instead")
                )
        if not overwrite:
            raise OutputExistsError(path)
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        if not make_parents:
            raise OutputPathError(f"the folder {path.parent} of {path} does not exist; create it")
        folder = folder.parent
    if not folder.is_dir():
        raise OutputPathError(f"{folder} is not a folder, so {path} cannot be written")
    probe = folder / f".aerobat-probe.{os.getpid()}.{secrets.token_hex(4)}"
    try:
        os.close(os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    except OSError as err:
        raise OutputPathError(
            f"cannot write {path}: the folder {folder} does not take new files "
            f"({err.strerror}); choose another folder"
        ) from None
    probe.unlink()
    return path


def check_output_folder(path: str | os.PathLike, files: tuple[str, ...] = ()) -> Path:
    """Check, before any long work, that a results folder can be created or written.

    Parameters
    ----------
    path
        The folder (created later if missing, with its parents).
    files
        Names of the files the run will write (or replace) in it: each must be a regular file
        or absent.

    Raises
    ------
    OutputPathError
        For an empty path (or the current folder), a path that exists but is not a folder, a
        folder that cannot be written, or one of ``files`` that is not a regular file.
    """
    # Path("") is Path("."): an empty --out reaches here as the current folder, which a run
    # must not take over (a fresh run with --force deletes its files there)
    if os.fspath(path) in ("", "."):
        raise OutputPathError(
            "the output folder is empty (or '.', the current folder): give a folder of its own "
            "for the results, e.g. --out results/run1"
        )
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{path} exists and is not a folder: give a folder for the results")
    for name in files or ("probe",):
        check_output_path(path / name, overwrite=True)
    return path


def check_free_space(path: str | os.PathLike, needed_bytes: float) -> None:
    """Refuse, before a long run, to write a file of about ``needed_bytes`` where the file
    system holds less free space (a :class:`WriteError`, ENOSPC: the machine's state, exit 1).

    The nearest existing folder of ``path`` is asked (:func:`shutil.disk_usage`); a file system
    that cannot say is not refused.
    """
    import shutil

    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return
    if free < needed_bytes:
        raise WriteError(
            path,
            OSError(
                errno.ENOSPC,
                f"it needs about {_size(needed_bytes)} and the file system of {folder} has "
                f"{_size(free)} free (free some space, or write elsewhere)",
            ),
            kept=Path(path).exists(),
        )


def _size(n_bytes: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{int(n_bytes)} bytes"


#: the files this process has written, in order (:func:`atomic_output`): what a command stopped
#: at once by a signal reports as complete
_WRITTEN: list[Path] = []


def written() -> tuple[Path, ...]:
    """The files this process has written (moved into place) so far."""
    return tuple(_WRITTEN)


def _fsync_path(path: Path) -> None:
    """Flush a file's (or a folder's) data and metadata to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_output(path: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it onto ``path``, durably.

    The path is checked first (:func:`check_output_path`) and its parent folders are created.
    On success the temporary file is flushed to disk, renamed onto ``path`` and the folder
    flushed, so that the new name survives a power cut. The temporary file is removed if the
    body raises.

    Parameters
    ----------
    path
        The final file.
    overwrite
        If False, refuse (before any work) when ``path`` exists.

    Raises
    ------
    OutputExistsError
        When ``path`` exists and ``overwrite`` is False.
    OutputPathError
        When ``path`` cannot take a file (:func:`check_output_path`).
    WriteError
        When the write fails once the checks passed (the body's OSError, the flush or the
        rename): an earlier file at ``path`` is then kept.
    """
    path = check_output_path(path, overwrite=overwrite)
    existed = path.exists()
    with writing(path, kept=existed):
        path.parent.mkdir(parents=True, exist_ok=True)
    # a hidden name in the same folder, so os.replace is a rename on one file system; not
    # tempfile.mkstemp, whose 0600 mode would stick to the final file
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    replaced = False
    try:
        try:
            yield tmp
            _fsync_path(tmp)
            os.replace(tmp, path)
            replaced = True
            _WRITTEN.append(path)
            _fsync_path(path.parent)
        except OSError as err:
            if replaced:
                raise WriteError(
                    path,
                    OSError(
                        err.errno,
                        f"written, but its folder was not flushed to disk ({err.strerror or err})",
                    ),
                    kept=False,
                ) from err
            if isinstance(err, WriteError):
                raise
            raise WriteError(path, err, kept=existed) from err
    finally:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass  # the folder itself is gone or unreadable: the error above says so


def write_h5(
    path: str | os.PathLike,
    signals: Mapping[str, Signal],
    attrs: Mapping[str, Any],
    overwrite: bool = False,
) -> Path:
    """Write a results file atomically.

    Parameters
    ----------
    path
        Destination ``.h5`` file; parent folders are created.
    signals
        Dataset path (``"group/name"``) -> :class:`Signal`; ``units`` and ``description``
        become dataset attributes.
    attrs
        File attributes (str, numbers, or arrays of them).
    overwrite
        Replace an existing file (default: refuse).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputExistsError
        When ``path`` exists and ``overwrite`` is False.
    OutputPathError
        When ``path`` cannot take a file (:func:`check_output_path`).
    WriteError
        When the write fails (a full disk): the earlier file is kept. The file is built in
        memory first (:func:`h5_image`), so HDF5 never meets the failure.
    """
    path = Path(path)
    with atomic_output(path, overwrite=overwrite) as tmp:
        tmp.write_bytes(h5_image(signals, attrs))
    return path


def h5_image(signals: Mapping[str, Signal], attrs: Mapping[str, Any]) -> memoryview:
    """The bytes of an HDF5 results file (:func:`write_h5`), built in memory.

    HDF5 never touches the disk here: a write that fails (a full disk) fails in plain Python
    file I/O with an OSError, where HDF5's own would crash the process at exit (module
    docstring).
    """
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        for key, value in attrs.items():
            f.attrs[key] = value
        for name, sig in signals.items():
            ds = f.create_dataset(name, data=np.asarray(sig.data))
            ds.attrs["units"] = sig.units
            if sig.description:
                ds.attrs["description"] = sig.description
    return buffer.getbuffer()


def read_h5(path: str | os.PathLike) -> tuple[dict[str, Signal], dict[str, Any]]:
    """Read a results file written by :func:`write_h5`.

    Returns
    -------
    signals : dict
        Dataset path -> :class:`Signal` (datasets without ``units`` get ``""``).
    attrs : dict
        File attributes.
    """
    signals: dict[str, Signal] = {}
    with h5py.File(path, "r") as f:
        attrs = {k: _plain(v) for k, v in f.attrs.items()}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                signals[name] = Signal(
                    obj[()],
                    _plain(obj.attrs.get("units", "")),
                    _plain(obj.attrs.get("description", "")),
                )

        f.visititems(visit)
    return signals, attrs


def _plain(value):
    """h5py attribute values as plain Python (bytes -> str, string arrays -> list of str)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray) and value.dtype.kind in "OSU":
        return [v.decode() if isinstance(v, bytes) else str(v) for v in value]
    return value
