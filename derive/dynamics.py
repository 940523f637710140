"""The translational dynamics (2) as CasADi functions: one function per generated C entry point.

Inputs follow ``usps.spec``: ξ₁[5], ξ₂[5], F[3] (inertial thrust F R e_z), p[4] = (m_q, m_p, l, g).
"""

from __future__ import annotations

import casadi as ca

from derive import equations as eq
from derive import model
from derive.codegen import SympyToCasadi, documented
from derive.equations import CASADI as b
from derive.types import SX, Function
from usps import spec

xi1 = ca.SX.sym("xi1", 5)
xi2 = ca.SX.sym("xi2", 5)
F = ca.SX.sym("F", 3)
p = ca.SX.sym("p", 4)


def converter(**extra: SX) -> SympyToCasadi:
    """SymPy → SX with the model's symbols bound to the function inputs above."""
    mapping = model.bind([xi1[k] for k in range(5)], [xi2[k] for k in range(5)], [F[k] for k in range(3)],
                         [p[k] for k in range(4)])
    mapping.update(extra)
    return SympyToCasadi(mapping)


def _function(name: str, inputs: list[SX], names: list[str], outputs: list[SX], out_names: list[str]) -> Function:
    outputs = ca.cse([ca.densify(o) for o in outputs])
    return ca.Function(name, inputs, outputs, names, out_names)


def mass_matrix() -> Function:
    """(2) M(ξ₁)."""
    return _function("usps_M", [xi1, p], ["xi1", "p"], [converter()(model.mass_matrix())], ["M"])


def mass_matrix_inverse() -> Function:
    """M⁻¹(ξ₁) by block elimination of the position block (no generic inverse)."""
    return _function("usps_Minv", [xi1, p], ["xi1", "p"], [converter()(model.mass_matrix_inverse())], ["Minv"])


def coriolis_matrix() -> Function:
    """(2) C(ξ₁, ξ₂), Christoffel symbols of the first kind."""
    return _function("usps_C", [xi1, xi2, p], ["xi1", "xi2", "p"], [converter()(model.coriolis_matrix())], ["C"])


def gravity_vector() -> Function:
    """(2) G(ξ₁) = ∂V/∂ξ₁."""
    return _function("usps_G", [xi1, p], ["xi1", "p"], [converter()(model.gravity_vector())], ["G"])


def forward_dynamics_sx() -> SX:
    return converter()(model.accelerations())


def forward_dynamics() -> Function:
    """ξ̇₂ = M⁻¹(u − C ξ₂ − G), u = (F, 0, 0)."""
    return _function("usps_fdyn", [xi1, xi2, F, p], ["xi1", "xi2", "F", "p"], [forward_dynamics_sx()],
                     ["xi2dot"])


def tether_tension() -> Function:
    """Tether tension from the payload's Newton equation along the tether (N, > 0 when taut)."""
    acc = forward_dynamics_sx()
    conv = converter()
    for k in range(5):
        conv.memo[model.xi2dot[k]] = acc[k]
    return _function("usps_tension", [xi1, xi2, F, p], ["xi1", "xi2", "F", "p"],
                     [conv(model.tether_tension(model.xi2dot))], ["T"])


def energy() -> Function:
    """Kinetic and potential energy (T, V) of UAV and payload."""
    conv = converter()
    return _function("usps_energy", [xi1, xi2, p], ["xi1", "xi2", "p"],
                     [ca.vertcat(conv(model.kinetic_energy()), conv(model.potential_energy()))], ["TV"])


def hover_linearisation() -> Function:
    """A (10×10), B (10×3) of x = (ξ₁, ξ₂), input δF, at hover: for LQR design and local stability."""
    A, B = model.hover_linearisation()
    conv = converter()
    return _function("usps_hover_AB", [p], ["p"], [conv(A), conv(B)], ["A", "B"])


def functions() -> list[tuple[Function, str]]:
    """[(function, doc)] of every generated entry point of this module."""
    return documented(mass_matrix, mass_matrix_inverse, coriolis_matrix, gravity_vector, forward_dynamics,
                      tether_tension, energy, hover_linearisation, payload_plant, uav_plant, thrust_vector)


# --- attitude kinematics (3) and the plants the simulator integrates ---------------------

def attitude_sx(Theta: SX, Thetadot: SX = None) -> dict[str, SX]:
    """R(Θ), Π(Θ), W(Θ) and, given Θ̇, Ẇ as SX, from the derivation."""
    mapping = {model.Theta[k]: Theta[k] for k in range(3)}
    if Thetadot is not None:
        mapping.update({model.Thetadot[k]: Thetadot[k] for k in range(3)})
    conv = SympyToCasadi(mapping)
    out = {"R": conv(model.rotation()), "Pi": conv(model.euler_rate_matrix()), "W": conv(model.body_rate_matrix())}
    if Thetadot is not None:
        out["Wdot"] = conv(model.body_rate_matrix_dot())
    return out


def payload_acceleration_sx(xi1_: SX, xi2_: SX, force: SX, params: SX) -> SX:
    """ξ̇₂ of (2) at other SX arguments (used by the controller kernels for the closed-loop flow)."""
    return ca.substitute(forward_dynamics_sx(), ca.vertcat(xi1, xi2, F, p), ca.vertcat(xi1_, xi2_, force, params))


x_payload = ca.SX.sym("x", 16)
x_uav = ca.SX.sym("x", 12)
thrust = ca.SX.sym("thrust")
tau = ca.SX.sym("tau", 3)
dist = ca.SX.sym("d", 3)
Jd = ca.SX.sym("J", 3)


def payload_plant() -> Function:
    """ẋ of the 16-state slung-payload plant (ξ₁, ξ₂, Θ, ω): thrust F along the actual R e_z, torque τ,
    disturbance acceleration d added to q̈."""
    x, blocks = x_payload, spec.PAYLOAD
    Theta, w = x[blocks["Theta"]], x[blocks["omega"]]
    att = attitude_sx(Theta)
    acc = payload_acceleration_sx(x[blocks["xi1"]], x[blocks["xi2"]], thrust * att["R"][:, 2], p)
    acc[0:3] = acc[0:3] + dist
    xdot = ca.vertcat(x[blocks["xi2"]], acc, att["Pi"] @ w, eq.body_acceleration(b, w, tau, Jd))
    return _function("usps_plant_payload", [x, thrust, tau, dist, p, Jd], ["x", "F", "tau", "d", "p", "J"],
                     [xdot], ["xdot"])


def uav_plant() -> Function:
    """ẋ of the 12-state payload-free UAV (23): q̈ = F R e_z / m_q − g e_z + d, plus attitude."""
    x, blocks = x_uav, spec.UAV
    Theta, w = x[blocks["Theta"]], x[blocks["omega"]]
    att = attitude_sx(Theta)
    acc = eq.uav_acceleration(b, thrust * att["R"][:, 2], p[0], p[3], dist)
    xdot = ca.vertcat(x[blocks["v"]], acc, att["Pi"] @ w, eq.body_acceleration(b, w, tau, Jd))
    return _function("usps_plant_uav", [x, thrust, tau, dist, p, Jd], ["x", "F", "tau", "d", "p", "J"],
                     [xdot], ["xdot"])


def thrust_vector() -> Function:
    """(5) R(Θ) e_z, the body z axis in the inertial frame."""
    Theta = ca.SX.sym("Theta", 3)
    return _function("usps_thrust_vector", [Theta], ["Theta"], [attitude_sx(Theta)["R"][:, 2]], ["Rez"])
