"""The MIMIC pipeline for any design, as a graph of stages (``aerobat pipeline``, and
``aerobat reproduce``: the seed's run of ``mimic``).

    [reference gait, open loop 4 s → trims at the reference gait]    where the design has a
                                                                      [reference] table
    gait optimisation (seed eq. 21) → 4-s open-loop flight → its Floquet multipliers and drift
    → pitch-gain optimisation (eq. 23) and K_c synthesis on the linearised wingbeat map
    → 4-s and 10-s closed-loop flights with each K_c and their multipliers
    → every gain (open loop, eq. 23's K_c, the robust cost's K_c, the synthesis's) flown from
      disturbed starts (±10° of pitch, a pitch-rate kick: :mod:`aerobat.disturbance`)
    → the attitude law (issue 21: per-wing FDC references from roll, pitch and the body rates)
      synthesised and flown in a crosswind and a gust, open loop against it (full run only)
    → the trim curves → figures (seed Figs. 2C, 2D, 4, 5; trim; multipliers)
    → ``summary.json`` and ``report.md`` (:mod:`aerobat.report`)

The stages are data (:func:`pipeline_stages`, :mod:`aerobat.stages`): each has a content key
(design digest, settings, budgets, seed, the keys of the stages it reads), stored beside its
result; ``resume=True`` reuses a stage whose key matches and computes it otherwise (so a
``--quick`` folder resumed as a full run recomputes every stage that depends on the gait), and
an interrupted optimisation continues from its checkpoint when that belongs to the same key.
The folder's manifest lists the files made; ``force=True`` removes exactly those, after every
input is validated. What the flights show is measured (:mod:`aerobat.metrics`) and reported,
never asserted into the model.

A paper's numbers are data of the design they describe (DESIGN.md §2): the stages that fly the
reference gait, and the report's reference column, exist only for a design with a reference
(:class:`aerobat.design.schema.Reference`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from aerobat.design import Design, load_design
from aerobat.design import digest as design_digest
from aerobat.design.settings import Settings
from aerobat.disturbance import DISTURBANCES, T_END_S
from aerobat.flight import Trajectory, simulate
from aerobat.io import OutputPathError, atomic_output, check_output_folder
from aerobat.metrics import (
    CRITERIA,
    drift_per_wingbeat,
    flight_metrics,
    relative_wind_m_s,
)
from aerobat.optimize import Budget, gait_problem, make_evaluator, pitch_problem, run_cmaes
from aerobat.optimize.cmaes import GAIT_ROLLOUTS, PITCH_ROLLOUTS, RUN_FILES, Interrupted
from aerobat.optimize.problems import Weights
from aerobat.sim import check_revolves, free_fdcs, held_fdcs, resolve_step
from aerobat.stages import (
    MANIFEST,
    Inputs,
    Manifest,
    PipelineInterrupted,
    Stage,
    StageRun,
    clear_manifest,
    digest,
    planned_files,
    run_stages,
    through_link,
    write_json,
)
from aerobat.summary import failed, ok, outcome_of, skipped, unlisted_keys

__all__ = [
    "QUICK",
    "QUICK_SEARCH_ROLLOUTS",
    "Budgets",
    "PipelineInputError",
    "PipelineInterrupted",
    "pipeline_stages",
    "prepare_folder",
    "quick_budgets",
    "run_pipeline",
]


class PipelineInputError(ValueError):
    """Inputs the pipeline cannot run with (budgets, a folder's state); names the value and
    the way out."""


@dataclass(frozen=True)
class Budgets:
    """Rollouts of each optimisation and the rollout lengths they cost (the rollout budgets'
    defaults are the optimisers' own, :data:`aerobat.optimize.cmaes.GAIT_ROLLOUTS` and
    :data:`~aerobat.optimize.cmaes.PITCH_ROLLOUTS`)."""

    # 0: no search; the design's reference gait (its l_ref and θ_y), or, for a design without
    # a reference, its nominal FDCs at the settings' initial pitch
    gait: int = GAIT_ROLLOUTS
    pitch: int = PITCH_ROLLOUTS
    # the seed optimises over 1 s (§IV-A); on the calibrated robot the 1-s optimum (θ_y ≈ 0,
    # barely moving yet) tumbles after 2 s, so the gait is scored over the 4 s it must fly
    gait_t_end_s: float = 4.0
    # eq. 21's weights for the gait: Π·Π weighted 10× the scale match (w1 = 1e5, not 1e4) so
    # that a slow pitch/speed oscillation costs what a steady descent does; with 1e4 the optimum
    # is a near-hover whose forward speed swings 0.3 m/s over 3 s (not periodic over 4 s)
    gait_weights: Weights = field(default_factory=lambda: Weights(w1=1.0e5))
    pitch_t_end_s: float = 3.0  # long enough to see the transient settle (seed: ≈ 2 s)
    trim_fdc_bounds: bool = True  # also trim with each FDC at its bounds (2 n_f more trims)
    trim_curves: bool = True  # the moment-against-pitch figure with each FDC at its bounds
    settle_beats: int = 20  # wingbeats before the Floquet analysis's Newton shooting
    # the K_c synthesis's re-linearisations with the gain in the loop (synthesize_kc's refine;
    # its default, 3): each one more closed-loop orbit and lifted linearisation
    synthesis_refine: int = 3
    # the robust cost's pitch-gain search (eq. 23 averaged over the seed's start and the
    # disturbed starts, ``optimize pitch --robust``): its gain evaluations, each 1 + len(
    # DISTURBANCES) rollouts of pitch_t_end_s; 0: no robust search
    robust_pitch: int = PITCH_ROLLOUTS
    # every gain's flights from the disturbed starts (aerobat.disturbance): their length and
    # which starts (names of DISTURBANCES); the error is read from FROM_S (3 s) on
    disturbance_t_end_s: float = T_END_S
    disturbance_starts: tuple[str, ...] = tuple(DISTURBANCES)
    # |K_c| bound of the pitch-gain search: the trimmed robot's FDC authority needs ≈ 2 mm/deg
    # (the seed's own K_c stays below 0.5 and leaves the calibrated robot ≈ 30° off θ_y,ref)
    kc_bound_mm_per_deg: float = 3.0
    # the attitude law (docs/attitude.md, issue 21): its synthesis on the full wingbeat map
    # (≈ 2 min) and the crosswind flights open loop against it, each with and without the
    # gust, of this length; False: the stage is skipped with that reason (the quick run)
    attitude: bool = True
    attitude_t_end_s: float = 10.0
    # start both searches from the design's reference (l_ref, θ_y; K_c where it has one)
    # instead of the middle of their boxes: what a short run needs to end anywhere useful
    start_at_seed: bool = False

    def check(self) -> None:
        """Raise :class:`PipelineInputError` naming a budget that cannot run."""
        if self.gait < 0 or self.pitch < 1:
            raise PipelineInputError(
                f"budgets: gait = {self.gait}, pitch = {self.pitch} rollouts: the gait search "
                "needs 0 (none) or more, the pitch-gain search at least 1"
            )
        if min(self.gait_t_end_s, self.pitch_t_end_s, self.kc_bound_mm_per_deg) <= 0:
            raise PipelineInputError("budgets: rollout lengths and the K_c bound must be positive")
        if self.settle_beats < 1:
            raise PipelineInputError(f"budgets: settle_beats = {self.settle_beats}: at least 1")
        if self.synthesis_refine < 0:
            raise PipelineInputError(
                f"budgets: synthesis_refine = {self.synthesis_refine}: 0 (none) or more"
            )
        if self.robust_pitch < 0 or not self.disturbance_t_end_s > 0:
            raise PipelineInputError(
                f"budgets: robust_pitch = {self.robust_pitch} rollouts, disturbance_t_end_s = "
                f"{self.disturbance_t_end_s} s: the robust search needs 0 (none) or more, the "
                "disturbed flights a positive length"
            )
        if not self.attitude_t_end_s > 0:
            raise PipelineInputError(
                f"budgets: attitude_t_end_s = {self.attitude_t_end_s} s: the attitude flights "
                "need a positive length"
            )
        unknown = [n for n in self.disturbance_starts if n not in DISTURBANCES]
        if unknown or not self.disturbance_starts:
            raise PipelineInputError(
                f"budgets: disturbance_starts {list(self.disturbance_starts)}: give one or more "
                f"of {list(DISTURBANCES)}"
            )


#: a smoke run of every stage in about a minute: no gait search (the reference gait and θ_y),
#: 8 pitch-gain rollouts of 2 s (one CMA-ES generation for 4 FDCs; the seed's transient
#: settles in about 2 s) started at the reference's K_c, 2 gains of the robust cost (8
#: rollouts), the synthesis re-linearised once with its gain in the loop; the disturbed flights
#: from two starts (+10°, the kick), 3.5 s (the error from 3 s: the last five wingbeats). The
#: reference gait's flight and trims are the full run's (a quick folder resumed as a full run
#: reuses them)
QUICK = Budgets(
    gait=0,
    pitch=8,
    gait_t_end_s=0.5,
    pitch_t_end_s=2.0,
    trim_fdc_bounds=False,
    trim_curves=False,
    settle_beats=5,
    synthesis_refine=0,
    robust_pitch=2,
    disturbance_t_end_s=3.5,
    disturbance_starts=("pitch +10°", "pitch-rate kick +3 rad/s"),
    start_at_seed=True,
    attitude=False,
)
#: a design without a reference has no published gait to fly: its quick run searches one
#: short generation (this many rollouts of QUICK.gait_t_end_s) from the middle of the box, so
#: that every stage, the gait search's included, runs on it
QUICK_SEARCH_ROLLOUTS = 8
#: the open-loop flight and the two closed-loop flights, s
OPEN_LOOP_S = 4.0
CLOSED_LOOP_S = (4.0, 10.0)
#: the figures the pipeline draws
FIGURES = (
    "fig2c_wingbeat.png",
    "fig2d_sensitivity.png",
    "fig4_open_loop.png",
    "fig5_closed_loop.png",
    "fig5_closed_loop_synthesis.png",
    "fig_trim.png",
    "fig_multipliers.png",
)
#: the attitude stage's files: the gain, its figure, each flight of
#: :func:`aerobat.attitude.attitude_flights` (name -> file)
ATTITUDE_GAIN = "attitude_gain.json"
ATTITUDE_FIGURE = "fig_attitude.png"
ATTITUDE_FLIGHTS = {
    "open loop": "attitude_open_loop.h5",
    "attitude law": "attitude_law.h5",
    "open loop, gust": "attitude_open_loop_gust.h5",
    "attitude law, gust": "attitude_law_gust.h5",
}
#: the shape of every stage's result, part of every stage's key: 2, each result carries its
#: ``outcome`` (:func:`aerobat.summary.outcome_of`). A folder of shape 1 (before: ``{"error":
#: why}``, ``{"status": "not run", "error": why}``) is recomputed on resume, never misread
RESULTS_FORMAT = 2
#: the files written after the stages, from their results
SUMMARY_FILES = ("summary.json", "report.md")
#: the two sources of K_c: (label, tag of the stage names, the stage that gives it)
GAINS = (("CMA-ES", "cmaes", "pitch"), ("synthesis", "synth", "synthesis"))
#: every gain flown from the disturbed starts: (label, tag, the stage that gives it; None: the
#: open loop, K_c = 0 — what the gains are measured against)
DISTURBED = (
    ("open loop", "open", None),
    ("K_c by CMA-ES, the seed's cost", "cmaes", "pitch"),
    ("K_c by CMA-ES, the robust cost", "robust", "pitch_robust"),
    ("K_c by synthesis", "synth", "synthesis"),
)


def quick_budgets(design: Design) -> Budgets:
    """The ``--quick`` budgets of a design: :data:`QUICK` (the reference gait, no search) for a
    design with a reference; without one, a search of :data:`QUICK_SEARCH_ROLLOUTS` rollouts."""
    return QUICK if design.reference is not None else replace(QUICK, gait=QUICK_SEARCH_ROLLOUTS)


# ---------------------------------------------------------------------------------------------
# What the stages share


@dataclass
class _Run:
    """The inputs every stage sees (not part of any key but through ``depends``)."""

    design: str  # as given (a shipped name or a path): what worker processes load
    d: Design
    base: Settings
    budgets: Budgets
    seed: int
    workers: int | None
    ray: str | None
    evaluator: object = None

    def pool(self):
        if self.evaluator is None:
            self.evaluator = make_evaluator(self.workers, self.ray)
        return self.evaluator

    def close(self) -> None:
        if self.evaluator is not None:
            self.evaluator.close()
            self.evaluator = None


def _gait_settings(run: _Run, gait: dict) -> tuple[Settings, float]:
    """The open-loop settings of a gait result and its initial pitch θ_y (deg)."""
    params = dict(gait["parameters"])
    pitch0 = params.pop("pitch_deg")
    settings = run.base.open_loop(params).with_overrides(sim={"pitch_deg": pitch0})
    return settings, pitch0


def _pitch_base(run: _Run, gait: dict) -> Settings:
    """The gait's settings with θ_y,ref = its initial pitch (what K_c holds)."""
    settings, pitch0 = _gait_settings(run, gait)
    return settings.with_overrides(control={"pitch_ref_deg": pitch0})


def _reference_gait(run: _Run) -> dict:
    """The gait stage's result without a search: the reference's l_ref and θ_y, or without one
    the nominal FDCs at the settings' initial pitch."""
    ref = run.d.reference
    if ref is not None:
        fdc = {n: ref.fdc_ref_mm[n] for n in run.d.fdcs}
        pitch, source = ref.pitch_deg, f"the design's reference: {ref.source_of('fdc_ref_mm')}"
    else:
        fdc = {n: f.nominal_mm for n, f in run.d.fdcs.items()}
        pitch, source = run.base.sim.pitch_deg, "the design's nominal FDCs (no reference)"
    return ok(
        {
            "status": "ok",
            "parameters": {**fdc, "pitch_deg": pitch},
            "cost": None,
            "evaluations": 0,
            "wall_time_s": 0.0,
            "source": f"{source} (no search)",
        }
    )


def _optimise(inp: Inputs, run: _Run, problem, folder: str, budget: int, x0) -> dict:
    """CMA-ES into ``folder``. Its ``stage.json`` names the stage key the run belongs to: a
    resume continues an interrupted run (or takes a finished one) of the same key, and starts
    afresh otherwise."""
    where = inp.out / folder
    marker = where / "stage.json"
    same = False
    if inp.resume and marker.is_file():
        try:
            same = json.loads(marker.read_text(encoding="utf-8")).get("key") == inp.key
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            same = False
    if same and (where / "result.json").is_file():
        done = json.loads((where / "result.json").read_text(encoding="utf-8"))
        if done.get("status", "ok") == "ok":
            return done
    inp.check_stop()
    write_json(marker, {"stage": inp.stage.name, "key": inp.key})
    try:
        return run_cmaes(
            problem,
            run.pool(),
            where,
            Budget(evaluations=budget),
            seed=run.seed,
            x0=x0,
            resume=same and (where / "run.json").is_file(),
            should_stop=inp.stop,
            overwrite=True,
            log=inp.log,
        )
    except Interrupted as err:
        raise PipelineInterrupted(str(err) or "interrupted") from None


def _fly(inp: Inputs, run: _Run, file: str, settings: Settings, pitch_ref_deg=None) -> dict:
    """A flight into ``file`` (HDF5); its result: the flight's metrics, ok or failed with the
    flight's reason (a rod stretched, a tumble: the metrics up to then are kept)."""
    traj = simulate(run.d, settings, should_stop=inp.stop)
    if traj.status == "interrupted":
        raise PipelineInterrupted(traj.reason)
    traj.save(inp.path(file), overwrite=True)
    metrics = flight_metrics(traj, pitch_ref_deg)
    return ok(metrics) if traj.ok else failed(traj.reason or "the flight failed", metrics)


def _stability_json(run: _Run, settings: Settings) -> dict:
    """The longitudinal stability result as JSON, ok; failed with the reason when the wingbeat
    map fails near the orbit (a tumbling flight has no periodic orbit to linearise about)."""
    from aerobat.outcome import AnswerIsNo
    from aerobat.stability import stability

    try:
        result = stability(run.d, settings, symmetric=True, settle_beats=run.budgets.settle_beats)
    except AnswerIsNo as err:
        return failed(str(err))
    return ok(result.to_json())


def _synthesis_json(run: _Run, settings: Settings) -> dict:
    """K_c synthesis as JSON, ok; failed with the reason when the linearised map has no orbit
    or no LQR solution."""
    from aerobat.outcome import AnswerIsNo
    from aerobat.pitchlaw import synthesize_kc

    try:
        b = run.budgets
        result = synthesize_kc(
            run.d, settings, settle_beats=b.settle_beats, refine=b.synthesis_refine
        )
    except (AnswerIsNo, np.linalg.LinAlgError, ValueError) as err:
        return failed(f"{type(err).__name__}: {err}")
    return ok(result.to_json())


def _closed_loop_refusal(run: _Run, settings: Settings) -> str | None:
    """Why the design cannot fly the pitch stabiliser, or None: the kernel's own rule
    (:func:`aerobat.sim.pack_model`), asked once before a search whose every rollout it would
    refuse (a design with no free FDC: every FDC shapes the massed humerus or radius,
    :func:`aerobat.sim.pitch_inputs`; ks7's L3b and L3c are held, L5a and L5b act)."""
    from aerobat.design import DesignError
    from aerobat.sim import pack_model

    closed = settings.pitch_law((0.0,) * len(run.d.fdcs), settings.control.pitch_ref_deg)
    try:
        pack_model(run.d, closed)
    except DesignError as err:
        return str(err)
    return None


def _gain(d: Design, result: dict, source: str) -> tuple[float, ...] | None:
    """K_c (mm/deg, one per FDC of ``d``, in order) from a pitch-gain search or a synthesis
    result; a held FDC (:func:`aerobat.sim.held_fdcs`), which the search does not move, has 0.
    None when the stage that gives it did not end ok (or found no parameters)."""
    if not outcome_of(result).is_ok:
        return None
    if source in ("pitch", "pitch_robust"):
        params = result.get("parameters")
        return tuple(params.get(f"kc_{n}", 0.0) for n in d.fdcs) if params else None
    return tuple(result["kc_mm_per_deg"].values())


def _loop_pitch_ref(result: dict, source: str, pitch0: float) -> float:
    """θ_y,ref (deg) a gain is flown at: the gait's initial pitch for the searched K_c (what
    eq. 23 scores it against), the synthesis's own for its K_c (its closed-loop orbit's
    wingbeat-mean pitch, with the FDC references it reports: :func:`_loop_settings`)."""
    if source == "synthesis" and outcome_of(result).is_ok:
        return float(result["pitch_ref_deg"])
    return pitch0


def _loop_settings(base: Settings, kc, result: dict, source: str, pitch0: float) -> Settings:
    """The pitch law of ``source``'s K_c on ``base``: a synthesised gain with the FDC
    references it was trimmed to (:func:`aerobat.pitchlaw.synthesize_kc`), a searched one on
    the gait's."""
    if source == "synthesis" and outcome_of(result).is_ok and result.get("fdc_ref_mm"):
        base = base.open_loop(result["fdc_ref_mm"])
    return base.pitch_law(kc, _loop_pitch_ref(result, source, pitch0))


# ---------------------------------------------------------------------------------------------
# The stages


def pipeline_stages(run: _Run) -> list[Stage]:
    """The pipeline's stages, in order (each after the stages it reads).

    With a reference: ``reference_gait_open_loop_4s``, ``trim_reference_gait`` and (with the
    reference's mean velocity) ``trim_reference_gait_reference_wind`` first; then for every
    design ``gait``, ``open_loop_4s``, ``stability_open``, ``drift``, ``pitch``,
    ``pitch_robust``, ``synthesis``, ``closed_loop_{cmaes,synth}_{4,10}s``,
    ``stability_closed_{cmaes,synth}``, ``disturbance_{open,cmaes,robust,synth}``,
    ``attitude``, ``trim_curves``, ``figures``.
    """
    d, b, ref = run.d, run.budgets, run.d.reference
    settings_sha = digest(run.base.model_dump(mode="json"))

    def depends(*fields: str, seed: bool = False) -> dict:
        out = {"settings_sha256": settings_sha, "results_format": RESULTS_FORMAT}
        out.update({f: _budget(b, f) for f in fields})
        if seed:
            out["seed"] = run.seed
        return out

    stages: list[Stage] = []
    if ref is not None:
        ref_gait = {n: ref.fdc_ref_mm[n] for n in d.fdcs}
        ref_flight = "reference_gait_open_loop_4s"

        def ref_open_loop(inp):
            settings = run.base.open_loop(ref_gait).with_overrides(
                sim={"t_end_s": OPEN_LOOP_S, "pitch_deg": ref.pitch_deg}
            )
            return _fly(inp, run, f"{ref_flight}.h5", settings)

        def trim_own_wind(inp):
            from aerobat.trim import trim

            wind = relative_wind_m_s(
                run.base.aero.wind_m_s, inp.result(ref_flight)["mean_velocity_last_10_beats_m_s"]
            )
            result = trim(d, run.base, wind_m_s=wind, fdc_mm=ref_gait, fdc_bounds=b.trim_fdc_bounds)
            return ok(result.to_json())

        stages += [
            Stage(
                ref_flight,
                (),
                ref_open_loop,
                depends(),
                (f"{ref_flight}.h5",),
                "the reference gait, open loop (4 s)",
            ),
            Stage(
                "trim_reference_gait",
                (ref_flight,),
                trim_own_wind,
                depends("trim_fdc_bounds"),
                label="trim (reference gait, its flight's wind)",
            ),
        ]
        if ref.mean_velocity_m_s is not None:

            def trim_ref_wind(inp):
                from aerobat.trim import trim

                wind = relative_wind_m_s(run.base.aero.wind_m_s, ref.mean_velocity_m_s)
                result = trim(d, run.base, wind_m_s=wind, fdc_mm=ref_gait, fdc_bounds=False)
                return ok(result.to_json())

            stages.append(
                Stage(
                    "trim_reference_gait_reference_wind",
                    (),
                    trim_ref_wind,
                    depends(),
                    label="trim (reference gait, the reference's wind)",
                )
            )

    def gait(inp):
        if b.gait == 0:
            return _reference_gait(run)
        gait_base = run.base.open_loop().with_overrides(sim={"t_end_s": b.gait_t_end_s})
        x0 = None
        if b.start_at_seed and ref is not None:
            x0 = [*(ref.fdc_ref_mm[n] for n in d.fdcs), ref.pitch_deg]
        problem = gait_problem(run.design, gait_base, b.gait_weights)
        return ok(_optimise(inp, run, problem, "gait", b.gait, x0))

    def open_loop(inp):
        settings, _ = _gait_settings(run, inp.result("gait"))
        return _fly(
            inp, run, "open_loop_4s.h5", settings.with_overrides(sim={"t_end_s": OPEN_LOOP_S})
        )

    def stability_open(inp):
        return _stability_json(run, _gait_settings(run, inp.result("gait"))[0])

    def drift(inp):
        stab = inp.result("stability_open")
        if not outcome_of(stab).is_ok:
            return skipped("no periodic orbit to measure the drift from (stability, open loop)")
        (path,) = inp.files("open_loop_4s", ".h5")
        return ok(drift_per_wingbeat(Trajectory.load(path), stab["orbit"]["pitch_deg"]))

    def pitch_search(inp, robust: bool):
        base = _pitch_base(run, inp.result("gait"))
        refused = _closed_loop_refusal(run, base)
        if refused:
            return skipped(refused)
        if robust and b.robust_pitch == 0:
            return skipped("no robust search (budget robust_pitch = 0)")
        problem = pitch_problem(
            run.design,
            base.with_overrides(sim={"t_end_s": b.pitch_t_end_s}),
            kc_bound_mm_per_deg=b.kc_bound_mm_per_deg,
            robust=robust,
        )
        x0 = None
        if b.start_at_seed and ref is not None and ref.kc_mm_per_deg is not None:
            x0 = [ref.kc_mm_per_deg[n] for n in free_fdcs(d)]
        folder, budget = ("pitch_robust", b.robust_pitch) if robust else ("pitch", b.pitch)
        done = _optimise(inp, run, problem, folder, budget, x0)
        return ok({**done, "cost_name": problem.cost_name})

    def synthesis(inp):
        settings = _gait_settings(run, inp.result("gait"))[0]
        refused = _closed_loop_refusal(run, settings)
        return skipped(refused) if refused else _synthesis_json(run, settings)

    gait_files = () if b.gait == 0 else tuple(f"gait/{f}" for f in (*RUN_FILES, "stage.json"))
    stages += [
        Stage(
            "gait",
            (),
            gait,
            depends("gait", "gait_t_end_s", "gait_weights", "start_at_seed", seed=b.gait > 0),
            gait_files,
            "gait optimisation",
        ),
        Stage(
            "open_loop_4s",
            ("gait",),
            open_loop,
            depends(),
            ("open_loop_4s.h5",),
            "open-loop flight (4 s)",
        ),
        Stage(
            "stability_open",
            ("gait",),
            stability_open,
            depends("settle_beats"),
            label="stability (open loop)",
        ),
        Stage(
            "drift",
            ("open_loop_4s", "stability_open"),
            drift,
            depends(),
            label="drift per wingbeat (open loop)",
        ),
        Stage(
            "pitch",
            ("gait",),
            lambda inp: pitch_search(inp, robust=False),
            depends("pitch", "pitch_t_end_s", "kc_bound_mm_per_deg", "start_at_seed", seed=True),
            tuple(f"pitch/{f}" for f in (*RUN_FILES, "stage.json")),
            "pitch-gain optimisation (CMA-ES)",
        ),
        Stage(
            "pitch_robust",
            ("gait",),
            lambda inp: pitch_search(inp, robust=True),
            depends(
                "robust_pitch", "pitch_t_end_s", "kc_bound_mm_per_deg", "start_at_seed", seed=True
            ),
            tuple(f"pitch_robust/{f}" for f in (*RUN_FILES, "stage.json")),
            "pitch-gain optimisation (CMA-ES, robust cost)",
        ),
        Stage(
            "synthesis",
            ("gait",),
            synthesis,
            depends("settle_beats", "synthesis_refine"),
            label="K_c synthesis (LQR)",
        ),
    ]
    for label, tag, source in GAINS:
        stages += _closed_loop_stages(run, label, tag, source, depends)
    for label, tag, source in DISTURBED:
        stages.append(_disturbance_stage(run, label, tag, source, depends))
    stages.append(_attitude_stage(run, depends))
    gait_flight = ref_flight if ref is not None else "open_loop_4s"

    def trim_curves(inp):
        from aerobat.trim import moment_curves

        mean_v = inp.result(gait_flight)["mean_velocity_last_10_beats_m_s"]
        wind = relative_wind_m_s(run.base.aero.wind_m_s, mean_v)
        if ref is not None:
            fdc, what = ref_gait, "the reference gait"
        else:
            fdc, what = _gait_settings(run, inp.result("gait"))[0].control.fdc_ref_mm, "our gait"
        curves = moment_curves(d, run.base, wind_m_s=wind, fdc_mm=fdc, bounds=b.trim_curves)
        return ok(
            {
                "gait": what,
                "fdc_mm": dict(fdc),
                "wind_m_s": list(wind),
                "curves_Nm": {k: np.asarray(v).tolist() for k, v in curves.items()},
            }
        )

    stages.append(
        Stage(
            "trim_curves",
            (gait_flight,) if ref is not None else ("gait", gait_flight),
            trim_curves,
            depends("trim_curves"),
            label="trim curves (load cell)",
        )
    )
    flights = ("open_loop_4s", "closed_loop_cmaes_10s", "closed_loop_synth_10s")
    stabilities = ("stability_open", "stability_closed_cmaes", "stability_closed_synth")
    stages.append(
        Stage(
            "figures",
            (*flights, "trim_curves", *stabilities),
            lambda inp: _figures(inp, run, flights, stabilities),
            depends(),
            FIGURES,
            "figures",
        )
    )
    return stages


def _budget(b: Budgets, name: str):
    value = getattr(b, name)
    return asdict(value) if isinstance(value, Weights) else value


def _closed_loop_stages(run: _Run, label: str, tag: str, source: str, depends) -> list[Stage]:
    """The closed-loop flights (4 s, 10 s) and multipliers with the K_c of ``source``."""

    def loop_settings(inp) -> tuple[Settings | None, float, str]:
        gait = inp.result("gait")
        kc = _gain(run.d, inp.result(source), source)
        _, pitch0 = _gait_settings(run, gait)
        base = _pitch_base(run, gait)
        why = _closed_loop_refusal(run, base)
        if kc is None and not why:
            why = f"no K_c by {label}: {outcome_of(inp.result(source)).reason or 'no result'}"
        if why:
            return None, pitch0, why
        loop = _loop_settings(base, kc, inp.result(source), source, pitch0)
        return loop, pitch0, ""

    stages = []
    for t_end in CLOSED_LOOP_S:
        name = f"closed_loop_{tag}_{t_end:g}s"

        def fly(inp, name=name, t_end=t_end):
            loop, _, why = loop_settings(inp)
            if loop is None:
                return skipped(why)
            return _fly(
                inp,
                run,
                f"{name}.h5",
                loop.with_overrides(sim={"t_end_s": t_end}),
                loop.control.pitch_ref_deg,
            )

        stages.append(
            Stage(
                name,
                ("gait", source),
                fly,
                depends(),
                (f"{name}.h5",),
                f"closed-loop flight ({t_end:g} s, {label})",
            )
        )

    def stab(inp):
        loop, _, why = loop_settings(inp)
        return skipped(why) if loop is None else _stability_json(run, loop)

    stages.append(
        Stage(
            f"stability_closed_{tag}",
            ("gait", source),
            stab,
            depends("settle_beats"),
            label=f"stability (closed loop, {label})",
        )
    )
    return stages


def _disturbance_stage(run: _Run, label: str, tag: str, source: str | None, depends) -> Stage:
    """A gain (``source``'s K_c; None: the open loop) flown from the disturbed starts of the
    budgets, at the reference it is flown at in closed loop (:func:`_loop_pitch_ref`)."""
    from aerobat.disturbance import FROM_S, WITHIN_DEG, disturbance_response

    b = run.budgets

    def fly(inp):
        gait = inp.result("gait")
        base = _pitch_base(run, gait)
        _, pitch0 = _gait_settings(run, gait)
        if source is None:
            settings = base
        else:
            why = _closed_loop_refusal(run, base)
            kc = None if why else _gain(run.d, inp.result(source), source)
            if kc is None:
                why = why or f"no K_c: {outcome_of(inp.result(source)).reason or 'no result'}"
                return skipped(why, {"label": label})
            settings = _loop_settings(base, kc, inp.result(source), source, pitch0)
        starts = {n: DISTURBANCES[n] for n in b.disturbance_starts}
        inp.check_stop()
        out = disturbance_response(
            run.d, settings, disturbances=starts, t_end_s=b.disturbance_t_end_s, workers=run.workers
        )
        return ok(
            {
                "label": label,
                "controller": settings.control.controller,
                "k_c_mm_per_deg": None if source is None else list(settings.control.kc_mm_per_deg),
                "pitch_ref_deg": settings.control.pitch_ref_deg,
                "cost_name": inp.result(source).get("cost_name") if source else None,
                "starts": {n: list(v) for n, v in starts.items()},
                "t_end_s": b.disturbance_t_end_s,
                "within_deg": WITHIN_DEG,
                "from_s": FROM_S,
                "flights": out,
            }
        )

    return Stage(
        f"disturbance_{tag}",
        ("gait",) if source is None else ("gait", source),
        fly,
        depends("disturbance_t_end_s", "disturbance_starts"),
        label=f"disturbed starts ({label})",
    )


def _attitude_stage(run: _Run, depends) -> Stage:
    """The attitude law (issue 21, docs/attitude.md): :func:`aerobat.attitude.
    synthesize_attitude` about the gait docs/attitude.md validated — the design's reference
    gait where it has one (the seed's on mimic, started at its θ_y), the pipeline's gait
    otherwise — its gain file, and :func:`~aerobat.attitude.attitude_flights`: open loop
    against the law in the crosswind from the rolled, yawing start, each again with the gust.

    Skipped, with its reason, when the budgets leave it out (``--quick``) and when the design
    has no free FDC (:func:`aerobat.sim.pitch_inputs`); failed, with the message, when the
    synthesis fails (no orbit, no LQR solution): a line in the report, never a crash. It reads
    the gait stage only where it flies the pipeline's gait, so its key follows the design
    digest, the settings, its budgets and, through the gait's key, the gait's budgets and seed
    (it draws no random number itself)."""
    d, b, ref = run.d, run.budgets, run.d.reference

    def compute(inp):
        from aerobat.design import DesignError
        from aerobat.sim import pitch_inputs

        if not b.attitude:
            return skipped(
                "left out of the quick run (budgets: attitude = false); the full run "
                "synthesises the law (about 2 min) and flies it"
            )
        try:
            pitch_inputs(d)
        except DesignError as err:
            return skipped(str(err))
        if ref is not None:
            fdc = {n: ref.fdc_ref_mm[n] for n in d.fdcs}
            settings = run.base.open_loop(fdc).with_overrides(sim={"pitch_deg": ref.pitch_deg})
            which = (
                f"the design's reference gait ({ref.source_of('fdc_ref_mm')}), the orbit "
                f"searched from its θ_y = {ref.pitch_deg:g}°, as docs/attitude.md validated it"
            )
        else:
            gait = inp.result("gait")
            settings, _ = _gait_settings(run, gait)
            fdc = dict(settings.control.fdc_ref_mm)
            which = f"the pipeline's gait ({gait.get('source') or 'gait optimisation'})"
        return _attitude_json(inp, run, settings, fdc, which)

    return Stage(
        "attitude",
        () if ref is not None else ("gait",),
        compute,
        depends("attitude", "attitude_t_end_s"),
        (ATTITUDE_GAIN, ATTITUDE_FIGURE, *ATTITUDE_FLIGHTS.values()),
        "attitude law (synthesis, crosswind and gust flights)",
    )


def _attitude_json(inp: Inputs, run: _Run, settings: Settings, fdc: dict, which: str) -> dict:
    """The attitude stage's work once it runs: synthesis, gain file, flights, figure."""
    from aerobat.attitude import (
        ANGLE_TOL_DEG,
        CROSSWIND_M_S,
        GUST,
        HOLD_FROM_S,
        START_ROLL_DEG,
        START_YAW_RATE_RAD_S,
        YAW_FROM_S,
        YAW_RATE_TOL_RAD_S,
        attitude_flights,
        synthesize_attitude,
    )
    from aerobat.outcome import AnswerIsNo
    from aerobat.plots.attitude import save_attitude_figure

    inp.check_stop()
    try:
        syn = synthesize_attitude(run.d, settings, workers=run.workers, progress=inp.log)
    except (AnswerIsNo, np.linalg.LinAlgError, ValueError) as err:
        return failed(f"the synthesis failed: {type(err).__name__}: {err}")
    syn.gains.save(inp.path(ATTITUDE_GAIN))
    inp.check_stop()
    t_end = run.budgets.attitude_t_end_s
    flights = attitude_flights(run.d, syn.gains, settings, t_end_s=t_end, workers=run.workers)
    for name, res in flights.items():
        res["trajectory"].save(inp.path(ATTITUDE_FLIGHTS[name]), overwrite=True)
    save_attitude_figure(flights, inp.path(ATTITUDE_FIGURE))
    t0, dur, extra = GUST
    return ok(
        {
            "gait": which,
            "fdc_ref_mm": fdc,
            "synthesis": syn.data,
            "gain_file": ATTITUDE_GAIN,
            "figure": ATTITUDE_FIGURE,
            "wind_m_s": list(CROSSWIND_M_S),
            "start": {
                "roll_deg": START_ROLL_DEG,
                "yaw_rate_rad_s": START_YAW_RATE_RAD_S,
                "pitch_deg": syn.gains.pitch_ref_deg,
            },
            "gust": {"t_s": t0, "duration_s": dur, "added_wind_m_s": list(extra)},
            "t_end_s": t_end,
            "criteria": {
                "angle_tol_deg": ANGLE_TOL_DEG,
                "hold_from_s": HOLD_FROM_S,
                "yaw_rate_tol_rad_s": YAW_RATE_TOL_RAD_S,
                "yaw_from_s": YAW_FROM_S,
            },
            "flights": {
                name: {"metrics": res["metrics"], "file": ATTITUDE_FLIGHTS[name]}
                for name, res in flights.items()
            },
        }
    )


def _figures(inp: Inputs, run: _Run, flights, stabilities) -> dict:
    from aerobat import analysis
    from aerobat.plots import save_figure, sensitivity_figure, wingbeat_figure
    from aerobat.plots.flight import flight_figure
    from aerobat.plots.stability import multipliers_figure
    from aerobat.plots.trim import trim_figure

    wl = analysis.wing_linkages(run.d)
    save_figure(wingbeat_figure(analysis.sweep_wing(wl)), inp.path("fig2c_wingbeat.png"))
    save_figure(sensitivity_figure(analysis.fdc_sensitivity(wl)), inp.path("fig2d_sensitivity.png"))
    for flight, fig in zip(flights, FIGURES[2:5], strict=True):
        inp.check_stop()
        files = inp.files(flight, ".h5")
        if files:
            save_figure(flight_figure(Trajectory.load(files[0])), inp.path(fig))
    tc = inp.result("trim_curves")
    curves = {k: np.asarray(v) for k, v in tc["curves_Nm"].items()}
    wind = "[" + ", ".join(f"{w:.2f}" for w in tc["wind_m_s"]) + "]"
    save_figure(
        trim_figure(curves, f"{run.d.name}: {tc['gait']}, relative wind {wind} m/s"),
        inp.path("fig_trim.png"),
    )
    labels = ("open loop", "K_c by CMA-ES", "K_c by synthesis")
    results = {
        label: inp.result(name)
        for label, name in zip(labels, stabilities, strict=True)
        if outcome_of(inp.result(name)).is_ok
    }
    save_figure(multipliers_figure(results), inp.path("fig_multipliers.png"))
    return ok({"figures": [f for f in FIGURES if inp.path(f).is_file()]})


# ---------------------------------------------------------------------------------------------
# The run


def prepare_folder(
    out: str | Path,
    planned: list[str],
    resume: bool = False,
    force: bool = False,
    design: dict | None = None,
) -> Manifest:
    """Check a results folder before any work (the folder contract, docs/reliability.md §2),
    and (``force``) remove the files of the run it holds — those its manifest lists, nothing
    else, never through a link.

    ``design`` ({"name", "digest"}): the folder's identity. ``resume`` refuses a folder made
    with another design; a fresh run records it.

    Raises
    ------
    PipelineInputError
        ``resume`` and ``force`` together; a folder that holds results without either of them;
        ``resume`` of another design's folder; a file the run would write that is not the
        pipeline's (a user's own, of a name the pipeline writes); a stage folder that is a link.
    OutputPathError
        An empty path, a path that is not a folder, a folder that cannot be written.
    ManifestError
        A damaged manifest, or an older aerobat's (before anything is removed).
    """
    if resume and force:
        raise PipelineInputError(
            "resume reuses the folder's stages and force discards them: give one"
        )
    if str(out) == "":
        raise OutputPathError("the output folder is empty; give a folder name")
    out = Path(out)
    names = (*planned, *SUMMARY_FILES)
    for f in names:  # before anything is removed or written: nothing written through a link
        link = through_link(out, f)
        if (out / f).is_symlink():
            link = out / f
        if link is not None:
            raise PipelineInputError(
                f"{link} is a link (to {os.path.realpath(link)}); the pipeline writes only "
                f"inside {out}: remove the link, or give another folder"
            )
        if (out / f).is_file() and (out / f).stat().st_nlink > 1:
            raise PipelineInputError(
                f"{out / f} is a hard link (one of {(out / f).stat().st_nlink} names of one "
                "file): an append would change the other names too; copy it (cp --remove-"
                "destination), or give another folder"
            )
    # every file the run may write: a regular file or nothing, in a folder that takes files
    check_output_folder(out, (MANIFEST, *names))
    manifest = Manifest.read(out)
    held = [f for f in (MANIFEST, *names) if (out / f).exists()]
    theirs = [f for f in names if (out / f).exists() and f not in manifest.files]
    if held and not (resume or force) and held != theirs:
        shown = ", ".join(held[:3]) + (f" and {len(held) - 3} more" if len(held) > 3 else "")
        raise PipelineInputError(
            f"{out} already holds results ({shown}); resume them (--resume) or run afresh "
            f"(--force removes only the files the pipeline made, listed in {MANIFEST})"
        )
    if theirs:
        shown = ", ".join(theirs[:3]) + (f" and {len(theirs) - 3} more" if len(theirs) > 3 else "")
        raise PipelineInputError(
            f"{out} holds {shown}, which the run would write but the pipeline did not make (not "
            f"in {MANIFEST}): move them, or give another folder"
        )
    if resume and manifest.files and manifest.design is None and design is not None:
        raise PipelineInputError(
            f"{out}/{MANIFEST} records no design (edited?): the pipeline cannot tell whose "
            "results these are; --force replaces them, or give another folder"
        )
    if force:  # an edited file is no longer the pipeline's: kept, and the run refused
        changed = [f for f, e in manifest.files.items() if "sha256" in e and (out / f).exists()]
        changed = [f for f in changed if not manifest.holds(f)]
        if changed:
            shown = ", ".join(changed[:3]) + (
                f" and {len(changed) - 3} more" if len(changed) > 3 else ""
            )
            raise PipelineInputError(
                f"{out}: {shown} changed since the pipeline wrote it (its size or hash in "
                f"{MANIFEST} differs), so --force keeps it: move it, or remove it yourself, "
                "then run again"
            )
    if resume and design is not None and manifest.design not in (None, design):
        was = manifest.design
        raise PipelineInputError(
            f"{out} holds the results of design {was['name']} (digest {was['digest'][:12]}), "
            f"not of {design['name']} (digest {design['digest'][:12]}): --force replaces them, "
            "or give another folder"
        )
    if force:
        clear_manifest(out)
        manifest = Manifest(out)
    if manifest.design is None and design is not None:
        manifest.design = design
        manifest.save()
    return manifest


def run_pipeline(
    out_dir: str | Path,
    design: str = "mimic",
    budgets: Budgets | None = None,
    workers: int | None = None,
    ray: str | None = None,
    seed: int = 1,
    base: Settings | None = None,
    log: Callable[[str], None] = print,
    resume: bool = False,
    force: bool = False,
    should_stop: Callable[[], str | None] | None = None,
) -> dict:
    """Run every stage (or, ``resume``, reuse those whose key matches) and write the figures,
    each stage's record, ``summary.json`` and ``report.md`` into ``out_dir``.

    Parameters
    ----------
    design
        A shipped design name or the path of a design file, with any number of FDCs (≥ 1).
    budgets
        Default :class:`Budgets`; :func:`quick_budgets` for a smoke run.
    base
        The settings every stage starts from (default: the seed's conditions).
    force
        Remove the files of the run the folder holds (its manifest's) first — after the
        design, the budgets and the folder are validated.

    Returns
    -------
    dict
        The summary (also ``summary.json``).

    Raises
    ------
    DesignError
        A design that cannot be loaded, whose FDC corners do not revolve, or whose rods
        cannot take the step ``base`` asks (before anything is written or removed).
    PipelineInputError
        Budgets that cannot run, or a folder that holds results without ``resume``/``force``.
    OutputPathError, ManifestError
        A folder that cannot take the results; a damaged manifest.
    PipelineInterrupted
        When ``should_stop`` gives a reason: at the end of the stage in hand (a generation of
        an optimisation, a piece of a flight), with the finished stages saved.
    """
    from aerobat.report import render_report

    d = load_design(design)
    budgets = budgets or Budgets()
    budgets.check()
    base = base or Settings()
    # every stage flies: FDC corners that do not revolve, or a step the rods cannot take, are
    # bad input, refused before the folder is touched (not in the gait stage, after it)
    check_revolves(d)
    resolve_step(d, base)
    run = _Run(str(design), d, base, budgets, seed, workers, ray)
    stages = pipeline_stages(run)
    design_sha = design_digest(d)
    manifest = prepare_folder(
        out_dir, planned_files(stages), resume, force, {"name": d.name, "digest": design_sha}
    )
    out = Path(out_dir)
    try:
        done = run_stages(
            stages,
            out,
            design_sha,
            resume=resume,
            log=log,
            should_stop=should_stop,
            manifest=manifest,
        )
    finally:
        run.close()
    summary = _summary(run, done, design_sha)
    unlisted = unlisted_keys(summary)
    if unlisted:  # the table's fault, not the run's: said, and the numbers still written
        log(
            f"summary.json: {len(unlisted)} keys not in aerobat.summary.SUMMARY "
            f"({', '.join(unlisted[:3])}{' …' if len(unlisted) > 3 else ''}); please report it"
        )
    manifest.plan(SUMMARY_FILES)
    write_json(out / "summary.json", summary)
    with atomic_output(out / "report.md") as tmp:
        tmp.write_text(render_report(summary), encoding="utf-8")
    manifest.record(SUMMARY_FILES)
    return summary


def _summary(run: _Run, done: dict[str, StageRun], design_sha: str) -> dict:
    """Every stage's numbers, for ``summary.json`` and the report."""
    d, ph = run.d, run.base.physical

    def result(name):
        return done[name].result if name in done else None

    gait = result("gait")
    _, pitch0 = _gait_settings(run, gait)
    closed = {}
    for _, tag, source in GAINS:
        kc = _gain(d, result(source), source)
        closed[tag] = {
            "k_c_mm_per_deg": None if kc is None else list(kc),
            "pitch_ref_deg": _loop_pitch_ref(result(source), source, pitch0),
            "flight_4s": result(f"closed_loop_{tag}_4s"),
            "flight_10s": result(f"closed_loop_{tag}_10s"),
            "stability": result(f"stability_closed_{tag}"),
        }
    ref = d.reference
    return {
        "design": d.name,
        "design_given": run.design,
        "design_sha256": design_sha,
        "fdcs": list(d.fdcs),
        "held_fdcs": list(held_fdcs(d)),
        "reference": None if ref is None else ref.model_dump(mode="json"),
        "seed": run.seed,
        "budgets": asdict(run.budgets),
        "criteria": CRITERIA,
        "settings": {
            "body_mass_kg": ph.body_mass_kg,
            "humerus_mass_kg": ph.humerus_mass_kg,
            "radius_mass_kg": ph.radius_mass_kg,
            "planform": run.base.planform.model_dump(exclude_none=True),
            "body_inertia_kgm2": list(ph.body_inertia_kgm2),
            "wind_m_s": list(run.base.aero.wind_m_s),
            "dt_s": run.base.sim.dt_s,
        },
        "reference_gait_open_loop_4s": result("reference_gait_open_loop_4s"),
        "trim_reference_gait": result("trim_reference_gait"),
        "trim_reference_gait_reference_wind": result("trim_reference_gait_reference_wind"),
        "gait": gait,
        "open_loop_4s": result("open_loop_4s"),
        "stability_open": result("stability_open"),
        "drift": result("drift"),
        "pitch": result("pitch"),
        "pitch_robust": result("pitch_robust"),
        "synthesis": result("synthesis"),
        "disturbance": {tag: result(f"disturbance_{tag}") for _, tag, _ in DISTURBED},
        "attitude": result("attitude"),
        "closed_loop": closed,
        "pitch_ref_deg": pitch0,
        "wall_time_s": {o.stage.title: o.wall_s for o in done.values()},
        "stages": [{**o.summary(), "outcome": o.result["outcome"]} for o in done.values()],
        "weight_N": float(
            ph.g_m_s2 * (ph.body_mass_kg + 2 * (ph.humerus_mass_kg + ph.radius_mass_kg))
        ),
    }
