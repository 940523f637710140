"""Numeric goldens: the paper's 16 Fig. 2/3 runs (double and single precision) and 650 controller evaluations,
committed in tests/goldens/ so that "the paper's figures are bit-identical" is checked on every run.

Exact on Linux x86-64 with glibc (where they were recorded); elsewhere, where libm may round differently, within
GOLDEN_RTOL relative in double and SINGLE_RTOL in single precision. `pytest --update-goldens -k golden` rewrites
the file after a deliberate change and prints what moved, run by run.

The goldens are a change indicator (as PX4 commits for its generated EKF), not a reference: correctness is proven
by the cross-checks against the independent NumPy reference; these prove that a refactor changed nothing.
"""

from __future__ import annotations

import math
import platform

import numpy as np
import pytest

from usps import sim, spec
from usps.analysis import report
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import Gains, Params

GOLDEN = __import__("pathlib").Path(__file__).with_name("goldens") / "paper_figures.npz"
# one sample a second: a change anywhere in a run moves every later sample
SAMPLE_DT = 1.0
PRECISIONS = ("double", "single")
GOLDEN_RTOL = 1e-12
SINGLE_RTOL = 1e-5
N_STATES_PER_KERNEL = 50  # 13 kernels x 50 = 650 controller evaluations
EXACT_PLATFORM = (platform.system() == "Linux" and platform.machine() == "x86_64"
                  and platform.libc_ver()[0] == "glibc")


def _run_key(scenario: str, controller: str, precision: str) -> str:
    return f"run/{scenario}/{controller}/{precision}"


def figure_runs() -> dict[str, np.ndarray]:
    """The report's Fig. 2 and Fig. 3 runs: status, then state and log rows, one sample a second."""
    out = {}
    for precision in PRECISIONS:
        for scenario, controller in report.FIG2 + report.FIG3:
            r = sim.simulate(scenario, controller, sample_dt=SAMPLE_DT, precision=precision)
            out[_run_key(scenario, controller, precision)] = np.hstack([r.x, r.aux])
            out[_run_key(scenario, controller, precision) + "/status"] = np.array([r.status, len(r.t)])
    return out


def kernels() -> list[tuple[int, str]]:
    return [(c.equation, s) for c in spec.CONTROLLERS for s in c.saturations]


def controller_inputs(equation: int, saturation: str) -> np.ndarray:
    """N_STATES_PER_KERNEL rows of (state, q_d and 4 derivatives, psi jet, chibar, d), inside the model's domain."""
    rng = np.random.default_rng(1000 * equation + spec.SATURATIONS.index(saturation))
    n_x = spec.N_PAYLOAD_STATE if spec.controller(equation).has_payload else spec.N_UAV_STATE
    rows = []
    for _ in range(N_STATES_PER_KERNEL):
        x = rng.uniform(-1.0, 1.0, n_x)
        blocks = spec.state_slices(spec.controller(equation).has_payload)
        x[blocks["Theta"]] *= 0.6
        if "gamma" in blocks:
            x[blocks["gamma"]] *= 0.6
        qd = rng.uniform(-1.0, 1.0, (len(spec.REFERENCE), 3))
        qd[0] += (0.0, 0.0, 1.0)
        psi = rng.uniform(-0.5, 0.5, len(spec.REFERENCE_YAW))
        rows.append(np.concatenate([x, qd.ravel(), psi, rng.uniform(-0.3, 0.3, spec.N_CHIBAR),
                                    rng.uniform(-0.2, 0.2, 3)]))
    return np.array(rows)


def controller_outputs(equation: int, saturation: str, inputs: np.ndarray, precision: str) -> np.ndarray:
    """Each row's status and every output of usps_control_* (in the struct's field order)."""
    lib, params = bindings.lib(precision), Params(m_p=0.2 if spec.controller(equation).has_payload else 0.0)
    gains = Gains(equation=equation, saturation=saturation, **spec.controller(equation).default_gains())
    n_x = spec.N_PAYLOAD_STATE if gains.has_payload else spec.N_UAV_STATE
    n_r = 3 * len(spec.REFERENCE)
    out = []
    for row in inputs:
        x, qd = row[:n_x], row[n_x:n_x + n_r].reshape(-1, 3)
        psi = row[n_x + n_r:n_x + n_r + 3]
        chibar, d = row[n_x + n_r + 3:n_x + n_r + 6], row[n_x + n_r + 6:]
        status, fields = lib.control(params, gains, x, qd, psi, chibar, d)
        out.append(np.concatenate([[status], *fields.values()]))
    return np.array(out)


def controller_evaluations(recorded_inputs: dict | None = None) -> dict[str, np.ndarray]:
    out = {}
    for equation, saturation in kernels():
        key = f"control/{equation}/{saturation}"
        inputs = recorded_inputs[key + "/inputs"] if recorded_inputs else controller_inputs(equation, saturation)
        out[key + "/inputs"] = inputs
        for precision in PRECISIONS:
            out[f"{key}/{precision}"] = controller_outputs(equation, saturation, inputs, precision)
    return out


def compute(recorded: dict | None = None) -> dict[str, np.ndarray]:
    return {**figure_runs(), **controller_evaluations(recorded)}


def differences(old: dict, new: dict) -> list[str]:
    """One line per entry that differs (or is missing on one side): its largest absolute and relative change."""
    lines = []
    for key in sorted(set(old) | set(new)):
        if key not in old or key not in new:
            lines.append(f"{key}: {'added' if key in new else 'removed'}")
            continue
        a, b = np.asarray(old[key], float), np.asarray(new[key], float)
        if a.shape != b.shape:
            lines.append(f"{key}: shape {a.shape} -> {b.shape}")
        elif not np.array_equal(a, b, equal_nan=True):
            d = np.abs(a - b)
            rel = d / np.maximum(np.abs(a), 1e-300)
            lines.append(f"{key}: {int(np.sum(d > 0))} values moved, max |change| {np.nanmax(d):.3g}, "
                         f"max relative {np.nanmax(rel):.3g}")
    return lines


@pytest.fixture(scope="module")
def recorded(request) -> dict[str, np.ndarray]:
    if not GOLDEN.exists() and request.config.getoption("--update-goldens"):
        return {}
    with np.load(GOLDEN) as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="module")
def golden(request, recorded) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(recorded, fresh); with --update-goldens the file is rewritten first and both are the fresh values."""
    new = compute(recorded or None)
    if request.config.getoption("--update-goldens"):
        changed = differences(recorded, new)
        GOLDEN.parent.mkdir(exist_ok=True)
        np.savez_compressed(GOLDEN, **new)
        print(f"\nupdated {GOLDEN.name}: " + ("nothing changed" if not changed else
                                               f"{len(changed)} entries changed\n  " + "\n  ".join(changed)))
        return new, new
    return recorded, new


def _assert_close(key: str, want: np.ndarray, got: np.ndarray) -> None:
    assert got.shape == want.shape, f"{key}: shape {got.shape}, golden {want.shape}"
    if EXACT_PLATFORM:
        assert np.array_equal(got, want, equal_nan=True), "\n".join(differences({key: want}, {key: got}))
    else:
        rtol = SINGLE_RTOL if key.endswith("single") else GOLDEN_RTOL
        np.testing.assert_allclose(got, want, rtol=rtol, atol=0.0, err_msg=key)


def test_golden_figure_runs_unchanged(golden):
    recorded, fresh = golden
    keys = [k for k in recorded if k.startswith("run/")]
    assert len([k for k in keys if not k.endswith("/status")]) == 2 * 16
    for key in keys:
        _assert_close(key, recorded[key], fresh[key])
    # every run flew its whole duration (30 s for Fig. 2, 60 s for Fig. 3) in both precisions
    for key in (k for k in keys if k.endswith("/status")):
        duration = scenarios.load(key.split("/")[1]).duration
        assert recorded[key].tolist() == [0, round(duration / SAMPLE_DT) + 1], key


def test_golden_controller_evaluations_unchanged(golden):
    recorded, fresh = golden
    keys = [k for k in recorded if k.startswith("control/") and not k.endswith("/inputs")]
    assert sum(len(recorded[k]) for k in keys if k.endswith("/double")) == 650
    for key in keys:
        _assert_close(key, recorded[key], fresh[key])
    # the evaluations are inside the domain: most commands exist, so the golden covers the kernels' arithmetic
    ok = np.mean([np.mean(recorded[k][:, 0] == 0) for k in keys])
    assert ok > 0.9


def test_golden_differences_name_what_moved():
    old = {"a": np.array([1.0, 2.0]), "b": np.zeros(2)}
    new = {"a": np.array([1.0, 2.0 + 1e-9]), "c": np.zeros(1)}
    lines = differences(old, new)
    assert lines[0].startswith("a: 1 values moved") and "b: removed" in lines and "c: added" in lines
    assert differences(old, dict(old)) == []
    assert math.isclose(float(lines[0].split("max relative ")[1]), 5e-10, rel_tol=1e-3)
