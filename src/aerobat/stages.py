"""A pipeline as data: stages with content keys, their records, and a manifest of the files made.

The way build systems and ``joblib.Memory`` key work by what it depends on (STYLE.md, "A
pipeline as data"): a pipeline is a list of :class:`Stage` in an order where every stage comes
after the stages it ``reads``. Each stage has a *key*::

    key = SHA-256 of {format, aerobat version, stage name, design digest,
                      the stage's own inputs (``depends``: settings digest, budgets, seed),
                      the keys of the stages it reads}

so a key changes when anything the stage's result depends on changes, directly or through a
stage upstream, and only then. Keys are known before anything runs. A stage's result is stored
in its *record*, ``<name>.json`` in the output folder, with its key, the keys it read and the
files it wrote::

    {"format_version", "stage", "key", "reads": {name: key}, "depends", "files", "wall_s",
     "result"}

``resume=True`` reuses a stage when its record's key equals the stage's key and its files are
all there, and computes it otherwise; every outcome is reported as ``"computed"`` or
``"reused"`` (:class:`StageRun`). A stage reads the results and files of the stages it names
through :class:`Inputs`, never another stage's files by name.

The folder's ``manifest.json`` is its contract (:class:`Manifest`): the design it was made with,
every file the pipeline wrote with its size and SHA-256 (a stage's files are listed pending
before it writes them, so an interrupted stage's files are listed too), and the folders it
created. ``resume`` reuses a stage only where its record and files are as the manifest says;
:func:`clear_manifest` (``--force``) removes exactly the listed files — then each listed folder
if it is empty — never anything by pattern and never through a link: a user's own files stay.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from aerobat import __version__
from aerobat.io import atomic_output

#: of the records and the manifest; a record of another format is recomputed
FORMAT_VERSION = 1
MANIFEST = "manifest.json"


class PipelineInterrupted(Exception):
    """A stop was asked for (a signal); the stages finished so far are saved in the folder."""


class ManifestError(ValueError):
    """A manifest that cannot be trusted to say which files are the pipeline's."""


@dataclass(frozen=True)
class Stage:
    """One stage of a pipeline.

    Attributes
    ----------
    name : str
        Unique; the stem of its record ``<name>.json``.
    reads : tuple of str
        The stages whose results (and files) it uses; each comes earlier in the list.
    compute : callable
        ``compute(inputs: Inputs) -> dict``: the JSON-ready result. It writes its files at
        ``inputs.path(f)`` for ``f`` in ``files``.
    depends : dict
        Everything else its result depends on, JSON-ready (settings digest, budgets, seed).
    files : tuple of str
        The files it may write, relative POSIX paths in the output folder.
    label : str
        How the report names it (default: ``name``).
    """

    name: str
    reads: tuple[str, ...]
    compute: Callable[[Inputs], dict]
    depends: dict = field(default_factory=dict)
    files: tuple[str, ...] = ()
    label: str = ""

    @property
    def title(self) -> str:
        return self.label or self.name


@dataclass
class StageRun:
    """A stage's outcome in a run: its key, result, ``status`` ("computed" or "reused"), the
    files it wrote and the wall time it took when it was computed (s; a reused stage's is its
    record's)."""

    stage: Stage
    key: str
    result: dict
    status: str
    files: list[str]
    wall_s: float

    def summary(self) -> dict:
        """What the report lists of it."""
        return {
            "stage": self.stage.name,
            "label": self.stage.title,
            "reads": list(self.stage.reads),
            "key": self.key,
            "status": self.status,
            "wall_s": self.wall_s,
        }


def digest(obj) -> str:
    """The SHA-256 of an object's canonical JSON (sorted keys)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_plain)
    return hashlib.sha256(text.encode()).hexdigest()


def _plain(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON-ready: {value!r}")


def check_graph(stages: Iterable[Stage]) -> None:
    """Names unique, every read naming an earlier stage, files unique and inside the folder.

    Raises
    ------
    ValueError
    """
    seen: set[str] = set()
    files: set[str] = set()
    for s in stages:
        if s.name in seen:
            raise ValueError(f"stage {s.name!r} is listed twice")
        for r in s.reads:
            if r not in seen:
                raise ValueError(f"stage {s.name!r} reads {r!r}, which is not an earlier stage")
        for f in (*s.files, record_name(s)):
            _check_relative(f, f"stage {s.name!r}")
            if f in files:
                raise ValueError(f"stage {s.name!r} writes {f}, which another stage writes")
            files.add(f)
        seen.add(s.name)


def record_name(stage: Stage) -> str:
    """The stage's record file, relative to the folder."""
    return f"{stage.name}.json"


def stage_keys(stages: list[Stage], design_digest: str) -> dict[str, str]:
    """Every stage's key (module docstring), in the list's order."""
    check_graph(stages)
    keys: dict[str, str] = {}
    for s in stages:
        keys[s.name] = digest(
            {
                "format_version": FORMAT_VERSION,
                "aerobat": __version__,
                "stage": s.name,
                "design_sha256": design_digest,
                "depends": s.depends,
                "reads": {r: keys[r] for r in s.reads},
            }
        )
    return keys


def planned_files(stages: list[Stage]) -> list[str]:
    """Every file the stages may write, their records included (relative paths)."""
    return [f for s in stages for f in (record_name(s), *s.files)]


class Inputs:
    """What a stage's ``compute`` sees: the results and files of the stages it reads, the
    paths of its own files, whether partial work of the same key may be continued."""

    def __init__(self, runner: Runner, stage: Stage, key: str):
        self._runner, self.stage, self.key = runner, stage, key
        self.out = runner.out
        self.resume = runner.resume

    def _read(self, name: str) -> StageRun:
        if name not in self.stage.reads:
            raise KeyError(f"stage {self.stage.name!r} does not read {name!r} (its reads)")
        return self._runner.done[name]

    def result(self, name: str) -> dict:
        """The result of a stage this one reads."""
        return self._read(name).result

    def files(self, name: str, suffix: str = "") -> list[Path]:
        """The files a stage this one reads wrote (those ending with ``suffix``)."""
        return [self.out / f for f in self._read(name).files if f.endswith(suffix)]

    def path(self, relative: str) -> Path:
        """The path of one of this stage's own files (declared in ``Stage.files``)."""
        if relative not in self.stage.files:
            raise KeyError(f"stage {self.stage.name!r} does not declare the file {relative}")
        return self.out / relative

    def stop(self) -> str | None:
        """The stop request's reason, if one came (a signal), else None."""
        return self._runner.should_stop() if self._runner.should_stop else None

    def check_stop(self) -> None:
        """Raise :class:`PipelineInterrupted` if a stop was asked for."""
        reason = self.stop()
        if reason:
            raise PipelineInterrupted(reason)

    def log(self, message: str) -> None:
        self._runner.log(message)


#: of the manifest: 2 lists each file the run wrote with its size and SHA-256 (1 listed every
#: file a run might write, so --force removed a user's file of such a name: issue 28)
MANIFEST_FORMAT = 2
DESIGN_KEYS = {"name", "digest"}  # a manifest's design: its name and digest


def file_digest(path: Path) -> dict:
    """{"bytes", "sha256"} of a file as it is now."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"bytes": path.stat().st_size, "sha256": h.hexdigest()}


def through_link(out: Path, relative: str) -> Path | None:
    """The first folder of ``relative`` below ``out`` that is a symbolic link (a stage folder
    pointing out of the output folder), or None."""
    here = out
    for part in PurePosixPath(relative).parts[:-1]:
        here = here / part
        if here.is_symlink():
            return here
    return None


class Manifest:
    """The files a pipeline wrote in its output folder and the folders it created
    (``manifest.json``), and the design the folder was made with: the folder's contract.

    A file is listed ``{"pending": true}`` before a stage writes it (an interrupted stage's files
    are the pipeline's too) and with its ``bytes`` and ``sha256`` once the stage has written it;
    a file planned but not written is not listed. ``design`` is ``{"name", "digest"}``: a
    folder holds the results of one design (:func:`aerobat.design.digest`).
    """

    def __init__(
        self,
        out: Path,
        files: dict[str, dict] | None = None,
        folders: list[str] | None = None,
        design: dict | None = None,
    ):
        self.out = Path(out)
        self.files: dict[str, dict] = dict(files or {})
        self.folders: list[str] = list(folders or [])
        self.design = design

    @classmethod
    def read(cls, out: str | Path) -> Manifest:
        """The folder's manifest (empty when there is none).

        Raises
        ------
        ManifestError
            When it is unreadable, of another format (an older aerobat's), or names a path
            outside the folder.
        """
        out = Path(out)
        path = out / MANIFEST
        if not path.exists():
            return cls(out)
        way_out = "remove what you do not want kept by hand, or give another folder"
        try:
            raw = json.loads(path.read_text(encoding="utf-8"))
            version = raw.get("format_version")
            files, folders, design = raw["files"], raw["folders"], raw.get("design")
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, AttributeError) as e:
            raise ManifestError(
                f"{path}: damaged or unreadable ({e}); the pipeline cannot tell its files from "
                f"yours: {way_out}"
            ) from None
        if version == 1:
            raise ManifestError(
                f"{path}: made by an older aerobat (manifest format 1 lists every file a run "
                "might write, not those it wrote, so it cannot tell its files from yours): "
                f"{way_out}"
            )
        entry_ok = all(
            isinstance(f, str)
            and isinstance(e, dict)
            and (e == {"pending": True} or set(e) == {"bytes", "sha256"})
            for f, e in (files.items() if isinstance(files, dict) else [(None, None)])
        )
        if (
            version != MANIFEST_FORMAT
            or not entry_ok
            or not isinstance(folders, list)
            or not all(isinstance(f, str) for f in folders)
            or not (design is None or (isinstance(design, dict) and set(design) == DESIGN_KEYS))
        ):
            raise ManifestError(f"{path}: not a manifest of format {MANIFEST_FORMAT}; {way_out}")
        for f in (*files, *folders):
            _check_relative(f, str(path), ManifestError)
            if len(f) > 1024 or any(len(part.encode()) > 255 for part in PurePosixPath(f).parts):
                raise ManifestError(
                    f"{path}: {f[:40]!r}… is not a name a file system takes (a part over 255 "
                    f"bytes): the manifest was edited; {way_out}"
                )
        return cls(out, files, folders, design)

    def plan(self, relatives: Iterable[str]) -> None:
        """List files (and their new parent folders) before they are written; saved at once."""
        new_files = [f for f in relatives if f not in self.files]
        if not new_files:
            return
        for f in new_files:
            for parent in reversed(PurePosixPath(f).parents[:-1]):
                folder = str(parent)
                if folder not in self.folders and not (self.out / folder).exists():
                    self.folders.append(folder)
            self.files[f] = {"pending": True}
        self.save()

    def record(self, relatives: Iterable[str]) -> None:
        """The files as written: their size and hash; a planned one not written is dropped."""
        for f in relatives:
            path = self.out / f
            if path.is_file() and not path.is_symlink():
                self.files[f] = file_digest(path)
            else:
                self.files.pop(f, None)
        self.save()

    def pending(self, relatives: Iterable[str]) -> None:
        """Listed files about to be written again: pending until :meth:`record` (an interrupted
        stage leaves no stale size or hash)."""
        for f in relatives:
            if f in self.files:
                self.files[f] = {"pending": True}
        self.save()

    def holds(self, relative: str) -> bool:
        """Whether the file is there as the pipeline wrote it (its size and hash)."""
        entry = self.files.get(relative)
        path = self.out / relative
        if not entry or "sha256" not in entry or through_link(self.out, relative) is not None:
            return False
        if not path.is_file() or path.is_symlink() or path.stat().st_size != entry["bytes"]:
            return False
        return file_digest(path)["sha256"] == entry["sha256"]

    def save(self) -> None:
        body = {
            "format_version": MANIFEST_FORMAT,
            "design": self.design,
            "files": self.files,
            "folders": self.folders,
        }
        self.out.mkdir(parents=True, exist_ok=True)
        with atomic_output(self.out / MANIFEST) as tmp:
            tmp.write_text(json.dumps(body, indent=2) + "\n", encoding="utf-8")


def _check_relative(path: str, where: str, error: type[Exception] = ValueError) -> None:
    p = PurePosixPath(path)
    if not path or p.is_absolute() or ".." in p.parts or p.parts[:1] == (".",):
        raise error(f"{where}: {path!r} is not a path inside the output folder")


def clear_manifest(out: str | Path) -> list[str]:
    """Remove the files the manifest lists, then each listed folder that is then empty, then the
    manifest; nothing else (a user's own files and folders stay), and nothing through a link:
    a listed file below a folder that is a symbolic link stays where the link points.

    Returns
    -------
    list of str
        The files removed (relative paths).

    Raises
    ------
    ManifestError
        For a manifest that cannot be trusted (:meth:`Manifest.read`), before removing anything.
    """
    out = Path(out)
    m = Manifest.read(out)
    removed = []
    for f in m.files:
        path = out / f
        if through_link(out, f) is not None:
            continue
        if path.is_symlink() or path.is_file():
            path.unlink()
            removed.append(f)
    for folder in sorted(m.folders, key=lambda f: -len(PurePosixPath(f).parts)):
        path = out / folder
        if through_link(out, folder + "/x") is not None:
            continue
        if path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
            path.rmdir()
    (out / MANIFEST).unlink(missing_ok=True)
    return removed


class Runner:
    """Runs a list of stages into a folder (:func:`run_stages`)."""

    def __init__(self, out, resume, log, should_stop, manifest):
        self.out, self.resume, self.log, self.should_stop = Path(out), resume, log, should_stop
        self.manifest = manifest
        self.done: dict[str, StageRun] = {}

    def reusable(self, stage: Stage, key: str) -> dict | None:
        """The stage's record when it can be reused: same key, same format, files present."""
        path = self.out / record_name(stage)
        if not self.resume or not path.is_file():
            return None
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            self.log(f"{stage.name}: its record {path} is damaged; computing it again")
            return None
        if not isinstance(record, dict) or record.get("format_version") != FORMAT_VERSION:
            return None
        if record.get("key") != key or not isinstance(record.get("result"), dict):
            return None
        files = record.get("files", [])
        if not all(isinstance(f, str) and f in stage.files for f in files):
            return None
        changed = [f for f in (record_name(stage), *files) if not self.manifest.holds(f)]
        if changed:
            self.log(
                f"{stage.name}: {', '.join(changed)} not as the pipeline wrote it (its size or "
                "hash in the manifest differs, or it is missing); computing it again"
            )
            # the stage's files are the pipeline's (listed): removed, so that no part of the
            # stage (an optimiser's own resume) takes up what was changed
            for f in stage.files:
                path = self.out / f
                if f in self.manifest.files and path.is_file() and not path.is_symlink():
                    path.unlink()
            return None
        return record

    def run(self, stage: Stage, key: str) -> StageRun:
        record = self.reusable(stage, key)
        if record is not None:
            self.log(f"{stage.title}: reusing {self.out / record_name(stage)}")
            wall = float(record.get("wall_s", 0.0))  # the time it took when it was computed
            return StageRun(stage, key, record["result"], "reused", record["files"], wall)
        reason = self.should_stop() if self.should_stop else None
        if reason:
            raise PipelineInterrupted(reason)
        self.log(stage.title)
        self.manifest.plan([record_name(stage), *stage.files])
        self.manifest.pending([record_name(stage), *stage.files])  # rewritten: not as recorded
        # an old record must not outlive a stage computed again (and then interrupted)
        (self.out / record_name(stage)).unlink(missing_ok=True)
        start = time.perf_counter()
        result = stage.compute(Inputs(self, stage, key))
        wall = time.perf_counter() - start
        files = [f for f in stage.files if (self.out / f).is_file()]
        write_json(
            self.out / record_name(stage),
            {
                "format_version": FORMAT_VERSION,
                "stage": stage.name,
                "key": key,
                "reads": {r: self.done[r].key for r in stage.reads},
                "depends": stage.depends,
                "files": files,
                "wall_s": wall,
                "result": result,
            },
        )
        self.manifest.record([record_name(stage), *stage.files])
        return StageRun(stage, key, result, "computed", files, wall)


def run_stages(
    stages: list[Stage],
    out: str | Path,
    design_digest: str,
    *,
    resume: bool = False,
    log: Callable[[str], None] = print,
    should_stop: Callable[[], str | None] | None = None,
    manifest: Manifest | None = None,
) -> dict[str, StageRun]:
    """Run (or, resuming, reuse) every stage in order into ``out``.

    Raises
    ------
    PipelineInterrupted
        When ``should_stop`` gives a reason: before the next stage computes, or inside one
        that watches it (a flight, an optimisation); the finished stages' records are saved.
    """
    keys = stage_keys(stages, design_digest)
    runner = Runner(out, resume, log, should_stop, manifest or Manifest.read(out))
    for s in stages:
        runner.done[s.name] = runner.run(s, keys[s.name])
    return runner.done


def write_json(path: Path, obj) -> None:
    """Write JSON atomically (floats as numpy gives them, too)."""
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, default=float) + "\n", encoding="utf-8")


def read_json(path: str | os.PathLike) -> Any:
    return json.loads(Path(path).read_text(encoding="utf-8"))
