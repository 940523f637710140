"""usps.px4 against the known answers PX4's own code produced (tests/data/px4_known_answers.json)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from usps import convert, px4, spec
from usps.validate import UspsError

KNOWN = json.loads((Path(__file__).parent / "data" / "px4_known_answers.json").read_text())
D = np.diag([1.0, -1.0, -1.0])


def vehicle_of(row):
    arm, yaw, thrust = row["vehicle"]
    return px4.Vehicle(rotor_thrust_max=thrust, arm_length=arm, yaw_coefficient=yaw)


def usps_wrench(row):
    """usps's F (N, along body +z FLU) and tau (FLU) of the table's FRD wrench."""
    tx, ty, tz, fz = row["wrench_frd"]
    return -fz, D @ np.array([tx, ty, tz])


@pytest.mark.parametrize("row", KNOWN["allocation"], ids=lambda r: f"{r['vehicle']}-{r['wrench_frd'][3]:.1f}")
def test_setpoints_and_motors_are_pxfours(row):
    vehicle = vehicle_of(row)
    F, tau = usps_wrench(row)
    thrust, torque = px4.setpoints(F, tau, vehicle)
    # PX4 computes in float: its s and c to float rounding
    np.testing.assert_allclose(vehicle.normalisation()[1][[0, 1, 2, 5]], np.array(row["scale"])[[0, 1, 2, 5]],
                               rtol=1e-6)
    np.testing.assert_allclose(np.concatenate([torque, thrust]), row["control"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(px4.motors(F, tau, vehicle), row["motors"], rtol=0, atol=2e-6)


def test_the_table_covers_saturation_and_full_thrust():
    motors = np.array([r["motors"] for r in KNOWN["allocation"]])
    assert (motors == 0).any() and (motors == 1).any() and ((motors > 0) & (motors < 1)).all(axis=1).any()
    full = [r for r in KNOWN["allocation"] if r["wrench_frd"][:3] == [0, 0, 0]]
    # every rotor at full thrust, to PX4's float rounding
    assert full and all(r["control"][5] == -1 and np.allclose(r["motors"], 1, rtol=0, atol=2e-7) for r in full)


@pytest.mark.parametrize("row", KNOWN["quaternions"], ids=lambda r: f"q{r['q'][0]:.3f}")
def test_state_reads_pxfours_attitude(row):
    R_px4 = np.array(row["R_ned_frd"]).reshape(3, 3)
    np.testing.assert_allclose(convert.rotation_from_quaternion(row["q"]), R_px4, atol=2e-7)
    x = px4.state([1.0, 2.0, -3.0], [0.1, -0.2, 0.3], row["q"], [0.4, 0.5, -0.6])
    np.testing.assert_allclose(x[:6], [2.0, 1.0, 3.0, -0.2, 0.1, -0.3])  # ENU: x east = NED y, z up = -NED z
    np.testing.assert_allclose(x[9:], [0.4, -0.5, 0.6])  # FLU rates
    # PX4's Euler angles (NED/FRD): roll the same, pitch the opposite sign, yaw from east counter-clockwise
    roll, pitch, yaw = row["euler_frd"]
    phi, theta, psi = x[6:9]
    assert phi == pytest.approx(roll, abs=2e-6) and theta == pytest.approx(-pitch, abs=2e-6)
    assert math.remainder(psi - (math.pi / 2 - yaw), 2 * math.pi) == pytest.approx(0, abs=2e-6)


def test_hover_thrust_is_the_mean_rotor_share():
    vehicle = px4.Vehicle(rotor_thrust_max=8.0, arm_length=0.25, yaw_coefficient=0.016)
    thrust, torque = px4.setpoints(16.0, [0, 0, 0], vehicle)
    assert list(thrust) == [0.0, 0.0, -0.5] and list(torque) == [0, 0, 0]
    np.testing.assert_allclose(px4.motors(16.0, [0, 0, 0], vehicle), [0.5] * 4, atol=1e-12)


def test_the_thrust_curve_is_inverted():
    # t = (1 - k) u + k u²: u of a rotor at half thrust with k = 0.5 solves 0.5 u² + 0.5 u = 0.5
    vehicle = px4.Vehicle(rotor_thrust_max=8.0, arm_length=0.25, yaw_coefficient=0.016, thrust_model_factor=0.5)
    u = px4.motors(16.0, [0, 0, 0], vehicle)
    np.testing.assert_allclose(u, [(math.sqrt(5) - 1) / 2] * 4, atol=1e-12)
    np.testing.assert_allclose(0.5 * u + 0.5 * u ** 2, 0.5, atol=1e-12)


def test_bad_input_is_refused_by_name():
    with pytest.raises(UspsError, match="arm_length"):
        px4.Vehicle(rotor_thrust_max=8.0, arm_length=0.0, yaw_coefficient=0.016)
    with pytest.raises(UspsError, match="thrust_model_factor"):
        px4.Vehicle(rotor_thrust_max=8.0, arm_length=0.2, yaw_coefficient=0.016, thrust_model_factor=1.5)
    vehicle = px4.Vehicle(rotor_thrust_max=8.0, arm_length=0.2, yaw_coefficient=0.016)
    for F, tau, name in ((math.nan, [0, 0, 0], "F"), (True, [0, 0, 0], "F"), (10.0, [0, math.inf, 0], "tau"),
                         (10.0, [0, 0], "tau")):
        with pytest.raises(UspsError, match=name):
            px4.motors(F, tau, vehicle)
    with pytest.raises(UspsError, match="position_ned"):
        px4.state([0, 0, math.nan], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0])


# --- the generated C (usps_px4_*), both precisions, against the same known answers -------------------------

PRECISIONS = {"double": (2e-6, 1e-6), "single": (3e-6, 2e-6)}  # motors atol, setpoints rtol: PX4 is float


@pytest.mark.parametrize("precision", PRECISIONS)
def test_the_c_bridge_gives_pxfours_answers(precision):
    from usps.core import bindings

    L = bindings.lib(precision)
    atol, rtol = PRECISIONS[precision]
    ok = spec.STATUS_CODE["USPS_OK"]
    worst = 0.0
    for row in KNOWN["allocation"]:
        arm, yaw, thrust_max = row["vehicle"]
        quad = L.quad(arm, yaw, thrust_max)
        F, tau = usps_wrench(row)
        status, thrust, torque = L.px4_setpoints(quad, F, tau)
        assert status == ok
        np.testing.assert_allclose(np.concatenate([torque, thrust]), row["control"], rtol=rtol, atol=1e-7)
        status, control = L.px4_motors(quad, 0.0, F, tau)
        assert status == ok
        worst = max(worst, float(np.abs(control - row["motors"]).max()))
    assert worst <= atol, f"{precision}: max |motors - PX4's| = {worst:.2e}"
    for row in KNOWN["quaternions"]:
        status, x = L.px4_state([1.0, 2.0, -3.0], [0.1, -0.2, 0.3], row["q"], [0.4, 0.5, -0.6])
        assert status == ok
        np.testing.assert_allclose(x, px4.state([1.0, 2.0, -3.0], [0.1, -0.2, 0.3], row["q"], [0.4, 0.5, -0.6]),
                                   atol=2e-6 if precision == "single" else 1e-12)


def test_the_c_bridge_refuses_what_python_refuses():
    from usps.core import bindings

    L = bindings.lib()
    S = spec.STATUS_CODE
    quad = L.quad(0.25, 0.016, 8.0)
    assert L.px4_motors(quad, 0.0, math.nan, [0, 0, 0])[0] == S["USPS_E_NONFINITE"]
    assert L.px4_motors(quad, 0.0, 10.0, [0, math.inf, 0])[0] == S["USPS_E_NONFINITE"]
    assert L.px4_motors(quad, 1.5, 10.0, [0, 0, 0])[0] == S["USPS_E_PARAM"]
    assert L.px4_setpoints(L.quad(0.0, 0.016, 8.0), 10.0, [0, 0, 0])[0] == S["USPS_E_PARAM"]
    assert L.px4_state([0, 0, 0], [0, 0, 0], [1.1, 0, 0, 0], [0, 0, 0])[0] == S["USPS_E_PARAM"]
    assert L.px4_state([0, 0, math.nan], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0])[0] == S["USPS_E_NONFINITE"]
    # with k: the inverse of t = (1 - k) u + k u^2 at hover, as Python's
    status, control = L.px4_motors(quad, 0.5, 16.0, [0, 0, 0])
    assert status == S["USPS_OK"]
    np.testing.assert_allclose(control, [(math.sqrt(5) - 1) / 2] * 4, atol=1e-12)


# --- [actuators] saturation = "px4" in the simulator ----------------------------------------------------------

def test_the_simulator_flies_pxfours_allocation_and_never_raises_the_thrust():
    import dataclasses

    from usps import sim
    from usps.settings import scenarios
    from usps.settings.flight import Actuators, Loop

    log = spec.log_slices()
    sc = scenarios.load("fig2a")
    cfg = sc.config("pd")
    x0 = sc.initial_state(cfg)
    # hover needs 12.96 N over 4 rotors: 3.6 N each leaves little margin, so the transient saturates
    runs = {}
    for mode in ("priority", "px4"):
        c = dataclasses.replace(cfg, loop=Loop(250.0), actuators=Actuators(0.2, 0.016, 3.6, 0.0, saturation=mode))
        runs[mode] = sim.simulate(c, x0=x0, duration=4, dt=0.002, sample_dt=0.002)
        assert runs[mode].ok
    vehicle = px4.Vehicle(rotor_thrust_max=3.6, arm_length=0.2, yaw_coefficient=0.016)
    r = runs["px4"]
    rotors, F, tau = r.aux[:, log["rotor"]], r.aux[:, log["F"]][:, 0], r.aux[:, log["tau"]]
    # each tick's rotors are PX4's allocation of that tick's command (NumPy's, from PX4's definition)
    expected = np.array([3.6 * px4.allocation(f, t, vehicle) for f, t in zip(F, tau)])
    np.testing.assert_allclose(rotors, expected, rtol=0, atol=1e-9)
    # airmode off: the collective never exceeds the command
    assert (rotors.sum(axis=1) <= F + 1e-9).all()
    assert np.abs(rotors - runs["priority"].aux[:, log["rotor"]]).max() > 1e-3  # the two modes differ here


def test_priority_raises_the_thrust_where_pxfour_gives_up_roll():
    from usps.core import bindings

    L = bindings.lib()
    quad = L.quad(0.2, 0.016, 3.6)
    vehicle = px4.Vehicle(rotor_thrust_max=3.6, arm_length=0.2, yaw_coefficient=0.016)
    # 2 N of thrust cannot carry 0.6 N m of roll: the roll needs more than 2 N spread over the rotors
    status, priority = L.allocate(quad, 2.0, [0.6, 0.0, 0.0])
    assert status == spec.STATUS_CODE["USPS_OK"] and priority["F"] > 2.0 + 1e-6
    assert priority["tau"][0] == pytest.approx(0.6)
    thrust = 3.6 * px4.allocation(2.0, [0.6, 0.0, 0.0], vehicle)
    assert thrust.sum() <= 2.0 + 1e-12 and thrust.min() == 0.0


def test_saturation_choices_are_refused_by_name():
    from usps.settings.flight import Actuators

    with pytest.raises(UspsError, match="actuators.saturation"):
        Actuators(0.2, 0.016, 3.6, 0.0, saturation="airmode")


@pytest.mark.toolchain
def test_the_c_bridge_in_single_precision_with_fma_gives_pxfours_answers(tmp_path):
    # the Cortex-M4F's arithmetic (float, hardware fma), built on the host with -mfma
    import subprocess

    from tests.cbuild import GENERATED

    rows = KNOWN["allocation"]
    lines = []
    for r in rows:
        arm, yaw, thrust_max = r["vehicle"]
        F, tau = usps_wrench(r)
        lines.append("{" + ", ".join(repr(float(v)) for v in (arm, yaw, thrust_max, F, *tau)) + "}")
    program = (
        '#include <stdio.h>\n#include "usps_actuators.h"\n'
        f"static const double rows[{len(rows)}][7] = {{{', '.join(lines)}}};\n"
        "int main(void) {\n  int n, i;\n"
        f"  for (n = 0; n < {len(rows)}; ++n) {{\n"
        "    usps_quad q = {(float)rows[n][0], (float)rows[n][1], (float)rows[n][2]};\n"
        "    float tau[3] = {(float)rows[n][4], (float)rows[n][5], (float)rows[n][6]}, u[4];\n"
        "    if (usps_px4_motors(&q, 0.0f, (float)rows[n][3], tau, u) != USPS_OK) return 1;\n"
        "    for (i = 0; i < 4; ++i) printf(\"%.9g \", (double)u[i]);\n    printf(\"\\n\");\n  }\n  return 0;\n}\n")
    src, exe = tmp_path / "px4.c", tmp_path / "px4"
    src.write_text(program)
    build = subprocess.run(["gcc", "-std=c99", "-O2", "-mfma", "-DUSPS_SINGLE_PRECISION", f"-I{GENERATED}", str(src),
                            *map(str, sorted(GENERATED.glob("*.c"))), "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split("\n")
    got = np.array([[float(v) for v in line.split()] for line in out if line.strip()])
    worst = float(np.abs(got - np.array([r["motors"] for r in rows])).max())
    assert worst <= PRECISIONS["single"][0], f"single + fma: max |motors - PX4's| = {worst:.2e}"
