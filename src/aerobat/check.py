"""Everything that can be known about a design before it flies (``aerobat design check``).

- **Assembly**: a whole crank revolution at the nominal FDC lengths and at every low/nominal/
  high corner of the FDC bounds (3ⁿ for n FDCs), in the ``"rigid"`` system (the rods taken
  as rigid links, so their loops close too). The same sweeps decide whether a flight may start
  (:func:`aerobat.sim.check_revolves`): a corner that fails here is refused there.
- **Transmission angles**: the smallest of every loop (a rod's loop included, where the rod has
  a length), over those revolutions at 180 crank samples (:func:`aerobat.synthesis.
  transmission_angles`); a loop near 0° is near a lock or toggle point.
- **Rods**: each rod's stiffness and damping, the fastest mode it makes with the massed link it
  drives and the largest RK4 step that mode allows (:mod:`aerobat.steps`), the step a flight
  takes when none is given, and the step every mode allows.

The verdict (``ok``) fails on a design that does not assemble or revolve at its nominal FDCs, a
corner that does not revolve, a loop whose transmission angle falls below
:data:`MIN_TRANSMISSION_DEG`, or rods too stiff for any step above
:data:`aerobat.steps.MIN_DT_S`; each reason is a line of ``findings``. ``notes`` say what is
worth knowing but not wrong (an automatic step below 1e-4 s: the flight costs more steps).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from aerobat import sim as S
from aerobat import steps
from aerobat.design import Design, DesignError
from aerobat.design.settings import NOMINAL_DT_S, Settings
from aerobat.linkage import LinkageError, build
from aerobat.synthesis import transmission_angles

#: the smallest transmission angle a design may keep (the mimic fit's criterion,
#: docs/designs.md: mimic keeps 5.8°, ks7 7.4°): below it a small error in an FDC length or a
#: rod's give locks the loop
MIN_TRANSMISSION_DEG = 5.0
#: crank samples per revolution for the transmission angles (2°: their minima are at toggles)
CHECK_CRANK_POINTS = 180


@dataclass(frozen=True)
class LoopMargin:
    """A loop's smallest transmission angle over the revolutions that assemble.

    Attributes
    ----------
    name, closes_at : str
    kind : str
        ``"loop"`` (a KS loop) or ``"rod"`` (the loop a rod with a length closes).
    min_transmission_deg : float
    crank_deg : float
        Where in the revolution.
    fdc_mm : dict
        At which FDC setting.
    """

    name: str
    closes_at: str
    kind: str
    min_transmission_deg: float
    crank_deg: float
    fdc_mm: dict


@dataclass(frozen=True)
class DesignCheck:
    """The result of :func:`design_check` (its :meth:`to_json` keys)."""

    design: str
    fdcs: dict[str, dict[str, float]]
    nominal_ok: bool
    nominal_reason: str
    corners_total: int
    corners_ok: int
    failed_corners: list[dict]
    loops: list[LoopMargin]
    min_transmission_deg: float | None
    rods: list[steps.RodMode]
    max_stable_dt_s: float | None
    max_stable_dt_symmetric_s: float | None
    auto_dt_s: float | None
    findings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.findings

    def to_json(self) -> dict:
        """Keys: design, fdcs, corners_total, corners_ok, failed_corners (each its fdc_mm and
        reason), nominal_ok, nominal_reason, min_transmission_deg, loops, rods (name, k_n_m,
        b_ns_m, mode_hz, zeta, max_dt_s, symmetry, crank_deg, fdc_mm), max_stable_dt_s,
        max_stable_dt_symmetric_s, auto_dt_s, step_margin, min_dt_s, ok, findings, notes."""

        def finite(x):
            return None if x is None or not math.isfinite(x) else float(x)

        rods = []
        for r in self.rods:
            d = asdict(r)
            d.pop("own_mode")
            d["max_dt_s"] = finite(r.max_dt_s)
            rods.append(d)
        return {
            "design": self.design,
            "fdcs": self.fdcs,
            "corners_total": self.corners_total,
            "corners_ok": self.corners_ok,
            "failed_corners": self.failed_corners,
            "nominal_ok": self.nominal_ok,
            "nominal_reason": self.nominal_reason,
            "min_transmission_deg": self.min_transmission_deg,
            "loops": [asdict(lp) for lp in self.loops],
            "rods": rods,
            "max_stable_dt_s": finite(self.max_stable_dt_s),
            "max_stable_dt_symmetric_s": finite(self.max_stable_dt_symmetric_s),
            "auto_dt_s": self.auto_dt_s,
            "step_margin": steps.STEP_MARGIN,
            "min_dt_s": steps.MIN_DT_S,
            "ok": self.ok,
            "findings": self.findings,
            "notes": self.notes,
        }


def _mm(design: Design, fdc_m: np.ndarray) -> dict[str, float]:
    return {n: round(1e3 * float(v), 6) for n, v in zip(design.fdcs, fdc_m, strict=True)}


def _loop_kind(design: Design, joint: str) -> str:
    members = design.joints[joint]
    return (
        "rod"
        if any(design.links[m].kind == "rod" for m in members if m in design.links)
        else "loop"
    )


def _transmission(design: Design, sweeps: list[S.CornerSweep]) -> list[LoopMargin]:
    """Every rigid-system loop's smallest transmission angle over the settings that revolve."""
    rigid = build(design, "rigid")
    worst: dict[int, tuple[float, float, np.ndarray]] = {}
    for c in sweeps:
        crank, qs = rigid.sweep(c.fdc_m, points=CHECK_CRANK_POINTS)
        angles = transmission_angles(rigid, qs)
        for k in range(angles.shape[0]):
            i = int(np.argmin(angles[k]))
            if k not in worst or angles[k, i] < worst[k][0]:
                worst[k] = (float(angles[k, i]), float(crank[i]), c.fdc_m)
    return [
        LoopMargin(
            name=rigid.index.loops[k],
            closes_at=rigid.index.loop_joints[k],
            kind=_loop_kind(design, rigid.index.loop_joints[k]),
            min_transmission_deg=math.degrees(a),
            crank_deg=math.degrees(c) % 360.0,
            fdc_mm=_mm(design, f),
        )
        for k, (a, c, f) in sorted(worst.items())
    ]


def design_check(design: Design, settings: Settings | None = None) -> DesignCheck:
    """Check a design before it flies (module docstring).

    Parameters
    ----------
    design : Design
    settings : Settings, optional
        The masses, planform and springs the rods' modes depend on (default: the defaults).

    Returns
    -------
    DesignCheck
        Never raises for a design that loaded: what is wrong with it is in ``findings``.
    """
    settings = Settings() if settings is None else settings
    fdcs = {
        n: {"nominal_mm": f.nominal_mm, "min_mm": f.min_mm, "max_mm": f.max_mm}
        for n, f in design.fdcs.items()
    }
    total = len(S.fdc_corners(design))
    findings: list[str] = []
    notes: list[str] = []
    empty = dict(
        design=design.name,
        fdcs=fdcs,
        corners_total=total,
        loops=[],
        min_transmission_deg=None,
        rods=[],
        max_stable_dt_s=None,
        max_stable_dt_symmetric_s=None,
        auto_dt_s=None,
    )
    try:
        nominal, corners = S.corner_sweeps(design)
    except LinkageError as err:  # the [assembly] guess does not close at the reference crank
        why = str(err)
        return DesignCheck(
            **empty,
            nominal_ok=False,
            nominal_reason=why,
            corners_ok=0,
            failed_corners=[],
            findings=[f"it does not assemble at its nominal FDC lengths: {why}"],
        )
    failed = [{"fdc_mm": _mm(design, c.fdc_m), "reason": c.error} for c in corners if not c.ok]
    if not nominal.ok:
        findings.append(f"it does not revolve at its nominal FDC lengths: {nominal.error}")
    if failed:
        findings.append(
            f"{len(failed)} of {total} low/nominal/high FDC corners do not revolve (narrow the "
            "FDC bounds of failed_corners)"
        )
    revolving = [c for c in corners if c.ok]
    if nominal.ok and not any(np.array_equal(c.fdc_m, nominal.fdc_m) for c in revolving):
        revolving.append(nominal)
    loops = _transmission(design, revolving) if revolving else []
    min_t = min((lp.min_transmission_deg for lp in loops), default=None)
    for lp in loops:
        if lp.min_transmission_deg < MIN_TRANSMISSION_DEG:
            findings.append(
                f"{lp.kind} {lp.name} (closing at {lp.closes_at}) comes within "
                f"{lp.min_transmission_deg:.2f}° of a lock/toggle point near crank "
                f"{lp.crank_deg:.0f}° with {lp.fdc_mm} mm (at least {MIN_TRANSMISSION_DEG:g}°)"
            )
    try:
        limit = S.step_limit(design, settings)
    except (DesignError, LinkageError) as err:
        findings.append(f"its rods cannot be analysed: {err}")
        return DesignCheck(
            **{**empty, "loops": loops, "min_transmission_deg": min_t},
            nominal_ok=nominal.ok,
            nominal_reason=nominal.error,
            corners_ok=total - len(failed),
            failed_corners=failed,
            findings=findings,
            notes=notes,
        )
    auto = None
    if limit.rods:
        try:
            auto, _ = steps.resolve_step(limit, None, 1, design.name)
        except DesignError as err:
            findings.append(str(err))
        worst = limit.limiting
        if auto is not None and auto < NOMINAL_DT_S:
            how = (
                "an overdamped mode's rate is the rod's damping over the wing's inertia: less "
                "b_ns_m lets it take a longer step"
                if worst.zeta > 0.95
                else "its frequency falls as √k: a softer k_n_m lets it take a longer step"
            )
            notes.append(
                f"the automatic step is {auto:.3g} s ({round(NOMINAL_DT_S / auto)} steps per "
                f"{NOMINAL_DT_S:g} s): {worst.describe()}, which RK4 takes up to "
                f"{worst.max_dt_s:.3g} s (margin {steps.STEP_MARGIN:g}); {how}"
            )
    else:
        notes.append("no FDC setting revolves: the rods' modes were not analysed")
    return DesignCheck(
        design=design.name,
        fdcs=fdcs,
        nominal_ok=nominal.ok,
        nominal_reason=nominal.error,
        corners_total=total,
        corners_ok=total - len(failed),
        failed_corners=failed,
        loops=loops,
        min_transmission_deg=min_t,
        rods=list(limit.rods),
        max_stable_dt_s=limit.max_stable_dt_s if limit.rods else None,
        max_stable_dt_symmetric_s=limit.max_stable_dt_symmetric_s if limit.rods else None,
        auto_dt_s=auto,
        findings=findings,
        notes=notes,
    )
