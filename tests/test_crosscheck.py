"""Generated C (through the bindings) against the independent NumPy reference (src/usps/sim/reference.py)."""

import math
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usps import sim, spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import Gains, Params
from usps.sim import reference as R

L = bindings.lib()
N = 1000


def rel_err(a, b):
    a, b = np.ravel(np.asarray(a, float)), np.ravel(np.asarray(b, float))
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300)


def random_args(rng):
    xi1 = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-1.396, 1.396, 2)])  # |γ| ≤ 80°
    xi2 = rng.uniform(-2, 2, 5)
    F = rng.uniform(-20, 20, 3)
    p = [rng.uniform(0.3, 3.0), rng.uniform(0.05, 2.0), rng.uniform(0.2, 3.0), rng.uniform(1.0, 10.0)]
    return xi1, xi2, F, p


DYNAMICS = {
    "usps_M": (lambda a: (a[0], a[3]), lambda a: R.mass_matrix(list(a[0]), a[3])),
    "usps_Minv": (lambda a: (a[0], a[3]), lambda a: np.linalg.inv(np.array(R.mass_matrix(list(a[0]), a[3])))),
    "usps_C": (lambda a: (a[0], a[1], a[3]), lambda a: R.coriolis_matrix(list(a[0]), list(a[1]), a[3])),
    "usps_G": (lambda a: (a[0], a[3]), lambda a: R.gravity_vector(list(a[0]), a[3])),
    "usps_fdyn": (lambda a: a, lambda a: R.accelerations(list(a[0]), list(a[1]), list(a[2]), a[3])),
    "usps_tension": (lambda a: a, lambda a: R.tension(list(a[0]), list(a[1]), list(a[2]), a[3])),
    "usps_energy": (lambda a: (a[0], a[1], a[3]), lambda a: R.energy(list(a[0]), list(a[1]), a[3])),
}


@pytest.mark.parametrize("name", sorted(DYNAMICS))
def test_dynamics_against_reference(name):
    pick, ref = DYNAMICS[name]
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    worst = 0.0
    for _ in range(N):
        a = random_args(rng)
        got = L.call(name, *pick(a))
        got = got.sum() if name == "usps_energy" else got  # (T, V) against T + V
        # M⁻¹ by numpy.linalg.inv carries the condition number; allow it explicitly
        scale = np.linalg.cond(np.array(R.mass_matrix(list(a[0]), a[3]))) * 1e-16 if name == "usps_Minv" else 0
        worst = max(worst, rel_err(got, ref(a)) - scale)
    assert worst <= 1e-12, worst


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.39, 1.39), min_size=2, max_size=2), st.lists(st.floats(-5, 5), min_size=8, max_size=8),
       st.floats(0.05, 3.0), st.floats(0.1, 3.0))
def test_fdyn_property_against_reference(gammas, rest, m_p, l):
    xi1 = [rest[0], rest[1], rest[2], gammas[0], gammas[1]]
    xi2 = rest[3:8]
    F = [rest[0], -rest[1], 10 + rest[2]]
    p = Params(m_p=m_p, l=l).vector
    got = L.call("usps_fdyn", xi1, xi2, F, p)
    want = R.accelerations(xi1, xi2, F, p)
    assert np.allclose(got, want, rtol=1e-11, atol=1e-11 * max(1.0, np.abs(want).max()))


VARIANTS = [(fam, name, sat) for fam, table in (("payload", spec.PAYLOAD_CONTROLLERS), ("uav", spec.UAV_CONTROLLERS))
            for name, eq in table.items() for sat in spec.saturations_of(eq)]


def test_controller_against_reference_at_random_states():
    """F_c, F, Θ_c, Θ̇_c, Θ̈_c, τ̂, τ, χ̄̇ of every controller and saturation, ≥ 1000 states in all."""
    rng = np.random.default_rng(42)
    per_variant = math.ceil(N / len(VARIANTS))
    worst = {}
    for fam, name, sat in VARIANTS:
        P = Params(m_p=rng.uniform(0.05, 1.0)) if fam == "payload" else Params(m_p=0.0)
        K0 = Gains.for_controller(fam, name, saturation=sat)
        n = spec.N_PAYLOAD_STATE if fam == "payload" else spec.N_UAV_STATE
        for k in range(per_variant):
            K = K0.replace(compensate=bool(k % 2))  # half the states with F_c cancelling the given d
            x = rng.uniform(-0.6, 0.6, n)
            qd = rng.uniform(-0.6, 0.6, (5, 3))
            chibar, psi, d = rng.uniform(-1, 1, 3), tuple(rng.uniform(-0.6, 0.6, 3)), rng.uniform(-0.3, 0.3, 3)
            status, got = L.control(P, K, x, qd, psi, chibar, d)
            assert status == 0
            want = R.control(P, K, x, qd, psi, chibar, d)
            for field, value in got.items():
                e = rel_err(value, np.atleast_1d(getattr(want, field)))
                worst[field] = max(worst.get(field, 0.0), e)
    assert max(worst.values()) <= 1e-12, worst


# one payload and one UAV case in the fast tier, the other 14 with the slow ones
_FAST = {("fig2a", "pd"), ("fig3b", "pid")}
TRAJECTORY_CASES = [pytest.param(sc, c, marks=() if (sc, c) in _FAST else pytest.mark.slow)
                    for sc, fam in (("fig2a", "payload"), ("fig2b", "payload"), ("fig3a", "uav"), ("fig3b", "uav"))
                    for c in spec.controllers_of(fam)]
CROSS_DT = 0.01  # both sides integrate with the same fixed step; the reference is ~0.4 ms per evaluation


@pytest.mark.parametrize("scenario,controller", TRAJECTORY_CASES)
def test_closed_loop_trajectory_against_reference(scenario, controller):
    sc = scenarios.load(scenario)
    res = sim.simulate(sc, controller, dt=CROSS_DT, sample_dt=CROSS_DT)
    assert res.ok
    cfg = res.config
    x0 = sc.initial_state(cfg)
    ref = R.simulate(cfg, x0, CROSS_DT, len(res.t) - 1)
    assert ref.shape == res.x.shape
    err = np.abs(ref - res.x).max()
    assert err <= 1e-9, err


def test_rk4_integration_error_against_solve_ivp():
    """The C RK4 (dt = 5 ms) against SciPy's DOP853 at rtol 1e-12 on the reference vector field."""
    from scipy.integrate import solve_ivp

    sc = scenarios.load("fig2a")
    res = sim.simulate(sc, "pd", duration=10.0, dt=0.005, sample_dt=0.5)
    cfg = res.config
    x0 = sc.initial_state(cfg)
    sol = solve_ivp(lambda t, x: R.closed_loop(cfg, t, x)[0], (0, 10.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=res.t)
    err = np.abs(sol.y.T - res.x)[:, 0:10].max()
    print(f"RK4 (dt = 5 ms) vs DOP853, max translational state error over 10 s: {err:.2e}")
    assert err < 1e-6


def test_single_precision_trajectory_bound():
    """Single vs double over the whole Fig. 2(a) run of every payload controller: positions within 1e-4 m."""
    worst = 0.0
    for controller in spec.PAYLOAD_CONTROLLERS:
        d = sim.simulate("fig2a", controller)
        s = sim.simulate("fig2a", controller, precision="single")
        assert s.ok and len(s.t) == len(d.t)
        worst = max(worst, np.abs(s.position - d.position).max())
    print(f"single vs double, Fig. 2(a), worst position difference: {worst:.2e} m")
    assert worst < 1e-4


def test_packed_fast_path_equals_generic_call():
    f = L.packed("usps_fdyn")
    rng = np.random.default_rng(9)
    for _ in range(100):
        xi1, xi2, F, p = random_args(rng)
        z = np.concatenate([xi1, xi2, F, p])
        assert np.array_equal(f(z), L.call("usps_fdyn", xi1, xi2, F, p))


@pytest.mark.slow
def test_command_feedforward_matters():
    """The exact Θ̇_c, Θ̈_c are load-bearing (reference ablation, Fig. 2(a) with (18), 30 s at dt = 10 ms):
    without Θ̈_c the response changes visibly, without Θ̇_c the position error grows without bound."""
    sc = scenarios.load("fig2a")
    cfg = sc.config("pd")
    x0 = sc.initial_state(cfg)
    target = np.array(cfg.trajectory.center)
    full = R.simulate(cfg, x0, 0.01, 3000)
    no_accel = R.simulate(cfg, x0, 0.01, 3000, feedforward=("rate",))
    no_rate = R.simulate(cfg, x0, 0.01, 3000, feedforward=("accel",))
    assert len(full) == len(no_accel) == len(no_rate) == 3001
    d_accel = np.abs(no_accel[:, 0:3] - full[:, 0:3]).max()
    err = np.linalg.norm(no_rate[:, 0:3] - target, axis=1)
    print(f"without Theta_c_ddot: max position deviation {d_accel:.3f} m; without Theta_c_dot: |q - q_d| = "
          f"{err[1000]:.2f}, {err[2000]:.2f}, {err[3000]:.2f} m at 10, 20, 30 s "
          f"(full: {np.linalg.norm(full[3000, 0:3] - target):.1e} m)")
    assert d_accel > 0.01
    assert err[3000] > 1.5 * err[2000] > 1.5 * 1.5 * err[1000] and err[3000] > 1.0


def test_simulate_accepts_a_config_and_initial_state():
    sc = scenarios.load("fig2a")
    cfg = sc.config("nested-sat")
    by_scenario = sim.simulate(sc, "nested-sat", duration=5.0, dt=0.005)
    by_config = sim.simulate(cfg, x0=sc.initial_state(cfg), duration=5.0, dt=0.005)
    by_names = sim.simulate(cfg, x0=dict(sc.initial), duration=5.0, dt=0.005)
    assert np.array_equal(by_scenario.x, by_config.x) and np.array_equal(by_config.x, by_names.x)
    with pytest.raises(Exception, match="x0"):
        sim.simulate(cfg, x0=np.zeros(3), duration=1.0, dt=0.01)


def test_result_npz_round_trip(tmp_path):
    res = sim.simulate("fig2b", "sat-pd", duration=2.0)
    res.to_npz(tmp_path / "r.npz")
    z = np.load(tmp_path / "r.npz")
    assert np.array_equal(z["x"], res.x) and np.array_equal(z["aux"], res.aux) and np.array_equal(z["t"], res.t)
    assert list(z["state_names"]) == list(res.state_names) and int(z["status"]) == 0
