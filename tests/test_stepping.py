"""A run stepped by its caller (usps_sim_start, usps_sim_advance) is usps_sim_run, step for step and bit for bit."""


import numpy as np
import pytest

from tests.test_flight import everything, setup
from usps import spec
from usps.core import bindings

S = spec.STATUS_CODE


@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("loop", ["ideal", "flight-like"])
def test_stepping_is_the_run(precision, loop):
    L = bindings.lib(precision)
    cfg, x0, sc = setup()
    if loop == "flight-like":
        cfg = everything(cfg)
    dt, n, every = 0.002, 600, 7
    status, stop, x_log, aux_log = L.run(cfg, x0, dt, n, every)
    assert status == S["USPS_OK"]
    status, run = L.sim_start(cfg, x0, dt)
    assert status == S["USPS_OK"]
    rows, t = [], 0.0
    for _ in range(n // every):
        status, x, aux, t = L.sim_advance(run, every)
        assert status == S["USPS_OK"]
        rows.append((x, aux))
    assert t == pytest.approx((n // every) * every * dt)
    np.testing.assert_array_equal(np.array([r[0] for r in rows]), x_log[1:])
    np.testing.assert_array_equal(np.array([r[1] for r in rows]), aux_log[1:])


def test_a_copied_run_goes_on_from_where_it_was():
    L = bindings.lib()
    cfg, x0, sc = setup()
    cfg = everything(cfg)
    status, run = L.sim_start(cfg, x0, 0.002)
    L.sim_advance(run, 100)
    copy = L.ffi.new("usps_sim_state*")
    L.ffi.memmove(copy, run[0], L.ffi.sizeof("usps_sim_state"))
    a = L.sim_advance(run, 50)
    b = L.sim_advance((copy, run[1], run[2]), 50)
    assert a[0] == b[0] == S["USPS_OK"]
    np.testing.assert_array_equal(a[1], b[1])


def test_a_run_that_ends_stays_ended_and_a_zeroed_state_is_refused():
    L = bindings.lib()
    cfg, x0, sc = setup()
    # 5 m above its target and climbing: the run leaves the model's domain within a second
    x0 = np.array(x0)
    x0[spec.PAYLOAD_STATE.index("qz")] = cfg.trajectory.center[2] + 5.0
    x0[spec.PAYLOAD_STATE.index("vqz")] = 0.6
    status, run = L.sim_start(cfg, x0, 0.002)
    assert status == S["USPS_OK"]
    first = L.sim_advance(run, 500)
    assert first[0] != S["USPS_OK"] and 0 < first[3] < 1.0
    status, stop, _, _ = L.run(cfg, x0, 0.002, 500)
    assert status == first[0] and stop * 0.002 == pytest.approx(first[3])  # where usps_sim_run stops
    again = L.sim_advance(run, 1)
    assert again[0] == first[0] and again[3] == first[3]  # it stays where it ended
    np.testing.assert_array_equal(again[1], first[1])
    zero = (L.ffi.new("usps_sim_state*"), None, len(x0))
    assert L.sim_advance(zero, 1)[0] == S["USPS_E_CONFIG"]
    # a start that fails leaves the run it was given as it was (here the ended run above)
    before = bytes(L.ffi.buffer(run[0]))
    x0b = L.ffi.from_buffer("usps_real[]", np.ascontiguousarray(x0, dtype=L.dtype))
    assert L.lib.usps_sim_start(run[0], run[1], x0b, -1.0) == S["USPS_E_CONFIG"]
    assert bytes(L.ffi.buffer(run[0])) == before
