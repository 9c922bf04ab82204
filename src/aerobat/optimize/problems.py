"""The seed's optimisation problems (§IV-A, IV-B) as picklable objects: parameters -> cost.

Gait (seed eq. 21): minimise J = Σ (w1 Π·Π + w2 ẋ_B·ẋ_B) Δt over the constant FDC references
l_ref (n_f, within the design's bounds) and the initial pitch θ_y, from rest in the seed's wind.

Pitch gains (seed eq. 23): the same cost plus w3 (θ_y,ref − θ_y)² over K_c (n_f, mm of FDC per
degree of pitch error), with l_ref,zp and θ_y from a gait result and the FDC references
saturated to the design's bounds (seed eq. 22). That is the default, :data:`SEED_COST`. The
robust variant (:data:`ROBUST_COST`, ``pitch_problem(..., robust=True)``) averages the same cost
over the seed's start and the disturbed starts of :mod:`aerobat.disturbance` (±10° of pitch, a
pitch-rate kick), so that a gain scores by bringing a disturbed pitch back, not only by holding
the start.

A rollout that blows up costs a finite penalty, larger the earlier it failed, and keeps its
reason: an optimiser never crashes on it.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from aerobat.design import digest, legacy_digest, load_design
from aerobat.design.settings import Settings, settings_from_dict

FAIL_PENALTY = 1.0e3  # cost of a rollout that fails at t = 0; it falls linearly to half at t_end
SEED_COST = "seed eq. 23: one flight from rest at θ_y,ref"
ROBUST_COST = (
    "robust: seed eq. 23 averaged over the seed's start and the disturbed starts "
    "(aerobat.disturbance.DISTURBANCES)"
)


@dataclass(frozen=True)
class Weights:
    """Cost weights of seed eqs. 21 and 23 (SI: Π in kg m²/s, ẋ in m/s, pitch in rad)."""

    w1: float = 1.0e4  # Π·Π is ~1e-4 (kg m²/s)²: weight it to the scale of ẋ·ẋ
    w2: float = 1.0
    w3: float = 1.0


def seed_cost(data: dict, weights: Weights, pitch_ref: float | None = None) -> float:
    """J of a trajectory's named arrays (seed eq. 21; eq. 23 with ``pitch_ref`` in rad).

    The sum runs over the saved samples with Δt their spacing (the run's dt × save_every);
    the last sample, the final state, covers only its own (shorter) interval when t_end is not
    a multiple of that spacing.
    """
    t = data["t"]
    if t.size < 2:
        return float("inf")
    dt = float(t[1] - t[0])
    pi = data["angular_momentum_W"]
    v = data["v_W"]
    integrand = weights.w1 * np.einsum("ij,ij->i", pi, pi) + weights.w2 * np.einsum(
        "ij,ij->i", v, v
    )
    if pitch_ref is not None:
        integrand = integrand + weights.w3 * (pitch_ref - data["pitch"]) ** 2
    cost = np.sum(integrand[1:]) * dt
    tail = float(t[-1] - t[-2])
    if tail < dt * (1.0 - 1e-9):  # a tolerance, so an even spacing keeps its exact sum
        cost += integrand[-1] * (tail - dt)
    return float(cost)


@dataclass(frozen=True)
class Evaluation:
    """One rollout's outcome, as recorded in the history."""

    x: tuple[float, ...]
    cost: float
    status: str
    reason: str
    wall_s: float


@dataclass(frozen=True)
class Problem:
    """Parameters -> settings -> rollout -> cost. Picklable (it travels to worker processes).

    Attributes
    ----------
    kind : str
        ``"gait"`` (x = l_ref in mm, then θ_y in deg) or ``"pitch"`` (x = K_c in mm/deg).
    design : str
        Shipped design name or path.
    base : dict
        The settings (``Settings.model_dump()``) every rollout starts from.
    lower, upper : tuple of float
        Box bounds of x (the units of x).
    dt_s : float or None
        The RK4 step every rollout takes (the base settings' ``sim.dt_s`` or the automatic
        step: it depends on neither l_ref, θ_y nor K_c, so all rollouts share it).
    starts : tuple of (float, float)
        Pitch problems only: the disturbed starts (pitch offset in deg, pitch rate in rad/s)
        the robust cost adds to the seed's single start; empty: the seed's cost.
    fdcs : tuple of str
        A pitch problem: every FDC of the design, in order. x holds K_c of the FDCs named in
        ``names`` (``kc_<FDC>``, the free ones, :func:`aerobat.sim.free_fdcs`); the others
        (held: they shape the massed humerus or radius) keep K_c = 0. Empty: x is K_c of
        every FDC.
    """

    kind: str
    design: str
    base: dict
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    names: tuple[str, ...]
    weights: Weights = field(default_factory=Weights)
    dt_s: float | None = None
    starts: tuple[tuple[float, float], ...] = ()  # pitch: (offset deg, pitch rate rad/s) each
    fdcs: tuple[str, ...] = ()

    @property
    def cost_name(self) -> str:
        """What the cost is: :data:`SEED_COST` (or eq. 21 for a gait), or :data:`ROBUST_COST`."""
        if self.kind == "gait":
            return "seed eq. 21"
        return ROBUST_COST if self.starts else SEED_COST

    def definition(self) -> dict:
        """What defines the problem, as a run folder records it (``run.json``): kind, design
        (as given, and :func:`aerobat.design.digest` of the validated design), the SHA-256 of
        the base settings, parameter names, bounds and weights."""
        settings_json = json.dumps(self.base, sort_keys=True)
        out = {
            "kind": self.kind,
            "design": self.design,
            "design_sha256": digest(load_design(self.design)),
            "settings_sha256": hashlib.sha256(settings_json.encode()).hexdigest(),
            "parameters": list(self.names),
            "lower": list(self.lower),
            "upper": list(self.upper),
            "weights": asdict(self.weights),
        }
        if self.starts:  # only then: the seed cost's run folders keep their identity
            out["cost"] = self.cost_name
            out["starts"] = [list(s) for s in self.starts]
        return out

    def legacy_definition(self) -> dict:
        """Values of :meth:`definition` that run folders written before recorded instead:
        ``design_sha256`` as :func:`aerobat.design.legacy_digest` (a resume accepts them)."""
        return {"design_sha256": legacy_digest(load_design(self.design))}

    def settings(self, x) -> Settings:
        """The rollout settings for a parameter vector x."""
        base = settings_from_dict(self.base, where="problem")
        x = [float(v) for v in x]
        if self.kind == "gait":
            fdc = {n: v for n, v in zip(self.names[:-1], x[:-1], strict=True)}
            return base.with_overrides(control={"fdc_ref_mm": fdc}, sim={"pitch_deg": x[-1]})
        if self.kind == "pitch":
            kc = tuple(x)
            if self.fdcs:
                by_name = dict(zip(self.names, x, strict=True))
                kc = tuple(by_name.get(f"kc_{n}", 0.0) for n in self.fdcs)
            return base.pitch_law(kc, base.control.pitch_ref_deg)
        raise ValueError(f"unknown problem kind {self.kind!r}: use 'gait' or 'pitch'")

    def evaluate(self, x) -> Evaluation:
        """Simulate and cost one parameter vector; failures get a finite penalty. With
        ``starts`` (the robust cost), the mean cost over the seed's start and each of them."""
        start = time.perf_counter()
        settings = self.settings(x)
        runs = [settings]
        if self.starts:
            from aerobat.disturbance import disturbed_settings

            runs += list(
                disturbed_settings(
                    settings, {f"start {i}": s for i, s in enumerate(self.starts)}
                ).values()
            )
        costs, statuses, reasons = [], [], []
        for run in runs:
            cost, status, reason = self._cost(run)
            costs.append(cost)
            statuses.append(status)
            reasons.append(reason)
        bad = [i for i, st in enumerate(statuses) if st != "ok"]
        return Evaluation(
            tuple(float(v) for v in x),
            float(np.mean(costs)),
            statuses[bad[0]] if bad else "ok",
            reasons[bad[0]] if bad else "",
            time.perf_counter() - start,
        )

    def _cost(self, settings: Settings) -> tuple[float, str, str]:
        """(cost, status, reason) of one rollout."""
        from aerobat.flight import simulate

        pitch_ref = None
        if self.kind == "pitch":
            pitch_ref = np.radians(settings.control.pitch_ref_deg)
        try:
            traj = simulate(self.design, settings)
        except ValueError as err:  # settings the design cannot assemble: a failed rollout
            return FAIL_PENALTY, "failed", str(err)
        cost = seed_cost(traj.data, self.weights, pitch_ref)
        if not traj.ok or not np.isfinite(cost):
            done = float(traj["t"][-1]) / settings.sim.t_end_s if traj["t"].size else 0.0
            cost = FAIL_PENALTY * (1.0 - 0.5 * done)
        return cost, traj.status, traj.reason


def _flight_step(d, base: Settings) -> float:
    """The step of every rollout, checked before any runs: a design that does not revolve at
    its FDC bounds or a ``sim.dt_s`` its rods cannot take is bad input, not a failed rollout.

    Raises
    ------
    DesignError
        (:func:`aerobat.sim.check_revolves`, :func:`aerobat.sim.resolve_step`).
    """
    from aerobat import sim as S

    S.check_revolves(d)
    return S.resolve_step(d, base)[0]


def gait_problem(design: str, base: Settings, weights: Weights | None = None) -> Problem:
    """Seed eq. 21: x = [l_ref (mm) for every FDC, θ_y (deg)], bounds: the design's FDC bounds
    and θ_y in [0°, 60°].

    Raises
    ------
    DesignError
        Before any rollout, for a design or step no rollout could fly (:func:`_flight_step`).
    """
    d = load_design(design)
    dt = _flight_step(d, base)
    names = (*d.fdcs, "pitch_deg")
    lower = (*(f.min_mm for f in d.fdcs.values()), 0.0)
    upper = (*(f.max_mm for f in d.fdcs.values()), 60.0)
    return Problem("gait", design, base.model_dump(), lower, upper, names, weights or Weights(), dt)


def pitch_problem(
    design: str,
    base: Settings,
    kc_bound_mm_per_deg: float = 1.0,
    weights: Weights | None = None,
    robust: bool = False,
) -> Problem:
    """Seed eq. 23: x = K_c (mm/deg) for every free FDC within ±kc_bound (the FDCs that
    shape the massed humerus or radius are held, K_c = 0: :func:`aerobat.sim.held_fdcs`);
    ``base`` carries l_ref,zp, θ_y and θ_y,ref. ``robust``: the cost averaged over the
    disturbed starts too (:data:`ROBUST_COST`).

    Raises
    ------
    DesignError
        Before any rollout, for a design or step no rollout could fly (:func:`_flight_step`),
        or a design with no free FDC (:func:`aerobat.sim.pitch_inputs`).
    """
    from aerobat import sim as S
    from aerobat.disturbance import DISTURBANCES

    d = load_design(design)
    S.pitch_inputs(d)
    dt = _flight_step(d, base)
    names = tuple(f"kc_{n}" for n in S.free_fdcs(d))
    n = len(names)
    return Problem(
        "pitch",
        design,
        base.model_dump(),
        (-kc_bound_mm_per_deg,) * n,
        (kc_bound_mm_per_deg,) * n,
        names,
        weights or Weights(),
        dt,
        tuple(DISTURBANCES.values()) if robust else (),
        tuple(d.fdcs),
    )


@dataclass(frozen=True)
class SphereProblem:
    """A cheap analytic problem with the :class:`Problem` interface: cost |x − centre|²
    (for testing evaluators and the optimiser without rollouts)."""

    centre: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    kind: str = "sphere"
    design: str = "-"
    base: dict = field(default_factory=dict)
    weights: Weights = field(default_factory=Weights)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"x{i}" for i in range(len(self.centre)))

    def definition(self) -> dict:
        """What defines the problem (see :meth:`Problem.definition`)."""
        return {
            "kind": self.kind,
            "centre": list(self.centre),
            "lower": list(self.lower),
            "upper": list(self.upper),
        }

    def evaluate(self, x) -> Evaluation:
        x = tuple(float(v) for v in x)
        if any(np.isnan(x)):
            return Evaluation(x, FAIL_PENALTY, "failed", "NaN parameter", 0.0)
        cost = float(np.sum((np.asarray(x) - np.asarray(self.centre)) ** 2))
        return Evaluation(x, cost, "ok", "", 0.0)
