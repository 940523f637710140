"""The translational dynamics (2) as CasADi functions: one function per generated C entry point.

Inputs follow ``src/usps/layout.py``: ξ₁[5], ξ₂[5], F[3] (inertial thrust F R e_z), p[4] = (m_q, m_p, l, g).
"""

import casadi as ca

from derive import model
from derive.codegen import SympyToCasadi

xi1 = ca.SX.sym("xi1", 5)
xi2 = ca.SX.sym("xi2", 5)
F = ca.SX.sym("F", 3)
p = ca.SX.sym("p", 4)


def converter(**extra):
    """SymPy → SX with the model's symbols bound to the function inputs above."""
    mapping = {}
    for k in range(5):
        mapping[model.xi1[k]] = xi1[k]
        mapping[model.xi2[k]] = xi2[k]
    for k in range(3):
        mapping[model.F[k]] = F[k]
    for k, s in enumerate(model.PARAMS):
        mapping[s] = p[k]
    mapping.update(extra)
    return SympyToCasadi(mapping)


def _function(name, inputs, names, outputs, out_names):
    outputs = ca.cse([ca.densify(o) for o in outputs])
    return ca.Function(name, inputs, outputs, names, out_names)


def mass_matrix():
    """(2) M(ξ₁)."""
    return _function("usps_M", [xi1, p], ["xi1", "p"], [converter()(model.mass_matrix())], ["M"])


def mass_matrix_inverse():
    """M⁻¹(ξ₁) by block elimination of the position block (no generic inverse)."""
    return _function("usps_Minv", [xi1, p], ["xi1", "p"], [converter()(model.mass_matrix_inverse())], ["Minv"])


def coriolis_matrix():
    """(2) C(ξ₁, ξ₂), Christoffel symbols of the first kind."""
    return _function("usps_C", [xi1, xi2, p], ["xi1", "xi2", "p"], [converter()(model.coriolis_matrix())], ["C"])


def gravity_vector():
    """(2) G(ξ₁) = ∂V/∂ξ₁."""
    return _function("usps_G", [xi1, p], ["xi1", "p"], [converter()(model.gravity_vector())], ["G"])


def forward_dynamics_sx():
    return converter()(model.accelerations())


def forward_dynamics():
    """ξ̇₂ = M⁻¹(u − C ξ₂ − G), u = (F, 0, 0)."""
    return _function("usps_fdyn", [xi1, xi2, F, p], ["xi1", "xi2", "F", "p"], [forward_dynamics_sx()],
                     ["xi2dot"])


def tether_tension():
    """Tether tension from the payload's Newton equation along the tether (N, > 0 when taut)."""
    acc = forward_dynamics_sx()
    conv = converter(**{})
    for k in range(5):
        conv.memo[model.xi2dot[k]] = acc[k]
    return _function("usps_tension", [xi1, xi2, F, p], ["xi1", "xi2", "F", "p"],
                     [conv(model.tether_tension(model.xi2dot))], ["T"])


def energy():
    """Kinetic and potential energy (T, V) of UAV and payload."""
    conv = converter()
    return _function("usps_energy", [xi1, xi2, p], ["xi1", "xi2", "p"],
                     [ca.vertcat(conv(model.kinetic_energy()), conv(model.potential_energy()))], ["TV"])


def hover_linearisation():
    """A (10×10), B (10×3) of x = (ξ₁, ξ₂), input δF, at hover: for LQR design and local stability."""
    A, B = model.hover_linearisation()
    conv = converter()
    return _function("usps_hover_AB", [p], ["p"], [conv(A), conv(B)], ["A", "B"])


def functions():
    return [mass_matrix(), mass_matrix_inverse(), coriolis_matrix(), gravity_vector(), forward_dynamics(),
            tether_tension(), energy(), hover_linearisation()]
