"""Results files: self-describing HDF5 (h5py) and atomic writes of any output file.

A results file is a tree of named arrays (*signals*), each with its unit (``units``) and a
one-line ``description`` as dataset attributes, plus file attributes for what produced it
(design name, settings). Names are paths: ``"joints/j4"`` is the dataset ``j4`` in the group
``joints``. SI units throughout (DESIGN.md §3: results are self-describing files).

Files are written to a temporary name in the destination folder and moved into place with
:func:`os.replace`, so a reader never sees a half-written file and an interrupted run leaves
the previous file intact.

This module knows nothing of the physics: :mod:`aerobat.analysis` decides what a sweep holds.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import h5py
import numpy as np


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


@contextmanager
def atomic_output(path: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it onto ``path``.

    The parent folders of ``path`` are created. The temporary file is removed if the body
    raises.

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
    """
    path = Path(path)
    if not overwrite and path.exists():
        raise OutputExistsError(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # a hidden name in the same folder, so os.replace is a rename on one file system; not
    # tempfile.mkstemp, whose 0600 mode would stick to the final file
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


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
    """
    path = Path(path)
    with atomic_output(path, overwrite=overwrite) as tmp, h5py.File(tmp, "w") as f:
        for key, value in attrs.items():
            f.attrs[key] = value
        for name, sig in signals.items():
            ds = f.create_dataset(name, data=np.asarray(sig.data))
            ds.attrs["units"] = sig.units
            if sig.description:
                ds.attrs["description"] = sig.description
    return path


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
