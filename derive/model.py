"""Lagrangian model of the UAV slung-payload system, derived from first principles.

Everything the paper prints in (2) is re-derived here from the kinetic and
potential energy; ``derive/paper.py`` holds what the paper prints and
``derive/check.py`` compares the two.  The code generators consume only this
module, never the printed equations.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import sympy as sp

from derive import equations
from derive.types import Sym
from usps import spec

# --- symbols --------------------------------------------------------------------------

t = sp.Symbol("t", real=True)
m_q, m_p, l, g = sp.symbols(" ".join(spec.PARAMS), positive=True)
Jxx, Jyy, Jzz = sp.symbols(" ".join(spec.INERTIA), positive=True)
PARAMS = sp.Matrix([m_q, m_p, l, g])
J = sp.diag(Jxx, Jyy, Jzz)
m_t = m_q + m_p  # total mass, as the paper writes it in (18)

xi1 = sp.Matrix(sp.symbols(" ".join(spec.XI1), real=True))
xi2 = sp.Matrix(sp.symbols(" ".join(spec.XI2), real=True))
xi2dot = sp.Matrix(sp.symbols("aqx aqy aqz ddg1 ddg2", real=True))
q, v = xi1[:3, 0], xi2[:3, 0]
g1, g2 = xi1[3], xi1[4]
dg1, dg2 = xi2[3], xi2[4]
F = sp.Matrix(sp.symbols("Fx Fy Fz", real=True))  # thrust in the inertial frame, F R e_z

Theta = sp.Matrix(sp.symbols(" ".join(spec.THETA), real=True))
Thetadot = sp.Matrix(sp.symbols("dphi dtheta dpsi", real=True))
omega = sp.Matrix(sp.symbols(" ".join(spec.OMEGA), real=True))
phi, theta, psi = Theta
e_z = sp.Matrix([0, 0, 1])


def bind(xi1_values: Sym, xi2_values: Sym, force_values: Sym, param_values: Sym) -> dict[Sym, Any]:
    """Substitution map from the model's symbols to the entries of a code generator's inputs."""
    pairs = list(zip(xi1, xi1_values)) + list(zip(xi2, xi2_values)) + list(zip(F, force_values))
    return dict(pairs + list(zip(PARAMS, param_values)))


def simplify_entries(m: Sym) -> Sym:
    """Per-entry trigsimp: fast, and canonical enough for equality tests."""
    return m.applyfunc(lambda e: sp.factor_terms(sp.expand_trig(sp.trigsimp(sp.expand(e)))))


def time_derivative(expr: Sym, coords: Sym, rates: Sym) -> Sym:
    """d/dt of an expression in ``coords`` whose derivatives are ``rates``."""
    return sum((sp.diff(expr, c) * r for c, r in zip(coords, rates)), sp.S.Zero)


# --- translational subsystem (2) ------------------------------------------------------

def payload_position() -> Sym:
    """Payload position p = q + l (s1 c2, s2, -c1 c2): the parametrisation (2)'s M implies."""
    return q + l * sp.Matrix([sp.sin(g1) * sp.cos(g2), sp.sin(g2), -sp.cos(g1) * sp.cos(g2)])


def cable_direction() -> Sym:
    """u = (p − q)/l, the unit vector from the UAV to the payload."""
    return (payload_position() - q) / l


def payload_jacobian() -> Sym:
    """∂p/∂ξ₁ (3×5): payload velocity is ṗ = (∂p/∂ξ₁) ξ₂."""
    return payload_position().jacobian(xi1)


def kinetic_energy() -> Sym:
    pdot = payload_jacobian() * xi2
    return sp.Rational(1, 2) * m_q * (v.T * v)[0] + sp.Rational(1, 2) * m_p * (pdot.T * pdot)[0]


def potential_energy() -> Sym:
    """Gravity g along -z acting on UAV and payload."""
    return m_q * g * q[2] + m_p * g * payload_position()[2]


@cache
def mass_matrix() -> Sym:
    """(2) M = ∂²T/∂ξ₂²."""
    return simplify_entries(sp.hessian(kinetic_energy(), xi2))


@cache
def coriolis_matrix() -> Sym:
    """(2) C from the Christoffel symbols of the first kind: c_ij = Σ_k Γ_ijk ξ₂k."""
    M = mass_matrix()
    n = len(xi1)

    def christoffel(i: int, j: int, k: int) -> Sym:
        return sp.Rational(1, 2) * (sp.diff(M[i, j], xi1[k]) + sp.diff(M[i, k], xi1[j]) - sp.diff(M[j, k], xi1[i]))

    C = sp.Matrix(n, n, lambda i, j: sum(christoffel(i, j, k) * xi2[k] for k in range(n)))
    return simplify_entries(C)


@cache
def gravity_vector() -> Sym:
    """(2) G = ∂V/∂ξ₁."""
    return simplify_entries(sp.Matrix([potential_energy()]).jacobian(xi1).T)


def input_vector(force: Sym = F) -> Sym:
    """(2) u = (F R e_z, 0, 0): thrust acts on the UAV only."""
    return sp.Matrix([force[0], force[1], force[2], 0, 0])


# --- structure of M: block elimination of the position block ----------------------------

def mass_blocks() -> tuple[Sym, Sym, Sym]:
    """M = [[m_t I, B], [Bᵀ, D]]: the position block is m_t I, D is the swing block."""
    M = mass_matrix()
    return M[:3, :3], M[:3, 3:], M[3:, 3:]


@cache
def schur_complement() -> Sym:
    """S = D − Bᵀ B / m_t (2×2); derived diagonal, so M⁻¹ needs no matrix inverse."""
    A, B, D = mass_blocks()
    assert sp.simplify(A - m_t * sp.eye(3)) == sp.zeros(3, 3), "position block is not m_t I"
    S = simplify_entries(D - B.T * B / m_t)
    S = S.applyfunc(sp.factor)
    assert S[0, 1] == 0 and S[1, 0] == 0, "Schur complement is not diagonal"
    return S


@cache
def mass_matrix_inverse() -> Sym:
    """M⁻¹ by block elimination: [[I/m_t + B S⁻¹ Bᵀ/m_t², −B S⁻¹/m_t], [−S⁻¹ Bᵀ/m_t, S⁻¹]]."""
    _, B, _ = mass_blocks()
    S = schur_complement()
    Sinv = sp.diag(1 / S[0, 0], 1 / S[1, 1])
    top_left = sp.eye(3) / m_t + B * Sinv * B.T / m_t**2
    top_right = -B * Sinv / m_t
    # left unsimplified on purpose: the block form is what the C code should evaluate
    return sp.BlockMatrix([[top_left, top_right], [top_right.T, Sinv]]).as_explicit()


@cache
def _accelerations() -> Sym:
    _, B, _ = mass_blocks()
    S = schur_complement()
    r = input_vector() - coriolis_matrix() * xi2 - gravity_vector()
    r_q, r_g = r[:3, 0], r[3:, 0]
    # γ̈ = S⁻¹(r_γ − Bᵀ r_q / m_t) = (m_t r_γ − Bᵀ r_q) / (m_t S): gravity cancels, each entry simplifies
    w = m_t * r_g - B.T * r_q
    gdd = sp.Matrix([sp.factor_terms(sp.cancel(simplify_entries(sp.Matrix([w[i]]))[0] / (m_t * S[i, i])))
                     for i in range(2)])
    # q̈ = (r_q − B γ̈) / m_t, kept in this form: the simplified r_q and γ̈ are shared sub-terms
    qdd = (simplify_entries(r_q) - B * gdd) / m_t
    return qdd.col_join(gdd)


def accelerations(force: Sym = F) -> Sym:
    """ξ̇₂ = M⁻¹(u − C ξ₂ − G) in closed form by block elimination of the position block."""
    acc = _accelerations()
    if force is F:
        return acc
    return acc.subs(dict(zip(F, force)), simultaneous=True)


def payload_acceleration(xi2dot_expr: Sym) -> Sym:
    """p̈ = (∂p/∂ξ₁) ξ̇₂ + d/dt(∂p/∂ξ₁) ξ₂."""
    Jp = payload_jacobian()
    Jp_dot = Jp.applyfunc(lambda e: time_derivative(e, xi1, xi2))
    return Jp * xi2dot_expr + Jp_dot * xi2


def tether_tension(xi2dot_expr: Sym) -> Sym:
    """Payload Newton equation m_p p̈ = T n − m_p g e_z along n = (q − p)/l, solved for T."""
    n = (q - payload_position()) / l
    return (m_p * (payload_acceleration(xi2dot_expr) + g * e_z).T * n)[0]


# --- hover linearisation -------------------------------------------------------------

def hover_linearisation() -> tuple[Sym, Sym]:
    """A, B of x = (ξ₁, ξ₂), input δF (inertial thrust), at ξ₁ = (q_d, 0, 0), F = m_t g e_z.

    A does not depend on q_d (nothing depends on q), so the equilibrium is taken at q = 0.
    """
    x = xi1.col_join(xi2)
    f = xi2.col_join(accelerations())
    eq = {s: 0 for s in list(xi1) + list(xi2)}
    eq.update({F[0]: 0, F[1]: 0, F[2]: m_t * g})
    A = f.jacobian(x).subs(eq).applyfunc(sp.simplify)
    Bm = f.jacobian(F).subs(eq).applyfunc(sp.simplify)
    return A, Bm


# --- attitude kinematics (3) and dynamics ----------------------------------------------

def rotation() -> Sym:
    """R = R_z(ψ) R_y(θ) R_x(φ)."""
    Rx = sp.Matrix([[1, 0, 0], [0, sp.cos(phi), -sp.sin(phi)], [0, sp.sin(phi), sp.cos(phi)]])
    Ry = sp.Matrix([[sp.cos(theta), 0, sp.sin(theta)], [0, 1, 0], [-sp.sin(theta), 0, sp.cos(theta)]])
    Rz = sp.Matrix([[sp.cos(psi), -sp.sin(psi), 0], [sp.sin(psi), sp.cos(psi), 0], [0, 0, 1]])
    return Rz * Ry * Rx


def vee(S: Sym) -> Sym:
    return sp.Matrix([S[2, 1], S[0, 2], S[1, 0]])


@cache
def body_rate_matrix() -> Sym:
    """W(Θ) with ω = W Θ̇, read off [ω]× = Rᵀ Ṙ."""
    R = rotation()
    Rdot = R.applyfunc(lambda e: time_derivative(e, Theta, Thetadot))
    Omega = simplify_entries(R.T * Rdot)
    assert simplify_entries(Omega + Omega.T) == sp.zeros(3, 3), "Rᵀ Ṙ is not skew"
    return simplify_entries(vee(Omega).jacobian(Thetadot))


@cache
def euler_rate_matrix() -> Sym:
    """(3) Π(Θ) with Θ̇ = Π ω, i.e. Π = W⁻¹ (singular at cos θ = 0)."""
    return body_rate_matrix().inv().applyfunc(lambda e: sp.simplify(sp.trigsimp(e)))


def body_rate_matrix_dot() -> Sym:
    """Ẇ = Σ_k ∂W/∂Θ_k Θ̇_k."""
    return body_rate_matrix().applyfunc(lambda e: time_derivative(e, Theta, Thetadot))


def input_transformation(theta_c_ddot: Sym, tau_hat: Sym) -> Sym:
    """(9), corrected: τ = ω × Jω + J Ẇ Θ̇ + J W (Θ̈_c + τ̂), with ω = W Θ̇ = Π⁻¹ Θ̇.

    Substituted into J ω̇ + ω × Jω = τ it gives ë_Θ = τ̂ exactly (checked in check.py). The formula is
    ``equations.input_transformation``, the one the controller kernels emit.
    """
    return equations.input_transformation(equations.SYMPY, body_rate_matrix(), body_rate_matrix_dot(), Thetadot,
                                          J.diagonal().T, theta_c_ddot, tau_hat)


def thrust_direction(angles: Sym = Theta) -> Sym:
    """(5) R e_z, the body z axis in the inertial frame."""
    return rotation().subs(dict(zip(Theta, angles)))[:, 2]
