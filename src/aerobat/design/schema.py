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
import typing
from collections import deque
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

GROUND = "ground"

Name = Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]

#: what a file nested past Python's recursion limit is told (a TOML or JSON parser recurses)
NESTED_TOO_DEEP = (
    "nested too deeply to read (arrays or tables inside each other hundreds of levels deep); "
    "no design or settings key nests more than 3: fix the file"
)

#: every length and coordinate of a design lies within ± this, mm: a KS of a flapping robot is
#: centimetres across; 10 m leaves room for any, and 1e300 mm overflowed the solver's squares
MAX_SIZE_MM = 10_000.0
#: every angle of a design (assembly, guesses, a point's direction) lies within ± this, deg:
#: ten turns (1e300° overflowed the assembly's sines)
MAX_ANGLE_DEG = 3600.0

#: the description of every ``source`` key
SOURCE = "where the number comes from: a publication, a CAD file, a fit, or your own choice"


#: the configuration of every model of a design and of the settings (aerobat.design.settings):
#: unknown keys refused, frozen, and every float finite — NaN and ±inf are refused wherever they
#: appear (nested tuples, lists and dicts included), naming the key, before anything runs on them
STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _takes_numbers(annotation) -> bool:
    """Whether a field's type holds numbers (float, int, or tuples and lists of them) and no
    booleans."""
    if annotation in (float, int):
        return True
    args = typing.get_args(annotation)
    return bool(args) and bool not in args and any(_takes_numbers(a) for a in args)


def _has_bool(value) -> bool:
    """true/false or a string where a number belongs (TOML's "7.5" is a string, not 7.5)."""
    if isinstance(value, bool | str):
        return True
    return isinstance(value, list | tuple) and any(_has_bool(v) for v in value)


def refuse_bool_numbers(model: type[BaseModel], data):
    """TOML's true/false where a number belongs (``value_mm = true`` was read as 1 mm):
    refused, naming the key."""
    if isinstance(data, dict):
        for name, info in model.model_fields.items():
            if name in data and _takes_numbers(info.annotation) and _has_bool(data[name]):
                raise ValueError(
                    f"'{name}' = {data[name]!r}: give a number (not true/false, not a string)"
                )
    return data


class _Frozen(BaseModel):
    model_config = STRICT

    @model_validator(mode="before")
    @classmethod
    def _numbers_are_not_booleans(cls, data):
        return refuse_bool_numbers(cls, data)


class DesignInfo(_Frozen):
    """What the design is and where it comes from."""

    name: Name = Field(
        description="the design's name, as commands and reports print it (a shipped design's "
        "is its file name: ks7, mimic)"
    )
    description: str = Field("", description="one line saying what the design is")
    reference: str = Field(
        "", description="citation of the design's source: a paper, a repository and file, a CAD"
    )


class Length(_Frozen):
    """A constant sub-length. Offsets may be negative (a point on the other side of an axis)."""

    value_mm: float = Field(
        ge=-MAX_SIZE_MM,
        le=MAX_SIZE_MM,
        description="the sub-length, mm (negative: the other way along its direction)",
    )
    source: str = Field(min_length=1, description=SOURCE)


class FDC(_Frozen):
    """A feedback-driven component: a sub-length the controller can change within bounds.

    The FDCs are the q1 coordinates after the link angles, in the order of this table; K_c
    (``control.kc_mm_per_deg``) and the gait's l_ref follow the same order.
    """

    nominal_mm: float = Field(
        gt=0,
        le=MAX_SIZE_MM,
        description="nominal length l0, mm: the design assembles at it, and it is the FDC "
        "reference l_ref where a flight sets none",
    )
    min_mm: float = Field(
        gt=0,
        le=MAX_SIZE_MM,
        description="lower bound l_min, mm: the stabiliser saturates l_ref here (seed eq. 22) "
        "and the optimisers search above it; every low/nominal/high corner of the bounds must "
        "revolve",
    )
    max_mm: float = Field(gt=0, le=MAX_SIZE_MM, description="upper bound l_max, mm (as min_mm)")
    source: str = Field(min_length=1, description=SOURCE)
    source_min_mm: float | None = Field(
        None,
        description="the source's own lower bound, kept for the record where min_mm is narrower",
    )
    source_max_mm: float | None = Field(
        None,
        description="the source's own upper bound, kept for the record where max_mm is narrower",
    )
    bounds_source: str = Field("", description="where min_mm and max_mm come from")


class Stationary(_Frozen):
    """A joint fixed in the body, in the KS plane (body y, body z)."""

    y_mm: float = Field(
        ge=-MAX_SIZE_MM,
        le=MAX_SIZE_MM,
        description="body y (outward for the left wing; KS x), mm from the body CoM",
    )
    z_mm: float = Field(
        ge=-MAX_SIZE_MM, le=MAX_SIZE_MM, description="body z (up; KS y), mm from the body CoM"
    )
    source: str = Field(min_length=1, description=SOURCE)


class Link(_Frozen):
    """A rigid link of the KS plane with named points in its own frame.

    Point ``J`` sits at ``r_J = sum_k l_k [cos phi_k, sin phi_k]`` in the link frame for its
    segments ``[[LENGTH, phi_deg], ...]``; ``[]`` is the frame's origin. The frame turns with
    the link's angle coordinate, measured from the KS x axis (body y), as the seed's θ_i.
    """

    angle: Name = Field(
        description="name of the link's angle coordinate in q1 (unique): the direction of the "
        "link frame's x axis from the KS x axis (body y), counter-clockwise towards body z"
    )
    kind: Literal["ks", "rod", "massed"] = Field(
        "ks",
        description="ks: a massless KS link (seed §III-A); rod: a rod to a massed link, rigid "
        "in the 'rigid' system only (seed L4, L11); massed: the massed humerus or radius (seed "
        "L5, L12), driven through the rods",
    )
    points: dict[
        Name, list[tuple[Name, Annotated[float, Field(ge=-MAX_ANGLE_DEG, le=MAX_ANGLE_DEG)]]]
    ] = Field(
        description="point name = [[LENGTH, direction_deg], ...]: the point's segments in the "
        "link frame, each a [lengths] or [fdcs] name and its direction from the link's x axis, "
        "deg; a joint's name on every link it joins"
    )
    source: str = Field(min_length=1, description="what the link is (crank, coupler, humerus …)")

    @field_validator("points")
    @classmethod
    def _at_least_two_points(cls, points):
        """a link has at least two points"""
        if len(points) < 2:
            raise ValueError(f"a link needs at least two points, got {sorted(points)}")
        return points


class Loop(_Frozen):
    """A loop closure (seed eq. 2): two chains from the ground meet at a joint."""

    name: Name = Field(description="the loop's name (unique), as errors and reports print it")
    closes_at: Name = Field(
        description="the joint where the two chains meet: it joins exactly two members and is "
        "left out of the tree the other joints form"
    )


class Crank(_Frozen):
    """A crank turned by the motor; two cranks are gear-coupled (θ_k = θ_input + phase_k)."""

    link: Name = Field(description="the crank link (kind ks)")
    joint: Name = Field(description="its stationary joint on the crank link: the crank axis")
    phase_deg: float = Field(
        0.0, description="θ_crank − θ_input, deg (seed Δφ, eq. 2); the first crank is the input, 0"
    )
    source: str = Field("", description=SOURCE)


class Assembly(_Frozen):
    """Where the linkage assembles first; every other pose is reached by continuation from it."""

    crank_deg: float = Field(
        ge=-MAX_ANGLE_DEG,
        le=MAX_ANGLE_DEG,
        description="the input crank angle of the first assembly, deg",
    )
    guess_deg: dict[Name, Annotated[float, Field(ge=-MAX_ANGLE_DEG, le=MAX_ANGLE_DEG)]] = Field(
        description="angle name = deg: a guess of every link angle but the input crank's; "
        "Newton closes the loops from it, so it picks the branch (e.g. wing outward)"
    )
    source: str = Field("", description="where the guess comes from")


class Wing(_Frozen):
    """Which links are the wing. To fly, the humerus pivots at one stationary joint (the
    shoulder) and shares one joint with the radius (the elbow)."""

    humerus: Name = Field(description="the humerus link: its angle is the shoulder angle θ_s")
    radius: Name = Field(
        description="the radius link: its angle minus the humerus's is the elbow angle θ_e"
    )
    tip: Name = Field(description="the radius's point at the wing tip (its end effector)")


#: a rod's default stiffness and damping (seed eq. 11; docs/designs.md, docs/performance.md):
#: stiff enough that the massed wing follows the KS within a few degrees on the clamped bench
#: (the fit keeps every rod's lever r sin γ ≥ 3.2 mm, so its torsional stiffness k (r sin γ)² is
#: ≥ 10 N·m/rad), damped to ζ ≈ 0.57 on mimic's fastest wing mode (rod L11 against the body's
#: roll, 3.0 kHz at |λ| dt = 1.9 for dt = 1e-4 s), which RK4 takes up to 1.39e-4 s
#: (aerobat.steps); research §4 gives 16–65 N·s/m for the damping. Another design's levers and
#: inertias give other modes: the step rule picks its step (``aerobat design check``)
ROD_K_N_M = 1.0e6
ROD_B_NS_M = 60.0


class Rod(_Frozen):
    """A rod (seed eq. 11): a linear spring-damper from a point of the massless KS to a point of
    the massed humerus or radius, rest length at its length in the design. To fly, a design has
    exactly one rod to the humerus and one to the radius."""

    name: Name = Field(description="the rod's name, as errors and `aerobat design check` print it")
    ks_link: Name = Field(description="the KS link that drives the rod")
    ks_point: Name = Field(description="the point of ks_link where the rod attaches (seed j5, j16)")
    massed_link: Name = Field(description="the link the rod drives: the wing's humerus or radius")
    massed_point: Name = Field(
        description="the point of massed_link where the rod attaches (seed j6, j17)"
    )
    link: Name | None = Field(
        None,
        description="the rod's own link (kind rod), whose two points give the rest length and "
        "which the 'rigid' system keeps rigid; unset: a zero-length bushing from ks_point to the "
        "same-named point of a massed copy of a KS link (ks7)",
    )
    k_n_m: float = Field(
        ROD_K_N_M, gt=0, le=1e12, description="axial stiffness k, N/m (seed eq. 11; ≤ 1e12)"
    )
    b_ns_m: float = Field(
        ROD_B_NS_M, ge=0, le=1e9, description="axial damping b, N·s/m (seed eq. 11; ≤ 1e9)"
    )
    source: str = Field("", description=SOURCE)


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
    lengths: dict[Name, Length] = Field(
        default_factory=dict, description="constant sub-lengths, by name"
    )
    fdcs: dict[Name, FDC] = Field(
        default_factory=dict,
        description="feedback-driven components: the sub-lengths the controller sets, by name",
    )
    stationary: dict[Name, Stationary] = Field(
        description="joints fixed in the body, by joint name"
    )
    links: dict[Name, Link] = Field(description="the links, by name")
    joints: dict[Name, list[Name]] = Field(
        description="revolute joints: J = [MEMBER, MEMBER, ...], each member a link name or "
        "'ground' (the body; the joint then needs a [stationary] entry)"
    )
    loops: list[Loop] = Field(description="one entry per loop closure")
    cranks: list[Crank] = Field(
        min_length=1,
        max_length=2,
        description="the motor's crank and, optionally, a geared second one",
    )
    assembly: Assembly
    wing: Wing
    rods: list[Rod] = Field(
        default_factory=list, description="the rods from the KS to the massed humerus and radius"
    )
    reference: Reference | None = Field(
        None,
        description="a published result of this design (the seed's gait for mimic): the pipeline "
        "flies it and reports its numbers beside its own",
    )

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
    """Cross-reference checks the field types cannot express. Raises DesignError.

    The rules (docs/design-schema.md prints this list):

    - a name is a [lengths] or an [fdcs] entry, not both; every FDC has
      min_mm < nominal_mm < max_mm
    - 'ground' is not a link name; link angle names are unique; every segment of a point names
      a [lengths] or [fdcs] entry
    - a joint joins at least two distinct members, each a link with a point of the joint's name,
      or 'ground', and then the joint has a [stationary] entry; every [stationary] joint lists
      'ground' in [joints]
    - every FDC is a sub-length of some link's point
    - a loop closes at a known joint of exactly two members, neither the ground; loop names are
      unique
    - a crank is a 'ks' link turning about a stationary joint on it, with an arm longer than
      zero at nominal lengths; the first crank is the input, phase 0
    - [assembly] guesses every link angle but the input crank's, and nothing else
    - the wing's humerus and radius are links; the tip is a point of the radius
    - a rod's links and points exist; its `link`, when given, is a link; rod names are unique
    - in both systems — 'ks' (the ks links) and 'rigid' (every link, rods rigid) — the joints
      other than the loop closures form a tree from the ground that reaches every link, and
      2 × loops + cranks = links: one degree of freedom, the input crank
    """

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
    used = {
        length for link in d.links.values() for segs in link.points.values() for length, _ in segs
    }
    unused = [n for n in d.fdcs if n not in used]
    if unused:
        fail(
            "fdcs",
            unused,
            "no link's point uses these FDCs: an FDC is a sub-length of a point; remove them, "
            "or name them in a point of [links]",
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
        if GROUND in members:
            fail(
                f"loops[{i}].closes_at",
                lp.closes_at,
                "a loop closes where two of its links meet, not at a joint on the ground (the "
                "ground holds no angle to solve for): close it at the joint of its two moving "
                "chains",
            )
    if len({lp.name for lp in d.loops}) != len(d.loops):
        fail("loops", [lp.name for lp in d.loops], "loop names must be unique")
    for i, c in enumerate(d.cranks):
        if c.link not in d.links:
            fail(f"cranks[{i}].link", c.link, f"unknown link (links: {', '.join(d.links)})")
        if d.links[c.link].kind != "ks":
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
    names = [r.name for r in d.rods]
    if len(set(names)) != len(names):
        fail(
            "rods", names, "rod names must be unique (errors and `design check` name rods by them)"
        )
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
