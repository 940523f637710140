"""Monte Carlo over initial conditions through the batch C API, on several threads (the C releases the GIL)."""

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from usps import bindings, scenarios, spec
from usps.config import UspsError


def initial_conditions(sc, cfg, n, seed=0, spread=0.5, gamma_max_deg=10.0):
    """The scenario's initial state with uniform perturbations of position (± spread m) and swing (± gamma_max)."""
    if not spread >= 0 or not math.isfinite(spread):
        raise UspsError("spread", "must be finite and >= 0")
    if not 0 <= gamma_max_deg < 85:
        raise UspsError("gamma_max", "must be in [0, 85) deg")
    rng = np.random.default_rng(seed)
    blocks = spec.state_slices(cfg.gains.has_payload)
    x0 = np.tile(sc.initial_state(cfg), (n, 1))
    x0[:, blocks["q"]] += rng.uniform(-spread, spread, (n, 3))
    if cfg.gains.has_payload:
        x0[:, blocks["gamma"]] = np.radians(rng.uniform(-gamma_max_deg, gamma_max_deg, (n, 2)))
    return x0


def run(scenario, controller=None, n=1000, seed=0, spread=0.5, gamma_max_deg=10.0, duration=None, dt=None,
        threads=2, chunk=64, settle_tol=0.02, progress=None, precision="double", params=None, gains=None):
    sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
    cfg = sc.config(controller, None, params, gains)
    if not isinstance(n, int) or n < 1:
        raise UspsError("n", "must be a whole number >= 1")
    duration = sc.duration if duration is None else duration
    dt = sc.dt if dt is None else dt
    if not (dt > 0 and duration > 0):
        raise UspsError("dt", "and duration must be > 0")
    n_steps = int(round(duration / dt))
    x0 = initial_conditions(sc, cfg, n, seed, spread, gamma_max_deg)
    lib = bindings.lib(precision)
    starts = list(range(0, n, chunk))
    parts = [None] * len(starts)
    done = 0

    def work(k):
        s = starts[k]
        return k, lib.batch([cfg], x0[s:s + chunk], dt, n_steps, settle_tol)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        for k, out in pool.map(work, range(len(starts))):
            parts[k] = out
            done += len(out["status"])
            if progress:
                progress(done, n)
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
