"""derive/equations.py is one formula for two backends: the SymPy form (what the paper check and the proofs
use) and the CasADi form (what the kernels emit) must compute the same numbers."""

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from derive import equations as eq
from usps import spec

S, C = eq.SYMPY, eq.CASADI


def both(build, n_in, rng):
    """build(backend, *inputs) evaluated with SymPy numbers and with a CasADi function, at the same inputs."""
    values = [rng.uniform(0.2, 1.5, 3) for _ in range(n_in)]
    sym = build(S, *[sp.Matrix(v) for v in values])
    syms = [ca.SX.sym(f"v{k}", 3) for k in range(n_in)]
    f = ca.Function("f", syms, [build(C, *syms)])
    return np.array(sp.Matrix(sym).evalf(), dtype=float).ravel(), np.array(f(*values)).ravel()


@pytest.mark.parametrize("equation", [c.equation for c in spec.CONTROLLERS])
@pytest.mark.parametrize("kind", spec.SATURATIONS)
def test_force_laws_agree_across_backends(equation, kind):
    rng = np.random.default_rng(equation)

    def build(b, e1, e2, k1, k2, k3, chibar):
        sigma = eq.saturation(b, kind, 0.7)
        k = {"kc1": k1, "kc2": k2, "kc3": k3, "ki": k1}
        if spec.controller(equation).has_payload:
            return eq.payload_force(b, equation, sigma, e1, e2, k, 1.3, 9.81)
        return eq.uav_force(b, equation, sigma, e1, e2, chibar, k, 1.1, 9.81, e1 * 0.5)

    a, c = both(build, 6, rng)
    assert np.max(np.abs(a - c)) < 1e-12 * max(1.0, np.max(np.abs(a)))


def test_attitude_loop_agrees_across_backends():
    rng = np.random.default_rng(3)

    def build(b, e, edot, Theta, Thetadot, ddc, J):
        tau_hat = eq.homogeneous_pd(b, e - Theta, edot - Thetadot, J, J, 0.8)
        W = b.vec(*[Theta[0] * Theta[1] + Theta[2], Theta[1], Theta[0]]) @ b.vec(1, 2, 3).T
        return eq.input_transformation(b, W, 0.5 * W, Thetadot, J, ddc, tau_hat)

    a, c = both(build, 6, rng)
    assert np.max(np.abs(a - c)) < 1e-12 * max(1.0, np.max(np.abs(a)))


def test_attitude_extraction_agrees_across_backends():
    rng = np.random.default_rng(4)

    def build(b, Fc, psi, _):
        return eq.attitude_command(b, Fc + b.vec(0, 0, 5), psi[0])[1]

    a, c = both(build, 3, rng)
    assert np.max(np.abs(a - c)) < 1e-13
