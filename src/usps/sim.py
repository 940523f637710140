"""`simulate()`: one closed-loop run through the generated C simulator, as a typed result."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass

import numpy as np

from usps import bindings, scenarios, spec
from usps.config import SimConfig, UspsError, check_state, initial_state


LOG_SLICES = spec.log_slices()


@dataclass
class Result:
    """Sampled run. x: state (n_samples × n_x, names in state_names); aux: the log (spec.LOG)."""

    t: np.ndarray
    x: np.ndarray
    aux: np.ndarray
    state_names: tuple
    config: SimConfig
    status: int
    stop_time: float
    scenario: str = ""

    @property
    def ok(self) -> bool:
        return self.status == 0

    @property
    def status_name(self) -> str:
        return spec.STATUS[self.status][0]

    @property
    def message(self) -> str:
        return spec.STATUS[self.status][1]

    def state(self, name: str) -> np.ndarray:
        """One state's samples by name (``state_names``)."""
        try:
            return self.x[:, self.state_names.index(name)]
        except ValueError:
            raise UspsError(name, f"is not a state; known: {', '.join(self.state_names)}") from None

    def log(self, name: str) -> np.ndarray:
        """One logged quantity's samples by name (``spec.LOG``: Fc, F, theta_c, ..., tension, qd)."""
        return self.aux[:, LOG_SLICES[name]]

    @property
    def position(self) -> np.ndarray:
        """q(t), n_samples × 3 (m)."""
        return self.x[:, spec.state_slices(self.config.gains.has_payload)["q"]]

    @property
    def qd(self):
        return self.log("qd")

    @property
    def tension(self):
        return self.log("tension")[:, 0]

    def columns(self):
        """The CSV columns: time, state (plant), reference, thrust, torque, commands, tension, status."""
        cols = {"t": self.t}
        for i, name in enumerate(self.state_names):
            if not name.startswith("chibar") or self.config.gains.equation == 31:
                cols[name] = self.x[:, i]
        for i, axis in enumerate("xyz"):
            cols[f"qd_{axis}"] = self.qd[:, i]
        cols["F"] = self.log("F")[:, 0]
        for name in ("tau", "Fc", "theta_c", "dtheta_c", "ddtheta_c"):
            for i, axis in enumerate(("x", "y", "z") if name in ("tau", "Fc") else ("phi", "theta", "psi")):
                cols[f"{name}_{axis}"] = self.log(name)[:, i]
        if self.config.gains.has_payload:
            cols["tension"] = self.tension
        status = np.zeros(len(self.t), dtype=int)
        if len(status) and not self.ok:
            status[-1] = self.status  # the run stopped after this (valid) sample
        cols["status"] = status
        return cols

    def to_csv(self, path):
        cols = self.columns()
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for row in zip(*cols.values()):
                w.writerow([int(v) if isinstance(v, (np.integer, int)) else repr(float(v)) for v in row])

    def to_npz(self, path):
        np.savez(path, t=self.t, x=self.x, aux=self.aux, state_names=np.array(self.state_names),
                 log_names=np.array([n for n, _ in spec.LOG]), status=self.status, stop_time=self.stop_time)


def _positive_time(name, v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise UspsError(name, f"must be a number, got {v!r}") from None
    if not math.isfinite(v) or not v > 0:
        raise UspsError(name, "must be finite and > 0")
    return v


def simulate(scenario, controller: str | None = None, *, x0=None, saturation: str | None = None,
             duration: float | None = None, dt: float | None = None, sample_dt: float = 0.01,
             params: dict | None = None, gains: dict | None = None, init: dict | None = None,
             precision: str = "double") -> Result:
    """Run a closed loop through the generated C simulator.

    scenario: a built-in name, a TOML path or a Scenario (controller, saturation, params, gains and init
    override its fields); or a SimConfig, with x0 (a state vector or a dict of initial-state names), duration
    and dt given here.
    """
    if isinstance(scenario, SimConfig):
        cfg, name = scenario, "custom"
        if duration is None or dt is None:
            raise UspsError("duration", "and dt are required with a SimConfig")
        if x0 is None:
            raise UspsError("x0", "is required with a SimConfig")
        x0 = initial_state(cfg, **x0) if isinstance(x0, dict) else np.asarray(x0, dtype=float)
        if x0.shape != (len(cfg.state_names),) or not np.all(np.isfinite(x0)):
            raise UspsError("x0", f"must be {len(cfg.state_names)} finite numbers ({', '.join(cfg.state_names)})")
        check_state(cfg.state_names, x0)
    else:
        sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
        cfg, name = sc.config(controller, saturation, params, gains), sc.name
        x0 = sc.initial_state(cfg, init)
        duration, dt = (sc.duration if duration is None else duration), (sc.dt if dt is None else dt)
    duration = _positive_time("duration", duration)
    dt = _positive_time("dt", dt)
    n_steps = int(round(duration / dt))
    if n_steps < 1:
        raise UspsError("dt", "must not exceed the duration")
    every = max(1, int(round(_positive_time("sample_dt", sample_dt) / dt)))
    status, stop, X, A = bindings.lib(precision).run(cfg, x0, dt, n_steps, every)
    t = np.arange(len(X)) * every * dt
    stop_time = (stop + 1) * dt if status else n_steps * dt
    return Result(t=t, x=X, aux=A, state_names=cfg.state_names, config=cfg, status=status, stop_time=stop_time,
                  scenario=name)
