"""The mimic robot's five bodies in MuJoCo: a speed reference for ``benchmarks/bench_sim.py``.

A general-purpose engine given the same bodies, joints, stiff drive and step as aerobat's flight
kernel: how many simulated seconds does it integrate per wall second? This module builds that
model as an MJCF string from aerobat's own numbers (:func:`aerobat.sim.pack_model` of the
``mimic`` design at the default :class:`~aerobat.design.settings.Settings`) and times
``mujoco.mj_step``. It is not a second flight model: it does not fly like aerobat and is not
compared with it for anything but speed. Its five bodies are the referee's
(``tests/mujoco_reference.five_bodies_xml``), whose rigid-body dynamics
``tests/test_mujoco_referee.py`` checks against aerobat's to 1e-10; the servos, springs and
fluid model added here are the benchmark's alone.

Modelled (the numbers are the packed kernel's, not retyped here)::

               body x (front)
                  ^
      KS plane    |        body: free joint, 16 g, diag(5e-6, 2.5e-5, 2.5e-5) kg m², at the CoM
    x_ks = -0.10  |
    --------------+-------> body y (left)
      shoulder o--humerus (2 g, 50 mm)--o elbow--radius (4 g, 90 mm)--> tip
               hinge about body x        hinge about body x; the right wing is the mirror

- the body: a free joint, the body's mass and inertia, an ellipsoid for the fluid model;
- per side a humerus and a radius, each a hinge about body x (the chord direction) at the
  design's shoulder ``p_S`` and elbow ``l_E`` (``dynamics.V_P_SHOULDER``, ``V_L_ELBOW``), the
  right wing mirrored by diag(1, −1, 1); their masses, CoMs (``V_C_HUM``, ``V_C_RAD``) and
  central plate inertias (``dynamics.I_HUM``, ``I_RAD``) as packed; the joint springs and
  dampers (``S_K_S`` ... ``S_TH0_E``) about the initial assembly, which is qpos = 0;
- the drive: a position servo per hinge (4 actuators), its set point the hinge angle that the
  design's KS imposes at the crank angle ``crank0 + 2π f t`` (the rigid linkage swept over one
  revolution, interpolated, f = ``control.flap_hz`` = 10 Hz), its stiffness and damping the
  rod's (k_g = 1e6 N/m, b_g = 60 N s/m) times the square of the rod's moment arm about the
  hinge at the initial assembly: as stiff a coupling as aerobat's rods, in joint space;
- gravity (``physical.g_m_s2``), MuJoCo's fluid model (``<option density viscosity>``: air,
  ρ = ``physical.rho_kg_m3``, μ = 1.8e-5 Pa s) with ``fluidshape="ellipsoid"`` on a thin box
  per segment covering its membrane (the default rectangle: chord ``physical.chord_m`` = 20 cm,
  leading edge as ``planform.outlines_mm``, the segment's span, 1 mm thick) and on the body's
  ellipsoid, so every body gets the ellipsoid fluid model;
- RK4 (``integrator="RK4"``) at the packed step ``Packed.dt`` (1e-4 s for mimic), contacts off,
  the body starting at rest at the settings' pitch (``sim.pitch_deg``) and falling.

Not modelled: the KS linkage itself (no crank, no FDCs, no Newton solve of the loops: the wing
angles it imposes are precomputed set points), the rods as elastic links between moving KS
points and the segments (replaced by the joint servos above), the strip-theory aerodynamics
(seed eqs. 14–19: MuJoCo's ellipsoid drag, lift, Magnus and added-mass model instead, on the
whole plate, no chordwise strips, no leading-edge switching), the wind, the pitch stabiliser
and the saved samples (aerobat's rollout evaluates its outputs every 10 steps).

The timing loop is Python calling ``mj_step`` once per step after writing the four set points
into ``data.ctrl``, as a MuJoCo user would; that costs about a microsecond per step of Python
overhead, which aerobat's compiled rollout does not pay.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np
from tests.mujoco_reference import SIDES, five_bodies_xml, mjcf_numbers, quat_x

from aerobat import dynamics as dyn
from aerobat import sim
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.linkage import build

#: air's dynamic viscosity at 15 °C, Pa s (MuJoCo's fluid model needs it; aerobat's strips do not)
AIR_VISCOSITY_PA_S = 1.8e-5
#: thickness of the membrane boxes that carry the fluid model, m
MEMBRANE_THICKNESS_M = 1e-3
#: semi-axes of the body's ellipsoid (fluid model and drawing only; its inertia is the packed one)
BODY_ELLIPSOID_M = (0.05, 0.015, 0.015)
#: crank angles in the precomputed wingbeat (one revolution)
SWEEP_POINTS = 360


@dataclass(frozen=True)
class MujocoMimic:
    """The built model, its initial state and the drive's set points.

    Attributes
    ----------
    model : mujoco.MjModel
    xml : str
        The MJCF it was built from.
    qpos0 : (nq,) array
        Initial positions: body at the origin at the settings' pitch, hinges at 0 (the
        initial assembly).
    crank_rad : (SWEEP_POINTS,) array
        Crank angles of one revolution, rad, increasing from the design's start.
    setpoint_rad : (SWEEP_POINTS, 4) array
        Hinge set points (shoulder L, elbow L, shoulder R, elbow R) relative to the initial
        assembly at those crank angles, rad.
    omega_rad_s : float
        Crank rate 2π f, rad/s.
    dt : float
        Step, s.
    """

    model: mujoco.MjModel
    xml: str
    qpos0: np.ndarray
    crank_rad: np.ndarray
    setpoint_rad: np.ndarray
    omega_rad_s: float
    dt: float

    def setpoints(self, n_steps: int) -> np.ndarray:
        """Set points (n_steps, 4), rad, for steps 0 … n_steps − 1 (periodic in the crank)."""
        crank = self.crank_rad[0] + self.omega_rad_s * self.dt * np.arange(n_steps)
        period = 2.0 * math.pi
        out = np.empty((n_steps, 4))
        for j in range(4):
            out[:, j] = np.interp(crank, self.crank_rad, self.setpoint_rad[:, j], period=period)
        return out


def _rot_x(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _moment_arm(p_rod: np.ndarray, q_rod: np.ndarray, hinge: np.ndarray) -> float:
    """|(Q − hinge) × e|·e_x: the rod's lever about a hinge along body x, m (points in B)."""
    e = (p_rod - q_rod) / np.linalg.norm(p_rod - q_rod)
    return abs(float(np.cross(q_rod - hinge, e)[0]))


def _plate_geom(name: str, outline, l_end: np.ndarray, mirror: np.ndarray) -> str:
    """A thin box over a segment's membrane: chord from TE to LE (segment x), span along the
    bone from the pivot to ``l_end``, mirrored for the right side."""
    le = 1e-3 * float(np.mean(outline.leading_edge_mm))
    te = 1e-3 * float(np.mean(outline.trailing_edge_mm))
    bone = mirror @ l_end
    centre = np.array([0.5 * (le + te), 0.5 * bone[1], 0.5 * bone[2]])
    tilt = math.atan2(bone[2], bone[1])  # the box's y axis onto the bone, about segment x
    span = float(np.hypot(bone[1], bone[2]))
    size = (0.5 * (le - te), 0.5 * span, 0.5 * MEMBRANE_THICKNESS_M)
    return (
        f'<geom name="{name}" type="box" size="{mjcf_numbers(size)}" pos="{mjcf_numbers(centre)}" '
        f'quat="{quat_x(tilt)}" fluidshape="ellipsoid" mass="0"/>'
    )


def build_mujoco_mimic(settings: Settings | None = None, design: str = "mimic") -> MujocoMimic:
    """The MJCF model of a design's five bodies (see the module docstring), built.

    Parameters
    ----------
    settings : Settings, optional
        aerobat settings (default: the shipped defaults); masses, inertias, springs, rods,
        planform, gravity, flap frequency, step and initial pitch are read from them through
        :func:`aerobat.sim.pack_model`.
    design : str
        A shipped design name.

    Returns
    -------
    MujocoMimic
    """
    settings = Settings() if settings is None else settings
    dsg = load_design(design)
    packed = sim.pack_model(dsg, settings)
    m = packed.model
    s, vec = m.s, m.vec
    fdc = m.fdc[0]  # the FDC references (the massed wing's shape)
    th_s0, th_e0 = packed.y0[dyn.Y_TH], packed.y0[dyn.Y_TH + 1]

    # the wingbeat the KS imposes (rods rigid) and the KS rod points, one revolution
    rigid = build(dsg, "rigid")
    crank, q_rigid = rigid.sweep(fdc, SWEEP_POINTS)
    angles = np.array([rigid.shoulder_elbow(q) for q in q_rigid])
    angles = np.unwrap(angles, axis=0) - np.array([th_s0, th_e0])
    angles -= 2.0 * math.pi * np.round(angles[0] / (2.0 * math.pi))  # start on the assembly
    setpoint = np.hstack([angles, angles])  # the right wing mirrors the left

    # the rods' moment arms at the initial assembly give the servos the rods' stiffness
    ks = packed.ks_linkage
    rods = {r.massed_link: r for r in dsg.rods}
    ks_points = ks.points(packed.q1_0[0])[0]
    p_s = vec[dyn.V_P_SHOULDER]
    r_h, r_r = _rot_x(th_s0), _rot_x(th_s0 + th_e0)
    elbow_b = p_s + r_h @ vec[dyn.V_L_ELBOW]
    arms = []
    for link, q_b, hinge in (
        (dsg.wing.humerus, p_s + r_h @ vec[dyn.V_Q_ROD_H], p_s),
        (dsg.wing.radius, elbow_b + r_r @ vec[dyn.V_Q_ROD_R], elbow_b),
    ):
        u, w = ks_points[ks.index.point(rods[link].ks_link, rods[link].ks_point)]
        arms.append(_moment_arm(np.array([s[dyn.S_X_KS], u, w]), q_b, hinge))
    servo = [
        (s[dyn.S_ROD_K_H] * arms[0] ** 2, s[dyn.S_ROD_B_H] * arms[0] ** 2),
        (s[dyn.S_ROD_K_R] * arms[1] ** 2, s[dyn.S_ROD_B_R] * arms[1] ** 2),
    ]

    ph, pf = settings.physical, settings.planform
    outlines = pf.outlines_mm(1000.0 * ph.chord_m)
    ends = (vec[dyn.V_L_ELBOW], vec[dyn.V_L_TIP])
    springs = ((dyn.S_K_S, dyn.S_B_S), (dyn.S_K_E, dyn.S_B_E))
    actuators = [
        f'<position name="drive_{joint}_{side}" joint="{joint}_{side}" '
        f'kp="{servo[seg][0]:.17g}" kv="{servo[seg][1]:.17g}"/>'
        for side, _ in SIDES
        for seg, joint in enumerate(("shoulder", "elbow"))
    ]

    def springs_about_the_assembly(side: int, seg: int) -> str:
        # the hinges' zero is the initial assembly (S_TH0_S, S_TH0_E): springref 0
        k, b = s[springs[seg][0]], s[springs[seg][1]]
        return f' stiffness="{k:.17g}" damping="{b:.17g}" springref="0"'

    def membrane(side: int, seg: int) -> str:
        name = f"{('humerus', 'radius')[seg]}_{SIDES[side][0]}_membrane"
        mirror = np.diag([1.0, SIDES[side][1], 1.0])
        return _plate_geom(name, outlines[seg], ends[seg], mirror)

    pitch = math.radians(settings.sim.pitch_deg)
    tree = five_bodies_xml(
        m,
        theta0=(th_s0, th_e0),
        body_quat=f"{math.cos(pitch / 2):.17g} 0 {math.sin(pitch / 2):.17g} 0",
        body_children=(
            f'<geom name="fuselage" type="ellipsoid" size="{mjcf_numbers(BODY_ELLIPSOID_M)}" '
            'fluidshape="ellipsoid" mass="0"/>'
        ),
        joint_attrs=springs_about_the_assembly,
        segment_children=membrane,
    )
    xml = f"""<mujoco model="aerobat_{design}_five_bodies">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{packed.dt:.17g}" integrator="RK4"
          gravity="0 0 {-ph.g_m_s2 if settings.sim.gravity else 0.0:.17g}"
          density="{ph.rho_kg_m3:.17g}" viscosity="{AIR_VISCOSITY_PA_S:.17g}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    {tree}
  </worldbody>
  <actuator>
    {"".join(actuators)}
  </actuator>
</mujoco>
"""
    model = mujoco.MjModel.from_xml_string(xml)
    return MujocoMimic(
        model=model,
        xml=xml,
        qpos0=model.qpos0.copy(),
        crank_rad=crank,
        setpoint_rad=setpoint,
        omega_rad_s=2.0 * math.pi * settings.control.flap_hz,
        dt=packed.dt,
    )


def run(mj: MujocoMimic, n_steps: int, data: mujoco.MjData | None = None) -> mujoco.MjData:
    """Step the model n_steps times from its initial state, the drive following the wingbeat.

    Raises
    ------
    RuntimeError
        When the state became non-finite or MuJoCo reset it (a bad acceleration).
    """
    data = mujoco.MjData(mj.model) if data is None else data
    mujoco.mj_resetData(mj.model, data)
    ref = mj.setpoints(n_steps)
    model, step, ctrl = mj.model, mujoco.mj_step, data.ctrl
    for k in range(n_steps):
        ctrl[:] = ref[k]
        step(model, data)
    bad = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    if bad or not np.all(np.isfinite(data.qpos)):
        raise RuntimeError(
            f"the MuJoCo model diverged within {n_steps} steps of {mj.dt:g} s "
            f"({bad} bad-acceleration resets): the servos are too stiff for this step"
        )
    return data


def simulated_seconds_per_wall_second(
    sim_s: float = 2.0, repeats: int = 3, warmup_s: float = 0.05, mj: MujocoMimic | None = None
) -> float:
    """Simulated seconds per wall second of ``mj_step`` on the five-body model, best of repeats.

    Parameters
    ----------
    sim_s : float
        Simulated time per timed run, s (bench_sim: 0.2 quick, 2.0 full).
    repeats : int
        Timed runs; the fastest counts (the machine is shared).
    warmup_s : float
        Simulated time stepped untimed first.
    mj : MujocoMimic, optional
        A built model (default: :func:`build_mujoco_mimic` at the default settings).

    Returns
    -------
    float
        sim_s divided by the fastest run's wall time.
    """
    mj = build_mujoco_mimic() if mj is None else mj
    data = mujoco.MjData(mj.model)
    run(mj, max(1, round(warmup_s / mj.dt)), data)
    n_steps = max(1, round(sim_s / mj.dt))
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(mj, n_steps, data)
        best = min(best, time.perf_counter() - t0)
    return n_steps * mj.dt / best
