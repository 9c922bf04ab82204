"""MuJoCo as a referee of the massed dynamics: aerobat's five bodies built from the packed Model.

An independent rigid-body engine (MuJoCo's recursive Newton–Euler and composite-rigid-body
algorithms) given exactly the numbers the kernel integrates — the masses ``Model.s``, the
shoulder, elbow and CoMs ``Model.vec``, the inertias ``Model.inertia`` — must give the same
M2 (seed eq. 10's mass matrix), the same h2 (Coriolis, centrifugal and gravity terms) and the
same accelerations under the same generalised forces. Nothing here is retyped from a design or
from docs/model.md: :func:`five_bodies_xml` reads the packed Model only, so it works for any
design (and for a Model whose numbers a test has randomised).

The tree (left side σ = +1; the right is mirrored by M_σ = diag(1, σ, 1))::

    world ── free joint ── body (CoM at its origin, inertia Model.inertia[I_BODY], B)
                            ├── humerus_L: at M_σ p_S, hinge about σ e_x (angle θs)
                            │     └── radius_L: at M_σ l_E, hinge about σ e_x (angle θe)
                            └── humerus_R, radius_R (σ = −1)

A hinge about σ e_x turned by q is R_x(σ q), so the segment frames are aerobat's
R_x(σ θs) and R_x(σ (θs + θe)) (dynamics.segment_point_trig); each segment's CoM is M_σ c and
its inertia M_σ I M_σ. With ``theta0`` the hinges' zero sits at the assembly (the benchmark's
servo model); the referee keeps theta0 = 0, so the hinge angles are aerobat's θ exactly.

State maps (aerobat's v = [θ̇sL, θ̇eL, θ̇sR, θ̇eR, ẋ_B (W), ω_B (B)]; MuJoCo's free joint has
the linear velocity of the body origin in W and the angular velocity in the body frame, then
the hinges in tree order): ``qvel[MJ_OF_V] = v`` and ``v = qvel[V_OF_MJ]``, with
qpos = [x_B, quat(R_WB) (w, x, y, z), θ − θ0].
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from aerobat import dynamics as dyn
from aerobat.integrate import RK4_A, RK4_B, RK4_C, evaluate_terms
from aerobat.so3 import dexpinv_body_into, expm_so3_into, matmul3_into

SIDES = (("L", 1.0), ("R", -1.0))  # name, σ (docs/model.md: left σ = +1)
SEGMENTS = ("humerus", "radius")
#: MuJoCo dof of aerobat's velocity k: qvel[MJ_OF_V[k]] = v[k]
MJ_OF_V = np.array([6, 7, 8, 9, 0, 1, 2, 3, 4, 5])
#: aerobat's velocity of MuJoCo dof j: v[V_OF_MJ[j]] = qvel[j]
V_OF_MJ = np.argsort(MJ_OF_V)


def mjcf_numbers(x) -> str:
    """Numbers for MJCF, each to full double precision (17 significant digits round-trip)."""
    return " ".join(f"{float(c):.17g}" for c in x)


def quat_x(phi: float) -> str:
    """MJCF quaternion (w x y z) of R_x(φ)."""
    return f"{math.cos(phi / 2):.17g} {math.sin(phi / 2):.17g} 0 0"


def fullinertia(inertia: np.ndarray) -> str:
    """MJCF ``fullinertia`` (Ixx Iyy Izz Ixy Ixz Iyz) of a symmetric 3 × 3 inertia."""
    i = inertia
    return mjcf_numbers([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])


def five_bodies_xml(
    model: dyn.Model,
    *,
    theta0: tuple[float, float] = (0.0, 0.0),
    body_quat: str = "1 0 0 0",
    body_children: str = "",
    joint_attrs: Callable[[int, int], str] | None = None,
    segment_children: Callable[[int, int], str] | None = None,
) -> str:
    """The MJCF ``<body>`` element of the body and its four wing segments.

    Parameters
    ----------
    model : dynamics.Model
        The packed kernel model: masses ``s``, geometry ``vec`` (left side, segment frames),
        inertias ``inertia`` (body in B, segments about their CoMs in their frames).
    theta0 : (2,) floats
        The hinge angles' zero (θs0, θe0), rad: a segment's body frame is turned by
        R_x(σ θ0) in its parent, so qpos = θ − θ0 (default 0: qpos = θ).
    body_quat : str
        The free body's initial orientation (qpos0; MJCF w x y z).
    body_children : str
        Extra MJCF inside the body (e.g. a geom).
    joint_attrs : callable (side, seg) -> str, optional
        Extra attributes of a hinge (e.g. stiffness, damping); side 0 left, 1 right; seg 0
        humerus, 1 radius.
    segment_children : callable (side, seg) -> str, optional
        Extra MJCF inside a segment's body (e.g. a membrane geom).

    Returns
    -------
    str
    """
    s, vec = model.s, model.vec
    masses = (s[dyn.S_M_HUM], s[dyn.S_M_RAD])
    coms = (vec[dyn.V_C_HUM], vec[dyn.V_C_RAD])
    inertias = (model.inertia[dyn.I_HUM], model.inertia[dyn.I_RAD])
    origins = (vec[dyn.V_P_SHOULDER], vec[dyn.V_L_ELBOW])  # in the body, in the humerus
    wings = []
    for side, (name, sigma) in enumerate(SIDES):
        mirror = np.diag([1.0, sigma, 1.0])
        segs = []
        for seg, segment in enumerate(SEGMENTS):
            joint = f"{'shoulder' if seg == 0 else 'elbow'}_{name}"
            extra = joint_attrs(side, seg) if joint_attrs else ""
            children = segment_children(side, seg) if segment_children else ""
            segs.append(
                f'<body name="{segment}_{name}" pos="{mjcf_numbers(mirror @ origins[seg])}" '
                f'quat="{quat_x(sigma * theta0[seg])}">'
                f'<joint name="{joint}" type="hinge" axis="{sigma:g} 0 0"{extra}/>'
                f'<inertial pos="{mjcf_numbers(mirror @ coms[seg])}" mass="{masses[seg]:.17g}" '
                f'fullinertia="{fullinertia(mirror @ inertias[seg] @ mirror)}"/>' + children
            )
        wings.append(segs[0] + segs[1] + "</body></body>")
    return f"""<body name="body" pos="0 0 0" quat="{body_quat}">
      <freejoint name="free"/>
      <inertial pos="0 0 0" mass="{s[dyn.S_M_BODY]:.17g}"
                fullinertia="{fullinertia(model.inertia[dyn.I_BODY])}"/>
      {body_children}
      {"".join(wings)}
    </body>"""


def referee_model(model: dyn.Model) -> mujoco.MjModel:
    """The five bodies and nothing else: gravity as the Model's (``S_G``, ``F_GRAVITY``), no
    springs, dampers, actuators, fluid or contacts — the applied forces come from aerobat
    (``qfrc_applied``), so MuJoCo computes only the rigid-body dynamics."""
    g = model.s[dyn.S_G] if model.ints[dyn.F_GRAVITY] != 0 else 0.0
    xml = f"""<mujoco model="aerobat_massed_referee">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 {-g:.17g}" density="0" viscosity="0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    {five_bodies_xml(model)}
  </worldbody>
</mujoco>
"""
    return mujoco.MjModel.from_xml_string(xml)


class Referee:
    """MuJoCo's rigid-body dynamics of a packed Model, queried at aerobat's states.

    Parameters
    ----------
    model : dynamics.Model
        The packed kernel model (:func:`referee_model` builds the MuJoCo twin).
    """

    def __init__(self, model: dyn.Model):
        self.mj = referee_model(model)
        self.data = mujoco.MjData(self.mj)
        # the arrays' numpy views, made once (each attribute access makes a new one)
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._qfrc, self._qacc = self.data.qfrc_applied, self.data.qacc
        self._quat = np.empty(4)
        self._full = np.empty((self.mj.nv, self.mj.nv))

    def set_state(self, y: np.ndarray, r_wb: np.ndarray, q_v=None) -> None:
        """Write aerobat's state (y (n_y,), R_WB (3, 3)) into qpos / qvel, and the generalised
        forces q_v (10,) in aerobat's velocity order (None: zero) into qfrc_applied."""
        mujoco.mju_mat2Quat(self._quat, np.ascontiguousarray(r_wb).reshape(9))
        qpos = self._qpos
        qpos[0:3] = y[dyn.Y_X : dyn.Y_X + 3]
        qpos[3:7] = self._quat
        qpos[7:11] = y[dyn.Y_TH : dyn.Y_TH + 4]
        self._qvel[MJ_OF_V] = y[dyn.Y_V : dyn.Y_V + 10]
        self._qfrc[:] = 0.0 if q_v is None else np.asarray(q_v)[V_OF_MJ]

    def _forward(self, y: np.ndarray, r_wb: np.ndarray, q_v) -> None:
        """mj_forward at aerobat's state under q_v (:meth:`set_state`)."""
        self.set_state(y, r_wb, q_v)
        mujoco.mj_forward(self.mj, self.data)

    def terms(
        self, y: np.ndarray, r_wb: np.ndarray, q_v=None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M (10, 10) (``mj_fullM``), the bias h (10,) (``qfrc_bias``: Coriolis, centrifugal,
        gravity) and v̇ (10,) (``qacc``) under q_v, in aerobat's velocity order."""
        self._forward(y, r_wb, q_v)
        try:
            mujoco.mj_fullM(self.mj, self.data, self._full)
        except TypeError:  # the older signature mj_fullM(m, dst, qM)
            mujoco.mj_fullM(self.mj, self._full, self.data.qM)
        perm = MJ_OF_V
        return (
            self._full[np.ix_(perm, perm)],
            self.data.qfrc_bias[perm].copy(),
            self._qacc[perm].copy(),
        )

    def acceleration(self, y: np.ndarray, r_wb: np.ndarray, q_v) -> np.ndarray:
        """v̇ (10,) under the generalised forces q_v (10,), aerobat's order (forward dynamics)."""
        self._forward(y, r_wb, q_v)
        return self._qacc[MJ_OF_V]


def replay_step(
    model: dyn.Model,
    referee: Referee,
    y: np.ndarray,
    r_wb: np.ndarray,
    q1: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of aerobat's RK4 (RKMK4 on SO(3), :func:`aerobat.integrate.rk4_step`) whose
    accelerations v̇ are MuJoCo's: at every stage aerobat gives the generalised forces
    Q_joint + Q_rod + Q_aero and the rest of ẏ (cranks, FDCs: :func:`evaluate_terms`), MuJoCo
    the forward dynamics under them. The tableau, the SO(3) update and the KS warm starts are
    the kernel's, so any difference from aerobat's own step is the massed dynamics.

    Returns
    -------
    y, r_wb, q1
        The state after the step (new arrays) and the next KS warm start.
    """
    n_y = y.shape[0]
    k_y = np.empty((4, n_y))
    k_xi = np.empty((4, 3))
    e_xi = np.empty((3, 3))
    r_i = np.empty((3, 3))
    q1_base = qd1_base = q1_stage = None
    for i in range(4):
        # the kernel's warm starts: the step's q1, a tangent predictor from stage 0's assembly,
        # stage 1's assembly for stage 2 (the same time)
        if i == 0:
            q1_in = q1
        elif i == 2:
            q1_in = q1_stage
        else:
            q1_in = q1_base + (RK4_C[i] * dt) * qd1_base
        y_i = y.copy()
        xi = np.zeros(3)
        for j in range(i):
            a_ij = dt * float(RK4_A[i, j])
            if a_ij != 0.0:
                y_i += a_ij * k_y[j]
                xi += a_ij * k_xi[j]
        expm_so3_into(xi, e_xi)
        matmul3_into(r_wb, e_xi, r_i)
        terms = evaluate_terms(model, y_i, r_i, q1_in)
        if terms.status not in (dyn.STATUS_OK,):
            raise RuntimeError(f"replay: stage {i} failed with status {terms.status}")
        k_y[i] = terms.ydot
        k_y[i, dyn.Y_V : dyn.Y_V + 10] = referee.acceleration(
            y_i, r_i, terms.q_joint + terms.q_rod + terms.q_aero
        )
        if i == 0:
            q1_base, qd1_base = terms.q1, terms.qd1
        q1_stage = terms.q1
        dexpinv_body_into(xi, y_i[dyn.Y_V + 7 : dyn.Y_V + 10].copy(), k_xi[i])
    y_new = y.copy()
    xi = np.zeros(3)
    for i in range(4):
        b_i = dt * RK4_B[i]
        y_new += b_i * k_y[i]
        xi += b_i * k_xi[i]
    expm_so3_into(xi, e_xi)
    r_new = np.empty((3, 3))
    matmul3_into(r_wb, e_xi, r_new)
    return y_new, r_new, q1_stage.copy()
