"""An independent swing-state EKF on filterpy's ExtendedKalmanFilter, for the generated one (derive/swing.py).

Its model is written here from Newton's laws, not from the Lagrangian: the payload hangs at p = q + l u(γ),
u = (s₁c₂, s₂, −c₁c₂); the cable pulls it with −T u, so m_p (q̈ + l ü + g e_z) = −T u. Projected on ∂u/∂γᵢ (⊥ u)
that gives γ̈; along u, with u·ü = −|u̇|², T = m_p (l |u̇|² − (q̈ + g e_z)·u). With the UAV's row
m_q q̈ = F b₃ − m_q g e_z + T u, T = μ (l |u̇|² − F b₃·u / m_q), μ = m_q m_p / (m_q + m_p). Jacobians by complex
step (exact to rounding); the discretisation is the one the filter documents (second order in h, the support's
acceleration moving linearly over the period).
"""

from __future__ import annotations

import copy

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter


def rotation(Theta):
    """R = R_z(ψ) R_y(θ) R_x(φ)."""
    ph, th, ps = Theta
    c, s = np.cos, np.sin
    Rx = np.array([[1, 0, 0], [0, c(ph), -s(ph)], [0, s(ph), c(ph)]])
    Ry = np.array([[c(th), 0, s(th)], [0, 1, 0], [-s(th), 0, c(th)]])
    Rz = np.array([[c(ps), -s(ps), 0], [s(ps), c(ps), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def cable(g1, g2):
    """u and its first and second partial derivatives in γ."""
    s1, c1, s2, c2 = np.sin(g1), np.cos(g1), np.sin(g2), np.cos(g2)
    u = np.array([s1 * c2, s2, -c1 * c2])
    u1 = np.array([c1 * c2, 0 * s1, s1 * c2])
    u2 = np.array([-s1 * s2, c2, c1 * s2])
    u11 = np.array([-s1 * c2, 0 * s1, c1 * c2])
    u12 = np.array([-c1 * s2, 0 * s1, -s1 * s2])
    u22 = np.array([-s1 * c2, -s2, c1 * c2])
    return u, u1, u2, u11, u12, u22


def swing_rate(x, a, P):
    """(γ̇, γ̈) of a pendulum of length l on a support accelerating at a."""
    m_q, m_p, l, g = P
    g1, g2, d1, d2 = x
    u, u1, u2, u11, u12, u22 = cable(g1, g2)
    w = np.asarray(a) + np.array([0.0, 0.0, g]) + l * (u11 * d1 * d1 + 2 * u12 * d1 * d2 + u22 * d2 * d2)
    return np.array([d1, d2, -(w @ u1) / (l * (u1 @ u1)), -(w @ u2) / (l * (u2 @ u2))])


def tension(x, Theta, F, P):
    m_q, m_p, l, g = P
    g1, g2, d1, d2 = x
    u, u1, u2, *_ = cable(g1, g2)
    udot = u1 * d1 + u2 * d2
    b3 = rotation(Theta)[:, 2]
    return m_q * m_p / (m_q + m_p) * (l * (udot @ udot) - F * (b3 @ u) / m_q)


def accel_residual(x, Theta, F, P):
    """m_q f − F e_z = T Rᵀ u: the cable's pull in the body frame."""
    u = cable(x[0], x[1])[0]
    return tension(x, Theta, F, P) * (rotation(Theta).T @ u)


def jacobian(f, x, n_out):
    """∂f/∂x by complex step: f must be analytic and written with NumPy's complex-safe functions."""
    x = np.asarray(x, float)
    J = np.zeros((n_out, x.size))
    for k in range(x.size):
        dx = np.zeros(x.size, complex)
        dx[k] = 1e-30j
        J[:, k] = np.imag(np.atleast_1d(f(x + dx))) / 1e-30
    return J


class SwingEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the swing rows' second-order propagation and the three updates, χ²-gated."""

    def __init__(self, P_model, sigma_angle, sigma_rate):
        super().__init__(dim_x=4, dim_z=2)
        self.model = tuple(P_model)
        self.x = np.zeros(4)
        self.P = np.diag([sigma_angle**2, sigma_angle**2, sigma_rate**2, sigma_rate**2])
        self.last = (np.zeros(3), 0.0, 0, 0)  # innovation, NIS, its dimension, gated
        self.noise = None  # after an accelerometer update: its noise's mean, cov(x, d), cov(d), Θ, F, sigma

    def propagate(self, a, adot, h, sigma):
        """One period with the support's acceleration a + adot t; after an accelerometer update, that sample's a
        less the noise it estimated, moving also with the cable's pull, its joint covariance mapped through
        ∂x⁺/∂(x, d)."""
        a, jerk = np.asarray(a, float), np.asarray(adot, float)
        if self.noise is not None:
            d, Pxd, Pdd, Theta, F, sigma_d = self.noise
            R = rotation(Theta)
            a = a - R @ d
            # the cable's pull T u / m_q on the support moves with the swing
            dpull = jacobian(lambda s: tension(s, Theta, F, self.model) * cable(s[0], s[1])[0] / self.model[0],
                             self.x, 3)
            jerk = jerk + dpull @ swing_rate(self.x, a, self.model)
        f = swing_rate(self.x, a, self.model)
        A = jacobian(lambda s: swing_rate(s, a, self.model), self.x, 4)
        B = jacobian(lambda s: swing_rate(self.x, s, self.model), a, 4)
        Ah, Bh = A * h, B * h
        self.F = np.eye(4) + Ah + Ah @ Ah / 2
        self._next = self.x + f * h + (A @ f + B @ jerk) * h * h / 2
        if self.noise is None:
            self.Q = sigma**2 * Bh @ Bh.T
            self.predict()
            return
        J = np.hstack([self.F, -(Bh + Ah @ Bh / 2) @ R])
        self.x = self._next
        self.P = J @ np.block([[self.P, Pxd], [Pxd.T, Pdd]]) @ J.T + max(sigma**2 - sigma_d**2, 0.0) * Bh @ Bh.T
        self.noise = None

    def predict_x(self, u=0):
        self.x = self._next

    def _gated_update(self, z, hx, R, gate, taut=True, trial=None):
        """filterpy's update of trial (default: a copy of this filter; its first four states are the swing), kept
        unless the gate refuses it; returns whether it was kept and trial."""
        trial = copy.deepcopy(self) if trial is None else trial
        H = jacobian(hx, trial.x, len(z))
        trial.update(np.asarray(z, float), lambda s: H, hx, R=R)
        y = np.asarray(trial.y, float).ravel()
        nis = float(y @ trial.SI @ y)
        refused = not taut or not nis <= gate
        if not refused:
            self.x, self.P = trial.x[:4], trial.P[:4, :4]
        self.last = (np.concatenate([y, np.zeros(3 - y.size)]), nis, y.size, int(refused))
        return not refused, trial

    def encoder(self, z, sigma, gate):
        self._gated_update(z, lambda s: s[:2], np.eye(2) * sigma**2, gate)

    def accel(self, f, Theta, F, sigma, gate, tension_min):
        """The force residual's update of the swing and the sample's noise d together (a 7-state filterpy EKF, d's
        prior N(0, sigma² I), z = T Rᵀ u + m_q d with no other noise), kept for the propagation this sample drives."""
        z = self.model[0] * np.asarray(f, float) - np.array([0.0, 0.0, F])
        taut = tension(self.x, Theta, F, self.model) > tension_min
        joint = ExtendedKalmanFilter(dim_x=7, dim_z=3)
        joint.x = np.concatenate([self.x, np.zeros(3)])
        joint.P = np.block([[self.P, np.zeros((4, 3))], [np.zeros((3, 4)), sigma**2 * np.eye(3)]])
        kept, joint = self._gated_update(
            z, lambda s: accel_residual(s[:4], Theta, F, self.model) + self.model[0] * s[4:], np.zeros((3, 3)),
            gate, taut, joint)
        if kept:
            self.noise = (joint.x[4:], joint.P[:4, 4:], joint.P[4:, 4:], np.asarray(Theta, float), F, sigma)

    def load_cell(self, z, Theta, F, sigma, gate):
        self._gated_update([z], lambda s: np.array([tension(s, Theta, F, self.model)]), np.eye(1) * sigma**2, gate)


def body_rates(attitude, t, eps=1e-6):
    """ω of a prescribed attitude Θ(t): [ω]× = Rᵀ Ṙ, Ṙ by central differences."""
    R = rotation(attitude(t))
    W = R.T @ (rotation(attitude(t + eps)) - rotation(attitude(t - eps))) / (2 * eps)
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def thrust_turn(Theta, omega, F, P):
    """ȧ of the thrust F R e_z / m_q as the body turns at ω: (F/m_q) R (ω × e_z)."""
    return F / P[0] * rotation(Theta) @ np.cross(omega, [0.0, 0.0, 1.0])


def coupled_flight(P, duration, dt, thrust, attitude, x0):
    """Truth for the filters: the UAV and its payload under a prescribed thrust F(t) and attitude Θ(t), by RK4 on the
    model above. Returns t, swing states, q̈, T at each step."""
    m_q, m_p, l, g = P

    def accel(t, x):
        Theta, F = attitude(t), thrust(t)
        T = tension(x, Theta, F, P)
        u = cable(x[0], x[1])[0]
        qdd = (F * rotation(Theta)[:, 2] + T * u) / m_q - np.array([0.0, 0.0, g])
        return qdd, T

    def rate(t, x):
        return swing_rate(x, accel(t, x)[0], P)

    n = int(round(duration / dt))
    xs, qdds, Ts = np.zeros((n + 1, 4)), np.zeros((n + 1, 3)), np.zeros(n + 1)
    x = np.asarray(x0, float)
    for k in range(n + 1):
        t = k * dt
        xs[k] = x
        qdds[k], Ts[k] = accel(t, x)
        k1 = rate(t, x)
        k2 = rate(t + dt / 2, x + dt / 2 * k1)
        k3 = rate(t + dt / 2, x + dt / 2 * k2)
        k4 = rate(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(n + 1) * dt, xs, qdds, Ts
