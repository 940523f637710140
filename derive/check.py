"""Judge every equation the paper prints against the derivation.

An item is ``match`` only when the printed entry, read literally, simplifies to
exactly the derived one; otherwise it is an ``erratum`` whose note says what is
wrong and what the correct form is.  The status is always computed; the
explanations below only add the *why* and are refused if they disagree with
the computed status.
"""

from __future__ import annotations

import random
from typing import Any

import sympy as sp

from derive import equations, model, paper
from derive.types import Sym

# Human explanations of errata, keyed by item.  They never decide a status.
WHY = {
    "C[4,5]": "c_y is not a symbol of the paper: a typo for c_2 = cos(gamma_2).",
    "G[3]": "the potential energy (m_q + m_p) g q_z contributes (m_q + m_p) g to G_3: without it "
            "gravity would act on neither body along z, and hover would not need thrust.",
    "eq3": "the printed matrix is W(Theta) of omega = W Theta_dot (read off R^T R_dot = [omega]x), "
           "i.e. the inverse of Pi: with it Theta_dot = Pi omega is wrong whenever phi or theta is non-zero. "
           "The correct Pi = W^-1 = [[1, s_phi t_theta, c_phi t_theta], [0, c_phi, -s_phi], "
           "[0, s_phi/c_theta, c_phi/c_theta]], singular at c_theta = 0.",
    "eq9": "substituting (9) into J omega_dot + omega x J omega = tau leaves e_Theta_ddot - tau_hat = "
           "Theta_dot + Pi_dot Pi^-1 Theta_dot: the term J Pi^-1 Theta_dot must be J (d/dt Pi^-1) Theta_dot "
           "= -J Pi^-1 Pi_dot Pi^-1 Theta_dot. The correct transformation is tau = omega x J omega + "
           "J W_dot Theta_dot + J W (Theta_c_ddot + tau_hat) with W = Pi^-1, omega = W Theta_dot; "
           "then e_Theta_ddot = tau_hat exactly.",
}


def _numerically_nonzero(expr: Sym, points: int = 4, seed: int = 7) -> bool:
    """Evaluate at random points: a non-zero value proves the expression is not identically zero."""
    symbols = sorted(expr.free_symbols, key=str)
    if not symbols:
        return abs(complex(expr)) > 1e-12
    rng = random.Random(seed)
    # |angles| < 1.2 keeps every point inside the model's domain (no cos = 0)
    for _ in range(points):
        value = complex(expr.subs({s: rng.uniform(0.1, 1.2) for s in symbols}).evalf(30))
        if abs(value) > 1e-12:
            return True
    return False


# the paper's notation in the Markdown: γ for the swing angles (g is gravity), dots for rates
LATEX_NAMES = {model.g1: r"\gamma_1", model.g2: r"\gamma_2", model.dg1: r"\dot\gamma_1",
               model.dg2: r"\dot\gamma_2", model.v[0]: r"\dot q_x", model.v[1]: r"\dot q_y",
               model.v[2]: r"\dot q_z", model.Thetadot[0]: r"\dot\phi", model.Thetadot[1]: r"\dot\theta",
               model.Thetadot[2]: r"\dot\psi"}


def latex(expr: Sym) -> str:
    return sp.latex(expr, symbol_names=LATEX_NAMES)


def _str(expr: Sym) -> str:
    """One-line SymPy text (matrices as nested lists), for JSON and Markdown table cells."""
    return sp.sstr(expr.tolist() if isinstance(expr, sp.MatrixBase) else expr)


def _is_zero(expr: Sym) -> bool:
    """Identically zero: cheap numeric refutation first, a symbolic proof only when it survives."""
    expr = sp.expand(expr)
    if expr == 0:
        return True
    if _numerically_nonzero(expr):
        return False
    return sp.simplify(sp.trigsimp(expr)) == 0


def _judge(item: str, equation: str, printed: Sym, derived: Sym, printed_latex: str, derived_latex: str,
           how: str = "printed", extra_note: str = "") -> dict[str, Any]:
    ok = _is_zero(printed - derived) if not isinstance(printed, bool) else printed
    status = "match" if ok else "erratum"
    notes = []
    if how != "printed":
        notes.append(how)
    if status == "erratum":
        why = WHY.get(item)
        if why:
            notes.append(why)
        if not isinstance(printed, bool):
            notes.append(f"printed - derived = {_str(sp.factor(sp.simplify(printed - derived)))}")
        notes.append(f"correct form: {_str(derived)}")
    elif item in WHY:
        raise AssertionError(f"{item}: explained as an erratum but it matches")
    if extra_note:
        notes.append(extra_note)
    return {
        "item": item,
        "equation": equation,
        "printed": printed_latex if isinstance(printed, bool) else _str(printed),
        "derived": _str(derived),
        "status": status,
        "note": " ".join(notes),
        # kept for the Markdown table only
        "_latex": (printed_latex, derived_latex),
    }


def judge_matrix(name: str, printed_entries: dict, derived: Sym) -> Any:
    out = []
    for (i, j), e in sorted(printed_entries.items()):
        d = derived[i - 1, j - 1]
        out.append(_judge(f"{name}[{i},{j}]", "2", e["expr"], d, e["latex"], latex(d), e["how"]))
    return out


def judge_gravity() -> Any:
    derived = model.gravity_vector()
    return [_judge(f"G[{i}]", "2", e["expr"], derived[i - 1], e["latex"], latex(derived[i - 1]))
            for i, e in sorted(paper.gravity_vector_entries().items())]


def judge_euler_rates() -> Any:
    """(3): each entry of Π, then the relation Θ̇ = Π ω as a whole."""
    printed, derived = paper.euler_rate_matrix(), model.euler_rate_matrix()
    out = [
        _judge(f"Pi[{i + 1},{j + 1}]", "3", printed[i, j], derived[i, j], latex(printed[i, j]), latex(derived[i, j]))
        for i in range(3) for j in range(3)
    ]
    relation_holds = all(_is_zero(e) for e in printed - derived)
    is_inverse = all(_is_zero(e) for e in printed - model.body_rate_matrix())
    out.append(_judge(
        "eq3", "3", relation_holds, derived, paper.EULER_RATE_LATEX,
        r"\dot\Theta = " + latex(derived) + r"\,\omega",
        extra_note="The printed matrix equals the derived W exactly." if is_inverse else "",
    ))
    return out


def judge_thrust_direction() -> Any:
    """(5): R_c e_z against the third column of the derived R = R_z R_y R_x at Θ_c."""
    angles = sp.Matrix([paper.phi_c, paper.theta_c, paper.psi_c])
    printed, derived = paper.thrust_direction(), model.thrust_direction(angles)
    holds = all(_is_zero(e) for e in printed - derived)
    return [_judge("eq5", "5", holds, derived, paper.THRUST_DIRECTION_LATEX, latex(derived))]


def judge_thrust_magnitude() -> Any:
    """(6): F = ‖F_c‖ follows from F_c = F R_c e_z iff ‖R_c e_z‖ = 1 (F ≥ 0)."""
    angles = sp.Matrix([paper.phi_c, paper.theta_c, paper.psi_c])
    d = model.thrust_direction(angles)
    holds = _is_zero((d.T * d)[0] - 1)
    return [_judge("eq6", "6", holds, sp.Eq(sp.Symbol("F"), sp.sqrt(sp.Symbol("F_cx")**2 + sp.Symbol("F_cy")**2
                                                                      + sp.Symbol("F_cz")**2)),
                   paper.THRUST_MAGNITUDE_LATEX, r"F = \|F_c\|, \ \|R_c e_z\| = 1",
                   extra_note="Derived: ||R_c e_z||^2 simplifies to 1 for the R of (3).")]


def judge_attitude_extraction(samples: int = 200, seed: int = 1) -> Any:
    """(7), by substituting F_c = F R_c e_z from (5) back into it.

    The arguments of asin and atan must reduce to sin φ_c and tan θ_c exactly; the
    inverse functions then return φ_c, θ_c on their principal branches, which
    is checked numerically on random commands with |φ_c|, |θ_c| < π/2.
    """
    Fmag = sp.Symbol("F", positive=True)
    angles = sp.Matrix([paper.phi_c, paper.theta_c, paper.psi_c])
    Fc = Fmag * model.thrust_direction(angles)
    phi_cmd, theta_cmd = paper.attitude_extraction(Fc, Fmag, paper.psi_c)
    asin_arg_ok = _is_zero(phi_cmd.args[0] - sp.sin(paper.phi_c))
    atan_arg_ok = _is_zero(theta_cmd.args[0] - sp.tan(paper.theta_c))
    f = sp.lambdify((Fmag, paper.phi_c, paper.theta_c, paper.psi_c), [phi_cmd, theta_cmd])
    rng = random.Random(seed)
    worst = 0.0
    for _ in range(samples):
        a = [rng.uniform(0.1, 30.0), rng.uniform(-1.55, 1.55), rng.uniform(-1.55, 1.55), rng.uniform(-3.1, 3.1)]
        ph, th = f(*a)
        worst = max(worst, abs(ph - a[1]), abs(th - a[2]))
    holds = bool(asin_arg_ok and atan_arg_ok and worst < 1e-12)
    emitted_ok = emitted_attitude_extraction_is_printed()
    assert emitted_ok or not holds, "(7) holds as printed but the emitted form differs from it"
    return [_judge(
        "eq7", "7", holds, sp.Matrix([paper.phi_c, paper.theta_c]), paper.ATTITUDE_EXTRACTION_LATEX,
        r"\phi_c = \mathrm{asin}(s_{\phi_c}),\ \theta_c = \mathrm{atan}(t_{\theta_c})",
        extra_note=(f"Substituting (5): the asin argument is exactly sin(phi_c), the atan argument exactly "
                    f"tan(theta_c); round trip error {worst:.1e} over {samples} random commands. Valid only for "
                    f"|phi_c|, |theta_c| < pi/2 and F_cz > 0 (atan, not atan2): F_cz <= 0 is outside the map. "
                    f"The emitted (6), (7) (derive/equations.py) are the printed expressions"
                    f"{'' if emitted_ok else ' NOT'}."),
    )]


def emitted_attitude_extraction_is_printed() -> bool:
    """The (6), (7) the kernels emit, at a generic F_c, against the printed (7) with F = ||F_c||."""
    Fc = sp.Matrix(sp.symbols("F_cx F_cy F_cz", real=True))
    F, angles = equations.attitude_command(equations.SYMPY, Fc, paper.psi_c)
    phi_cmd, theta_cmd = paper.attitude_extraction(Fc, sp.sqrt(Fc[0]**2 + Fc[1]**2 + Fc[2]**2), paper.psi_c)
    return all(_is_zero(a - b) for a, b in zip(angles, [phi_cmd, theta_cmd, paper.psi_c])) and \
        _is_zero(F - sp.sqrt(Fc[0]**2 + Fc[1]**2 + Fc[2]**2))


def rotational_residual(tau: Sym) -> Any:
    """J W (ë_Θ − τ̂) after substituting τ into J ω̇ + ω × Jω = τ, ω = W Θ̇, W = Π⁻¹ (derived).

    Θ̈ = d/dt(Π ω) = Π ω̇ + Π̇ ω; the residual is mapped through the invertible J W
    so that it stays polynomial in the rates: it is zero exactly when ë_Θ = τ̂.
    """
    W = model.body_rate_matrix()
    w = W * model.Thetadot
    Pi = model.euler_rate_matrix()
    Pi_dot = Pi.applyfunc(lambda e: model.time_derivative(e, model.Theta, model.Thetadot))
    # J W (Π ω̇ + Π̇ ω − Θ̈_c − τ̂) with J ω̇ = τ − ω × Jω
    residual = (tau - w.cross(model.J * w)) + model.J * W * (Pi_dot * w - THETA_C_DDOT - TAU_HAT)
    return residual.applyfunc(lambda e: 0 if _is_zero(e) else e)


THETA_C_DDOT = sp.Matrix(sp.symbols("ddphi_c ddtheta_c ddpsi_c", real=True))
TAU_HAT = sp.Matrix(sp.symbols("tauh_phi tauh_theta tauh_psi", real=True))


def judge_input_transformation() -> Any:
    """(9), by substitution into the rotational dynamics: it must yield ë_Θ = τ̂ exactly."""
    printed_tau = paper.input_transformation(model.euler_rate_matrix(), model.Thetadot, model.J, THETA_C_DDOT,
                                             TAU_HAT)
    printed_residual = rotational_residual(printed_tau)
    derived_tau = model.input_transformation(THETA_C_DDOT, TAU_HAT)
    derived_residual = rotational_residual(derived_tau)
    assert derived_residual == sp.zeros(3, 1), "the corrected (9) does not give e_ddot = tau_hat"
    holds = printed_residual == sp.zeros(3, 1)
    difference = (printed_tau - derived_tau).applyfunc(lambda e: sp.factor(sp.trigsimp(e)))
    literal = paper.input_transformation(paper.euler_rate_matrix(), model.Thetadot, model.J, THETA_C_DDOT, TAU_HAT)
    literal_ok = rotational_residual(literal) == sp.zeros(3, 1)
    return [_judge(
        "eq9", "9", holds, derived_tau, paper.INPUT_TRANSFORMATION_LATEX,
        r"\tau = \omega\times J\omega + J\dot W\dot\Theta + J W(\ddot\Theta_c + \hat\tau),\ W = \Pi^{-1}",
        extra_note=(f"tau_printed - tau_correct = {_str(difference)}. "
                    f"With the printed Pi of (3) the residual is {'zero' if literal_ok else 'non-zero as well'}."),
    )]


def paper_check() -> list[dict[str, Any]]:
    """Every judged item, in the paper's order."""
    items = []
    items += judge_matrix("M", paper.mass_matrix_entries(), model.mass_matrix())
    items += judge_matrix("C", paper.coriolis_matrix_entries(), model.coriolis_matrix())
    items += judge_gravity()
    items += judge_euler_rates()
    items += judge_thrust_direction()
    items += judge_thrust_magnitude()
    items += judge_attitude_extraction()
    items += judge_input_transformation()
    return items
