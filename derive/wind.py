"""Dryden turbulence (MIL-HDBK-1797 / MIL-F-8785C low-altitude forms) as exactly discretised linear filters.

Per inertial axis the gust is white noise through the Dryden shaping filter, with T = L / V:
  along the mean wind (u):  H_u(s) = σ_u √(2L_u/(πV)) / (1 + T_u s)
  across it and vertical:   H(s)  = σ √(L/(πV)) (1 + √3 T s) / (1 + T s)²
Written as state space driven by unit-intensity white noise n (E n(t) n(s) = δ(t − s)) with output variance
1 (the simulator multiplies by σ):
  first order:  ẋ = −x/T + √(2/T) n,  y = x
  second order: ẋ = A x + b n, A = [[0, 1], [−1/T², −2/T]], b = (0, 1/T²),  y = √T (x₁ + √3 T x₂)
Over a step h the state moves exactly as x' = Φ x + ε with Φ = e^{Ah} and ε ~ N(0, Q),
Q = ∫₀ʰ e^{Aτ} b bᵀ e^{Aᵀτ} dτ; the run starts from the stationary covariance P (A P + P Aᵀ + b bᵀ = 0), so
the gusts are stationary from t = 0. Φ, the integrand of Q and P are derived here in closed form; Q is the
8-point Gauss–Legendre quadrature of that integrand (the closed-form integral cancels catastrophically for
h ≪ T, the quadrature is a sum of positive terms and exact to rounding for h ≤ T).
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np
import sympy as sp

from derive.codegen import SympyToCasadi, documented
from derive.types import Function, Sym

h, T, tau = sp.symbols("h T tau", positive=True)
N_QUADRATURE = 8


@cache
def second_order() -> Sym:
    """(A, b, c) of the second-order Dryden form."""
    A = sp.Matrix([[0, 1], [-1 / T**2, -2 / T]])
    b = sp.Matrix([0, 1 / T**2])
    c = sp.sqrt(T) * sp.Matrix([1, sp.sqrt(3) * T])
    return A, b, c


@cache
def transition() -> Sym:
    """e^{A τ} in closed form (a double pole at −1/T)."""
    A, _, _ = second_order()
    return (A * tau).exp().applyfunc(sp.simplify)


@cache
def stationary_covariance() -> Sym:
    """P with A P + P Aᵀ + b bᵀ = 0, solved symbolically."""
    A, b, _ = second_order()
    p11, p12, p22 = sp.symbols("p11 p12 p22")
    P = sp.Matrix([[p11, p12], [p12, p22]])
    sol = sp.solve(list(A * P + P * A.T + b * b.T), [p11, p12, p22], dict=True)[0]
    return P.subs(sol).applyfunc(sp.simplify)


def output_variance() -> Sym:
    """cᵀ P c: 1, so σ is the gust's standard deviation (proved in tests/test_derivation.py)."""
    _, _, c = second_order()
    return sp.simplify((c.T * stationary_covariance() * c)[0])


def functions() -> list[tuple[Function, str]]:
    """[(function, doc)] of every generated entry point of this module."""
    return documented(dryden_function)


def dryden_function() -> Function:
    """usps_dryden(h, T) → (phi1, sd1, Phi[2×2], Q[2×2], P[2×2], c[2])."""
    h_sx, T_sx = ca.SX.sym("h"), ca.SX.sym("T")
    conv = SympyToCasadi({h: h_sx, T: T_sx})
    E = transition()
    _, b, c = second_order()
    integrand = E * b * b.T * E.T
    nodes, weights = np.polynomial.legendre.leggauss(N_QUADRATURE)
    Q = ca.SX.zeros(2, 2)
    for x, wgt in zip(nodes, weights):
        at = SympyToCasadi({h: h_sx, T: T_sx, tau: h_sx * (float(x) + 1.0) / 2.0})(integrand)
        Q = Q + (float(wgt) / 2.0) * h_sx * at
    Phi = SympyToCasadi({T: T_sx, tau: h_sx})(E)
    outputs = [ca.exp(-h_sx / T_sx), ca.sqrt(-ca.expm1(-2.0 * h_sx / T_sx)), Phi, Q, conv(stationary_covariance()),
               conv(c)]
    outputs = ca.cse([ca.densify(o) for o in outputs])
    return [ca.Function("usps_dryden", [h_sx, T_sx], outputs, ["h", "T"], ["phi1", "sd1", "Phi", "Q", "P", "c"])]
