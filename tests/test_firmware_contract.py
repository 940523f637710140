"""What a flight-controller integrator relies on: the heading the short way round, an untouched output on
every error, the two loops as separate entry points whose composition is the one-call step bit for bit,
the PID integrator step, and builds that refuse -ffast-math."""

import math
import subprocess

import numpy as np
import pytest

from tests.cbuild import GENERATED, STRICT
from tests.test_controller_c import BAD_INPUTS, S, control_with
from usps import spec
from usps.core import bindings
from usps.settings.config import Gains, Params
from usps.sim import reference as R

L = bindings.lib()
VARIANTS = [(c, s) for c in spec.CONTROLLERS for s in c.saturations]


def setup(c, s):
    return (Params() if c.has_payload else Params(m_p=0)), Gains.for_controller(c.family, c.name, saturation=s)


def hover_state(c, psi):
    n = spec.N_PAYLOAD_STATE if c.has_payload else spec.N_UAV_STATE
    x = np.zeros(n)
    x[(spec.PAYLOAD_STATE if c.has_payload else spec.UAV_STATE).index("psi")] = psi
    return x


def yaw_torque(c, s, psi, psi_c, lib=L):
    P, K = setup(c, s)
    status, out = lib.control(P, K, hover_state(c, psi), np.zeros((5, 3)), psi=(psi_c, 0.0, 0.0))
    assert status == 0
    return out["tau"][2], out


@pytest.mark.parametrize("c,s", VARIANTS, ids=[f"{c.equation}-{s}" for c, s in VARIANTS])
@pytest.mark.parametrize("psi,psi_c", [(3.10, -3.10), (-3.10, 3.10)], ids=["ccw-across-pi", "cw-across-pi"])
def test_heading_error_is_wrapped_at_the_crossing(c, s, psi, psi_c):
    """ψ = 3.10, ψ_c = −3.10 is the same as ψ = 3.10 − 2π: 0.083 rad apart, not 6.2 rad; the torque must be
    the one of the short way round (and the same in the NumPy reference)."""
    wrapped, _ = yaw_torque(c, s, psi, psi_c)
    short_way, _ = yaw_torque(c, s, psi - math.copysign(2 * math.pi, psi), psi_c)
    assert wrapped == pytest.approx(short_way, rel=1e-9, abs=1e-12)
    # the short way: towards psi_c through ±π, i.e. the sign of (psi_c − psi) wrapped
    assert np.sign(wrapped) == np.sign(math.remainder(psi_c - psi, 2 * math.pi))
    P, K = setup(c, s)
    ref = R.control(P, K, hover_state(c, psi), np.zeros((5, 3)), psi=(psi_c, 0.0, 0.0))
    assert ref.tau[2] == pytest.approx(wrapped, rel=1e-9, abs=1e-12)


def test_heading_error_is_continuous_away_from_the_crossing():
    c, s = VARIANTS[0]
    for psi, psi_c in ((0.3, -0.2), (3.0, -0.1), (-3.1, 0.0)):
        a, _ = yaw_torque(c, s, psi, psi_c)
        b, _ = yaw_torque(c, s, psi + 1e-3, psi_c + 1e-3)
        assert abs(a - b) < 1e-6 and a != 0.0


SENTINEL = 12345.678


def sentinel_out():
    out = L.ffi.new("usps_control*")
    for name, n in L._control_fields():
        if n > 1:
            getattr(out, name)[0:n] = [SENTINEL] * n
        else:
            setattr(out, name, SENTINEL)
    return out


def untouched(out):
    return all(all(v == SENTINEL for v in (L.ffi.unpack(getattr(out, name), n) if n > 1 else [getattr(out, name)]))
               for name, n in L._control_fields())


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_output_is_untouched_on_every_error_status(case):
    kwargs, expected = BAD_INPUTS[case]
    out = sentinel_out()
    assert control_with(**kwargs, out=out) == S[expected]
    assert untouched(out), case


def test_output_untouched_on_null_input_and_written_on_ok():
    ffi, out = L.ffi, sentinel_out()
    assert L.lib.usps_control_payload(L.params(Params()), L.gains(Gains()), L.reference(np.zeros((5, 3))),
                                      ffi.NULL, ffi.NULL, out) == S["USPS_E_NULL"]
    assert untouched(out)
    assert control_with(out=out) == S["USPS_OK"] and not untouched(out)


def test_pd_18_refuses_beyond_6_5_m_above_its_target_while_the_saturated_ones_still_command():
    """(18) F_cz = m_t g − k_c1 e_z − k_c2 v_z ≤ 0 once e_z ≥ m_t g / k_c1 = 6.48 m (paper gains)."""
    P = Params()
    limit = (P.m_q + P.m_p) * P.g / 2.0
    for depth, want in ((limit - 0.05, "USPS_OK"), (limit + 0.05, "USPS_E_THRUST_DIR")):
        x = np.zeros(16)
        x[spec.PAYLOAD_STATE.index("qz")] = depth
        assert L.control(P, Gains(), x, np.zeros((5, 3)))[0] == S[want]
    x = np.zeros(16)
    x[spec.PAYLOAD_STATE.index("qz")] = 50.0
    for name in ("sat-pd", "nested-sat", "nested-sat2"):
        assert L.control(P, Gains.for_controller("payload", name), x, np.zeros((5, 3)))[0] == S["USPS_OK"]


@pytest.mark.parametrize("c,s", VARIANTS, ids=[f"{c.equation}-{s}" for c, s in VARIANTS])
def test_one_call_step_is_the_composition_of_the_two_loops_bit_for_bit(c, s):
    ffi, lib = L.ffi, L.lib
    P, K = setup(c, s)
    rng = np.random.default_rng(c.equation)
    n = spec.N_PAYLOAD_STATE if c.has_payload else spec.N_UAV_STATE
    names = spec.PAYLOAD_STATE if c.has_payload else spec.UAV_STATE
    for _ in range(20):
        x = rng.uniform(-0.6, 0.6, n)
        qd, psi, chibar, d = rng.uniform(-.6, .6, (5, 3)), rng.uniform(-.6, .6, 3), rng.uniform(-1, 1, 3), \
            rng.uniform(-.3, .3, 3)
        status, whole = L.control(P, K, x, qd, psi=psi, chibar=chibar, d=d)
        assert status == 0
        p, k, r = L.params(P), L.gains(K), L.reference(qd, psi)
        cmd, tq = ffi.new("usps_command*"), ffi.new("usps_torque*")
        xb, db, cb = (ffi.from_buffer("usps_real[]", np.ascontiguousarray(a)) for a in (x, d, chibar))
        st = lib.usps_command_payload(p, k, r, xb, db, cmd) if c.has_payload else \
            lib.usps_command_uav(p, k, r, xb, cb, db, cmd)
        assert st == 0
        i, j = names.index("phi"), names.index("wx")
        Theta = ffi.from_buffer("usps_real[]", np.ascontiguousarray(x[i:i + 3]))
        omega = ffi.from_buffer("usps_real[]", np.ascontiguousarray(x[j:j + 3]))
        assert lib.usps_attitude(p, k, Theta, omega, cmd, tq) == 0
        for name in ("Fc", "theta_c", "dtheta_c", "ddtheta_c", "dchibar"):
            assert np.array_equal(ffi.unpack(getattr(cmd, name), 3), whole[name]), name
        assert cmd.F == whole["F"][0]
        for name in ("tau_hat", "tau"):
            assert np.array_equal(ffi.unpack(getattr(tq, name), 3), whole[name]), name


def test_split_loops_through_the_bindings_equal_the_one_call_step():
    c, s = VARIANTS[3]
    P, K = setup(c, s)
    x = np.random.default_rng(1).uniform(-0.5, 0.5, spec.N_PAYLOAD_STATE)
    qd = np.zeros((5, 3))
    status, whole = L.control(P, K, x, qd)
    st1, cmd = L.command(P, K, x, qd)
    blocks = spec.PAYLOAD
    st2, tq = L.attitude(P, K, x[blocks["Theta"]], x[blocks["omega"]], cmd)
    assert status == st1 == st2 == 0
    for name, value in {**cmd, **tq}.items():
        assert np.array_equal(value, whole[name]), name


def test_integrator_step_through_the_bindings():
    status, chibar = L.integrator_step([0, 0, 0], [1.0, -50.0, 2.0], 0.1, limit=[1, 1, 1])
    assert status == 0 and chibar.tolist() == pytest.approx([0.1, -1.0, 0.2])


def test_attitude_loop_alone_checks_its_inputs():
    ffi, lib = L.ffi, L.lib
    p, k = L.params(Params()), L.gains(Gains())
    cmd, tq = ffi.new("usps_command*"), ffi.new("usps_torque*")
    ok = ffi.new("usps_real[3]", [0.1, 0.2, 0.3])
    assert lib.usps_attitude(p, k, ok, ok, cmd, tq) == S["USPS_OK"]
    assert lib.usps_attitude(p, k, ffi.new("usps_real[3]", [0, 1.5, 0]), ok, cmd, tq) == S["USPS_E_PITCH"]
    assert lib.usps_attitude(p, k, ffi.new("usps_real[3]", [0, math.nan, 0]), ok, cmd, tq) == S["USPS_E_NONFINITE"]
    # finite inputs whose torque overflows (the omega x J omega and W-dot terms): refused, the output untouched
    tq.tau[0] = SENTINEL
    assert lib.usps_attitude(p, k, ok, ffi.new("usps_real[3]", [1e200] * 3), cmd, tq) == S["USPS_E_NONFINITE"]
    assert tq.tau[0] == SENTINEL
    cmd.ddtheta_c[1] = math.inf
    assert lib.usps_attitude(p, k, ok, ok, cmd, tq) == S["USPS_E_NONFINITE"]
    assert lib.usps_attitude(p, k, ok, ok, ffi.NULL, tq) == S["USPS_E_NULL"]


def test_integrator_step_clamps_resets_and_refuses_bad_input():
    ffi, lib = L.ffi, L.lib
    chibar = ffi.new("usps_real[3]", [0.0, 0.5, -0.5])
    rate = ffi.new("usps_real[3]", [1.0, 10.0, -10.0])
    limit = ffi.new("usps_real[3]", [10.0, 1.0, 0.8])
    assert lib.usps_integrator_step(chibar, rate, 0.1, limit) == S["USPS_OK"]
    assert list(chibar) == pytest.approx([0.1, 1.0, -0.8])  # y and z held at their anti-windup limits
    assert lib.usps_integrator_step(chibar, rate, 0.1, ffi.NULL) == S["USPS_OK"]
    assert list(chibar) == pytest.approx([0.2, 2.0, -1.8])  # no limit
    before = list(chibar)
    for dt, lim, want in ((0.0, ffi.NULL, "USPS_E_CONFIG"), (math.nan, ffi.NULL, "USPS_E_CONFIG"),
                          (0.1, ffi.new("usps_real[3]", [1, 0, 1]), "USPS_E_GAIN")):
        assert lib.usps_integrator_step(chibar, rate, dt, lim) == S[want]
    rate[0] = math.nan
    assert lib.usps_integrator_step(chibar, rate, 0.1, ffi.NULL) == S["USPS_E_NONFINITE"]
    assert list(chibar) == before  # untouched on error
    lib.usps_integrator_reset(chibar)
    assert list(chibar) == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("flag", ["-ffast-math", "-ffinite-math-only"])
def test_builds_refuse_fast_math(tmp_path, flag):
    r = subprocess.run(["gcc", *STRICT, flag, f"-I{GENERATED}", "-c", str(GENERATED / "usps_controller.c"), "-o",
                        str(tmp_path / "c.o")], capture_output=True, text=True)
    assert r.returncode != 0 and "do not build with -ffast-math" in r.stderr
    r = subprocess.run(["gcc", *STRICT, f"-I{GENERATED}", "-c", str(GENERATED / "usps_controller.c"), "-o",
                        str(tmp_path / "c.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


NAN_PROGRAM = r"""
#include <math.h>
#include <stdio.h>
#include "usps_actuators.h"
#include "usps_controller.h"
#include "usps_paper_config.h"

int main(void) {
  usps_sim_config c;
  usps_control out;
  usps_command cmd;
  usps_torque tq;
  usps_reference r = {{0}};
  usps_real x[USPS_N_PAYLOAD_STATE] = {0}, chibar[3] = {0}, rate[3] = {1, 1, 1}, tau[3] = {0, 0, 0};
  usps_real theta[3] = {0, 0, 0};
  const usps_quad quad = {USPS_R(0.2), USPS_R(0.01), USPS_R(10.)};
  usps_rotors rotors;
  const usps_real bad[2] = {(usps_real)NAN, (usps_real)INFINITY};
  int i, b, passed = 0, ok;
  usps_paper_config(&c, 18);
  ok = usps_control_payload(&c.params, &c.gains, &r, x, NULL, &out) == USPS_OK &&
       usps_command_payload(&c.params, &c.gains, &r, x, NULL, &cmd) == USPS_OK;
  for (b = 0; b < 2; ++b) {
    for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) {
      x[i] = bad[b];
      passed += usps_control_payload(&c.params, &c.gains, &r, x, NULL, &out) != USPS_OK;
      x[i] = 0;
    }
    theta[1] = bad[b];
    passed += usps_attitude(&c.params, &c.gains, theta, x, &cmd, &tq) != USPS_OK;
    theta[1] = 0;
    passed += usps_integrator_step(chibar, rate, bad[b], NULL) != USPS_OK;
    passed += usps_allocate(&quad, bad[b], tau, &rotors) != USPS_OK;
  }
  printf("%d %d %d\n", ok, passed, 2 * (USPS_N_PAYLOAD_STATE + 3));
  return 0;
}
"""


@pytest.mark.toolchain
@pytest.mark.parametrize("precision", [[], ["-DUSPS_SINGLE_PRECISION"]], ids=["double", "single"])
def test_clang_no_honor_nans_still_refuses_nan_and_inf(tmp_path, precision):
    # clang's -fno-honor-nans folds isfinite(NaN) to true and defines no macro to refuse it by: the guards
    # read the bits instead
    src, exe = tmp_path / "nan.c", tmp_path / "nan"
    src.write_text(NAN_PROGRAM)
    build = subprocess.run(["clang", "-std=c99", "-O2", "-fno-honor-nans", *precision, f"-I{GENERATED}", str(src),
                            *map(str, sorted(GENERATED.glob("*.c"))), "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    ok, refused, cases = map(int, subprocess.run([str(exe)], capture_output=True, text=True,
                                                 check=True).stdout.split())
    assert ok == 1 and refused == cases, f"{cases - refused} of {cases} non-finite inputs returned USPS_OK"


@pytest.mark.parametrize("precision", ["double", "single"])
def test_the_init_once_form_is_the_checked_step_bit_for_bit(precision):
    lib = bindings.lib(precision)
    ffi, C = lib.ffi, lib.lib
    rng = np.random.default_rng(3)
    for c, s in VARIANTS:
        P, K = setup(c, s)
        p, k = lib.params(P), lib.gains(K)
        prepared = ffi.new("usps_prepared*")
        assert C.usps_prepare(prepared, p, k) == S["USPS_OK"]
        n = spec.N_PAYLOAD_STATE if c.has_payload else spec.N_UAV_STATE
        for _ in range(20):
            x = rng.uniform(-0.4, 0.4, n).astype(lib.dtype)
            chibar, d = rng.uniform(-0.5, 0.5, 3).astype(lib.dtype), rng.uniform(-0.2, 0.2, 3).astype(lib.dtype)
            r = lib.reference(rng.uniform(-1, 1, (5, 3)), rng.uniform(-1, 1, 3))
            whole, once = ffi.new("usps_control*"), ffi.new("usps_control*")
            buf = ffi.from_buffer
            if c.has_payload:
                s1 = C.usps_control_payload(p, k, r, buf("usps_real[]", x), buf("usps_real[]", d), whole)
                s2 = C.usps_prepared_payload(prepared, r, buf("usps_real[]", x), buf("usps_real[]", d), once)
            else:
                s1 = C.usps_control_uav(p, k, r, buf("usps_real[]", x), buf("usps_real[]", chibar),
                                        buf("usps_real[]", d), whole)
                s2 = C.usps_prepared_uav(prepared, r, buf("usps_real[]", x), buf("usps_real[]", chibar),
                                         buf("usps_real[]", d), once)
            assert s1 == s2
            assert bytes(ffi.buffer(whole)) == bytes(ffi.buffer(once)), (c.equation, s)


def test_the_init_once_form_refuses_what_the_step_refuses():
    ffi, C = L.ffi, L.lib
    c, s = VARIANTS[0]
    P, K = setup(c, s)
    prepared = ffi.new("usps_prepared*")
    x = ffi.new("usps_real[]", spec.N_PAYLOAD_STATE)
    r = L.reference(np.zeros((5, 3)), np.zeros(3))
    out = ffi.new("usps_control*")
    # never prepared (zeroed): refused, out untouched
    assert C.usps_prepared_payload(prepared, r, x, ffi.NULL, out) == S["USPS_E_CONFIG"]
    assert bytes(ffi.buffer(out)) == bytes(ffi.sizeof("usps_control"))
    bad = L.params(P)
    bad.m_q = -1.0
    assert C.usps_prepare(prepared, bad, L.gains(K)) == S["USPS_E_PARAM"]
    assert C.usps_prepared_payload(prepared, r, x, ffi.NULL, out) == S["USPS_E_CONFIG"]  # a refusal leaves it unready
    assert C.usps_prepare(prepared, L.params(P), L.gains(K)) == S["USPS_OK"]
    x[0] = math.nan
    assert C.usps_prepared_payload(prepared, r, x, ffi.NULL, out) == S["USPS_E_NONFINITE"]  # the state still checked
    assert C.usps_prepare(ffi.NULL, L.params(P), L.gains(K)) == S["USPS_E_NULL"]
