"""usps.Controller: built once, stepped from an external loop; the same commands as the simulator."""

import contextlib

import numpy as np
import pytest

import usps
from usps import sim, spec
from usps.settings.config import UspsError
from usps.validate import UspsWarning

CASES = [(sc, c) for sc, fam in (("fig2a", "payload"), ("fig3b", "uav")) for c in spec.controllers_of(fam)]


@pytest.mark.parametrize("scenario,controller", CASES)
def test_first_step_equals_the_simulators_first_command(scenario, controller):
    ctrl = usps.Controller(scenario, controller)
    res = sim.simulate(scenario, controller, duration=0.1)
    F, tau = ctrl.step(0.0, res.x[0, :len(ctrl.state_names)])
    assert F == res.log("F")[0, 0] and np.array_equal(tau, res.log("tau")[0])
    assert isinstance(F, float) and tau.shape == (3,)


def test_reference_is_the_simulators_and_has_four_derivatives():
    ctrl = usps.Controller("fig3a", "pd")
    res = sim.simulate("fig3a", "pd", duration=2.0)
    for i in (0, 50, 150):
        r = ctrl.reference(res.t[i])
        assert r.shape == (5, 3) and np.array_equal(r[0], res.qd[i])
    w = 0.05 * np.pi  # fig3a: q_d,x = 0.5 cos(w t), so its 4th derivative is 0.5 w^4 cos(w t)
    assert ctrl.reference(3.0)[4, 0] == pytest.approx(0.5 * w**4 * np.cos(w * 3.0), rel=1e-12)


def test_pid_integrator_advances_between_steps_and_resets():
    ctrl = usps.Controller("fig3b", "pid")
    x = np.zeros(spec.N_UAV_STATE)
    x[spec.UAV_STATE.index("qz")] = 1.0
    ctrl.step(0.0, x)
    q_err = x[0:3] - ctrl.reference(0.0)[0]
    ctrl.step(0.01, x)
    assert np.allclose(ctrl.integrator, 0.01 * q_err, atol=1e-15)  # χ̄̇ = χ₁ over the 10 ms between steps
    ctrl.reset()
    assert np.all(ctrl.integrator == 0)


def test_bad_input_is_refused_by_name():
    with pytest.raises(UspsError, match="kp is not a setting"):
        usps.Controller("fig2a", kp=1.0)
    with pytest.raises(UspsError, match="kc1\\[0\\] must be > 0"):
        usps.Controller("fig2a", kc1=-1.0)
    ctrl = usps.Controller("fig2a", "pd", m_p=0.3)
    assert ctrl.config.params.m_p == 0.3
    with pytest.raises(UspsError, match="x must be 16 numbers"):
        ctrl.step(0.0, np.zeros(12))
    with pytest.raises(UspsError, match="d must be 3 numbers"):
        ctrl.step(0.0, np.zeros(16), d=[0.0])
    x = np.zeros(16)
    x[spec.PAYLOAD_STATE.index("g1")] = 1.55
    with pytest.raises(usps.core.bindings.CError, match="USPS_E_SWING"):
        ctrl.step(0.0, x)


@pytest.mark.slow
def test_external_loop_example_flies_its_route():
    import subprocess
    import sys

    from usps.examples import external_loop

    x, errors = external_loop.fly()
    assert np.abs(x[:3] - external_loop.ROUTE.points[-1]).max() < 0.02 and np.all(np.isfinite(errors))
    r = subprocess.run([sys.executable, "-m", "usps.examples.external_loop"], capture_output=True, text=True)
    assert r.returncode == 0 and "final position" in r.stdout, r.stderr


def test_reference_plot(tmp_path):
    from usps.analysis import plots
    from usps.settings.trajectory import Waypoints

    plots.reference(Waypoints([[0, 0, 1], [1, 1, 2]], speed=0.5), tmp_path / "ref.png")
    assert (tmp_path / "ref.png").stat().st_size > 10_000


def test_controller_flies_waypoints_given_in_python():
    from usps.settings.trajectory import Waypoints

    route = Waypoints([[0, 0, 1], [1, 0, 1.5]], times=[0, 5])
    ctrl = usps.Controller("fig3a", "pd", trajectory=route)
    assert np.allclose(ctrl.reference(2.0), route.eval(2.0), rtol=0, atol=1e-12)  # C and NumPy evaluators
    res = sim.simulate("fig3a", "pd", trajectory=route, duration=20.0)
    assert res.ok and np.abs(res.position[-1] - [1, 0, 1.5]).max() < 0.01


ROUTE = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
# the bindings cache the C table of recent routes; a struct that points to one must own it past eviction
OTHER_ROUTES = """
for k in range(bindings._KEEP + 44):
    bindings.lib().reference_at(usps.Waypoints([[0, 0, 0], [k + 2.0, 0, 0]], times=[0, 3]), 1.0)
gc.collect()
"""


def test_a_controllers_route_outlives_the_bindings_cache():
    import gc  # noqa: F401 (used by OTHER_ROUTES)

    from usps.core import bindings  # noqa: F401

    ctrl = usps.Controller("fig2a", "pd", trajectory=usps.Waypoints(ROUTE, times=[0, 2, 4]))
    x = np.zeros(16)
    before = ctrl.step(1.0, x)
    exec(OTHER_ROUTES)
    after = ctrl.step(1.0, x)
    assert after[0] == before[0] and np.array_equal(after[1], before[1])
    assert np.allclose(ctrl.reference(1.0), usps.Waypoints(ROUTE, times=[0, 2, 4]).eval(1.0), rtol=1e-12, atol=1e-12)


LOOP = {"loop": {"control_rate_hz": 100.0}}
# the scenario tables the controller side of a tick reads, alone and together; (base scenario, controller, tables)
TABLE_CASES = {
    "controller_model": ("fig2a", "nested-sat", {**LOOP, "controller_model": {"m_p": 0.25, "l": 0.9}}),
    "unknown_disturbance": ("fig2a", "pd", {**LOOP, "disturbance": {"constant": [0.3, -0.2, 0.1], "known": False}}),
    "known_disturbance": ("fig3b", "pid", {**LOOP, "disturbance": {"constant": [0.3, -0.2, 0.1], "known": True}}),
    "observer": ("fig2a", "sat-pd", {**LOOP, "estimator": {"disturbance": "observer", "bandwidth": 8.0},
                                     "disturbance": {"constant": [0.3, 0.0, -0.2], "known": False}}),
    "command_filter": ("fig2a", "nested-sat2", {**LOOP, "commands": {"derivatives": "filter"}}),
    "noise": ("fig2a", "pd", {**LOOP, "noise": {"position": 0.01, "swing": 0.01, "seed": 3}}),
    "pid_all": ("fig3b", "pid", {**LOOP, "estimator": {"disturbance": "observer"},
                                 "commands": {"derivatives": "filter"}, "controller_model": {"m_q": 1.2},
                                 "noise": {"velocity": 0.02},
                                 "disturbance": {"constant": [0.1, 0.2, 0.0], "known": False}}),
}
COMMAND = ("Fc", "theta_c", "dtheta_c", "ddtheta_c", "tau_hat", "F", "tau")


def _scenario(base, tables):
    import tomllib

    data = tomllib.loads((usps.settings.scenarios.BUILTIN_DIR / f"{base}.toml").read_text())
    return usps.settings.scenarios.from_dict(base, {**data, **tables})


@pytest.mark.parametrize("case", sorted(TABLE_CASES))
def test_the_controller_runs_the_simulators_tick_for_every_table(case):
    """Fed what the simulator's controller measured at each tick, the Controller commands what it commanded: the same
    controller model, disturbance, observer estimate and filtered attitude command."""
    base, controller, tables = TABLE_CASES[case]
    sc = _scenario(base, tables)
    res = sim.simulate(sc, controller, duration=0.5, dt=0.01, sample_dt=0.01)
    # the loop's own tables are the external loop's: said, not silently dropped
    with pytest.warns(UspsWarning, match=r"\[noise\] are the simulated loop's") if "noise" in tables else \
            contextlib.nullcontext():
        ctrl = usps.Controller(sc, controller)
    n = len(ctrl.state_names)
    measured = res.log("measured")[:, :n]
    assert ("noise" not in tables) == np.array_equal(measured, res.x[:, :n])
    for k in range(len(res.t)):
        F, tau = ctrl.step(res.t[k], measured[k])
        out = ctrl.outputs
        for name in COMMAND:
            logged = res.log(name)[k]
            if k == 0:  # the first tick owes nothing to the time between steps
                assert np.array_equal(out[name], logged), (name, k)
            else:  # later ones: the Controller's h is t_k - t_(k-1), the simulator's the exact period
                assert np.allclose(out[name], logged, rtol=1e-9, atol=1e-12), (name, k)
        assert F == out["F"][0] and np.array_equal(tau, out["tau"])
    if case == "observer":  # (with a model error, as in pid_all, the estimate holds that too)
        d = np.array(tables["disturbance"]["constant"])
        assert np.linalg.norm(ctrl.disturbance - d) < 0.3 * np.linalg.norm(d)  # the estimate has converged a part


def test_the_controller_is_told_the_scenarios_disturbance_only_when_known():
    _, _, tables = TABLE_CASES["unknown_disturbance"]
    x = np.zeros(16)
    unknown = usps.Controller(_scenario("fig2a", tables), "pd")
    unknown.step(0.0, x)
    assert np.array_equal(unknown.disturbance, np.zeros(3))
    known = usps.Controller(_scenario("fig2a", {"disturbance": {"constant": [0.3, -0.2, 0.1]}}), "pd")
    known.step(0.0, x)
    assert np.array_equal(known.disturbance, [0.3, -0.2, 0.1])
    told_none = known.step(0.01, x, d=[0.0, 0.0, 0.0])[1]  # d enters the attitude command's derivatives
    assert np.array_equal(known.disturbance, np.zeros(3))
    assert not np.array_equal(told_none, known.step(0.02, x)[1])
    assert np.array_equal(known.disturbance, [0.3, -0.2, 0.1])


def test_time_does_not_go_back_into_the_integrator():
    ctrl = usps.Controller("fig3b", "pid")
    x = np.zeros(spec.N_UAV_STATE)
    for t in (0.0, 1.0):
        ctrl.step(t, x)
    before = ctrl.integrator
    with pytest.raises(UspsError, match="t = 0.5 s must be later than the last step's 1 s"):
        ctrl.step(0.5, x)
    assert np.array_equal(ctrl.integrator, before)
    ctrl.step(1.0, x)  # the same instant again: evaluated, nothing integrated
    assert np.array_equal(ctrl.integrator, before)
    ctrl.reset()
    ctrl.step(0.5, x)
    assert np.all(ctrl.integrator == 0)
    filtered = usps.Controller(_scenario("fig3b", {**LOOP, "commands": {"derivatives": "filter"}}), "pid")
    filtered.step(0.0, x)
    with pytest.raises(UspsError, match="advance once per step"):
        filtered.step(0.0, x)
    with pytest.raises(UspsError, match="d is estimated by the scenario's observer"):
        usps.Controller(_scenario("fig3b", {**LOOP, "estimator": {"disturbance": "observer"}}), "pid").step(
            0.0, x, d=[0, 0, 0])


@pytest.mark.parametrize("t", [None, "abc", 10**400, np.zeros(3), float("nan"), True])
def test_a_time_that_is_not_one_is_refused_by_name(t):
    ctrl = usps.Controller("fig2a", "pd")
    with pytest.raises(UspsError, match="^t must be"):
        ctrl.reference(t)
    with pytest.raises(UspsError, match="^t must be"):
        ctrl.step(t, np.zeros(16))


def test_a_log_that_is_not_one_is_refused_by_name():
    res = sim.simulate("fig2a", duration=0.1)
    with pytest.raises(UspsError, match=r"log\('tensoin'\) is not a logged quantity \(did you mean tension\?\)"):
        res.log("tensoin")


def test_the_c_tick_refuses_bad_arguments_with_a_status_and_touches_nothing():
    from usps.core import bindings
    from usps.settings.config import SimConfig

    L = bindings.lib()
    ffi, c, code = L.ffi, L.lib, spec.STATUS_CODE
    cfg = L.sim_config(SimConfig())
    fc, out = ffi.new("usps_flight_controller*"), ffi.new("usps_control*")
    x = np.zeros(16)
    x[spec.PAYLOAD_STATE.index("qz")] = 1.0
    chibar = np.zeros(3)
    xb, cb = ffi.from_buffer("usps_real[]", x), ffi.from_buffer("usps_real[]", chibar)
    assert c.usps_flight_controller_reset(ffi.NULL, fc) == code["USPS_E_NULL"]
    assert c.usps_flight_controller_reset(cfg, ffi.NULL) == code["USPS_E_NULL"]
    assert c.usps_flight_controller_reset(cfg, fc) == 0
    out.F = 123.0
    for args, status in (((ffi.NULL, fc, 0.0, 0.01, xb, cb, out), "USPS_E_NULL"),
                         ((cfg, ffi.NULL, 0.0, 0.01, xb, cb, out), "USPS_E_NULL"),
                         ((cfg, fc, 0.0, 0.01, ffi.NULL, cb, out), "USPS_E_NULL"),
                         ((cfg, fc, 0.0, 0.01, xb, cb, ffi.NULL), "USPS_E_NULL"),
                         ((cfg, fc, float("nan"), 0.01, xb, cb, out), "USPS_E_NONFINITE"),
                         ((cfg, fc, 0.0, float("inf"), xb, cb, out), "USPS_E_NONFINITE")):
        assert c.usps_flight_controller_step(*args) == code[status], (args, status)
    x[0] = np.nan
    assert c.usps_flight_controller_step(cfg, fc, 0.0, 0.01, xb, cb, out) == code["USPS_E_NONFINITE"]
    x[0] = 0.0
    x[spec.PAYLOAD_STATE.index("g1")] = 1.55  # beyond the swing guard: the kernel's own status
    assert c.usps_flight_controller_step(cfg, fc, 0.0, 0.01, xb, cb, out) == code["USPS_E_SWING"]
    assert out.F == 123.0  # every refusal left the output as it was
    bad = L.sim_config(SimConfig())
    bad.params.m_q = -1.0
    assert c.usps_flight_controller_step(bad, fc, 0.0, 0.01, xb, cb, out) == code["USPS_E_PARAM"]
    assert c.usps_flight_controller_applied(cfg, fc, xb, float("nan")) == code["USPS_E_NONFINITE"]
    assert c.usps_flight_controller_applied(cfg, ffi.NULL, xb, 1.0) == code["USPS_E_NULL"]
    # an observer's state is untouched by a refused step: the next valid step is a fresh one's
    obs = SimConfig(loop=usps.Loop(control_rate_hz=100.0), estimator=usps.Estimator(disturbance="observer"))
    ocfg, fresh = L.sim_config(obs), ffi.new("usps_flight_controller*")
    c.usps_flight_controller_reset(ocfg, fc)
    c.usps_flight_controller_reset(ocfg, fresh)
    x[spec.PAYLOAD_STATE.index("g1")] = 0.0
    assert c.usps_flight_controller_step(ocfg, fc, 0.0, 0.0, xb, cb, out) == code["USPS_E_CONFIG"]  # h = 0
    assert bytes(ffi.buffer(fc)) == bytes(ffi.buffer(fresh))


def test_a_controller_of_a_rate_that_is_no_rate_is_refused_when_made():
    sc = _scenario("fig2a", {"loop": {"control_rate_hz": 5e-324}, "estimator": {"disturbance": "observer"}})
    with pytest.raises(UspsError, match="loop.control_rate_hz = 4.94066e-324 Hz: its period is beyond a double"):
        usps.Controller(sc, "pd")


def test_a_refused_step_leaves_the_integrator_and_the_told_disturbance_as_they_were():
    x = np.zeros(spec.N_UAV_STATE)
    x[spec.UAV_STATE.index("qz")] = 1.0
    bad = x.copy()
    bad[0] = np.nan  # reaches the C, which refuses it
    ctrl, twin = usps.Controller("fig3b", "pid"), usps.Controller("fig3b", "pid")
    for c in (ctrl, twin):
        c.step(0.0, x)
    with pytest.raises(usps.CError, match="USPS_E_NONFINITE"):
        ctrl.step(0.1, bad, d=[0.5, 0.0, 0.0])
    assert np.array_equal(ctrl.disturbance, twin.disturbance)
    F, tau = ctrl.step(0.2, x)
    F2, tau2 = twin.step(0.2, x)
    assert F == F2 and np.array_equal(tau, tau2)
    assert np.array_equal(ctrl.integrator, twin.integrator) and np.any(ctrl.integrator != 0)
    assert np.array_equal(ctrl.step(0.3, x)[1], twin.step(0.3, x)[1])
