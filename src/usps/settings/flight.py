"""The flight-like loop's settings: the scenario tables [loop], [wind], [drag], [noise], [actuators], [estimator] and
[commands], each a frozen dataclass built from its rows in ``spec.SETTINGS`` and validated on construction by their
kinds and ranges (each table off by default: the paper's ideal loop).

What is written here is what the rows cannot say: each table's derived quantities (the control period, the drag
coefficients, the per-state noise sigmas) and the rules that join tables. The generated simulator (usps_sim.h,
usps_flight) runs them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, fields
from typing import Any

from usps import spec
from usps.validate import UspsError, choice, finite, positive, seed, suggest, switch, triple, warn, whole

# the C loop counts a period's integration steps in an int (usps_sim.c refuses more than 1e9)
MAX_TICK_STEPS = 1e9
# the command filter's bandwidth times the control period: at 1 and beyond the filter settles within about a period,
# its derivatives are differences of held samples and the closed loop it feeds diverges (issue 31's probe: fig2a at
# 10 Hz with 20 rad/s)
FILTER_LIMIT = 1.0


def check_value(s: spec.Setting, value: object, name: str | None = None) -> Any:
    """One setting's value checked by its kind and range, or UspsError naming `table.key` (or `name`)."""
    name = s.name if name is None else name
    if s.kind == "choice":
        return choice(name, value, s.choices)
    if s.kind == "bool":
        return switch(name, value)
    if s.kind == "seed":
        return seed(name, value)
    if s.kind == "int":
        return whole(name, value, int(s.minimum or 0), int(s.maximum or 0))
    if s.kind == "vector":
        return triple(name, value, lambda n, v: _in_range(s, n, finite(n, v)))
    return _in_range(s, name, finite(name, value))


def _in_range(s: spec.Setting, name: str, v: float) -> float:
    low = s.minimum is None or (v > s.minimum if s.strict else v >= s.minimum)
    if not low or (s.maximum is not None and v > s.maximum):
        raise UspsError(name, f"must be {s.rule}")
    return v


def _needs_met(value: object, need: str) -> bool:
    return value > 0 if need == ">0" else value == need  # type: ignore[operator]


_PY_TYPES = {"real": float, "int": int, "seed": int, "bool": bool, "vector": tuple, "choice": str}


def _table(table: str) -> Any:
    """The frozen dataclass of one table's rows: fields in their declared order, checked in __post_init__."""
    rows = spec.settings_of(table)
    specs: list[tuple[str, type] | tuple[str, type, Any]] = []
    for s in rows:
        if s.default is spec.REQUIRED:
            specs.append((s.key, _PY_TYPES[s.kind]))
        else:
            specs.append((s.key, _PY_TYPES[s.kind], dataclasses.field(default=s.default)))

    def __post_init__(self: Any) -> None:
        for s in rows:
            object.__setattr__(self, s.key, check_value(s, getattr(self, s.key)))
        for s in rows:
            for key, need in s.needs:
                if getattr(self, s.key) != s.default and not _needs_met(getattr(self, key), need):
                    rule = "> 0" if need == ">0" else f"= {str(need).lower()}" if isinstance(need, bool) else \
                        f'= "{need}"'
                    raise UspsError(s.name, f"needs {table}.{key} {rule}")

    return dataclasses.make_dataclass(f"_{table.title()}Settings", specs, frozen=True,
                                      namespace={"__post_init__": __post_init__})


def whole_steps(name: str, rate_hz: float, dt: float) -> None:
    """A rate's period (0 Hz: none) must be a whole number of integration steps dt, and fewer than C counts."""
    if not rate_hz > 0:
        return
    period = 1.0 / rate_hz
    ratio = period / positive("dt", dt)
    if not ratio < MAX_TICK_STEPS:
        raise UspsError(name, f"= {rate_hz:g} Hz: its period {period:g} s is more than {MAX_TICK_STEPS:g} "
                              f"integration steps dt = {dt:g} s")
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * round(ratio):
        raise UspsError(name, f"= {rate_hz:g} Hz: its period {period:g} s is not a whole number of integration "
                              f"steps dt = {dt:g} s")


class Loop(_table("loop")):  # type: ignore[misc]
    """[loop]: when the controller runs and when its command applies."""

    @property
    def period(self) -> float:
        """The control period (s), 0 for the continuous loop."""
        return 1.0 / self.control_rate_hz if self.control_rate_hz > 0 else 0.0

    def check_step(self, dt: float) -> None:
        """The control period must be a whole number of integration steps dt."""
        whole_steps("loop.control_rate_hz", self.control_rate_hz, dt)


class Wind(_table("wind")):  # type: ignore[misc]
    """[wind]: mean air velocity and Dryden gusts (MIL-HDBK-1797 low-altitude forms)."""

    @property
    def sigma(self) -> float:
        return self.intensity if self.turbulence == "dryden" else 0.0


class Drag(_table("drag")):  # type: ignore[misc]
    """[drag]: quadratic drag 0.5 rho CdA |v - w| (v - w) on the UAV and, a force on the payload, on it."""

    @property
    def coefficients(self) -> tuple[float, float]:
        """(c_q, c_p) = 0.5 rho CdA of UAV and payload (kg/m), as the generated plant takes them."""
        return 0.5 * self.rho * self.uav_cd_area, 0.5 * self.rho * self.payload_cd_area


class Noise(_table("noise")):  # type: ignore[misc]
    """[noise]: white Gaussian 1-sigma on what the controller sees at each tick (never on the plant)."""

    @property
    def on(self) -> bool:
        return any(getattr(self, n) > 0 for n in spec.NOISE_BLOCKS)

    def sigmas(self, with_payload: bool) -> list[float]:
        """The 1-sigma of every plant-state entry (payload layout, zero beyond the UAV's 12 entries)."""
        out = [0.0] * spec.N_PAYLOAD_STATE
        blocks = spec.state_slices(with_payload)
        for name, block in spec.NOISE_BLOCKS.items():
            if block in blocks:
                s = blocks[block]
                out[s] = [getattr(self, name)] * (s.stop - s.start)
            elif getattr(self, name) > 0:
                raise UspsError(f"noise.{name}", "needs a slung-payload scenario (the UAV plant has no swing)")
        return out


class Actuators(_table("actuators")):  # type: ignore[misc]
    """[actuators]: the generated quad-X layer in the plant (allocation with per-rotor saturation to
    [0, rotor_thrust_max]: usps's priority, or PX4's MC_AIRMODE = 0 allocation with saturation = "px4") and a
    first-order lag of each rotor's thrust."""


class Sensors(_table("sensors")):  # type: ignore[misc]
    """[sensors]: what a vehicle senses of the swing, sampled at imu_rate_hz (a whole multiple of the control rate):
    the accelerometer's specific force f = Rᵀ(q̈ + g e_z) of the plant (tether force and drag in q̈) plus bias and
    noise, the gyro, and optionally a tether-angle encoder and a load cell. The swing EKF ([estimator] swing =
    "ekf") reads them."""

    @property
    def imu_period(self) -> float:
        return 1.0 / self.imu_rate_hz if self.imu_rate_hz > 0 else 0.0

    def check_step(self, dt: float) -> None:
        """The IMU period must be a whole number of integration steps dt."""
        whole_steps("sensors.imu_rate_hz", self.imu_rate_hz, dt)


class Estimator(_table("estimator")):  # type: ignore[misc]
    """[estimator]: the disturbance observer (Chen et al. 2000, derive/estimators.py) on the measured state, once per
    tick, whose estimate enters the command derivatives along the model's flow (with the command filter and
    compensate = false it has no effect); and the swing-state EKF (derive/swing.py) on [sensors], whose estimate of
    gamma, gamma' the controller flies on."""

    @property
    def observer(self) -> bool:
        return self.disturbance == "observer"

    @property
    def ekf(self) -> bool:
        return self.swing == "ekf"

    def gates(self) -> list[float]:
        """The chi-square quantiles of `gate` for 1, 2 and 3 degrees of freedom (usps_flight.swing_gate)."""
        from scipy import stats

        return [float(stats.chi2.ppf(self.gate, n)) for n in (1, 2, 3)]


class Tether(_table("tether")):  # type: ignore[misc]
    """[tether]: the cable beyond the paper's chart (derive/tether.py). model = "s2" integrates the cable direction
    n = (p - q)/l on the unit sphere (projected RK4: |n| = 1 to rounding), with no singularity at gamma2 = +-pi/2;
    the paper's controllers fly on the gamma of n. slack = "hybrid" lets the payload fly free at zero tension and
    snaps the cable taut with a perfectly inelastic impulse when |p - q| returns to l, each event located inside
    its step."""

    @property
    def s2(self) -> bool:
        return self.model == "s2"

    @property
    def hybrid(self) -> bool:
        return self.slack == "hybrid"


class Limits(_table("limits")):  # type: ignore[misc]
    """[limits]: a command in every reachable state. The position loop's force F_c is projected before the attitude
    extraction (5)-(7): its vertical component raised to the thrust floor, then its horizontal part scaled into the
    tilt cone (the vertical kept, as PX4's position controller does); Theta_c's derivatives differentiate through
    the projection (derive/equations.py limited_force). The PID (31) stops integrating along a limited axis."""


class Commands(_table("commands")):  # type: ignore[misc]
    """[commands]: where Theta_c's derivatives come from."""

    @property
    def filtered(self) -> bool:
        return self.derivatives == "filter"


# the scenario tables of the flight-like loop, by their TOML name ([controller_model] takes the parameter names and
# [disturbance] `constant` and `known`: usps.settings.scenarios reads those)
TABLES: dict[str, type] = {"loop": Loop, "wind": Wind, "drag": Drag, "noise": Noise, "actuators": Actuators,
                           "sensors": Sensors, "estimator": Estimator, "tether": Tether, "limits": Limits,
                           "commands": Commands}
assert tuple(TABLES) == spec.SETTING_TABLES


def keys_doc(table: str) -> str:
    """A table's keys as its docstring lists them, from their rows in spec.SETTINGS."""
    lines = []
    for s in spec.settings_of(table):
        default = "required" if s.default is spec.REQUIRED else f"default {s.default!r}"
        unit = f" ({s.unit})" if s.unit else ""
        lines.append(f"    {s.key}{unit}: {s.doc}; {s.rule}, {default}.")
    return "Keys (usps.spec.SETTINGS):\n\n" + "\n".join(lines)


def settings_markdown() -> str:
    """The docs' table of every setting (docs/settings.md), from the spec."""
    rows = ["| name | unit | default | rule | what it is |", "|---|---|---|---|---|"]
    for s in spec.MODEL_SETTINGS + spec.SETTINGS:
        default = "required" if s.default is spec.REQUIRED else f"{s.default!r}"
        rows.append(f"| `{s.name}` | {s.unit} | {default} | {s.rule} | {s.doc} |")
    return ("# Settings\n\nEvery key of a scenario's tables, generated from `usps.spec` (`MODEL_SETTINGS`, "
            "`SETTINGS`; do not edit by hand: `pytest --update-generated -k settings_table` rewrites it). A key is "
            "set "
            "by the same name in TOML (`[table] key = ...`), on the CLI (`--param key=...`, or `--param table.key=...` "
            "where two tables share a key), as a keyword of `usps.simulate` and `usps.Controller` (`key=...`, or "
            "`table={key: ...}`) and in `usps sweep --vary`. The flight-like tables are off unless present: the "
            "paper's ideal loop.\n\n" + "\n".join(rows) + "\n")


for _table_name, _cls in TABLES.items():
    _cls.__doc__ = f"{_cls.__doc__}\n\n{keys_doc(_table_name)}\n"


def table_keys(table: str) -> tuple[str, ...]:
    return tuple(f.name for f in fields(TABLES[table]))


def build(table: str, values: dict[str, object]) -> Any:
    """One table's object from its TOML values, a mistake naming `table.key`."""
    cls = TABLES[table]
    keys = table_keys(table)
    for k in values:
        if k not in keys:
            raise UspsError(f"{table}.{k}", f"is not a key of [{table}]{suggest(k, keys)}; known: {', '.join(keys)}")
    missing = [f.name for f in fields(cls) if f.default is MISSING and f.name not in values]
    if missing:
        raise UspsError(f"{table}.{missing[0]}", "is required")
    return cls(**values)


def check(cfg: Any) -> None:
    """The rules that join tables or the plant: a SimConfig calls it on construction."""
    payload = cfg.gains.has_payload
    if cfg.loop.control_rate_hz > 0 and not math.isfinite(cfg.loop.period):
        raise UspsError("loop.control_rate_hz", f"= {cfg.loop.control_rate_hz:g} Hz: its period is beyond a double")
    if cfg.noise is not None and cfg.noise.on:
        cfg.noise.sigmas(payload)
        if not cfg.loop.control_rate_hz > 0:
            raise UspsError("noise", "needs loop.control_rate_hz > 0 (the controller sees a measurement at each tick)")
    for name, on in (("estimator.disturbance", cfg.estimator is not None and cfg.estimator.observer),
                     ("commands.derivatives", cfg.commands is not None and cfg.commands.filtered)):
        if on and not cfg.loop.control_rate_hz > 0:
            raise UspsError(name, "needs loop.control_rate_hz > 0 (it runs once per tick, as in firmware)")
    _check_swing_estimator(cfg)
    _check_tether(cfg)
    if cfg.drag is not None and not payload and cfg.drag.payload_cd_area > 0:
        raise UspsError("drag.payload_cd_area", "needs a slung-payload scenario")
    if cfg.wind is not None and (cfg.drag is None or not any(c > 0 for c in cfg.drag.coefficients)):
        warn("wind", "moves nothing without [drag] (uav_cd_area or payload_cd_area > 0): the air acts through drag "
                     "alone; its velocity is only logged")
    if (cfg.estimator is not None and cfg.estimator.observer and not cfg.estimator.compensate
            and cfg.commands is not None and cfg.commands.filtered):
        raise UspsError("estimator.compensate", "= false with commands.derivatives = \"filter\": the observer's "
                                                "estimate would reach neither F_c nor the attitude command")
    if cfg.commands is not None and cfg.commands.filtered and cfg.loop.control_rate_hz > 0:
        wh = cfg.commands.filter_bandwidth * cfg.loop.period
        if not wh < FILTER_LIMIT:
            raise UspsError("commands.filter_bandwidth", f"x the control period = {wh:.3g}: the filter needs "
                                                         f"bandwidth / control_rate_hz < {FILTER_LIMIT:g}")
    if cfg.controller_model is not None and payload:
        try:
            cfg.controller_model.require_payload()
        except UspsError as e:
            raise UspsError(f"controller_model.{e.field}", e.rule) from None


def _check_tether(cfg: Any) -> None:
    """[tether] acts on the cable: a payload plant; a hybrid slack needs the cable free to leave the sphere."""
    if cfg.tether is None:
        return
    if not cfg.gains.has_payload:
        key = "tether.slack" if cfg.tether.hybrid else "tether.model"
        raise UspsError(key, "needs a slung-payload scenario (the UAV plant has no tether)")
    if cfg.tether.hybrid and not cfg.tether.s2:
        raise UspsError("tether.slack", '= "hybrid" needs tether.model = "s2": the angles gamma describe a taut cable '
                                        "only")
    if cfg.tether.hybrid and not cfg.stop_on_slack:
        raise UspsError("stop_on_slack", 'has no effect with tether.slack = "hybrid" (the run flies on through slack)')


def _check_swing_estimator(cfg: Any) -> None:
    """The sensors feed the swing EKF alone, and it needs them, a tick and a swing."""
    ekf = cfg.estimator is not None and cfg.estimator.ekf
    sensing = cfg.sensors is not None and cfg.sensors.imu_rate_hz > 0
    if sensing and not ekf:
        raise UspsError("sensors", 'have no effect without estimator.swing = "ekf" (the swing EKF reads them)')
    if not ekf:
        return
    if not cfg.gains.has_payload:
        raise UspsError("estimator.swing", '= "ekf" needs a slung-payload scenario (the UAV plant has no swing)')
    if not cfg.loop.control_rate_hz > 0:
        raise UspsError("estimator.swing", '= "ekf" needs loop.control_rate_hz > 0 (the controller reads it at ticks)')
    if not sensing:
        raise UspsError("estimator.swing", '= "ekf" needs sensors.imu_rate_hz > 0: an IMU to propagate it (and '
                                           "to update it without an encoder)")
    m = cfg.sensors.imu_rate_hz / cfg.loop.control_rate_hz
    if round(m) < 1 or abs(m - round(m)) > 1e-9 * round(m):
        raise UspsError("sensors.imu_rate_hz", f"= {cfg.sensors.imu_rate_hz:g} Hz must be the control rate "
                                               f"({cfg.loop.control_rate_hz:g} Hz) or a whole multiple of it")
    if cfg.noise is not None:
        for key in ("swing", "swing_rate"):
            if getattr(cfg.noise, key) > 0:
                raise UspsError(f"noise.{key}", 'has no effect with estimator.swing = "ekf": the controller flies on '
                                                "the estimate (set the sensors' noise in [sensors])")
        if cfg.noise.body_rate > 0:
            raise UspsError("noise.body_rate", "has no effect with an IMU: the controller's body rate is the gyro's "
                                               "sample (sensors.gyro_noise)")


def describe(cfg: Any) -> dict[str, Any]:
    """The parts of the flight-like loop that are on, as plain data (for output metadata)."""
    out: dict[str, Any] = {}
    if cfg.loop.control_rate_hz > 0:
        out["loop"] = dataclasses.asdict(cfg.loop)
    if cfg.controller_model is not None:
        out["controller_model"] = dataclasses.asdict(cfg.controller_model)
    if not cfg.disturbance_known:
        out["disturbance"] = {"constant": list(cfg.disturbance), "known": False}
    for name in spec.SETTING_TABLES[1:]:
        if getattr(cfg, name) is not None:
            out[name] = dataclasses.asdict(getattr(cfg, name))
    return out


