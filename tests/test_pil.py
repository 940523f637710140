"""Processor-in-the-loop: the flight controller on an emulated Cortex-M4F closes the loop with the host simulator
(usps.pil) and flies as the host's own single-precision run does."""

import re
import subprocess
import sys

import numpy as np
import pytest

pytestmark = [pytest.mark.toolchain, pytest.mark.slow]


def test_fig2a_flown_on_the_target_matches_the_host():
    from usps import pil

    r = pil.fly("fig2a", "pd", duration=2.0, rate=200.0, dt=0.001)
    assert r["ticks"] == 401  # t = 0, 5 ms, ..., 2 s
    q_host = r["x_host"][:, :3]
    assert np.abs(q_host[-1] - q_host[0]).max() > 0.1  # the UAV flew towards its target
    # the target's commands flew the plant: its fma arithmetic leaves marks in the state's last bits
    assert np.abs(r["x"] - r["x_host"]).max() > 0
    assert r["max_dq"] <= 1e-6, f"max |q - q_host| = {r['max_dq']:.3g} m"
    assert 500 < r["worst_tick"] <= 6000, r["worst_tick"]


def test_the_command_prints_its_fixed_last_line():
    out = subprocess.run([sys.executable, "-m", "usps.pil", "--duration", "0.5"], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"pil: 101 ticks, max \|q - q_host\| \S+ m, worst tick \d+ instructions", last), last


def test_a_dt_that_does_not_divide_the_period_is_refused_in_one_line():
    out = subprocess.run([sys.executable, "-m", "usps.pil", "--duration", "0.5", "--dt", "0.0013"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "dt" in out.stderr


def test_the_simulators_external_controller_hook():
    import dataclasses

    from usps import spec
    from usps.core import bindings
    from usps.core.bindings import CError
    from usps.settings import scenarios
    from usps.settings.flight import Loop

    L = bindings.lib()
    ffi = L.ffi
    sc = scenarios.load("fig2a")
    cfg = sc.config("pd")
    x0 = sc.initial_state(cfg)
    seen = []

    @ffi.callback("int(void*, usps_real, usps_real, const usps_real*, const usps_real*, usps_control*)")
    def step(ctx, t, h, x, chibar, out):
        seen.append((t, h))
        out.F = (cfg.params.m_q + cfg.params.m_p) * cfg.params.g  # hover thrust, no torque
        return spec.STATUS_CODE["USPS_E_NONFINITE"] if t > 0.0099 else 0

    @ffi.callback("int(void*, const usps_real*, usps_real)")
    def applied(ctx, x, F):
        return 0

    with pytest.raises(CError, match="USPS_E_CONFIG"):  # the continuous loop has no ticks to call it at
        L.run(cfg, x0, 0.001, 10, 1, external=(step, applied))
    status, stop, _, _ = L.run(dataclasses.replace(cfg, loop=Loop(200.0)), x0, 0.001, 100, 1,
                               external=(step, applied))
    assert seen[:3] == [(0.0, 0.005), (0.005, 0.005), (0.01, 0.005)]
    assert status == spec.STATUS_CODE["USPS_E_NONFINITE"] and stop == 9  # its status ends the run at its tick
