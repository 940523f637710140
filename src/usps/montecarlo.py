"""Monte Carlo over initial conditions through the batch C API, on several threads (the C releases the GIL)."""

import numbers
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from usps import bindings, scenarios, sim, spec
from usps.config import UspsError, short


# in-process runs keep their initial and final states in memory (a few hundred bytes each)
MAX_RUNS = 10**7


class Interrupted(Exception):
    """Ctrl-C during a sweep: ``table`` holds the runs that finished (``done`` of them), in run order."""

    def __init__(self, table, done):
        super().__init__(f"interrupted after {done} runs")
        self.table, self.done = table, done


def _real(name, v, low, high):
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not low <= v <= high:
        raise UspsError(name, f"must be a number in [{low:g}, {high:g}], got {short(v)}")
    return float(v)


def _whole(name, v, low, high):
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not low <= v <= high:
        raise UspsError(name, f"must be a whole number in [{low}, {high}], got {short(v)}")
    return int(v)


def initial_conditions(sc, cfg, n, seed=0, spread=0.5, gamma_max_deg=10.0):
    """The scenario's initial state with uniform perturbations of position (± spread m) and swing (± gamma_max)."""
    spread = _real("spread", spread, 0.0, 1e3)
    gamma_max_deg = _real("gamma_max", gamma_max_deg, 0.0, 84.9)
    rng = np.random.default_rng(seed)
    blocks = spec.state_slices(cfg.gains.has_payload)
    x0 = np.tile(sc.initial_state(cfg), (n, 1))
    x0[:, blocks["q"]] += rng.uniform(-spread, spread, (n, 3))
    if cfg.gains.has_payload:
        x0[:, blocks["gamma"]] = np.radians(rng.uniform(-gamma_max_deg, gamma_max_deg, (n, 2)))
    return x0


def run(scenario, controller=None, n=1000, seed=0, spread=0.5, gamma_max_deg=10.0, duration=None, dt=None,
        threads=2, chunk=64, settle_tol=0.02, progress=None, precision="double", params=None, gains=None) -> dict:
    """n runs from perturbed initial states through the batch C API on ``threads`` threads; a table of columns.

    Every argument is checked before any run (the same step rules as ``sim.simulate``). Ctrl-C raises
    ``Interrupted`` carrying the runs that finished."""
    sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
    cfg = sc.config(controller, None, params, gains)
    n = _whole("n", n, 1, MAX_RUNS)
    threads = _whole("threads", threads, 1, 1024)
    chunk = _whole("chunk", chunk, 1, MAX_RUNS)
    seed = _whole("seed", seed, 0, 2**63 - 1)
    settle_tol = _real("settle_tol", settle_tol, 1e-12, 1e6)
    duration = sc.duration if duration is None else duration
    dt = sc.dt if dt is None else dt
    n_steps = sim.steps(duration, dt)
    dt = float(dt)
    x0 = initial_conditions(sc, cfg, n, seed, spread, gamma_max_deg)
    lib = bindings.lib(precision)
    starts = list(range(0, n, chunk))
    parts = [None] * len(starts)
    done = 0

    def work(k):
        s = starts[k]
        return k, lib.batch([cfg], x0[s:s + chunk], dt, n_steps, settle_tol)

    pool = ThreadPoolExecutor(max_workers=threads)
    try:
        for k, out in pool.map(work, range(len(starts))):
            parts[k] = out
            done += len(out["status"])
            if progress:
                progress(done, n)
    except KeyboardInterrupt:
        pool.shutdown(wait=True, cancel_futures=True)  # the chunks already in C finish; the rest never start
        finished = [p for p in parts if p is not None]  # map yields in order: a prefix of the runs
        if not finished:
            raise Interrupted({}, 0) from None
        table = _table(cfg, lib, x0[:sum(len(p["status"]) for p in finished)], finished, n_steps, dt, settle_tol)
        raise Interrupted(table, len(table["status"])) from None
    pool.shutdown()
    return _table(cfg, lib, x0, parts, n_steps, dt, settle_tol)


def _table(cfg, lib, x0, parts, n_steps, dt, settle_tol):
    n = len(x0)
    out = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    # the reference at the end, by the generated evaluator the runs themselves used
    qd_final = lib.reference_at(cfg.trajectory, n_steps * dt)[0][0]
    blocks = spec.state_slices(cfg.gains.has_payload)
    final_err = np.linalg.norm(out["x_final"][:, blocks["q"]] - qd_final, axis=1)
    names = cfg.state_names
    table = {
        **{f"{name}_0": x0[:, names.index(name)] for name in spec.XI1[:3]},
        **{f"{name}_0": x0[:, names.index(name)] if name in names else np.zeros(n) for name in spec.XI1[3:]},
        "status": out["status"], "stop_time": out["stop_step"] * dt, "final_error": final_err,
        "t_settle": out["t_settle"], "max_swing": out["max_swing"], "min_tension": out["min_tension"],
    }
    table["converged"] = (out["status"] == 0) & (final_err < settle_tol)
    return table
