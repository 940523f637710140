"""Properties the derivation must prove (issue: derive the model and judge the paper)."""

import random

import pytest
import sympy as sp

from derive import check, equations, model


def is_zero_matrix(m):
    return all(sp.simplify(sp.trigsimp(sp.expand(e))) == 0 for e in m)


def test_mass_matrix_symmetric():
    M = model.mass_matrix()
    assert M == M.T


def test_position_block_and_diagonal_schur_complement():
    A, B, D = model.mass_blocks()
    assert is_zero_matrix(A - model.m_t * sp.eye(3))
    S = model.schur_complement()
    # hand derivation: BᵀB = m_p² l² diag(c2², 1), so S = m_p m_q l²/m_t diag(c2², 1)
    expected = model.m_p * model.m_q * model.l**2 / model.m_t * sp.diag(sp.cos(model.g2) ** 2, 1)
    assert is_zero_matrix(S - expected)


def test_mass_matrix_positive_definite_inside_assumption_1():
    # Schur: M > 0 ⇔ m_t I > 0 and S > 0; S's diagonal is positive iff cos γ₂ ≠ 0, i.e. for |γ₂| < π/2
    S = model.schur_complement()
    for e in (S[0, 0], S[1, 1]):
        assert sp.ask(sp.Q.positive(e.subs(sp.cos(model.g2), sp.Symbol("c", positive=True))))
    # and numerically: eigenvalues positive at random states inside Assumption 1
    f = sp.lambdify((model.xi1, model.PARAMS), model.mass_matrix())
    import numpy as np

    rng = np.random.default_rng(0)
    for _ in range(200):
        xi1 = np.concatenate([rng.normal(size=3), rng.uniform(-1.55, 1.55, size=2)])
        params = [rng.uniform(0.2, 3), rng.uniform(0.01, 2), rng.uniform(0.2, 3), 9.81]
        assert np.linalg.eigvalsh(np.array(f(xi1, params), dtype=float)).min() > 0


@pytest.mark.slow
def test_det_mass_matrix_vanishes_exactly_when_cos_gamma2_is_zero():
    det = sp.factor(sp.trigsimp(model.mass_matrix().det(method="berkowitz")))
    expected = model.m_t * model.m_q**2 * model.m_p**2 * model.l**4 * sp.cos(model.g2) ** 2
    assert sp.simplify(det - expected) == 0


def test_inverse_by_block_elimination():
    product = model.mass_matrix() * model.mass_matrix_inverse()
    assert is_zero_matrix(product - sp.eye(5))


def test_mdot_minus_2c_is_skew_symmetric():
    M = model.mass_matrix()
    Mdot = M.applyfunc(lambda e: model.time_derivative(e, model.xi1, model.xi2))
    N = Mdot - 2 * model.coriolis_matrix()
    assert is_zero_matrix(N + N.T)


def test_euler_lagrange_residual_is_zero():
    """d/dt ∂L/∂ξ̇ − ∂L/∂ξ − u = M ξ̈ + C ξ̇ + G − u, with L built independently here."""
    t = model.t
    fn = [sp.Function(str(s))(t) for s in model.xi1]
    qx, qy, qz, a, b = fn
    p = sp.Matrix([qx + model.l * sp.sin(a) * sp.cos(b), qy + model.l * sp.sin(b),
                   qz - model.l * sp.cos(a) * sp.cos(b)])
    qv = sp.Matrix([qx, qy, qz])
    T = (model.m_q * qv.diff(t).dot(qv.diff(t)) + model.m_p * p.diff(t).dot(p.diff(t))) / 2
    V = model.m_q * model.g * qz + model.m_p * model.g * p[2]
    L = T - V
    xs = sp.Matrix(fn)
    el = sp.Matrix([sp.diff(sp.diff(L, x.diff(t)), t) - sp.diff(L, x) for x in xs])
    to_syms = {}
    for k, x in enumerate(fn):
        to_syms[x.diff(t, 2)] = model.xi2dot[k]
        to_syms[x.diff(t)] = model.xi2[k]
    for k, x in enumerate(fn):
        to_syms[x] = model.xi1[k]
    el = el.subs(to_syms)
    lhs = model.mass_matrix() * model.xi2dot + model.coriolis_matrix() * model.xi2 + model.gravity_vector()
    assert is_zero_matrix(el - lhs)


def test_gravity_is_gradient_of_potential():
    V = ((model.m_q + model.m_p) * model.g * model.xi1[2]
         - model.m_p * model.g * model.l * sp.cos(model.g1) * sp.cos(model.g2))
    assert is_zero_matrix(model.gravity_vector() - sp.Matrix([V]).jacobian(model.xi1).T)


def test_accelerations_solve_the_equations_of_motion():
    acc = model.accelerations()
    lhs = model.mass_matrix() * acc + model.coriolis_matrix() * model.xi2 + model.gravity_vector()
    f = sp.lambdify((model.xi1, model.xi2, model.F, model.PARAMS), lhs - model.input_vector())
    rng = random.Random(3)
    for _ in range(100):
        args = ([rng.uniform(-2, 2) for _ in range(3)] + [rng.uniform(-1.4, 1.4) for _ in range(2)],
                [rng.uniform(-2, 2) for _ in range(5)], [rng.uniform(-5, 5) for _ in range(3)],
                [rng.uniform(0.3, 2), rng.uniform(0.05, 1), rng.uniform(0.3, 2), 9.81])
        assert max(abs(float(v)) for v in __import__("numpy").ravel(f(*args))) < 1e-9


def test_appendix_b_lie_derivative_of_pd_lyapunov_function():
    """With F_c from (18) and R = R_c: dV/dt = −q̇ᵀ k_c2 q̇ identically."""
    k1 = sp.diag(*sp.symbols("k1x k1y k1z", positive=True))
    k2 = sp.diag(*sp.symbols("k2x k2y k2z", positive=True))
    qd = sp.Matrix(sp.symbols("qdx qdy qdz", real=True))
    qt = model.q - qd
    gains = {"kc1": k1.diagonal().T, "kc2": k2.diagonal().T, "kc3": None}
    # (18) as the kernels emit it (derive/equations.py), not restated here
    Fc = equations.payload_force(equations.SYMPY, 18, None, qt, model.v, gains, model.m_t, model.g)
    M = model.mass_matrix()
    V = ((model.xi2.T * M * model.xi2)[0] / 2
         + model.m_p * model.g * model.l * (1 - sp.cos(model.g1) * sp.cos(model.g2)) + (qt.T * k1 * qt)[0] / 2)
    rates = list(model.xi2) + list(model.accelerations(Fc))
    Vdot = model.time_derivative(V, list(model.xi1) + list(model.xi2), rates)
    assert sp.simplify(sp.trigsimp(sp.expand(Vdot + (model.v.T * k2 * model.v)[0]))) == 0


def test_body_rates_match_hand_derivation():
    phi, theta, _ = model.Theta
    W = sp.Matrix([[1, 0, -sp.sin(theta)], [0, sp.cos(phi), sp.sin(phi) * sp.cos(theta)],
                   [0, -sp.sin(phi), sp.cos(phi) * sp.cos(theta)]])
    assert is_zero_matrix(model.body_rate_matrix() - W)
    assert is_zero_matrix(model.euler_rate_matrix() * W - sp.eye(3))


def test_corrected_input_transformation_gives_double_integrator():
    tau = model.input_transformation(check.THETA_C_DDOT, check.TAU_HAT)
    assert check.rotational_residual(tau) == sp.zeros(3, 1)


def test_hover_linearisation_matches_numeric_jacobian():
    import numpy as np

    A, B = model.hover_linearisation()
    from usps import spec

    params = dict(zip(model.PARAMS, (spec.PAPER_PARAMS[n] for n in spec.PARAMS)))
    A = np.array(A.subs(params), dtype=float)
    B = np.array(B.subs(params), dtype=float)
    f = sp.lambdify((model.xi1, model.xi2, model.F), model.accelerations().subs(params))
    x0 = np.zeros(10)
    u0 = np.array([0, 0, (params[model.m_q] + params[model.m_p]) * params[model.g]])

    def rhs(x, u):
        return np.concatenate([x[5:], np.array(f(x[:5], x[5:], u), dtype=float).ravel()])

    h = 1e-6
    A_num = np.column_stack([(rhs(x0 + h * e, u0) - rhs(x0 - h * e, u0)) / (2 * h) for e in np.eye(10)])
    B_num = np.column_stack([(rhs(x0, u0 + h * e) - rhs(x0, u0 - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.allclose(A, A_num, atol=1e-6) and np.allclose(B, B_num, atol=1e-6)


@pytest.fixture(scope="module")
def items():
    return {it["item"]: it for it in check.paper_check()}


def test_every_printed_entry_is_an_item(items):
    names = set(items)
    for n in ("M", "C"):
        assert {f"{n}[{i},{j}]" for i in range(1, 6) for j in range(1, 6)} <= names
    assert {f"G[{i}]" for i in range(1, 6)} <= names
    assert {"eq3", "eq5", "eq6", "eq7", "eq9"} <= names
    assert all(it["status"] in ("match", "erratum") for it in items.values())
    assert all(it["note"] for it in items.values() if it["status"] == "erratum")


def test_errata_found_by_hand_are_reported(items):
    # found independently by hand (see the issue note): c_45's "c_y", G_3 = 0, the inverted Π, the J Π⁻¹ Θ̇ term
    for name in ("C[4,5]", "G[3]", "eq3", "eq9"):
        assert items[name]["status"] == "erratum", name
    for name in ("M[1,4]", "M[3,5]", "M[4,4]", "C[1,4]", "C[3,5]", "C[5,4]", "G[4]", "eq5", "eq6", "eq7"):
        assert items[name]["status"] == "match", name


def test_literal_reading_refutes_a_wrong_entry():
    """The judge must not be lenient: a perturbed printed entry is an erratum."""
    it = check._judge("X", "2", model.m_p * model.l * sp.cos(model.g2) + model.l, model.mass_matrix()[1, 4], "", "")
    assert it["status"] == "erratum"


def test_committed_paper_check_json_schema():
    import json
    import pathlib

    data = json.loads((pathlib.Path(__file__).resolve().parents[1] / "generated" / "paper_check.json").read_text())
    assert set(data) == {"generated_by", "items"} and "Input hash: " in data["generated_by"]
    data = data["items"]
    assert isinstance(data, list) and len(data) == 69
    for it in data:
        assert set(it) == {"item", "equation", "printed", "derived", "status", "note"}
        assert it["status"] in ("match", "erratum") and all(isinstance(v, str) for v in it.values())
    assert sum(it["status"] == "erratum" for it in data) == 9
