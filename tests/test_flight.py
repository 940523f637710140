"""The flight-like loop (issue 13): control rate, delay, controller model, unknown disturbance, drag, Dryden
gusts, sensor noise and actuators in the generated simulator, against the NumPy reference and physics."""

import dataclasses
import json
import math

import numpy as np
import pytest

from usps import sim, spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import Params, UspsError
from usps.settings.flight import Actuators, Drag, Loop, Noise, Wind
from usps.sim import reference as R

LIB = bindings.lib()
LOG = spec.log_slices()


def setup(name="fig2a", controller="pd", **flight):
    sc = scenarios.load(name)
    cfg = sc.config(controller)
    return dataclasses.replace(cfg, **flight), sc.initial_state(cfg), sc


def everything(cfg, stream=7):
    """Every part of the flight-like loop on, the rotors unsaturated (the reference allocates by B⁻¹)."""
    payload = cfg.gains.has_payload
    return dataclasses.replace(
        cfg, loop=Loop(100.0, 2), controller_model=dataclasses.replace(cfg.params, m_q=1.0), disturbance_known=False,
        wind=Wind(mean=(2.0, 1.0, 0.0), turbulence="dryden", intensity=0.5, seed=3),
        drag=Drag(uav_cd_area=0.05, payload_cd_area=0.02 if payload else 0.0),
        noise=Noise(seed=4, position=0.01, velocity=0.02, swing=0.01 if payload else 0.0,
                    swing_rate=0.02 if payload else 0.0, attitude=0.005, body_rate=0.01),
        actuators=Actuators(0.2, 0.016, 20.0, 0.02), stream=stream)


# --- the random numbers ---------------------------------------------------------------------

def c_philox(key, counter):
    ffi = LIB.ffi
    out = ffi.new("uint64_t[4]")
    LIB.lib.usps_philox4x64(ffi.new("uint64_t[2]", key), ffi.new("uint64_t[4]", counter), out)
    return [int(v) for v in out]


@pytest.mark.parametrize("key,counter", [((0, 0), (1, 0, 0, 0)), ((123, 456), (5, 7, 9, 11)),
                                         ((2**64 - 1, 1), (2**64 - 1, 2**64 - 1, 3, 0)), ((7, 0), (0, 0, 0, 1))])
def test_philox_is_numpys(key, counter):
    # numpy.random.Philox is Random123's Philox4x64-10; it advances its 256-bit counter before each block
    value = sum(c << (64 * i) for i, c in enumerate(counter))
    g = np.random.Philox(counter=(value - 1) % 2**256, key=key[0] + (key[1] << 64))
    assert c_philox(key, counter) == [int(v) for v in g.random_raw(4)]


# --- against the NumPy reference -----------------------------------------------------------------

@pytest.mark.parametrize("name,controller", [("fig2a", "pd"), ("fig2a", "nested-sat"), ("fig3b", "pid")])
def test_flight_loop_against_reference(name, controller):
    cfg, x0, _ = setup(name, controller)
    cfg = everything(cfg)
    dt, n = 0.005, 400
    X, rotors, wind = R.simulate_flight(cfg, x0, dt, n)
    status, _, Xc, A = LIB.run(cfg, x0, dt, n, 1)
    assert status == 0 and Xc.shape == X.shape
    assert np.abs(Xc - X).max() < 1e-9
    assert np.abs(A[:, LOG["rotor"]] - rotors).max() < 1e-9
    assert np.abs(A[:, LOG["wind"]] - wind).max() < 1e-9
    # each part is really at work: gusts move the wind, the controller sees noise, the rotors lag
    n_plant = len(x0) - spec.N_CHIBAR
    assert np.std(A[:, LOG["wind"]][:, 1]) > 0.01
    seen = A[:, LOG["measured"]][:, :n_plant]
    assert np.all(np.abs(seen[::2] - Xc[::2, :n_plant]).max(axis=0)[:3] > 1e-3)
    ideal = LIB.run(dataclasses.replace(cfg, loop=Loop(), noise=None, actuators=None, wind=None, drag=None,
                                        controller_model=None, disturbance_known=True), x0, dt, n, 1)[2]
    assert np.abs(ideal - Xc).max() > 1e-3


def test_the_ideal_loop_through_the_flight_path_is_bit_identical():
    cfg, x0, sc = setup()
    ideal = sim.simulate(cfg, x0=x0, duration=5, dt=sc.dt)
    # the controller's model equal to the plant takes the flight path with nothing changed
    same = sim.simulate(dataclasses.replace(cfg, controller_model=cfg.params), x0=x0, duration=5, dt=sc.dt)
    # wind with no drag moves nothing
    windy = sim.simulate(dataclasses.replace(cfg, wind=Wind(mean=(3.0, -1.0, 0.5), turbulence="dryden",
                                                            intensity=1.0)), x0=x0, duration=5, dt=sc.dt)
    for run in (same, windy):
        assert np.array_equal(run.x, ideal.x)
        assert np.array_equal(run.aux[:, :LOG["rotor"].start], ideal.aux[:, :LOG["rotor"].start])
    assert np.std(windy.aux[:, LOG["wind"]][:, 2]) > 0


# --- physics ---------------------------------------------------------------------------------

def test_sampled_control_error_is_first_order_in_the_period():
    # a zero-order hold of period T moves the trajectory by O(T): halving T halves the deviation
    cfg, x0, _ = setup()
    dt = 0.0005
    ideal = sim.simulate(cfg, x0=x0, duration=10, dt=dt, sample_dt=0.01)
    dev = [np.abs(sim.simulate(dataclasses.replace(cfg, loop=Loop(rate)), x0=x0, duration=10, dt=dt,
                               sample_dt=0.01).position - ideal.position).max() for rate in (50.0, 100.0, 200.0, 400.0)]
    ratios = [a / b for a, b in zip(dev, dev[1:])]
    assert all(1.9 < r < 2.1 for r in ratios), ratios


@pytest.mark.parametrize("m_p_believed,kc1", [(0.3, 2.0), (0.1, 2.0), (0.3, 3.0)])
def test_payload_mass_error_gives_the_static_offset(m_p_believed, kc1):
    # (18) commands F_cz = m_t g - k_c1 (z - z_d) - ... with the believed m_t: at rest the thrust must hold
    # the true weight, so z - z_d = (m_believed - m_true) g / k_c1
    sc = scenarios.load("fig2a")
    cfg = sc.config("pd", gains={"kc1": kc1})
    x0 = sc.initial_state(cfg)
    r = sim.simulate(dataclasses.replace(cfg, controller_model=dataclasses.replace(cfg.params, m_p=m_p_believed)),
                     x0=x0, duration=60, dt=sc.dt)
    expected = (m_p_believed - cfg.params.m_p) * cfg.params.g / kc1
    offset = r.position[-1] - r.qd[-1]
    assert abs(offset[2] - expected) < 1e-4 * abs(expected)
    assert np.abs(offset[:2]).max() < 1e-4 * abs(expected)  # no static offset across: what is left decays


def test_unknown_disturbance_is_measurable():
    # the flight-loop guide's number: Fig. 3(b) with (28) ends 0.097 m off when told d, 0.62 m when not
    cfg, x0, sc = setup("fig3b", "pd")
    told = sim.simulate(cfg, x0=x0, duration=sc.duration, dt=sc.dt)
    untold = sim.simulate(dataclasses.replace(cfg, disturbance_known=False), x0=x0, duration=sc.duration, dt=sc.dt)
    err = [np.linalg.norm(r.position[-1] - r.qd[-1]) for r in (told, untold)]
    assert abs(err[0] - 0.097) < 0.001 and abs(err[1] - 0.62) < 0.01


def test_drag_virtual_work_and_tension():
    rng = np.random.default_rng(3)
    P = Params().vector
    for _ in range(50):
        xi1 = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-1.2, 1.2, 2)])
        xi2 = rng.uniform(-3, 3, 5)
        wind, c = rng.uniform(-5, 5, 3), rng.uniform(0, 0.1, 2)
        Q = LIB.call("usps_drag_Q", xi1, xi2, wind, c, P)
        f_q, f_p, Q_ref = R.drag_forces(xi1, xi2, wind, c, P)
        assert np.abs(Q - Q_ref).max() < 1e-12 * (1 + np.abs(Q_ref).max())
        # virtual work: the generalised force's power is the forces' power on the points they act on
        pdot = R.payload_jacobian(xi1, P) @ xi2
        assert abs(Q @ xi2 - (f_q @ xi2[:3] + f_p @ pdot)) < 1e-12 * (1 + abs(Q @ xi2))
        force = rng.uniform(-5, 5, 3) + [0, 0, 13]
        T = LIB.call("usps_tension_aero", xi1, xi2, force, wind, c, P)
        assert abs(np.ravel(T)[0] - R.tension_with_drag(list(xi1), list(xi2), list(force), wind, c, P)) < 1e-10


def test_drag_in_still_air_only_removes_energy():
    P = Params().vector
    J = Params().J
    c = Drag(uav_cd_area=0.05, payload_cd_area=0.02).coefficients
    x = np.zeros(16)
    x[spec.PAYLOAD["gamma"]] = (0.6, -0.4)
    x[spec.PAYLOAD["v"]] = (1.0, -2.0, 0.5)

    def f(y):  # no thrust, no torque: free flight with drag
        return LIB.call("usps_plant_payload_aero", y, 0.0, np.zeros(3), np.zeros(3), np.zeros(3), c, P, J)

    def energy(y):
        return float(np.sum(LIB.call("usps_energy", y[spec.PAYLOAD["xi1"]], y[spec.PAYLOAD["xi2"]], P)))

    h, E = 0.001, [energy(x)]
    for _ in range(1000):
        k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)  # noqa: E702
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        E.append(energy(x))
    assert np.all(np.diff(E) < 0)
    # and without drag the same flight keeps its energy (to the RK4 error)
    assert E[-1] < E[0] - 0.1


def test_dryden_discretisation_against_van_loan():
    from scipy.linalg import expm, solve_continuous_lyapunov

    for h, T in ((1e-3, 11.0), (5e-3, 0.7), (0.05, 0.1)):
        phi1, sd1, Phi, Q, P, c = LIB.call("usps_dryden", h, T)
        A = np.array([[0.0, 1.0], [-1 / T**2, -2 / T]])
        bb = np.outer([0, 1 / T**2], [0, 1 / T**2])
        E = expm(np.block([[-A, bb], [np.zeros((2, 2)), A.T]]) * h)
        assert np.allclose(Phi, E[2:, 2:].T, rtol=1e-13, atol=0)
        assert np.allclose(Q, E[2:, 2:].T @ E[:2, 2:], rtol=1e-9, atol=0)
        assert np.allclose(P, solve_continuous_lyapunov(A, -bb), rtol=1e-13)
        assert abs(float(c @ P @ c) - 1) < 1e-13  # output variance 1: sigma is the gust's std
        phi1, sd1 = np.ravel(phi1)[0], np.ravel(sd1)[0]
        assert abs(phi1 - math.exp(-h / T)) < 1e-15 and abs(sd1**2 + phi1**2 - 1) < 1e-14


def test_dryden_gusts_have_the_handbook_intensities():
    # no drag, so the gusts only reach the log; 1200 s with T_u = L_u / V ≈ 1.2 s gives a standard error of the
    # sample std of about sqrt(T_u / 1200) ≈ 3 %: 10 % is three of them
    cfg, x0, _ = setup()
    wind = Wind(mean=(20.0, 0.0, 0.0), turbulence="dryden", intensity=0.8, seed=11, altitude=3.048)
    r = sim.simulate(dataclasses.replace(cfg, wind=wind), x0=x0, duration=1200, dt=0.01, sample_dt=0.05)
    gust = r.aux[:, LOG["wind"]] - wind.mean
    base = 0.177 + 0.000823 * 10.0
    expected = np.array([0.8, 0.8, 0.8 * base**0.4])
    assert np.all(np.abs(gust.std(axis=0) / expected - 1) < 0.1), gust.std(axis=0) / expected
    assert np.abs(gust.mean(axis=0)).max() < 0.2


def test_noise_is_reproducible_seed_dependent_and_of_its_sigma():
    cfg, x0, sc = setup()
    noisy = dataclasses.replace(cfg, loop=Loop(200.0), noise=Noise(seed=5, position=0.01, attitude=0.002))
    a, b = (sim.simulate(noisy, x0=x0, duration=10, dt=sc.dt, sample_dt=sc.dt) for _ in range(2))
    c = sim.simulate(dataclasses.replace(noisy, noise=Noise(seed=6, position=0.01, attitude=0.002)), x0=x0,
                     duration=10, dt=sc.dt, sample_dt=sc.dt)
    d = sim.simulate(dataclasses.replace(noisy, stream=1), x0=x0, duration=10, dt=sc.dt, sample_dt=sc.dt)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.aux, b.aux)
    assert not np.array_equal(a.x, c.x) and not np.array_equal(a.x, d.x)
    # the measurement of each tick (every 0.005 s) against the true state there
    seen = a.aux[:, LOG["measured"]][:, :16] - a.x[:, :16]
    assert np.all(np.abs(seen[:, spec.PAYLOAD["q"]].std(axis=0) / 0.01 - 1) < 0.05)
    assert np.all(np.abs(seen[:, spec.PAYLOAD["Theta"]].std(axis=0) / 0.002 - 1) < 0.05)
    assert np.array_equal(seen[:, spec.PAYLOAD["v"]], np.zeros((len(seen), 3)))


def test_batch_runs_are_single_runs_on_their_own_stream_in_any_order():
    cfg, x0, sc = setup()
    cfgs = [dataclasses.replace(everything(cfg, stream=10), noise=Noise(seed=s, position=0.01)) for s in (1, 2, 3)]
    X0 = np.array([x0] * 3)
    n = 400
    out = LIB.batch(cfgs, X0, sc.dt, n)
    # run i of a batch draws from stream cfg.stream + i
    single = [LIB.run(dataclasses.replace(c, stream=10 + i), x0, sc.dt, n, n)[2][-1] for i, c in enumerate(cfgs)]
    assert np.array_equal(out["x_final"], np.array(single))
    # reversed, each config's base stream chosen so that every run keeps its stream: the same bits
    rev = [dataclasses.replace(c, stream=10 + (2 - j) - j) for j, c in enumerate(cfgs[::-1])]
    back = LIB.batch(rev, X0, sc.dt, n)
    assert np.array_equal(back["x_final"][::-1], out["x_final"])
    # one config for all runs: the runs differ by their streams alone
    shared = LIB.batch(cfgs[:1], X0, sc.dt, n)["x_final"]
    assert not np.array_equal(shared[0], shared[1])


def test_rotor_thrusts_stay_within_their_limits():
    cfg, x0, sc = setup()
    # hover needs 12.96 N over 4 rotors: 3.6 N each leaves little margin, so the transient saturates
    cfg = dataclasses.replace(cfg, loop=Loop(250.0), actuators=Actuators(0.2, 0.016, 3.6, 0.02))
    r = sim.simulate(cfg, x0=x0, duration=20, dt=0.002, sample_dt=0.002)
    assert r.ok
    rotors = r.aux[:, LOG["rotor"]]
    assert rotors.min() >= 0 and rotors.max() <= 3.6
    assert rotors.max() > 3.6 * 0.999  # the limit was reached
    cols = r.columns()
    assert [f"rotor{i}" for i in range(1, 5)] == [k for k in cols if k.startswith("rotor")]
    assert r.units()["rotor1"] == "N"


# --- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize("table,values,field", [
    ("loop", {"control_rate_hz": -1.0}, "loop.control_rate_hz"),
    ("loop", {"delay_periods": 2}, "loop.delay_periods"),
    ("loop", {"control_rate_hz": 100.0, "delay_periods": 99}, "loop.delay_periods"),
    ("noise", {"position": -0.1}, "noise.position"),
    ("noise", {"positon": 0.1}, "noise.positon"),
    ("wind", {"turbulence": "dryen"}, "wind.turbulence"),
    ("wind", {"intensity": 1.0}, "wind.intensity"),
    ("wind", {"seed": -1}, "wind.seed"),
    ("actuators", {"layout": "hexa", "arm_length": 0.2, "yaw_coefficient": 0.01, "rotor_thrust_max": 4.0},
     "actuators.layout"),
    ("actuators", {"arm_length": 0.2, "yaw_coefficient": 0.01}, "actuators.rotor_thrust_max"),
    ("drag", {"rho": -1.0}, "drag.rho"),
    # settings that could have no effect
    ("commands", {"filter_bandwidth": 20.0}, "commands.filter_bandwidth"),
    ("estimator", {"bandwidth": 3.0}, "estimator.bandwidth"),
    ("estimator", {"compensate": False}, "estimator.compensate"),
])
def test_bad_tables_name_their_key(table, values, field):
    from usps.settings import flight

    with pytest.raises(UspsError) as e:
        flight.build(table, values)
    assert e.value.field == field


def test_scenario_tables_and_their_errors(tmp_path):
    text = """family = "payload"
duration = 1.0
dt = 0.001
[loop]
control_rate_hz = 250.0
delay_periods = 1
[controller_model]
m_p = 0.3
[disturbance]
constant = [0.1, 0.1, 0.1]
known = false
[wind]
mean = [2.0, 0.0, 0.0]
turbulence = "dryden"
intensity = 0.5
seed = 1
[drag]
rho = 1.225
uav_cd_area = 0.05
payload_cd_area = 0.02
[noise]
seed = 1
position = 0.01
[actuators]
layout = "quad-x"
arm_length = 0.2
yaw_coefficient = 0.016
rotor_thrust_max = 6.0
motor_time_constant = 0.02
"""
    path = tmp_path / "flight.toml"
    path.write_text(text)
    r = sim.simulate(str(path))
    assert r.ok and r.config.controller_model.m_p == 0.3 and not r.config.disturbance_known
    assert r.config.disturbance == (0.1, 0.1, 0.1) and r.config.loop.delay_periods == 1
    cols = r.columns()
    for name in ("rotor1", "wind_x", "measured_qx", "measured_g1"):
        assert name in cols
    assert "measured_chibar_x" not in cols
    r.to_csv(tmp_path / "out.csv")
    meta = json.loads((tmp_path / "out.csv.json").read_text())
    assert meta["flight"]["loop"]["control_rate_hz"] == 250.0 and meta["columns"]["wind_x"] == "m/s"
    # 250 Hz is not a whole number of 0.003 s steps
    path.write_text(text.replace("dt = 0.001", "dt = 0.003"))
    with pytest.raises(UspsError) as e:
        sim.simulate(str(path))
    assert e.value.field == "loop.control_rate_hz" and "0.003" in str(e.value)
    path.write_text(text.replace("seed = 1\nposition", "seed = 1\nposition = 0.01\nswing_rat = 0.1\nx"))
    with pytest.raises(UspsError) as e:
        sim.simulate(str(path))
    assert "noise.swing_rat" in str(e.value) and "did you mean swing_rate" in str(e.value)
    path.write_text(text.replace("[loop]\ncontrol_rate_hz = 250.0\ndelay_periods = 1\n", ""))
    with pytest.raises(UspsError) as e:
        sim.simulate(str(path))
    assert e.value.field == "noise" and "control_rate_hz" in e.value.rule


def test_ideal_outputs_have_no_flight_columns():
    r = sim.simulate("fig2a", duration=1)
    assert not any(k.startswith(("rotor", "wind", "measured")) for k in r.columns())
    assert r.metadata()["flight"] == {}


def test_c_refuses_bad_flight_fields():
    cfg, x0, _ = setup()
    for name, value, status in (("control_period", -1.0, "USPS_E_CONFIG"), ("turbulence", float("nan"),
                                                                            "USPS_E_NONFINITE"),
                                ("delay_periods", spec.MAX_DELAY + 1, "USPS_E_CONFIG"),
                                ("delay_periods", 1, "USPS_E_CONFIG")):  # a delay with no control period
        s = LIB.sim_config(cfg)
        setattr(s.flight, name, value)
        assert LIB.lib.usps_sim_check(s) == spec.STATUS_CODE[status], name
    s = LIB.sim_config(cfg)
    s.flight.noise[0] = -0.1
    s.flight.control_period = 0.01
    assert LIB.lib.usps_sim_check(s) == spec.STATUS_CODE["USPS_E_CONFIG"]
    # a period that is not a whole number of steps is refused before integrating
    s.flight.noise[0] = 0.0
    n_samples, stop = LIB.ffi.new("int*"), LIB.ffi.new("int*")
    x = np.array(x0)
    assert LIB.lib.usps_sim_run(s, LIB.ffi.from_buffer("double[]", x), 0.003, 10, 1, LIB.ffi.NULL, LIB.ffi.NULL,
                                n_samples, stop) == spec.STATUS_CODE["USPS_E_CONFIG"]
    # the flight fields are refused by the continuous derivative, which knows nothing of them
    s.flight.control_period = 0.0
    s.flight.disturbance_unknown = 1
    xdot, log = np.zeros(len(x0)), np.zeros(spec.N_LOG)
    f = LIB.ffi.from_buffer
    assert LIB.lib.usps_sim_derivative(s, 0.0, f("double[]", x), f("double[]", xdot), f("double[]", log)) == \
        spec.STATUS_CODE["USPS_E_CONFIG"]


def test_single_precision_flight_loop_follows_double():
    # the same flight in float: the run stays within the single-precision trajectory bound of the ideal loop
    cfg, x0, sc = setup("fig4", "pd")
    cfg = dataclasses.replace(cfg, wind=Wind(mean=(1.0, 0.0, 0.0), turbulence="dryden", intensity=0.3, seed=2))
    d = sim.simulate(cfg, x0=x0, duration=10, dt=sc.dt, precision="double")
    s = sim.simulate(cfg, x0=x0, duration=10, dt=sc.dt, precision="single")
    assert d.ok and s.ok
    assert np.abs(d.position - s.position).max() < 1e-3


def test_cli_refuses_a_bad_flight_table_in_one_line(tmp_path, capsys):
    from usps import cli

    bad = tmp_path / "bad.toml"
    bad.write_text('family = "payload"\n[actuators]\nlayout = "hexa-x"\narm_length = 0.2\nyaw_coefficient = 0.02\n'
                   'rotor_thrust_max = 5.0\n')
    code = cli.main(["simulate", "--scenario", str(bad), "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "actuators.layout" in err and "quad-x" in err
    bad.write_text('family = "payload"\n[loop]\ncontrol_rate_hz = 300.0\n')
    code = cli.main(["simulate", "--scenario", str(bad), "--dt", "0.005", "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "loop.control_rate_hz" in err and "dt = 0.005" in err


@pytest.mark.parametrize("tables,field,words", [
    ({"loop": {"control_rate_hz": 10.0}, "commands": {"derivatives": "filter", "filter_bandwidth": 20.0}},
     "commands.filter_bandwidth", "x the control period = 2"),
    ({"loop": {"control_rate_hz": 100.0}, "estimator": {"disturbance": "observer", "compensate": False},
      "commands": {"derivatives": "filter"}}, "estimator.compensate", "would reach neither"),
    ({"loop": {"control_rate_hz": 5e-324}}, "loop.control_rate_hz", "its period is beyond a double"),
    ({"loop": {"control_rate_hz": 1e-300}}, "loop.control_rate_hz", "more than 1e+09 integration steps"),
])
def test_settings_that_cannot_work_together_are_refused(tables, field, words):
    with pytest.raises(UspsError) as e:
        sim.simulate(scenarios.from_dict("t", {"family": "payload", **tables}), duration=0.1)
    assert e.value.field == field and words in e.value.rule


def test_wind_without_drag_is_said_in_one_line(tmp_path, capsys):
    from usps import cli
    from usps.validate import UspsWarning

    with pytest.warns(UspsWarning, match=r"wind moves nothing without \[drag\]"):
        sim.simulate("fig2a", wind={"mean": (2.0, 0.0, 0.0)}, duration=0.1)
    assert cli.main(["simulate", "--scenario", "fig2a", "--duration", "0.1", "--param", "wind.mean=2,0,0",
                     "--out", str(tmp_path / "o.csv")]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert lines == ["usps: warning: wind moves nothing without [drag] (uav_cd_area or payload_cd_area > 0): the air "
                     "acts through drag alone; its velocity is only logged"]


def test_a_step_of_zero_or_a_rate_of_nothing_is_refused_by_name():
    for dt in (0, -1.0, float("nan"), "0.1", None):
        with pytest.raises(UspsError, match="^dt must be (> 0|finite|a number)"):
            Loop(control_rate_hz=100.0).check_step(dt)
