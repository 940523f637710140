"""The paper's cascade controller as CasADi kernels, one per controller and saturation.

Each kernel maps (plant state, χ̄, reference, p, J, gains) to the whole control
step: F_c, F, Θ_c, Θ̇_c, Θ̈_c, τ̂, τ and χ̄̇.  Θ̇_c and Θ̈_c are exact total time
derivatives along the closed-loop flow, by CasADi forward-mode AD (jtimes);
never finite differences.
"""

import casadi as ca

from derive import dynamics, layout

p, Jd = dynamics.p, dynamics.Jd
# known disturbance acceleration on the UAV's q̈: the commands are differentiated along the flow including it
d_known = ca.SX.sym("d", 3)
chibar = ca.SX.sym("chibar", layout.N_CHIBAR)
ref = ca.SX.sym("r", layout.N_REFERENCE)
gains = ca.SX.sym("k", layout.N_GAINS)


def gain(name):
    if name in layout.GAIN_VECTORS:
        i = 3 * layout.GAIN_VECTORS.index(name)
        return gains[i:i + 3]
    return gains[3 * len(layout.GAIN_VECTORS) + layout.GAIN_SCALARS.index(name)]


def reference(name):
    if name in layout.REFERENCE:
        i = 3 * layout.REFERENCE.index(name)
        return ref[i:i + 3]
    return ref[3 * len(layout.REFERENCE) + layout.REFERENCE_YAW.index(name)]


def reference_rate():
    """d/dt of the reference vector: each derivative shifts up one slot; q_d⁽⁵⁾ and ψ_c⁽³⁾ never enter."""
    zero3 = ca.SX.zeros(3)
    return ca.vertcat(reference("dqd"), reference("ddqd"), reference("d3qd"), reference("d4qd"), zero3,
                      reference("dpsi_c"), reference("ddpsi_c"), 0)


# --- saturations (Section II-A): smooth, strictly increasing, C², bounded derivatives ----------

def tanh_sat(s):
    return ca.tanh(s)


def algebraic_sat(s):
    """s / sqrt(1 + s²): C^∞, |σ| < 1, σ'(0) = 1 like tanh, slower tails."""
    return s / ca.sqrt(1 + s * s)


SATURATION = {"tanh": tanh_sat, "algebraic": algebraic_sat}


def saturated(sigma):
    """σ scaled to the level d₀ = sat_level: d₀ σ(s/d₀), so |σ| ≤ d₀ and σ'(0) = 1."""
    d0 = gain("sat_level")
    return lambda s: d0 * sigma(s / d0)


# --- translational force controllers for the slung payload, (18)–(21) ---------------------

def payload_force(equation, sigma, q, qdot):
    q_tilde = q - reference("qd")
    m_t = p[0] + p[1]
    gravity = m_t * p[3] * ca.vertcat(0, 0, 1)
    k1, k2, k3 = gain("kc1"), gain("kc2"), gain("kc3")
    if equation == 18:  # (18) PD + gravity compensation
        return -k1 * q_tilde - k2 * qdot + gravity
    if equation == 19:  # (19) saturated PD
        return -k1 * sigma(q_tilde) - k2 * sigma(qdot) + gravity
    if equation == 20:  # (20) nested saturation
        return -k1 * sigma(q_tilde + k2 * qdot) + gravity
    if equation == 21:  # (21) doubly nested saturation
        return -k1 * sigma(k2 * q_tilde + k3 * sigma(qdot)) + gravity
    raise ValueError(equation)


# --- UAV tracking, (27)–(31) ----------------------------------------------------------

def uav_force(equation, sigma, q, qdot):
    """(27) F_c = μ(χ) + m_q g e_z + m_q q̈_d, χ = (q − q_d, q̇ − q̇_d)."""
    chi1, chi2 = q - reference("qd"), qdot - reference("dqd")
    k1, k2, k3 = gain("kc1"), gain("kc2"), gain("kc3")
    if equation == 28:  # (28) μ = K χ with K = −[diag(k_c1) diag(k_c2)]
        mu = -k1 * chi1 - k2 * chi2
    elif equation == 29:  # (29)
        mu = -k1 * sigma(chi1) - k2 * sigma(chi2)
    elif equation == 30:  # (30)
        mu = -k1 * sigma(k2 * chi1 + k3 * chi2)
    elif equation == 31:  # (31) PID: μ = K₁ χ̄ + K χ, χ̄̇ = χ₁, K₁ = −diag(k_i)
        mu = -gain("ki") * chibar - k1 * chi1 - k2 * chi2
    else:
        raise ValueError(equation)
    return mu + p[0] * p[3] * ca.vertcat(0, 0, 1) + p[0] * reference("ddqd")


def integrator_rate(equation, q):
    return q - reference("qd") if equation == 31 else ca.SX.zeros(3)


# --- attitude extraction (5)–(7) ---------------------------------------------------------

def attitude_command(Fc):
    """(6) F = ‖F_c‖, (7) φ_c = asin[(F_cx s_ψ − F_cy c_ψ)/F], θ_c = atan[(F_cx c_ψ + F_cy s_ψ)/F_cz]."""
    psi_c = reference("psi_c")
    F = ca.norm_2(Fc)
    phi_c = ca.asin((Fc[0] * ca.sin(psi_c) - Fc[1] * ca.cos(psi_c)) / F)
    theta_c = ca.atan((Fc[0] * ca.cos(psi_c) + Fc[1] * ca.sin(psi_c)) / Fc[2])
    return F, ca.vertcat(phi_c, theta_c, psi_c)


# --- attitude loop: (17) and the corrected (9) --------------------------------------------

def sig(x, a):
    """sig^a(x) = sign(x)|x|^a, elementwise (Section II-A)."""
    return ca.sign(x) * ca.fabs(x) ** a


def homogeneous_pd(e, edot):
    """(17) τ̂ = −k_τ1 sig^α(e_Θ) − k_τ2 sig^{2α/(1+α)}(ė_Θ)."""
    alpha = gain("alpha")
    return -gain("ktau1") * sig(e, alpha) - gain("ktau2") * sig(edot, 2 * alpha / (1 + alpha))


def input_transformation(Theta, Thetadot, ddtheta_c, tau_hat):
    """(9) as derived: τ = ω × Jω + J Ẇ Θ̇ + J W (Θ̈_c + τ̂), ω = W Θ̇."""
    att = dynamics.attitude_sx(Theta, Thetadot)
    w = att["W"] @ Thetadot
    return ca.cross(w, Jd * w) + Jd * (att["Wdot"] @ Thetadot) + Jd * (att["W"] @ (ddtheta_c + tau_hat))


# --- the whole step -----------------------------------------------------------------

def control_kernel(family, equation, saturation):
    """One kernel: family 'payload' (16-state plant) or 'uav' (12-state plant)."""
    sigma = saturated(SATURATION[saturation])
    if family == "payload":
        x = dynamics.x_payload
        q, qdot, Theta, w = x[0:3], x[5:8], x[10:13], x[13:16]
        Fc = payload_force(equation, sigma, q, qdot)
    else:
        x = dynamics.x_uav
        q, qdot, Theta, w = x[0:3], x[3:6], x[6:9], x[9:12]
        Fc = uav_force(equation, sigma, q, qdot)
    F, theta_c = attitude_command(Fc)
    att = dynamics.attitude_sx(Theta)
    Thetadot = att["Pi"] @ w

    # the closed-loop flow the commands move along: thrust F along the actual R e_z plus the known
    # disturbance d; ω̇ is not needed since Θ̇_c does not depend on ω (asserted)
    if family == "payload":
        acc = dynamics.payload_acceleration_sx(x[0:5], x[5:10], F * att["R"][:, 2], p)
        acc[0:3] = acc[0:3] + d_known
        xdot = ca.vertcat(x[5:10], acc, Thetadot, ca.SX.zeros(3))
    else:
        acc = F * att["R"][:, 2] / p[0] - ca.vertcat(0, 0, p[3]) + d_known
        xdot = ca.vertcat(x[3:6], acc, Thetadot, ca.SX.zeros(3))
    dchibar = integrator_rate(equation, q)
    z = ca.vertcat(x, chibar, ref)
    zdot = ca.vertcat(xdot, dchibar, reference_rate())
    dtheta_c = ca.jtimes(theta_c, z, zdot)
    assert not ca.depends_on(dtheta_c, w), "Θ̇_c must not depend on ω"
    assert not ca.depends_on(dtheta_c, ca.vertcat(reference("d4qd"), reference("ddpsi_c"))), "Θ̇_c: order"
    ddtheta_c = ca.jtimes(dtheta_c, z, zdot)

    tau_hat = homogeneous_pd(Theta - theta_c, Thetadot - dtheta_c)
    tau = input_transformation(Theta, Thetadot, ddtheta_c, tau_hat)

    name = f"usps_ctrl_{family}_{equation}" + (f"_{saturation}" if equation in layout.SATURATED else "")
    outs = [Fc, F, theta_c, dtheta_c, ddtheta_c, tau_hat, tau, dchibar]
    out_names = ["Fc", "F", "theta_c", "dtheta_c", "ddtheta_c", "tau_hat", "tau", "dchibar"]
    outs = ca.cse([ca.densify(o) for o in outs])
    return ca.Function(name, [x, chibar, ref, d_known, p, Jd, gains], outs, ["x", "chibar", "r", "d", "p", "J", "k"],
                       out_names)


def kernels():
    """{(equation, saturation): kernel} for every controller × saturation (the unsaturated ones once)."""
    out = {}
    for family, table in (("payload", layout.PAYLOAD_CONTROLLERS), ("uav", layout.UAV_CONTROLLERS)):
        for equation in table.values():
            for s in layout.saturations_of(equation):
                out[(equation, s)] = control_kernel(family, equation, s)
    return out
