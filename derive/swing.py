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

The specific force in the residual and in the propagation is the same physical sample: the residual update at t_j
uses sample j, and so does the propagation over [t_j, t_{j+1}]. Its noise d_j is in both: the update's measurement
noise m_q d_j and the propagation's input error −R d_j. A filter that takes them as independent is overconfident
(IMU only, mean NEES over 1 000 seeds 4.21 for 4 in fig2a, 4.17 hovering). So the accelerometer's update
estimates d_j with x (the state (x, d), d's prior N(0, σ_a² I) independent of x, z = T Rᵀ u(x) + m_q d exactly)
and keeps the cross-covariance for the propagation that follows, which flies on a − R d̂ and maps the joint
covariance through its Jacobian in (x, d) (swing_predict_correlated): the Kalman filter for noise shared by a
measurement and the next propagation (Anderson & Moore 1979), in its augmented form. That propagation also moves
the input with the cable's pull as the swing moves (the pull's rate, by AD), which fig2a's maneuver needs: with
both, 3.99 in fig2a and 3.98 hovering, on the same seeds.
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


def _propagated(state: SX, a: SX, adot: SX, h: SX) -> tuple[SX, SX, SX, SX]:
    """One period h along the swing rows, A = ∂ẋ/∂x and B = ∂ẋ/∂a by AD at (state, a): the mean
    x + ẋ h + (A ẋ + B ȧ) h²/2, its transition Φ = I + A h + (A h)²/2 to the same order, A h and B h."""
    a_sym = ca.SX.sym("a_at", 3)
    rate_sym = swing_rate(x, a_sym)
    A_sym, B_sym = ca.jacobian(rate_sym, x), ca.jacobian(rate_sym, a_sym)
    rate, A, B = (ca.substitute(ca.substitute(e, a_sym, a), x, state) for e in (rate_sym, A_sym, B_sym))
    Ah, Bh = A * h, B * h
    return state + rate * h + (A @ rate + B @ adot) * (h * h / 2), ca.SX.eye(4) + Ah + Ah @ Ah / 2, Ah, Bh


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
    nxt, Phi, _, Bh = _propagated(x, a, adot, h)
    Pn = Phi @ covariance(P) @ Phi.T + sigma * sigma * (Bh @ Bh.T)
    outs = ca.cse([ca.densify(nxt), ca.densify(packed(Pn))])
    return ca.Function("usps_swing_predict", [x, P, a, adot, h, sigma, p], outs,
                       ["x", "P", "a", "adot", "h", "sigma", "p"], ["x_next", "P_next"])


def cable_pull(Theta: SX, F: SX) -> SX:
    """T u / m_q: the cable's pull on the UAV's acceleration (m/s²), T the model's tension at thrust F and attitude
    Theta, u the cable direction, both of the swing state x."""
    _, T = _tension(Theta, F)
    return T * _converter()(model.cable_direction()) / p[0]


# the joint covariance of (x, d) as the C filter stores it: P packed (spec.SWING_COV), cov(x, d) 4×3 row by row,
# cov(d) the upper triangle of a 3×3 row by row
_CROSS = [(i, 4 + j) for i in range(4) for j in range(3)]
_NOISE = [(4 + i, 4 + j) for i in range(3) for j in range(i, 3)]


def _joint(Pxx: SX, Pxd: SX, Pdd: SX) -> SX:
    """The symmetric 7×7 covariance of (x, d) of its stored blocks."""
    full = ca.SX(7, 7)
    full[:4, :4] = covariance(Pxx)
    for packed_, index in ((Pxd, _CROSS), (Pdd, _NOISE)):
        for k, (i, j) in enumerate(index):
            full[i, j] = full[j, i] = packed_[k]
    return full


def _joint_parts(full: SX) -> tuple[SX, SX, SX]:
    """The stored blocks (P packed, cov(x, d), cov(d)) of a 7×7 covariance of (x, d)."""
    return (packed(full[:4, :4]), ca.vertcat(*[full[i, j] for i, j in _CROSS]),
            ca.vertcat(*[full[i, j] for i, j in _NOISE]))


def swing_predict_correlated() -> Function:
    """usps_swing_predict_correlated: one IMU period h after the accelerometer's update of the sample whose
    acceleration a (= R f − g e_z, its attitude Theta, the thrust F) drives it. That update estimated the sample's
    noise d (body frame) with x: mean d, cross-covariance Pxd (4×3, row by row) and covariance Pdd (3×3 upper
    triangle, row by row). The UAV's acceleration over the period is a − R d plus the thrust's turn ȧ plus the
    cable's pull moving with the swing (∂(T u/m_q)/∂x ẋ, by AD); x⁺ = x + ẋ h + (A ẋ + B ȧ) h²/2 as in
    swing_predict. The joint covariance P₇ of (x, d) goes through x⁺'s Jacobian to the same order in h,
    J = [Φ, −(B h + A B h²/2) R] with Φ = I + A h + (A h)²/2: P⁺ = J P₇ Jᵀ + sigma_q² (B h)(B h)ᵀ, sigma_q (m/s²) the
    input noise the accelerometer's own does not hold (0 for the matched filter)."""
    a, adot, h, sigma_q = ca.SX.sym("a", 3), ca.SX.sym("adot", 3), ca.SX.sym("h"), ca.SX.sym("sigma_q")
    d, Pxd, Pdd = ca.SX.sym("d", 3), ca.SX.sym("Pxd", 12), ca.SX.sym("Pdd", 6)
    Theta, F = ca.SX.sym("Theta", 3), ca.SX.sym("F")
    R = dynamics.attitude_sx(Theta)["R"]
    a_true = a - R @ d
    pull_rate = ca.jacobian(cable_pull(Theta, F), x) @ swing_rate(x, a_true)
    nxt, Phi, Ah, Bh = _propagated(x, a_true, adot + pull_rate, h)
    J = ca.horzcat(Phi, -(Bh + Ah @ Bh / 2) @ R)
    Pn = J @ _joint(P, Pxd, Pdd) @ J.T + sigma_q * sigma_q * (Bh @ Bh.T)
    outs = ca.cse([ca.densify(nxt), ca.densify(packed(Pn))])
    return ca.Function("usps_swing_predict_correlated", [x, P, d, Pxd, Pdd, Theta, F, a, adot, h, sigma_q, p], outs,
                       ["x", "P", "d", "Pxd", "Pdd", "Theta", "F", "a", "adot", "h", "sigma_q", "p"],
                       ["x_next", "P_next"])


def _symmetric(full: SX) -> SX:
    """full's upper triangle mirrored: the covariance stays symmetric whatever rounding does."""
    n = full.shape[0]
    out = ca.SX(n, n)
    for i in range(n):
        for j in range(i, n):
            out[i, j] = out[j, i] = full[i, j]
    return out


def kalman_update(z: SX, hx: SX, noise_var: SX, state: SX = x, prior: SX | None = None) -> list[SX]:
    """[x⁺, P⁺, y, ν] of one EKF update with independent measurement noises (R diagonal), as scalar updates in turn:
    H = ∂h/∂x by AD at the prior, y = z − h(x); for each row k, the innovation against the running estimate
    y_k − H_k (x_k − x), s = H_k P H_kᵀ + r_k, K = P H_kᵀ / s, x_k+1 = x_k + K y_k', and the Joseph form
    P ← (I − K H_k) P (I − K H_k)ᵀ + r_k K Kᵀ, kept symmetric by its upper triangle; ν = Σ y_k'² / s_k. For a linearised
    h this is the batch update exactly (x⁺, P⁺ and ν = yᵀ S⁻¹ y of S = H P Hᵀ + R), without inverting S: its cost
    is a third of the batch one's for the accelerometer's three rows. state and prior (its full covariance) default
    to the swing state x and covariance(P); P⁺ comes back packed for x, full for any other state."""
    n = z.shape[0]
    H = ca.jacobian(hx, state)
    y = z - hx
    Pk: SX = covariance(P) if prior is None else prior
    xk, nis = state, ca.SX(0.0)
    for k in range(n):
        h = H[k, :]
        r = noise_var[k] if noise_var.shape[0] == n else noise_var
        yk = y[k] - h @ (xk - state)
        b = Pk @ h.T
        s = h @ b + r
        gain = b / s
        M = Pk - gain @ b.T  # (I − K H_k) P
        Pk = _symmetric(M - (M @ h.T) @ gain.T + r * (gain @ gain.T))
        xk = xk + gain * yk
        nis = nis + yk * yk / s
    return [xk, packed(Pk) if prior is None else Pk, y, nis]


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
    N) = T Rᵀ u + m_q d, the cable's pull, with T the model's tension at the applied thrust F (N), R of the attitude
    Theta and d the sample's noise (m/s², prior N(0, sigma² I) independent of x; sigma the accelerometer's
    1-sigma). The update is of (x, d) together, z's only noise being d's: the propagation this sample then drives
    (swing_predict_correlated) knows what of its input's error the residual saw. Outputs x⁺, P⁺, y, ν (3 degrees of
    freedom, ν = yᵀ S⁻¹ y with S = H P Hᵀ + m_q² sigma² I), d⁺, P_xd (4×3, row by row), P_dd (3×3 upper triangle,
    row by row) and T at the prior, for the caller's taut gate."""
    z, Theta, F, sigma = ca.SX.sym("z", 3), ca.SX.sym("Theta", 3), ca.SX.sym("F"), ca.SX.sym("sigma")
    d = ca.SX.sym("d", 3)
    R, T = _tension(Theta, F)
    u = _converter()(model.cable_direction())
    noise = sigma * sigma * ca.vertcat(1.0, 0.0, 0.0, 1.0, 0.0, 1.0)  # σ² I, independent of x
    prior = _joint(P, ca.SX.zeros(12), noise)
    xn, Pn, y, nis = (ca.substitute(o, d, ca.SX.zeros(3)) for o in
                      kalman_update(z, T * (R.T @ u) + p[0] * d, ca.SX(0.0), ca.vertcat(x, d), prior))
    Pxx, Pxd, Pdd = _joint_parts(Pn)
    outs = ca.cse([ca.densify(o) for o in (xn[:4], Pxx, y, nis, T, xn[4:], Pxd, Pdd)])
    return ca.Function("usps_swing_update_accel", [x, P, z, Theta, F, sigma, p], outs,
                       ["x", "P", "z", "Theta", "F", "sigma", "p"],
                       ["x_next", "P_next", "y", "nis", "T", "d", "Pxd", "Pdd"])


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
    return documented(swing_predict, swing_predict_correlated, swing_update_encoder, swing_update_accel,
                      swing_update_tension, imu_functions)
