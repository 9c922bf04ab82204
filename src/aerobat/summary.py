"""``summary.json``: every key the pipeline writes, its unit and meaning; each stage's outcome.

A table of keys for a results file, as :data:`aerobat.flight.DATASETS` is for a flight
(STYLE.md): :data:`SUMMARY` maps a *dotted pattern* to ``(unit, meaning)``. A pattern's
segments are keys; ``*`` stands for a name (an FDC, a disturbed start, a gain's tag, a stage's
label), ``[]`` for each element of a list of objects::

    closed_loop.*.flight_10s.settling_s     s   closed-loop settling time …
    stages.[].outcome.status                    ok, skipped or failed

A pattern listed without patterns below it is one value, whatever its JSON type (``reference``
is the design's ``[reference]`` table, documented in docs/design-schema.md). Units are SI or
named (deg, mm); "1" is a number without unit, "" a name, a flag or an object; a key with a
unit carries it in its name (``dM_dpitch_Nm_per_deg``). The writer
(:func:`aerobat.pipeline.run_pipeline`) checks what it writes against the table
(:func:`unlisted_keys`), the report reads the summary only through :class:`SummaryView` (an
unlisted key is a :class:`SummaryKeyError`, not a silent ``None``), and docs/pipeline-summary.md
is :func:`summary_reference` — so a renamed key fails a test, not a user.

Every stage's result carries its ``outcome`` (:class:`aerobat.outcome.Outcome` as JSON): ok,
skipped with its reason (a quick run leaves it out, the design cannot fly it), or failed with
its message (the synthesis raised, the flight failed). :func:`ok`, :func:`skipped` and
:func:`failed` make such a result, :func:`outcome_of` reads it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from aerobat.outcome import Outcome
from aerobat.pitchlaw import SYNTHESIS as SYNTHESIS_RESULTS
from aerobat.stability import RESULTS as STABILITY_RESULTS
from aerobat.trim import RESULTS as TRIM_RESULTS

__all__ = [
    "OUTCOME",
    "SUMMARY",
    "SummaryKeyError",
    "SummaryView",
    "failed",
    "ok",
    "outcome_of",
    "skipped",
    "summary_reference",
    "unlisted_keys",
]

#: the key of a stage result's outcome
OUTCOME = "outcome"


# ---------------------------------------------------------------------------------------------
# A stage's result and its outcome


def ok(result: dict) -> dict:
    """A stage's result that ended ok: ``result`` with its outcome."""
    return {OUTCOME: Outcome.ok().to_json(), **result}


def skipped(reason: str, result: dict | None = None) -> dict:
    """A stage that did not run, by design, and why (what else it records: ``result``)."""
    return {OUTCOME: Outcome.skipped(reason).to_json(), **(result or {})}


def failed(message: str, result: dict | None = None) -> dict:
    """A stage that ran and failed, with the message (and what it measured up to then)."""
    return {OUTCOME: Outcome.failed(message).to_json(), **(result or {})}


def outcome_of(result: Mapping | None) -> Outcome:
    """How the stage of ``result`` ended; None (a stage not in this run: a design without a
    reference has no reference stages) is skipped.

    Raises
    ------
    ValueError
        A result without an outcome: one of the shapes before outcomes (``{"error": why}``,
        ``{"status": "not run", ...}``) is never read as ok. The pipeline does not reuse such a
        record (:data:`aerobat.pipeline.RESULTS_FORMAT` is part of every stage's key).
    """
    if result is None:
        return Outcome.skipped("not a stage of this run")
    raw = result.raw if isinstance(result, SummaryView) else result
    if OUTCOME not in raw:
        raise ValueError(
            f"a stage result without {OUTCOME!r} (keys {sorted(raw)[:4]}): written before "
            "stage outcomes were recorded; run the stage again (pipeline --resume recomputes it)"
        )
    return Outcome.from_json(raw[OUTCOME])


# ---------------------------------------------------------------------------------------------
# The tables: each section's keys, then summary.json's


def _within(prefix: str, table: dict) -> dict:
    return {f"{prefix}.{k}": v for k, v in table.items()}


_OUTCOME = {
    OUTCOME: ("", "how the stage ended (aerobat.outcome.Outcome)"),
    f"{OUTCOME}.status": ("", "ok, skipped (it did not run, by design) or failed"),
    f"{OUTCOME}.reason": ("", "why it was skipped, or how it failed; empty when ok"),
}

#: a flight stage's result: :func:`aerobat.metrics.flight_metrics` (failed: the flight failed)
FLIGHT = {
    **_OUTCOME,
    "t_end_s": ("s", "the time flown (less than asked when the flight failed)"),
    "status": ("", "the trajectory's own status: ok or failed (aerobat.flight)"),
    "reason": ("", "why the trajectory failed (a rod stretched, a tumble); empty when ok"),
    "mean_velocity_last_10_beats_m_s": ("m/s", "mean velocity over the last 10 wingbeats, W"),
    "mean_velocity_10_beats_before_m_s": ("m/s", "mean velocity over the 10 wingbeats before"),
    "mean_lift_N": ("N", "mean aerodynamic force along z_W over the last 10 wingbeats"),
    "mean_thrust_N": ("N", "mean aerodynamic force along x_W over the last 10 wingbeats"),
    "pitch_start_deg": ("deg", "the initial pitch θ_y (positive nose-down)"),
    "pitch_end_deg": ("deg", "wingbeat-mean pitch over the last 10 wingbeats"),
    "pitch_drift_deg": ("deg", "pitch_end_deg − pitch_start_deg"),
    "max_pitch_excursion_deg": ("deg", "largest |θ − θ_y| of the raw pitch"),
    "periodicity_m_s": ("m/s", "|last 10 wingbeats' mean velocity − the 10 before's|"),
    "settling_s": ("s", "closed loop: time after which the wingbeat-mean error stays in 5°"),
    "pitch_rms_after_2s_deg": ("deg", "closed loop: rms wingbeat-mean pitch error from 2 s"),
    "pitch_rms_after_2s_raw_deg": ("deg", "closed loop: rms raw pitch error from 2 s"),
    "pitch_max_after_3s_deg": ("deg", "closed loop: largest wingbeat-mean error from 3 s"),
}

#: a stability stage's result: :data:`aerobat.stability.RESULTS` (failed: no orbit)
STABILITY = {
    **_OUTCOME,
    **STABILITY_RESULTS,
    "orbit.pitch_deg": ("deg", "the orbit's pitch at the section"),
    "orbit.velocity_W_m_s": ("m/s", "the orbit's velocity at the section, W"),
    "pitch_mode.multiplier": ("1", "its multiplier [re, im]"),
    "pitch_mode.abs": ("1", "its |λ|"),
    "pitch_mode.eigenvector_abs": ("1", "|eigenvector| by state (scaled)"),
    "saturation.fraction": ("1", "time share of the orbit with some l_ref at an FDC bound"),
    "saturation.beats": ("1", "wingbeats of the orbit measured"),
    "saturation.by_fdc": ("1", "that share, by FDC"),
}

#: an optimiser's result (:mod:`aerobat.optimize.cmaes`, its ``result.json``), or the gait
#: stage's without a search (the reference's gait: status, parameters, cost, evaluations,
#: wall_time_s, source)
OPTIMISER = {
    **_OUTCOME,
    "status": ("", "the optimiser's record's status (ok once it finished)"),
    "reason": ("", "the optimiser's reason (empty when ok)"),
    "kind": ("", "gait or pitch"),
    "design": ("", "design name"),
    "parameters": ("", "the best parameters by name (null: none found)"),
    "units": ("", "the parameters' units"),
    "cost": ("1", "the best cost (seed eq. 21 or 23; null: no search)"),
    "evaluations": ("1", "rollouts evaluated"),
    "generations": ("1", "CMA-ES generations"),
    "wall_time_s": ("s", "wall time of the search"),
    "seed": ("", "the random seed"),
    "config": ("", "the settings every rollout starts from (a settings file's sections)"),
    "weights": ("", "the cost's weights"),
    "weights.*": ("1", "a weight of the cost (w1, w2, w3)"),
    "dt_s": ("s", "RK4 step of the rollouts"),
    "source": ("", "without a search: where the gait comes from"),
}

#: a pitch-gain search's result: :data:`OPTIMISER` and the cost's name
PITCH = {
    **OPTIMISER,
    "parameters.*": ("mm/deg", "K_c of each free FDC (kc_<FDC>)"),
    "cost_name": ("", "the seed's eq. 23, or the robust cost (averaged over disturbed starts)"),
}

#: a trim stage's result: :data:`aerobat.trim.RESULTS`
TRIM = {**_OUTCOME, **TRIM_RESULTS}

#: the drift stage's result: :func:`aerobat.metrics.drift_per_wingbeat` (skipped: no orbit)
DRIFT = {
    **_OUTCOME,
    "deviation_deg": ("deg", "the 4-s flight's pitch minus the orbit's, once per wingbeat"),
    "fitted_multiplier": ("1", "the multiplier those deviations fit [re, |im|]"),
    "fitted_abs": ("1", "its |λ|"),
    "fitted_period_beats": ("1", "its period in wingbeats (null: real)"),
}

#: the K_c synthesis's result: :data:`aerobat.pitchlaw.SYNTHESIS`
SYNTHESIS = {
    **_OUTCOME,
    **SYNTHESIS_RESULTS,
    "kc_mm_per_deg.*": ("mm/deg", "K_c of one FDC"),
    "kc_limit_mm_per_deg.*": ("mm/deg", "the |K_c| bound of one FDC"),
    "closed_loop_check.converged": ("", "whether its orbit converged"),
    "closed_loop_check.map": ("", "the map it was shot on"),
    "closed_loop_check.orbit_residual": ("1", "its orbit's scaled residual"),
    "closed_loop_check.max_abs_longitudinal": ("1", "its largest longitudinal |λ|"),
    "closed_loop_check.max_abs_lateral": ("1", "its largest lateral |λ| (full map; else null)"),
    "closed_loop_check.saturation": ("", "its orbit's share at an FDC bound (as stability's)"),
}

#: a disturbed-starts stage's result: :func:`aerobat.disturbance.disturbance_response` of one
#: gain (skipped: the gain it flies was not found, its reason said)
DISTURBED = {
    **_OUTCOME,
    "label": ("", "the gain's name in the report"),
    "controller": ("", "open or pitch"),
    "k_c_mm_per_deg": ("mm/deg", "K_c flown, by FDC in order (null: the open loop)"),
    "pitch_ref_deg": ("deg", "θ_y,ref flown at"),
    "cost_name": ("", "the cost its search minimised (null: no search)"),
    "starts": ("", "the disturbed starts by name"),
    "starts.*": ("deg, rad/s", "[pitch offset from θ_y,ref, initial pitch rate]"),
    "t_end_s": ("s", "length of each flight"),
    "within_deg": ("deg", "the band the wingbeat-mean pitch must return into"),
    "from_s": ("s", "the error is read from this time on"),
    "flights": ("", "each start's flight by name, and the worst over them"),
    "flights.*": ("", "one start's flight"),
    "flights.*.ok": ("", "whether it flew to its end"),
    "flights.*.reason": ("", "why it failed; empty when ok"),
    "flights.*.t_end_s": ("s", "the time flown"),
    "flights.*.time_to_within_s": ("s", "after this the pitch stays within the band (null)"),
    "flights.*.error_from_s_deg": ("deg", "largest wingbeat-mean pitch error from from_s"),
    "flights.*.final_error_deg": ("deg", "the error at the end"),
    "flights.*.saturation": ("1", "time share with some l_ref at an FDC bound"),
    "flights.*.saturation_by_fdc": ("1", "that share, by FDC"),
    "flights.worst": ("", "the worst over the starts"),
    "flights.worst.time_to_within_s": ("s", "the longest time to the band (null: one never)"),
    "flights.worst.error_from_s_deg": ("deg", "the largest error from from_s"),
    "flights.worst.saturation": ("1", "the largest saturation share"),
    "flights.worst.all_ok": ("", "whether every flight flew to its end"),
}

#: the attitude stage's result (:mod:`aerobat.attitude`, docs/attitude.md; skipped in a quick
#: run and for a design with no free FDC, failed when its synthesis fails)
ATTITUDE = {
    **_OUTCOME,
    "gait": ("", "the gait the law was designed about"),
    "fdc_ref_mm": ("mm", "that gait's l_ref by FDC"),
    "synthesis": ("", "the synthesis's record (aerobat.attitude.synthesize_attitude's data)"),
    "gain_file": ("", "the gain's file in the folder"),
    "figure": ("", "the flights' figure"),
    "wind_m_s": ("m/s", "the crosswind, W"),
    "start": ("", "the flights' start"),
    "start.roll_deg": ("deg", "initial roll"),
    "start.yaw_rate_rad_s": ("rad/s", "initial yaw rate"),
    "start.pitch_deg": ("deg", "initial pitch (the law's θ_y,ref)"),
    "gust": ("", "the gust"),
    "gust.t_s": ("s", "its onset"),
    "gust.duration_s": ("s", "its length"),
    "gust.added_wind_m_s": ("m/s", "the wind it adds, W"),
    "t_end_s": ("s", "length of each flight"),
    "criteria": ("", "what held means"),
    "criteria.angle_tol_deg": ("deg", "roll and pitch within this of their references"),
    "criteria.hold_from_s": ("s", "from this time on"),
    "criteria.yaw_rate_tol_rad_s": ("rad/s", "yaw rate within this"),
    "criteria.yaw_from_s": ("s", "from this time on"),
    "flights": ("", "each flight by name (open loop, attitude law, each with the gust)"),
    "flights.*": ("", "one flight"),
    "flights.*.metrics": ("", "its metrics (aerobat.attitude.attitude_flights)"),
    "flights.*.file": ("", "its trajectory file in the folder"),
}

#: what the closed loop with one gain flew (``closed_loop.<tag>``)
CLOSED_LOOP = {
    "k_c_mm_per_deg": ("mm/deg", "K_c by FDC in order (null: none found)"),
    "pitch_ref_deg": ("deg", "θ_y,ref it is flown at"),
    "flight_4s": ("", "the 4-s closed-loop flight"),
    **_within("flight_4s", FLIGHT),
    "flight_10s": ("", "the 10-s closed-loop flight"),
    **_within("flight_10s", FLIGHT),
    "stability": ("", "the closed loop's multipliers"),
    **_within("stability", STABILITY),
}

_BUDGETS = {
    "gait": ("1", "rollouts of the gait search (0: the reference gait, no search)"),
    "pitch": ("1", "rollouts of the pitch-gain search"),
    "gait_t_end_s": ("s", "rollout length of the gait search"),
    "gait_weights": ("", "eq. 21's weights"),
    "gait_weights.*": ("1", "a weight (w1, w2, w3)"),
    "pitch_t_end_s": ("s", "rollout length of the pitch-gain search"),
    "trim_fdc_bounds": ("", "whether the trims also set each FDC at its bounds"),
    "trim_curves": ("", "whether the moment curves include each FDC at its bounds"),
    "settle_beats": ("1", "wingbeats flown before the Floquet analysis"),
    "synthesis_refine": ("1", "re-linearisations of the K_c synthesis with its gain"),
    "robust_pitch": ("1", "gain evaluations of the robust pitch-gain search (0: none)"),
    "disturbance_t_end_s": ("s", "length of the flights from disturbed starts"),
    "disturbance_starts": ("", "which disturbed starts"),
    "kc_bound_mm_per_deg": ("mm/deg", "|K_c| bound of the pitch-gain search"),
    "attitude": ("", "whether the attitude stage runs"),
    "attitude_t_end_s": ("s", "length of the attitude flights"),
    "start_at_seed": ("", "whether the searches start at the design's reference"),
}

#: every key of ``summary.json``: dotted pattern -> (unit, meaning)
SUMMARY = {
    "design": ("", "design name"),
    "design_given": ("", "the design as given: a shipped name or a file's path"),
    "design_sha256": ("", "digest of the design (part of every stage's key)"),
    "fdcs": ("", "the design's FDCs, in order (every per-FDC list is in this order)"),
    "held_fdcs": ("", "the FDCs the closed loop holds at l_ref (K_c = 0)"),
    "reference": ("", "the design's [reference] table (docs/design-schema.md); null: none"),
    "seed": ("", "the searches' random seed"),
    "budgets": ("", "the budgets of the run (aerobat.pipeline.Budgets)"),
    **_within("budgets", _BUDGETS),
    "criteria": ("", "the limits of the flights' verdicts (aerobat.metrics.CRITERIA)"),
    "criteria.tumble_deg": ("deg", "open loop: |θ − θ_y| stays below this"),
    "criteria.descent_m_s": ("m/s", "open loop: mean v_z over the last 10 wingbeats above this"),
    "criteria.periodic_m_s": ("m/s", "open loop: periodicity_m_s below this"),
    "criteria.rms_after_2s_deg": ("deg", "closed loop: rms pitch error from 2 s below this"),
    "criteria.max_after_3s_deg": ("deg", "closed loop: pitch error from 3 s below this"),
    "settings": ("", "the settings every stage starts from, in brief"),
    "settings.body_mass_kg": ("kg", "body mass"),
    "settings.humerus_mass_kg": ("kg", "humerus mass, each wing"),
    "settings.radius_mass_kg": ("kg", "radius mass, each wing"),
    "settings.planform": ("", "the planform settings (a settings file's [planform])"),
    "settings.body_inertia_kgm2": ("kg m²", "body inertia, B"),
    "settings.wind_m_s": ("m/s", "the true wind, W"),
    "settings.dt_s": ("s", "the RK4 step (null: automatic, from the design's rods)"),
    "reference_gait_open_loop_4s": ("", "the reference gait flown open loop (null: none)"),
    **_within("reference_gait_open_loop_4s", FLIGHT),
    "trim_reference_gait": ("", "trim at the reference gait in that flight's wind"),
    **_within("trim_reference_gait", TRIM),
    "trim_reference_gait_reference_wind": ("", "trim at the reference gait, its own wind"),
    **_within("trim_reference_gait_reference_wind", TRIM),
    "gait": ("", "the gait: searched (seed eq. 21), or the reference's"),
    **_within("gait", OPTIMISER),
    "gait.parameters.*": ("mm", "l_ref of each FDC"),
    "gait.parameters.pitch_deg": ("deg", "the initial pitch θ_y"),
    "open_loop_4s": ("", "the gait flown open loop, 4 s"),
    **_within("open_loop_4s", FLIGHT),
    "stability_open": ("", "the open loop's multipliers"),
    **_within("stability_open", STABILITY),
    "drift": ("", "the 4-s flight's own multiplier against the orbit's"),
    **_within("drift", DRIFT),
    "pitch": ("", "the pitch-gain search (seed eq. 23)"),
    **_within("pitch", PITCH),
    "pitch_robust": ("", "the pitch-gain search, robust cost"),
    **_within("pitch_robust", PITCH),
    "synthesis": ("", "K_c by LQR on the linearised wingbeat map"),
    **_within("synthesis", SYNTHESIS),
    "disturbance": ("", "every gain flown from the disturbed starts, by tag"),
    "disturbance.*": ("", "one gain (open, cmaes, robust, synth)"),
    **_within("disturbance.*", DISTURBED),
    "attitude": ("", "the attitude law and its flights"),
    **_within("attitude", ATTITUDE),
    "closed_loop": ("", "the closed loop with each gain, by tag"),
    "closed_loop.*": ("", "one gain (cmaes, synth)"),
    **_within("closed_loop.*", CLOSED_LOOP),
    "pitch_ref_deg": ("deg", "θ_y,ref of the searched gains: the gait's initial pitch"),
    "wall_time_s": ("", "each stage's wall time, by its label"),
    "wall_time_s.*": ("s", "wall time when it was computed"),
    "stages": ("", "every stage, in order"),
    "stages.[]": ("", "one stage"),
    "stages.[].stage": ("", "its name (its record: <stage>.json)"),
    "stages.[].label": ("", "its name in the report"),
    "stages.[].reads": ("", "the stages it reads"),
    "stages.[].key": ("", "its content key"),
    "stages.[].status": ("", "computed or reused in this run"),
    "stages.[].wall_s": ("s", "wall time when it was computed"),
    **_within("stages.[]", _OUTCOME),
    "weight_N": ("N", "the robot's weight"),
}


# ---------------------------------------------------------------------------------------------
# Matching keys against the table


def _trie(table: dict) -> dict:
    """The table as a tree of segments: {segment: (entry or None, subtree)}."""
    root: dict = {}
    for pattern, entry in table.items():
        node = root
        parts = pattern.split(".")
        for i, part in enumerate(parts):
            here, below = node.get(part, (None, {}))
            node[part] = (entry if i == len(parts) - 1 else here, below)
            node = below
    return root


_TREE = _trie(SUMMARY)


def _child(tree: dict, key: str):
    """The table's node for ``key`` below ``tree`` (an exact key before ``*``), or None."""
    return tree.get(key) or tree.get("*")


def unlisted_keys(summary: dict, tree: dict | None = None) -> list[str]:
    """The dotted paths in ``summary`` that :data:`SUMMARY` does not list (none: all listed)."""
    out: list[str] = []

    def walk(value: Any, tree: dict, path: str) -> None:
        if not tree:  # a listed value, whatever its type
            return
        if isinstance(value, dict):
            for key, sub in value.items():
                node = _child(tree, str(key))
                where = f"{path}.{key}" if path else str(key)
                if node is None or node[0] is None:
                    out.append(where)
                else:
                    walk(sub, node[1], where)
        elif isinstance(value, list) and "[]" in tree:
            for item in value:
                walk(item, tree["[]"][1], f"{path}.[]")

    walk(summary, _TREE if tree is None else tree, "")
    return sorted(set(out))


class SummaryKeyError(LookupError):
    """A key read from a summary that :data:`SUMMARY` does not list (a bug, not bad input)."""


class SummaryView(Mapping):
    """A summary (or a section of one) read through :data:`SUMMARY`: ``view[key]``,
    ``view.get(key)`` and ``key in view`` raise :class:`SummaryKeyError` for a key the table
    does not list; a listed section comes back as a view, a listed value as it is."""

    def __init__(self, raw: Mapping, tree: dict | None = None, path: str = ""):
        self.raw = raw.raw if isinstance(raw, SummaryView) else raw
        self._tree = _TREE if tree is None else tree
        self._path = path

    def _node(self, key: str):
        node = _child(self._tree, key)
        if node is None or node[0] is None:
            where = f"{self._path}.{key}" if self._path else key
            raise SummaryKeyError(f"summary key {where!r} is not in aerobat.summary.SUMMARY")
        return node

    def _wrap(self, key: str, value):
        below = self._node(key)[1]
        where = f"{self._path}.{key}" if self._path else key
        if isinstance(value, dict) and below:
            return SummaryView(value, below, where)
        if isinstance(value, list) and "[]" in below:
            item = below["[]"][1]
            return [
                SummaryView(v, item, f"{where}.[]") if isinstance(v, dict) else v for v in value
            ]
        return value

    def __getitem__(self, key: str):
        self._node(key)
        return self._wrap(key, self.raw[key])

    def get(self, key: str, default=None):
        self._node(key)
        return self._wrap(key, self.raw[key]) if key in self.raw else default

    def __contains__(self, key) -> bool:
        self._node(key)
        return key in self.raw

    def __iter__(self) -> Iterator:
        return iter(self.raw)

    def __len__(self) -> int:
        return len(self.raw)

    def __repr__(self) -> str:
        return repr(self.raw)

    __str__ = __repr__


def summary_view(summary: Mapping) -> SummaryView:
    """``summary`` read through :data:`SUMMARY` (a view stays itself)."""
    return summary if isinstance(summary, SummaryView) else SummaryView(summary)


# ---------------------------------------------------------------------------------------------
# The docs

HEADER = """# summary.json: every key

<!-- generated by aerobat.summary.summary_reference (make summary-doc); do not edit -->

`aerobat pipeline` and `aerobat reproduce` write `DIR/summary.json`: every stage's numbers,
what the report (`DIR/report.md`) is rendered from. This is its table of keys
(`aerobat.summary.SUMMARY`); the pipeline checks what it writes against it and the report
reads only what it lists. A key is a dotted path; `*` stands for a name (an FDC, a disturbed
start, a gain's tag: `cmaes`, `synth`, `open`, `robust`; a stage's label), `[]` for each element
of a list. A key listed with nothing below it is one value, whatever its type. Unit "1": a
number without unit; none: a name, a flag or an object.

Every stage's section carries its `outcome`: `{"status": "ok" | "skipped" | "failed",
"reason": …}` — skipped with its reason (a quick run leaves the stage out, the design cannot
fly it), failed with its message (a flight failed, the synthesis raised); the report prints
the reason. A stage not in the run (the reference stages of a design without a reference) is
`null`.
"""


def summary_reference() -> str:
    """The Markdown table of :data:`SUMMARY` (docs/pipeline-summary.md)."""
    rows = ["| key | unit | meaning |", "|---|---|---|"]
    for pattern, (unit, meaning) in SUMMARY.items():
        cell = meaning.replace("|", "\\|")  # a bar inside a cell ends it
        rows.append(f"| `{pattern}` | {unit} | {cell} |")
    return HEADER + "\n" + "\n".join(rows) + "\n"
