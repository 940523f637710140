"""Robustness: bad input, leaving the model's domain, fuzzing under sanitizers, memcheck, numerical edge, threads."""

import math
import os
import re
import shutil
import subprocess
import sys
import threading

import mpmath
import numpy as np
import pytest

from tests.cbuild import CSRC, GENERATED, ROOT, STRICT
from usps import sim, spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import Gains, Params, SimConfig, Trajectory, UspsError

RUNTIME = sorted(GENERATED.glob("*.c"))
FUZZ_SECONDS = int(os.environ.get("USPS_FUZZ_SECONDS", "30"))

# --- the Python API: one case per rule ---------------------------------------------------------

API_CASES = {
    "m_q zero": (lambda: Params(m_q=0), "m_q must be > 0"),
    "m_p negative": (lambda: Params(m_p=-0.1), "m_p must be >= 0"),
    "m_p zero with a payload controller": (lambda: SimConfig(params=Params(m_p=0)), "m_p must be > 0"),
    "l zero": (lambda: Params(l=0), "l must be > 0"),
    "g negative": (lambda: Params(g=-9.81), "g must be > 0"),
    "J not positive": (lambda: Params(J=(0.01, 0.0, 0.01)), "J[1] must be > 0"),
    "J NaN": (lambda: Params(J=(0.01, math.nan, 0.01)), "J[1] must be finite"),
    "m_q Inf": (lambda: Params(m_q=math.inf), "m_q must be finite"),
    "gain not positive": (lambda: Gains(kc1=(2, -1, 2)), "kc1[1] must be > 0"),
    "gain NaN": (lambda: Gains(ktau2=math.nan), "ktau2[0] must be finite"),
    "alpha zero": (lambda: Gains(alpha=0), "alpha must be in (0, 1]"),
    "alpha above one": (lambda: Gains(alpha=1.01), "alpha must be in (0, 1]"),
    "sat_level zero": (lambda: Gains(sat_level=0), "sat_level must be > 0"),
    "unknown controller": (lambda: Gains.for_controller("payload", "lqr"), "controller must be one of"),
    "UAV controller on payload": (lambda: Gains.for_controller("payload", "pid"), "controller must be one of"),
    "unknown saturation": (lambda: Gains(saturation="clip"), "saturation must be one of"),
    "dt zero": (lambda: sim.simulate("fig2a", dt=0), "dt must be finite and > 0"),
    "dt NaN": (lambda: sim.simulate("fig2a", dt=math.nan), "dt must be finite and > 0"),
    "duration negative": (lambda: sim.simulate("fig2a", duration=-1), "duration must be finite and > 0"),
    "unknown scenario": (lambda: sim.simulate("fig9"), "scenario 'fig9' is neither"),
    "unknown parameter": (lambda: sim.simulate("fig2a", params={"mass": 1}), "mass is not a parameter"),
    "unknown gain": (lambda: sim.simulate("fig2a", gains={"kp": 1}), "kp is not a gain"),
    "unknown initial-state name": (lambda: sim.simulate("fig2a", init={"gamma1": 0.1}), "gamma1 is not an initial"),
    "initial swing outside": (lambda: sim.simulate("fig2a", init={"g2": -1.6}), "g2 outside (-pi/2, pi/2)"),
    "pitch at pi/2": (lambda: sim.simulate("fig3a", init={"theta": math.pi / 2}), "theta at or beyond"),
    "initial state NaN": (lambda: sim.simulate("fig2a", init={"qx": math.nan}), "qx must be finite"),
    "disturbance Inf": (lambda: SimConfig(disturbance=(0, math.inf, 0)), "d[1] must be finite"),
    "negative thrust limit": (lambda: SimConfig(thrust_max=-1), "thrust_max must be >= 0"),
    "trajectory NaN": (lambda: Trajectory(omega=(math.nan, 0, 0)), "omega[0] must be finite"),
    # types: each a raw TypeError/OverflowError/AttributeError or a silent misreading before
    "J None": (lambda: Params(J=None), "J must be a number or 3 numbers"),
    "m_q beyond a double": (lambda: Params(m_q=10**400), "m_q must be a number in the range of a double"),
    "equation an array": (lambda: Gains(equation=np.array([1, 2, 3])), "controller must be one of"),
    "equation a float": (lambda: Gains(equation=18.0), "controller must be one of"),
    "gain a string": (lambda: Gains(kc1="123"), "kc1 must be a number or 3 numbers"),
    "params a string": (lambda: SimConfig(params="x"), "params must be a Params"),
    "stop_on_slack a string": (lambda: SimConfig(stop_on_slack="no"), "stop_on_slack must be a bool"),
    "simulate None": (lambda: sim.simulate(None), "scenario must be a scenario name"),
    "controller a list": (lambda: Gains.for_controller("payload", ["pd"]), "controller must be one of"),
    # run length: refused before anything is allocated
    "duration 1e308": (lambda: sim.simulate("fig2a", duration=1e308), "duration / dt = inf steps"),
    "dt subnormal": (lambda: sim.simulate("fig2a", dt=5e-324), "duration / dt = inf steps"),
    "sample_dt 1e308": (lambda: sim.simulate("fig2a", sample_dt=1e308), "sample_dt must not exceed the duration"),
    "dt 1e-300": (lambda: sim.simulate("fig2a", duration=2, dt=1e-300), "duration / dt = 2e+300 steps"),
    "14 GiB of samples": (lambda: sim.simulate("fig2a", duration=1e6), "duration with this sample_dt keeps"),
    "dt beyond the duration": (lambda: sim.simulate("fig2a", duration=1, dt=100), "dt must not exceed the duration"),
    # the surfaces of issue 31
    "x0 with a scenario and init": (lambda: sim.simulate("fig2a", x0=[0.0] * 19, init={"qz": 1.0}),
                                    "x0 replaces the whole initial state"),
    "x0 not a state": (lambda: sim.simulate("fig2a", x0="abc", duration=0.1), "x0 must be an array of real numbers"),
    "x0 name unknown": (lambda: sim.simulate("fig2a", x0={"zz": 1.0}, duration=0.1), "zz"),
    "params not a dict": (lambda: sim.simulate("fig2a", params="abc"), "params must be a dict"),
    "init with a SimConfig": (lambda: sim.simulate(SimConfig(), x0=[0.0] * 16, duration=0.1, dt=0.01,
                                                   init={"qz": 1.0}), "init is set in the SimConfig"),
    "output path None": (lambda: sim.simulate("fig2a", duration=0.1).to_csv(None), "path must be a file path"),
    "output path a folder": (lambda: sim.simulate("fig2a", duration=0.1).to_npz("/"), "is a folder"),
    "sweep progress": (lambda: __import__("usps.analysis.sweep").analysis.sweep.run(
        "fig2a", ["kc1=grid:1:2:2"], out="/tmp/usps-never", progress=3), "progress must be a function"),
}

# every binding entry point, each array too short, too long or of the wrong shape or kind
_L = bindings.lib()
_CFG = SimConfig()
BINDING_CASES = {
    "batch x0 wrong width": (lambda: _L.batch([_CFG], np.zeros((64, 3)), 0.005, 10), "x0 must have shape"),
    "batch x0 empty": (lambda: _L.batch([_CFG], np.zeros(0), 0.005, 10), "x0 must have shape"),
    "batch no configs": (lambda: _L.batch([], np.zeros((1, 19)), 0.005, 10), "cfgs must hold"),
    "batch configs count": (lambda: _L.batch([_CFG] * 2, np.zeros((3, 19)), 0.005, 10), "cfgs must hold 1 or"),
    "batch config type": (lambda: _L.batch(["x"], np.zeros((1, 19)), 0.005, 10), "cfgs[0] must be a SimConfig"),
    "batch steps negative": (lambda: _L.batch([_CFG], np.zeros((1, 19)), 0.005, -1), "n_steps must be"),
    "derivative x short": (lambda: _L.derivative(_CFG, 0.0, np.zeros(1) + 0.1), "x must have shape (19,)"),
    "control x short": (lambda: _L.control(Params(), Gains(), np.r_[0, 0, 1.5], np.zeros((5, 3))),
                        "x must have shape (16,)"),
    "control reference rows": (lambda: _L.control(Params(), Gains(), np.zeros(16), np.zeros((2, 3))),
                               "qd must have shape (5, 3)"),
    "control reference columns": (lambda: _L.control(Params(), Gains(), np.zeros(16), np.zeros((5, 2))),
                                  "qd must have shape (5, 3)"),
    "control d short": (lambda: _L.control(Params(), Gains(), np.zeros(16), np.zeros((5, 3)), d=np.zeros(1)),
                        "d must have shape (3,)"),
    "control chibar short": (lambda: _L.control(Params(m_p=0), Gains(equation=31), np.zeros(12), np.zeros((5, 3)),
                                                chibar=np.zeros(2)), "chibar must have shape (3,)"),
    "control psi long": (lambda: _L.control(Params(), Gains(), np.zeros(16), np.zeros((5, 3)), psi=np.zeros(4)),
                         "psi must have shape (3,)"),
    "run x0 short": (lambda: _L.run(_CFG, np.zeros(3), 0.005, 10), "x0 must have shape (19,)"),
    "command x short": (lambda: _L.command(Params(), Gains(), np.zeros(15), np.zeros((5, 3))),
                        "x must have shape (16,)"),
    "attitude Theta short": (lambda: _L.attitude(Params(), Gains(), np.zeros(2), np.zeros(3), {}),
                             "Theta must have shape (3,)"),
    "attitude command incomplete": (lambda: _L.attitude(Params(), Gains(), np.zeros(3), np.zeros(3), {"Fc": [0] * 3}),
                                    "command must be a dict with F"),
    "attitude command field short": (lambda: _L.attitude(Params(), Gains(), np.zeros(3), np.zeros(3),
                                                         {"Fc": [0, 0], "F": 1, "theta_c": [0] * 3,
                                                          "dtheta_c": [0] * 3, "ddtheta_c": [0] * 3,
                                                          "dchibar": [0] * 3}), "command['Fc'] must have shape"),
    "integrator chibar short": (lambda: _L.integrator_step(np.zeros(2), np.zeros(3), 0.1), "chibar must have shape"),
    "integrator limit long": (lambda: _L.integrator_step(np.zeros(3), np.zeros(3), 0.1, np.ones(4)),
                              "limit must have shape (3,)"),
    "run every zero": (lambda: _L.run(_CFG, np.zeros(19), 0.005, 10, every=0), "every must be"),
    "call input short": (lambda: _L.call("usps_fdyn", np.zeros(2), np.zeros(5), np.zeros(3), np.zeros(4)),
                         "usps_fdyn input 0 must have 5 entries, got 2"),
    "call object array": (lambda: _L.call("usps_fdyn", np.array([None] * 5, dtype=object), np.zeros(5),
                                          np.zeros(3), np.zeros(4)), "usps_fdyn input 0 must be an array of real"),
    "call strings": (lambda: _L.call("usps_G", ["a"] * 5, np.zeros(4)), "usps_G input 0 must be an array of real"),
}


@pytest.mark.parametrize("case", sorted(BINDING_CASES))
def test_bindings_check_every_array_before_the_c_call(case):
    make, message = BINDING_CASES[case]
    with pytest.raises(UspsError) as e:
        make()
    assert message in str(e.value)


def test_bindings_accept_any_array_like():
    x = [0.0] * 16
    qd = [[0.0, 0.0, 0.0]] * 5
    status, out = _L.control(Params(), Gains(), x, qd, psi=[0, 0, 0], d=(0, 0, 0))
    assert status == 0 and out["F"][0] > 0
    # a strided, non-contiguous, integer view is converted, not misread
    wide = np.zeros((16, 2), dtype=np.int64)
    assert _L.control(Params(), Gains(), wide[:, 0], np.zeros((5, 3)))[1]["F"][0] == out["F"][0]


VALGRIND_SCRIPT = """
import numpy as np
from tests.test_robustness import BINDING_CASES
from usps.settings.config import UspsError
refused = 0
for make, _ in BINDING_CASES.values():
    try:
        make()
    except UspsError:
        refused += 1
print("refused", refused, "of", len(BINDING_CASES))
"""
# the control: the same short buffer handed to the C directly, past the binding's checks
VALGRIND_CONTROL = """
import numpy as np
from usps.core import bindings
from usps.settings.config import SimConfig
L = bindings.lib()
x, xdot, log = np.zeros(1) + 0.1, np.zeros(1), np.zeros(64)
f = L.ffi.from_buffer
L.lib.usps_sim_derivative(L.sim_config(SimConfig()), 0.0, f("usps_real[]", x), f("usps_real[]", xdot),
                          f("usps_real[]", log))
"""


def _memcheck_errors_in_usps(script, tmp_path):
    """Run a Python script under valgrind; the memcheck errors whose stack passes through usps code.

    The dynamic loader's own reports (strncmp in ld.so) are not ours and are left out by that filter."""
    log = tmp_path / "vg.log"
    env = dict(os.environ, PYTHONMALLOC="malloc")
    r = subprocess.run(["valgrind", "--leak-check=no", f"--log-file={log}", sys.executable, "-c", script],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    blocks = re.split(r"\n==\d+== \n", log.read_text())
    return r, [b for b in blocks if re.search(r"== (Invalid|Conditional|Use of)", b) and
               re.search(r"usps_|_cusps", b)]


@pytest.mark.slow
@pytest.mark.toolchain
def test_binding_entry_points_with_wrong_lengths_under_valgrind(tmp_path):
    assert shutil.which("valgrind"), "valgrind missing: `make test` installs it"
    r, errors = _memcheck_errors_in_usps(VALGRIND_SCRIPT, tmp_path)
    assert f"refused {len(BINDING_CASES)} of {len(BINDING_CASES)}" in r.stdout, r.stdout + r.stderr[-2000:]
    assert errors == []
    # and valgrind does see it when the same short buffer reaches the C unchecked
    _, control = _memcheck_errors_in_usps(VALGRIND_CONTROL, tmp_path)
    assert control and any("usps_sim_derivative" in b or "derivative" in b for b in control)


@pytest.mark.parametrize("case", sorted(API_CASES))
def test_api_rejects_bad_input_by_name(case):
    make, message = API_CASES[case]
    with pytest.raises(UspsError) as e:
        make()
    assert message in str(e.value)


@pytest.mark.parametrize("text,message", [
    ("family = 'payload'\n[params\n", "not valid TOML"),
    ("family = 'drone'\n", "family must be one of"),
    ("family = 'payload'\nduration = 'long'\n", "duration must be a number"),
    ("family = 'payload'\n[initial]\ng1 = [1, 2]\n", "initial.g1 must be a number or a list of 3"),
    ("family = 'payload'\n[trajectory]\nradius = 1.0\n", "trajectory.radius is not a trajectory field"),
])
def test_malformed_scenario_toml(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UspsError) as e:
        sim.simulate(str(path))
    assert message in str(e.value)


# --- leaving the model's domain during a run ------------------------------------------------------

def payload(**gains):
    return SimConfig(params=Params(), gains=Gains.for_controller("payload", "nested-sat", **gains),
                     trajectory=Trajectory(center=(3.0, 0.0, 2.5)))


L = bindings.lib()
S = {name: code for code, (name, _) in enumerate(spec.STATUS)}


def run_until_stop(cfg, x0, dt=0.001, n=20000):
    status, stop, X, A = L.run(cfg, np.asarray(x0, float), dt, n, 1)
    assert len(X) == stop + 1 and np.all(np.isfinite(X)) and np.all(np.isfinite(A))
    return status, stop


def test_swing_beyond_the_guard_stops_the_run():
    cfg = payload(kc1=(10.0, 10.0, 2.0), kc2=(0.05, 0.05, 4.0))
    x0 = scenarios.load("fig2a").initial_state(cfg, {"qx": 0.0, "qy": 0.0, "qz": 2.5, "g1": 0.0, "g2": 0.0})
    status, stop = run_until_stop(cfg, x0)
    assert status == S["USPS_E_SWING"] and 0 < stop < 20000


def test_pitch_at_the_singularity_stops_the_run():
    sc = scenarios.load("fig3a")
    cfg = sc.config("pd")
    x0 = sc.initial_state(cfg, {"theta": 1.45, "wy": 5.0})
    status, stop = run_until_stop(cfg, x0)
    assert status == S["USPS_E_PITCH"] and 0 < stop < 100


def test_commanded_force_pointing_down_stops_the_run():
    cfg = SimConfig(gains=Gains.for_controller("payload", "pd", kc1=(20.0, 20.0, 2.0), kc2=(1.0, 1.0, 4.0)),
                    trajectory=Trajectory(center=(3.0, 0.0, 2.5)))
    x0 = np.zeros(19)
    x0[2] = 2.5
    status, stop = run_until_stop(cfg, x0)
    assert status == S["USPS_E_THRUST_DIR"] and 0 < stop < 20000


def test_non_finite_state_stops_the_run():
    """Absurd attitude gains overflow the torque within a few steps: NaN/Inf never flows on."""
    cfg = payload(ktau1=(1e300,) * 3, ktau2=(1e300,) * 3)
    x0 = np.zeros(19)
    x0[2] = 2.5
    status, stop = run_until_stop(cfg, x0)
    assert status == S["USPS_E_NONFINITE"] and stop < 20000


def test_slack_tether_scenario():
    res = sim.simulate("slack")
    assert res.status_name == "USPS_E_SLACK"
    assert 1.0 < res.stop_time < 10.0 and np.all(res.tension > 0) and np.all(np.isfinite(res.x))


# --- fuzzing under ASan + UBSan, memcheck ------------------------------------------------------

@pytest.mark.slow
@pytest.mark.toolchain
def test_fuzz_entry_points_under_sanitizers(tmp_path):
    assert shutil.which("clang"), "clang missing: `make test` installs it"
    exe = tmp_path / "fuzz"
    subprocess.run(["clang", "-g", "-O1", "-std=c99", "-fsanitize=fuzzer,address,undefined",
                    "-fno-sanitize-recover=undefined", f"-I{GENERATED}", str(CSRC / "fuzz" / "fuzz_entry_points.c"),
                    *map(str, RUNTIME), "-lm", "-o", str(exe)], check=True)
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    r = subprocess.run([str(exe), f"-max_total_time={FUZZ_SECONDS}", "-max_len=512", "-seed=1", str(corpus)],
                       capture_output=True, text=True, cwd=tmp_path)
    runs = re.search(r"Done (\d+) runs", r.stderr)
    print(f"fuzzing: {runs.group(1) if runs else '?'} inputs in {FUZZ_SECONDS} s")
    assert r.returncode == 0 and runs and int(runs.group(1)) > 1000, r.stderr[-3000:]


@pytest.mark.slow
@pytest.mark.toolchain
def test_c_harness_under_valgrind(tmp_path):
    assert shutil.which("valgrind"), "valgrind missing: `make test` installs it"
    exe = tmp_path / "harness"
    subprocess.run(["gcc", *STRICT, "-g", "-O1", f"-I{GENERATED}", f"-I{CSRC}", str(CSRC / "harness" / "harness.c"),
                    *map(str, RUNTIME), "-lm", "-o", str(exe)], check=True)
    r = subprocess.run(["valgrind", "-q", "--error-exitcode=1", "--leak-check=full", str(exe)], capture_output=True,
                       text=True)
    assert r.returncode == 0 and "0 failures" in r.stdout, r.stdout + r.stderr


@pytest.mark.toolchain
@pytest.mark.parametrize("precision", [[], ["-DUSPS_SINGLE_PRECISION"]], ids=["double", "single"])
def test_env_pool_is_one_thread_under_thread_sanitizer(tmp_path, precision):
    """usps_env_pool (the vector env's threads) gives what usps_env_step gives on one thread, byte for byte, with 2
    and 3 threads, and ThreadSanitizer finds no race (it exits 66 on one); strict-clean with gcc."""
    assert shutil.which("clang"), "clang missing: `make test` installs it"
    sources = [str(CSRC / "harness" / "env_pool.c"), str(CSRC / "usps_env_pool.c"), *map(str, RUNTIME)]
    subprocess.run(["gcc", *STRICT, "-O2", "-pthread", *precision, f"-I{GENERATED}", f"-I{CSRC}", "-c",
                    str(CSRC / "usps_env_pool.c"), "-o", str(tmp_path / "pool.o")], check=True)
    exe = tmp_path / "env_pool"
    subprocess.run(["clang", "-std=c99", "-g", "-O1", "-fsanitize=thread", "-pthread", *precision, f"-I{GENERATED}",
                    f"-I{CSRC}", *sources, "-lm", "-o", str(exe)], check=True)
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode == 0 and "0 failures" in r.stdout and "ThreadSanitizer" not in r.stderr, r.stdout + r.stderr


# --- numerical edge: M singular at γ₂ = ±π/2 -----------------------------------------------------

def exact_fdyn(xi1, xi2, F, p):
    """ξ̇₂ in 50-digit arithmetic (mpmath), from the reference's M, C, G."""
    with mpmath.workdps(50):
        x1 = [mpmath.mpf(v) for v in xi1]
        s1, c1, s2, c2 = mpmath.sin(x1[3]), mpmath.cos(x1[3]), mpmath.sin(x1[4]), mpmath.cos(x1[4])
        m_q, m_p, l, g = [mpmath.mpf(v) for v in p]
        d1, d2 = mpmath.mpf(xi2[3]), mpmath.mpf(xi2[4])
        M = mpmath.matrix([[m_q + m_p, 0, 0, m_p * l * c1 * c2, -m_p * l * s1 * s2],
                           [0, m_q + m_p, 0, 0, m_p * l * c2],
                           [0, 0, m_q + m_p, m_p * l * s1 * c2, m_p * l * c1 * s2],
                           [m_p * l * c1 * c2, 0, m_p * l * s1 * c2, m_p * l**2 * c2**2, 0],
                           [-m_p * l * s1 * s2, m_p * l * c2, m_p * l * c1 * s2, 0, m_p * l**2]])
        Cm = mpmath.matrix([[0, 0, 0, -m_p * l * (d1 * s1 * c2 + d2 * c1 * s2),
                             -m_p * l * (d1 * c1 * s2 + d2 * s1 * c2)],
                            [0, 0, 0, 0, -m_p * l * d2 * s2],
                            [0, 0, 0, m_p * l * (d1 * c1 * c2 - d2 * s1 * s2), m_p * l * (d2 * c1 * c2 - d1 * s1 * s2)],
                            [0, 0, 0, -m_p * l**2 * d2 * c2 * s2, -m_p * l**2 * d1 * c2 * s2],
                            [0, 0, 0, m_p * l**2 * d1 * c2 * s2, 0]])
        G = mpmath.matrix([0, 0, (m_q + m_p) * g, m_p * g * l * s1 * c2, m_p * g * l * c1 * s2])
        u = mpmath.matrix([F[0], F[1], F[2], 0, 0])
        a = mpmath.lu_solve(M, u - Cm * mpmath.matrix([mpmath.mpf(v) for v in xi2]) - G)
        return np.array([float(v) for v in a])


def edge_errors(delta, lib, n=20, seed=0):
    """(arithmetic error, total error) of fdyn at |γ₂| = π/2 − δ, relative, worst of n random states.

    arithmetic: exact fdyn at the inputs as this precision stores them (the code's own error);
    total: exact fdyn at the double inputs, i.e. including the rounding of the state to this precision,
    which the condition number ~ 2 tan γ₂ amplifies.
    """
    rng = np.random.default_rng(seed)
    arithmetic = total = 0.0
    p = np.array(Params().vector)
    F = np.array([0.0, 0.0, 13.0])
    for _ in range(n):
        g2 = (math.pi / 2 - delta) * rng.choice([-1, 1])
        xi1 = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1.2, 1.2), g2])
        xi2 = rng.uniform(-1, 1, 5)
        stored = [np.asarray(v, dtype=lib.dtype).astype(float) for v in (xi1, xi2, F, p)]
        got = lib.call("usps_fdyn", *stored)
        want_stored, want_true = exact_fdyn(*stored), exact_fdyn(xi1, xi2, F, p)
        arithmetic = max(arithmetic, np.linalg.norm(got - want_stored) / np.linalg.norm(want_stored))
        total = max(total, np.linalg.norm(got - want_true) / np.linalg.norm(want_true))
    return arithmetic, total


def test_error_growth_towards_the_singularity_and_the_guard():
    """fdyn as γ₂ → π/2 in double and float: the block-elimination arithmetic stays at rounding level;
    what grows is the conditioning (state rounding × 2 tan γ₂). The guard USPS_SWING_LIMIT is where
    single precision's total error is still ≤ 1e-5."""
    guard_delta = math.pi / 2 - spec.SWING_LIMIT
    deltas = (1e-1, guard_delta, 1e-2, 1e-3, 1e-4, 1e-6)
    rows = [(d, edge_errors(d, L), edge_errors(d, bindings.lib("single"))) for d in deltas]
    print("\n pi/2-|g2|   double arith.  double total   single arith.  single total")
    for d, (da, dt_), (sa, st_) in rows:
        print(f" {d:9.2e}   {da:11.2e}   {dt_:11.2e}   {sa:11.2e}   {st_:11.2e}")
    for _, (da, _), (sa, _) in rows:
        assert da < 1e-14 and sa < 1e-6  # no algorithmic loss even at 1e-6 rad from the singularity
    guard = rows[1]
    assert guard[1][1] < 1e-13 and guard[2][1] < 1e-5
    assert rows[-1][2][1] > 100 * guard[2][1]  # the conditioning loss past the guard is real


# --- concurrency ------------------------------------------------------------------------------

def test_batch_from_several_threads_equals_serial():
    sc = scenarios.load("fig2a")
    cfg = sc.config("nested-sat")
    rng = np.random.default_rng(3)
    x0 = np.tile(sc.initial_state(cfg), (16, 1))
    x0[:, 0:3] += rng.uniform(-0.5, 0.5, (16, 3))
    serial = [L.batch([cfg], x0[i:i + 4], 0.005, 2000) for i in range(0, 16, 4)]
    results = [None] * 4

    def work(k):
        results[k] = L.batch([cfg], x0[4 * k:4 * k + 4], 0.005, 2000)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(serial, results):
        assert np.array_equal(a["x_final"], b["x_final"]) and np.array_equal(a["status"], b["status"])


# a struct that points to a waypoint table owns it: under valgrind, no read of freed memory after the cache of
# recent tables (made small here, so that it is cheap to evict) has dropped the controller's
VALGRIND_ROUTE = """
import gc
import numpy as np
import usps
from usps.core import bindings
bindings._KEEP = 2
ctrl = usps.Controller("fig2a", "pd", trajectory=usps.Waypoints([[0, 0, 0], [1, 0, 0]], times=[0, 2]))
sims = [bindings.lib().sim_config(usps.SimConfig(trajectory=usps.Waypoints([[0, 0, 0], [0, 1, 0]], times=[0, 2])))]
for k in range(6):
    bindings.lib().reference_at(usps.Waypoints([[0, 0, 0], [k + 2.0, 0, 0]], times=[0, 3]), 1.0)
gc.collect()
print("F", ctrl.step(1.0, np.zeros(16))[0])
r = bindings.lib().ffi.new("usps_reference*")
print("eval", bindings.lib().lib.usps_trajectory_eval(bindings.lib().ffi.addressof(sims[0], "traj"), 1.0, r))
"""


@pytest.mark.slow
@pytest.mark.toolchain
def test_waypoint_tables_live_as_long_as_their_structs_under_valgrind(tmp_path):
    assert shutil.which("valgrind"), "valgrind missing: `make test` installs it"
    r, errors = _memcheck_errors_in_usps(VALGRIND_ROUTE, tmp_path)
    assert "F " in r.stdout and "eval 0" in r.stdout, r.stdout + r.stderr[-2000:]
    assert errors == []


def test_x0_given_with_a_scenario_is_its_initial_state():
    x = np.zeros(16 + spec.N_CHIBAR)  # the simulator's state: the plant's, then the integrator's
    x[spec.PAYLOAD_STATE.index("qz")] = 1.25
    r = sim.simulate("fig2a", x0=x, duration=0.1)
    assert np.array_equal(r.x[0], x)
    named = sim.simulate("fig2a", x0={"qz": 1.25}, duration=0.1)
    assert np.array_equal(named.x, r.x)


# every public callable of `usps`, each keyword in turn given values of the wrong kind
BAD_VALUES = [None, "abc", 10**400, math.nan, -1, True, [1, "a"], {"a": 1}, np.zeros(3), b"x", object()]


def test_every_public_callable_refuses_a_wrong_value_by_name():
    import inspect
    import warnings

    import usps

    found, tried = [], set()
    for name in (n for n in usps.__all__ if n not in ("spec", "sweep", "UspsError", "CError")):
        obj = getattr(usps, name)
        if not callable(obj):
            continue
        keywords = [p.name for p in inspect.signature(obj).parameters.values()
                    if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        tried.add(name)
        for key in keywords:
            for value in BAD_VALUES:
                kw: dict = {key: value}
                if name in ("simulate", "Controller") and key != "scenario":
                    kw = {"scenario": "fig2a", **kw}
                if name == "simulate":
                    kw.setdefault("duration", 0.05)
                if name == "Waypoints" and key != "points":
                    kw = {"points": [[0, 0, 0], [1, 0, 0]], "times": [0, 1], **kw}
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        obj(**kw)
                except (UspsError, usps.CError):
                    pass
                except TypeError as e:  # Python's own for a keyword a signature does not take alone
                    if "required" not in str(e):
                        found.append(f"{name}({key}={value!r:.20}): {type(e).__name__}: {e}")
                except Exception as e:
                    found.append(f"{name}({key}={value!r:.20}): {type(e).__name__}: {e}")
    assert found == []
    assert {"simulate", "Controller", "Waypoints", "Params", "Gains", "SimConfig", "Loop", "Noise"} <= tried


def test_the_fast_paths_name_a_wrong_argument():
    L = bindings.lib()
    with pytest.raises(UspsError, match="function 'usps_nope' is not a generated function"):
        L.call("usps_nope", np.zeros(3))
    with pytest.raises(UspsError, match="is not a generated function"):
        L.packed(3)
    packed = L.packed("usps_fdyn")
    for z in ([0.0] * 17, np.zeros(34)[::2], np.zeros(17, dtype=np.float32), np.zeros(16), "abc", None):
        with pytest.raises(UspsError, match="packed input must be a contiguous double NumPy array of 17 entries"):
            packed(z)
    assert packed(np.zeros(17)).shape == (5,)
