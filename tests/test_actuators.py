"""The quad-X actuator layer: allocation and its inverse against a matrix built here from the firmware guide's picture,
saturation priority checked for optimality with linear programs, and no NaN on any input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from usps import spec
from usps.core import bindings

L = bindings.lib()
ARM, K_YAW, TMAX = 0.2, 0.016, 4.0
Q = L.quad(ARM, K_YAW, TMAX)
OK = spec.STATUS_CODE["USPS_OK"]
YAW, SHIFT, RP = 1, 2, 4

# from the picture in usps_actuators.h: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW
# (x forward, y left); τ = r × T e_z, and a CCW rotor's drag turns the body CW
POS = np.array([[1, -1], [-1, 1], [1, 1], [-1, -1]]) * ARM / math.sqrt(2)
SPIN = np.array([1, 1, -1, -1])
B = np.vstack([np.ones(4), POS[:, 1], -POS[:, 0], -SPIN * K_YAW])


def test_rotor_table_matches_the_picture():
    assert [(r.x * ARM / math.sqrt(2), r.y * ARM / math.sqrt(2), r.spin) for r in spec.ROTORS] == \
        [(p[0], p[1], s) for p, s in zip(POS, SPIN)]


def test_unsaturated_allocation_is_the_exact_inverse():
    rng = np.random.default_rng(0)
    for _ in range(200):
        T = rng.uniform(0.5, 3.5, 4)
        w = B @ T
        status, out = L.allocate(Q, w[0], w[1:])
        assert status == OK and out["saturated"] == 0
        assert np.allclose(out["thrust"], np.linalg.solve(B, w), rtol=0, atol=1e-12)
        assert np.allclose(out["normalized"], out["thrust"] / TMAX, atol=1e-15)
        st2, F, tau = L.wrench_of(Q, out["thrust"])  # the inverse map, round trip
        assert st2 == OK and abs(F - w[0]) < 1e-12 and np.allclose(tau, w[1:], atol=1e-12)


def best_yaw_fraction(F, tau):
    """max α ∈ [0, 1] with B⁻¹(F, τx, τy, α τz) inside [0, TMAX]: a linear program, solved independently."""
    base, yaw = np.linalg.solve(B, [F, tau[0], tau[1], 0.0]), np.linalg.solve(B, [0, 0, 0, tau[2]])
    res = linprog(-1.0, A_ub=np.r_[yaw, -yaw].reshape(-1, 1), b_ub=np.r_[TMAX - base, base], bounds=[(0, 1)])
    return res.x[0]


def test_yaw_is_given_up_first_and_only_as_much_as_needed():
    F, tau = 8.0, np.array([0.05, -0.03, 0.4])  # far more yaw than four 4 N rotors with k = 0.016 m give
    status, out = L.allocate(Q, F, tau)
    assert status == OK and out["saturated"] == YAW
    assert out["F"] == pytest.approx(F, abs=1e-12) and np.allclose(out["tau"][:2], tau[:2], atol=1e-12)
    assert 0 < out["tau"][2] < tau[2]
    assert out["tau"][2] / tau[2] == pytest.approx(best_yaw_fraction(F, tau), abs=1e-9)
    assert np.all(out["thrust"] >= 0) and np.all(out["thrust"] <= TMAX)


def test_collective_thrust_shifts_only_to_keep_roll_pitch():
    for F in (15.9, 17.0, -1.0, 0.1):  # beyond 4 TMAX, and below zero
        tau = np.array([0.2, -0.1, 0.0])
        status, out = L.allocate(Q, F, tau)
        assert status == OK and out["saturated"] & SHIFT and not out["saturated"] & RP
        assert np.allclose(out["tau"][:2], tau[:2], atol=1e-12)  # roll/pitch kept exactly
        # the smallest thrust change that fits roll/pitch: some rotor sits exactly at its limit
        assert np.isclose(out["thrust"].min(), 0, atol=1e-12) or np.isclose(out["thrust"].max(), TMAX, atol=1e-12)
        assert np.all(out["thrust"] >= 0) and np.all(out["thrust"] <= TMAX)


def test_roll_pitch_is_scaled_only_when_it_alone_exceeds_a_rotor_range():
    tau = np.array([3.0, 1.0, 0.2])  # 3 N m of roll cannot come from 4 N rotors on 0.2 m arms
    status, out = L.allocate(Q, 8.0, tau)
    assert status == OK and out["saturated"] & RP
    ratio = out["tau"][0] / out["tau"][1]
    assert ratio == pytest.approx(3.0, rel=1e-12)  # the direction of the roll/pitch demand is kept
    assert out["thrust"].max() - out["thrust"].min() == pytest.approx(TMAX, rel=1e-12)


@settings(max_examples=500, deadline=None)
@given(st.floats(-1e30, 1e30, allow_nan=False), st.lists(st.floats(-1e30, 1e30, allow_nan=False), min_size=3,
                                                          max_size=3))
def test_rotor_thrusts_stay_within_limits_for_any_finite_demand(F, tau):
    status, out = L.allocate(Q, F, tau)
    assert status == OK
    assert np.all(np.isfinite(out["thrust"])) and np.all(out["thrust"] >= 0) and np.all(out["thrust"] <= TMAX)
    assert np.all((out["normalized"] >= 0) & (out["normalized"] <= 1)) and np.isfinite(out["F"])


@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("scale", [1e3, 1e9, 1e20, 1e30])
def test_a_demand_beyond_reach_gets_the_rotors_of_one_just_beyond_it(precision, scale):
    """Beyond the rotors' reach the priority stages give the same rotors for any larger demand (every rotor at its
    limit, roll/pitch scaled by direction, yaw cut to what is left), so a huge demand must give what a moderate one
    beyond reach gives in double precision, not rounding residue (1e9 N gave every rotor 0 in single)."""
    lib = bindings.lib(precision)
    q = lib.quad(ARM, K_YAW, TMAX)
    for F, tau in ((100.0, [0.0, 0.0, 0.0]), (100.0, [2.0, 1.0, 2.0]), (-100.0, [0.0, 0.0, 0.0]),
                   (-100.0, [3.0, 0.0, -2.0]), (100.0, [-2.0, 3.0, 0.0])):
        expected = L.allocate(Q, F, tau)[1]["thrust"]  # double, moderately beyond reach
        status, out = lib.allocate(q, F * scale / 100.0, [t * scale / 100.0 for t in tau])
        assert status == OK
        assert np.allclose(out["thrust"], expected, atol=TMAX * (1e-12 if precision == "double" else 2e-6)), (F, tau)


def test_degenerate_input_is_a_status_never_nan():
    codes = spec.STATUS_CODE
    for F, tau in ((math.nan, [0, 0, 0]), (1.0, [0, math.inf, 0])):
        assert L.allocate(Q, F, tau)[0] == codes["USPS_E_NONFINITE"]
    for bad in ((0.0, K_YAW, TMAX), (ARM, -1.0, TMAX), (ARM, K_YAW, 0.0)):
        assert L.allocate(L.quad(*bad), 1.0, [0, 0, 0])[0] == codes["USPS_E_PARAM"]
    assert L.allocate(L.quad(ARM, math.nan, TMAX), 1.0, [0, 0, 0])[0] == codes["USPS_E_NONFINITE"]
    assert L.wrench_of(Q, [1, 2, math.nan, 0])[0] == codes["USPS_E_NONFINITE"]
    status, out = L.allocate(Q, 0.0, [0, 0, 0])  # all rotors off is a valid command
    assert status == OK and np.all(out["thrust"] == 0)


def smallest_thrust_change(F, tau):
    """min |ΔF| with roll/pitch exact and some yaw fraction α ∈ [0, 1] inside the limits (variables s, α, t)."""
    base = np.linalg.solve(B, [F, tau[0], tau[1], 0.0])
    yaw = np.linalg.solve(B, [0, 0, 0, tau[2]])
    ones = np.ones(4)
    A = np.vstack([np.c_[ones, yaw, np.zeros(4)], np.c_[-ones, -yaw, np.zeros(4)], [[1, 0, -1], [-1, 0, -1]]])
    b = np.r_[TMAX - base, base, 0, 0]
    res = linprog([0, 0, 1], A_ub=A, b_ub=b, bounds=[(None, None), (0, 1), (0, None)])
    return 4 * res.x[2]


@pytest.mark.parametrize("F,tau", [(15.0, [0.1, 0.0, 0.3]), (0.5, [0.05, 0.05, -0.2]), (14.5, [0.0, 0.2, -0.05]),
                                   (2.0, [0.0, 0.0, 0.3]), (7.0, [0.1, -0.1, 0.05])])
def test_thrust_is_kept_before_yaw_and_changed_as_little_as_possible(F, tau):
    status, out = L.allocate(Q, F, tau)
    assert status == OK and not out["saturated"] & RP
    assert abs(out["F"] - F) == pytest.approx(smallest_thrust_change(F, tau), abs=1e-9)
    assert np.allclose(out["tau"][:2], tau[:2], atol=1e-12)
    if out["saturated"] & YAW:  # and then as much yaw as that thrust allows
        base = np.linalg.solve(B, [out["F"], tau[0], tau[1], 0.0])
        yaw = np.linalg.solve(B, [0, 0, 0, tau[2]])
        res = linprog(-1.0, A_ub=np.r_[yaw, -yaw].reshape(-1, 1), b_ub=np.r_[TMAX - base, base], bounds=[(0, 1)])
        assert out["tau"][2] / tau[2] == pytest.approx(res.x[0], abs=1e-9)
