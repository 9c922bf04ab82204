"""Print a design's provenance table (markdown): every number with its unit and source.

.venv/bin/python tools/design_table.py mimic >> docs/designs.md
"""

from __future__ import annotations

import sys

from aerobat.design import load_design


def table(name: str) -> str:
    d = load_design(name)
    rows = ["| quantity | value | source |", "|---|---|---|"]
    for n, v in d.lengths.items():
        rows.append(f"| length {n} | {v.value_mm:.4f} mm | {v.source} |")
    for n, f in d.fdcs.items():
        src = ""
        if f.source_min_mm is not None:
            src = f" (source bounds {f.source_min_mm:g}–{f.source_max_mm:g} mm)"
        rows.append(
            f"| FDC {n} | nominal {f.nominal_mm:g} mm, bounds {f.min_mm:g}–{f.max_mm:g} mm{src} "
            f"| {f.source}; bounds: {f.bounds_source} |"
        )
    for n, s in d.stationary.items():
        rows.append(f"| stationary {n} | ({s.y_mm:.3f}, {s.z_mm:.3f}) mm | {s.source} |")
    for n, link in d.links.items():
        dirs = [
            f"{p}: " + ", ".join(f"{ln}@{phi:.2f}°" for ln, phi in segs)
            for p, segs in link.points.items()
            if segs
        ]
        rows.append(f"| link {n} ({link.angle}, {link.kind}) | {'; '.join(dirs)} | {link.source} |")
    for c in d.cranks:
        rows.append(f"| crank {c.link} at {c.joint} | phase {c.phase_deg:.3f}° | {c.source} |")
    rows.append(f"| assembly | crank {d.assembly.crank_deg:g}° | {d.assembly.source} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    for name in sys.argv[1:] or ["mimic"]:
        print(f"### {name}\n\n{table(name)}")
