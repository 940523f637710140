"""The estimators of the flight-like loop: a disturbance observer and a command filter, with their error
dynamics derived and their stability proved here (tests/test_derivation.py runs the proofs).

Disturbance observer — the nonlinear disturbance observer of W.-H. Chen, D. J. Ballance, P. J. Gawthrop and
J. O'Reilly, "A nonlinear disturbance observer for robotic manipulators", IEEE Trans. Ind. Electron. 47(4),
2000 (surveyed in W.-H. Chen, J. Yang, L. Guo, S. Li, "Disturbance-observer-based control and related
methods: an overview", IEEE Trans. Ind. Electron. 63(2), 2016), on the UAV's translational velocity:

    v̇ = a(x, F) + d,       a: the controller's model of q̈ (slung-payload (2) or UAV (23)) at the applied thrust
    d̂ = z + L v,  ż = −L z − L (L v + a)      (the NDO with p(v) = L v, gain L = the bandwidth, rad/s)

Assumptions: d is the lumped acceleration the model misses on q̈ (an external force per mass, or model error
such as a wrong m_p or l as it shows on q̈), slowly varying (ḋ ≈ 0); the model's γ̈ is not corrected. Then the
error e = d − d̂ obeys ė = −L e + ḋ: with V = ½ eᵀe, V̇ = −L eᵀe < 0 for constant d, so e → 0 at rate L.

Firmware runs it once per control period h, on the measured velocity and the model acceleration of the
previous period (the thrust applied then): over a period with a and d constant, the exact solution of the
observer is the low-pass of the measured residual

    d̂⁺ = d̂ + (1 − e^{−L h}) ((v⁺ − v)/h − a − d̂),        whose error obeys e⁺ = e^{−L h} e,

a contraction for every L, h > 0 (no step-size limit, unlike a forward-Euler observer).

Command filter — the second-order, critically damped command filter of J. A. Farrell, M. Polycarpou,
M. Sharma and W. Dong, "Command filtered backstepping", IEEE Trans. Autom. Control 54(6), 2009, per axis
of the extracted attitude command Θ_c:

    θ̈_f = ω² (θ_c − θ_f) − 2 ω θ̇_f

delivering Θ_c ≈ θ_f, Θ̇_c ≈ θ̇_f, Θ̈_c ≈ θ̈_f without the model. For a held θ_c the error ε = θ_f − θ_c moves
as (ε, θ̇_f)⁺ = e^{A h} (ε, θ̇_f), A = [[0, 1], [−ω², −2ω]], both eigenvalues −ω: stable for every ω, h. Its
lag: a ramp of θ_c is followed 2/ω behind (the filter's low-frequency group delay) plus h/2 (the command is
held over each period), and its steady output derivative is exact. Choosing ω: well above the position loop's
bandwidth (√k_c1 ≈ 1.4 rad/s with the paper's gains) so the lag stays small against its time scale, well below
the attitude loop's rate of change of noise (the filter is the only smoothing Θ̇_c, Θ̈_c get: Θ̈_c's noise
grows as ω²), and ω h < 1; 20–40 rad/s at 100–250 Hz.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import casadi as ca
import sympy as sp

from derive import dynamics
from derive import equations as eq
from derive.codegen import SympyToCasadi, documented
from derive.equations import CASADI as b
from derive.types import SX, Function, Sym
from usps import spec

L, h, omega, t = sp.symbols("L h omega t", positive=True)


# --- the disturbance observer ------------------------------------------------------------------

def observer_error_rate() -> Sym:
    """ė for the continuous NDO along v̇ = a + d (a, d arbitrary functions of time); should be −L e + ḋ."""
    a, d, v, z = (sp.Function(n)(t) for n in ("a", "d", "v", "z"))
    zdot = -L * z - L * (L * v + a)
    dhat = z + L * v
    dhat_rate = zdot + L * (a + d)  # d/dt (z + L v) with v̇ = a + d
    e = d - dhat
    return sp.simplify(sp.diff(d, t) - dhat_rate), e, sp.diff(d, t)


def observer_update(dhat: Any, v: str, v_next: Any, a: Any, h_: Sym = h, L_: Sym = L) -> Sym:
    """One period of the observer (the exact solution for a, d constant over the period)."""
    return dhat + (1 - sp.exp(-L_ * h_)) * ((v_next - v) / h_ - a - dhat)


def observer_error_recursion() -> Sym:
    """(e⁺, e) over one period with v⁺ = v + h (a + d): e⁺ should be e^{−L h} e."""
    dhat, v, a, d = sp.symbols("dhat v a d", real=True)
    e_next = d - observer_update(dhat, v, v + h * (a + d), a)
    return sp.simplify(e_next), d - dhat


# --- the command filter -----------------------------------------------------------------------

@cache
def filter_matrix() -> Sym:
    A = sp.Matrix([[0, 1], [-omega**2, -2 * omega]])
    return A


@cache
def filter_transition() -> Sym:
    """e^{A h} of the critically damped filter, closed form."""
    return (filter_matrix() * h).exp().applyfunc(sp.simplify)


# --- CasADi -----------------------------------------------------------------------------------

def _model_acceleration(family: str, x: Any, F: Any, p: Any) -> SX:
    """The controller's model of q̈ at the plant state x with thrust F along the actual R e_z (no d)."""
    blocks = spec.state_slices(family == "payload")
    att = dynamics.attitude_sx(x[blocks["Theta"]])
    thrust = F * att["R"][:, 2]
    if family == "payload":
        return dynamics.payload_acceleration_sx(x[blocks["xi1"]], x[blocks["xi2"]], thrust, p)[0:3]
    return eq.uav_acceleration(b, thrust, p[0], p[3], ca.SX.zeros(3))


def observer_functions() -> list[Function]:
    """usps_dob_update(v, v_prev, a_prev, dhat, h, L) → dhat⁺: one period of the observer on the measured
    velocity; usps_model_accel_{family}(x, F, p) → a: the model's q̈ at the measured state and the thrust applied
    over the coming period, kept by the caller for the next update."""
    v, v_prev, a_prev, dhat = (ca.SX.sym(n, 3) for n in ("v", "v_prev", "a_prev", "dhat"))
    h_sx, L_sx, F = ca.SX.sym("h"), ca.SX.sym("L"), ca.SX.sym("F")
    dh, vv, vn, aa = sp.symbols("dh vv vn aa", real=True)
    update = observer_update(dh, vv, vn, aa)
    nxt = ca.vertcat(*[SympyToCasadi({dh: dhat[i], vv: v_prev[i], vn: v[i], aa: a_prev[i], h: h_sx, L: L_sx})(update)
                       for i in range(3)])
    out = [ca.Function("usps_dob_update", [v, v_prev, a_prev, dhat, h_sx, L_sx], [ca.cse(nxt)],
                       ["v", "v_prev", "a_prev", "dhat", "h", "L"], ["dhat_next"])]
    for family in spec.FAMILIES:
        x = dynamics.x_payload if family == "payload" else dynamics.x_uav
        a = ca.cse(ca.densify(_model_acceleration(family, x, F, dynamics.p)))
        out.append(ca.Function(f"usps_model_accel_{family}", [x, F, dynamics.p], [a], ["x", "F", "p"], ["a"]))
    return out


def filter_function() -> Function:
    """usps_cmdfilter_step(theta_f, rate, old, new, h, omega) → (theta_f⁺, rate⁺, accel⁺): one period of the filter
    on all three axes, the input `old` held over it, the acceleration taken against the new input; the heading
    errors wrapped as in (10)."""
    theta_f, rate, old, new = (ca.SX.sym(n, 3) for n in ("theta_f", "rate", "old", "new"))
    h_sx, w_sx = ca.SX.sym("h"), ca.SX.sym("omega")
    Phi = SympyToCasadi({h: h_sx, omega: w_sx})(filter_transition())
    eps = eq.attitude_error(b, theta_f, old)
    eps_next = Phi[0, 0] * eps + Phi[0, 1] * rate
    rate_next = Phi[1, 0] * eps + Phi[1, 1] * rate
    theta_next = old + eps_next
    accel = -w_sx * w_sx * eq.attitude_error(b, theta_next, new) - 2.0 * w_sx * rate_next
    outs = ca.cse([ca.densify(o) for o in (theta_next, rate_next, accel)])
    return ca.Function("usps_cmdfilter_step", [theta_f, rate, old, new, h_sx, w_sx], outs,
                       ["theta_f", "rate", "old", "new", "h", "omega"], ["theta_next", "rate_next", "accel_next"])


def functions() -> list[tuple[Function, str]]:
    """[(function, doc)] of every generated entry point of this module."""
    return documented(observer_functions, filter_function)
