"""The paper's control equations, each written once, for both symbolic backends.

Every function here takes a backend (``SYMPY`` or ``CASADI``) and reads like the equation it
implements. With ``SYMPY`` the derivation and the paper check (``derive/check.py``) prove it; with
``CASADI`` the controller kernels (``derive/controllers.py``) differentiate it and emit it as C. One
formula, so the form that is proven is the form that reaches the C code.

Vectors are 3×1 (SymPy Matrix or CasADi SX). The paper's diagonal gain matrices are 3-vectors:
``b.mul(k, x)`` is diag(k) x. Saturations and sig^α are written per scalar and applied entrywise.
"""

from __future__ import annotations

from derive.types import Backend, Function, Value


class _Sympy:
    """SymPy: entrywise products and maps spelled out (Matrix * Matrix is a matrix product)."""

    name = "sympy"

    def __init__(self) -> None:
        import sympy as sp

        self.sp = sp
        for fn in ("sin", "cos", "tan", "tanh", "sqrt", "asin", "atan", "sign"):
            setattr(self, fn, getattr(sp, fn))
        self.fabs = sp.Abs
        self.fmax = sp.Max
        self.ceil = sp.ceiling
        self.pi = sp.pi

    def vec(self, *entries: Value) -> Value:
        return self.sp.Matrix(entries)

    def mul(self, a: Value, b: Backend) -> Value:
        if isinstance(a, self.sp.MatrixBase) and isinstance(b, self.sp.MatrixBase):
            return a.multiply_elementwise(b)
        return a * b

    def div(self, a: Value, b: Backend) -> Value:
        if isinstance(a, self.sp.MatrixBase) and isinstance(b, self.sp.MatrixBase):
            return self.sp.Matrix([x / y for x, y in zip(a, b)])
        return a / b

    def map(self, f: Function, x: Value) -> Value:
        return x.applyfunc(f) if isinstance(x, self.sp.MatrixBase) else f(x)

    def cross(self, a: Value, b: Backend) -> Value:
        return a.cross(b)

    def norm(self, v: Value) -> Value:
        return self.sp.sqrt(sum(e**2 for e in v))


class _Casadi:
    """CasADi SX: every operation is already entrywise on vectors."""

    name = "casadi"

    def __init__(self) -> None:
        import casadi as ca

        self.ca = ca
        for fn in ("sin", "cos", "tan", "tanh", "sqrt", "asin", "atan", "sign", "fabs", "ceil", "fmax"):
            setattr(self, fn, getattr(ca, fn))
        self.pi = 3.141592653589793

    def vec(self, *entries: Value) -> Value:
        return self.ca.vertcat(*entries)

    def mul(self, a: Value, b: Backend) -> Value:
        return a * b

    def div(self, a: Value, b: Backend) -> Value:
        return a / b

    def map(self, f: Function, x: Value) -> Value:
        return f(x)

    def cross(self, a: Value, b: Backend) -> Value:
        return self.ca.cross(a, b)

    def norm(self, v: Value) -> Value:
        return self.ca.norm_2(v)


SYMPY = _Sympy()
CASADI = _Casadi()


# --- saturations (Section II-A): smooth, strictly increasing, C², bounded derivatives -------------

def tanh_sat(b: Backend, s: Value) -> Value:
    return b.tanh(s)


def algebraic_sat(b: Backend, s: Value) -> Value:
    """s / sqrt(1 + s²): C^∞, |σ| < 1, σ'(0) = 1 like tanh, slower tails."""
    return s / b.sqrt(1 + s * s)


SATURATION = {"tanh": tanh_sat, "algebraic": algebraic_sat}


def saturation(b: Backend, kind: str, d0: Value) -> Value:
    """σ scaled to the level d₀ = sat_level: d₀ σ(s/d₀), so |σ| ≤ d₀ and σ'(0) = 1."""
    sigma = SATURATION[kind]
    return lambda s: b.map(lambda u: d0 * sigma(b, u / d0), s)


def sig(b: Backend, x: Value, a: Value) -> Value:
    """sig^a(x) = sign(x)|x|^a, entrywise (Section II-A)."""
    return b.map(lambda u: b.sign(u) * b.fabs(u) ** a, x)


# --- translational force controllers for the slung payload, (18)–(21) ------------------------

def payload_force(b: Backend, equation: int, sigma: Value, q_tilde: Value, qdot: Value, k: Value, m_t: Value,
                  g: Value) -> Value:
    """F_c of (18)–(21); k: {"kc1", "kc2", "kc3"} as 3-vectors."""
    k1, k2, k3 = k["kc1"], k["kc2"], k["kc3"]
    gravity = m_t * g * b.vec(0, 0, 1)
    if equation == 18:  # (18) PD + gravity compensation
        return b.mul(-k1, q_tilde) - b.mul(k2, qdot) + gravity
    if equation == 19:  # (19) saturated PD
        return b.mul(-k1, sigma(q_tilde)) - b.mul(k2, sigma(qdot)) + gravity
    if equation == 20:  # (20) nested saturation
        return b.mul(-k1, sigma(q_tilde + b.mul(k2, qdot))) + gravity
    if equation == 21:  # (21) doubly nested saturation
        return b.mul(-k1, sigma(b.mul(k2, q_tilde) + b.mul(k3, sigma(qdot)))) + gravity
    raise ValueError(equation)


# --- UAV tracking, (27)–(31) --------------------------------------------------------------------

def uav_force(b: Backend, equation: int, sigma: Value, chi1: Value, chi2: Value, chibar: Value, k: Value, m_q: Value,
              g: Value, ddqd: Value) -> Value:
    """(27) F_c = μ(χ) + m_q g e_z + m_q q̈_d, χ = (q − q_d, q̇ − q̇_d)."""
    k1, k2, k3 = k["kc1"], k["kc2"], k["kc3"]
    if equation == 28:  # (28) μ = K χ with K = −[diag(k_c1) diag(k_c2)]
        mu = b.mul(-k1, chi1) - b.mul(k2, chi2)
    elif equation == 29:  # (29)
        mu = b.mul(-k1, sigma(chi1)) - b.mul(k2, sigma(chi2))
    elif equation == 30:  # (30)
        mu = b.mul(-k1, sigma(b.mul(k2, chi1) + b.mul(k3, chi2)))
    elif equation == 31:  # (31) PID: μ = K₁ χ̄ + K χ, χ̄̇ = χ₁, K₁ = −diag(k_i)
        mu = b.mul(-k["ki"], chibar) - b.mul(k1, chi1) - b.mul(k2, chi2)
    else:
        raise ValueError(equation)
    return mu + m_q * g * b.vec(0, 0, 1) + m_q * ddqd


def compensated(b: Backend, Fc: Value, m: Value, switch: Value, d: Value) -> Value:
    """F_c − switch·m·d: with switch = 1 the force cancels the disturbance acceleration d it is given (a
    disturbance observer's estimate); switch = 0 is the paper's F_c, the same bits (x − 0 = x)."""
    return Fc - m * (switch * d)


def integrator_rate(b: Backend, equation: int, chi1: Value) -> Value:
    """(31) χ̄̇ = χ₁; the other controllers carry no integrator."""
    return chi1 if equation == 31 else b.vec(0, 0, 0)


# --- [limits]: a command in every reachable state (not the paper's) ------------------------------

def limited_force(b: Backend, Fc: Value, thrust_min: Value, tilt_max: Value) -> Value:
    """F_c projected before (6), (7): F_z = max(F_cz, thrust_min), then the horizontal part scaled into the cone
    |F_xy| <= F_z tan(tilt_max), F_z kept (PX4's position controller keeps the vertical too). The scale
    s = sqrt(r² / max(|F_c,xy|², r²)), r = F_z tan(tilt_max), is exactly 1 inside the cone (the force's own bits)
    and r / |F_c,xy| outside; written on squares so that its derivative is finite at F_c,xy = 0. Then F >= F_z >=
    thrust_min > 0 and the tilt is at most tilt_max < π/2: (7) is defined for every finite F_c."""
    Fz = b.fmax(Fc[2], thrust_min)
    r2 = (Fz * b.tan(tilt_max)) ** 2
    s = b.sqrt(r2 / b.fmax(Fc[0] ** 2 + Fc[1] ** 2, r2))
    return b.vec(s * Fc[0], s * Fc[1], Fz)


def limited_bits(b: Backend, Fc: Value, thrust_min: Value, tilt_max: Value) -> Value:
    """Which projection of limited_force acts on F_c: 1 the thrust floor, 2 the tilt cone (usps.spec.LIMITED_BITS)."""
    Fz = b.fmax(Fc[2], thrust_min)
    return (Fc[2] < thrust_min) + 2 * (Fc[0] ** 2 + Fc[1] ** 2 > (Fz * b.tan(tilt_max)) ** 2)


# --- attitude extraction (5)–(7) --------------------------------------------------------------

def attitude_command(b: Backend, Fc: Value, psi_c: Value) -> Value:
    """(6) F = ‖F_c‖, (7) φ_c = asin[(F_cx s_ψ − F_cy c_ψ)/F], θ_c = atan[(F_cx c_ψ + F_cy s_ψ)/F_cz]."""
    F = b.norm(Fc)
    phi_c = b.asin((Fc[0] * b.sin(psi_c) - Fc[1] * b.cos(psi_c)) / F)
    theta_c = b.atan((Fc[0] * b.cos(psi_c) + Fc[1] * b.sin(psi_c)) / Fc[2])
    return F, b.vec(phi_c, theta_c, psi_c)


# --- attitude loop: (17) and the corrected (9) ------------------------------------------------

def wrap_angle(b: Backend, a: Value) -> Value:
    """a mapped to (−π, π]: the same angle, the short way round. Exact (a − 0) inside (−π, π]."""
    return a - 2 * b.pi * b.ceil((a - b.pi) * (0.5 / b.pi))


def attitude_error(b: Backend, Theta: Value, theta_c: Value) -> Value:
    """e_Θ = Θ − Θ_c of (10), with the heading error wrapped: ψ and ψ_c are headings modulo 2π, and
    without the wrap a command across ±π would turn the UAV the long way (φ, θ stay inside (−π/2, π/2))."""
    e = Theta - theta_c
    return b.vec(e[0], e[1], wrap_angle(b, e[2]))

def homogeneous_pd(b: Backend, e: Value, edot: Value, ktau1: Value, ktau2: Value, alpha: Value) -> Value:
    """(17) τ̂ = −k_τ1 sig^α(e_Θ) − k_τ2 sig^{2α/(1+α)}(ė_Θ)."""
    return b.mul(-ktau1, sig(b, e, alpha)) - b.mul(ktau2, sig(b, edot, 2 * alpha / (1 + alpha)))


def input_transformation(b: Backend, W: Value, Wdot: Value, Thetadot: Value, J: Value, ddtheta_c: Value,
                         tau_hat: Value) -> Value:
    """(9) as derived: τ = ω × Jω + J Ẇ Θ̇ + J W (Θ̈_c + τ̂), ω = W Θ̇, W = Π⁻¹; J = diag(J)."""
    w = W @ Thetadot
    return b.cross(w, b.mul(J, w)) + b.mul(J, Wdot @ Thetadot) + b.mul(J, W @ (ddtheta_c + tau_hat))


# --- the payload-free UAV (23) and the rigid body ------------------------------------------------

def uav_acceleration(b: Backend, thrust: Value, m_q: Value, g: Value, d: Value) -> Value:
    """(23) q̈ = F R e_z / m_q − g e_z, plus the disturbance acceleration d; thrust = F R e_z."""
    return thrust / m_q - b.vec(0, 0, g) + d


def body_acceleration(b: Backend, w: Value, tau: Value, J: Value) -> Value:
    """Euler's equation J ω̇ + ω × Jω = τ solved for ω̇; J = diag(J)."""
    return b.div(tau - b.cross(w, b.mul(J, w)), J)
