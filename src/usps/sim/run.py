"""`simulate()`: one closed-loop run through the generated C simulator, as a typed result."""

from __future__ import annotations

import cmath
import csv
import dataclasses
import json
import math
import numbers
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from usps import files, spec
from usps._version import __version__
from usps.core import bindings
from usps.settings import flight, scenarios
from usps.settings.config import SimConfig, Trajectory, check_state, initial_state
from usps.settings.trajectory import Waypoints
from usps.validate import UspsError, short, suggest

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
    # a hybrid tether's slack and re-tautening events: {"t" (s), "kind" ("slack" | "taut"), "energy_lost" (J)}
    events: tuple = ()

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
        if not isinstance(name, str) or name not in LOG_SLICES:
            raise UspsError(f"log({short(name)})", f"is not a logged quantity{suggest(name, LOG_SLICES)}; known: "
                                                   f"{', '.join(LOG_SLICES)}")
        return self.aux[:, LOG_SLICES[name]]

    @property
    def position(self) -> np.ndarray:
        """q(t), n_samples × 3 (m)."""
        return self.x[:, spec.state_slices(self.config.gains.has_payload)["q"]]

    @property
    def qd(self) -> np.ndarray:
        return self.log("qd")

    @property
    def tension(self) -> np.ndarray:
        return self.log("tension")[:, 0]

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns: time, state (plant), reference, thrust, torque, commands, tension, the flight-like
        loop's, [limits]' and the swing EKF's columns where they are on, status."""
        cols = {"t": self.t}
        for i, name in enumerate(self.state_names):
            if not name.startswith("chibar") or self.config.gains.equation == 31:
                cols[name] = self.x[:, i]
        for i, axis in enumerate("xyz"):
            cols[f"qd_{axis}"] = self.qd[:, i]
        cols["F"] = self.log("F")[:, 0]
        for name in ("tau", "Fc", "theta_c", "dtheta_c", "ddtheta_c"):
            for i, axis in enumerate(spec.LOG_AXES[name]):
                cols[f"{name}_{axis}"] = self.log(name)[:, i]
        if self.config.gains.has_payload:
            cols["tension"] = self.tension
            payload = ["payload_position", "payload_velocity", "n", "taut"]
            if self.config.tether is not None and self.config.tether.hybrid:
                payload.append("tether_events")
            for name in payload:
                for i, column in enumerate(spec.columns_of(name)):
                    cols[column] = self.aux[:, LOG_SLICES[name].start + i]
        # the flight-like loop's columns, where that part is on
        names, slices = spec.log_columns(), spec.log_slices()
        extra = []
        if self.config.actuators is not None:
            extra.append("rotor")
        if self.config.wind is not None:
            extra.append("wind")
        if self.config.limits is not None:
            extra.append("limited")
        if self.config.estimator is not None and self.config.estimator.ekf:
            extra += ["est", "cov", "innovation", "nis", "nis_dof", "gated"]
        for name in extra:
            for i in range(slices[name].start, slices[name].stop):
                cols[names[i]] = self.aux[:, i]
        if self.config.noise is not None or self.config.sensors is not None:  # what the controller saw
            start = slices["measured"].start
            plant = [n for n in self.state_names if not n.startswith("chibar")]
            for name in plant:
                i = start + spec.PAYLOAD_STATE.index(name)
                cols[names[i]] = self.aux[:, i]
        status = np.zeros(len(self.t), dtype=int)
        if len(status) and not self.ok:
            status[-1] = self.status  # the run stopped after this (valid) sample
        cols["status"] = status
        return cols

    def units(self) -> dict:
        """The SI unit of every CSV column."""
        log_units = dict(zip(spec.log_columns(), spec.log_units()))
        out = {}
        for name in self.columns():
            base = name.rsplit("_", 1)[0] if name not in spec.LOG_UNITS and name not in self.state_names else name
            out[name] = ("s" if name == "t" else "" if name == "status" else
                         spec.state_unit(name) if name in self.state_names else
                         log_units[name] if name in log_units else spec.LOG_UNITS[base])
        return out

    def metadata(self) -> dict:
        """What a file of this run needs to read back alone: columns with units, scenario, controller,
        status and the package version."""
        out: dict[str, Any] = {"usps_version": __version__, "scenario": self.scenario, "controller_equation":
                               None if self.config.uncontrolled else self.config.gains.equation,
                               "saturation": self.config.gains.saturation, "status": self.status_name,
                               "stop_time_s": self.stop_time, "flight": flight.describe(self.config),
                               "columns": self.units()}
        if self.config.uncontrolled:
            out["controller"] = "none"
        if self.config.tether is not None and self.config.tether.hybrid:
            out["tether_events"] = [dict(e) for e in self.events]
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the columns as CSV, and beside it PATH.json with every column's unit, the scenario and the
        package version; each file appears only when complete."""
        cols = self.columns()
        with files.atomic_open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for row in zip(*cols.values()):
                w.writerow([int(v) if isinstance(v, (np.integer, int)) else repr(float(v)) for v in row])
        # after the CSV: a failed CSV write leaves both the previous CSV and its description
        files.write_text(str(path) + ".json", json.dumps(self.metadata(), indent=1) + "\n")

    def to_parquet(self, path: str | os.PathLike[str]) -> None:
        """Write the CSV's columns as Parquet, with every column's unit as field metadata and the run's metadata
        (scenario, controller, status, version) in the schema; the file appears only when complete."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        units = self.units()
        cols = self.columns()
        fields = [pa.field(name, pa.array(v).type, metadata={"unit": units[name]}) for name, v in cols.items()]
        schema = pa.schema(fields, metadata={"usps": json.dumps(self.metadata())})
        table = pa.table({name: pa.array(v) for name, v in cols.items()}, schema=schema)
        with files.atomic_path(path) as tmp:
            pq.write_table(table, tmp)

    def to_npz(self, path: str | os.PathLike[str]) -> None:
        """Write the arrays as .npz; the file appears only when complete."""
        with files.atomic_open(path, "wb") as f:
            np.savez(f, t=self.t, x=self.x, aux=self.aux, state_names=np.array(self.state_names),
                     state_units=np.array([spec.state_unit(n) for n in self.state_names]),
                     log_names=np.array(spec.log_columns()),
                     log_units=np.array(spec.log_units()),
                     status=self.status, stop_time=self.stop_time, metadata=json.dumps(self.metadata()))


def _positive_time(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise UspsError(name, f"must be a number, got {short(v)}")
    try:
        v = float(v)
    except OverflowError:
        raise UspsError(name, "must be finite and > 0") from None
    if not math.isfinite(v) or not v > 0:
        raise UspsError(name, "must be finite and > 0")
    return v


# bounds checked before anything is allocated: the C takes the step count as an int, and a sampled run
# keeps every sample in memory
MAX_STEPS = 2**31 - 1
MAX_SAMPLE_BYTES = 2 << 30


def steps(duration: object, dt: object) -> int:
    """The fixed-step count of a run, refused (naming dt) when it is zero or beyond what the C can count."""
    duration, dt = _positive_time("duration", duration), _positive_time("dt", dt)
    ratio = duration / dt
    if not ratio < MAX_STEPS:
        raise UspsError("duration / dt", f"= {ratio:.3g} steps: at most {MAX_STEPS}")
    n_steps = int(round(ratio))
    if n_steps < 1:
        raise UspsError("dt", f"must not exceed the duration ({duration:g} s)")
    return n_steps


# RK4 on a linear mode λ is accurate while |λ| dt stays well inside its stability bound (2.8)
STEP_LIMIT = 0.5


def fastest_modes(cfg: SimConfig) -> dict[str, float]:
    """|λ| (rad/s) of the model's fastest known modes: the attitude loop (17) and the position loop taken with
    α = 1, the tether pendulum, and the flight-like loop's motor lag and command filter."""

    def pd(k1: float, k2: float) -> float:  # the larger |root| of s² + k2 s + k1, in closed form
        r = cmath.sqrt(k2 * k2 - 4.0 * k1)
        return max(abs((-k2 + r) / 2.0), abs((-k2 - r) / 2.0))

    k, p = cfg.gains, cfg.params
    m = p.m_q + p.m_p if k.has_payload else p.m_q
    modes = {"attitude loop (17)": max(pd(a, b) for a, b in zip(k.ktau1, k.ktau2)),
             "position loop": max(pd(a / m, b / m) for a, b in zip(k.kc1, k.kc2))}
    if k.has_payload:
        modes["tether pendulum"] = math.sqrt(p.g * (p.m_q + p.m_p) / (p.m_q * p.l))
    if cfg.actuators is not None and cfg.actuators.motor_time_constant > 0:
        modes["motor lag"] = 1.0 / cfg.actuators.motor_time_constant
    return modes


def check_step_size(cfg: SimConfig, dt: float) -> None:
    """Refuses a step too large for the model's fastest mode, naming dt."""
    modes = fastest_modes(cfg)
    name = max(modes, key=lambda m: modes[m])
    if dt * modes[name] > STEP_LIMIT:
        raise UspsError("dt", f"= {dt:g} s is too large for the model's fastest mode ({name}, {modes[name]:.3g} "
                              f"rad/s): at most {STEP_LIMIT / modes[name]:.3g} s")
    if cfg.sensors is not None:
        cfg.sensors.check_step(dt)


def plan(duration: object, dt: object, sample_dt: object, n_x: int) -> tuple[int, int]:
    """(n_steps, every) of a sampled run, with the memory of its samples bounded before allocation."""
    n_steps = steps(duration, dt)
    length, step, sample = _positive_time("duration", duration), _positive_time("dt", dt), \
        _positive_time("sample_dt", sample_dt)
    if sample > length:
        raise UspsError("sample_dt", f"must not exceed the duration ({length:g} s)")
    every = max(1, int(round(sample / step)))
    n_bytes = (n_steps // every + 1) * (n_x + spec.N_LOG) * 8
    if n_bytes > MAX_SAMPLE_BYTES:
        raise UspsError("duration", f"with this sample_dt keeps {n_bytes / 2**30:.1f} GiB of samples "
                                    f"(at most {MAX_SAMPLE_BYTES / 2**30:.0f} GiB): shorten it or raise sample_dt")
    return n_steps, every


def _state_vector(cfg: SimConfig, x0: object) -> np.ndarray:
    """x0 as the simulator's state: a vector of every entry, or a dict of initial-state names (the rest at rest)."""
    x = initial_state(cfg, **x0) if isinstance(x0, dict) else bindings.as_array("x0", x0)
    if x.shape != (len(cfg.state_names),) or not np.all(np.isfinite(x)):
        raise UspsError("x0", f"must be {len(cfg.state_names)} finite numbers ({', '.join(cfg.state_names)})")
    check_state(cfg.state_names, x, cfg.tether is not None and cfg.tether.s2)
    return x


def simulate(scenario: str | os.PathLike[str] | scenarios.Scenario | SimConfig, controller: str | None = None, *,
             x0: npt.ArrayLike | dict | None = None, saturation: str | None = None, duration: float | None = None,
             dt: float | None = None, sample_dt: float = 0.01, params: dict | None = None, gains: dict | None = None,
             init: dict | None = None, trajectory: Trajectory | Waypoints | None = None, precision: str = "double",
             **settings: Any) -> Result:
    """Run a closed loop through the generated C simulator.

    scenario: a built-in name, a TOML path or a Scenario (controller, saturation, params, gains and init
    override its fields, x0 its whole initial state); or a SimConfig, with x0 (a state vector or a dict of
    initial-state names), duration and dt given here.
    trajectory: a Waypoints or Trajectory instead of the scenario's reference.
    settings: any setting by its one name, as in TOML and on the CLI: ``m_q=1.2``, ``J=(0.01, 0.01, 0.02)``,
    ``kc1=3``, ``control_rate_hz=200``, ``disturbance=(0, 0, 0.1)``, or a whole table,
    ``wind={"mean": (2, 0, 0), "seed": 3}`` (see ``usps.settings.scenarios.resolve``).
    """
    if not isinstance(scenario, (SimConfig, scenarios.Scenario, str, os.PathLike)):
        raise UspsError("scenario", f"must be a scenario name, a TOML path, a Scenario or a SimConfig, "
                                    f"got {short(scenario)}")
    if isinstance(scenario, SimConfig):
        if settings:
            raise UspsError(next(iter(settings)), "is set in the SimConfig itself (dataclasses.replace), not here")
        cfg, name = scenario, "custom"
        if duration is None or dt is None:
            raise UspsError("duration", "and dt are required with a SimConfig")
        if x0 is None:
            raise UspsError("x0", "is required with a SimConfig")
        for given, what in ((controller, "controller"), (saturation, "saturation"), (params, "params"),
                            (gains, "gains"), (init, "init"), (trajectory, "trajectory")):
            if given is not None:
                raise UspsError(what, "is set in the SimConfig itself (dataclasses.replace), not here")
        x0 = _state_vector(cfg, x0)
    else:
        for given, what in ((params, "params"), (gains, "gains"), (init, "init")):
            if given is not None and not isinstance(given, dict):
                raise UspsError(what, f"must be a dict of names and values, got {short(given)}")
        if x0 is not None and init is not None:
            raise UspsError("x0", "replaces the whole initial state: give it or init, not both")
        sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
        sc = scenarios.override(sc, settings)
        cfg, name = sc.config(controller, saturation, params, gains), sc.name
        if trajectory is not None:
            cfg = dataclasses.replace(cfg, trajectory=trajectory)
        x0 = sc.initial_state(cfg, init) if x0 is None else _state_vector(cfg, x0)
        duration, dt = (sc.duration if duration is None else duration), (sc.dt if dt is None else dt)
    n_steps, every = plan(duration, dt, sample_dt, len(cfg.state_names))
    dt = float(dt)
    check_step_size(cfg, dt)
    cfg.loop.check_step(dt)
    lib = bindings.lib(precision)
    if cfg.tether is not None and cfg.tether.hybrid:
        status, stop, X, A, events = lib.run_events(cfg, x0, dt, n_steps, every)
    else:
        (status, stop, X, A), events = lib.run(cfg, x0, dt, n_steps, every), []
    t = np.arange(len(X)) * every * dt
    # a run refused at its initial state (no sample at all) stopped at t = 0, not after one step
    stop_time = n_steps * dt if status == 0 else (0.0 if len(X) == 0 else (stop + 1) * dt)
    return Result(t=t, x=X, aux=A, state_names=cfg.state_names, config=cfg, status=status, stop_time=stop_time,
                  scenario=name, events=tuple(events))
