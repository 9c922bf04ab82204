"""Attitude-law gains as data: the JSON gain file of ``aerobat synthesize attitude`` and
``simulate --controller attitude --gains F`` (docs/attitude.md).

A gain file names what it belongs to, so that a gain cannot be flown on the wrong robot::

    {
      "kind": "aerobat attitude gain",
      "design": "mimic",
      "design_sha256": "…",                      # aerobat.design.digest (or the legacy one)
      "states": ["roll", "pitch", "roll rate", "pitch rate", "yaw rate", "heading"],
      "units": ["mm/deg", "mm/deg", "mm/(deg/s)", "mm/(deg/s)", "mm/(deg/s)", "mm/deg"],
      "inputs": ["l3b left", …, "l10b left", "l3b right", …, "l10b right"],
      "gain": [[…6 numbers…], …2 n_f rows…],      # l_ref,w = l_ref,zp + K (e_ref − e)
      "reference": {"roll_deg": 0.0, "pitch_deg": 33.1, "yaw_rate_rad_s": 0.0,
                    "heading_deg": 0.0},
      "fdc_ref_mm": {"l3b": 7.8, …},              # the gait it was designed about (optional)
      "synthesis": {…}                            # how it was made (optional, not read)
    }

:func:`load_gains` validates every field against the design and raises
:class:`~aerobat.design.DesignError` (a ValueError) in one line naming the file, the key and
the way out. A file written before the heading column (five states, no "heading") is read
with heading gain 0: it flies as it did, bit for bit.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aerobat.design import Design, DesignError, digest, digest_matches
from aerobat.design.settings import Settings
from aerobat.sim import ATTITUDE_STATES, ATTITUDE_STATES_V1, ATTITUDE_UNITS, with_heading_column

KIND = "aerobat attitude gain"


def design_sha256(design: Design) -> str:
    """The design's digest, :func:`aerobat.design.digest` (as every results file records it)."""
    return digest(design)


def gain_inputs(fdc_names) -> list[str]:
    """The gain's rows: each FDC of the left wing, then of the right ("l3b left", …)."""
    return [f"{n} {side}" for side in ("left", "right") for n in fdc_names]


@dataclass(frozen=True)
class AttitudeGains:
    """The attitude law's gain K (2 n_f × 6, :data:`aerobat.sim.ATTITUDE_UNITS`) and its
    reference.

    Attributes
    ----------
    design, design_sha256 : str
    fdc_names : tuple of str
    gain_mm : (2 n_f, 6) array
        Rows :func:`gain_inputs`, columns :data:`aerobat.sim.ATTITUDE_STATES`.
    roll_ref_deg, pitch_ref_deg, yaw_rate_ref_rad_s, heading_ref_deg : float
    fdc_ref_mm : dict or None
        The gait (l_ref,zp, both wings) the gain was designed about.
    synthesis : dict
        How it was made (free form; written, not read).
    """

    design: str
    design_sha256: str
    fdc_names: tuple[str, ...]
    gain_mm: np.ndarray
    roll_ref_deg: float = 0.0
    pitch_ref_deg: float = 33.0
    yaw_rate_ref_rad_s: float = 0.0
    heading_ref_deg: float = 0.0
    fdc_ref_mm: dict | None = None
    synthesis: dict = field(default_factory=dict)

    @classmethod
    def from_pitch(
        cls, design: Design, kc_mm_per_deg, pitch_ref_deg: float, fdc_ref_mm: dict | None = None
    ) -> AttitudeGains:
        """The seed's pitch law as an attitude gain: both wings, the pitch column K_c."""
        n_f = len(design.fdcs)
        k = np.zeros((2 * n_f, len(ATTITUDE_STATES)))
        kc = np.asarray(kc_mm_per_deg, float)
        k[:n_f, 1] = kc
        k[n_f:, 1] = kc
        return cls(
            design.name,
            design_sha256(design),
            tuple(design.fdcs),
            k,
            pitch_ref_deg=float(pitch_ref_deg),
            fdc_ref_mm=fdc_ref_mm,
        )

    def to_json(self) -> dict:
        return {
            "kind": KIND,
            "design": self.design,
            "design_sha256": self.design_sha256,
            "states": list(ATTITUDE_STATES),
            "units": list(ATTITUDE_UNITS),
            "inputs": gain_inputs(self.fdc_names),
            "gain": np.asarray(self.gain_mm, float).tolist(),
            "reference": {
                "roll_deg": self.roll_ref_deg,
                "pitch_deg": self.pitch_ref_deg,
                "yaw_rate_rad_s": self.yaw_rate_ref_rad_s,
                "heading_deg": self.heading_ref_deg,
            },
            "fdc_ref_mm": dict(self.fdc_ref_mm or {}),  # {}: every FDC at its nominal length
            "synthesis": self.synthesis,
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=2) + "\n", encoding="utf-8")
        tmp.replace(path)
        return path

    def apply(self, settings: Settings) -> Settings:
        """The settings flying this gain: controller attitude, its gain and references, and its
        gait where the settings name no other FDC reference."""
        control = {
            "roll_ref_deg": self.roll_ref_deg,
            "yaw_rate_ref_rad_s": self.yaw_rate_ref_rad_s,
            "heading_ref_deg": self.heading_ref_deg,
        }
        if self.fdc_ref_mm:
            control["fdc_ref_mm"] = {**self.fdc_ref_mm, **settings.control.fdc_ref_mm}
        law = settings.attitude_law(self.gain_mm, self.pitch_ref_deg)
        return law.with_overrides(control=control)


def _finite(where: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DesignError(f"{where}: '{key}' = {value!r} is not a finite number")
    return float(value)


#: the largest |K| a gain file may hold, mm/deg or mm/(deg/s): an FDC travels millimetres, so
#: 100 mm per degree is far past saturation (1e300 was flown, status ok)
MAX_GAIN_MM_PER_DEG = 100.0


def gains_from_json(raw, design: Design, where: str = "<gain>") -> AttitudeGains:
    """Validate a gain file's content against ``design`` (module docstring)."""
    if not isinstance(raw, dict) or raw.get("kind") != KIND:
        raise DesignError(
            f"{where}: not an attitude gain file (its 'kind' must be {KIND!r}: write one with "
            "aerobat synthesize attitude)"
        )
    names = tuple(design.fdcs)
    if raw.get("design") != design.name:
        raise DesignError(
            f"{where}: the gain is for design {raw.get('design')!r}, not {design.name!r}: "
            f"synthesize one for {design.name} (aerobat synthesize attitude --design "
            f"{design.name})"
        )
    again = f"synthesize the gain again (aerobat synthesize attitude --design {design.name})"
    for key in ("design_sha256", "reference", "fdc_ref_mm"):
        if key not in raw:  # else the law flies a default reference or gait: issue 28 item 5
            raise DesignError(
                f"{where}: no '{key}' (a gain file records the design's digest, the law's "
                f"reference and the FDC references it was designed about): {again}"
            )
    # a gain file written before aerobat.design.digest carries the legacy digest: still read
    recorded = raw.get("design_sha256")
    if not digest_matches(recorded, design):
        raise DesignError(
            f"{where}: 'design_sha256' does not match design {design.name} as loaded (the "
            "design changed since the gain was made): synthesize the gain again"
        )
    states = list(raw.get("states", []))
    if states not in (list(ATTITUDE_STATES), list(ATTITUDE_STATES_V1)):
        raise DesignError(
            f"{where}: 'states' = {raw.get('states')!r}; the attitude law measures "
            f"{list(ATTITUDE_STATES)} in this order (a file of before the heading column: "
            f"{list(ATTITUDE_STATES_V1)})"
        )
    n_states = len(states)
    units = list(ATTITUDE_UNITS[:n_states])
    if "units" in raw and list(raw["units"]) != units:
        raise DesignError(f"{where}: 'units' = {raw['units']!r}; the gain's columns are in {units}")
    inputs = gain_inputs(names)
    if list(raw.get("inputs", [])) != inputs:
        raise DesignError(
            f"{where}: 'inputs' = {raw.get('inputs')!r}; design {design.name}'s per-wing FDC "
            f"references are {inputs}"
        )
    gain = raw.get("gain")
    rows = len(gain) if isinstance(gain, list) else None
    if rows != len(inputs) or not all(isinstance(r, list) and len(r) == n_states for r in gain):
        if rows is None:
            got = f"a {type(gain).__name__}"
        else:
            cols = sorted({len(r) if isinstance(r, list) else 0 for r in gain})
            got = f"{rows} rows of {'/'.join(map(str, cols)) or 0} columns"
        raise DesignError(
            f"{where}: 'gain' must be {len(inputs)} rows (inputs) of {n_states} "
            f"columns (states); got {got}"
        )
    k = np.array(
        [
            [_finite(where, f"gain[{i}][{j}]", v) for j, v in enumerate(row)]
            for i, row in enumerate(gain)
        ]
    )
    k = with_heading_column(k)
    ref = raw["reference"]
    if not isinstance(ref, dict) or not {"roll_deg", "pitch_deg", "yaw_rate_rad_s"} <= set(ref):
        raise DesignError(
            f"{where}: 'reference' = {ref!r} must be a table of roll_deg, pitch_deg and "
            f"yaw_rate_rad_s (and heading_deg): {again}"
        )
    unknown = sorted(set(ref) - {"roll_deg", "pitch_deg", "yaw_rate_rad_s", "heading_deg"})
    if unknown:
        raise DesignError(
            f"{where}: 'reference' has unknown keys {unknown}; known: roll_deg, pitch_deg, "
            "yaw_rate_rad_s, heading_deg"
        )
    vals = {k_: _finite(where, f"reference.{k_}", v) for k_, v in ref.items()}
    for key in ("roll_deg", "pitch_deg"):
        if abs(vals.get(key, 0.0)) > 89.0:
            raise DesignError(f"{where}: 'reference.{key}' = {vals[key]:g} is outside ±89°")
    if abs(vals.get("heading_deg", 0.0)) > 180.0:
        raise DesignError(
            f"{where}: 'reference.heading_deg' = {vals['heading_deg']:g} is outside ±180°"
        )
    fdc_ref = raw["fdc_ref_mm"]
    if not isinstance(fdc_ref, dict) or set(fdc_ref) - set(names):
        raise DesignError(
            f"{where}: 'fdc_ref_mm' = {fdc_ref!r} must name FDCs of {design.name} "
            f"({', '.join(names)}; one not named flies at its nominal length)"
        )
    fdc_ref = {n: _finite(where, f"fdc_ref_mm.{n}", v) for n, v in fdc_ref.items()}
    for n, v in fdc_ref.items():
        f = design.fdcs[n]
        if not f.min_mm <= v <= f.max_mm:
            raise DesignError(
                f"{where}: 'fdc_ref_mm.{n}' = {v:g} mm is outside FDC {n}'s bounds "
                f"[{f.min_mm:g}, {f.max_mm:g}] mm: {again}"
            )
    if np.max(np.abs(k), initial=0.0) > MAX_GAIN_MM_PER_DEG:
        i, j = np.unravel_index(np.argmax(np.abs(k)), k.shape)
        raise DesignError(
            f"{where}: 'gain[{i}][{j}]' = {k[i, j]:g}: above {MAX_GAIN_MM_PER_DEG:g} mm per deg "
            f"(or per deg/s) — a gain that moves an FDC metres per degree: {again}"
        )
    return AttitudeGains(
        design.name,
        design_sha256(design),
        names,
        k,
        roll_ref_deg=vals.get("roll_deg", 0.0),
        pitch_ref_deg=vals["pitch_deg"],
        yaw_rate_ref_rad_s=vals.get("yaw_rate_rad_s", 0.0),
        heading_ref_deg=vals.get("heading_deg", 0.0),
        fdc_ref_mm=fdc_ref,
        synthesis=raw.get("synthesis") or {},
    )


def load_gains(path: str | Path, design: Design) -> AttitudeGains:
    """Read and validate a gain file (raises DesignError naming the problem)."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DesignError(f"{path}: no such gain file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DesignError(f"{path}: cannot read the gain file: {err}") from None
    except json.JSONDecodeError as err:
        raise DesignError(f"{path}: not valid JSON: {err}") from None
    return gains_from_json(raw, design, where=str(path))
