"""The seed's gait as the analysis tests fly it (test_stability, test_wingbeat, test_pitchlaw)."""

from __future__ import annotations

from aerobat.design.settings import Settings

SEED_GAIT = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
# few strips: the same model, a cheaper kernel (the tests check properties, not the figures)
CHEAP = {"n_span": 4, "n_chord": 3}


def seed_gait_settings() -> Settings:
    """The seed's gait from θ_y = 33° on the shipped strips, smooth model: its open-loop orbit
    is the saddle at θ_y ≈ 7° (docs/stability.md). With :data:`CHEAP` strips the same gait dives
    to an orbit at θ_y ≈ 80–85°, next to the ZYX pitch's ±90° singularity, where the section's
    pitch passes 90° within the wingbeat: no test of agreement means anything there, and
    finding it takes a 140-wingbeat search that costs what the shipped strips save."""
    return Settings().with_overrides(
        aero={"model": "smooth"}, control={"fdc_ref_mm": SEED_GAIT}, sim={"pitch_deg": 33.0}
    )


def cheap_settings(**over) -> Settings:
    s = Settings().with_overrides(
        aero={**CHEAP, "model": "smooth"},
        control={"fdc_ref_mm": SEED_GAIT},
        sim={"pitch_deg": 33.0},
    )
    return s.with_overrides(**over) if over else s
