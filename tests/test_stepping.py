"""A run stepped by its caller (usps_sim_start, usps_sim_advance) is usps_sim_run, step for step and bit for bit."""

import dataclasses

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
    for k in range(1, n // every + 1):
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
    # a UAV 7 m above its target: (18) has no attitude for the command (USPS_E_THRUST_DIR) within the run
    x0 = np.array(x0)
    cfg = dataclasses.replace(cfg, stop_on_slack=False)
    x0[2] = 9.0
    status, run = L.sim_start(cfg, x0, 0.002)
    if status == S["USPS_OK"]:
        status = L.sim_advance(run, 10)[0]
    assert status == S["USPS_E_THRUST_DIR"]
    zero = (L.ffi.new("usps_sim_state*"), None, len(x0))
    assert L.sim_advance(zero, 1)[0] == S["USPS_E_CONFIG"]
