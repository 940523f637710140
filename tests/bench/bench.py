"""`make bench`: usps against what a user would pick instead, side by side in one run.

Writes out/bench.md and out/bench.json: medians over repeated runs, min–max spread, ratios against
baselines measured in the same run (the machine is shared and noisy), and the machine it ran on.
"""

import json
import os
import pathlib
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from usps.settings.config import Params

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
OUT = ROOT / "out"
CSRC = ROOT / "csrc"
GENERATED = ROOT / "generated"
CFLAGS = ["-O2", "-std=c99"]
REPEATS = int(os.environ.get("USPS_BENCH_REPEATS", "11"))


def spread(samples):
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples), "n": len(samples)}


def timed(f, repeats=REPEATS, inner=1):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out.append((time.perf_counter() - t0) / inner)
    return spread(out)


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], check=True, capture_output=True, text=True, **kw).stdout


# --- 1. forward dynamics in a C timing loop ---------------------------------------------------

def symforce_fdyn(tmp):
    """SymForce C++ of the same closed-form ξ̇₂ (the derivation's expressions), generated here."""
    import symforce

    symforce.set_symbolic_api("sympy")
    import symforce.symbolic as sf
    from symforce import codegen

    from derive import model

    def fdyn(xi1: sf.V5, xi2: sf.V5, F: sf.V3, p: sf.V4) -> sf.V5:
        subs = model.bind([xi1[k] for k in range(5)], [xi2[k] for k in range(5)], [F[k] for k in range(3)],
                          [p[k] for k in range(4)])
        return sf.V5(model.accelerations().xreplace(subs))

    cg = codegen.Codegen.function(fdyn, config=codegen.CppConfig())
    out = cg.generate_function(output_dir=tmp / "symforce", skip_directory_nesting=True)
    return pathlib.Path(out.generated_files[0]).parent


def casadi_generic_fdyn(tmp):
    """CasADi's own C of a generic solve M \\ (u − C ξ₂ − G) from the same M, C, G."""
    import casadi as ca

    from derive import dynamics, model

    conv = dynamics.converter()
    M = conv(model.mass_matrix())
    rhs = conv(model.input_vector() - model.coriolis_matrix() * model.xi2 - model.gravity_vector())
    f = ca.Function("casadi_solve_fdyn", [dynamics.xi1, dynamics.xi2, dynamics.F, dynamics.p], [ca.solve(M, rhs)])
    cg = ca.CodeGenerator("casadi_solve_fdyn.c", {"with_header": True})
    cg.add(f)
    d = tmp / "casadi"
    d.mkdir(exist_ok=True)
    cwd = os.getcwd()
    os.chdir(d)
    try:
        cg.generate()
    finally:
        os.chdir(cwd)
    from derive import codegen
    return d, codegen.op_counts(f)




def c_fdyn(tmp):
    import casadi as ca  # noqa: F401  (installed: the generic solve is generated here)

    src = CSRC / "bench" / "bench_fdyn.c"
    sf_dir = symforce_fdyn(tmp)
    cs_dir, cs_ops = casadi_generic_fdyn(tmp)
    variants = {
        "usps_fdyn (double)": (["gcc", *CFLAGS, "-DIMPL_USPS", f"-I{GENERATED}", src, GENERATED / "usps_fdyn.c"], []),
        "usps_fdyn (single)": (["gcc", *CFLAGS, "-DIMPL_USPS", "-DUSPS_SINGLE_PRECISION", f"-I{GENERATED}", src,
                                GENERATED / "usps_fdyn.c"], []),
        "SymForce C++ (closed form)": (["g++", "-O2", "-x", "c++", "-DIMPL_SYMFORCE", "-I/usr/include/eigen3",
                                        f"-I{sf_dir}", f"-I{GENERATED}", "-include", "Eigen/Dense", "-include",
                                        "cstdlib", src], []),
        "CasADi C, generic solve": (["gcc", *CFLAGS, "-DIMPL_CASADI", f"-I{cs_dir}", f"-I{GENERATED}", src,
                                     cs_dir / "casadi_solve_fdyn.c"], []),
        "floor: sin+cos of the two swing angles": (["gcc", *CFLAGS, f"-I{GENERATED}", src], []),
    }
    results = {}
    for name, (cmd, _) in variants.items():
        exe = tmp / f"bench_{len(results)}"
        run([*cmd, "-DREPS=" + str(REPEATS), "-o", exe, "-lm"])
        samples = [float(x) for x in run([exe, "2000000"]).split()]
        results[name] = spread(samples)
    from derive import codegen, dynamics

    ops = {"usps_fdyn": codegen.op_counts(dynamics.forward_dynamics()), "CasADi generic solve": cs_ops}
    return results, ops


# --- 2. Python-level single-state call ---------------------------------------------------------

def python_call():
    import sympy as sp

    from derive import dynamics, model
    from usps.core import bindings
    from usps.sim import reference

    L = bindings.lib()
    rng = np.random.default_rng(0)
    states = [np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 5), [0, 0, 13.0],
                              Params().vector]) for _ in range(256)]
    packed = L.packed("usps_fdyn")
    f_ca = dynamics.forward_dynamics()
    f_sp = sp.lambdify((model.xi1, model.xi2, model.F, model.PARAMS), model.accelerations())
    n = 20000

    def loop(g, count):
        def go():
            for k in range(count):
                g(states[k & 255])
        return go

    out = {
        "usps binding, packed (bindings.Lib.packed)": timed(loop(packed, n), inner=n),
        "usps binding, generic (bindings.Lib.call)": timed(loop(lambda z: L.call("usps_fdyn", z[:5], z[5:10], z[10:13],
                                                                                   z[13:]), n // 10), inner=n // 10),
        "CasADi Function call": timed(loop(lambda z: f_ca(z[:5], z[5:10], z[10:13], z[13:]), n // 10), inner=n // 10),
        "NumPy reference (numpy.linalg.solve)": timed(loop(lambda z: reference.accelerations(
            list(z[:5]), list(z[5:10]), list(z[10:13]), list(z[13:])), n // 10), inner=n // 10),
        "SymPy lambdify": timed(loop(lambda z: f_sp(z[:5], z[5:10], z[10:13], z[13:]), n // 10), inner=n // 10),
    }
    return {k: {kk: (vv * 1e9 if kk != "n" else vv) for kk, vv in v.items()} for k, v in out.items()}


# --- 3. closed-loop RK4 step --------------------------------------------------------------------

def closed_loop():
    import casadi as ca

    from derive import controllers, dynamics
    from usps.core import bindings
    from usps.settings import scenarios
    from usps.sim import reference

    sc = scenarios.load("fig2a")
    cfg = sc.config("nested-sat")
    x0 = sc.initial_state(cfg)
    dt = 1e-3
    L = bindings.lib()

    n_c = 30000
    c = timed(lambda: L.run(cfg, x0, dt, n_c, n_c), repeats=5)
    n_ref = 50
    ref = timed(lambda: reference.simulate(cfg, x0, dt, n_ref), repeats=3)

    # the same closed loop in CasADi's VM: the two loops of (20) + plant, one RK4 step, mapaccum over N steps
    from usps import spec

    outer, inner = controllers.command_kernel("payload", 20, "tanh"), controllers.attitude_kernel()
    plant = dynamics.payload_plant()
    P = ca.DM(cfg.params.vector)
    J = ca.DM(list(cfg.params.J))
    gains = cfg.gains
    k = ca.DM([v for name in spec.GAIN_VECTORS for v in getattr(gains, name)] +
              [getattr(gains, name) for name in spec.GAIN_SCALARS] + [float(gains.compensate)])
    r = ca.DM([*cfg.trajectory.center] + [0.0] * (spec.N_REFERENCE - 3))
    x = ca.SX.sym("x", len(cfg.state_names))
    blocks = spec.PAYLOAD
    plant_x, chibar = x[0:spec.N_PAYLOAD_STATE], x[spec.N_PAYLOAD_STATE:]
    _, F, theta_c, dtheta_c, ddtheta_c, dchibar = outer(plant_x, chibar, r, ca.DM.zeros(3), P, k)
    _, tau = inner(plant_x[blocks["Theta"]], plant_x[blocks["omega"]], theta_c, dtheta_c, ddtheta_c, J, k)
    f = ca.Function("f", [x], [ca.vertcat(plant(plant_x, F, tau, ca.DM.zeros(3), P, J), dchibar)])
    X = ca.SX.sym("X", 19)
    k1 = f(X)
    k2 = f(X + dt / 2 * k1)
    k3 = f(X + dt / 2 * k2)
    k4 = f(X + dt * k3)
    step = ca.Function("step", [X], [X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    n_vm = 2000
    acc = step.mapaccum("acc", n_vm)
    vm = timed(lambda: acc(x0), repeats=3)
    # the VM's last state agrees with the C simulator's
    _, _, Xc, _ = L.run(cfg, x0, dt, n_vm, n_vm)
    agree = float(np.abs(np.array(acc(x0))[:, -1] - Xc[-1]).max())
    per_step = {"C simulator (usps_sim_run)": c["median"] / n_c, "CasADi VM (mapaccum)": vm["median"] / n_vm,
                "NumPy reference": ref["median"] / n_ref}
    return {name: {"s_per_step": v, "sim_s_per_wall_s": dt / v} for name, v in per_step.items()}, agree


# --- 3c. the flight-like loop against the ideal one ----------------------------------------------------

def flight_loop():
    """A closed-loop step with every part of the flight-like loop on (250 Hz control, one period of delay, a
    controller model, unknown d, wind with Dryden gusts, drag, noise, rotors with lag) against the paper's ideal
    step, same plant and controller, interleaved in the same run."""
    import dataclasses

    from usps.core import bindings
    from usps.settings import scenarios
    from usps.settings.flight import Actuators, Drag, Loop, Noise, Wind

    sc = scenarios.load("fig2a")
    cfg = sc.config("nested-sat")
    x0 = sc.initial_state(cfg)
    flight = dataclasses.replace(
        cfg, loop=Loop(250.0, 1), controller_model=dataclasses.replace(cfg.params, m_p=0.25), disturbance_known=False,
        wind=Wind(mean=(2.0, 0.0, 0.0), turbulence="dryden", intensity=0.5, seed=1),
        drag=Drag(uav_cd_area=0.05, payload_cd_area=0.02),
        noise=Noise(seed=1, position=0.01, velocity=0.02, swing=0.01, swing_rate=0.02, attitude=0.005, body_rate=0.01),
        actuators=Actuators(0.2, 0.016, 6.6, 0.02))
    # the same physics with the controller at every RK4 stage (no tick: no delay, no noise): the cost of the
    # plant-side parts alone
    continuous = dataclasses.replace(flight, loop=Loop(), noise=None)
    L, dt, n = bindings.lib(), 1e-3, 30000
    t = {"ideal": [], "flight": [], "continuous": []}
    for _ in range(REPEATS):  # interleaved, so all see the same machine load
        for name, c in (("ideal", cfg), ("flight", flight), ("continuous", continuous)):
            t[name].append(timed(lambda c=c: L.run(c, x0, dt, n, n), repeats=1)["median"])
    statuses = [int(L.run(c, x0, dt, n, n)[0]) for c in (flight, continuous)]
    ideal = np.array(t["ideal"])
    return {"ideal_us": float(np.median(ideal)) / n * 1e6, "flight_us": float(np.median(t["flight"])) / n * 1e6,
            "continuous_us": float(np.median(t["continuous"])) / n * 1e6,
            "ratio": float(np.median(np.array(t["flight"]) / ideal)),
            "continuous_ratio": float(np.median(np.array(t["continuous"]) / ideal)), "statuses": statuses}


# --- 3d. the cable on S² against the paper's angles ------------------------------------------------------

def plant_timer(tmp, reps, single=False):
    """The C timing loop of one RK4 plant step (csrc/bench/bench_plant.c), built in tmp (in double, or in single as
    the extension builds it): prints "angles_ns s2_ns" reps times."""
    exe = tmp / ("bench_plant_single" if single else "bench_plant")
    run(["gcc", *CFLAGS, *(["-DUSPS_SINGLE_PRECISION"] if single else []), f"-DREPS={reps}", f"-I{GENERATED}",
         CSRC / "bench" / "bench_plant.c",
         *(GENERATED / f"{name}.c" for name in ("usps_plant_payload", "usps_plant_payload_s2", "usps_tether_angles",
                                                "usps_tether_direction")), "-o", exe, "-lm"])
    return exe


def tether_plant(tmp):
    """One RK4 plant step, angles against S² (with its projection and chart), C timing loop, same binary; and the
    closed loop (18) on each, interleaved."""
    import dataclasses

    from usps.core import bindings
    from usps.settings import flight, scenarios

    rows = [[float(v) for v in line.split()] for line in run([plant_timer(tmp, REPEATS), "200000"]).splitlines()]
    angles, s2 = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    sc = scenarios.load("fig2a")
    cfg = sc.config("pd")
    cfg_s2 = dataclasses.replace(cfg, tether=flight.build("tether", {"model": "s2"}))
    x0, L, n = sc.initial_state(cfg), bindings.lib(), 20000
    loop = {"angles": [], "s2": []}
    for _ in range(REPEATS):
        for name, c in (("angles", cfg), ("s2", cfg_s2)):
            loop[name].append(timed(lambda c=c: L.run(c, x0, 1e-3, n, n), repeats=1)["median"] / n * 1e9)
    return {"plant_angles_ns": spread(angles), "plant_s2_ns": spread(s2), "plant_ratio": float(np.median(s2 / angles)),
            "loop_angles_ns": spread(np.array(loop["angles"])), "loop_s2_ns": spread(np.array(loop["s2"])),
            "loop_ratio": float(np.median(np.array(loop["s2"]) / np.array(loop["angles"])))}


# --- 3b. the controller driven from an external loop ---------------------------------------------------

def controller_step():
    """usps.Controller.step against the raw prechecked C call through cffi with prebuilt structs (its floor),
    and the generic Lib.control that rebuilds every struct per call."""
    import usps
    from usps import sim
    from usps.core import bindings

    ctrl = usps.Controller("fig2a", "pd")
    L = bindings.lib()
    x = np.array(sim.simulate("fig2a", "pd", duration=0.1).x[0, :16])
    n = 20000

    def steps():
        ctrl.reset()  # each repetition flies from t = 0 again: time never goes back within one
        for k in range(n):
            ctrl.step(0.001 * k, x)

    p, k, r, out = L.params(ctrl.config.params), L.gains(ctrl.config.gains), L.reference(np.zeros((5, 3))), \
        L.ffi.new("usps_control*")
    xb, raw = L.ffi.from_buffer("usps_real[]", x), L.lib.usps_control_payload_prechecked

    def raw_calls():
        for _ in range(n):
            raw(p, k, r, xb, L.ffi.NULL, out)

    def generic():
        for _ in range(n // 10):
            L.control(ctrl.config.params, ctrl.config.gains, x, np.zeros((5, 3)))

    return {"Controller.step": timed(steps)["median"] / n,
            "raw C call (cffi, prebuilt structs)": timed(raw_calls)["median"] / n,
            "Lib.control (structs rebuilt per call)": timed(generic)["median"] / (n // 10)}


# --- 4. Monte Carlo ------------------------------------------------------------------------------

def monte_carlo():
    import shutil

    from usps import cli
    from usps.analysis import sweep
    from usps.settings import scenarios

    sc = scenarios.load("fig2a")
    varies = cli.default_varies(sc, "pd", 0.5, 10.0)
    tmp = pathlib.Path(tempfile.mkdtemp())
    try:
        t0 = time.perf_counter()
        summary = sweep.run(sc, varies, n=10000, out=tmp / "mc", duration=30.0, dt=0.005, threads=2, controller="pd")
        wall = time.perf_counter() - t0
        one = timed(lambda: sweep.run(sc, varies, n=1000, out=pathlib.Path(tempfile.mkdtemp(dir=tmp)), duration=30.0,
                                      dt=0.005, threads=1, controller="pd"), repeats=3)
        two = timed(lambda: sweep.run(sc, varies, n=1000, out=pathlib.Path(tempfile.mkdtemp(dir=tmp)), duration=30.0,
                                      dt=0.005, threads=2, controller="pd"), repeats=3)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"runs": 10000, "wall_s": wall, "converged": summary["converged"],
            "thread_speedup": one["median"] / two["median"]}


# --- 6. sweeps on Dask against the in-process threads ------------------------------------------------

SWEEP_RUNS = int(os.environ.get("USPS_BENCH_SWEEP_RUNS", "200000"))


def sweep_engines():
    """SWEEP_RUNS Fig. 2(a) runs (30 s at 5 ms) per engine, --engine dask --workers 2 against --engine threads
    with 2 threads, in interleaved halves (threads, Dask, Dask, threads: drifts of this shared machine fall on
    both), the same chunks; each half's results compared bit for bit across engines. Wall time and CPU time
    (this process, and the LocalCluster's worker processes once they exit) per engine."""
    import resource
    import shutil

    from usps import cli
    from usps.analysis import sweep
    from usps.settings import scenarios

    sc = scenarios.load("fig2a")
    varies = cli.default_varies(sc, "pd", 0.5, 10.0)
    tmp = pathlib.Path(tempfile.mkdtemp())
    wall = {"threads": 0.0, "dask": 0.0}
    cpu = {"threads": 0.0, "dask": 0.0}
    legs, same = [], True

    def cpu_now():
        own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime

    try:
        for half, engine in ((0, "threads"), (0, "dask"), (1, "dask"), (1, "threads")):
            kw = dict(threads=2) if engine == "threads" else dict(engine="dask", workers=2)
            c0, t0 = cpu_now(), time.perf_counter()
            sweep.run(sc, varies, n=SWEEP_RUNS // 2, seed=half, out=tmp / f"{engine}{half}", duration=30.0,
                      dt=0.005, chunk=1024, controller="pd", **kw)
            legs.append({"engine": engine, "half": half, "wall_s": time.perf_counter() - t0,
                         "cpu_s": cpu_now() - c0})
            wall[engine] += legs[-1]["wall_s"]
            cpu[engine] += legs[-1]["cpu_s"]
        for half in (0, 1):
            a, b = sweep.read(tmp / f"threads{half}"), sweep.read(tmp / f"dask{half}")
            same &= all(np.array_equal(np.asarray(a.column(c)), np.asarray(b.column(c)))
                        for c in a.column_names if c != "status_name")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    cores = 2
    runs = 2 * (SWEEP_RUNS // 2)
    return {"runs": runs, "threads_s": wall["threads"], "dask_s": wall["dask"], "legs": legs,
            "overhead": wall["dask"] / wall["threads"] - 1, "cpu_threads_s": cpu["threads"],
            "cpu_dask_s": cpu["dask"], "cpu_overhead": cpu["dask"] / cpu["threads"] - 1, "identical": same,
            "runs_per_s_per_core": runs / wall["threads"] / cores,
            "estimate_1e7_on_100_cores_s": 1e7 / (runs / wall["dask"] / cores) / 100}


# --- 7. Gymnasium environments against RotorPy's simulator step --------------------------------------------

ROTORPY_BATCHED_FPS = 60_000  # RotorPy's published batched simulator figure, frames/s on one CPU thread


def gym_envs(rounds=5):
    """Frames per second: RotorPy 3.0's Multirotor.step at a 100 Hz frame (Crazyflie, motor-speed commands at
    hover; its own Gymnasium env needs torch), usps/PayloadHover-v0 through gymnasium.make (fig2a, wrench, a
    100 Hz tick) and the vector entry point with 1024 envs: at the scenario's dt (5 ms, two RK4 steps a frame), at
    dt = the frame (one RK4 step over the held command, as RotorPy's solve_ivp takes the frame) and that in single
    precision; all interleaved, rounds times. Beside them the ceiling of a frame of one RK4 step: the plant's RK4 step
    alone (its four evaluations of (2), the C timing loop of section 3d) on as many threads, in both precisions."""
    import gymnasium
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    import usps.gym  # noqa: F401

    vehicle = Multirotor(quad_params)
    state = dict(vehicle.initial_state)
    hover = {"cmd_motor_speeds": np.full(4, 1788.53)}
    env = gymnasium.make("usps/PayloadHover-v0")
    batches = {name: gymnasium.make_vec("usps/PayloadHover-v0", num_envs=1024, vectorization_mode="vector_entry_point",
                                        **options)
               for name, options in (("vector", {}), ("vector_frame", {"dt": 0.01}),
                                     ("vector_frame_single", {"dt": 0.01, "precision": "single"}))}
    threads = batches["vector"].unwrapped._runs.threads
    a1, a_n = np.zeros(4, np.float32), np.zeros((1024, 4), np.float32)
    env.reset(seed=0)
    for envs in batches.values():
        envs.reset(seed=0)

    def rotorpy(n=300):
        nonlocal state
        t0 = time.perf_counter()
        for _ in range(n):
            state = vehicle.step(state, hover, 0.01)
        return n / (time.perf_counter() - t0)

    def single(n=20000):
        t0 = time.perf_counter()
        for _ in range(n):
            if any(env.step(a1)[2:4]):
                env.reset()
        return n / (time.perf_counter() - t0)

    def vector(envs, n=100):
        t0 = time.perf_counter()
        for _ in range(n):
            envs.step(a_n)
        return 1024 * n / (time.perf_counter() - t0)

    tmp = pathlib.Path(tempfile.mkdtemp())
    plants = {"ceiling": plant_timer(tmp, 1), "ceiling_single": plant_timer(tmp, 1, single=True)}

    def ceiling(exe):  # frames/s on `threads` threads if a frame cost its plant's RK4 step and nothing else
        return threads * 1e9 / float(run([exe, "200000"]).split()[0])

    timers = {"rotorpy": rotorpy, "single": single, **{k: (lambda e=e: vector(e)) for k, e in batches.items()},
              **{k: (lambda e=e: ceiling(e)) for k, e in plants.items()}}
    samples = {k: [] for k in timers}
    for _ in range(rounds):
        for name, f in timers.items():
            samples[name].append(f())
    env.close()
    for envs in batches.values():
        envs.close()
    shutil.rmtree(tmp)
    ratios = {k: statistics.median(s / r for s, r in zip(samples[k], samples["rotorpy"])) for k in samples
              if k != "rotorpy"}
    return {"fps": {k: spread(v) for k, v in samples.items()}, "ratio": ratios, "threads": threads}


def gym_report(g):
    f, r = g["fps"], g["ratio"]

    def fps(k):
        return f"{f[k]['median']:.0f} [{f[k]['min']:.0f}–{f[k]['max']:.0f}]"

    rows = [("rotorpy", "RotorPy 3.0 `Multirotor.step` (Crazyflie, motor speeds at hover, `solve_ivp`)", ""),
            ("single", "`usps/PayloadHover-v0`, one env through `gymnasium.make` (fig2a, wrench, RK4 at 5 ms)",
             "≥ 200×"),
            ("vector", f"the vector entry point, 1 024 envs on {g['threads']} threads, RK4 at 5 ms", "≥ 5 000×"),
            ("vector_frame", "the same at `dt=0.01`: one RK4 step per frame", "≥ 5 000×"),
            ("vector_frame_single", "the same in single precision (`precision=\"single\"`)", "≥ 5 000×"),
            ("ceiling", f"ceiling of `dt=0.01`: the plant's RK4 step alone (C loop, 3d) on {g['threads']} threads", ""),
            ("ceiling_single", "the same in single precision", "")]
    table = "\n".join(f"| {label} | {fps(k)} | {'1×' if k == 'rotorpy' else f'**{r[k]:.0f}×**'} | {goal} |"
                      for k, label, goal in rows)
    per_thread = {k: f[k]["median"] / g["threads"] for k in ("vector", "vector_frame", "vector_frame_single")}
    share = {"double": f["vector_frame"]["median"] / f["ceiling"]["median"],
             "single": f["vector_frame_single"]["median"] / f["ceiling_single"]["median"]}
    return (f"## 7. Gymnasium environments against RotorPy\n\nFrames per second at a 100 Hz frame, interleaved, "
            f"{f['rotorpy']['n']} rounds (medians [min–max]; ratios are medians of per-round ratios):\n\n"
            f"| simulator | frames/s | vs RotorPy | goal |\n|---|---|---|---|\n{table}\n\n"
            f"Per thread against RotorPy's published batched {ROTORPY_BATCHED_FPS} frames/s on one CPU thread "
            f"(the moonshot is 10×): " + ", ".join(f"{k} {v:.0f} ({v / ROTORPY_BATCHED_FPS:.1f}×)"
                                                    for k, v in per_thread.items()) + ".\n\n"
            f"A frame of one RK4 step reaches {share['double']:.0%} of its ceiling in double and "
            f"{share['single']:.0%} in single: the rest of a frame (its command and tick, the first stage's log row, "
            f"the checks, the trajectory, observation, reward and the Python step) costs "
            f"{1 / share['double'] - 1:.1f}× and {1 / share['single'] - 1:.1f}× the plant's RK4 step.\n")


def derive_time():
    samples = []
    for _ in range(3):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "derive", "--out", d], cwd=ROOT, check=True, capture_output=True,
                           env=dict(os.environ, PYTHONHASHSEED="0"))
            samples.append(time.perf_counter() - t0)
    return spread(samples)


def machine():
    cpu = "unknown"
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform(),
            "gcc": run(["gcc", "-dumpfullversion"]).strip()}


def main():
    OUT.mkdir(exist_ok=True)
    if sys.argv[1:] == ["gym"]:  # that section alone: out/bench_gym.md
        (OUT / "bench_gym.md").write_text(gym_report(gym_envs()))
        print((OUT / "bench_gym.md").read_text())
        return
    result = {"machine": machine(), "repeats": REPEATS}
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        print("1. forward dynamics, C timing loop ...", file=sys.stderr)
        result["fdyn_ns"], result["op_counts"] = c_fdyn(tmp)
    print("2. Python single-state call ...", file=sys.stderr)
    result["python_call_ns"] = python_call()
    print("3. closed-loop RK4 step ...", file=sys.stderr)
    result["closed_loop"], result["closed_loop_vm_vs_c_max_diff"] = closed_loop()
    print("3c. flight-like loop against the ideal loop ...", file=sys.stderr)
    result["flight_loop"] = flight_loop()
    print("3d. the S² cable against the angles ...", file=sys.stderr)
    with tempfile.TemporaryDirectory() as d:
        result["tether"] = tether_plant(pathlib.Path(d))
    print("3b. controller object ...", file=sys.stderr)
    result["controller_step_s"] = controller_step()
    print("4. Monte Carlo, 10 000 runs ...", file=sys.stderr)
    result["monte_carlo"] = monte_carlo()
    print(f"6. sweeps, {SWEEP_RUNS} runs: threads against Dask ...", file=sys.stderr)
    result["sweep_engines"] = sweep_engines()
    print("7. Gymnasium environments against RotorPy ...", file=sys.stderr)
    result["gym"] = gym_envs()
    print("5. make derive ...", file=sys.stderr)
    result["derive_s"] = derive_time()
    (OUT / "bench.json").write_text(json.dumps(result, indent=1) + "\n")
    (OUT / "bench.md").write_text(report(result))
    print((OUT / "bench.md").read_text())


def report(r):
    f = r["fdyn_ns"]
    base = f["SymForce C++ (closed form)"]["median"]
    lines = [f"# usps benchmarks\n\nMachine: {r['machine']['cpu']}, {r['machine']['cores']} cores, Python "
             f"{r['machine']['python']}, gcc {r['machine']['gcc']}. Medians of {r['repeats']} repeats unless said; "
             "[min–max]. Ratios are within this run.\n",
             "## 1. Forward dynamics ξ̇₂, C timing loop (inputs varied per call, results consumed)\n",
             "| implementation | ns/eval | [min–max] | vs SymForce |", "|---|---|---|---|"]
    for name, s in f.items():
        lines.append(f"| {name} | {s['median']:.1f} | [{s['min']:.1f}–{s['max']:.1f}] | {s['median'] / base:.2f}× |")
    def ops(v: dict) -> str:
        return ", ".join(f"{n} {kk}" for kk, n in v.items() if kk != "total" and n)

    lines.append("\nOp counts: " + "; ".join(f"{k}: {v['total']} ({ops(v)})" for k, v in r["op_counts"].items()))
    p = r["python_call_ns"]
    ca_call = p["CasADi Function call"]["median"]
    lines += ["\n## 2. Python-level single-state call of ξ̇₂\n",
              "| call | ns/call | [min–max] | speed-up vs CasADi Function |", "|---|---|---|---|"]
    for name, s in p.items():
        lines.append(f"| {name} | {s['median']:.0f} | [{s['min']:.0f}–{s['max']:.0f}] | {ca_call / s['median']:.1f}× |")
    c = r["closed_loop"]
    lines += ["\n## 3. Closed-loop RK4 step (slung payload, (20) + (17) + exact Θ̇_c, Θ̈_c), dt = 1 ms\n",
              "| implementation | µs/step | simulated s per wall s | C speed-up |", "|---|---|---|---|"]
    cs = c["C simulator (usps_sim_run)"]["s_per_step"]
    for name, s in c.items():
        lines.append(f"| {name} | {s['s_per_step'] * 1e6:.2f} | {s['sim_s_per_wall_s']:.1f} | "
                     f"{s['s_per_step'] / cs:.0f}× |")
    lines.append(f"\nCasADi VM and C simulator agree to {r['closed_loop_vm_vs_c_max_diff']:.1e} after 2 s.")
    fl = r["flight_loop"]
    lines += ["\n## 3c. Flight-like loop against the ideal loop ((20), dt = 1 ms, same run, interleaved)\n",
              "Everything on: 250 Hz control with one period of delay, a wrong payload mass in the controller, "
              "unknown d, 2 m/s wind with Dryden gusts, drag on UAV and payload, noise on every state, quad-X rotors "
              "with a 20 ms lag.\n", "| loop | µs/step |", "|---|---|",
              f"| ideal (the paper's) | {fl['ideal_us']:.2f} |",
              f"| flight-like, everything on | {fl['flight_us']:.2f} |",
              f"| the same with the controller at every RK4 stage (no tick: no delay, no noise) | "
              f"{fl['continuous_us']:.2f} |",
              f"\nRatios against the ideal step (median of per-repeat ratios): everything on **{fl['ratio']:.2f}×** "
              f"(goal ≤ 2×: the controller runs once per 4 steps instead of 4 times per step), plant-side parts with "
              f"the continuous controller **{fl['continuous_ratio']:.2f}×**."]
    te = r["tether"]
    lines += ["\n## 3d. The cable on S² against the paper's angles\n",
              "| step | angles ns | S² ns | S² / angles |", "|---|---|---|---|",
              f"| one RK4 plant step (S²: with its projection and chart), C timing loop | "
              f"{te['plant_angles_ns']['median']:.0f} | {te['plant_s2_ns']['median']:.0f} | "
              f"**{te['plant_ratio']:.2f}×** (goal ≤ 1.5×) |",
              f"| the closed loop (18), fig2a, usps_sim_run | {te['loop_angles_ns']['median']:.0f} | "
              f"{te['loop_s2_ns']['median']:.0f} | {te['loop_ratio']:.2f}× |"]
    cs = r["controller_step_s"]
    lines += ["\n## 3b. One controller step from an external loop ((18), payload)\n", "| call | µs/call |", "|---|---|"]
    lines += [f"| {name} | {v * 1e6:.2f} |" for name, v in cs.items()]
    m = r["monte_carlo"]
    d = r["derive_s"]
    lines += [f"\n## 4. Monte Carlo\n\n{m['runs']} Fig. 2(a)-style runs (random initial positions ± 0.5 m, "
              f"swing ± 10°), "
              f"30 s at dt = 5 ms, batch C API on 2 threads: **{m['wall_s']:.1f} s** wall, {m['converged']} converged. "
              f"Two threads against one on 1000 runs: {m['thread_speedup']:.2f}× (the C call releases the GIL).",
              f"\n## 5. make derive\n\n{d['median']:.1f} s [{d['min']:.1f}–{d['max']:.1f}] over {d['n']} runs.\n",
              sweep_report(r["sweep_engines"]), gym_report(r["gym"]),
              "Reproduce: `make bench` (installs SymForce, Eigen and RotorPy for the comparisons).\n"]
    return "\n".join(lines)


def sweep_report(e):
    legs = ", ".join(f"{leg['engine']} {leg['wall_s']:.1f} s" for leg in e["legs"])
    return (f"## 6. Sweeps: Dask against threads\n\n{e['runs']} Fig. 2(a) runs per engine (30 s at 5 ms, random "
            f"initial position ± 0.5 m and swing ± 10°), chunks of 1024, in interleaved halves ({legs}): "
            f"`--engine threads` (2 threads) {e['threads_s']:.1f} s, `--engine dask --workers 2` (a LocalCluster) "
            f"{e['dask_s']:.1f} s: wall-time overhead **{100 * e['overhead']:+.1f} %** (goal ≤ 10 %); CPU time "
            f"{e['cpu_threads_s']:.1f} s against {e['cpu_dask_s']:.1f} s ({100 * e['cpu_overhead']:+.1f} %); results "
            f"identical bit for bit: {e['identical']}. {e['runs_per_s_per_core']:.0f} runs per second per core; at "
            f"the Dask rate 10⁷ runs on 100 cores take ≈ {e['estimate_1e7_on_100_cores_s'] / 60:.0f} min.\n")


if __name__ == "__main__":
    main()
