"""Simulation settings: physical parameters, forces, aerodynamics, control and numerics.

One validated, frozen object (pydantic) at the boundary; units in the key names, SI inside the
kernel. Every default is documented with its source; the seed's conditions are the defaults:
wind [−2, 0, 0] m/s, chord 20 cm, 10 Hz, KS offset −10 cm, robot at rest, nominal FDCs, open
loop. A TOML config file has the same sections as the classes below::

    [physical]  [springs]  [aero]  [control]  [sim]
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, ValidationError, model_validator

from aerobat.design.schema import DesignError


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Physical(_Section):
    """Masses, inertias and geometry (research/aerobat-parameters.md §2, §4)."""

    g_m_s2: float = Field(9.81, gt=0, description="gravity")
    rho_kg_m3: float = Field(1.225, gt=0, description="air density (ISA sea level)")
    body_mass_kg: float = Field(0.016, gt=0, description="body; seed-era estimate 15–20 g")
    body_inertia_kgm2: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = Field(
        (5.0e-6, 1.58e-5, 1.58e-5),
        description="principal inertia in B: a 16 g cylinder, r 25 mm, length 100 mm (lab 2020)",
    )
    humerus_mass_kg: float = Field(0.002, gt=0, description="humerus + membrane (lab 2021–22)")
    radius_mass_kg: float = Field(0.004, gt=0, description="radius + membrane (lab 2021–22)")
    chord_m: float = Field(0.20, gt=0, description="wing chord (seed §IV-A)")
    ks_offset_x_m: float = Field(-0.10, description="KS plane along body x from the CoM (seed)")
    com_chord_fraction: float = Field(
        0.5, ge=0, le=1, description="segment CoM behind the link, fraction of the chord (plate)"
    )


class Springs(_Section):
    """Joint torsion springs (seed u_i) and the rods (seed eq. 11)."""

    shoulder_k_nm_rad: float = Field(1e-3, ge=0, description="living-hinge stiffness (estimate)")
    shoulder_b_nms_rad: float = Field(1e-5, ge=0)
    elbow_k_nm_rad: float = Field(1e-3, ge=0)
    elbow_b_nms_rad: float = Field(1e-5, ge=0)
    rod_k_n_m: float = Field(
        3.0e4, gt=0, description="rod stiffness: wing modes well above 5× the flapping rate"
    )
    rod_b_ns_m: float = Field(
        5.0, ge=0, description="rod damping: ζ ≈ 0.1 (humerus); stable at dt 1e-4, both designs"
    )
    rod_stretch_limit_m: float = Field(
        0.01, gt=0, description="a rod stretched more than this fails the run"
    )


class Aero(_Section):
    """Strip-theory aerodynamics (seed eqs. 14–19)."""

    enabled: bool = True
    n_span: int = Field(10, ge=1, le=200, description="spanwise strips per segment")
    n_chord: int = Field(10, ge=1, le=200, description="chordwise strips per radius")
    chordwise: bool = Field(True, description="add the radius's chordwise strips (seed)")
    wind_m_s: tuple[float, float, float] = Field(
        (-2.0, 0.0, 0.0), description="true wind v_∞ in W (seed)"
    )
    scale: float = Field(1.0, ge=0, description="multiplies C_L and C_D (1: the seed's fits)")


class Control(_Section):
    """Crank and FDC PD loops and the pitch stabiliser (seed eqs. 21–22)."""

    controller: Literal["open", "pitch"] = "open"
    flap_hz: float = Field(10.0, gt=0, description="ω_ref / 2π (seed: 10 Hz)")
    kd1_1_s: float = Field(50.0, gt=0, description="crank speed gain: settles in ≈0.1 s")
    kp2_1_s2: float = Field(4.0e4, gt=0, description="FDC gain: ω_n = 200 rad/s")
    kd2_1_s: float = Field(400.0, ge=0, description="FDC damping: ζ = 1, tracks in ≈20 ms")
    fdc_ref_mm: dict[str, float] = Field(
        default_factory=dict, description="l_ref,zp by FDC name; missing ones at nominal"
    )
    kc_mm_per_deg: tuple[float, ...] | None = Field(
        None, description="K_c (mm of FDC per degree of pitch error), one per FDC; default 0"
    )
    pitch_ref_deg: float = Field(33.0, description="θ_y,ref (seed: 33°)")


class Sim(_Section):
    """Numerics and initial conditions."""

    t_end_s: float = Field(1.0, gt=0, le=600)
    dt_s: float = Field(1e-4, gt=0, le=1e-2, description="RK4 step (docs/performance.md study)")
    save_every: int = Field(10, ge=1, description="keep every k-th step")
    pitch_deg: float = Field(0.0, ge=-89, le=89, description="initial pitch θ_y, nose up")
    gravity: bool = True
    mirror_fast_path: bool = Field(
        True,
        description=(
            "while the state is exactly mirror-symmetric (longitudinal flight), compute one wing "
            "and mirror it: the same equations, about 1.6× faster (docs/performance.md)"
        ),
    )

    @model_validator(mode="after")
    def _at_least_one_step(self):
        if self.t_end_s < self.dt_s:
            raise ValueError(
                f"t_end_s = {self.t_end_s} is shorter than one step dt_s = {self.dt_s}"
            )
        return self


class Settings(_Section):
    physical: Physical = Physical()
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
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DesignError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DesignError(f"{path}: cannot read the config file: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise DesignError(f"{path}: not valid TOML: {err}") from None
    return settings_from_dict(raw, where=str(path))
