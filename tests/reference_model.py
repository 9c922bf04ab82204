"""Plain-numpy reference of the massed flight model (docs/model.md), used as a test oracle.

Written for clarity, not speed, and on purpose *not* from the closed forms of docs/model.md, so
that a kernel built from those forms has something independent to agree with:

- **Velocities and accelerations are derivatives of exact positions.** Every body point is
  placed in W from (x_B, R_WB, θ) with no velocity formula at all. Along the exact motion

      θ(t) = θ + θ̇ t + ½ θ̈ t²,   x_B(t) = x_B + ẋ_B t + ½ ẍ_B t²,
      R_WB(t) = R_WB expm(t [ω_B]× + ½ t² [ω̇_B]×)

  (whose body rate is ω_B + t ω̇_B + O(t²)) the positions are entire functions of t, so their
  derivatives at t = 0 are taken by *complex-analytic differentiation* (Lyness & Moler 1967):
  sample f on a circle |t| = r in the complex plane and read the Taylor coefficients off a
  discrete Fourier sum, f⁽ⁿ⁾(0) = n! · mean_k f(r e^{2πik/N}) (r e^{2πik/N})⁻ⁿ. With r times the
  fastest rate ≈ 1 and N = 24 nodes the truncation error is ≈ 1/24! and there is no subtractive
  cancellation, so derivatives are good to ~1e-14 relative (central differences give ~1e-8
  for velocities, ~1e-5 for accelerations). expm of a (complex) skew matrix is evaluated by
  Rodrigues' formula, which is exact (`_expm_so3`). A segment's angular velocity and
  acceleration in its own frame come from R_Wi(t) the same way: ω_i = vee(R_iᵀ Ṙ_i),
  α_i = vee(skew(R_iᵀ R̈_i)).
- **Partial velocities by unit motions.** The column k of a point's Jacobian is its velocity
  along the motion with v = e_k (for the ω_B columns: R_WB expm(t [e_k]×), an infinitesimal body
  rotation). Generalised forces are virtual powers, Q_k = f · ∂ṗ/∂v_k.
- **M from the kinetic energy.** T(v) = ½ Σ_i (m_i |ẋ_i|² + ω_iᵀ I_i ω_i) is evaluated from the
  differentiated positions (ω_i and I_i in the segment's own frame, not in B) and M is its
  Hessian in v by polarisation, M_jk = (T(e_j + e_k) − T(e_j − e_k)) / 2: symmetric by
  construction, and never assembled from Jacobians.
- **h from d'Alembert / Kane in the segment frames.** h is F*(0), where F*(v̇) = M v̇ + h is the
  generalised inertial-plus-gravity force
  Σ_i m_i (ẍ_i − g_W) · ∂ẋ_i/∂v + (I_i α_i + ω_i × I_i ω_i) · ∂ω_i/∂v, with ẍ_i, α_i the
  accelerations along the exact motion at v̇ = 0 and Euler's equations written in each
  segment's own frame (the spec writes them in B). `generalised_inertial_force` gives
  the same sum at any v̇, so M v̇ = F*(v̇) − F*(0) is a check of M against a second route.

Conventions (docs/model.md): v = [θ̇sL, θ̇eL, θ̇sR, θ̇eR, ẋ_B (W), ω_B (B)]; sides σ = +1 (left),
−1 (right); the right wing is the left mirrored by M_σ = diag(1, σ, 1). Each segment gets a
*proper* frame R_Wi = R_WB R_x(σ φ) (φ = θs for the humerus, θs + θe for the radius) and its
design points, CoM and plate vectors are the left ones mirrored, M_σ s. The plate normal of the
right wing is the mirror image of the left one, M_σ (e_x × e_s), so that mirror-symmetric states
give mirror-symmetric loads (see `_plate_normal_left`)::

          z_B                       the left wing, seen from behind (KS plane = body y–z plane)
          |        elbow ___________ tip
          |   shoulder  /  radius
          |    o-------o
          |   / humerus
          +------------------ y_B
        body CoM (origin of B)      plates lie behind the links: x from 0 to −c
"""

from __future__ import annotations

import math

import numpy as np

N_NODES = 24  # complex-circle nodes; truncation error ≈ (r·rate)^N / N! with r·rate ≤ 1
SIDES = ((0, +1.0), (1, -1.0))  # (side index, σ): left, right
BODY, HUMERUS_L, RADIUS_L, HUMERUS_R, RADIUS_R = range(5)
E_X = np.array([1.0, 0.0, 0.0])


# --- small helpers ---------------------------------------------------------------------------


def _mirror(sigma: float) -> np.ndarray:
    """M_σ = diag(1, σ, 1): maps a left-wing vector to the right wing (σ = −1)."""
    return np.diag([1.0, sigma, 1.0])


def _rot_x(phi: np.ndarray) -> np.ndarray:
    """R_x(φ) for an array of (possibly complex) angles, shape phi.shape + (3, 3)."""
    c, s = np.cos(phi), np.sin(phi)
    one, zero = np.ones_like(c), np.zeros_like(c)
    return np.stack(
        [
            np.stack([one, zero, zero], -1),
            np.stack([zero, c, -s], -1),
            np.stack([zero, s, c], -1),
        ],
        -2,
    )


def _skew_batch(w: np.ndarray) -> np.ndarray:
    """[w]× for an array of (possibly complex) vectors, shape w.shape[:-1] + (3, 3)."""
    zero = np.zeros_like(w[..., 0])
    return np.stack(
        [
            np.stack([zero, -w[..., 2], w[..., 1]], -1),
            np.stack([w[..., 2], zero, -w[..., 0]], -1),
            np.stack([-w[..., 1], w[..., 0], zero], -1),
        ],
        -2,
    )


def _expm_so3(w: np.ndarray) -> np.ndarray:
    """expm([w]×) for an array of (possibly complex) rotation vectors w, shape (..., 3).

    Rodrigues' formula, I + a K + b K² with K = [w]×, is the exact matrix exponential because
    K³ = −(w·w) K holds for complex w too; a = sin θ/θ and b = (1 − cos θ)/θ² with θ² = w·w are
    entire in θ² (the branch of θ does not matter), so the result stays analytic in time.
    (scipy.linalg.expm gives the same matrices but is ~100× slower on complex batches.)
    """
    K = _skew_batch(w)
    theta2 = np.sum(w * w, axis=-1).astype(complex)
    small = np.abs(theta2) < 1e-6
    theta = np.sqrt(np.where(small, 1.0, theta2))
    a = np.where(small, 1.0 - theta2 / 6.0 + theta2**2 / 120.0, np.sin(theta) / theta)
    b = np.where(small, 0.5 - theta2 / 24.0 + theta2**2 / 720.0, (1.0 - np.cos(theta)) / theta**2)
    if not np.iscomplexobj(w):
        a, b = a.real, b.real
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def _vee_skew_part(a: np.ndarray) -> np.ndarray:
    """vee of the skew-symmetric part of a (..., 3, 3) matrix."""
    return 0.5 * np.stack(
        [a[..., 2, 1] - a[..., 1, 2], a[..., 0, 2] - a[..., 2, 0], a[..., 1, 0] - a[..., 0, 1]],
        -1,
    )


def _body_of(side: int, segment: int) -> int:
    """Body index of a segment (0 humerus, 1 radius) of a side (0 left, 1 right)."""
    return 1 + 2 * side + segment


def _masses(model: dict) -> np.ndarray:
    m_h, m_r = model["m_humerus"], model["m_radius"]
    return np.array([model["m_body"], m_h, m_r, m_h, m_r], dtype=float)


def _inertias(model: dict) -> np.ndarray:
    """(5, 3, 3) inertias about each CoM in the body's own (proper) frame.

    Each inertia is a (3,) diagonal or a full (3, 3) matrix given for the left side; the right
    side's is its mirror image M_σ I M_σ (unchanged for a diagonal I).
    """

    def full(i):
        i = np.asarray(i, dtype=float)
        return np.diag(i) if i.ndim == 1 else i

    mirror = np.diag([1.0, -1.0, 1.0])
    hum, rad = full(model["I_humerus"]), full(model["I_radius"])
    return np.array([full(model["I_body"]), hum, rad, mirror @ hum @ mirror, mirror @ rad @ mirror])


# --- complex-analytic differentiation --------------------------------------------------------


def _circle_nodes(radius: float) -> np.ndarray:
    """N_NODES complex times on the circle |t| = radius."""
    return radius * np.exp(2j * np.pi * np.arange(N_NODES) / N_NODES)


def _taylor_derivatives(values: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, ...]:
    """f(0), f'(0), f''(0) of an entire function from its values on a circle.

    Parameters
    ----------
    values : ndarray, shape (N_NODES, ...)
        f at `nodes` (the trapezoidal rule on the circle is spectrally accurate).
    nodes : ndarray, shape (N_NODES,)
        Complex sample times r e^{2πik/N}.
    """
    w = nodes.reshape((-1,) + (1,) * (values.ndim - 1))
    c0 = values.mean(axis=0)
    c1 = (values / w).mean(axis=0)
    c2 = (values / w**2).mean(axis=0)
    return c0.real, c1.real, 2.0 * c2.real


# --- exact positions -------------------------------------------------------------------------


def _frames(model: dict, dx_B: np.ndarray, R_WB: np.ndarray, theta: np.ndarray):
    """Origins (W, relative to x_B at t = 0) and proper rotations R_Wi of the five bodies.

    Parameters
    ----------
    dx_B : ndarray, shape (n, 3)
        x_B − x_B(0), W.
    R_WB : ndarray, shape (n, 3, 3)
    theta : ndarray, shape (n, 4)
        [θsL, θeL, θsR, θeR]. Complex values are allowed throughout.

    Returns
    -------
    origins : ndarray, shape (n, 5, 3)
        Body CoM for B, the shoulder for a humerus, the elbow for a radius (W).
    rotations : ndarray, shape (n, 5, 3, 3)
        R_Wi, a rotation (det +1) for every body, right wings included.
    """
    n = theta.shape[0]
    dtype = np.result_type(dx_B, R_WB, theta)
    origins = np.zeros((n, 5, 3), dtype)
    rotations = np.zeros((n, 5, 3, 3), dtype)
    origins[:, BODY] = dx_B
    rotations[:, BODY] = R_WB
    p_S = np.asarray(model["p_shoulder_B"], dtype=float)
    l_E = np.asarray(model["l_elbow"], dtype=float)
    for side, sigma in SIDES:
        M = _mirror(sigma)
        theta_s, theta_e = theta[:, 2 * side], theta[:, 2 * side + 1]
        R_WH = R_WB @ _rot_x(sigma * theta_s)
        R_WR = R_WB @ _rot_x(sigma * (theta_s + theta_e))
        shoulder = dx_B + R_WB @ (M @ p_S)
        elbow = shoulder + R_WH @ (M @ l_E)
        origins[:, _body_of(side, 0)] = shoulder
        origins[:, _body_of(side, 1)] = elbow
        rotations[:, _body_of(side, 0)] = R_WH
        rotations[:, _body_of(side, 1)] = R_WR
    return origins, rotations


def _path(state: dict, v: np.ndarray, vdot: np.ndarray, t: np.ndarray):
    """(x_B − x_B(0), R_WB, θ) at the (complex) times t along the motion with rates v, v̇."""
    t1 = t[:, None]
    theta = state["theta"] + v[:4] * t1 + 0.5 * vdot[:4] * t1**2
    dx_B = v[4:7] * t1 + 0.5 * vdot[4:7] * t1**2
    R_WB = state["R_WB"] @ _expm_so3(v[7:10] * t1 + 0.5 * vdot[7:10] * t1**2)
    return dx_B, R_WB, theta


def _circle_radius(v: np.ndarray, vdot: np.ndarray) -> float:
    """A time radius r with r × (fastest rotation rate) ≈ 1 (in 1/s; at least 1 s⁻¹)."""
    rate = np.linalg.norm(v[7:10]) + max(abs(v[0]) + abs(v[1]), abs(v[2]) + abs(v[3]))
    accel = np.linalg.norm(vdot[7:10]) + max(
        abs(vdot[0]) + abs(vdot[1]), abs(vdot[2]) + abs(vdot[3])
    )
    return 1.0 / max(rate + math.sqrt(accel), 1.0)


class _Points:
    """Material points: body index, coordinates in the body's proper frame, and a rate.

    `rate` is a velocity of the point *within* its body's frame (only the KS rod points P, which
    move in B with the KS); it is switched off for partial velocities.
    """

    def __init__(self) -> None:
        self.body: list[int] = []
        self.local: list[np.ndarray] = []
        self.rate: list[np.ndarray] = []

    def add(self, body: int, local: np.ndarray, rate: np.ndarray | None = None) -> int:
        self.body.append(body)
        self.local.append(np.asarray(local, dtype=float))
        self.rate.append(np.zeros(3) if rate is None else np.asarray(rate, dtype=float))
        return len(self.body) - 1


def _motion(model: dict, state: dict, v, vdot, points: _Points, point_rates: bool = True):
    """Positions, velocities, accelerations of `points` and rotations of the bodies at t = 0.

    Returns
    -------
    dict with "p" (K, 3) positions relative to x_B (W), "p_dot", "p_ddot" (K, 3) (W),
    "R" (5, 3, 3) R_Wi, "omega", "alpha" (5, 3) angular velocity and acceleration of each body
    in its own frame.
    """
    v, vdot = np.asarray(v, dtype=float), np.asarray(vdot, dtype=float)
    t = _circle_nodes(_circle_radius(v, vdot))
    origins, rotations = _frames(model, *_path(state, v, vdot, t))
    body = np.array(points.body, dtype=int)
    local = np.array(points.local).reshape(-1, 3)
    rate = np.array(points.rate).reshape(-1, 3) * (1.0 if point_rates else 0.0)
    local_t = local[None] + rate[None] * t[:, None, None]  # (N, K, 3)
    positions = origins[:, body] + np.einsum("nkij,nkj->nki", rotations[:, body], local_t)
    p, p_dot, p_ddot = _taylor_derivatives(positions, t)
    R, R_dot, R_ddot = _taylor_derivatives(rotations, t)
    Rt = np.swapaxes(R, -1, -2)
    return {
        "p": p,
        "p_dot": p_dot,
        "p_ddot": p_ddot,
        "R": R,
        "omega": _vee_skew_part(Rt @ R_dot),
        "alpha": _vee_skew_part(Rt @ R_ddot),
    }


def _partial_velocities(model: dict, state: dict, points: _Points):
    """Jacobians by unit motions: Jv (K, 3, 10) of the points (W), Jw (5, 3, 10) (own frames)."""
    columns = [
        _motion(model, state, np.eye(10)[k], np.zeros(10), points, point_rates=False)
        for k in range(10)
    ]
    Jv = np.stack([c["p_dot"] for c in columns], axis=-1)
    Jw = np.stack([c["omega"] for c in columns], axis=-1)
    return Jv, Jw


def _add_coms(model: dict, points: _Points) -> list[int]:
    """Add the five CoMs (B, HL, RL, HR, RR) to `points`; returns their indices."""
    c_H = np.asarray(model["c_humerus"], dtype=float)
    c_R = np.asarray(model["c_radius"], dtype=float)
    ids = [points.add(BODY, np.zeros(3))]
    for side, sigma in SIDES:
        M = _mirror(sigma)
        ids.append(points.add(_body_of(side, 0), M @ c_H))
        ids.append(points.add(_body_of(side, 1), M @ c_R))
    return ids


def _state_arrays(state: dict) -> dict:
    return {
        "x_B": np.asarray(state["x_B"], dtype=float),
        "R_WB": np.asarray(state["R_WB"], dtype=float),
        "theta": np.asarray(state["theta"], dtype=float),
        "v": np.asarray(state["v"], dtype=float),
        "p_rod_ks_B": np.asarray(state["p_rod_ks_B"], dtype=float).reshape(2, 2, 3),
        "v_rod_ks_B": np.asarray(state["v_rod_ks_B"], dtype=float).reshape(2, 2, 3),
    }


def _check_model(model: dict) -> None:
    for key in ("l_elbow", "l_tip"):
        end = np.asarray(model[key], dtype=float)
        if end[0] != 0.0 or np.linalg.norm(end) == 0.0:
            raise ValueError(
                f"{key} = {end.tolist()} m: a segment's link must lie in the KS plane, (0, u, w) "
                "with (u, w) ≠ 0 (docs/model.md, Segments); the plate chord is along x"
            )


# --- kinetic energy and inertial forces ------------------------------------------------------


def _kinetic_energy(model: dict, kin: dict, com_ids: list[int]) -> float:
    """T = ½ Σ m_i |ẋ_i|² + ½ Σ ω_iᵀ I_i ω_i (ω_i, I_i in the body's own frame)."""
    m, inertia = _masses(model), _inertias(model)
    x_dot = kin["p_dot"][com_ids]
    omega = kin["omega"]
    translational = 0.5 * np.sum(m * np.sum(x_dot**2, axis=1))
    rotational = 0.5 * np.einsum("bi,bij,bj->", omega, inertia, omega)
    return float(translational + rotational)


def mass_matrix(model: dict, state: dict) -> np.ndarray:
    """M2 as the Hessian in v of the kinetic energy, by polarisation.

    M_jk = (T(e_j + e_k) − T(e_j − e_k)) / 2 with T evaluated from differentiated exact positions.

    Returns
    -------
    ndarray, shape (10, 10)
    """
    state = _state_arrays(state)
    points = _Points()
    com_ids = _add_coms(model, points)
    eye, zero = np.eye(10), np.zeros(10)

    def energy(u: np.ndarray) -> float:
        return _kinetic_energy(model, _motion(model, state, u, zero, points), com_ids)

    M = np.zeros((10, 10))
    for j in range(10):
        for k in range(j, 10):
            M[j, k] = M[k, j] = 0.5 * (energy(eye[j] + eye[k]) - energy(eye[j] - eye[k]))
    return M


def _inertial_force(model: dict, kin: dict, Jv: np.ndarray, Jw: np.ndarray, com_ids) -> np.ndarray:
    """Σ_i m_i Jv_iᵀ (ẍ_i − g_W) + Jw_iᵀ (I_i α_i + ω_i × I_i ω_i), Euler in the own frames."""
    m, inertia = _masses(model), _inertias(model)
    g_W = np.array([0.0, 0.0, -model["g"]])
    force = np.zeros(10)
    for i, point in enumerate(com_ids):
        force += m[i] * Jv[point].T @ (kin["p_ddot"][point] - g_W)
        omega, alpha = kin["omega"][i], kin["alpha"][i]
        torque = inertia[i] @ alpha + np.cross(omega, inertia[i] @ omega)
        force += Jw[i].T @ torque
    return force


def generalised_inertial_force(model: dict, state: dict, vdot: np.ndarray) -> np.ndarray:
    """F*(v̇) = M2 v̇ + h2 by d'Alembert's principle in virtual-power form (Kane's equations).

    Parameters
    ----------
    vdot : ndarray, shape (10,)
        Generalised acceleration [θ̈ (4), ẍ_B (W), ω̇_B (B)].

    Returns
    -------
    ndarray, shape (10,)
        The inertial-plus-gravity generalised force; h2 is F*(0).
    """
    state = _state_arrays(state)
    points = _Points()
    com_ids = _add_coms(model, points)
    kin = _motion(model, state, state["v"], vdot, points)
    Jv, Jw = _partial_velocities(model, state, points)
    return _inertial_force(model, kin, Jv, Jw, com_ids)


def momentum_rates(model: dict, state: dict, vdot: np.ndarray) -> dict:
    """Time derivatives of the CoM velocity, P and Π along the motion with acceleration v̇.

    Returns
    -------
    dict
        "com_acceleration_W" (3,), "momentum_rate_W" (3,) = Σ m_i ẍ_i and
        "angular_momentum_rate_W" (3,) = dΠ/dt about the (moving) CoM,
        Σ R_Wi (I_i α_i + ω_i × I_i ω_i) + m_i (x_i − x_com) × ẍ_i.
    """
    state = _state_arrays(state)
    points = _Points()
    com_ids = _add_coms(model, points)
    kin = _motion(model, state, state["v"], np.asarray(vdot, dtype=float), points)
    m, inertia = _masses(model), _inertias(model)
    x, x_ddot = kin["p"][com_ids], kin["p_ddot"][com_ids]
    com = m @ x / m.sum()
    momentum_rate = m @ x_ddot
    angular_rate = np.zeros(3)
    for i in range(5):
        omega, alpha = kin["omega"][i], kin["alpha"][i]
        spin_rate = inertia[i] @ alpha + np.cross(omega, inertia[i] @ omega)
        angular_rate += kin["R"][i] @ spin_rate + m[i] * np.cross(x[i] - com, x_ddot[i])
    return {
        "com_acceleration_W": momentum_rate / m.sum(),
        "momentum_rate_W": momentum_rate,
        "angular_momentum_rate_W": angular_rate,
    }


# --- aerodynamics ----------------------------------------------------------------------------


def _plate_normal_left(span_left: np.ndarray) -> np.ndarray:
    """n = e_x × e_s of a *left* plate (segment frame); the right plate uses M_σ n.

    docs/model.md writes n = e_x × e_s for both wings. Taken literally with the right wing's
    mirrored span vector that would be −M_σ n (a reflection flips cross products), and since
    the C_L, C_D fits are not odd/even in β a mirror-symmetric state would then get a side force
    and roll. The reference mirrors the left normal instead.
    """
    e_s = span_left / np.linalg.norm(span_left)
    n = np.cross(E_X, e_s)
    return n / np.linalg.norm(n)


def _strip_coefficients(beta_deg: float) -> tuple[float, float]:
    """Dickinson–Sane fits, β in degrees (seed eq. 17), extended to β < 0 as a flat plate's:
    C_L odd, C_D even (docs/model.md)."""
    b = abs(beta_deg)
    C_L = 0.225 + 1.58 * math.sin(math.radians(2.13 * b - 7.2))
    C_D = 1.92 - 1.55 * math.cos(math.radians(2.04 * b - 9.82))
    return (-C_L if beta_deg < -1e-10 else C_L), C_D


def strip_force(
    v_w: np.ndarray,
    n: np.ndarray,
    t: np.ndarray,
    rho: float,
    dS: float,
    width: float | None = None,
) -> np.ndarray:
    """df of one strip (docs/model.md, Aerodynamics), W.

    Parameters
    ----------
    v_w : ndarray, shape (3,)
        Plate velocity relative to the air, v_a − v_∞ (m/s, W).
    n, t : ndarray, shape (3,)
        Unit plate normal and in-plane axis (W).
    width : float, optional
        The smooth model's width w (m/s; docs/stability.md): |x| → √(x² + w²) and
        sgn x → x / √(x² + w²) in β, the odd extension and e_L's sign. None: the seed's model.
    """
    v_n, v_t = float(v_w @ n), float(v_w @ t)
    v_r = math.hypot(v_n, v_t)
    if v_r == 0.0:
        return np.zeros(3)
    e_D = -(v_n * n + v_t * t) / v_r
    if width is not None:
        a_n, a_t = math.hypot(v_n, width), math.hypot(v_t, width)
        beta_deg = math.degrees(math.atan2(a_n, a_t))  # in (0°, 90°): the fits as they stand
        C_L, C_D = _strip_coefficients(beta_deg)
        # sgn(β) sgn(v_t) of the seed's lift, each regularised; e_L without its sign
        C_L *= (v_n / a_n) * (v_t / a_t)
        e_L = v_n / v_r * t - v_t / v_r * n
        return 0.5 * rho * v_r**2 * dS * (C_L * e_L + C_D * e_D)
    beta_deg = math.degrees(math.atan2(v_n, abs(v_t)))
    C_L, C_D = _strip_coefficients(beta_deg)
    sgn = 1.0 if v_t >= 0.0 else -1.0
    e_L = sgn * (v_n / v_r * t - v_t / v_r * n)
    return 0.5 * rho * v_r**2 * dS * (C_L * e_L + C_D * e_D)


def _edges(outline: dict, f: float) -> tuple[float, float]:
    """(LE, TE) of a segment outline at span fraction f (piecewise linear between stations)."""
    return (
        float(np.interp(f, outline["f"], outline["le"])),
        float(np.interp(f, outline["f"], outline["te"])),
    )


def _covered_span(outline: dict, x: float) -> tuple[float, float]:
    """The span fractions [f_in, f_out] where the membrane covers chord offset x.

    Each piece between stations is a trapezoid-like strip whose edges are linear in f; on it
    the covered fractions solve TE(f) ≤ x ≤ LE(f): two linear inequalities, each giving a
    half-line through its crossing point.
    """
    f_st, le, te = (np.asarray(outline[k], float) for k in ("f", "le", "te"))
    lo, hi = math.inf, -math.inf
    for k in range(len(f_st) - 1):
        f0, f1 = f_st[k], f_st[k + 1]
        a, b = f0, f1
        # TE(f) = te0 + (f − f0) ste ≤ x  and  LE(f) = le0 + (f − f0) sle ≥ x
        for edge, want_below in ((te, True), (le, False)):
            slope = (edge[k + 1] - edge[k]) / (f1 - f0)
            gap = x - edge[k]  # need (f − f0) slope ≤ gap (TE) or ≥ gap (LE)
            if slope == 0.0:
                if (want_below and gap < 0.0) or (not want_below and gap > 0.0):
                    a, b = 1.0, 0.0
                continue
            cross = f0 + gap / slope
            if (slope > 0.0) == want_below:
                b = min(b, cross)
            else:
                a = max(a, cross)
        if a <= b:
            lo, hi = min(lo, a), max(hi, b)
    return lo, hi


def _add_strip_candidates(model: dict, points: _Points) -> list[dict]:
    """Both candidate application points of every strip (one per leading edge).

    Each strip is a dict with the body, the candidate point indices "ahead" (used when v_t ≥ 0)
    and "behind" (v_t < 0), the left-frame normal and in-plane axis, and dS. The membrane of a
    segment lies between its trailing and leading edges TE(f) ≤ x ≤ LE(f) ("planform": span
    fraction stations "f" and edge offsets "le", "te" in m). Spanwise strips: t = e_c = e_x,
    midpoint f, local chord c = LE − TE, the point a quarter chord behind the leading edge
    (x = LE − c/4) or, when the trailing edge leads, a quarter chord in front of it
    (x = TE + c/4). Chordwise strips (radii): t = e_s, equal depths across [min TE, max LE],
    the local span the covered fractions, the point a quarter of it from the tip
    (v_w·e_s ≥ 0) or from the elbow (< 0).
    """
    n_span, n_chord = int(model["n_span"]), int(model["n_chord"])
    ends = (np.asarray(model["l_elbow"], float), np.asarray(model["l_tip"], float))
    outlines = (model["planform"]["humerus"], model["planform"]["radius"])
    strips = []
    for side, sigma in SIDES:
        M = _mirror(sigma)
        for segment, end in enumerate(ends):
            outline = outlines[segment]
            body = _body_of(side, segment)
            s = float(np.linalg.norm(end))
            e_s = end / s
            n = _plate_normal_left(end)
            for j in range(n_span):
                f = (j + 0.5) / n_span
                le, te = _edges(outline, f)
                c = le - te
                strips.append(
                    {
                        "body": body,
                        "ahead": points.add(body, M @ (f * end + (le - 0.25 * c) * E_X)),
                        "behind": points.add(body, M @ (f * end + (te + 0.25 * c) * E_X)),
                        "n": M @ n,
                        "t": M @ E_X,
                        "dS": c * s / n_span,
                    }
                )
            if segment == 1 and model["chordwise"]:
                x_max, x_min = max(outline["le"]), min(outline["te"])
                depth = (x_max - x_min) / n_chord
                for j in range(n_chord):
                    x = x_max - (j + 0.5) * depth
                    f_in, f_out = _covered_span(outline, x)
                    quarter = 0.25 * (f_out - f_in)
                    strips.append(
                        {
                            "body": body,
                            "ahead": points.add(body, M @ ((f_out - quarter) * end + x * E_X)),
                            "behind": points.add(body, M @ ((f_in + quarter) * end + x * E_X)),
                            "n": M @ n,
                            "t": M @ e_s,
                            "dS": depth * (f_out - f_in) * s,
                        }
                    )
    return strips


def _smooth_width(model: dict) -> float | None:
    """The smooth model's width (m/s), or None for the seed's model."""
    return float(model["smooth_width_m_s"]) if model.get("aero_model") == "smooth" else None


def _strip_loads(model: dict, kin: dict, strips: list[dict], x_B: np.ndarray):
    """Every strip's application point as weights of its two candidates ((index, weight)
    pairs), its absolute W position and df.

    The seed's model takes the candidate of the leading edge (weight 1); the smooth model the
    blend α ahead + (1 − α) behind with α = (1 + S(v_t)) / 2, S(v) = v / √(v² + w²): both
    candidates are fixed in one rigid segment, so the blend's position, velocity and
    Jacobian are the same blend of theirs."""
    v_inf = np.asarray(model["v_inf_W"], dtype=float)
    width = _smooth_width(model)
    loads = []
    for strip in strips:
        R = kin["R"][strip["body"]]
        n_W, t_W = R @ strip["n"], R @ strip["t"]
        # v_t is the same at both candidates: they differ along t, and a rigid body does not
        # stretch (and both are fixed in the segment), so either decides which edge leads.
        v_t = (kin["p_dot"][strip["ahead"]] - v_inf) @ t_W
        if width is None:
            weights = [(strip["ahead"] if v_t >= 0.0 else strip["behind"], 1.0)]
        else:
            alpha = 0.5 * (1.0 + v_t / math.hypot(v_t, width))
            weights = [(strip["ahead"], alpha), (strip["behind"], 1.0 - alpha)]
        v_w = sum(w * kin["p_dot"][i] for i, w in weights) - v_inf
        df = strip_force(v_w, n_W, t_W, model["rho"], strip["dS"], width)
        position = x_B + sum(w * kin["p"][i] for i, w in weights)
        loads.append((weights, position, df))
    return loads


def aero_strips(model: dict, state: dict) -> dict:
    """Every strip's application point and force (both families), for tests.

    Returns
    -------
    dict with "points_W" (S, 3), "forces_W" (S, 3) and "body" (S,) (1 HL, 2 RL, 3 HR, 4 RR).
    """
    state = _state_arrays(state)
    points = _Points()
    strips = _add_strip_candidates(model, points)
    kin = _motion(model, state, state["v"], np.zeros(10), points)
    loads = _strip_loads(model, kin, strips, state["x_B"])
    return {
        "points_W": np.array([p for _, p, _ in loads]).reshape(-1, 3),
        "forces_W": np.array([f for _, _, f in loads]).reshape(-1, 3),
        "body": np.array([s["body"] for s in strips], dtype=int),
    }


# --- the whole right-hand side ---------------------------------------------------------------


def reference_dynamics(model: dict, state: dict) -> dict:
    """M2, h2, the generalised forces, v̇ and the derived outputs of one state.

    Parameters
    ----------
    model : dict
        "g" (m/s²), "rho" (kg/m³); "m_body", "m_humerus", "m_radius" (kg); "I_body",
        "I_humerus", "I_radius" (3,) diagonal inertias about the CoMs (kg·m², B / segment
        frames); "c_humerus", "c_radius" (3,) CoMs in the segment frames (left, m);
        "p_shoulder_B" (3,) left shoulder in B; "l_elbow" (3,) elbow in the humerus frame;
        "l_tip" (3,) tip in the radius frame; "q_humerus_rod", "q_radius_rod" (3,) the massed rod
        points Q (segment frames, left); "rod_rest", "rod_k", "rod_b" (2,) l0 (m), k_g (N/m),
        b_g (N·s/m) for (humerus rod, radius rod); "k_joint", "b_joint", "theta0_joint" (2,)
        for (shoulder, elbow), both sides; "planform" {"humerus", "radius"} each {"f", "le",
        "te"} (span-fraction stations, edge offsets along x, m); "n_span", "n_chord" (int), "aero",
        "chordwise" (bool), "v_inf_W" (3,) true wind (m/s, W); optional "aero_model" ("seed",
        default, or "smooth") and "smooth_width_m_s" (the smooth model's w, m/s).
    state : dict
        "x_B" (3,) body CoM (m, W); "R_WB" (3, 3); "theta" (4,) [θsL, θeL, θsR, θeR] (rad);
        "v" (10,) [θ̇sL, θ̇eL, θ̇sR, θ̇eR, ẋ_B (W), ω_B (B)]; "p_rod_ks_B" (2, 2, 3) the KS rod
        points P in B, [side (L, R), rod (humerus, radius)]; "v_rod_ks_B" (2, 2, 3) their
        velocities relative to B (d/dt in B).

    Returns
    -------
    dict
        "M" (10, 10), "h" (10,), "Q_joint", "Q_rod", "Q_aero" (10,), "vdot" (10,) =
        solve(M, Q_joint + Q_rod + Q_aero − h), "aero_force_W" (3,) sum of strip forces,
        "momentum_W" (3,), "angular_momentum_W" (3,) about the CoM, "com_W" (3,) and
        "energy" (J): kinetic + gravity + joint springs + rod springs.
    """
    _check_model(model)
    state = _state_arrays(state)
    x_B, R_WB, theta, v = state["x_B"], state["R_WB"], state["theta"], state["v"]
    m, inertia = _masses(model), _inertias(model)

    # Frames at t = 0 place the body point coincident with each rod point Q.
    origins, rotations = _frames(model, np.zeros((1, 3)), R_WB[None], theta[None])
    points = _Points()
    com_ids = _add_coms(model, points)
    rods = []  # (Q on the segment, body point coincident with Q, P on the KS, side, rod)
    rod_local = (
        np.asarray(model["q_humerus_rod"], float),
        np.asarray(model["q_radius_rod"], float),
    )
    for side, sigma in SIDES:
        for rod in range(2):
            body = _body_of(side, rod)
            q_local = _mirror(sigma) @ rod_local[rod]
            q_B = R_WB.T @ (origins[0, body] + rotations[0, body] @ q_local)
            rods.append(
                (
                    points.add(body, q_local),
                    points.add(BODY, q_B),
                    points.add(
                        BODY, state["p_rod_ks_B"][side, rod], state["v_rod_ks_B"][side, rod]
                    ),
                    side,
                    rod,
                )
            )
    strips = _add_strip_candidates(model, points) if model["aero"] else []

    kin = _motion(model, state, v, np.zeros(10), points)
    Jv, Jw = _partial_velocities(model, state, points)

    M = mass_matrix(model, state)
    h = _inertial_force(model, kin, Jv, Jw, com_ids)

    # Joint spring-dampers (seed u_i).
    k = np.tile(np.asarray(model["k_joint"], float), 2)
    b = np.tile(np.asarray(model["b_joint"], float), 2)
    theta0 = np.tile(np.asarray(model["theta0_joint"], float), 2)
    Q_joint = np.zeros(10)
    Q_joint[:4] = -(k * (theta - theta0) + b * v[:4])
    energy_joint = 0.5 * float(np.sum(k * (theta - theta0) ** 2))

    # Rods (seed eq. 11): +f on Q, −f on the body at the point coincident with Q.
    Q_rod = np.zeros(10)
    energy_rod = 0.0
    for q_id, qb_id, p_id, _side, rod in rods:
        l0, k_g, b_g = (float(model[key][rod]) for key in ("rod_rest", "rod_k", "rod_b"))
        d = kin["p"][p_id] - kin["p"][q_id]
        d_dot = kin["p_dot"][p_id] - kin["p_dot"][q_id]
        if l0 == 0.0:
            f = k_g * d + b_g * d_dot  # zero-length bushing
            energy_rod += 0.5 * k_g * float(d @ d)
        else:
            length = float(np.linalg.norm(d))
            e = d / length
            f = (k_g * (length - l0) + b_g * float(d_dot @ e)) * e
            energy_rod += 0.5 * k_g * (length - l0) ** 2
        Q_rod += (Jv[q_id] - Jv[qb_id]).T @ f

    # Strip aerodynamics (seed eqs. 14–19).
    Q_aero = np.zeros(10)
    aero_force_W = np.zeros(3)
    for weights, _p_W, df in _strip_loads(model, kin, strips, x_B):
        Q_aero += sum(w * Jv[i] for i, w in weights).T @ df
        aero_force_W += df

    vdot = np.linalg.solve(M, Q_joint + Q_rod + Q_aero - h)

    # Derived outputs.
    x = x_B + kin["p"][com_ids]
    x_dot = kin["p_dot"][com_ids]
    com_W = m @ x / m.sum()
    momentum_W = m @ x_dot
    angular_momentum_W = np.zeros(3)
    for i in range(5):
        spin = kin["R"][i] @ inertia[i] @ kin["omega"][i]
        angular_momentum_W += spin + m[i] * np.cross(x[i] - com_W, x_dot[i])
    kinetic = _kinetic_energy(model, kin, com_ids)
    gravity = float(model["g"] * m @ x[:, 2])
    return {
        "M": M,
        "h": h,
        "Q_joint": Q_joint,
        "Q_rod": Q_rod,
        "Q_aero": Q_aero,
        "vdot": vdot,
        "aero_force_W": aero_force_W,
        "momentum_W": momentum_W,
        "angular_momentum_W": angular_momentum_W,
        "com_W": com_W,
        "energy": kinetic + gravity + energy_joint + energy_rod,
    }
