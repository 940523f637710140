"""Cortex-M4F: strict cross builds, object hygiene, budgets, and the controller on an emulated MCU."""

import shutil

import numpy as np
import pytest

from usps import firmware, sim, spec

pytestmark = [pytest.mark.slow, pytest.mark.toolchain]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    for tool in ("arm-none-eabi-gcc", "qemu-system-arm"):
        assert shutil.which(tool), f"{tool} missing: `make test` installs it (gcc-arm-none-eabi, qemu-system-arm)"
    out = tmp_path_factory.mktemp("firmware")
    rep = firmware.build_all(out)
    firmware.write_report(rep, out)
    print((out / "report.md").read_text())
    return rep


@pytest.mark.parametrize("precision", ["double", "single"])
def test_objects_have_no_heap_io_or_mutable_state(report, precision):
    assert report[precision]["object_problems"] == []


def test_object_check_catches_a_violation(tmp_path):
    """The nm check is able to fail: an object with a mutable static and a malloc call."""
    src = tmp_path / "bad.c"
    src.write_text("#include <stdlib.h>\nstatic int counter;\nvoid* f(void) { ++counter; return malloc(4); }\n"
                   "int g(void) { return counter; }\n")
    obj = tmp_path / "bad.o"
    firmware.run([firmware.CC, *firmware.MCU, "-O2", "-c", src, "-o", obj])
    problems = firmware.check_objects([obj])
    assert any("malloc" in p for p in problems) and any("counter" in p for p in problems)


def test_double_check_catches_double_arithmetic(tmp_path):
    src = tmp_path / "dbl.c"
    src.write_text("#include <math.h>\nfloat f(float x) { return (float)sin((double)x * 2.0); }\n")
    obj = tmp_path / "dbl.o"
    firmware.run([firmware.CC, *firmware.MCU, "-O2", "-c", src, "-o", obj])
    problems = firmware.check_objects([obj], single=True)
    assert any("(sin)" in p for p in problems) and any("__aeabi_d" in p for p in problems), problems


def test_single_precision_budgets(report):
    s = report["single"]
    assert s["control_flash"] <= firmware.BUDGET["control_flash"], s["control_flash"]
    assert s["example"]["stack_control"] <= firmware.BUDGET["control_stack"], s["example"]["stack_control"]
    # each split loop alone too (the exact-derivative position loop was measured at 1 092 B in a firmware trial)
    for loop in ("stack_position", "stack_attitude"):
        assert 0 < s["example"][loop] <= firmware.BUDGET["control_stack"], (loop, s["example"][loop])


@pytest.mark.parametrize("precision", ["double", "single"])
def test_fig2a_on_qemu_matches_the_host_double_run(report, precision):
    ex = report[precision]["example"]
    assert ex["status"] == 0
    host = sim.simulate("fig2a", "pd", dt=0.005)
    diff = np.abs(np.array(ex["x"][0:3]) - host.position[-1]).max()
    print(f"{precision} on QEMU vs host double, final position difference after 30 s: {diff * 1e3:.4f} mm")
    assert diff < 1e-3


def test_swing_estimator_stack_is_within_the_budget(report):
    for precision in ("double", "single"):
        stacks = report[precision]["swing_stack"]
        assert set(stacks) == set(firmware.SWING_CHAINS) and all(v > 0 for v in stacks.values()), stacks
        if precision == "single":
            assert max(stacks.values()) <= firmware.BUDGET["control_stack"], stacks


def test_instruction_counts_are_calibrated_and_within_their_ceilings(report):
    costs = report["instructions"]
    for target in costs.values():
        # 100 000 nops and their loop of 100 iterations: the 40-instructions-per-tick factor holds
        assert 100_000 <= target["calibration"] <= 101_000, target["calibration"]
    single = {(c["what"], c["equation"], c["saturation"]): c["instructions"]
              for c in costs["Cortex-M4F, single"]["costs"]}
    for equation, ceiling in firmware.COST_CEILING.items():
        assert single[("step", equation, "tanh")] <= ceiling, (equation, single[("step", equation, "tanh")])
    for equation, ceiling in firmware.LARGE_ANGLE_CEILING.items():
        large = single[("step_large_angles", equation, "tanh")]
        assert single[("step", equation, "tanh")] < large <= ceiling, (equation, large)
    for c in spec.CONTROLLERS:
        assert single[("step", c.equation, "tanh")] > 0 and single[("position_loop", c.equation, "tanh")] > 0
        # the estimators' ticks: each call returned USPS_OK (cycles.c prints a status line otherwise)
        for what in ("observer", "command_filter", "step_with_observer", "step_with_filter"):
            assert single[(what, c.equation, "tanh")] > 0, what
        if c.has_payload:  # the swing EKF's goals (issue 26), with the encoder; IMU-only is measured beside them
            assert 0 < single[("swing_estimator", c.equation, "tanh")] <= firmware.SWING_CEILING
            assert single[("swing_estimator_imu_only", c.equation, "tanh")] > 0
            if c.equation == 18:
                assert 0 < single[("flight_tick", 18, "tanh")] <= firmware.FLIGHT_TICK_CEILING
    for target in costs.values():
        assert target["errors"] == [], target["errors"]
