"""Quadratic drag on the UAV and on the payload, as generalised forces of (2), and the plants with it.

A force f acting at a point r(ξ₁) does the virtual work fᵀ (∂r/∂ξ₁) δξ₁, so its generalised force is
Q = (∂r/∂ξ₁)ᵀ f. The UAV's drag acts at q (∂q/∂ξ₁ = [I 0]); the payload's acts at p = q + l n(γ), so it
also pushes on the swing coordinates. Each drag is f = −c |v − w| (v − w) on the air-relative velocity
(w: the wind, inertial; c = ½ ρ C_d A, kg/m). With still air the power Qᵀ ξ₂ = f_qᵀ q̇ + f_pᵀ ṗ ≤ 0: drag
only removes energy (tests/test_flight.py checks both identities on the generated C).

Nothing here changes (2) itself: ξ̇₂ gains M⁻¹ Q, M⁻¹ from the derivation's block elimination.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import casadi as ca
import sympy as sp

from derive import dynamics, model
from derive.codegen import SympyToCasadi, documented
from derive.types import SX, Function
from usps import spec

wind = sp.Matrix(sp.symbols("w_x w_y w_z", real=True))
c_q, c_p = sp.symbols("c_q c_p", nonnegative=True)  # ½ ρ C_d A of UAV and payload, kg/m


def drag(v_rel: SX, c: int) -> Any:
    """Quadratic drag on an air-relative velocity: −c |v_rel| v_rel."""
    return -c * sp.sqrt((v_rel.T * v_rel)[0]) * v_rel


def payload_velocity() -> Any:
    """ṗ = (∂p/∂ξ₁) ξ₂."""
    return model.payload_jacobian() * model.xi2


def forces() -> Any:
    """(f_q, f_p): the drag on the UAV and on the payload (N, inertial)."""
    return drag(model.v - wind, c_q), drag(payload_velocity() - wind, c_p)


@cache
def generalised_force() -> Any:
    """Q = (∂q/∂ξ₁)ᵀ f_q + (∂p/∂ξ₁)ᵀ f_p, the drag's generalised force on ξ₁ (5)."""
    f_q, f_p = forces()
    return model.q.jacobian(model.xi1).T * f_q + model.payload_jacobian().T * f_p


# --- CasADi: the plants and the tension with drag ------------------------------------------

w_sx = ca.SX.sym("wind", 3)
aero_sx = ca.SX.sym("aero", 2)  # (c_q, c_p)


def _converter() -> SympyToCasadi:
    conv = dynamics.converter()
    conv.memo.update({**{wind[k]: w_sx[k] for k in range(3)}, c_q: aero_sx[0], c_p: aero_sx[1]})
    return conv


def _payload_terms(xi1: SX, xi2: SX, force: SX, params: SX) -> Any:
    """(ξ̇₂ with drag, f_p) at SX arguments."""
    conv = _converter()
    Q = conv(generalised_force())
    f_p = conv(forces()[1])
    Minv = conv(model.mass_matrix_inverse())
    acc = dynamics.forward_dynamics_sx() + Minv @ Q
    inner = ca.vertcat(dynamics.xi1, dynamics.xi2, dynamics.F, dynamics.p)
    outer = ca.vertcat(xi1, xi2, force, params)
    return ca.substitute(acc, inner, outer), ca.substitute(f_p, inner, outer)


def drag_force() -> Function:
    """usps_drag_Q: Q(ξ₁, ξ₂, w, (c_q, c_p), p), for the virtual-work test."""
    Q = _converter()(generalised_force())
    return dynamics._function("usps_drag_Q", [dynamics.xi1, dynamics.xi2, w_sx, aero_sx, dynamics.p],
                              ["xi1", "xi2", "wind", "aero", "p"], [Q], ["Q"])


def _plant(name: str, x: SX, blocks: dict[str, slice], rates: SX, acc: SX) -> Function:
    """ẋ = (rates, acc, Π ω, ω̇) at the plant state x, with the inputs of the plants of dynamics.py plus the air."""
    Theta, w = x[blocks["Theta"]], x[blocks["omega"]]
    xdot = ca.vertcat(rates, acc, dynamics.attitude_sx(Theta)["Pi"] @ w,
                      dynamics.eq.body_acceleration(dynamics.b, w, dynamics.tau, dynamics.Jd))
    return dynamics._function(
        name, [x, dynamics.thrust, dynamics.tau, dynamics.dist, w_sx, aero_sx, dynamics.p, dynamics.Jd],
        ["x", "F", "tau", "d", "wind", "aero", "p", "J"], [xdot], ["xdot"])


def _thrust(x: SX, blocks: dict[str, slice]) -> Any:
    return dynamics.thrust * dynamics.attitude_sx(x[blocks["Theta"]])["R"][:, 2]


def payload_plant() -> Function:
    """ẋ of the 16-state plant of dynamics.payload_plant with the drag's M⁻¹ Q added to ξ̇₂."""
    x, blocks = dynamics.x_payload, spec.PAYLOAD
    acc, _ = _payload_terms(x[blocks["xi1"]], x[blocks["xi2"]], _thrust(x, blocks), dynamics.p)
    acc[0:3] = acc[0:3] + dynamics.dist
    return _plant("usps_plant_payload_aero", x, blocks, x[blocks["xi2"]], acc)


def uav_plant() -> Function:
    """ẋ of the 12-state UAV with its drag f_q / m_q added to q̈ (no payload: c_p unused)."""
    x, blocks, p = dynamics.x_uav, spec.UAV, dynamics.p
    f_q = ca.substitute(_converter()(forces()[0]), dynamics.xi2, ca.vertcat(x[blocks["v"]], 0, 0))
    acc = dynamics.eq.uav_acceleration(dynamics.b, _thrust(x, blocks), p[0], p[3], dynamics.dist) + f_q / p[0]
    return _plant("usps_plant_uav_aero", x, blocks, x[blocks["v"]], acc)


def tether_tension() -> Function:
    """T from the payload's Newton equation with its drag: m_p p̈ = T n − m_p g e_z + f_p, along n."""
    xi1, xi2, F, p = dynamics.xi1, dynamics.xi2, dynamics.F, dynamics.p
    acc, f_p = _payload_terms(xi1, xi2, F, p)
    conv = dynamics.converter()
    for k in range(5):
        conv.memo[model.xi2dot[k]] = acc[k]
    T0 = conv(model.tether_tension(model.xi2dot))
    n = conv((model.q - model.payload_position()) / model.l)
    return dynamics._function("usps_tension_aero", [xi1, xi2, F, w_sx, aero_sx, p],
                              ["xi1", "xi2", "F", "wind", "aero", "p"], [T0 - ca.dot(n, f_p)], ["T"])


def functions() -> list[tuple[Function, str]]:
    """[(function, doc)] of every generated entry point of this module."""
    return documented(drag_force, payload_plant, uav_plant, tether_tension)
