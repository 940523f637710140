"""The tether beyond the paper's chart: the cable direction on S², slack flight and the re-tautening impulse.

The paper's swing angles γ are a chart of the sphere of cable directions, singular at γ₂ = ±π/2 (det M ∝ cos²γ₂).
Here the cable is r = (p − q)/l ∈ R³, the same UAV position q and the same parameters (Sreenath, Lee and Kumar
2013 write the cable on S²; this is its constrained-Lagrangian form):

- Taut: the constraint φ(r) = (r·r − 1)/2 = 0 holds. The Lagrangian of the two point masses,
  L = ½ m_q |q̇|² + ½ m_p |q̇ + l ṙ|² − g (m_q q_z + m_p (q_z + l r_z)), with the multiplier λ of φ gives
  M ẍ = Q − ∂V/∂x + λ ∇φ on x = (q, r), and λ follows from the constraint's second derivative φ̈ = r·r̈ + ṙ·ṙ = 0.
  The tension is T = −λ/l; on |r| = 1 it is Newton's T = μ (n·(f_p/m_p − (F + f_q)/m_q) + l |ṙ|²) with
  μ = m_q m_p / (m_q + m_p) (asserted below). The integrator keeps |r| = 1 by projection (usps_sim.c).
- Slack: λ = 0; the payload is a point mass under gravity and its drag, the UAV flies alone.
- Re-tautening: when |r| returns to 1 the cable stops the relative radial velocity v_r = l n·ṙ at once, a
  perfectly inelastic impulse J n on the UAV and −J n on the payload: J = μ v_r from momentum conservation, and
  the energy lost is ½ μ v_r² (both derived and asserted below).

The disturbance d acts on q̈ only as in (2)'s plant (dynamics.payload_plant), so the payload's motion relative to
the UAV does not see it: in both models d moves the whole system like a uniform field.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import sympy as sp

from derive import aero, dynamics, model
from derive.codegen import SympyToCasadi, documented
from derive.types import SX, Function, Sym
from usps import spec

r = sp.Matrix(sp.symbols("rx ry rz", real=True))  # (p − q)/l: unit when taut
rdot = sp.Matrix(sp.symbols("drx dry drz", real=True))
f_q = sp.Matrix(sp.symbols("fqx fqy fqz", real=True))  # external forces on the UAV besides thrust and gravity
f_p = sp.Matrix(sp.symbols("fpx fpy fpz", real=True))  # and on the payload (the drag)
coords = model.q.col_join(r)
rates = model.v.col_join(rdot)
mu = model.m_q * model.m_p / model.m_t  # the reduced mass of UAV and payload


def payload_position() -> Sym:
    return model.q + model.l * r


def on_sphere(expr: Sym) -> Sym:
    """expr with |r| = 1 (r_z on the lower hemisphere, which covers every r_z² a polynomial identity needs)."""
    return sp.simplify(expr.subs(r[2], -sp.sqrt(1 - r[0] ** 2 - r[1] ** 2)))


def lagrangian_terms() -> tuple[Sym, Sym, Sym]:
    """(M, ∂V/∂x, Q) of the free two-mass system on x = (q, r): the mass matrix ∂²T/∂ẋ², the gravity gradient and
    the generalised force of thrust F, f_q at q and f_p at p (virtual work fᵀ ∂(point)/∂x)."""
    pdot = payload_position().jacobian(coords) * rates
    kinetic = sp.Rational(1, 2) * model.m_q * (model.v.T * model.v)[0] + sp.Rational(1, 2) * model.m_p * \
        (pdot.T * pdot)[0]
    potential = model.g * (model.m_q * model.q[2] + model.m_p * payload_position()[2])
    M = sp.hessian(kinetic, rates)
    dV = sp.Matrix([potential]).jacobian(coords).T
    Q = model.q.jacobian(coords).T * (model.F + f_q) + payload_position().jacobian(coords).T * f_p
    assert not M.free_symbols & set(coords), "M depends on the configuration"
    return M, dV, Q


@cache
def constrained_accelerations() -> tuple[Sym, Sym, Sym]:
    """(ẍ slack, the cable's part of ẍ taut, T): ẍ = M⁻¹(Q − ∂V) + M⁻¹ ∇φ λ with λ from φ̈ = 0 (taut), or with λ = 0
    (slack); T = −λ/l."""
    M, dV, Q = lagrangian_terms()
    Minv = M.inv().applyfunc(sp.factor)
    free = (Minv * (Q - dV)).applyfunc(sp.simplify)
    grad = sp.zeros(3, 1).col_join(r)  # ∇φ
    lam = sp.simplify(-((rdot.T * rdot)[0] + (grad.T * free)[0]) / (grad.T * Minv * grad)[0])
    cable = (Minv * grad * lam).applyfunc(sp.simplify)
    T = sp.simplify(-lam / model.l)
    newton = mu * ((r.T * (f_p / model.m_p - (model.F + f_q) / model.m_q))[0] + model.l * (rdot.T * rdot)[0])
    assert on_sphere(T - newton) == 0, "T is not Newton's tension on the sphere"
    return free, cable, T


@cache
def retaut_impulse() -> tuple[Sym, Sym, Sym]:
    """(q̇⁺, ṙ⁺, energy lost) of the inelastic impulse J n at |r| = 1: momentum m_q q̇ + m_p ṗ is kept and the radial
    relative velocity n·(ṗ⁺ − q̇⁺) = l n·ṙ⁺ is zero after it."""
    J = sp.Symbol("J", real=True)
    n = r
    pdot = model.v + model.l * rdot
    v_plus = model.v + J * n / model.m_q
    p_plus = pdot - J * n / model.m_p
    (J_sol,) = sp.solve((n.T * (p_plus - v_plus))[0], J)
    v_plus, p_plus = v_plus.subs(J, J_sol), p_plus.subs(J, J_sol)
    rdot_plus = ((p_plus - v_plus) / model.l).applyfunc(sp.simplify)
    momentum = model.m_q * model.v + model.m_p * pdot
    assert (model.m_q * v_plus + model.m_p * p_plus - momentum).applyfunc(sp.simplify) == sp.zeros(3, 1)

    def energy(v: Sym, pd: Sym) -> Sym:
        return sp.Rational(1, 2) * (model.m_q * (v.T * v)[0] + model.m_p * (pd.T * pd)[0])

    lost = sp.simplify(energy(model.v, pdot) - energy(v_plus, p_plus))
    v_r = (n.T * (pdot - model.v))[0]
    assert on_sphere(lost - mu * v_r ** 2 / 2) == 0, "the energy lost is not ½ μ v_r²"
    assert on_sphere(J_sol - mu * v_r) == 0, "the impulse is not μ v_r"
    return v_plus.applyfunc(sp.simplify), rdot_plus, mu * v_r ** 2 / 2


# --- the chart: γ ↔ (n, ṅ) ---------------------------------------------------------------------

def direction_of_angles() -> tuple[Sym, Sym]:
    """(n, ṅ) of the paper's γ, γ̇: n = (p − q)/l of model.payload_position, ṅ = (∂n/∂γ) γ̇."""
    n = model.cable_direction().applyfunc(sp.simplify)
    gamma, dgamma = model.xi1[3:, 0], model.xi2[3:, 0]
    return n, n.jacobian(gamma) * dgamma


def angles_of_direction(u: Sym, du: Sym) -> tuple[Sym, Sym]:
    """(γ, γ̇) of a unit direction u and its rate: γ₂ = asin u_y, γ₁ = atan2(u_x, −u_z) (the inverse of n(γ) on
    |γ₂| < π/2), γ̇ by differentiating them along du."""
    gamma = sp.Matrix([sp.atan2(u[0], -u[2]), sp.asin(u[1])])
    return gamma, gamma.jacobian(u) * du


# --- CasADi ------------------------------------------------------------------------------------

x18 = ca.SX.sym("x", 18)  # (q, r, q̇, ṙ, Θ, ω)
S2 = {"q": slice(0, 3), "r": slice(3, 6), "v": slice(6, 9), "dr": slice(9, 12), "Theta": slice(12, 15),
      "omega": slice(15, 18)}


def _converter(x: SX, force: SX, fq: SX, fp: SX, known: dict | None = None) -> SympyToCasadi:
    pv = dynamics.p
    mapping = {**(known or {}), **{model.q[k]: x[S2["q"]][k] for k in range(3)},
               **{model.v[k]: x[S2["v"]][k] for k in range(3)},
               **{r[k]: x[S2["r"]][k] for k in range(3)}, **{rdot[k]: x[S2["dr"]][k] for k in range(3)},
               **{model.F[k]: force[k] for k in range(3)}, **{f_q[k]: fq[k] for k in range(3)},
               **{f_p[k]: fp[k] for k in range(3)}, **{model.PARAMS[k]: pv[k] for k in range(4)}}
    return SympyToCasadi(mapping)


def drags() -> tuple[Sym, Sym]:
    """(f_q, f_p): aero.drag on the UAV's velocity and on the payload's, q̇ + l ṙ, both against the wind."""
    return (aero.drag(model.v - aero.wind, aero.c_q),
            aero.drag(model.v + model.l * rdot - aero.wind, aero.c_p))


def _plant(name: str, dragged: bool) -> Function:
    x, tau, d, Jd, taut = x18, dynamics.tau, dynamics.dist, dynamics.Jd, ca.SX.sym("taut")
    Theta, w = x[S2["Theta"]], x[S2["omega"]]
    att = dynamics.attitude_sx(Theta)
    force = dynamics.thrust * att["R"][:, 2]
    zero = ca.SX.zeros(3)
    conv = _converter(x, force, zero, zero)
    if dragged:
        conv.memo.update({**{aero.wind[k]: aero.w_sx[k] for k in range(3)}, aero.c_q: aero.aero_sx[0],
                          aero.c_p: aero.aero_sx[1]})
        fq, fp = (conv(f) for f in drags())
        conv = _converter(x, force, fq, fp, conv.memo)
    acc_free, acc_cable, T = (conv(e) for e in constrained_accelerations())
    acc = acc_free + taut * acc_cable  # taut is 0 or 1: no branch in the generated C
    acc[0:3] = acc[0:3] + d
    xdot = ca.vertcat(x[S2["v"]], x[S2["dr"]], acc, att["Pi"] @ w, dynamics.eq.body_acceleration(dynamics.b, w, tau,
                                                                                                  Jd))
    ins = [x, dynamics.thrust, tau, d] + ([aero.w_sx, aero.aero_sx] if dragged else []) + [taut, dynamics.p, Jd]
    names = ["x", "F", "tau", "d"] + (["wind", "aero"] if dragged else []) + ["taut", "p", "J"]
    outs = ca.cse([ca.densify(xdot), ca.densify(taut * T)])
    return ca.Function(name, ins, outs, names, ["xdot", "T"])


def s2_plant() -> list[Function]:
    """usps_plant_payload_s2 (and _aero, with the quadratic drag of derive/aero.py on UAV and payload): ẋ of the
    18-state plant x = (q, r, q̇, ṙ, Θ, ω), r = (p − q)/l, and the tension T (N). taut > 0: the cable holds |r| = 1
    (λ from the constraint's second derivative); taut = 0: slack, T = 0 and the payload flies free. Thrust F along
    R e_z, torque τ, disturbance acceleration d added to q̈ as in usps_plant_payload. taut must be 0 or 1."""
    return [_plant("usps_plant_payload_s2", False), _plant("usps_plant_payload_s2_aero", True)]


def retaut() -> Function:
    """usps_tether_retaut: the perfectly inelastic impulse of a cable snapping taut at |r| = 1, on x = (q, r, q̇, ṙ)
    (12): the state after it (momentum kept, radial relative velocity zero) and the energy it takes, ½ μ v_r² (J),
    μ = m_q m_p / (m_q + m_p), v_r = l r·ṙ."""
    x = ca.SX.sym("x", 12)
    zero = ca.SX.zeros(3)
    conv = _converter(ca.vertcat(x, ca.SX.zeros(6)), zero, zero, zero)
    v_plus, rdot_plus, lost = (conv(e) for e in retaut_impulse())
    outs = ca.cse([ca.densify(ca.vertcat(x[0:6], v_plus, rdot_plus)), ca.densify(lost)])
    return ca.Function("usps_tether_retaut", [x, dynamics.p], outs, ["x", "p"], ["x_next", "energy_lost"])


def chart() -> list[Function]:
    """usps_tether_direction(gamma[4] = (γ₁, γ₂, γ̇₁, γ̇₂)) → n[6] = (r, ṙ) of the paper's angles;
    usps_tether_angles(n[6] = (u, u̇)) → (γ, γ̇) of a unit direction u: γ₁ in (−π, π], γ₂ in [−π/2, π/2], γ̇ singular
    at the chart's poles u_y = ±1."""
    gamma = ca.SX.sym("gamma", 4)
    n, dn = direction_of_angles()
    conv = SympyToCasadi({model.xi1[3]: gamma[0], model.xi1[4]: gamma[1], model.xi2[3]: gamma[2],
                          model.xi2[4]: gamma[3]})
    forward = ca.Function("usps_tether_direction", [gamma], [ca.cse(ca.densify(ca.vertcat(conv(n), conv(dn))))],
                          ["gamma"], ["n"])
    u = ca.SX.sym("n", 6)
    us, dus = sp.Matrix(sp.symbols("ux uy uz", real=True)), sp.Matrix(sp.symbols("dux duy duz", real=True))
    g, dg = angles_of_direction(us, dus)
    conv = SympyToCasadi({**{us[k]: u[k] for k in range(3)}, **{dus[k]: u[3 + k] for k in range(3)}})
    inverse = ca.Function("usps_tether_angles", [u], [ca.cse(ca.densify(ca.vertcat(conv(g), conv(dg))))], ["n"],
                          ["gamma"])
    return [forward, inverse]


def _logged(plant: Function, tension: Function, direction: Function, name: str) -> Function:
    """plant's ẋ with its tension at the thrust F R e_z and the cable direction of the same state, the three kernels
    composed as SX so that one kernel evaluates them with one set of sines, cosines and M⁻¹."""
    ins = {plant.name_in(k): plant.sx_in(k) for k in range(plant.n_in())}
    x, blocks = ins["x"], spec.PAYLOAD
    force = ins["F"] * dynamics.thrust_vector()(x[blocks["Theta"]])  # the plant's own product: M⁻¹ is shared
    given = {"xi1": x[blocks["xi1"]], "xi2": x[blocks["xi2"]], "F": force}
    T = tension(*(given.get(tension.name_in(k), ins.get(tension.name_in(k))) for k in range(tension.n_in())))
    gamma = ca.vertcat(x[blocks["xi1"]][3:5], x[blocks["xi2"]][3:5])
    return dynamics._function(name, list(ins.values()), list(ins), [plant(*ins.values()), T, direction(gamma)],
                              ["xdot", "T", "n"])


def logged_plants() -> list[Function]:
    """usps_plant_payload(_aero) with what the simulator logs at an accepted state (its first RK4 stage): the
    tension T of usps_tension(_aero) at the thrust F R e_z and n = (r, ṙ) of usps_tether_direction, at about the
    cost of the plant alone. The same SX: bit for bit the separate kernels where every product is rounded (double;
    single without fma); with fma they fuse other products and agree to rounding (tests/test_dynamics_c.py)."""
    direction = chart()[0]
    return [_logged(dynamics.payload_plant(), dynamics.tether_tension(), direction, "usps_plant_payload_logged"),
            _logged(aero.payload_plant(), aero.tether_tension(), direction, "usps_plant_payload_aero_logged")]


def functions() -> list[tuple[Function, str]]:
    """[(function, doc)] of every generated entry point of this module."""
    return documented(s2_plant, retaut, chart, logged_plants)
