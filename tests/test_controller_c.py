"""The generated controller and simulator core, exercised through the bindings."""

import math

import numpy as np
import pytest

from usps import spec
from usps.core import bindings
from usps.settings import config
from usps.settings.config import Gains, Params, SimConfig, Trajectory

LOG = spec.log_slices()

L = bindings.lib()
P = Params()
TARGET = (0.5, 1.0, 2.5)
S = {name: code for code, (name, _) in enumerate(spec.STATUS)}


def payload_config(name, saturation="tanh", **kw):
    return SimConfig(params=P, gains=Gains.for_controller("payload", name, saturation=saturation),
                     trajectory=Trajectory(center=TARGET), **kw)


def uav_config(name, saturation="tanh", d=(0, 0, 0)):
    traj = Trajectory(center=(0, 0, 1), amplitude=(0.5, 0.5, 0), omega=(0.05 * math.pi,) * 3, velocity=(0, 0, 0.1))
    return SimConfig(params=Params(m_p=0.0), gains=Gains.for_controller("uav", name, saturation=saturation),
                     trajectory=traj, disturbance=d)


def fig2a_state(cfg):
    return config.initial_state(cfg, qx=-0.5, qz=1.5, g1=math.radians(5), g2=math.radians(-5))


def fig3_state(cfg):
    return config.initial_state(cfg, qz=1.0, theta=math.radians(10))


PAYLOAD_CASES = [(n, s) for n, eq in spec.PAYLOAD_CONTROLLERS.items() for s in spec.saturations_of(eq)]
UAV_CASES = [(n, s) for n, eq in spec.UAV_CONTROLLERS.items() for s in spec.saturations_of(eq)]


def test_gravity_compensated_hover_is_an_exact_equilibrium():
    for name, sat in PAYLOAD_CASES:
        cfg = payload_config(name, sat)
        x0 = config.initial_state(cfg, qx=TARGET[0], qy=TARGET[1], qz=TARGET[2])
        status, xdot, log = L.derivative(cfg, 0.0, x0)
        assert status == 0 and np.all(xdot == 0.0), (name, sat, xdot)
        assert log[0:3].tolist() == [0.0, 0.0, (P.m_q + P.m_p) * P.g]
        status, stop, X, _ = L.run(cfg, x0, 0.01, 500, 100)
        assert status == 0 and np.all(X == x0)


@pytest.mark.parametrize("name,sat", PAYLOAD_CASES)
def test_payload_controllers_reach_the_target(name, sat):
    cfg = payload_config(name, sat)
    status, stop, X, A = L.run(cfg, fig2a_state(cfg), 0.005, 12000, 200)  # 60 s
    assert status == 0 and stop == 12000
    assert np.abs(X[-1, 0:3] - TARGET).max() < 2e-3, X[-1, 0:3]
    assert np.abs(X[-1, 3:5]).max() < 2e-3  # swing suppressed
    assert np.abs(X[-1, 5:10]).max() < 2e-3
    assert A[:, layout_index("tension")].min() > 0


def layout_index(name):
    return LOG[name].start


@pytest.mark.parametrize("name,sat", UAV_CASES)
def test_uav_controllers_track_the_reference(name, sat):
    cfg = uav_config(name, sat)
    status, stop, X, A = L.run(cfg, fig3_state(cfg), 0.005, 12000, 100)  # 60 s
    assert status == 0
    qd = A[:, layout_index("qd"):layout_index("qd") + 3]
    err = np.linalg.norm(X[:, 0:3] - qd, axis=1)
    assert err[0] > 0.4 and err[-10:].max() < 0.01, err[-10:]


def test_pid_removes_the_steady_error_that_pd_keeps_under_disturbance():
    d = (0.1, 0.1, 0.1)
    errs = {}
    for name in ("pd", "pid"):
        cfg = uav_config(name, d=d)
        status, _, X, A = L.run(cfg, fig3_state(cfg), 0.005, 16000, 100)  # 80 s
        assert status == 0
        qd = A[:, layout_index("qd"):layout_index("qd") + 3]
        errs[name] = np.linalg.norm(X[-100:, 0:3] - qd[-100:], axis=1).mean()
    # PD: error ≈ m_q d / kc1 per axis (hand estimate 0.056 m on each of three axes ≈ 0.097 m)
    assert errs["pd"] > 0.05 and errs["pid"] < 0.1 * errs["pd"], errs


@pytest.mark.parametrize("sat", spec.SATURATIONS)
def test_nested_saturation_force_never_exceeds_its_bound(sat):
    cfg = payload_config("nested-sat", sat)
    bound = np.array(cfg.gains.kc1) * cfg.gains.sat_level
    far = config.initial_state(cfg, qx=-20, qy=15, qz=-10, vqx=5, g1=0.5)
    for x0 in (fig2a_state(cfg), far):
        status, _, X, A = L.run(cfg, x0, 0.005, 4000, 1)
        assert status == 0
        deviation = A[:, 0:3] - np.array([0, 0, (P.m_q + P.m_p) * P.g])
        assert np.all(np.abs(deviation) <= bound * (1 + 1e-12))
    assert np.abs(deviation).max() > 0.99 * bound.min()  # far from the target the bound is approached


def test_command_derivatives_match_finite_differences_of_the_trajectory():
    """Θ̇_c and Θ̈_c logged by the simulator against central differences of Θ_c along the run itself."""
    for cfg, x0 in ((payload_config("nested-sat2"), None), (uav_config("pid"), None)):
        x0 = fig2a_state(cfg) if cfg.gains.has_payload else fig3_state(cfg)
        dt = 1e-4
        status, _, X, A = L.run(cfg, x0, dt, 20000, 1)
        assert status == 0
        th = A[:, layout_index("theta_c"):layout_index("theta_c") + 3]
        dth = A[:, layout_index("dtheta_c"):layout_index("dtheta_c") + 3]
        ddth = A[:, layout_index("ddtheta_c"):layout_index("ddtheta_c") + 3]
        fd1 = (th[2:] - th[:-2]) / (2 * dt)
        fd2 = (th[2:] - 2 * th[1:-1] + th[:-2]) / dt**2
        scale1, scale2 = np.abs(dth).max(), np.abs(ddth).max()
        assert scale1 > 1e-2 and scale2 > 1e-2
        assert np.abs(fd1 - dth[1:-1]).max() < 1e-5 * scale1
        assert np.abs(fd2 - ddth[1:-1]).max() < 1e-3 * scale2


def test_batch_equals_serial_runs():
    cfg = payload_config("nested-sat")
    rng = np.random.default_rng(1)
    x0 = np.array([config.initial_state(cfg, qx=rng.uniform(-1, 1), qy=rng.uniform(-1, 1), qz=rng.uniform(1, 2),
                                        g1=rng.uniform(-0.2, 0.2), g2=rng.uniform(-0.2, 0.2)) for _ in range(6)])
    out = L.batch([cfg], x0, 0.005, 2000)
    for i in range(len(x0)):
        status, stop, X, A = L.run(cfg, x0[i], 0.005, 2000, 2000)
        assert out["status"][i] == status == 0 and out["stop_step"][i] == stop
        assert np.array_equal(out["x_final"][i], X[-1])


# --- status codes on every kind of bad input ----------------------------------------------

def call_control(params=P, gains=None, x=None, qd=None):
    gains = gains or Gains.for_controller("payload", "pd")
    x = np.zeros(16) if x is None else x
    qd = np.zeros((5, 3)) if qd is None else qd
    return L.control(params, gains, x, qd)[0]


def raw_params(**kw):
    p = L.params(P)
    for k, v in kw.items():
        if k == "J0":
            p.J[0] = v
        else:
            setattr(p, k, v)
    return p


def control_with(p=None, k=None, x=None, r=None, kind="payload", out=None):
    ffi = L.ffi
    gains = Gains.for_controller("payload", "pd") if kind == "payload" else Gains.for_controller("uav", "pd")
    p = p if p is not None else L.params(P if kind == "payload" else Params(m_p=0))
    k = k if k is not None else L.gains(gains)
    r = r if r is not None else L.reference(np.zeros((5, 3)))
    x = np.zeros(16 if kind == "payload" else 12) if x is None else np.asarray(x, float)
    out = ffi.new("usps_control*") if out is None else out
    xb = ffi.from_buffer("usps_real[]", x)
    if kind == "payload":
        return L.lib.usps_control_payload(p, k, r, xb, ffi.NULL, out)
    return L.lib.usps_control_uav(p, k, r, xb, ffi.new("usps_real[3]"), ffi.NULL, out)


def bad_gains(**kw):
    k = L.gains(Gains.for_controller("payload", "pd"))
    for name, v in kw.items():
        if name in spec.GAIN_VECTORS:
            getattr(k, name)[1] = v
        else:
            setattr(k, name, v)
    return k


def state(**kw):
    x = np.zeros(16)
    for n, v in kw.items():
        x[spec.PAYLOAD_STATE.index(n)] = v
    return x


BAD_INPUTS = {
    "m_q zero": (dict(p=raw_params(m_q=0.0)), "USPS_E_PARAM"),
    "m_p zero with payload": (dict(p=raw_params(m_p=0.0)), "USPS_E_PARAM"),
    "m_p negative": (dict(p=raw_params(m_p=-0.1)), "USPS_E_PARAM"),
    "l negative": (dict(p=raw_params(l=-1.0)), "USPS_E_PARAM"),
    "g zero": (dict(p=raw_params(g=0.0)), "USPS_E_PARAM"),
    "J not positive": (dict(p=raw_params(J0=0.0)), "USPS_E_PARAM"),
    "l NaN": (dict(p=raw_params(l=math.nan)), "USPS_E_NONFINITE"),
    "gain not positive": (dict(k=bad_gains(kc2=0.0)), "USPS_E_GAIN"),
    "gain NaN": (dict(k=bad_gains(ktau1=math.nan)), "USPS_E_NONFINITE"),
    "alpha zero": (dict(k=bad_gains(alpha=0.0)), "USPS_E_GAIN"),
    "alpha above one": (dict(k=bad_gains(alpha=1.5)), "USPS_E_GAIN"),
    "sat_level zero": (dict(k=bad_gains(sat_level=0.0)), "USPS_E_GAIN"),
    "unknown controller": (dict(k=bad_gains(controller=22)), "USPS_E_CONFIG"),
    "unknown saturation": (dict(k=bad_gains(saturation=7)), "USPS_E_CONFIG"),
    "UAV controller on payload plant": (dict(k=L.gains(Gains.for_controller("uav", "pd"))), "USPS_E_CONFIG"),
    "state NaN": (dict(x=state(vqx=math.nan)), "USPS_E_NONFINITE"),
    "state Inf": (dict(x=state(wz=math.inf)), "USPS_E_NONFINITE"),
    "swing at pi/2": (dict(x=state(g1=math.pi / 2)), "USPS_E_SWING"),
    "swing beyond pi/2": (dict(x=state(g2=-2.0)), "USPS_E_SWING"),
    "pitch at pi/2": (dict(x=state(theta=math.pi / 2)), "USPS_E_PITCH"),
    "commanded force pointing down": (dict(x=state(qz=20.0)), "USPS_E_THRUST_DIR"),
    "reference NaN": (dict(r=L.reference(np.full((5, 3), math.nan))), "USPS_E_NONFINITE"),
    # every input finite, the outputs not: F = |F_c| overflows (the kernel reports it, nothing reads them back)
    "outputs overflow": (dict(r=L.reference(np.array([[1e300, 0, 0]] + [[0, 0, 0]] * 4))), "USPS_E_NONFINITE"),
    "UAV outputs overflow": (dict(r=L.reference(np.array([[1e300, 0, 0]] + [[0, 0, 0]] * 4)), kind="uav"),
                             "USPS_E_NONFINITE"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_status_code_on_bad_input(case):
    kwargs, expected = BAD_INPUTS[case]
    assert control_with(**kwargs) == S[expected]


def test_good_input_is_ok_and_null_is_refused():
    assert control_with() == S["USPS_OK"]
    assert control_with(kind="uav") == S["USPS_OK"]
    ffi = L.ffi
    out = ffi.new("usps_control*")
    assert L.lib.usps_control_payload(ffi.NULL, L.gains(Gains()), L.reference(np.zeros((5, 3))),
                                      ffi.new("usps_real[16]"), ffi.NULL, out) == S["USPS_E_NULL"]


def test_run_stops_with_status_and_keeps_samples():
    """Aggressive lateral gains: full thrust along the still-level body axis throws the UAV upwards until
    (18) commands F_cz <= 0. The run stops with that status; the samples before it stay valid."""
    cfg = payload_config("pd")
    cfg = SimConfig(params=P, gains=cfg.gains.replace(kc1=(20.0, 20.0, 2.0), kc2=(1.0, 1.0, 4.0)),
                    trajectory=Trajectory(center=(3.0, 0.0, 2.5)))
    x0 = config.initial_state(cfg, qz=2.5)
    status, stop, X, A = L.run(cfg, x0, 0.001, 20000, 1)
    assert status == S["USPS_E_THRUST_DIR"] and 0 < stop < 20000
    assert len(X) == stop + 1 and np.all(np.isfinite(X)) and np.all(np.isfinite(A))


def test_single_precision_outputs_that_overflow_are_refused():
    qd = np.zeros((5, 3))
    qd[0, 0] = 1e30  # finite in float; (1e30 k)^2 in |F_c| is not
    assert bindings.lib("single").control(P, Gains(), np.zeros(16), qd)[0] == S["USPS_E_NONFINITE"]
    assert bindings.lib("single").control(P, Gains(), np.zeros(16), qd / 1e29)[0] == S["USPS_OK"]


def test_single_precision_build_runs_the_same_closed_loop():
    single = bindings.lib("single")
    cfg = payload_config("nested-sat")
    x0 = fig2a_state(cfg)
    _, _, Xd, _ = L.run(cfg, x0, 0.005, 6000, 200)
    status, _, Xs, _ = single.run(cfg, x0, 0.005, 6000, 200)
    assert status == 0
    assert np.abs(Xs[:, 0:3] - Xd[:, 0:3]).max() < 1e-3


def test_thrust_and_torque_limits_are_applied():
    base = payload_config("pd")
    cfg = SimConfig(params=P, gains=base.gains, trajectory=base.trajectory, thrust_max=14.0,
                    torque_max=(0.002, 0.002, 0.001))
    status, _, X, A = L.run(cfg, fig2a_state(cfg), 0.005, 2000, 1)
    assert status == 0
    F = A[:, layout_index("F")]
    tau = A[:, layout_index("tau"):layout_index("tau") + 3]
    assert F.max() == pytest.approx(14.0) and F.max() <= 14.0
    assert np.all(np.abs(tau) <= np.array([0.002, 0.002, 0.001]))
    assert np.abs(tau[:, 0]).max() == pytest.approx(0.002)  # the limit is reached, so it was exercised
    _, _, X_free, _ = L.run(base, fig2a_state(base), 0.005, 2000, 1)
    assert np.abs(X_free[-1] - X[-1]).max() > 1e-3
