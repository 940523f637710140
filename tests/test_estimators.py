"""Issue 14: the disturbance observer and the command filter — proofs, the generated C against independent
NumPy implementations, and the robustness goals in the flight-like loop."""

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp
from test_flight import everything

from derive import estimators as E
from usps import sim, spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import Params, UspsError
from usps.settings.flight import Commands, Estimator, Loop
from usps.sim import reference as R

LIB = bindings.lib()
FFI = LIB.ffi
OK = spec.STATUS_CODE["USPS_OK"]


def buf(a):
    return FFI.from_buffer("double[]", a)


# --- the proofs -------------------------------------------------------------------------------

def test_observer_error_dynamics_are_stable():
    rate, e, ddot = E.observer_error_rate()
    assert sp.simplify(rate - (-E.L * e + ddot)) == 0  # ė = −L e + ḋ
    # V = e²/2: V̇ = e ė = −L e² < 0 for a constant d
    assert sp.simplify(e * rate.subs(ddot, 0) + E.L * e**2) == 0
    e_next, e0 = E.observer_error_recursion()
    assert sp.simplify(e_next - sp.exp(-E.L * E.h) * e0) == 0  # one period: e⁺ = e^{−L h} e
    assert sp.exp(-E.L * E.h).is_positive and (E.L * E.h).is_positive  # so 0 < e^{−L h} < 1: a contraction


def test_command_filter_is_critically_damped_and_exact():
    assert E.filter_matrix().eigenvals() == {-E.omega: 2}
    Phi = E.filter_transition()
    assert sp.simplify(Phi - (E.filter_matrix() * E.h).exp()) == sp.zeros(2, 2)
    assert sp.simplify(Phi.diff(E.h) - E.filter_matrix() * Phi) == sp.zeros(2, 2)  # it solves ẋ = A x


# --- the generated C against NumPy -------------------------------------------------------------

def test_observer_converges_at_its_bandwidth_on_a_constant_disturbance():
    # a UAV at level attitude with hover thrust: the model predicts q̈ = 0, the plant moves with d
    p = Params(m_p=0.0)
    d = np.array([0.3, -0.2, 0.5])
    L_, h = 5.0, 0.01
    obs = FFI.new("usps_observer*")
    LIB.lib.usps_observer_reset(obs)
    F = p.m_q * p.g
    x = np.zeros(spec.N_UAV_STATE)
    for k in range(200):
        v = x[spec.UAV["v"]].copy()
        assert LIB.lib.usps_observer_update(obs, buf(v), h, L_) == OK
        expected = d * (1 - math.exp(-L_ * h * max(k - 0, 0))) if k else np.zeros(3)
        assert np.abs(np.array(list(obs.dhat)) - expected).max() < 1e-12
        assert LIB.lib.usps_observer_predict(obs, LIB.params(p), 0, buf(x), F) == OK
        x[spec.UAV["v"]] += h * d  # exact for a constant acceleration d


def test_observer_model_acceleration_against_reference():
    rng = np.random.default_rng(4)
    for payload in (True, False):
        p = Params() if payload else Params(m_p=0.0)
        n = spec.N_PAYLOAD_STATE if payload else spec.N_UAV_STATE
        for _ in range(20):
            x = rng.uniform(-0.5, 0.5, n)
            F = rng.uniform(5, 20)
            a = LIB.call(f"usps_model_accel_{'payload' if payload else 'uav'}", x, F, p.vector)
            assert np.abs(a - R.model_acceleration(p, payload, x, F)).max() < 1e-12


def test_command_filter_against_reference_with_heading_wrap():
    rng = np.random.default_rng(8)
    cf = FFI.new("usps_command_filter*")
    LIB.lib.usps_command_filter_reset(cf)
    ref = R.CommandFilter(25.0, 0.004)
    cmd = FFI.new("usps_command*")
    psi = 3.0
    for k in range(500):
        psi = (psi + 0.02 + math.pi) % (2 * math.pi) - math.pi  # a heading that crosses ±π
        theta_c = [0.1 * math.sin(0.05 * k), rng.uniform(-0.05, 0.05), psi]
        cmd.theta_c = theta_c
        assert LIB.lib.usps_command_filter_step(cf, cmd, 0.004, 25.0) == OK
        want = ref.step(theta_c)
        for got, w in zip((cmd.theta_c, cmd.dtheta_c, cmd.ddtheta_c), want):
            e = np.array(list(got)) - w
            e[2] = R.wrap(e[2]) if got is cmd.theta_c else e[2]
            assert np.abs(e).max() < 1e-9 * (1 + np.abs(w).max())


def test_command_filter_follows_a_ramp_with_its_documented_lag():
    w, h, r = 20.0, 0.001, 0.3
    cf, cmd = FFI.new("usps_command_filter*"), FFI.new("usps_command*")
    LIB.lib.usps_command_filter_reset(cf)
    for k in range(3000):
        cmd.theta_c = [r * k * h, 0.0, 0.0]
        LIB.lib.usps_command_filter_step(cf, cmd, h, w)
    lag = (r * 2999 * h - cmd.theta_c[0]) / r
    # 2/ω behind its input, which is the ramp held over each period: a staircase h/2 behind on average; the
    # filter's ripple on the staircase's sawtooth at the ticks is O(ω h²)
    assert abs(lag - (2 / w + h / 2)) < w * h * h
    # the ramp's rate to the hold's O((ω h)²); the acceleration is the filter's at the start of the next period,
    # against the new held input: ω² (θ_c − θ_f) − 2 ω θ̇_f = ω² (2/ω + h/2) r − 2 ω r = ω² h r / 2
    assert abs(cmd.dtheta_c[0] - r) < r * (w * h)**2
    assert abs(cmd.ddtheta_c[0] - w * w * h * r / 2) < r * w * (w * h)**2


def test_estimators_refuse_bad_input_and_stay_untouched():
    obs, cf, cmd = FFI.new("usps_observer*"), FFI.new("usps_command_filter*"), FFI.new("usps_command*")
    obs.dhat = [1.0, 2.0, 3.0]
    obs.primed = 1
    v = np.array([0.0, np.nan, 0.0])
    assert LIB.lib.usps_observer_update(obs, buf(v), 0.01, 5.0) == spec.STATUS_CODE["USPS_E_NONFINITE"]
    assert LIB.lib.usps_observer_update(obs, buf(np.zeros(3)), 0.0, 5.0) == spec.STATUS_CODE["USPS_E_CONFIG"]
    assert LIB.lib.usps_observer_update(obs, buf(np.zeros(3)), 0.01, -1.0) == spec.STATUS_CODE["USPS_E_CONFIG"]
    assert LIB.lib.usps_observer_update(FFI.NULL, buf(np.zeros(3)), 0.01, 5.0) == spec.STATUS_CODE["USPS_E_NULL"]
    assert list(obs.dhat) == [1.0, 2.0, 3.0]
    bad = Params(m_p=0.0)
    x = np.zeros(spec.N_UAV_STATE)
    x[0] = np.inf
    assert LIB.lib.usps_observer_predict(obs, LIB.params(bad), 0, buf(x), 10.0) == spec.STATUS_CODE["USPS_E_NONFINITE"]
    cmd.theta_c = [0.1, 0.2, 0.3]
    cmd.dtheta_c = [7.0, 7.0, 7.0]
    assert LIB.lib.usps_command_filter_step(cf, cmd, float("nan"), 10.0) == spec.STATUS_CODE["USPS_E_NONFINITE"]
    assert list(cmd.dtheta_c) == [7.0, 7.0, 7.0] and cf.primed == 0


def test_flight_loop_with_estimators_against_reference():
    runs = {}
    for name, controller in (("fig2a", "nested-sat"), ("fig3b", "pid")):
        sc = scenarios.load(name)
        cfg = sc.config(controller)
        x0 = sc.initial_state(cfg)
        for key, kw in (("observer", dict(estimator=Estimator("observer", 5.0, True))),
                        ("filter", dict(commands=Commands("filter", 30.0))),
                        ("both", dict(estimator=Estimator("observer", 3.0, True), commands=Commands("filter", 30.0)))):
            c = dataclasses.replace(everything(cfg), **kw)
            X, _, _ = R.simulate_flight(c, x0, 0.005, 300)
            status, _, Xc, _ = LIB.run(c, x0, 0.005, 300, 1)
            assert status == 0 and np.abs(Xc - X).max() < 1e-9, (name, key)
            runs[(name, key)] = Xc
        # each estimator changes the run: the comparison above is not of identical loops
        assert np.abs(runs[(name, "filter")] - runs[(name, "both")]).max() > 1e-4
        assert np.abs(runs[(name, "observer")] - runs[(name, "filter")]).max() > 1e-4
        # with the filter the model's flow is not used: an estimate that does not enter F_c could change nothing,
        # and is refused
        with pytest.raises(UspsError, match="estimator.compensate = false with commands.derivatives"):
            dataclasses.replace(everything(cfg), estimator=Estimator("observer", 3.0, False),
                                commands=Commands("filter", 30.0))


# --- the goals in the flight-like loop ----------------------------------------------------------

OBSERVER = Estimator("observer", 5.0, True)


@pytest.mark.parametrize("controller,goal", [("pd", 0.10), ("pid", 1e-3)])
def test_fig3b_with_d_unknown_meets_the_goal_with_the_observer(controller, goal):
    sc = scenarios.load("fig3b")
    cfg = sc.config(controller)
    cfg = dataclasses.replace(cfg, disturbance_known=False, loop=Loop(200.0), estimator=OBSERVER)
    r = sim.simulate(cfg, x0=sc.initial_state(cfg), duration=sc.duration, dt=sc.dt)
    assert r.ok and np.linalg.norm(r.position[-1] - r.qd[-1]) <= goal


@pytest.mark.parametrize("controller", ["pd", "nested-sat"])
@pytest.mark.parametrize("mismatch", [{"m_p": 0.1}, {"m_p": 0.3}, {"l": 0.8}])
def test_fig2a_with_a_wrong_model_settles_within_1cm_with_the_observer(controller, mismatch):
    sc = scenarios.load("fig2a")
    cfg = sc.config(controller)
    cfg = dataclasses.replace(cfg, loop=Loop(200.0), controller_model=dataclasses.replace(cfg.params, **mismatch),
                              estimator=OBSERVER)
    r = sim.simulate(cfg, x0=sc.initial_state(cfg), duration=40, dt=sc.dt)
    assert r.ok and np.linalg.norm(r.position[-1] - r.qd[-1]) <= 0.01


def test_estimator_tables_in_toml_and_their_errors(tmp_path):
    base = 'family = "uav"\ncontroller = "pd"\nduration = 2.0\ndisturbance = [0.1, 0.1, 0.1]\n'
    path = tmp_path / "est.toml"
    path.write_text(base + '[loop]\ncontrol_rate_hz = 200.0\n[estimator]\ndisturbance = "observer"\nbandwidth = 4.0\n'
                    'compensate = false\n[commands]\nderivatives = "model"\n')
    r = sim.simulate(str(path))
    assert r.ok and r.config.estimator.bandwidth == 4.0 and not r.config.estimator.compensate
    assert r.metadata()["flight"]["commands"]["derivatives"] == "model"
    path.write_text(base + '[estimator]\ndisturbance = "observr"\n')
    with pytest.raises(UspsError) as e:
        sim.simulate(str(path))
    assert e.value.field == "estimator.disturbance" and "did you mean observer" in str(e.value)
    path.write_text(base + '[commands]\nderivatives = "filter"\n')
    with pytest.raises(UspsError) as e:
        sim.simulate(str(path))
    assert e.value.field == "commands.derivatives" and "control_rate_hz" in e.value.rule


def test_position_loop_without_derivatives_is_the_position_loop():
    from usps.settings.config import Gains

    rng = np.random.default_rng(2)
    for c in spec.CONTROLLERS:
        P = Params() if c.has_payload else Params(m_p=0.0)
        K = LIB.gains(Gains.for_controller(c.family, c.name, compensate=True))
        n = spec.N_PAYLOAD_STATE if c.has_payload else spec.N_UAV_STATE
        for _ in range(20):
            x, chibar, d = rng.uniform(-0.5, 0.5, n), rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3)
            r = LIB.reference(rng.uniform(-0.5, 0.5, (5, 3)), rng.uniform(-0.5, 0.5, 3))
            full, pos = FFI.new("usps_command*"), FFI.new("usps_command*")
            args = (LIB.params(P), K, r, buf(x)) + (() if c.has_payload else (buf(chibar),)) + (buf(d),)
            family = "payload" if c.has_payload else "uav"
            assert getattr(LIB.lib, f"usps_command_{family}")(*args, full) == OK
            assert getattr(LIB.lib, f"usps_position_{family}")(*args, pos) == OK
            for name in ("Fc", "theta_c", "dchibar"):
                assert list(getattr(pos, name)) == list(getattr(full, name)), (c.equation, name)
            assert pos.F == full.F and list(pos.dtheta_c) == [0.0] * 3 and list(pos.ddtheta_c) == [0.0] * 3
