"""The flight-like loop's settings: the scenario tables [loop], [controller_model], [disturbance], [wind],
[drag], [noise] and [actuators], validated on construction (each off by default: the paper's ideal loop).

The generated simulator (usps_sim.h, usps_flight) runs them; these classes only check and carry values.
"""

from __future__ import annotations

import numbers
from dataclasses import MISSING, dataclass, fields

from usps import spec
from usps.config import UspsError, _finite, _positive, _triple, short, suggest


def _nonneg(name, v):
    v = _finite(name, v)
    if v < 0:
        raise UspsError(name, "must be >= 0")
    return v


def _seed(name, v):
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 0 <= v < 2**64:
        raise UspsError(name, f"must be a whole number in [0, 2^64), got {short(v)}")
    return int(v)


@dataclass(frozen=True)
class Loop:
    """[loop]: the controller at control_rate_hz (0: at every RK4 stage, the paper's continuous loop); the
    command computed at tick k is applied from tick k + delay_periods (before then: tick 0's command)."""

    control_rate_hz: float = 0.0
    delay_periods: int = 0

    def __post_init__(self):
        object.__setattr__(self, "control_rate_hz", _nonneg("loop.control_rate_hz", self.control_rate_hz))
        d = self.delay_periods
        if isinstance(d, bool) or not isinstance(d, numbers.Integral) or not 0 <= d <= spec.MAX_DELAY:
            raise UspsError("loop.delay_periods", f"must be a whole number in [0, {spec.MAX_DELAY}], got {short(d)}")
        object.__setattr__(self, "delay_periods", int(d))
        if d and not self.control_rate_hz > 0:
            raise UspsError("loop.delay_periods", "needs loop.control_rate_hz > 0 (a delay is counted in periods)")

    @property
    def period(self) -> float:
        """The control period (s), 0 for the continuous loop."""
        return 1.0 / self.control_rate_hz if self.control_rate_hz > 0 else 0.0

    def check_step(self, dt: float) -> None:
        """The control period must be a whole number of integration steps dt."""
        if not self.control_rate_hz > 0:
            return
        ratio = self.period / dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * round(ratio):
            raise UspsError("loop.control_rate_hz", f"= {self.control_rate_hz:g} Hz: its period {self.period:g} s is "
                                                    f"not a whole number of integration steps dt = {dt:g} s")


TURBULENCE = ("none", "dryden")


@dataclass(frozen=True)
class Wind:
    """[wind]: mean air velocity (m/s, inertial) and Dryden gusts (MIL-HDBK-1797 low-altitude forms) of
    horizontal 1-sigma `intensity` (m/s), at `altitude` (m, sets the length scales), from `seed`."""

    mean: tuple = (0.0, 0.0, 0.0)
    turbulence: str = "none"
    intensity: float = 0.0
    seed: int = 0
    altitude: float = spec.DRYDEN_MIN_ALTITUDE

    def __post_init__(self):
        object.__setattr__(self, "mean", _triple("wind.mean", self.mean, _finite))
        if not isinstance(self.turbulence, str) or self.turbulence not in TURBULENCE:
            raise UspsError("wind.turbulence", f"must be one of {', '.join(TURBULENCE)}, got "
                                               f"{short(self.turbulence)}{suggest(self.turbulence, TURBULENCE)}")
        object.__setattr__(self, "intensity", _nonneg("wind.intensity", self.intensity))
        if self.intensity > 0 and self.turbulence == "none":
            raise UspsError("wind.intensity", 'needs wind.turbulence = "dryden"')
        object.__setattr__(self, "seed", _seed("wind.seed", self.seed))
        alt = _positive("wind.altitude", self.altitude)
        if alt > 304.8:
            raise UspsError("wind.altitude", "must be <= 304.8 m (1000 ft, the top of the low-altitude forms)")
        object.__setattr__(self, "altitude", alt)

    @property
    def sigma(self) -> float:
        return self.intensity if self.turbulence == "dryden" else 0.0


@dataclass(frozen=True)
class Drag:
    """[drag]: quadratic drag 0.5 rho CdA |v - w| (v - w) on the UAV and, a force on the payload, on it."""

    rho: float = 1.225
    uav_cd_area: float = 0.0
    payload_cd_area: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _nonneg(f"drag.{f.name}", getattr(self, f.name)))

    @property
    def coefficients(self) -> tuple:
        """(c_q, c_p) = 0.5 rho CdA of UAV and payload (kg/m), as the generated plant takes them."""
        return 0.5 * self.rho * self.uav_cd_area, 0.5 * self.rho * self.payload_cd_area


@dataclass(frozen=True)
class Noise:
    """[noise]: white Gaussian 1-sigma on what the controller sees at each tick (never on the plant)."""

    seed: int = 0
    position: float = 0.0    # m
    velocity: float = 0.0    # m/s
    swing: float = 0.0       # rad
    swing_rate: float = 0.0  # rad/s
    attitude: float = 0.0    # rad
    body_rate: float = 0.0   # rad/s

    def __post_init__(self):
        object.__setattr__(self, "seed", _seed("noise.seed", self.seed))
        for name in spec.NOISE_BLOCKS:
            object.__setattr__(self, name, _nonneg(f"noise.{name}", getattr(self, name)))

    @property
    def on(self) -> bool:
        return any(getattr(self, n) > 0 for n in spec.NOISE_BLOCKS)

    def sigmas(self, with_payload: bool) -> list:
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


LAYOUTS = ("quad-x",)


@dataclass(frozen=True)
class Actuators:
    """[actuators]: the generated quad-X layer in the plant (allocation with per-rotor saturation to
    [0, rotor_thrust_max], PX4's priority) and a first-order lag of each rotor's thrust."""

    arm_length: float   # m
    yaw_coefficient: float  # m (rotor torque / thrust)
    rotor_thrust_max: float  # N per rotor
    motor_time_constant: float = 0.0  # s; 0: none
    layout: str = "quad-x"

    def __post_init__(self):
        if not isinstance(self.layout, str) or self.layout not in LAYOUTS:
            raise UspsError("actuators.layout", f"must be one of {', '.join(LAYOUTS)}, got "
                                                f"{short(self.layout)}{suggest(self.layout, LAYOUTS)}")
        for name in spec.QUAD:
            object.__setattr__(self, name, _positive(f"actuators.{name}", getattr(self, name)))
        object.__setattr__(self, "motor_time_constant", _nonneg("actuators.motor_time_constant",
                                                                self.motor_time_constant))


ESTIMATES = ("none", "observer")


@dataclass(frozen=True)
class Estimator:
    """[estimator]: the disturbance observer (Chen et al. 2000, derive/estimators.py) on the measured state,
    at `bandwidth` (rad/s, its error decays as e^{-bandwidth t}); its estimate is what the controller is told
    as d (it enters the command derivatives along the model's flow), and with `compensate` F_c also cancels it
    (F_c - m d_hat). Runs once per tick. With the command filter and compensate = false it has no effect."""

    disturbance: str = "none"
    bandwidth: float = 5.0
    compensate: bool = True

    def __post_init__(self):
        if not isinstance(self.disturbance, str) or self.disturbance not in ESTIMATES:
            raise UspsError("estimator.disturbance", f"must be one of {', '.join(ESTIMATES)}, got "
                                                     f"{short(self.disturbance)}{suggest(self.disturbance, ESTIMATES)}")
        object.__setattr__(self, "bandwidth", _positive("estimator.bandwidth", self.bandwidth))
        if not isinstance(self.compensate, bool):
            raise UspsError("estimator.compensate", "must be true or false")

    @property
    def observer(self) -> bool:
        return self.disturbance == "observer"


DERIVATIVES = ("model", "filter")


@dataclass(frozen=True)
class Commands:
    """[commands]: Theta_c's derivatives by AD along the model's flow (the paper) or from the command filter
    (Farrell et al. 2009, critically damped, `filter_bandwidth` rad/s: it follows a ramp 2/bandwidth + half a
    control period behind)."""

    derivatives: str = "model"
    filter_bandwidth: float = 40.0

    def __post_init__(self):
        if not isinstance(self.derivatives, str) or self.derivatives not in DERIVATIVES:
            raise UspsError("commands.derivatives", f"must be one of {', '.join(DERIVATIVES)}, got "
                                                    f"{short(self.derivatives)}{suggest(self.derivatives, DERIVATIVES)}")
        object.__setattr__(self, "filter_bandwidth", _positive("commands.filter_bandwidth", self.filter_bandwidth))

    @property
    def filtered(self) -> bool:
        return self.derivatives == "filter"


# the scenario tables and their keys (exact names, as the issues fixed them); [controller_model] takes the
# parameter names and [disturbance] `constant` and `known`
TABLES = {"loop": Loop, "wind": Wind, "drag": Drag, "noise": Noise, "actuators": Actuators, "estimator": Estimator,
          "commands": Commands}


def table_keys(table: str) -> tuple:
    return tuple(f.name for f in fields(TABLES[table]))


def build(table: str, values: dict):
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


def check(cfg) -> None:
    """The rules that join tables or the plant: a SimConfig calls it on construction."""
    payload = cfg.gains.has_payload
    if cfg.noise is not None and cfg.noise.on:
        cfg.noise.sigmas(payload)
        if not cfg.loop.control_rate_hz > 0:
            raise UspsError("noise", "needs loop.control_rate_hz > 0 (the controller sees a measurement at each tick)")
    for name, on in (("estimator.disturbance", cfg.estimator is not None and cfg.estimator.observer),
                     ("commands.derivatives", cfg.commands is not None and cfg.commands.filtered)):
        if on and not cfg.loop.control_rate_hz > 0:
            raise UspsError(name, "needs loop.control_rate_hz > 0 (it runs once per tick, as in firmware)")
    if cfg.drag is not None and not payload and cfg.drag.payload_cd_area > 0:
        raise UspsError("drag.payload_cd_area", "needs a slung-payload scenario")
    if cfg.controller_model is not None and payload:
        try:
            cfg.controller_model.require_payload()
        except UspsError as e:
            raise UspsError(f"controller_model.{e.field}", e.rule) from None


def describe(cfg) -> dict:
    """The parts of the flight-like loop that are on, as plain data (for output metadata)."""
    from dataclasses import asdict

    out = {}
    if cfg.loop.control_rate_hz > 0:
        out["loop"] = asdict(cfg.loop)
    if cfg.controller_model is not None:
        out["controller_model"] = asdict(cfg.controller_model)
    if not cfg.disturbance_known:
        out["disturbance"] = {"constant": list(cfg.disturbance), "known": False}
    for name in ("wind", "drag", "noise", "actuators", "estimator", "commands"):
        if getattr(cfg, name) is not None:
            out[name] = asdict(getattr(cfg, name))
    return out
