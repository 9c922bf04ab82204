"""CMA-ES (the ``cma`` package, ask/tell) with bounds, a seed, an append-only history and a
checkpoint after every generation, so that an interrupted run resumes to the same result.

Files in the output folder::

    run.json          what defines the run: the problem (kind, design and settings digests,
                      parameters and bounds, weights), seed, budget, start point, format version
    history.jsonl     one JSON line per evaluation: generation, x, cost, status, reason, wall
    checkpoint.json   after the last full generation: generations, evaluations, wall time, the
                      history's length in bytes, format version
    checkpoint.npz    every full generation's samples (scaled box), costs, and numpy's random
                      state before its samples were drawn
    result.json       the best parameters with units, cost, evaluations, wall time, seed, config,
                      the RK4 step of the rollouts (dt_s), and status: "ok", or "interrupted"
                      with the reason (the best so far)

No pickle: loading a pickle from a shared run folder would run whatever code it holds. A
resume instead *replays* the run: a fresh optimiser with the run's seed is asked for each saved
generation (from the saved random state) and told its saved costs. ``cma`` is deterministic
given its random draws, so this rebuilds its state exactly, and the replayed samples, compared
with the saved ones bit for bit, check that the folder, the seed and the ``cma`` version belong
together. The history is cut back to the checkpoint's length (a generation that did not finish
is evaluated again) and its costs are checked against the checkpoint's.

``cma`` draws its samples from numpy's global random generator (seeded by ``seed``), which is
why its state is saved. The budget is at most ``Budget.evaluations`` rollouts: the last
generation is trimmed to what is left (those samples are evaluated and recorded, not told to
the optimiser, since the run ends there).
"""

from __future__ import annotations

import json
import math
import os
import time
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from aerobat import __version__
from aerobat.io import WriteError, atomic_output, writing
from aerobat.optimize.problems import Problem

FORMAT_VERSION = 1  # of run.json and the checkpoint; a different one is refused on resume
RUN_FILE = "run.json"
HISTORY_FILE = "history.jsonl"
CHECKPOINT_FILE = "checkpoint.json"
CHECKPOINT_ARRAYS = "checkpoint.npz"
RESULT_FILE = "result.json"
LEGACY_CHECKPOINT = "checkpoint.pkl"  # aerobat before format 1: never loaded (a pickle)
#: every file a run writes in its folder (a fresh run with overwrite deletes them)
RUN_FILES = (RUN_FILE, HISTORY_FILE, CHECKPOINT_FILE, CHECKPOINT_ARRAYS, RESULT_FILE)


#: the default rollout budgets of ``aerobat optimize gait`` and ``aerobat optimize pitch``:
#: whole generations of CMA-ES's default population (4 + 3 ln n: 8 for the gait's 5 parameters
#: and the pitch gains' 4), 40 and 30 of them. The one home of these numbers: the CLI's
#: defaults and help, :class:`Budget` and the pipeline's budgets read them
GAIT_ROLLOUTS = 320
PITCH_ROLLOUTS = 240
DEFAULT_ROLLOUTS = {"gait": GAIT_ROLLOUTS, "pitch": PITCH_ROLLOUTS}


@dataclass(frozen=True)
class Budget:
    """How long a run may be."""

    evaluations: int = GAIT_ROLLOUTS  # CMA-ES rollouts at most (the last generation trimmed)
    popsize: int | None = None  # None: cma's default 4 + 3 ln n
    sigma0: float = 0.25  # initial step, as a fraction of each parameter's range
    refine: int = 0  # then at most this many rollouts of a bounded local search (Powell)


class Interrupted(Exception):
    """The run was asked to stop; the checkpoint of the last full generation is on disk."""


class RunFolderError(ValueError):
    """A run folder that cannot be started in or resumed: names the file or field, and the way
    out."""


def _write_json(path: Path, obj: dict) -> None:
    # allow_nan=False: NaN and Infinity are not JSON; a run record never holds them (the
    # inputs are checked finite), and if one slipped through this fails instead of writing it
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _read_json(path: Path) -> dict:
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise RunFolderError(f"{path}: damaged or unreadable ({err}); start afresh") from None
    if not isinstance(obj, dict):
        raise RunFolderError(f"{path}: not a JSON object; start afresh")
    return obj


def read_run(out: str | Path) -> dict:
    """The record (``run.json``) of the run in a folder.

    Raises
    ------
    RunFolderError
        When it is missing, unreadable or not of this format.
    """
    path = Path(out) / RUN_FILE
    if not path.exists():
        raise RunFolderError(f"{path}: no such file; {out} holds no run")
    record = _read_json(path)
    if record.get("format_version") != FORMAT_VERSION:
        raise RunFolderError(
            f"{path}: format version {record.get('format_version')!r}, this aerobat reads "
            f"{FORMAT_VERSION}; start afresh (--force)"
        )
    budget = record.get("budget")
    fields = {"evaluations": int, "refine": int, "sigma0": (int, float)}
    bad = (
        "is missing"
        if budget is None
        else "is not a table"
        if not isinstance(budget, dict)
        else next(
            (
                f"has {k} = {budget.get(k)!r}"
                for k, kind in fields.items()
                if not isinstance(budget.get(k), kind) or isinstance(budget.get(k), bool)
            ),
            None,
        )
    )
    if bad:
        raise RunFolderError(
            f"{path}: damaged: its 'budget' {bad} (a table of evaluations, refine and sigma0 "
            "numbers); start afresh (--force)"
        )
    return record


def run_identity(problem, budget: Budget, seed: int, x0) -> dict:
    """What defines a run (``run.json``): a resume must match it.

    A larger ``budget.evaluations`` may extend a run; every other field must be equal.
    """
    return {
        "format_version": FORMAT_VERSION,
        "problem": problem.definition(),
        "seed": int(seed),
        "budget": asdict(budget),
        "x0": None if x0 is None else [float(v) for v in x0],
    }


#: how a resume mismatch names a field of run.json
_FIELD_NAMES = {
    "kind": "problem",
    "design_sha256": "design (SHA-256 of the validated design)",
    "settings_sha256": "settings (SHA-256 of the resolved settings)",
    "parameters": "parameters",
    "lower": "lower bounds",
    "upper": "upper bounds",
    "weights": "cost weights",
    "cost": "cost (null: the seed's eq. 23 from its one start; robust: with --robust)",
    "starts": "disturbed starts of the robust cost",
    "seed": "seed",
    "popsize": "population size",
    "sigma0": "initial step",
    "refine": "refinement budget",
    "x0": "start point",
}


def _describe(value) -> str:
    text = json.dumps(value, sort_keys=True, ensure_ascii=False)
    return text if len(text) <= 80 else text[:77] + "..."


def _check_identity(out: Path, recorded: dict, now: dict, legacy: dict | None = None) -> list[str]:
    """Refuse a resume whose command line defines another run; return notes (an extension).

    ``legacy`` holds, per field of the problem, the value a run folder written before may
    record for the same run (``Problem.legacy_definition``: the design's legacy digest)."""
    where = out / RUN_FILE
    legacy = legacy or {}
    notes = []
    # both sides' keys: a field one run records and the other does not (the robust cost's
    # "cost" and "starts") is a difference too
    keys = list(now["problem"]) + [
        k for k in recorded.get("problem", {}) if k not in now["problem"]
    ]
    fields = [("problem", k) for k in keys] + [
        (None, "seed"),
        ("budget", "popsize"),
        ("budget", "sigma0"),
        ("budget", "refine"),
        (None, "x0"),
    ]
    for section, key in fields:
        old = recorded.get(section, {}).get(key) if section else recorded.get(key)
        new = now[section].get(key) if section else now[key]
        same = old == new or (section == "problem" and key in legacy and old == legacy[key])
        if not same and not (key == "design" and section == "problem"):
            name = _FIELD_NAMES.get(key, key)
            if key == "design_sha256":
                old = f"{recorded['problem'].get('design')} {str(old)[:12]}…"
                new = f"{now['problem']['design']} {new[:12]}…"
            elif key == "settings_sha256":
                old, new = f"{str(old)[:12]}…", f"{new[:12]}…"
            raise RunFolderError(
                f"--resume: {out} holds another run: its {name} is {_describe(old)}, the "
                f"command line gives {_describe(new)} ({where}); resume with the run's own "
                "design, settings and options, or start afresh with --force"
            )
    old_n = recorded["budget"]["evaluations"]
    new_n = now["budget"]["evaluations"]
    if new_n < old_n:
        raise RunFolderError(
            f"--resume: the run's budget is {old_n} rollouts and --budget {new_n} is smaller; "
            f"resume with --budget {old_n} or more ({where})"
        )
    if new_n > old_n:
        notes.append(f"extending the run's budget from {old_n} to {new_n} rollouts")
    return notes


def check_run_folder(out: str | Path, resume: bool, overwrite: bool) -> None:
    """Before any work: refuse to start afresh in a folder that holds a run unless
    ``overwrite``, and to resume one that holds none.

    Raises
    ------
    RunFolderError
    """
    out = Path(out)
    held = [n for n in (*RUN_FILES, LEGACY_CHECKPOINT) if (out / n).exists()]
    if resume:
        if (out / LEGACY_CHECKPOINT).exists() and not (out / RUN_FILE).exists():
            raise RunFolderError(
                f"--resume: {out / LEGACY_CHECKPOINT} is a checkpoint of an older aerobat, a "
                "pickle, which this version does not load (it could run any code); start "
                "afresh with --force"
            )
        if not (out / RUN_FILE).exists():
            raise RunFolderError(
                f"--resume: no checkpoint in {out} (no {RUN_FILE}); start without --resume"
            )
    elif held and not overwrite:
        raise RunFolderError(
            f"{out} holds a run ({', '.join(held)}); continue it with --resume, or pass --force "
            "to start afresh (its files are then deleted)"
        )


def run_cmaes(
    problem: Problem,
    evaluator,
    out_dir: str | Path,
    budget: Budget | None = None,
    seed: int = 1,
    x0=None,
    resume: bool = False,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], str | None] | None = None,
    overwrite: bool = True,
    log: Callable[[str], None] | None = None,
    finish: Callable[[dict], None] | None = None,
) -> dict:
    """Minimise a problem's cost with CMA-ES in the scaled box [0, 1]^n.

    Parameters
    ----------
    problem
        What to evaluate (:class:`Problem`); its bounds scale the search.
    evaluator
        An object with ``map(problem, xs) -> list[Evaluation]``.
    out_dir
        Where the run's files go (created).
    budget
        Rollouts at most, population, initial step, refinement.
    x0
        Start point in the problem's units (default: the middle of the box).
    resume
        Continue the run in ``out_dir``; the problem, seed, budget (which may grow) and x0
        must be the run's (``run.json``).
    progress
        Called after each generation with a dict: generation, best_cost, evaluations,
        evaluations_per_s.
    should_stop
        Asked after each generation (once its checkpoint is written) and each refinement
        rollout: a reason (e.g. ``"SIGINT"``) stops the run with :class:`Interrupted`, None
        goes on (how Ctrl-C stops a run after saving).
    overwrite
        Start afresh even if ``out_dir`` holds a run (its files are deleted); False refuses.
    log
        Called with notes (a resumed or extended run, a dropped partial history line).
    finish
        Called with the result once the search is done, before ``result.json`` is written with
        status ``"ok"`` (e.g. it writes the best rollout): if it fails to write
        (:class:`aerobat.io.WriteError`) or is interrupted, ``result.json`` says so (status
        ``"failed"`` or ``"interrupted"``) and the error is raised.

    Returns
    -------
    dict
        The result (also written to ``result.json``).

    Raises
    ------
    RunFolderError
        A folder that holds a run (fresh start without ``overwrite``), none (resume), another
        run than the arguments define, or a damaged checkpoint or history.
    Interrupted
        When ``should_stop`` gave a reason; ``result.json`` is written with status
        ``"interrupted"`` and the best so far (as for a KeyboardInterrupt, which is re-raised).
    """
    budget = budget or Budget()
    out = Path(out_dir)
    check_run_folder(out, resume, overwrite)
    identity = run_identity(problem, budget, seed, x0)
    lower = np.asarray(problem.lower, float)
    upper = np.asarray(problem.upper, float)
    span = upper - lower

    def to_x(z):
        return lower + np.clip(np.asarray(z, float), 0.0, 1.0) * span

    say = log or (lambda message: None)
    start = time.perf_counter()
    if resume:
        recorded = read_run(out)
        legacy = getattr(problem, "legacy_definition", dict)()
        for note in _check_identity(out, recorded, identity, legacy):
            say(note)
        state = _load_checkpoint(out, problem, identity, to_x, say)
        say(f"resuming after generation {state.generation} ({state.evaluations} rollouts)")
    else:
        with writing(out):
            for name in (*RUN_FILES, LEGACY_CHECKPOINT):
                (out / name).unlink(missing_ok=True)
            out.mkdir(parents=True, exist_ok=True)
        state = _Run.fresh(_new_es(identity), out)
    _write_json(out / RUN_FILE, {**identity, "aerobat_version": __version__})
    run = _Loop(problem, evaluator, out, budget, state, to_x, start, progress, should_stop)
    try:
        run.cmaes()
        if budget.refine > 0:
            run.refine(budget.refine)
    except (Interrupted, KeyboardInterrupt) as err:
        reason = str(err) or type(err).__name__
        try:
            _write_json(out / RESULT_FILE, run.result(seed, "interrupted", reason))
        except WriteError:
            pass  # a full disk: the checkpoint of the last full generation stays
        raise
    result = run.result(seed, "ok", "")
    if finish is not None:
        # what the result stands for is written first (the best rollout): a result marked ok
        # whose files are not there would be a lie
        try:
            finish(result)
        except (OSError, Interrupted, KeyboardInterrupt) as err:
            status = "failed" if isinstance(err, OSError) else "interrupted"
            try:
                _write_json(out / RESULT_FILE, run.result(seed, status, f"after the run: {err}"))
            except WriteError:
                pass  # the disk is full: the run's checkpoint stays, result.json does not lie
            raise
    _write_json(out / RESULT_FILE, result)
    return result


def _new_es(identity: dict):
    import cma

    budget = identity["budget"]
    n = len(identity["problem"]["lower"])
    lower = np.asarray(identity["problem"]["lower"], float)
    span = np.asarray(identity["problem"]["upper"], float) - lower
    x0 = identity["x0"]
    z0 = 0.5 * np.ones(n) if x0 is None else (np.asarray(x0, float) - lower) / span
    opts = {"bounds": [[0.0] * n, [1.0] * n], "seed": identity["seed"], "verbose": -9}
    if n == 1:
        # cma 4.6 cannot rescale the step of a one-parameter search once it passes its limit
        # (a third of the box: DiagonalDecoding.set_i refuses a scaling of size 1, a
        # ValueError in tell): the pitch gain of a design with one FDC. The box bounds it anyway.
        opts["maxstd_boundrange"] = math.inf
    if budget["popsize"]:
        opts["popsize"] = budget["popsize"]
    return cma.CMAEvolutionStrategy(list(np.clip(z0, 0, 1)), budget["sigma0"], opts)


@dataclass
class _Run:
    """The optimiser and what the checkpoint holds, as lists that grow by one per generation."""

    es: object
    z: list  # (λ, n) samples of each full generation, scaled box
    cost: list  # (λ,) their costs
    rng: list  # numpy's legacy random state before each full generation's samples
    generation: int
    evaluations: int
    wall_s: float
    history_bytes: int

    @classmethod
    def fresh(cls, es, out: Path) -> _Run:
        with writing(out / HISTORY_FILE):
            (out / HISTORY_FILE).touch()
        return cls(es, [], [], [], 0, 0, 0.0, 0)


def _rng_arrays(states: list) -> dict[str, np.ndarray]:
    return {
        "rng_keys": np.array([s[1] for s in states], dtype=np.uint32).reshape(-1, 624),
        "rng_pos": np.array([s[2] for s in states], dtype=np.int64),
        "rng_has_gauss": np.array([s[3] for s in states], dtype=np.int64),
        "rng_cached_gaussian": np.array([s[4] for s in states], dtype=float),
    }


def _rng_state(arrays, g: int) -> tuple:
    return (
        "MT19937",
        arrays["rng_keys"][g],
        int(arrays["rng_pos"][g]),
        int(arrays["rng_has_gauss"][g]),
        float(arrays["rng_cached_gaussian"][g]),
    )


def _save_checkpoint(out: Path, s: _Run) -> None:
    """The arrays first, then the JSON that commits them: a crash in between leaves the old
    JSON, whose generation count the (longer) arrays still cover."""
    with atomic_output(out / CHECKPOINT_ARRAYS) as tmp, open(tmp, "wb") as fh:
        rng = [*s.rng, np.random.get_state()]  # noqa: NPY002 (and the state before the next)
        np.savez(fh, z=np.array(s.z), cost=np.array(s.cost), **_rng_arrays(rng))
    _write_json(
        out / CHECKPOINT_FILE,
        {
            "format_version": FORMAT_VERSION,
            "generations": s.generation,
            "evaluations": s.evaluations,
            "wall_s": s.wall_s,
            "history_bytes": s.history_bytes,
        },
    )


def _load_checkpoint(out: Path, problem, identity: dict, to_x, say) -> _Run:
    """Rebuild the optimiser by replaying the saved generations; check history and arrays."""
    es = _new_es(identity)
    path = out / CHECKPOINT_FILE
    if not path.exists():
        if (out / CHECKPOINT_ARRAYS).exists():
            # the arrays are written first and the JSON commits them; arrays without it mean
            # the JSON was deleted (or the run killed between the two writes of its first
            # generation): restarting from generation 0 would drop the run in silence
            raise RunFolderError(
                f"--resume: {out / CHECKPOINT_ARRAYS} is there but {path}, which commits it, is "
                "missing: the folder was changed (or the run was killed while saving its first "
                "generation); start afresh (--force)"
            )
        # stopped before its first generation finished: start from it
        with writing(out / HISTORY_FILE):
            (out / HISTORY_FILE).write_bytes(b"")
        return _Run.fresh(es, out)
    meta = _read_json(path)
    if meta.get("format_version") != FORMAT_VERSION:
        raise RunFolderError(
            f"{path}: format version {meta.get('format_version')!r}, this aerobat reads "
            f"{FORMAT_VERSION}; start afresh (--force)"
        )
    try:
        n_gen, n_evals = int(meta["generations"]), int(meta["evaluations"])
        wall_s, n_bytes = float(meta["wall_s"]), int(meta["history_bytes"])
    except (KeyError, TypeError, ValueError) as err:
        raise RunFolderError(
            f"{path}: damaged checkpoint (missing or bad {err}); start afresh (--force)"
        ) from None
    arrays_path = out / CHECKPOINT_ARRAYS
    try:
        if not zipfile.is_zipfile(arrays_path):  # np.load would take it for a pickle
            raise ValueError("not a .npz (zip) file")
        with np.load(arrays_path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in ("z", "cost", *_rng_arrays([]))}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as err:
        raise RunFolderError(
            f"{arrays_path}: damaged checkpoint ({err}); start afresh (--force)"
        ) from None
    if arrays["z"].shape[0] < n_gen or arrays["rng_keys"].shape[0] < n_gen + 1:
        raise RunFolderError(
            f"{arrays_path}: holds {arrays['z'].shape[0]} generations, {path} records {n_gen}; "
            "the folder was changed: start afresh (--force)"
        )
    s = _Run(es, [], [], [], 0, 0, wall_s, n_bytes)
    for g in range(n_gen):
        np.random.set_state(_rng_state(arrays, g))  # noqa: NPY002 (cma's global generator)
        zs = np.asarray(es.ask())
        if not np.array_equal(zs, arrays["z"][g]):
            raise RunFolderError(
                f"{arrays_path}: generation {g} does not replay (max |Δz| = "
                f"{np.max(np.abs(zs - arrays['z'][g])):.3g}): the checkpoint was written by "
                "another seed or cma version, or changed; start afresh (--force)"
            )
        es.tell(list(zs), [float(c) for c in arrays["cost"][g]])
        s.z.append(zs)
        s.cost.append(arrays["cost"][g])
        s.rng.append(_rng_state(arrays, g))
        s.generation, s.evaluations = g + 1, s.evaluations + len(zs)
    np.random.set_state(_rng_state(arrays, n_gen))  # noqa: NPY002
    if s.evaluations != n_evals:
        raise RunFolderError(
            f"{path}: records {n_evals} evaluations, its arrays {s.evaluations}; start afresh"
        )
    costs = np.concatenate([[], *s.cost])
    _cut_history(out / HISTORY_FILE, n_bytes, costs, problem, s, to_x, say)
    return s


def _cut_history(path: Path, n_bytes: int, costs, problem, s: _Run, to_x, say) -> None:
    """Cut the history back to the checkpoint (dropping an unfinished generation and a partial
    last line) and check it against the checkpoint's costs and samples."""
    data = path.read_bytes() if path.exists() else b""
    if len(data) < n_bytes:
        raise RunFolderError(
            f"{path}: {len(data)} bytes, shorter than the {n_bytes} the checkpoint records; the "
            "history was cut or replaced: start afresh (--force)"
        )
    kept = data[:n_bytes]
    if kept and not kept.endswith(b"\n"):
        raise RunFolderError(f"{path}: cut mid-line at byte {n_bytes}; start afresh (--force)")
    try:
        rows = [json.loads(line) for line in kept.decode("utf-8").splitlines()]
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise RunFolderError(f"{path}: damaged line ({err}); start afresh (--force)") from None
    xs = [tuple(to_x(z)) for z in np.concatenate([np.empty((0, len(problem.lower))), *s.z])]
    same = len(rows) == len(costs) and all(
        r.get("cost") == c and tuple(r.get("x", ())) == x
        for r, c, x in zip(rows, costs.tolist(), xs, strict=True)
    )
    if not same:
        raise RunFolderError(
            f"{path}: its {len(rows)} lines do not match the checkpoint's {len(costs)} "
            "evaluations; the history was changed: start afresh (--force)"
        )
    if len(data) > n_bytes:
        dropped = data[n_bytes:].decode("utf-8", "replace").split("\n")
        partial = ", the last one partial" if dropped[-1] else ""
        n_lines = len(dropped) - (0 if partial else 1)
        say(
            f"{path}: dropped {n_lines} lines after the last full generation (they are "
            f"evaluated again){partial}"
        )
        with open(path, "r+b") as fh:
            fh.truncate(n_bytes)
            os.fsync(fh.fileno())


class _Loop:
    """The generations and the refinement of one run, and its result."""

    def __init__(self, problem, evaluator, out, budget, state, to_x, start, progress, stop):
        self.problem, self.evaluator, self.out, self.budget = problem, evaluator, out, budget
        self.s, self.to_x, self.start = state, to_x, start
        self.progress, self.should_stop = progress, stop
        self.history = out / HISTORY_FILE
        self.generations = state.generation  # full and trimmed
        self.evaluations = state.evaluations  # CMA-ES and refinement
        self.best_z, self.best_cost = None, np.inf
        for zs, costs in zip(state.z, state.cost, strict=True):
            self._keep_best(zs, costs)

    def _keep_best(self, zs, costs) -> None:
        k = int(np.argmin(costs)) if len(costs) else 0
        if len(costs) and costs[k] < self.best_cost:
            self.best_z, self.best_cost = np.asarray(zs[k], float), float(costs[k])

    def _record(self, evals, **extra) -> None:
        with writing(self.history, kept=True), self.history.open("a", encoding="utf-8") as f:
            for e in evals:
                row = {"generation": self.generations, **extra, **asdict(e)}
                f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
            self.s.history_bytes = f.tell()
        self.evaluations += len(evals)

    def _stop_if_asked(self, where: str) -> None:
        reason = self.should_stop() if self.should_stop is not None else None
        if reason:
            raise Interrupted(f"{reason} {where}")

    def wall_s(self) -> float:
        return self.s.wall_s + time.perf_counter() - self.start

    def cmaes(self) -> None:
        es, s = self.s.es, self.s
        while not es.stop() and self.evaluations < self.budget.evaluations:
            left = self.budget.evaluations - self.evaluations
            rng_before = np.random.get_state()  # noqa: NPY002 (cma's global generator)
            zs = np.asarray(es.ask())
            t_gen = time.perf_counter()
            trimmed = left < len(zs)
            zs_run = zs[:left] if trimmed else zs
            evals = self.evaluator.map(self.problem, [tuple(self.to_x(z)) for z in zs_run])
            costs = np.array([e.cost for e in evals], float)
            self._record(evals)
            self._keep_best(zs_run, costs)
            self.generations += 1
            if trimmed:  # the budget ends inside this generation: nothing to tell or resume
                break
            es.tell(list(zs), costs.tolist())
            s.z.append(zs)
            s.cost.append(costs)
            s.rng.append(rng_before)
            s.generation += 1
            s.evaluations += len(zs)
            s.wall_s, self.start = self.wall_s(), time.perf_counter()
            _save_checkpoint(self.out, s)
            if self.progress is not None:
                self.progress(
                    {
                        "generation": s.generation,
                        "best_cost": self.best_cost,
                        "evaluations": self.evaluations,
                        "evaluations_per_s": len(evals) / max(time.perf_counter() - t_gen, 1e-9),
                    }
                )
            self._stop_if_asked(f"after generation {s.generation} ({self.evaluations} rollouts)")

    def refine(self, n: int) -> None:
        """A bounded Powell search in the scaled box from the best so far, at most n rollouts,
        each recorded in the history (generation number: the one after CMA-ES)."""
        from scipy.optimize import minimize

        count = 0

        class Spent(Exception):
            pass

        def f(z):
            nonlocal count
            if count >= n:  # Powell may ask past maxfev within a line search
                raise Spent
            self._stop_if_asked(f"during the refinement ({self.evaluations} rollouts)")
            count += 1
            (e,) = self.evaluator.map(self.problem, [tuple(self.to_x(z))])
            self._record([e], refine=True)
            self._keep_best([z], [e.cost])
            return e.cost

        options = {"maxfev": n, "xtol": 1e-4, "ftol": 1e-8}
        bounds = [(0.0, 1.0)] * len(self.best_z)
        try:
            minimize(f, self.best_z, method="Powell", bounds=bounds, options=options)
        except Spent:
            pass

    def result(self, seed: int, status: str, reason: str) -> dict:
        p = self.problem
        best = None if self.best_z is None else self.to_x(self.best_z)
        return {
            "status": status,
            "reason": reason,
            "kind": p.kind,
            "design": p.design,
            "parameters": None
            if best is None
            else dict(zip(p.names, (float(v) for v in best), strict=True)),
            "units": "mm and deg" if p.kind == "gait" else "mm of FDC per deg of pitch",
            "cost": None if best is None else self.best_cost,
            "evaluations": self.evaluations,
            "generations": self.generations,
            "wall_time_s": self.wall_s(),
            "seed": seed,
            "config": p.base,
            "weights": asdict(p.weights),
            "dt_s": getattr(p, "dt_s", None),
        }
