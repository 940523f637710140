"""The swing-state estimator: an extended Kalman filter on x = (γ₁, γ₂, γ̇₁, γ̇₂), derived from the Lagrangian (2).

No vehicle measures the swing. What it has is an IMU (specific force f = Rᵀ(q̈ + g e_z) in the body frame), its
pose (R from the attitude estimate), the thrust it applies and, at best, a 2-axis tether-angle encoder or a load
cell. The filter is built from the model's own rows:

- Propagation: the swing rows of (2), M_γq q̈ + M_γγ γ̈ + (C ξ₂)_γ + G_γ = 0, solved for γ̈ with the UAV's
  acceleration q̈ as an input (a pendulum on an accelerating support). q̈ = R f − g e_z comes from the
  accelerometer, moving over one IMU period h as the thrust turns with the gyro's rates (swing_predict); the
  accelerometer's white noise (isotropic σ_a, so R Σ Rᵀ = σ_a² I) enters as Q = σ_a² (B h)(B h)ᵀ with
  B = ∂γ̈/∂q̈ by AD: the matched filter.
- Updates, each with its Jacobian by AD, the Joseph form P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ and a χ² gate on the
  normalised innovation squared ν = yᵀ S⁻¹ y:
  - encoder: z = (γ₁, γ₂) + noise;
  - accelerometer force residual: z = m_q f − F e_z = T Rᵀ u, u = (p − q)/l the cable direction, T the tension of
    the model at the applied thrust F (the UAV and payload rows together, so T does not depend on the noisy f);
    meaningful while the cable pulls: the runtime gates it on the estimated T;
  - load cell: z = T.

The specific force in the residual and in the propagation is the same physical sample, but the propagation uses
sample j over [t_j, t_{j+1}] and the residual update at t_{j+1} uses sample j + 1: their noises are independent.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import sympy as sp

from derive import dynamics, model
from derive.codegen import SympyToCasadi, documented
from derive.types import SX, Function, Sym
from usps import spec

a_q = sp.Matrix(sp.symbols("aqx aqy aqz", real=True))  # the UAV's acceleration q̈ (inertial), the input


@cache
def swing_acceleration() -> Sym:
    """γ̈ of the swing rows of (2) with q̈ = a_q given: (M_γγ)⁻¹ (−M_γq a_q − (C ξ₂)_γ − G_γ); M_γγ is diagonal."""
    M, C, G = model.mass_matrix(), model.coriolis_matrix(), model.gravity_vector()
    rows = -(M[3:, :3] * a_q) - (C * model.xi2)[3:, 0] - G[3:, 0]
    D = M[3:, 3:]
    assert D[0, 1] == 0 and D[1, 0] == 0, "the swing block of M is not diagonal"
    # expand_trig: sin 2γ₂ as 2 sin γ₂ cos γ₂, whose factors the rest already needs (one sine less per call)
    gdd = sp.Matrix([sp.factor_terms(sp.expand_trig(sp.simplify(rows[i] / D[i, i]))) for i in range(2)])
    assert not gdd.free_symbols & (set(model.q) | set(model.v)), "the swing rows depend on the UAV's q or q'"
    return gdd


@cache
def tension_at_thrust() -> Sym:
    """T of the whole model (2) at the inertial thrust F: the payload's Newton equation along the cable with ξ̇₂ of
    (2), so it needs no measured acceleration."""
    acc = model.accelerations()
    return sp.simplify(model.tether_tension(acc))


# --- CasADi -----------------------------------------------------------------------------------

x = ca.SX.sym("x", 4)
P = ca.SX.sym("P", spec.N_SWING_COV)
p = dynamics.p


def _converter(**extra: SX) -> SympyToCasadi:
    """SymPy → SX with the swing state bound to x (the UAV's q, q̇ to 0: nothing here depends on them)."""
    zero = [ca.SX(0.0)] * 3
    mapping = model.bind(zero + [x[0], x[1]], zero + [x[2], x[3]], [extra.pop(f"F{k}", ca.SX(0.0)) for k in range(3)],
                         [p[k] for k in range(4)])
    for k in range(3):
        if f"a{k}" in extra:
            mapping[a_q[k]] = extra.pop(f"a{k}")
    return SympyToCasadi(mapping)


def swing_rate(state: SX, a: SX) -> SX:
    """ẋ = (γ̇, γ̈(γ, γ̇, q̈)) of the swing rows, at SX arguments."""
    conv = _converter(a0=a[0], a1=a[1], a2=a[2])
    gdd = conv(swing_acceleration())
    return ca.substitute(ca.vertcat(x[2], x[3], gdd), x, state)


def covariance(packed: SX) -> SX:
    """The symmetric 4×4 P of its upper triangle (spec.SWING_COV's order)."""
    full = ca.SX(4, 4)
    for k, (i, j) in enumerate(spec.SWING_COV_INDEX):
        full[i, j] = packed[k]
        full[j, i] = packed[k]
    return full


def packed(full: SX) -> SX:
    """The upper triangle of a symmetric 4×4: only it is stored, so P stays symmetric whatever rounding does."""
    return ca.vertcat(*[full[i, j] for i, j in spec.SWING_COV_INDEX])


def swing_predict() -> Function:
    """usps_swing_predict: one IMU period h of the EKF along the swing rows of (2) (A = ∂ẋ/∂x, B = ∂ẋ/∂a by AD at
    the prior), with the UAV's acceleration a(t) = a + ȧ t (inertial, m/s², m/s³; a = R f − g e_z, ȧ the thrust's
    turn with the body rates): x⁺ = x + ẋ h + (A ẋ + B ȧ) h²/2, P⁺ = Φ P Φᵀ + sigma² (B h)(B h)ᵀ with
    Φ = I + A h + (A h)²/2, sigma the accelerometer's 1-sigma (m/s², isotropic). The local error is O(h³), about
    1e-8 of the state for the swing's 2 s period at a millisecond IMU period. Φ keeps its second-order term: the
    first-order I + A h of an undamped oscillator grows by (ω h)² per step, which made the filter measurably
    conservative (mean NEES 3.50 for 4 on the open-loop truth of the tests); the noise's own O(h²) term is below
    rounding. Holding a (ȧ = 0) would leave an error the closed loop correlates with the estimate's."""
    a, adot, h, sigma = ca.SX.sym("a", 3), ca.SX.sym("adot", 3), ca.SX.sym("h"), ca.SX.sym("sigma")
    rate = swing_rate(x, a)
    A, B = ca.jacobian(rate, x), ca.jacobian(rate, a)
    Ah, Bh = A * h, B * h
    Phi = ca.SX.eye(4) + Ah + Ah @ Ah / 2
    Pn = Phi @ covariance(P) @ Phi.T + sigma * sigma * (Bh @ Bh.T)
    nxt = x + rate * h + (A @ rate + B @ adot) * (h * h / 2)
    outs = ca.cse([ca.densify(nxt), ca.densify(packed(Pn))])
    return ca.Function("usps_swing_predict", [x, P, a, adot, h, sigma, p], outs,
                       ["x", "P", "a", "adot", "h", "sigma", "p"], ["x_next", "P_next"])


def kalman_update(z: SX, hx: SX, noise_var: SX) -> list[SX]:
    """[x⁺, P⁺, y, ν] of one EKF update with independent measurement noises (R diagonal), as scalar updates in turn:
    H = ∂h/∂x by AD at the prior, y = z − h(x); for each row k, the innovation against the running estimate
    y_k − H_k (x_k − x), s = H_k P H_kᵀ + r_k, K = P H_kᵀ / s, x_k+1 = x_k + K y_k', and the Joseph form
    P ← (I − K H_k) P (I − K H_k)ᵀ + r_k K Kᵀ, kept symmetric by its upper triangle; ν = Σ y_k'² / s_k. For a linearised
    h this is the batch update exactly (x⁺, P⁺ and ν = yᵀ S⁻¹ y of S = H P Hᵀ + R), without inverting S: its cost
    is a third of the batch one's for the accelerometer's three rows."""
    n = z.shape[0]
    H = ca.jacobian(hx, x)
    y = z - hx
    xk, Pk, nis = x, covariance(P), ca.SX(0.0)
    for k in range(n):
        h = H[k, :]
        r = noise_var[k] if noise_var.shape[0] == n else noise_var
        yk = y[k] - h @ (xk - x)
        b = Pk @ h.T
        s = h @ b + r
        gain = b / s
        M = Pk - gain @ b.T  # (I − K H_k) P
        Pk = covariance(packed(M - (M @ h.T) @ gain.T + r * (gain @ gain.T)))
        xk = xk + gain * yk
        nis = nis + yk * yk / s
    return [xk, packed(Pk), y, nis]


def _attitude_thrust(Theta: SX, F: SX) -> tuple[SX, SX]:
    R = dynamics.attitude_sx(Theta)["R"]
    return R, F * R[:, 2]


def swing_update_encoder() -> Function:
    """usps_swing_update_encoder: the EKF update by a 2-axis tether-angle encoder, z = (γ₁, γ₂) + noise of 1-sigma
    sigma (rad): x⁺, P⁺ (Joseph form), the innovation y and its NIS ν = yᵀ S⁻¹ y (χ² with 2 degrees of freedom)."""
    z, sigma = ca.SX.sym("z", 2), ca.SX.sym("sigma")
    outs = ca.cse([ca.densify(o) for o in kalman_update(z, x[0:2], sigma * sigma)])
    return ca.Function("usps_swing_update_encoder", [x, P, z, sigma], outs, ["x", "P", "z", "sigma"],
                       ["x_next", "P_next", "y", "nis"])


def _tension(Theta: SX, F: SX) -> tuple[SX, SX]:
    R, thrust = _attitude_thrust(Theta, F)
    conv = _converter(F0=thrust[0], F1=thrust[1], F2=thrust[2])
    return R, conv(tension_at_thrust())


def swing_update_accel() -> Function:
    """usps_swing_update_accel: the EKF update by the accelerometer's force residual z = m_q f − F e_z (body frame,
    N) = T Rᵀ u, the cable's pull, with T the model's tension at the applied thrust F (N) and R of the attitude Theta;
    sigma is the accelerometer's 1-sigma (m/s²), so z's is m_q sigma. Outputs x⁺, P⁺, y, ν (3 degrees of freedom)
    and T at the prior, for the caller's taut gate."""
    z, Theta, F, sigma = ca.SX.sym("z", 3), ca.SX.sym("Theta", 3), ca.SX.sym("F"), ca.SX.sym("sigma")
    R, T = _tension(Theta, F)
    u = _converter()(model.cable_direction())
    hx = T * (R.T @ u)
    s = p[0] * sigma
    outs = ca.cse([ca.densify(o) for o in kalman_update(z, hx, s * s) + [T]])
    return ca.Function("usps_swing_update_accel", [x, P, z, Theta, F, sigma, p], outs,
                       ["x", "P", "z", "Theta", "F", "sigma", "p"], ["x_next", "P_next", "y", "nis", "T"])


def swing_update_tension() -> Function:
    """usps_swing_update_tension: the EKF update by a load cell, z = T + noise of 1-sigma sigma (N), T the model's
    tension at the applied thrust F (N) and attitude Theta. Outputs x⁺, P⁺, y, ν (1 degree of freedom) and T at
    the prior."""
    z, Theta, F, sigma = ca.SX.sym("z", 1), ca.SX.sym("Theta", 3), ca.SX.sym("F"), ca.SX.sym("sigma")
    _, T = _tension(Theta, F)
    outs = ca.cse([ca.densify(o) for o in kalman_update(z, ca.vertcat(T), sigma * sigma) + [T]])
    return ca.Function("usps_swing_update_tension", [x, P, z, Theta, F, sigma, p], outs,
                       ["x", "P", "z", "Theta", "F", "sigma", "p"], ["x_next", "P_next", "y", "nis", "T"])


def imu_functions() -> list[Function]:
    """usps_imu_specific_force(Theta, qdd, p) → f = Rᵀ(q̈ + g e_z): what an accelerometer on the UAV measures (body
    frame, m/s²), q̈ the plant's with every force in it; usps_imu_acceleration(Theta, f, omega, F, p) → (a, ȧ): the
    UAV's acceleration R f − g e_z the EKF propagates with, from a measured f and attitude, and its rate over the
    coming period as the thrust F R e_z turns with the body rates omega (gyro): ȧ = (F/m_q) R (omega × e_z)."""
    Theta, qdd, f, w, F = ca.SX.sym("Theta", 3), ca.SX.sym("qdd", 3), ca.SX.sym("f", 3), ca.SX.sym("omega", 3), \
        ca.SX.sym("F")
    R = dynamics.attitude_sx(Theta)["R"]
    e_z = ca.vertcat(0.0, 0.0, 1.0)
    specific = ca.cse(R.T @ (qdd + p[3] * e_z))
    accel = ca.cse([R @ f - p[3] * e_z, F / p[0] * (R @ ca.cross(w, e_z))])
    return [ca.Function("usps_imu_specific_force", [Theta, qdd, p], [specific], ["Theta", "qdd", "p"], ["f"]),
            ca.Function("usps_imu_acceleration", [Theta, f, w, F, p], accel, ["Theta", "f", "omega", "F", "p"],
                        ["a", "adot"])]


def functions() -> list[tuple[Function, str]]:
    """[(function, doc)] of every generated entry point of this module."""
    return documented(swing_predict, swing_update_encoder, swing_update_accel, swing_update_tension, imu_functions)
