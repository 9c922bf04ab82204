"""Kinetic-sculpture (KS) designs as data: the TOML schema and its validation.

A design is a planar closed-chain linkage in the body y–z plane (the *KS plane*; KS x = body +y,
outward for the left wing, KS y = body +z, up). It is described, not computed: this module knows
nothing of the solver (DESIGN.md §3).

Schema (every number carries its unit in the key and a ``source`` note)::

    [design]      name, description, reference (citation)
    [lengths.NAME]    value_mm, source                       constant sub-lengths
    [fdcs.NAME]       nominal_mm, min_mm, max_mm, source     feedback-driven components
    [stationary.J]    y_mm, z_mm, source                     joints fixed in the body
    [links.NAME]      angle (coordinate name), kind, points, source
                      points.J = [[LENGTH, direction_deg], ...]   in the link frame
    [joints]          J = [MEMBER, MEMBER, ...]    revolute joints; "ground" is the body
    [[loops]]         name, closes_at                 the joint where two chains meet (seed eq. 2)
    [[cranks]]        link, joint, phase_deg          the first crank is the input (phase 0)
    [assembly]        crank_deg, guess_deg = {angle: deg}    the branch to start from
    [wing]            humerus, radius, tip              links whose angles are shoulder/elbow
    [[rods]]          name, ks_link, ks_point, massed_link, massed_point, link
    [reference]       source, fdc_ref_mm = {FDC: mm}, pitch_deg          optional: a published
                      gait of this design and what it did (mean_velocity_m_s, kc_mm_per_deg,
                      settling_s), sources = {field: source}

A point's position in its link frame is the sum of its segments, each a sub-length times the unit
vector at ``direction_deg`` from the link's x axis: ``r = sum_k l_k [cos phi_k, sin phi_k]``. So
every point is linear in the sub-lengths, which keeps FDC derivatives exact and cheap. A link's
absolute angle (its coordinate, named by ``angle``) is measured from the KS x axis (body y), as
the seed's θ_i.

Link kinds: ``ks`` links form the massless KS (seed §III-A); ``rod`` links stand for the rods
(seed L4, L11) when they are taken as rigid; ``massed`` links are the massed humerus and radius
(seed L5, L12) that follow the KS through the rods. ``ks7`` has no rods: its humerus and radius are
KS links, and its rods couple them to massed copies with zero rest length.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

GROUND = "ground"

Name = Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]


#: the configuration of every model of a design and of the settings (aerobat.design.settings):
#: unknown keys refused, frozen, and every float finite — NaN and ±inf are refused wherever they
#: appear (nested tuples, lists and dicts included), naming the key, before anything runs on them
STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _Frozen(BaseModel):
    model_config = STRICT


class DesignInfo(_Frozen):
    name: Name
    description: str = ""
    reference: str = ""


class Length(_Frozen):
    """A constant sub-length. Offsets may be negative (a point on the other side of an axis)."""

    value_mm: float
    source: str = Field(min_length=1)


class FDC(_Frozen):
    """A feedback-driven component: a sub-length the controller can change within bounds."""

    nominal_mm: float = Field(gt=0)
    min_mm: float = Field(gt=0)
    max_mm: float = Field(gt=0)
    source: str = Field(min_length=1)
    source_min_mm: float | None = None
    source_max_mm: float | None = None
    bounds_source: str = ""


class Stationary(_Frozen):
    """A joint fixed in the body, in the KS plane (body y, body z)."""

    y_mm: float
    z_mm: float
    source: str = Field(min_length=1)


class Link(_Frozen):
    angle: Name
    kind: Literal["ks", "rod", "massed"] = "ks"
    points: dict[Name, list[tuple[Name, float]]]
    source: str = Field(min_length=1)

    @field_validator("points")
    @classmethod
    def _at_least_two_points(cls, points):
        if len(points) < 2:
            raise ValueError(f"a link needs at least two points, got {sorted(points)}")
        return points


class Loop(_Frozen):
    name: Name
    closes_at: Name


class Crank(_Frozen):
    link: Name
    joint: Name
    phase_deg: float = 0.0
    source: str = ""


class Assembly(_Frozen):
    crank_deg: float
    guess_deg: dict[Name, float]
    source: str = ""


class Wing(_Frozen):
    humerus: Name
    radius: Name
    tip: Name


#: a rod's default stiffness and damping (seed eq. 11; docs/designs.md, docs/performance.md):
#: stiff enough that the massed wing follows the KS within a few degrees on the clamped bench
#: (the fit keeps every rod's lever r sin γ ≥ 3.2 mm, so its torsional stiffness k (r sin γ)² is
#: ≥ 10 N·m/rad), damped to ζ ≈ 0.5 on the fastest wing mode, which stays at |λ| dt ≈ 1.7 for
#: RK4 at dt = 1e-4 s; research §4 gives 16–65 N·s/m for the damping
ROD_K_N_M = 1.0e6
ROD_B_NS_M = 60.0


class Rod(_Frozen):
    name: Name
    ks_link: Name
    ks_point: Name
    massed_link: Name
    massed_point: Name
    link: Name | None = None
    k_n_m: float = Field(ROD_K_N_M, gt=0)
    b_ns_m: float = Field(ROD_B_NS_M, ge=0)
    source: str = ""


class Reference(_Frozen):
    """A published result of this design: the gait (constant FDC references and initial pitch)
    a paper reports and what it did with it. A paper's numbers are data of the design they
    describe (DESIGN.md §2): the pipeline flies this gait and prints these numbers beside its
    own where a design has a reference, and nowhere else.

    Every number has a source: ``sources[field]`` where given, else ``source``.
    """

    source: str = Field(min_length=1, description="the citation every number comes from")
    fdc_ref_mm: dict[Name, float] = Field(
        description="the published gait: l_ref by FDC name, mm, within the FDC's bounds"
    )
    pitch_deg: float = Field(
        ge=-89, le=89, description="its initial (and reference) pitch θ_y, deg, nose-down"
    )
    mean_velocity_m_s: tuple[float, float, float] | None = Field(
        None, description="the gait's mean body velocity in flight, m/s, W"
    )
    kc_mm_per_deg: dict[Name, float] | None = Field(
        None, description="the published pitch-stabiliser gain K_c by FDC name, mm/deg"
    )
    settling_s: float | None = Field(
        None, gt=0, description="the published closed-loop settling time, s"
    )
    sources: dict[Name, str] = Field(
        default_factory=dict, description="a field's own source, where it differs from source"
    )

    def source_of(self, field: str) -> str:
        """The source of a field's numbers."""
        return self.sources.get(field, self.source)


#: the fields of a reference that hold numbers (the keys ``sources`` may name)
REFERENCE_NUMBERS = ("fdc_ref_mm", "pitch_deg", "mean_velocity_m_s", "kc_mm_per_deg", "settling_s")


class Design(_Frozen):
    """A validated KS design (see the module docstring for the schema)."""

    design: DesignInfo
    lengths: dict[Name, Length] = Field(default_factory=dict)
    fdcs: dict[Name, FDC] = Field(default_factory=dict)
    stationary: dict[Name, Stationary]
    links: dict[Name, Link]
    joints: dict[Name, list[Name]]
    loops: list[Loop]
    cranks: list[Crank] = Field(min_length=1, max_length=2)
    assembly: Assembly
    wing: Wing
    rods: list[Rod] = Field(default_factory=list)
    reference: Reference | None = None

    @property
    def name(self) -> str:
        return self.design.name

    @property
    def fdc_names(self) -> list[str]:
        return list(self.fdcs)

    def links_of(self, system: str) -> list[str]:
        """Link names of a system: ``"ks"`` (massless KS) or ``"rigid"`` (all links, rods rigid)."""
        if system == "ks":
            return [n for n, link in self.links.items() if link.kind == "ks"]
        if system == "rigid":
            return list(self.links)
        raise ValueError(f"unknown linkage system {system!r}; use 'ks' or 'rigid'")

    def loops_of(self, system: str) -> list[Loop]:
        """The loops whose closing joint joins links of ``system`` only."""
        names = set(self.links_of(system)) | {GROUND}
        return [lp for lp in self.loops if set(self.joints[lp.closes_at]) <= names]


class DesignError(ValueError):
    """A design file that cannot be used; the message names file, key, value and why."""


def check_design(d: Design, where: str) -> None:
    """Cross-reference checks the field types cannot express. Raises DesignError."""

    def fail(key: str, value, why: str):
        raise DesignError(f"{where}: key '{key}' = {value!r}: {why}")

    both = set(d.lengths) & set(d.fdcs)
    if both:
        fail("fdcs", sorted(both), "a name is both a constant length and an FDC; keep one")
    for name, f in d.fdcs.items():
        if not (f.min_mm < f.nominal_mm < f.max_mm):
            fail(
                f"fdcs.{name}",
                (f.min_mm, f.nominal_mm, f.max_mm),
                "need min_mm < nominal_mm < max_mm",
            )
    known_lengths = set(d.lengths) | set(d.fdcs)
    angles = {}
    for lname, link in d.links.items():
        if lname == GROUND:
            fail(f"links.{lname}", lname, "'ground' is reserved for the body")
        if link.angle in angles:
            fail(
                f"links.{lname}.angle",
                link.angle,
                f"the coordinate is already used by link {angles[link.angle]}",
            )
        angles[link.angle] = lname
        for pname, segments in link.points.items():
            for length, _ in segments:
                if length not in known_lengths:
                    fail(
                        f"links.{lname}.points.{pname}",
                        length,
                        f"unknown length; define it under [lengths] or [fdcs] "
                        f"(known: {', '.join(sorted(known_lengths))})",
                    )
    for jname, members in d.joints.items():
        if len(members) < 2 or len(set(members)) != len(members):
            fail(f"joints.{jname}", members, "a joint joins at least two distinct members")
        for m in members:
            if m == GROUND:
                if jname not in d.stationary:
                    fail(f"joints.{jname}", members, "joins 'ground' but has no [stationary] entry")
            elif m not in d.links:
                fail(f"joints.{jname}", m, "unknown link")
            elif jname not in d.links[m].points:
                fail(f"joints.{jname}", m, f"link {m} has no point named {jname}")
    for jname in d.stationary:
        if GROUND not in d.joints.get(jname, []):
            fail(f"stationary.{jname}", jname, "list it in [joints] with 'ground' as a member")
    for i, lp in enumerate(d.loops):
        members = d.joints.get(lp.closes_at)
        if members is None:
            fail(f"loops[{i}].closes_at", lp.closes_at, "unknown joint")
        if len(members) != 2:
            fail(f"loops[{i}].closes_at", lp.closes_at, "a closing joint must join two members")
    if len({lp.name for lp in d.loops}) != len(d.loops):
        fail("loops", [lp.name for lp in d.loops], "loop names must be unique")
    for i, c in enumerate(d.cranks):
        if c.link not in d.links or d.links[c.link].kind != "ks":
            fail(f"cranks[{i}].link", c.link, "a crank must be a 'ks' link")
        if c.joint not in d.stationary or c.link not in d.joints.get(c.joint, []):
            fail(f"cranks[{i}].joint", c.joint, f"must be a stationary joint on link {c.link}")
    for i, c in enumerate(d.cranks):
        arm_mm = max(
            math.dist(_point_mm(d, c.link, c.joint), _point_mm(d, c.link, p))
            for p in d.links[c.link].points
        )
        if arm_mm < MIN_CRANK_MM:
            fail(
                f"cranks[{i}].link",
                c.link,
                f"the crank has zero length (every point of {c.link} lies on its joint "
                f"{c.joint}, {arm_mm:g} mm away, at nominal lengths): it would turn without "
                "moving the linkage, so the wing cannot flap; give its length a positive value",
            )
    if d.cranks[0].phase_deg != 0.0:
        fail("cranks[0].phase_deg", d.cranks[0].phase_deg, "the input crank has phase 0")
    input_angle = d.links[d.cranks[0].link].angle
    missing = sorted(set(angles) - set(d.assembly.guess_deg) - {input_angle})
    extra = sorted(set(d.assembly.guess_deg) - set(angles))
    if missing:
        fail("assembly.guess_deg", missing, "every link angle but the input crank needs a guess")
    if extra:
        fail("assembly.guess_deg", extra, f"unknown coordinates (known: {sorted(angles)})")
    for key in ("humerus", "radius"):
        lname = getattr(d.wing, key)
        if lname not in d.links:
            fail(f"wing.{key}", lname, "unknown link")
    if d.wing.tip not in d.links[d.wing.radius].points:
        fail("wing.tip", d.wing.tip, f"link {d.wing.radius} has no such point")
    for i, r in enumerate(d.rods):
        for lk, pk in (("ks_link", "ks_point"), ("massed_link", "massed_point")):
            lname, pname = getattr(r, lk), getattr(r, pk)
            if lname not in d.links:
                fail(f"rods[{i}].{lk}", lname, "unknown link")
            if pname not in d.links[lname].points:
                fail(f"rods[{i}].{pk}", pname, f"link {lname} has no such point")
        if r.link is not None and d.links.get(r.link, None) is None:
            fail(f"rods[{i}].link", r.link, "unknown link")
    for system in ("ks", "rigid"):
        _check_system(d, system, fail)
    if d.reference is not None:
        _check_reference(d, fail)


def _check_reference(d: Design, fail) -> None:
    """The reference names the design's FDCs, each once, with its gait inside their bounds."""
    ref = d.reference
    for field in ("fdc_ref_mm", "kc_mm_per_deg"):
        given = getattr(ref, field)
        if given is None:
            continue
        unknown = [n for n in given if n not in d.fdcs]
        if unknown:
            fail(
                f"reference.{field}.{unknown[0]}",
                given[unknown[0]],
                f"not an FDC of design {d.name} (its FDCs: {', '.join(d.fdcs)})",
            )
        missing = [n for n in d.fdcs if n not in given]
        if missing:
            fail(
                f"reference.{field}",
                sorted(given),
                f"gives no value for the FDC {missing[0]}: give one for every FDC of design "
                f"{d.name} ({', '.join(d.fdcs)})",
            )
    for name, mm in ref.fdc_ref_mm.items():
        f = d.fdcs[name]
        if not f.min_mm <= mm <= f.max_mm:
            fail(
                f"reference.fdc_ref_mm.{name}",
                mm,
                f"outside the FDC's bounds [{f.min_mm:g}, {f.max_mm:g}] mm (fdcs.{name}); a "
                "reference gait the design cannot fly: widen the bounds or correct the value",
            )
    for field in ref.sources:
        if field not in REFERENCE_NUMBERS:
            fail(
                f"reference.sources.{field}",
                ref.sources[field],
                f"not a field of the reference (fields: {', '.join(REFERENCE_NUMBERS)})",
            )
        if getattr(ref, field) is None:
            fail(f"reference.sources.{field}", ref.sources[field], "a source of no value")


#: a crank whose points all lie this close to its joint has no arm (designs are in mm; the
#: shipped cranks are 7.5 mm and longer)
MIN_CRANK_MM = 1e-6


def _point_mm(d: Design, link: str, point: str) -> tuple[float, float]:
    """A point in its link's frame, mm, with the FDCs at nominal length."""
    lengths = {n: v.value_mm for n, v in d.lengths.items()}
    lengths.update({n: f.nominal_mm for n, f in d.fdcs.items()})
    x = y = 0.0
    for name, phi_deg in d.links[link].points[point]:
        x += lengths[name] * math.cos(math.radians(phi_deg))
        y += lengths[name] * math.sin(math.radians(phi_deg))
    return x, y


def _check_system(d: Design, system: str, fail) -> None:
    """The joint graph minus the closing joints must be a tree rooted at the ground, and the
    constraint count must match the coordinates (one degree of freedom: the crank)."""
    links = d.links_of(system)
    loops = d.loops_of(system)
    closing = {lp.closes_at for lp in loops}
    reached = tree_order(d, system)
    unreached = [n for n in links if n not in reached]
    if unreached:
        fail(
            "joints",
            unreached,
            f"in the '{system}' system these links are not connected to the ground by the "
            "joints that are not loop closures",
        )
    n_tree_edges = sum(
        len([m for m in members if m in links or m == GROUND]) - 1
        for j, members in d.joints.items()
        if j not in closing and any(m in links for m in members)
    )
    if n_tree_edges != len(links):
        fail(
            "loops",
            [lp.closes_at for lp in loops],
            f"in the '{system}' system the joints other than the loop closures must form a tree "
            f"({n_tree_edges} connections for {len(links)} links); name every extra joint as a "
            "loop closure",
        )
    n_cranks = sum(1 for c in d.cranks if c.link in links)
    if 2 * len(loops) + n_cranks != len(links):
        fail(
            "loops",
            [lp.name for lp in loops],
            f"the '{system}' system has {len(links)} link angles but {2 * len(loops)} loop "
            f"equations + {n_cranks} crank equations; a single-input KS needs them equal",
        )


def tree_order(d: Design, system: str) -> dict[str, tuple[str, str]]:
    """Breadth-first order of the links of ``system`` from the ground over non-closing joints.

    Returns
    -------
    dict
        ``link -> (parent, joint)`` in breadth-first order; the parent is ``"ground"`` or a link.
    """
    links = set(d.links_of(system))
    closing = {lp.closes_at for lp in d.loops_of(system)}
    parent: dict[str, tuple[str, str]] = {}
    queue: deque[str] = deque([GROUND])
    seen = {GROUND}
    while queue:
        node = queue.popleft()
        for jname, members in d.joints.items():
            if jname in closing or node not in members:
                continue
            for m in members:
                if m in links and m not in seen:
                    seen.add(m)
                    parent[m] = (node, jname)
                    queue.append(m)
    return parent


def mirror_design(d: Design) -> Design:
    """The mirror image of a design in the KS plane (y -> −y): the right wing of a left design.

    A link angle θ maps to π − θ and a direction φ in a link frame to −φ, so every point
    R(θ)u(φ) maps to R(π − θ)u(−φ) = (−cos(θ+φ), sin(θ+φ)). Crank phases change sign.
    """
    raw = d.model_dump()
    raw["design"]["name"] = f"{d.name}_mirrored"
    for st in raw["stationary"].values():
        st["y_mm"] = -st["y_mm"]
    for link in raw["links"].values():
        link["points"] = {p: [(ln, -phi) for ln, phi in segs] for p, segs in link["points"].items()}
    for c in raw["cranks"]:
        c["phase_deg"] = -c["phase_deg"] if c["phase_deg"] else 0.0
    raw["assembly"]["crank_deg"] = 180.0 - raw["assembly"]["crank_deg"]
    raw["assembly"]["guess_deg"] = {a: 180.0 - v for a, v in raw["assembly"]["guess_deg"].items()}
    out = Design.model_validate(raw)
    check_design(out, raw["design"]["name"])
    return out
