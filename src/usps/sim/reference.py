"""An independent NumPy reference of the plant, the controllers and the closed loop: the second opinion.

Written from the paper's equations as corrected by the derivation (generated/PAPER_CHECK.md); it never
imports the generated code nor the SymPy derivation.  The command derivatives Θ̇_c, Θ̈_c come from a
small hand-written Taylor-mode forward AD (:class:`Jet`, second order in time), never from finite
differences.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from usps import spec

# The functions below run alike on floats, NumPy arrays and Jets (values with two time derivatives): duck-typed,
# as the reference's forward-mode AD needs. Config: a SimConfig, read by attribute (this module imports only spec).
Num = Any
Config = Any

# --- second-order Taylor jets in time: x(t) = c0 + c1 t + c2 t² -------------------------------


class Jet:
    __slots__ = ("c0", "c1", "c2")

    def __init__(self, c0: Num, c1: Num = 0.0, c2: Num = 0.0) -> None:
        self.c0, self.c1, self.c2 = c0, c1, c2

    def __add__(self, o: Num) -> Jet:
        if isinstance(o, Jet):
            return Jet(self.c0 + o.c0, self.c1 + o.c1, self.c2 + o.c2)
        return Jet(self.c0 + o, self.c1, self.c2)

    __radd__ = __add__

    def __neg__(self) -> Jet:
        return Jet(-self.c0, -self.c1, -self.c2)

    def __sub__(self, o: Num) -> Jet:
        return self + (-o)

    def __rsub__(self, o: Num) -> Jet:
        return (-self) + o

    def __mul__(self, o: Num) -> Jet:
        if isinstance(o, Jet):
            return Jet(self.c0 * o.c0, self.c0 * o.c1 + self.c1 * o.c0,
                       self.c0 * o.c2 + self.c1 * o.c1 + self.c2 * o.c0)
        return Jet(self.c0 * o, self.c1 * o, self.c2 * o)

    __rmul__ = __mul__

    def __truediv__(self, o: Num) -> Jet:
        return self * reciprocal(o) if isinstance(o, Jet) else self * (1.0 / o)

    def __rtruediv__(self, o: Num) -> Jet:
        return reciprocal(self) * o

    def __pow__(self, n: int) -> Jet:
        assert n == 2
        return self * self

    @property
    def rate(self) -> Num:
        return self.c1

    @property
    def accel(self) -> Num:
        return 2.0 * self.c2


def _chain(x: Num, f: Num, d1: Num, d2: Num) -> Num:
    """f(x) for a jet x from f(x0), f'(x0), f''(x0)."""
    return Jet(f, d1 * x.c1, d1 * x.c2 + 0.5 * d2 * x.c1 * x.c1)


def reciprocal(x: Num) -> Num:
    if isinstance(x, Jet):
        r = 1.0 / x.c0
        return _chain(x, r, -r * r, 2.0 * r * r * r)
    return 1.0 / x


def sin(x: Num) -> Num:
    if isinstance(x, Jet):
        s, c = math.sin(x.c0), math.cos(x.c0)
        return _chain(x, s, c, -s)
    return math.sin(x)


def cos(x: Num) -> Num:
    if isinstance(x, Jet):
        s, c = math.sin(x.c0), math.cos(x.c0)
        return _chain(x, c, -s, -c)
    return math.cos(x)


def sqrt(x: Num) -> Num:
    if isinstance(x, Jet):
        r = math.sqrt(x.c0)
        return _chain(x, r, 0.5 / r, -0.25 / (r * x.c0))
    return math.sqrt(x)


def tanh(x: Num) -> Num:
    if isinstance(x, Jet):
        t = math.tanh(x.c0)
        return _chain(x, t, 1.0 - t * t, -2.0 * t * (1.0 - t * t))
    return math.tanh(x)


def asin(x: Num) -> Num:
    if isinstance(x, Jet):
        u = 1.0 - x.c0 * x.c0
        return _chain(x, math.asin(x.c0), 1.0 / math.sqrt(u), x.c0 / (u * math.sqrt(u)))
    return math.asin(x)


def atan(x: Num) -> Num:
    if isinstance(x, Jet):
        u = 1.0 + x.c0 * x.c0
        return _chain(x, math.atan(x.c0), 1.0 / u, -2.0 * x.c0 / (u * u))
    return math.atan(x)


def value(x: Num) -> Num:
    return x.c0 if isinstance(x, Jet) else x


# --- the translational dynamics (2), corrected ----------------------------------------------

def mass_matrix(xi1: Num, P: Any) -> Num:
    """(2) M; the paper's entries are right (PAPER_CHECK.md)."""
    m_q, m_p, l, _ = P
    s1, c1, s2, c2 = sin(xi1[3]), cos(xi1[3]), sin(xi1[4]), cos(xi1[4])
    m_t = m_q + m_p
    return [
        [m_t, 0.0, 0.0, m_p * l * c1 * c2, -m_p * l * s1 * s2],
        [0.0, m_t, 0.0, 0.0, m_p * l * c2],
        [0.0, 0.0, m_t, m_p * l * s1 * c2, m_p * l * c1 * s2],
        [m_p * l * c1 * c2, 0.0, m_p * l * s1 * c2, m_p * l * l * c2 * c2, 0.0],
        [-m_p * l * s1 * s2, m_p * l * c2, m_p * l * c1 * s2, 0.0, m_p * l * l],
    ]


def coriolis_matrix(xi1: Num, xi2: Num, P: Any) -> Num:
    """(2) C, with c_45 = -m_p l² γ̇₁ c₂ s₂ (the paper prints c_y)."""
    _, m_p, l, _ = P
    s1, c1, s2, c2 = sin(xi1[3]), cos(xi1[3]), sin(xi1[4]), cos(xi1[4])
    d1, d2 = xi2[3], xi2[4]
    z = 0.0
    return [
        [z, z, z, -m_p * l * (d1 * s1 * c2 + d2 * c1 * s2), -m_p * l * (d1 * c1 * s2 + d2 * s1 * c2)],
        [z, z, z, z, -m_p * l * d2 * s2],
        [z, z, z, m_p * l * (d1 * c1 * c2 - d2 * s1 * s2), m_p * l * (d2 * c1 * c2 - d1 * s1 * s2)],
        [z, z, z, -m_p * l * l * d2 * c2 * s2, -m_p * l * l * d1 * c2 * s2],
        [z, z, z, m_p * l * l * d1 * c2 * s2, z],
    ]


def gravity_vector(xi1: Num, P: Any) -> Num:
    """(2) G with G₃ = (m_q + m_p) g (the paper prints 0)."""
    m_q, m_p, l, g = P
    s1, c1, s2, c2 = sin(xi1[3]), cos(xi1[3]), sin(xi1[4]), cos(xi1[4])
    return [0.0, 0.0, (m_q + m_p) * g, m_p * g * l * s1 * c2, m_p * g * l * c1 * s2]


def _coefficient(e: Num, k: int) -> Num:
    if isinstance(e, Jet):
        return (e.c0, e.c1, e.c2)[k]
    return e if k == 0 else 0.0


def _coefficients(entries: Num) -> Num:
    """Taylor coefficient arrays (c0, c1, c2) of a vector or matrix (nested list) of jets and floats."""
    if isinstance(entries[0], list):
        return [np.array([[_coefficient(e, k) for e in row] for row in entries]) for k in range(3)]
    return [np.array([_coefficient(e, k) for e in entries]) for k in range(3)]


def matvec(A: Num, x: Num) -> Num:
    return [sum((A[i][j] * x[j] for j in range(len(x))), 0.0) for i in range(len(A))]


def accelerations(xi1: Num, xi2: Num, force: Num, P: Any) -> Num:
    """ξ̇₂ from M ξ̇₂ = u − C ξ₂ − G with numpy.linalg.solve (on each Taylor coefficient for jets)."""
    Cx = matvec(coriolis_matrix(xi1, xi2, P), xi2)
    G = gravity_vector(xi1, P)
    rhs = [force[0] - Cx[0] - G[0], force[1] - Cx[1] - G[1], force[2] - Cx[2] - G[2], -Cx[3] - G[3], -Cx[4] - G[4]]
    M = mass_matrix(xi1, P)
    if not any(isinstance(e, Jet) for e in rhs) and not any(isinstance(e, Jet) for row in M for e in row):
        return list(np.linalg.solve(np.array(M, float), np.array(rhs, float)))
    M0, M1, M2 = _coefficients(M)
    r0, r1, r2 = _coefficients(rhs)
    a0 = np.linalg.solve(M0, r0)
    a1 = np.linalg.solve(M0, r1 - M1 @ a0)
    a2 = np.linalg.solve(M0, r2 - M1 @ a1 - M2 @ a0)
    return [Jet(a0[i], a1[i], a2[i]) for i in range(5)]


def payload_position(xi1: Num, P: Any) -> Num:
    l = P[2]
    s1, c1, s2, c2 = sin(xi1[3]), cos(xi1[3]), sin(xi1[4]), cos(xi1[4])
    return [xi1[0] + l * s1 * c2, xi1[1] + l * s2, xi1[2] - l * c1 * c2]


def tension(xi1: Num, xi2: Num, force: Num, P: Any) -> Num:
    """Payload Newton equation along the tether: T = m_p (p̈ + g e_z)·(q − p)/l, p̈ by a jet of ξ₁."""
    acc = accelerations(xi1, xi2, force, P)
    jet = [Jet(xi1[k], xi2[k], 0.5 * acc[k]) for k in range(5)]
    p = payload_position(jet, P)
    pdd = [c.accel for c in p]
    n = [(xi1[k] - p[k].c0) / P[2] for k in range(3)]
    return P[1] * (pdd[0] * n[0] + pdd[1] * n[1] + (pdd[2] + P[3]) * n[2])


def energy(xi1: Num, xi2: Num, P: Any) -> Num:
    M = np.array(mass_matrix(xi1, P), float)
    v = np.asarray(xi2, float)
    m_q, m_p, l, g = P
    return 0.5 * v @ M @ v + m_q * g * xi1[2] + m_p * g * payload_position(xi1, P)[2]


# --- attitude (3), (5) -------------------------------------------------------------------

def thrust_direction(Theta: Num) -> Num:
    """(5) R e_z for R = R_z(ψ) R_y(θ) R_x(φ)."""
    ph, th, ps = Theta
    return [cos(ph) * sin(th) * cos(ps) + sin(ph) * sin(ps), cos(ph) * sin(th) * sin(ps) - sin(ph) * cos(ps),
            cos(ph) * cos(th)]


def euler_rates(Theta: Num) -> Num:
    """Π with Θ̇ = Π ω (the inverse of the matrix (3) prints)."""
    ph, th = Theta[0], Theta[1]
    t, c = math.tan(th), math.cos(th)
    return np.array([[1.0, math.sin(ph) * t, math.cos(ph) * t], [0.0, math.cos(ph), -math.sin(ph)],
                     [0.0, math.sin(ph) / c, math.cos(ph) / c]])


def body_rates(Theta: Num) -> Num:
    """W with ω = W Θ̇ (the matrix (3) prints)."""
    ph, th = Theta[0], Theta[1]
    return [[1.0, 0.0, -sin(th)], [0.0, cos(ph), sin(ph) * cos(th)], [0.0, -sin(ph), cos(ph) * cos(th)]]


def rigid_body(w: Num, tau: Num, J: Num) -> Num:
    J = np.asarray(J, float)
    return (np.asarray(tau, float) - np.cross(w, J * w)) / J


# --- controllers ---------------------------------------------------------------------------

def saturation(kind: str, level: float) -> Callable[[Num], Num]:
    def tanh_sat(s: Num) -> Num:
        return level * tanh(s / level)

    def algebraic_sat(s: Num) -> Num:
        u = s / level
        return level * u / sqrt(1.0 + u * u)

    return {"tanh": tanh_sat, "algebraic": algebraic_sat}[kind]


def payload_force(eq: int, K: Num, sigma: Num, q: Num, qdot: Num, qd: Num, P: Any) -> Num:
    """(18)-(21)."""
    m_t_g = (P[0] + P[1]) * P[3]
    out = []
    for i in range(3):
        qt = q[i] - qd[i]
        k1, k2, k3 = K.kc1[i], K.kc2[i], K.kc3[i]
        if eq == 18:
            f = -k1 * qt - k2 * qdot[i]
        elif eq == 19:
            f = -k1 * sigma(qt) - k2 * sigma(qdot[i])
        elif eq == 20:
            f = -k1 * sigma(qt + k2 * qdot[i])
        else:
            f = -k1 * sigma(k2 * qt + k3 * sigma(qdot[i]))
        out.append(f + (m_t_g if i == 2 else 0.0))
    return out


def uav_force(eq: int, K: Num, sigma: Num, q: Num, qdot: Num, chibar: Num, qd: Num, dqd: Num, ddqd: Num, P: Any) -> Num:
    """(27) F_c = μ(χ) + m_q g e_z + m_q q̈_d with μ from (28)-(31)."""
    out = []
    for i in range(3):
        c1, c2 = q[i] - qd[i], qdot[i] - dqd[i]
        k1, k2, k3 = K.kc1[i], K.kc2[i], K.kc3[i]
        if eq == 28:
            mu = -k1 * c1 - k2 * c2
        elif eq == 29:
            mu = -k1 * sigma(c1) - k2 * sigma(c2)
        elif eq == 30:
            mu = -k1 * sigma(k2 * c1 + k3 * c2)
        else:
            mu = -K.ki[i] * chibar[i] - k1 * c1 - k2 * c2
        out.append(mu + P[0] * ddqd[i] + (P[0] * P[3] if i == 2 else 0.0))
    return out


def attitude_command(Fc: Num, psi: Num) -> Num:
    """(6), (7)."""
    F = sqrt(Fc[0] * Fc[0] + Fc[1] * Fc[1] + Fc[2] * Fc[2])
    phi_c = asin((Fc[0] * sin(psi) - Fc[1] * cos(psi)) / F)
    theta_c = atan((Fc[0] * cos(psi) + Fc[1] * sin(psi)) / Fc[2])
    return F, [phi_c, theta_c, psi]


def limited(Fc: Num, limits: Any) -> tuple[Num, int]:
    """[limits] as docs/flight-loop.md states the law: the vertical force raised to thrust_min, then the horizontal
    force, if it leans beyond tilt_max, shortened to F_z tan(tilt_max) in its own direction. Returns the force and
    which of the two acted (1, 2; usps.spec.LIMITED_BITS). Branches on the values: on jets the derivatives are
    those of the branch taken."""
    if limits is None:
        return Fc, 0
    floor = value(Fc[2]) < limits.thrust_min
    Fz = limits.thrust_min if floor else Fc[2]
    reach = Fz * float(np.tan(limits.tilt_max))
    lean = value(Fc[0]) ** 2 + value(Fc[1]) ** 2 > value(reach) ** 2
    if not lean:
        return [Fc[0], Fc[1], Fz], int(floor)
    shrink = reach / sqrt(Fc[0] * Fc[0] + Fc[1] * Fc[1])
    return [Fc[0] * shrink, Fc[1] * shrink, Fz], int(floor) + 2


def held_rate(dchibar: Num, bits: int, thrust_cut: bool) -> np.ndarray:
    """(31)'s integrator rate with the anti-windup docs/flight-loop.md states: no integration across the tilt cone
    (x, y), none on z while the floor acts and χ̄_z rises (that lowers F_cz), none on z while the thrust is cut."""
    rate = np.array(dchibar, float)
    if bits & 2:
        rate[0:2] = 0.0
    if (bits & 1 and rate[2] > 0) or thrust_cut:
        rate[2] = 0.0
    return rate


def sig(x: Num, a: Num) -> Num:
    return np.sign(x) * np.abs(x) ** a


def homogeneous_pd(e: Num, edot: Num, K: Num) -> Num:
    """(17)."""
    a = K.alpha
    return -np.asarray(K.ktau1) * sig(e, a) - np.asarray(K.ktau2) * sig(edot, 2 * a / (1 + a))


def input_transformation(Theta: Num, Thetadot: Num, ddtheta_c: Num, tau_hat: Num, J: Num) -> Num:
    """(9) corrected: τ = ω × Jω + J Ẇ Θ̇ + J W (Θ̈_c + τ̂); Ẇ by a jet of Θ."""
    Wj = body_rates([Jet(Theta[k], Thetadot[k]) for k in range(3)])
    W = np.array([[value(e) for e in row] for row in Wj])
    Wdot = np.array([[e.c1 if isinstance(e, Jet) else 0.0 for e in row] for row in Wj])
    J = np.asarray(J, float)
    w = W @ Thetadot
    return np.cross(w, J * w) + J * (Wdot @ Thetadot) + J * (W @ (ddtheta_c + tau_hat))


def reference_at(traj: Any, t: float) -> Num:
    """q_d and 4 derivatives (5×3), ψ_c, ψ̇_c, ψ̈_c of q_d = c + a cos(ω t + φ) + v t, ψ_c = ψ₀ + ψ̇ t, or of
    a waypoint reference (its coefficient table, evaluated here in NumPy)."""
    if hasattr(traj, "knots"):
        return traj.eval(t), tuple(traj.yaw_at(t))
    c, a, w, ph, v = (np.asarray(getattr(traj, n), float)
                      for n in ("center", "amplitude", "omega", "phase", "velocity"))
    arg = w * t + ph
    qd = np.array([c + a * np.cos(arg) + v * t, -a * w * np.sin(arg) + v, -a * w**2 * np.cos(arg),
                   a * w**3 * np.sin(arg), a * w**4 * np.cos(arg)])
    return qd, (traj.psi0 + traj.psi_rate * t, traj.psi_rate, 0.0)


class Commands:
    __slots__ = ("Fc", "F", "theta_c", "dtheta_c", "ddtheta_c", "tau_hat", "tau", "dchibar", "limited")
    Fc: Num
    F: Num
    theta_c: Num
    dtheta_c: Num
    ddtheta_c: Num
    tau_hat: Num
    tau: Num
    dchibar: Num
    limited: int


FEEDFORWARD = ("rate", "accel")


def control(params: Any, gains: Any, x: Num, qd: Num, psi: Num = (0.0, 0.0, 0.0), chibar: Num = (0.0, 0.0, 0.0),
            d: Num = (0.0, 0.0, 0.0), feedforward: tuple[str, ...] = FEEDFORWARD, limits: Any = None) -> Num:
    """The whole cascade step on the plant state x (16 with payload, 12 without); the argument order of
    ``bindings.Lib.control``. qd: q_d and its 4 derivatives (5×3); psi: ψ_c, ψ̇_c, ψ̈_c.

    d: known disturbance acceleration on q̈; Θ_c is differentiated along the flow including it.
    feedforward: which command derivatives the attitude loop uses; dropping "rate" (Θ̇_c) or "accel"
    (Θ̈_c) is an ablation for studying the cascade, not a controller of the paper.
    limits: [limits] (flight.Limits) or None: the force projected before the extraction (limited()).
    """
    K, P, J = gains, params.vector, np.asarray(params.J, float)
    eq = K.equation
    sigma = saturation(K.saturation, K.sat_level)
    payload = gains.has_payload
    blocks = spec.state_slices(payload)
    x = np.asarray(x, float)
    q, qdot, Theta, w = (x[blocks[name]] for name in ("q", "v", "Theta", "omega"))
    Thetadot = euler_rates(Theta) @ w

    def force(qj: Num, vj: Num, cb: Num, t_order: int) -> tuple[Num, int]:
        """F_c on jets of order t_order of the reference too, limited; and which limit acted."""
        def ref_jet(k: int) -> Num:
            return [Jet(qd[k][i], qd[k + 1][i], 0.5 * qd[k + 2][i]) if t_order else qd[k][i] for i in range(3)]

        if payload:
            return limited(compensate(payload_force(eq, K, sigma, qj, vj, ref_jet(0), P)), limits)
        return limited(compensate(uav_force(eq, K, sigma, qj, vj, cb, ref_jet(0), ref_jet(1), ref_jet(2), P)), limits)

    def compensate(Fc: Num) -> Num:
        """With K.compensate the force cancels the disturbance it is told: F_c − m d."""
        m = P[0] + P[1] if payload else P[0]
        return [Fc[i] - m * d[i] for i in range(3)] if K.compensate else Fc

    def psi_jet() -> Num:
        return Jet(psi[0], psi[1], 0.5 * psi[2])

    def translational_accel(xi1: Num, xi2: Num, F: Num, Th: Num) -> Num:
        e = thrust_direction(Th)
        if payload:
            a = accelerations(xi1, xi2, [F * e[0], F * e[1], F * e[2]], P)
            return [a[0] + d[0], a[1] + d[1], a[2] + d[2], a[3], a[4]]
        return [F * e[0] / P[0] + d[0], F * e[1] / P[0] + d[1], F * e[2] / P[0] - P[3] + d[2]]

    chi1 = [q[i] - qd[0][i] for i in range(3)]
    Fc0, bits = force(list(q), list(qdot), list(chibar), 0)
    F0, theta0 = attitude_command(Fc0, psi[0])
    if payload:
        xi1, xi2 = list(x[blocks["xi1"]]), list(x[blocks["xi2"]])
    else:
        xi1, xi2 = list(q), list(qdot)
    n = len(xi1)
    # first time derivative of every state along the flow
    a0 = translational_accel(xi1, xi2, F0, list(Theta))
    # second: the same flow evaluated on first-order jets
    xi1_j = [Jet(xi1[k], xi2[k]) for k in range(n)]
    xi2_j = [Jet(xi2[k], a0[k]) for k in range(n)]
    Th_j = [Jet(Theta[k], Thetadot[k]) for k in range(3)]
    cb_j = [Jet(chibar[i], chi1[i]) for i in range(3)]
    ref1 = [[Jet(qd[k][i], qd[k + 1][i]) for i in range(3)] for k in range(3)]
    if payload:
        Fc1 = limited(compensate(payload_force(eq, K, sigma, xi1_j[0:3], xi2_j[0:3], ref1[0], P)), limits)[0]
    else:
        Fc1 = limited(compensate(uav_force(eq, K, sigma, xi1_j, xi2_j, cb_j, ref1[0], ref1[1], ref1[2], P)), limits)[0]
    F1, _ = attitude_command(Fc1, Jet(psi[0], psi[1]))
    a1 = translational_accel(xi1_j, xi2_j, F1, Th_j)
    # second-order jets of the translational state, then Θ_c on them
    xi1_2 = [Jet(xi1[k], xi2[k], 0.5 * a0[k]) for k in range(n)]
    xi2_2 = [Jet(xi2[k], a0[k], 0.5 * a1[k].c1) for k in range(n)]
    cb_2 = [Jet(chibar[i], chi1[i], 0.5 * (qdot[i] - qd[1][i])) for i in range(3)]
    Fc2 = force(xi1_2[0:3], xi2_2[0:3], cb_2, 2)[0]
    _, theta2 = attitude_command(Fc2, psi_jet())

    out = Commands()
    out.Fc = np.array(Fc0, float)
    out.F = F0
    out.theta_c = np.array(theta0, float)
    out.dtheta_c = np.array([t.c1 for t in theta2]) if "rate" in feedforward else np.zeros(3)
    out.ddtheta_c = np.array([t.accel for t in theta2]) if "accel" in feedforward else np.zeros(3)
    e = np.asarray(Theta) - out.theta_c
    # headings are angles modulo 2π: the yaw error the short way round, in (−π, π]
    e[2] = wrap(e[2])
    out.tau_hat = homogeneous_pd(e, Thetadot - out.dtheta_c, K)
    out.tau = input_transformation(np.asarray(Theta), Thetadot, out.ddtheta_c, out.tau_hat, J)
    out.dchibar = np.array(chi1) if eq == 31 else np.zeros(3)
    out.limited = bits
    return out


# --- closed loop and RK4 -----------------------------------------------------------------

def closed_loop(cfg: Config, t: float, x: Num, feedforward: tuple[str, ...] = FEEDFORWARD) -> Num:
    """x' of plant + χ̄ (the simulator's state layout), and the commands."""
    P = cfg.params.vector
    J = np.asarray(cfg.params.J, float)
    payload = cfg.gains.has_payload
    blocks = spec.state_slices(payload)
    n_plant = spec.N_PAYLOAD_STATE if payload else spec.N_UAV_STATE
    qd, psi = reference_at(cfg.trajectory, t)
    c = control(cfg.params, cfg.gains, x[:n_plant], qd, psi, x[n_plant:], cfg.disturbance, feedforward, cfg.limits)
    F = min(c.F, cfg.thrust_max) if cfg.thrust_max > 0 else c.F
    c.dchibar = held_rate(c.dchibar, c.limited, F < c.F)
    tau = np.array([np.clip(c.tau[i], -m, m) if m > 0 else c.tau[i] for i, m in enumerate(cfg.torque_max)])
    d = np.asarray(cfg.disturbance, float)
    Theta, w = x[blocks["Theta"]], x[blocks["omega"]]
    if payload:
        force = F * np.array(thrust_direction(Theta))
        acc = np.array(accelerations(list(x[blocks["xi1"]]), list(x[blocks["xi2"]]), force, P))
        acc[0:3] += d
        rates = x[blocks["xi2"]]
    else:
        acc = F * np.array(thrust_direction(Theta)) / P[0] - np.array([0, 0, P[3]]) + d
        rates = x[blocks["v"]]
    xdot = np.concatenate([rates, acc, euler_rates(Theta) @ w, rigid_body(w, tau, J), c.dchibar])
    return xdot, c, F, tau


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: Num, dt: float) -> np.ndarray:
    k1 = f(t, x)
    k2 = f(t + dt / 2, x + dt / 2 * k1)
    k3 = f(t + dt / 2, x + dt / 2 * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + dt / 6 * (k1 + 2 * (k2 + k3) + k4)


def simulate(cfg: Config, x0: Num, dt: float, n_steps: int, every: int = 1,
             feedforward: tuple[str, ...] = FEEDFORWARD) -> Num:
    """RK4 with the controller evaluated at every stage; returns the sampled states (n_samples × n_x).

    Stops early (shorter result) if the state leaves the model's domain or stops being finite.
    """
    x = np.array(x0, float)
    out = [x.copy()]

    def f(t: float, y: Num) -> Num:
        return closed_loop(cfg, t, y, feedforward)[0]

    swing = [i for i, n in enumerate(cfg.state_names) if n in ("g1", "g2")]
    pitch = cfg.state_names.index("theta")
    for step in range(n_steps):
        try:
            x = rk4_step(f, step * dt, x, dt)
        except (ValueError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError):
            break
        if not np.all(np.isfinite(x)) or np.any(np.abs(x[swing]) >= spec.SWING_LIMIT) or \
                abs(x[pitch]) >= spec.PITCH_LIMIT:
            break
        if (step + 1) % every == 0:
            out.append(x.copy())
    return np.array(out)


# --- the flight-like loop (usps.settings.flight), from its description in usps_sim.h, not from usps_sim.c ------

def payload_jacobian(xi1: Num, P: Any) -> Num:
    """∂p/∂ξ₁ (3×5) of p = q + l (s₁c₂, s₂, −c₁c₂), by hand."""
    l = P[2]
    s1, c1, s2, c2 = math.sin(xi1[3]), math.cos(xi1[3]), math.sin(xi1[4]), math.cos(xi1[4])
    return np.array([[1.0, 0, 0, l * c1 * c2, -l * s1 * s2], [0, 1.0, 0, 0, l * c2],
                     [0, 0, 1.0, l * s1 * c2, l * c1 * s2]])


def drag(v_rel: Num, c: Num) -> Num:
    """Quadratic drag −c |v_rel| v_rel, c = ½ ρ C_d A."""
    v_rel = np.asarray(v_rel, float)
    return -c * np.linalg.norm(v_rel) * v_rel


def drag_forces(xi1: Num, xi2: Num, wind: Num, coefficients: Num, P: Any) -> Num:
    """(f_q, f_p, Q): drag on the UAV, on the payload, and their generalised force by virtual work."""
    Jp = payload_jacobian(xi1, P)
    xi2 = np.asarray(xi2, float)
    f_q = drag(xi2[:3] - wind, coefficients[0])
    f_p = drag(Jp @ xi2 - wind, coefficients[1])
    return f_q, f_p, np.concatenate([f_q, [0.0, 0.0]]) + Jp.T @ f_p


def payload_acceleration_with(xi1: Num, xi2: Num, force: Num, P: Any, Q: Num) -> Num:
    """ξ̇₂ with an extra generalised force Q: M ξ̇₂ = u + Q − C ξ₂ − G."""
    M = np.array(mass_matrix(xi1, P), float)
    rhs = np.array(force + [0.0, 0.0]) - np.array(matvec(coriolis_matrix(xi1, xi2, P), xi2)) - \
        np.array(gravity_vector(xi1, P)) + Q
    return np.linalg.solve(M, rhs)


def tension_with_drag(xi1: Num, xi2: Num, force: Num, wind: Num, coefficients: Num, P: Any) -> Num:
    """T = n·(m_p (p̈ + g e_z) − f_p) from the payload's Newton equation with its drag."""
    _, f_p, Q = drag_forces(xi1, xi2, wind, coefficients, P)
    acc = payload_acceleration_with(xi1, xi2, force, P, Q)
    jet = [Jet(xi1[k], xi2[k], 0.5 * acc[k]) for k in range(5)]
    p = payload_position(jet, P)
    n = np.array([(xi1[k] - p[k].c0) / P[2] for k in range(3)])
    pdd = np.array([c.accel for c in p])
    return float(n @ (P[1] * (pdd + np.array([0, 0, P[3]])) - f_p))


def philox_normals(seed: int, stream: int, counter: tuple[int, ...]) -> list[float]:
    """Four normals of the flight loop from numpy.random.Philox (Random123's Philox4x64-10) at counter[4]."""
    value = sum(int(c) << (64 * i) for i, c in enumerate(counter))
    # numpy advances its counter before each block
    g = np.random.Philox(counter=(value - 1) % 2**256, key=int(seed) + (int(stream) << 64))
    r = [int(v) for v in g.random_raw(4)]
    z: list[float] = []
    for a, b in ((r[0], r[1]), (r[2], r[3])):
        u1 = ((a >> 11) + 1) * 2.0**-53
        u2 = (b >> 11) * 2.0**-53
        radius = math.sqrt(-2.0 * math.log(u1))
        z += [radius * math.cos(2 * math.pi * u2), radius * math.sin(2 * math.pi * u2)]
    return z


class DrydenGusts:
    """The Dryden shaping filters (MIL-HDBK-1797 low altitude), discretised by Van Loan's method."""

    def __init__(self, wind: Num, dt: float, seed: int, stream: int) -> None:
        from scipy.linalg import cholesky, expm, solve_continuous_lyapunov

        ft = min(max(wind.altitude, spec.DRYDEN_MIN_ALTITUDE), 304.8) / 0.3048
        base = 0.177 + 0.000823 * ft
        L_w = 0.3048 * ft
        L_u = L_w / base**1.2
        mean = np.asarray(wind.mean, float)
        V = max(np.linalg.norm(mean), spec.DRYDEN_MIN_AIRSPEED)
        horizontal = np.hypot(mean[0], mean[1])
        self.along = mean[:2] / horizontal if horizontal > 0 else np.array([1.0, 0.0])
        self.sigma = np.array([wind.intensity, wind.intensity, wind.intensity * base**0.4])
        self.mean = mean
        T_u = L_u / V
        self.a = math.exp(-dt / T_u)
        self.s = math.sqrt(1 - self.a**2)
        self.filters = []
        for T in (L_u / V, L_w / V):
            A = np.array([[0.0, 1.0], [-1 / T**2, -2 / T]])
            bb = np.outer([0.0, 1 / T**2], [0.0, 1 / T**2])
            E = expm(np.block([[-A, bb], [np.zeros((2, 2)), A.T]]) * dt)
            Phi = E[2:, 2:].T
            Q = Phi @ E[:2, 2:]
            P = solve_continuous_lyapunov(A, -bb)
            c = math.sqrt(T) * np.array([1.0, math.sqrt(3) * T])
            self.filters.append((Phi, cholesky(0.5 * (Q + Q.T), lower=True), cholesky(P, lower=True), c))
        self.seed, self.stream = seed, stream
        z = philox_normals(seed, stream, (2, 0, 0, 0)) + philox_normals(seed, stream, (2, 0, 1, 0))
        self.xu = z[0]
        self.x = [f[2] @ np.array(z[1 + 2 * k:3 + 2 * k]) for k, f in enumerate(self.filters)]

    def advance(self, step: int) -> None:
        z = (philox_normals(self.seed, self.stream, (1, step, 0, 0))
             + philox_normals(self.seed, self.stream, (1, step, 1, 0)))
        self.xu = self.a * self.xu + self.s * z[0]
        self.x = [f[0] @ x + f[1] @ np.array(z[1 + 2 * k:3 + 2 * k])
                  for k, (f, x) in enumerate(zip(self.filters, self.x))]

    def wind(self) -> Num:
        u = self.sigma[0] * self.xu
        v, w = (self.sigma[1 + k] * (f[3] @ x) for k, (f, x) in enumerate(zip(self.filters, self.x)))
        e = self.along
        return self.mean + np.array([u * e[0] - v * e[1], u * e[1] + v * e[0], w])


def mixer(arm_length: Num, yaw_coefficient: Num) -> Num:
    """B with (F, τ) = B T for the rotor table of usps.spec (quad-X)."""
    a = arm_length / math.sqrt(2)
    return np.array([[1.0] * spec.N_ROTORS, [a * r.y for r in spec.ROTORS], [-a * r.x for r in spec.ROTORS],
                     [-r.spin * yaw_coefficient for r in spec.ROTORS]])


def model_acceleration(params: Any, payload: bool, x: Num, F: Num) -> Num:
    """The controller's model of q̈ at plant state x with thrust F along R e_z (no disturbance)."""
    P = params.vector
    blocks = spec.state_slices(payload)
    force = F * np.array(thrust_direction(x[blocks["Theta"]]))
    if payload:
        return np.array(accelerations(list(x[blocks["xi1"]]), list(x[blocks["xi2"]]), list(force), P))[:3]
    return force / P[0] - np.array([0.0, 0.0, P[3]])


class Observer:
    """The disturbance observer, per tick: the low-pass at rate L of the residual between the measured
    acceleration (finite difference of the measured velocity) and the model's, written from its description."""

    def __init__(self, bandwidth: float, h: float) -> None:
        self.beta = 1.0 - math.exp(-bandwidth * h)
        self.h = h
        self.dhat = np.zeros(3)
        self.last: tuple[np.ndarray, np.ndarray] | None = None

    def update(self, v: Num) -> Num:
        if self.last is not None:
            v_prev, a_prev = self.last
            self.dhat = self.dhat + self.beta * ((v - v_prev) / self.h - a_prev - self.dhat)
        return self.dhat

    def predict(self, v: Num, a: Num) -> None:
        self.last = (np.array(v, float), np.array(a, float))


def wrap(e: Num) -> Num:
    """An angle difference in (−π, π]."""
    return -((-e + math.pi) % (2 * math.pi) - math.pi)


class CommandFilter:
    """θ̈_f = ω²(θ_c − θ_f) − 2ω θ̇_f per axis, the command held over each period, advanced by scipy's expm."""

    def __init__(self, bandwidth: float, h: float) -> None:
        from scipy.linalg import expm

        self.w = bandwidth
        self.Phi = expm(np.array([[0.0, 1.0], [-bandwidth**2, -2 * bandwidth]]) * h)
        self.state: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def step(self, theta_c: Num) -> Num:
        theta_c = np.asarray(theta_c, float)
        if self.state is None:
            self.state = (theta_c.copy(), np.zeros(3), theta_c.copy())
            return theta_c.copy(), np.zeros(3), np.zeros(3)
        theta, rate, held = self.state
        eps = theta - held
        eps[2] = wrap(eps[2])
        nxt = self.Phi @ np.vstack([eps, rate])
        theta, rate = held + nxt[0], nxt[1]
        e_new = theta - theta_c
        e_new[2] = wrap(e_new[2])
        accel = -self.w**2 * e_new - 2 * self.w * rate
        self.state = (theta, rate, theta_c.copy())
        return theta, rate, accel


def simulate_flight(cfg: Config, x0: Num, dt: float, n_steps: int) -> Num:
    """The flight-like loop of a SimConfig, step by step: returns the states after every step (n_steps + 1 × n_x)
    and the rotor thrusts and wind at each of them. Allocation here is the exact inverse B⁻¹: configure rotors that
    never saturate (it raises otherwise)."""
    P = cfg.params.vector
    J = np.asarray(cfg.params.J, float)
    payload = cfg.gains.has_payload
    blocks = spec.state_slices(payload)
    n_plant = spec.N_PAYLOAD_STATE if payload else spec.N_UAV_STATE
    believed = cfg.controller_model or cfg.params
    told = np.asarray(cfg.disturbance, float) if cfg.disturbance_known else np.zeros(3)
    d = np.asarray(cfg.disturbance, float)
    period = cfg.loop.period
    ticks = int(round(period / dt)) if period > 0 else 0
    coefficients = cfg.drag.coefficients if cfg.drag is not None else (0.0, 0.0)
    act = cfg.actuators
    B = mixer(act.arm_length, act.yaw_coefficient) if act is not None else None
    lag = act is not None and act.motor_time_constant > 0
    turbulent = cfg.wind is not None and cfg.wind.sigma > 0
    gusts = DrydenGusts(cfg.wind, dt, cfg.wind.seed, cfg.stream) if turbulent else None
    mean_wind = np.asarray(cfg.wind.mean, float) if cfg.wind is not None else np.zeros(3)
    sigmas = np.array(cfg.noise.sigmas(payload)[:n_plant]) if cfg.noise is not None else np.zeros(n_plant)

    gains = cfg.gains
    observer = cfilter = None
    if cfg.estimator is not None and cfg.estimator.observer:
        observer = Observer(cfg.estimator.bandwidth, period)
        gains = gains.replace(compensate=cfg.estimator.compensate)
    if cfg.commands is not None and cfg.commands.filtered:
        cfilter = CommandFilter(cfg.commands.filter_bandwidth, period)

    def command(t: float, seen: Num, chibar: Num) -> Num:
        qd, psi = reference_at(cfg.trajectory, t)
        c = control(believed, gains, seen, qd, psi, chibar, told, limits=cfg.limits)
        if cfilter is not None:  # the attitude loop on the filtered command, no model derivatives
            Theta, w = seen[blocks["Theta"]], seen[blocks["omega"]]
            c.theta_c, c.dtheta_c, c.ddtheta_c = cfilter.step(c.theta_c)
            Thetadot = euler_rates(Theta) @ w
            e = np.asarray(Theta) - c.theta_c
            e[2] = wrap(e[2])
            c.tau_hat = homogeneous_pd(e, Thetadot - c.dtheta_c, gains)
            c.tau = input_transformation(np.asarray(Theta), Thetadot, c.ddtheta_c, c.tau_hat,
                                         np.asarray(believed.J, float))
        F = min(c.F, cfg.thrust_max) if cfg.thrust_max > 0 else c.F
        tau = np.array([np.clip(c.tau[i], -m, m) if m > 0 else c.tau[i] for i, m in enumerate(cfg.torque_max)])
        c.dchibar = held_rate(c.dchibar, c.limited, F < c.F)
        rotors = None
        if B is not None:
            rotors = np.linalg.solve(B, np.concatenate([[F], tau]))
            if np.any(rotors < 0) or np.any(rotors > act.rotor_thrust_max):
                raise ValueError("the reference allocates without saturation: a rotor left [0, rotor_thrust_max]")
        return F, tau, rotors, c.dchibar

    def xdot(t: float, y: Num, held: Num, wind: Num) -> Num:
        x = y[:n_plant]
        if held is None:
            F, tau, rotors, dchibar = command(t, x, y[n_plant:n_plant + 3])
        else:
            (F, tau, rotors, _), dchibar = held, np.zeros(3)
        out = np.zeros_like(y)
        if B is not None:
            T = y[n_plant + 3:] if lag else rotors
            if lag:
                out[n_plant + 3:] = (rotors - T) / act.motor_time_constant
            wrench = B @ T
            F, tau = wrench[0], wrench[1:]
        Theta, w = x[blocks["Theta"]], x[blocks["omega"]]
        e = np.array(thrust_direction(Theta))
        if payload:
            xi1, xi2 = x[blocks["xi1"]], x[blocks["xi2"]]
            Q = drag_forces(xi1, xi2, wind, coefficients, P)[2]
            acc = payload_acceleration_with(list(xi1), list(xi2), list(F * e), P, Q)
            acc[:3] += d
            rates = xi2
        else:
            v = x[blocks["v"]]
            acc = F * e / P[0] - np.array([0, 0, P[3]]) + d + drag(v - wind, coefficients[0]) / P[0]
            rates = v
        out[:n_plant] = np.concatenate([rates, acc, euler_rates(Theta) @ w, rigid_body(w, tau, J)])
        out[n_plant:n_plant + 3] = dchibar
        return out

    y = np.concatenate([np.asarray(x0, float), np.zeros(spec.N_ROTORS if lag else 0)])
    queue, held, wind = [], None, mean_wind
    states, rotor_log, wind_log = [], [], []
    for step in range(n_steps + 1):
        t = step * dt
        if gusts is not None:
            if step > 0:
                gusts.advance(step)
            wind = gusts.wind()
        if ticks and step % ticks == 0:
            k = step // ticks
            z = sum((philox_normals(cfg.noise.seed, cfg.stream, (0, k, b, 0)) for b in range((n_plant + 3) // 4)), []) \
                if cfg.noise is not None and cfg.noise.on else [0.0] * n_plant
            noisy = cfg.noise is not None and cfg.noise.on
            seen = y[:n_plant] + sigmas * np.array(z[:n_plant]) if noisy else y[:n_plant]
            if observer is not None:
                told = observer.update(seen[blocks["v"]])
            queue.append(command(t, seen, y[n_plant:n_plant + 3]))
            held = queue[max(k - cfg.loop.delay_periods, 0)]
            if observer is not None:  # the wrench the firmware believes it applies over the coming period
                F_applied = (B @ held[2])[0] if B is not None else held[0]
                observer.predict(seen[blocks["v"]], model_acceleration(believed, payload, seen, F_applied))
            if not payload:  # (31)'s integrator, once per period
                y[n_plant:n_plant + 3] += period * queue[-1][3]
        if step == 0 and lag:
            y[n_plant + 3:] = (held or command(0.0, y[:n_plant], y[n_plant:n_plant + 3]))[2]
        states.append(y[:n_plant + 3].copy())
        if B is not None:
            rotor_log.append(y[n_plant + 3:].copy() if lag else
                             (held or command(t, y[:n_plant], y[n_plant:n_plant + 3]))[2])
        wind_log.append(np.array(wind, float))
        if step == n_steps:
            break
        def flow(s: float, v: np.ndarray, held: Num = held, wind: Num = wind) -> np.ndarray:
            return xdot(s, v, held, wind)

        y = rk4_step(flow, t, y, dt)
    return np.array(states), np.array(rotor_log), np.array(wind_log)
