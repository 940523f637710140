"""[limits]: a command in every reachable state (the force projected onto the thrust floor and into the tilt cone
before the attitude extraction), and the PID (31)'s anti-windup. The C kernels against the independent NumPy
reference (src/usps/sim/reference.py limited, held_rate: the law as docs/flight-loop.md states it)."""

import math

import numpy as np
import pytest

import usps
from usps import sim, spec
from usps.core import bindings
from usps.settings import flight, scenarios
from usps.settings.config import Gains, Params
from usps.sim import reference as R
from usps.validate import UspsError

L = bindings.lib()
LIMITS = flight.Limits(thrust_min=4.0, tilt_max=0.45)
OK, THRUST_DIR = spec.STATUS_CODE["USPS_OK"], spec.STATUS_CODE["USPS_E_THRUST_DIR"]
KERNELS = [(c, s) for c in spec.CONTROLLERS for s in c.saturations]


def _gains(c, s):
    return Gains(equation=c.equation, saturation=s, **c.default_gains())


def _params(c):
    return Params(m_p=0.2 if c.has_payload else 0.0)


def _states(c, rng, n):
    """States in the model's domain with position errors and velocities large enough that every projection acts."""
    blocks = spec.state_slices(c.has_payload)
    size = spec.N_PAYLOAD_STATE if c.has_payload else spec.N_UAV_STATE
    for _ in range(n):
        x = np.zeros(size)
        x[blocks["q"]] = rng.uniform(-6.0, 6.0, 3)
        x[blocks["v"]] = rng.uniform(-4.0, 4.0, 3)
        x[blocks["Theta"]] = rng.uniform(-0.6, 0.6, 3)
        x[blocks["omega"]] = rng.uniform(-1.0, 1.0, 3)
        if c.has_payload:
            x[blocks["gamma"]] = rng.uniform(-0.6, 0.6, 2)
            x[blocks["dgamma"]] = rng.uniform(-1.0, 1.0, 2)
        qd = rng.uniform(-1.0, 1.0, (len(spec.REFERENCE), 3))
        if rng.random() < 0.4:  # nearly vertical: the floor alone
            x[blocks["q"].start:blocks["q"].start + 2] *= 0.02
            x[blocks["v"].start:blocks["v"].start + 2] *= 0.02
            qd[:, :2] *= 0.02
        yield x, qd, rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.3, 0.3, 3)


@pytest.mark.parametrize("c,s", KERNELS, ids=[f"{c.equation}-{s}" for c, s in KERNELS])
def test_limited_kernels_against_reference(c, s):
    """Every output of the limited step, and which projection acted, against the reference on jets; each of the
    four cases (none, floor, cone, both) occurs."""
    rng = np.random.default_rng(c.equation * 7 + len(s))
    gains, params = _gains(c, s), _params(c)
    # a floor just under hover and a narrow cone, so that the saturated controllers' bounded force meets both
    limits = flight.Limits(thrust_min=0.97 * (params.m_q + params.m_p) * params.g, tilt_max=0.2)
    seen, worst = set(), 0.0
    for x, qd, psi, chibar in _states(c, rng, 200):
        status, out = L.control(params, gains, x, qd, psi, chibar, limits=limits)
        assert status == OK
        ref = R.control(params, gains, x, qd, psi, chibar, limits=limits)
        assert out["limited"][0] == ref.limited
        seen.add(ref.limited)
        for name in ("Fc", "F", "theta_c", "dtheta_c", "ddtheta_c", "tau_hat", "tau", "dchibar"):
            want = np.atleast_1d(getattr(ref, name))
            worst = max(worst, float(np.max(np.abs(out[name] - want) / (1.0 + np.abs(want)))))
    assert seen == {0, 1, 2, 3}
    assert worst <= 1e-11, worst


@pytest.mark.parametrize("c,s", KERNELS, ids=[f"{c.equation}-{s}" for c, s in KERNELS])
def test_limited_command_is_bounded_in_every_state(c, s):
    """Far outside any flight (km offsets, 100 m/s) the limited command is finite, F >= thrust_min, F_cz >=
    thrust_min and the tilt of F_c at most tilt_max; the paper's controller refuses some of these states."""
    rng = np.random.default_rng(c.equation + 100)
    gains, params = _gains(c, s), _params(c)
    blocks = spec.state_slices(c.has_payload)
    refused = 0
    for x, qd, psi, chibar in _states(c, rng, 100):
        x[blocks["q"]] *= rng.choice([1.0, 1e3])
        x[blocks["v"]] *= rng.choice([1.0, 25.0])
        refused += L.control(params, gains, x, qd, psi, chibar)[0] == THRUST_DIR
        status, out = L.control(params, gains, x, qd, psi, chibar, limits=LIMITS)
        assert status == OK
        assert all(np.all(np.isfinite(v)) for v in out.values())
        Fc = out["Fc"]
        assert Fc[2] >= LIMITS.thrust_min and out["F"][0] >= LIMITS.thrust_min
        assert math.atan2(math.hypot(Fc[0], Fc[1]), Fc[2]) <= LIMITS.tilt_max * (1 + 1e-12)
        assert abs(out["theta_c"][0]) <= LIMITS.tilt_max + 1e-12 and abs(out["theta_c"][1]) <= LIMITS.tilt_max + 1e-12
    assert refused > 0 or c.saturated  # the saturated controllers' F_cz stays positive


def test_seven_metres_above_the_target_gets_a_command():
    """The issue's case: 7 m above the target (18) returns USPS_E_THRUST_DIR; with [limits] it flies the floor."""
    c = spec.controller(18)
    x = np.zeros(spec.N_PAYLOAD_STATE)
    x[spec.PAYLOAD_STATE.index("qz")] = 7.0
    qd = np.zeros((len(spec.REFERENCE), 3))
    assert L.control(_params(c), _gains(c, "tanh"), x, qd)[0] == THRUST_DIR
    status, out = L.control(_params(c), _gains(c, "tanh"), x, qd, limits=LIMITS)
    assert status == OK and out["limited"][0] == 1
    assert np.array_equal(out["Fc"], [0.0, 0.0, LIMITS.thrust_min]) and out["F"][0] == LIMITS.thrust_min


@pytest.mark.parametrize("precision", ["double", "single"])
def test_inactive_limits_give_the_paper_command(precision):
    """Where neither projection acts the force, thrust and attitude command are the paper controller's bits."""
    lib = bindings.lib(precision)
    rng = np.random.default_rng(5)
    wide = flight.Limits(thrust_min=0.1, tilt_max=1.4)
    for c, s in KERNELS:
        gains, params = _gains(c, s), _params(c)
        for x, qd, psi, chibar in _states(c, rng, 20):
            x[:3] *= 0.1
            status, paper = lib.control(params, gains, x, qd, psi, chibar)
            status_l, out = lib.control(params, gains, x, qd, psi, chibar, limits=wide)
            if status != OK or out["limited"][0] != 0:
                continue
            assert status_l == OK
            for name in ("Fc", "F", "theta_c"):
                assert np.array_equal(out[name], paper[name]), (c.equation, s, name)


def test_limited_flag_in_the_log_and_the_simulator_against_reference():
    """A closed loop that starts 7 m above the target: the paper's run stops on USPS_E_THRUST_DIR, the limited one
    flies, logs `limited`, and its trajectory is the reference's."""
    sc = scenarios.load("fig2a")
    x0 = {"qx": 0.5, "qy": 1.0, "qz": 9.5}  # 7 m above the target
    paper = sim.simulate(sc, "pd", init=x0, duration=3.0, dt=0.01, sample_dt=0.01)
    assert paper.status == THRUST_DIR
    res = sim.simulate(sc, "pd", init=x0, duration=3.0, dt=0.01, sample_dt=0.01, thrust_min=4.0, tilt_max=0.45)
    assert res.ok
    col = spec.log_columns().index("limited")
    assert res.aux[0, col] == 1 and np.any(res.aux[:, col] == 0)
    assert np.all(np.isin(res.aux[:, col], [0, 1, 2, 3]))
    ref = R.simulate(res.config, res.x[0], 0.01, len(res.t) - 1)
    assert ref.shape == res.x.shape
    assert np.abs(ref - res.x).max() <= 1e-9
    assert "limited" in res.columns() and "limited" not in paper.columns()  # the CSV's column where limits are on
    assert np.array_equal(res.columns()["limited"], res.aux[:, col])


def test_limits_settings_are_checked():
    with pytest.raises(UspsError, match="limits.thrust_min"):
        flight.Limits(thrust_min=0.0, tilt_max=0.5)
    with pytest.raises(UspsError, match="limits.tilt_max"):
        flight.Limits(thrust_min=1.0, tilt_max=1.5)
    with pytest.raises(UspsError, match="limits.tilt_max"):
        flight.build("limits", {"thrust_min": 1.0})
    with pytest.raises(UspsError, match="limits.tilt_max"):
        usps.simulate("fig2a", duration=0.1, thrust_min=1.0, tilt_max=float("nan"))


def test_c_refuses_bad_limits():
    """The C check, past the Python one: a raw struct with limits on and a bad floor or cone."""
    c = spec.controller(18)
    x = np.zeros(spec.N_PAYLOAD_STATE)
    qd = np.zeros((len(spec.REFERENCE), 3))
    out = L.ffi.new("usps_control*")
    p, r = L.params(_params(c)), L.reference(qd)
    xb, d = L.ffi.from_buffer("usps_real[]", x), L.ffi.from_buffer("usps_real[]", np.zeros(3))
    for field, value, status in (("thrust_min", 0.0, "USPS_E_GAIN"), ("tilt_max", 1.41, "USPS_E_GAIN"),
                                 ("tilt_max", -0.1, "USPS_E_GAIN"), ("thrust_min", float("nan"), "USPS_E_NONFINITE"),
                                 ("limits", 2, "USPS_E_CONFIG")):
        k = L.gains(_gains(c, "tanh"), LIMITS)
        setattr(k, field, value)
        assert L.lib.usps_control_payload(p, k, r, xb, d, out) == spec.STATUS_CODE[status], field
    k = L.gains(_gains(c, "tanh"))
    k.thrust_min = float("nan")  # limits off: the floor cannot act, and is not read
    assert L.lib.usps_control_payload(p, k, r, xb, d, out) == OK


ROTOR_BITS = {"USPS_ALLOC_THRUST_SHIFTED": 2, "USPS_ALLOC_ROLL_PITCH_REDUCED": 4, "USPS_ALLOC_YAW_REDUCED": 1}


def test_integrator_rate_against_reference_rule():
    rng = np.random.default_rng(3)
    for _ in range(400):
        dchibar = rng.uniform(-1.0, 1.0, 3)
        bits = int(rng.integers(0, 4))
        saturated = int(rng.integers(0, 8))
        status, rate = L.integrator_rate(dchibar, float(bits), saturated)
        assert status == OK
        # the rotors' reduced roll/pitch holds x, y as the cone does; a shifted collective holds z
        want = R.held_rate(dchibar, bits | (2 if saturated & ROTOR_BITS["USPS_ALLOC_ROLL_PITCH_REDUCED"] else 0),
                           bool(saturated & ROTOR_BITS["USPS_ALLOC_THRUST_SHIFTED"]))
        assert np.array_equal(rate, want)
    assert L.integrator_rate([0.1, 0.2, 0.3], 0.0)[1].tolist() == [0.1, 0.2, 0.3]
    for limited, status in ((4.0, "USPS_E_CONFIG"), (0.5, "USPS_E_CONFIG"), (-1.0, "USPS_E_CONFIG"),
                            (float("nan"), "USPS_E_NONFINITE")):
        assert L.integrator_rate([0.0, 0.0, 0.0], limited)[0] == spec.STATUS_CODE[status]


def test_pid_stops_integrating_while_the_thrust_is_cut():
    """(31) from 3 m below the target with thrust_max just above hover: while the thrust is clipped χ̄_z holds
    (it would wind up and overshoot), and the run is the reference's, which applies the rule independently."""
    res = sim.simulate("fig3a", "pid", init={"qz": -3.0}, duration=6.0, dt=0.01, sample_dt=0.01, thrust_max=12.5)
    assert res.ok
    F = res.aux[:, spec.log_columns().index("F")]
    chibar_z = res.x[:, res.config.state_names.index("chibar_z")]
    cut = np.flatnonzero((F[:-1] >= 12.5) & (F[1:] >= 12.5))  # every RK4 stage of these steps clipped
    assert len(cut) > 20
    assert np.all(np.diff(chibar_z)[cut] == 0.0)
    ref = R.simulate(res.config, res.x[0], 0.01, len(res.t) - 1)
    assert np.abs(ref - res.x).max() <= 1e-9


def test_controller_object_flies_the_limits():
    ctl = usps.Controller("fig2a", "pd", thrust_min=4.0, tilt_max=0.45)
    x = np.zeros(spec.N_PAYLOAD_STATE)
    x[:3] = np.array(spec.FIG2_TARGET) + (0.0, 0.0, 7.0)
    F, _ = ctl.step(0.0, x)
    assert F == 4.0 and ctl.outputs["limited"][0] == 1
