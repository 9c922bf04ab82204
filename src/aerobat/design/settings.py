"""Simulation settings: physical parameters, forces, aerodynamics, control and numerics.

One validated, frozen object (pydantic) at the boundary; units in the key names, SI inside the
kernel. Every default is documented with its source; the seed's conditions are the defaults:
wind [−2, 0, 0] m/s, chord 20 cm, 10 Hz, KS offset −10 cm, robot at rest, nominal FDCs, open
loop. A TOML config file has the same sections as the classes below::

    [physical]  [planform]  [springs]  [aero]  [control]  [sim]
"""

from __future__ import annotations

import itertools
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import (
    BaseModel,
    Field,
    PositiveFloat,
    ValidationError,
    field_validator,
    model_validator,
)

from aerobat.design.schema import NESTED_TOO_DEEP, STRICT, DesignError, refuse_bool_numbers
from aerobat.files import input_problem


class _Section(BaseModel):
    model_config = STRICT  # every float finite, as in designs

    @model_validator(mode="before")
    @classmethod
    def _numbers_are_not_booleans(cls, data):
        return refuse_bool_numbers(cls, data)


class Physical(_Section):
    """Masses, inertias and geometry (research/aerobat-parameters.md §2, §4)."""

    g_m_s2: float = Field(9.81, gt=0, description="gravity")
    rho_kg_m3: float = Field(1.225, gt=0, description="air density (ISA sea level)")
    body_mass_kg: float = Field(0.016, gt=0, description="body; seed-era estimate 15–20 g")
    body_inertia_kgm2: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = Field(
        (5.0e-6, 2.5e-5, 2.5e-5),
        description=(
            "principal inertia in B: roll m r²/2 of a 16 g, r 25 mm cylinder (lab 2020); pitch "
            "and yaw calibrated by tools/calibrate_trim.py (its battery's place along the 100 mm "
            "body: 2.5e-6 all at the centre … 4.25e-5 half at each end; uniform 1.58e-5)"
        ),
    )
    humerus_mass_kg: float = Field(0.002, gt=0, description="humerus + membrane (lab 2021–22)")
    radius_mass_kg: float = Field(0.004, gt=0, description="radius + membrane (lab 2021–22)")
    chord_m: float = Field(
        0.20, gt=0, description="wing chord of the rectangular planform (seed §IV-A)"
    )
    ks_offset_x_m: float = Field(-0.10, description="KS plane along body x from the CoM (seed)")


class SegmentPlanform(_Section):
    """One segment's membrane (docs/model.md, Planform): leading- and trailing-edge offsets from
    the bone line along body x (+ forward, mm) at span stations (fractions of the segment's span
    from its pivot), piecewise linear in between."""

    span_fraction: tuple[float, ...] = Field(
        min_length=2, description="stations along the span, 0 (pivot) … 1 (segment end)"
    )
    leading_edge_mm: tuple[float, ...] = Field(
        min_length=2, description="leading edge at each station, mm ahead of the bone line"
    )
    trailing_edge_mm: tuple[float, ...] = Field(
        min_length=2, description="trailing edge at each station, mm ahead of the bone line"
    )

    @model_validator(mode="after")
    def _an_outline(self):
        """one value per station; the stations increase from 0 to 1; the trailing edge never
        lies ahead of the leading edge, and the membrane has an area"""
        f, le, te = self.span_fraction, self.leading_edge_mm, self.trailing_edge_mm
        if not len(f) == len(le) == len(te):
            raise ValueError(
                f"span_fraction, leading_edge_mm and trailing_edge_mm need one value per station; "
                f"got {len(f)}, {len(le)} and {len(te)}"
            )
        if f[0] != 0.0 or f[-1] != 1.0 or any(b <= a for a, b in itertools.pairwise(f)):
            raise ValueError(f"span_fraction {list(f)} must increase from 0 to 1")
        for fi, lei, tei in zip(f, le, te, strict=True):
            if tei > lei:
                raise ValueError(
                    f"at span fraction {fi:g} the trailing edge ({tei:g} mm) lies ahead of the "
                    f"leading edge ({lei:g} mm): the outline crosses itself"
                )
        if all(lei == tei for lei, tei in zip(le, te, strict=True)):
            raise ValueError("the membrane has no area (leading edge = trailing edge everywhere)")
        return self


#: the lab's membrane polygons (research/aerobat-parameters.md §2.1: mintashkim/Flapping-Wing-
#: UAV-PD-Control): stations y = 0, 50 mm (proximal) and 0, 8.5, 84, 132 mm (distal), taken as
#: fractions of each segment's span so they fit any design's humerus and radius
LAB_HUMERUS = SegmentPlanform(
    span_fraction=(0.0, 1.0), leading_edge_mm=(63.5, 76.5), trailing_edge_mm=(-95.6, -111.0)
)
LAB_RADIUS = SegmentPlanform(
    span_fraction=(0.0, 8.5 / 132.0, 84.0 / 132.0, 1.0),
    leading_edge_mm=(76.5, 80.7, 118.0, 101.0),
    trailing_edge_mm=(-111.0, -115.0, 17.05, 101.0),
)
#: leading edge of the seed's rectangle, as a fraction of its chord ahead of the bones, that
#: puts its area centroid where the lab's polygons put theirs: 0.5 + x̄/c̄ with x̄ = 10.45 mm
#: (the area centroid of both lab segments ahead of the bones) and c̄ = 131.4 mm (their area
#: over their span) — computed exactly by aerobat.planform (docs/model.md, Planform)
LAB_CENTROID_LE_FRACTION = 0.58
#: the default: calibrated by tools/calibrate_trim.py (tools/trim_calibration.json) so that the
#: seed's gait flies the seed's open-loop flight and trims near 33° in its own relative wind;
#: inside the lab's data (0.32–0.59), 0.05 c = 1 cm behind the lab centroid's placement
CALIBRATED_LE_FRACTION = 0.53


class Planform(_Section):
    """Where the membrane lies relative to the bones, and where the segment masses sit."""

    shape: Literal["rectangle", "lab", "custom"] = Field(
        "rectangle",
        description=(
            "rectangle: the seed's chord physical.chord_m on both segments, its leading edge "
            "leading_edge_fraction of the chord ahead of the bones; lab: the lab's polygons "
            "(research §2.1); custom: the humerus and radius outlines below"
        ),
    )
    leading_edge_fraction: float = Field(
        CALIBRATED_LE_FRACTION,
        ge=0.0,
        le=1.0,
        description=(
            "rectangle: leading edge ahead of the bones, fraction of the chord; calibrated by "
            "tools/calibrate_trim.py (0.58 would give the lab planform's area centroid; lab "
            "data: 64–118 mm ahead, 0.32–0.59 of 20 cm)"
        ),
    )
    humerus: SegmentPlanform | None = Field(
        None, description="the humerus's outline, with shape = 'custom' only"
    )
    radius: SegmentPlanform | None = Field(
        None, description="the radius's outline, with shape = 'custom' only"
    )
    mass_placement: Literal["bone", "membrane"] = Field(
        "bone",
        description=(
            "bone: each segment's CoM on its bone line, under the membrane's area centroid "
            "(as the lab's code); membrane: at the area centroid. The plate inertia about the "
            "CoM is the membrane's either way"
        ),
    )

    @model_validator(mode="after")
    def _outlines_for_custom_only(self):
        """shape 'custom' needs both outlines, and the other shapes take none"""
        given = self.humerus is not None or self.radius is not None
        if self.shape == "custom" and (self.humerus is None or self.radius is None):
            raise ValueError("shape 'custom' needs both [planform.humerus] and [planform.radius]")
        if self.shape != "custom" and given:
            raise ValueError(
                f"[planform.humerus]/[planform.radius] are used only with shape = 'custom' "
                f"(shape is {self.shape!r})"
            )
        return self

    def outlines_mm(self, chord_mm: float) -> tuple[SegmentPlanform, SegmentPlanform]:
        """(humerus, radius) outlines; the rectangle's from its chord (mm)."""
        if self.shape == "lab":
            return LAB_HUMERUS, LAB_RADIUS
        if self.shape == "custom":
            return self.humerus, self.radius
        le = self.leading_edge_fraction * chord_mm
        rect = SegmentPlanform(
            span_fraction=(0.0, 1.0),
            leading_edge_mm=(le, le),
            trailing_edge_mm=(le - chord_mm,) * 2,
        )
        return rect, rect


class Springs(_Section):
    """Joint torsion springs (seed u_i) and the rods (seed eq. 11)."""

    shoulder_k_nm_rad: float = Field(1e-3, ge=0, description="living-hinge stiffness (estimate)")
    shoulder_b_nms_rad: float = Field(1e-5, ge=0, description="living-hinge damping (estimate)")
    elbow_k_nm_rad: float = Field(1e-3, ge=0, description="living-hinge stiffness (estimate)")
    elbow_b_nms_rad: float = Field(1e-5, ge=0, description="living-hinge damping (estimate)")
    rod_k_n_m: float | None = Field(
        None,
        gt=0,
        description="rod stiffness for every rod; None: each rod's own k_n_m in the design",
    )
    rod_b_ns_m: float | None = Field(
        None,
        ge=0,
        description="rod damping for every rod; None: each rod's own b_ns_m in the design",
    )
    rod_stretch_limit_m: float = Field(
        0.01, gt=0, description="a rod stretched more than this fails the run"
    )


class Aero(_Section):
    """Strip-theory aerodynamics (seed eqs. 14–19)."""

    enabled: bool = Field(True, description="false: no aerodynamic force (a vacuum)")
    n_span: int = Field(10, ge=1, le=200, description="spanwise strips per segment")
    n_chord: int = Field(10, ge=1, le=200, description="chordwise strips per radius")
    chordwise: bool = Field(True, description="add the radius's chordwise strips (seed)")
    wind_m_s: tuple[float, float, float] = Field(
        (-2.0, 0.0, 0.0), description="true wind v_∞ in W (seed)"
    )
    scale: float = Field(1.0, ge=0, description="multiplies C_L and C_D (1: the seed's fits)")
    model: Literal["seed", "smooth"] = Field(
        "seed",
        description=(
            "the strip model: 'seed' as the seed and the lab's code (switches at v_t = 0 and "
            "v_n = 0), 'smooth' the same with those switches regularised over smooth_width_m_s "
            "(differentiable: docs/stability.md, The smooth strip model)"
        ),
    )
    smooth_width_m_s: float = Field(
        0.01,
        gt=0,
        le=1.0,
        description=(
            "width w of the smooth model's switches: |v| → √(v² + w²), sgn v → v/√(v² + w²) "
            "(docs/stability.md study); not used by the seed model"
        ),
    )


class Control(_Section):
    """Crank and FDC PD loops and the pitch stabiliser (seed eqs. 21–22)."""

    controller: Literal["open", "pitch", "attitude"] = Field(
        "open",
        description="open: constant l_ref = fdc_ref_mm; pitch: the stabiliser "
        "l_ref = l_ref,zp + K_c (θ_y,ref − θ_y) (seed eq. 22); attitude: per-wing l_ref from "
        "roll, pitch and the body rates (aerobat.control, docs/attitude.md)",
    )
    flap_hz: float = Field(
        10.0, ge=0, description="ω_ref / 2π (seed: 10 Hz); 0 holds the wings still"
    )
    kd1_1_s: float = Field(50.0, gt=0, description="crank speed gain: settles in ≈0.1 s")
    kp2_1_s2: float = Field(4.0e4, gt=0, description="FDC gain: ω_n = 200 rad/s")
    kd2_1_s: float = Field(400.0, ge=0, description="FDC damping: ζ = 1, tracks in ≈20 ms")
    fdc_ref_mm: dict[str, float] = Field(
        default_factory=dict, description="l_ref,zp by FDC name; missing ones at nominal"
    )
    kc_mm_per_deg: tuple[float, ...] | None = Field(
        None, description="K_c (mm of FDC per degree of pitch error), one per FDC; default 0"
    )
    pitch_ref_deg: float = Field(
        33.0, ge=-89, le=89, description="θ_y,ref, positive nose-down (seed: 33°)"
    )
    fdc_ref_right_mm: dict[str, float] | None = Field(
        None,
        description=(
            "the attitude law's l_ref,zp of the right wing by FDC name (None: the left wing's, "
            "fdc_ref_mm); the other controllers fly both wings at fdc_ref_mm"
        ),
    )
    attitude_gain: tuple[tuple[float, float, float, float, float, float], ...] | None = Field(
        None,
        description=(
            "the attitude law's K: one row per FDC of the left wing, then of the right (2 n_f "
            "rows), columns roll, pitch (mm/deg), roll rate, pitch rate, yaw rate (mm per "
            "deg/s), heading (mm/deg); a row of 5 (written before the heading column) reads "
            "as heading gain 0; default 0. Usually read from a gain file (aerobat.gains)"
        ),
    )
    roll_ref_deg: float = Field(
        0.0, ge=-89, le=89, description="φ_ref of the attitude law, positive right wing down"
    )
    yaw_rate_ref_rad_s: float = Field(
        0.0, ge=-50, le=50, description="r_ref of the attitude law (body z, positive nose left)"
    )
    heading_ref_deg: float = Field(
        0.0,
        ge=-180,
        le=180,
        description="ψ_ref of the attitude law: the heading (ZYX yaw, positive nose left from "
        "W x) it holds through its heading column; 0 is the heading a flight starts at",
    )

    @field_validator("attitude_gain", mode="before")
    @classmethod
    def _heading_column(cls, gain):
        """Rows of 5 (a gain written before the heading column) get heading gain 0."""
        if gain is None or isinstance(gain, str):
            return gain
        try:
            rows = [list(row) for row in gain]
        except TypeError:
            return gain
        return [[*row, 0.0] if len(row) == 5 else row for row in rows]


#: the seed's RK4 step, s, and the largest automatic one (aerobat.steps): a design whose rods
#: allow it flies at exactly this step (docs/performance.md, step-size study)
NOMINAL_DT_S = 1e-4


class Sim(_Section):
    """Numerics and initial conditions."""

    t_end_s: float = Field(1.0, gt=0, le=600, description="simulated time")
    dt_s: float | None = Field(
        None,
        gt=0,
        le=1e-2,
        description=(
            "RK4 step, s. None (the default): automatic, the largest 1e-4/k s (k whole) that "
            "the design's rods allow with a margin of 1.25 (aerobat.steps; 1e-4 s for mimic "
            "and ks7, docs/performance.md). A given step above the rods' limit is refused"
        ),
    )
    save_every: int = Field(
        10,
        ge=1,
        description=(
            "keep every k-th step; with the automatic step, every k-th step of 1e-4 s (the "
            "saved samples stay k × 1e-4 s apart whatever step the rods need)"
        ),
    )
    pitch_deg: float = Field(
        0.0,
        ge=-89,
        le=89,
        description="initial pitch θ_y, positive nose-down (the lab's convention: research §2.1)",
    )
    pitch_rate_rad_s: float = Field(
        0.0,
        ge=-50,
        le=50,
        description="initial pitch rate ω_y (body y, positive nose-down), rad/s: a kick",
    )
    roll_deg: float = Field(
        0.0,
        ge=-89,
        le=89,
        description="initial roll φ (ZYX, after the pitch), positive right wing down",
    )
    yaw_rate_rad_s: float = Field(
        0.0,
        ge=-50,
        le=50,
        description="initial yaw rate ω_z (body z, positive nose left), rad/s: a kick",
    )
    velocity_m_s: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description=(
            "initial body velocity ẋ_B (W), m/s: 0 starts from rest; a flight's own velocity "
            "starts it in flight (a disturbance of an orbit rather than a launch)"
        ),
    )
    gravity: bool = Field(True, description="false: no gravity")
    clamped: bool = Field(
        False,
        description=(
            "hold the body fixed at its initial attitude (a load cell, aerobat.loadcell): its "
            "six degrees of freedom removed, the wings flapping"
        ),
    )
    mirror_fast_path: bool = Field(
        True,
        description=(
            "while the state is exactly mirror-symmetric (longitudinal flight), compute one wing "
            "and mirror it: the same equations, about 1.6× faster (docs/performance.md)"
        ),
    )

    @model_validator(mode="after")
    def _at_least_one_step(self):
        """t_end_s is at least one step (dt_s, or the automatic step's bound)"""
        if self.dt_s is None and self.t_end_s < NOMINAL_DT_S:
            raise ValueError(
                f"t_end_s = {self.t_end_s} is shorter than the automatic step's bound "
                f"{NOMINAL_DT_S:g} s; simulate longer or give dt_s"
            )
        if self.dt_s is not None and self.t_end_s < self.dt_s:
            raise ValueError(
                f"t_end_s = {self.t_end_s} is shorter than one step dt_s = {self.dt_s}"
            )
        return self


class Settings(_Section):
    """Everything a flight needs besides the design; a config file has these sections."""

    physical: Physical = Physical()
    planform: Planform = Planform()
    springs: Springs = Springs()
    aero: Aero = Aero()
    control: Control = Control()
    sim: Sim = Sim()

    def with_overrides(self, **sections: dict) -> Settings:
        """A copy with some fields of some sections replaced (``sim={"t_end_s": 4}``)."""
        data = self.model_dump()
        for name, fields in sections.items():
            data[name].update({k: v for k, v in fields.items() if v is not None})
        return settings_from_dict(data, where="overrides")

    # The settings of each control law, built here and nowhere else (docs/architecture.md).

    def open_loop(self, fdc_ref_mm: dict[str, float] | None = None) -> Settings:
        """Constant l_ref: the gait ``fdc_ref_mm`` (None: this one's), no feedback."""
        return self.with_overrides(control={"controller": "open", "fdc_ref_mm": fdc_ref_mm})

    def pitch_law(self, kc_mm_per_deg, pitch_ref_deg: float) -> Settings:
        """The seed's pitch stabiliser (eq. 22): K_c (mm/deg, one per FDC) about θ_y,ref (deg)."""
        return self.with_overrides(
            control={
                "controller": "pitch",
                "kc_mm_per_deg": tuple(float(v) for v in kc_mm_per_deg),
                "pitch_ref_deg": float(pitch_ref_deg),
            }
        )

    def attitude_law(self, gain_mm, pitch_ref_deg: float) -> Settings:
        """The attitude law of gain (2 n_f, 5 or 6) (mm/deg, mm/(deg/s); ``control.
        attitude_gain``) about the reference pitch θ_y,ref (deg)."""
        return self.with_overrides(
            control={
                "controller": "attitude",
                "attitude_gain": tuple(tuple(float(v) for v in row) for row in gain_mm),
                "pitch_ref_deg": float(pitch_ref_deg),
            }
        )


def settings_from_dict(raw: dict, where: str = "<dict>") -> Settings:
    """Validate settings; raises DesignError naming the key, value and why."""
    try:
        return Settings.model_validate(raw)
    except ValidationError as err:
        first = err.errors()[0]
        key = ".".join(str(p) for p in first["loc"]) or "<top>"
        more = f" (and {err.error_count() - 1} more problems)" if err.error_count() > 1 else ""
        raise DesignError(
            f"{where}: key '{key}' = {first.get('input')!r}: {first['msg']}{more}"
        ) from None


def load_settings(path: str | Path | None) -> Settings:
    """Settings from a TOML file (None: the defaults)."""
    if path is None:
        return Settings()
    path = Path(path)
    why = input_problem(path, "config file")  # a FIFO would block the read
    if why is not None:
        raise DesignError(why)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DesignError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DesignError(f"{path}: cannot read the config file: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise DesignError(f"{path}: not valid TOML: {err}") from None
    except RecursionError:
        raise DesignError(f"{path}: {NESTED_TOO_DEEP}") from None
    return settings_from_dict(raw, where=str(path))
