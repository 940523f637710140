"""Physical parameters, gains and simulation settings, validated on construction.

Every rule here is the rule the generated C enforces with a status code; the
Python side checks first so that a mistake is reported by field name.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from usps import spec
from usps.settings import flight
from usps.settings.trajectory import Waypoints
from usps.validate import UspsError, finite, require, seed, short, suggest, triple

__all__ = ["Gains", "Params", "SimConfig", "Trajectory", "UspsError", "check_state", "initial_state", "short",
           "suggest"]


_P: dict[str, Any] = spec.PAPER_PARAMS
_K: dict[str, Any] = spec.PAPER_GAINS


@dataclass(frozen=True)
class Params:
    """p = (m_q, m_p, l, g) and J = diag(Jxx, Jyy, Jzz), SI units (defaults: paper Section V, ``spec.PAPER_PARAMS``)."""

    m_q: float = _P["m_q"]
    m_p: float = _P["m_p"]
    l: float = _P["l"]
    g: float = _P["g"]
    J: tuple = _P["J"]

    def __post_init__(self) -> None:
        for s in spec.settings_of("params"):  # their rows in spec.MODEL_SETTINGS, errors named by the bare key
            object.__setattr__(self, s.key, flight.check_value(s, getattr(self, s.key), s.key))

    def require_payload(self) -> None:
        if not self.m_p > 0:
            raise UspsError("m_p", "must be > 0 for a slung-payload controller")

    @property
    def vector(self) -> list:
        """p in the order of ``spec.PARAMS``, as the generated C takes it."""
        return [getattr(self, n) for n in spec.PARAMS]


@dataclass(frozen=True)
class Gains:
    """Controller choice and gains. equation: 18-21 (slung payload) or 28-31 (UAV).

    kc1, kc2, kc3: diagonal gains of (18)-(21), (29), (30); (28)/(31) use K = -[diag(kc1) diag(kc2)];
    ki: (31) K_1 = -diag(ki); ktau1, ktau2, alpha: attitude PD (17); sat_level: the bound d_0 of
    sigma(s) = d_0 sat(s / d_0).
    """

    equation: int = 18
    saturation: str = spec.SATURATIONS[0]
    kc1: tuple = _K["kc1"]
    kc2: tuple = _K["kc2"]
    kc3: tuple = _K["kc3"]
    ki: tuple = _K["ki"]
    ktau1: tuple = _K["ktau1"]
    ktau2: tuple = _K["ktau2"]
    alpha: float = _K["alpha"]
    sat_level: float = _K["sat_level"]
    compensate: bool = False  # F_c cancels the disturbance it is given (F_c - m d): a disturbance observer's estimate

    def __post_init__(self) -> None:
        if isinstance(self.equation, bool) or not isinstance(self.equation, numbers.Integral) or \
                int(self.equation) not in spec.BY_EQUATION:
            raise UspsError("controller", f"must be one of the paper's equations "
                                          f"{sorted(spec.BY_EQUATION)}, got {short(self.equation)}")
        object.__setattr__(self, "equation", int(self.equation))
        if not isinstance(self.saturation, str) or self.saturation not in spec.SATURATIONS:
            raise UspsError("saturation", f"must be one of {', '.join(spec.SATURATIONS)}")
        for s in spec.settings_of("gains"):  # their rows in spec.MODEL_SETTINGS, errors named by the bare key
            if s.kind != "bool":
                object.__setattr__(self, s.key, flight.check_value(s, getattr(self, s.key), s.key))
        if isinstance(self.compensate, np.ndarray) or self.compensate not in (0, 1):  # bool, or the spec's 0 / 1
            raise UspsError("compensate", f"must be true or false, got {short(self.compensate)}")
        object.__setattr__(self, "compensate", bool(self.compensate))

    @classmethod
    def for_controller(cls, family: str, name: str, **overrides: Any) -> Gains:
        """The gains of a controller by scenario family and name, defaults from the spec, then overrides."""
        names = spec.controllers_of(family)
        if not isinstance(name, str) or name not in names:
            raise UspsError("controller", f"must be one of {', '.join(names)} for a {family} scenario, "
                                          f"got {short(name)}{suggest(name, names)}")
        equation = names[name]
        return cls(equation=equation, **{**spec.controller(equation).default_gains(), **overrides})

    @property
    def has_payload(self) -> bool:
        return spec.controller(self.equation).has_payload

    def replace(self, **kw: Any) -> Gains:
        return replace(self, **kw)


@dataclass(frozen=True)
class Trajectory:
    """q_d(t) = center + amplitude cos(omega t + phase) + velocity t; psi_c(t) = psi0 + psi_rate t."""

    center: tuple = (0.0, 0.0, 0.0)
    amplitude: tuple = (0.0, 0.0, 0.0)
    omega: tuple = (0.0, 0.0, 0.0)
    phase: tuple = (0.0, 0.0, 0.0)
    velocity: tuple = (0.0, 0.0, 0.0)
    psi0: float = 0.0
    psi_rate: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            checked = triple(f.name, v, finite) if isinstance(f.default, tuple) else finite(f.name, v)
            object.__setattr__(self, f.name, checked)


def _limit(name: str, v: object) -> float:
    v = finite(name, v)
    if v < 0:
        raise UspsError(name, "must be >= 0 (0: no limit)")
    return v


@dataclass(frozen=True)
class SimConfig:
    """Everything one closed-loop run needs but its initial state and its steps: plant, controller, reference,
    limits and the flight-like loop's tables (None or the defaults: the paper's ideal loop)."""

    params: Params = field(default_factory=Params)
    gains: Gains = field(default_factory=Gains)
    trajectory: Trajectory | Waypoints = field(default_factory=Trajectory)
    disturbance: tuple = (0.0, 0.0, 0.0)
    thrust_max: float = 0.0
    torque_max: tuple = (0.0, 0.0, 0.0)
    stop_on_slack: bool = True
    loop: flight.Loop = field(default_factory=flight.Loop)
    controller_model: Params | None = None  # the parameters the controller believes; None: the plant's
    disturbance_known: bool = True  # False: the controller is told d = 0
    wind: flight.Wind | None = None
    drag: flight.Drag | None = None
    noise: flight.Noise | None = None
    actuators: flight.Actuators | None = None
    sensors: flight.Sensors | None = None  # IMU, encoder, load cell for the swing EKF
    estimator: flight.Estimator | None = None  # the disturbance observer and the swing EKF
    tether: flight.Tether | None = None  # the cable on S² and a hybrid slack
    limits: flight.Limits | None = None  # the force command projected onto the thrust floor and the tilt cone
    commands: flight.Commands | None = None  # Θ_c's derivatives by the model or a command filter
    stream: int = 0  # the random stream (turbulence, noise) of this run
    uncontrolled: bool = False  # controller = "none": zero thrust and torque (a drop test)

    def __post_init__(self) -> None:
        if self.loop is None:
            object.__setattr__(self, "loop", flight.Loop())
        for name, cls in (("loop", flight.Loop), ("controller_model", Params), *flight.TABLES.items()):
            if getattr(self, name) is not None:
                require(name, getattr(self, name), cls)
        require("disturbance_known", self.disturbance_known, bool)
        object.__setattr__(self, "stream", seed("stream", self.stream))
        require("params", self.params, Params)
        require("gains", self.gains, Gains)
        require("trajectory", self.trajectory, (Trajectory, Waypoints))
        require("stop_on_slack", self.stop_on_slack, bool)
        require("uncontrolled", self.uncontrolled, bool)
        if self.gains.has_payload:
            self.params.require_payload()
        object.__setattr__(self, "disturbance", triple("d", self.disturbance, finite))
        object.__setattr__(self, "thrust_max", _limit("thrust_max", self.thrust_max))
        object.__setattr__(self, "torque_max", triple("torque_max", self.torque_max, _limit))
        flight.check(self)

    @property
    def flight_like(self) -> bool:
        """Whether any part of the flight-like loop is on (else: the paper's ideal loop)."""
        return (self.loop.control_rate_hz > 0 or self.controller_model is not None or not self.disturbance_known
                or self.wind is not None or self.drag is not None or self.noise is not None
                or self.actuators is not None or self.sensors is not None or self.estimator is not None
                or self.commands is not None or self.tether is not None or self.uncontrolled)

    @property
    def state_names(self) -> tuple:
        """The simulator's state: the plant's (``spec.PAYLOAD_STATE`` or ``spec.UAV_STATE``), then χ̄."""
        plant = spec.PAYLOAD_STATE if self.gains.has_payload else spec.UAV_STATE
        return plant + spec.CHIBAR


# initial-state names besides the state's own: rate aliases, and Euler-angle rates (converted to ω = W Θ̇)
RATE_ALIASES = {"dqx": "vqx", "dqy": "vqy", "dqz": "vqz"}
EULER_RATES = ("dphi", "dtheta", "dpsi")


def initial_state(config: SimConfig, **values: object) -> np.ndarray:
    """The simulation state vector from named entries (others 0, SI units, radians), checked against the
    model's domain. Names: the plant's state names, dqx/dqy/dqz, and Euler rates dphi/dtheta/dpsi."""
    names = config.state_names
    x = np.zeros(len(names))
    euler_rates = np.zeros(3)
    for name, value in values.items():
        name = RATE_ALIASES.get(name, name)
        if name in EULER_RATES:
            euler_rates[EULER_RATES.index(name)] = finite(name, value)
        elif name in names and not name.startswith("chibar"):
            x[names.index(name)] = finite(name, value)
        else:
            known = [n for n in names if not n.startswith("chibar")] + list(EULER_RATES)
            raise UspsError(name, f"is not an initial-state name of this plant{suggest(name, known)}; "
                                  f"known: {', '.join(known)}")
    check_state(names, x, config.tether is not None and config.tether.s2)
    if euler_rates.any():
        phi, theta = x[names.index("phi")], x[names.index("theta")]
        # ω = W(Θ) Θ̇, the body-rate matrix the paper prints as Π in (3)
        W = np.array([[1, 0, -np.sin(theta)], [0, np.cos(phi), np.sin(phi) * np.cos(theta)],
                      [0, -np.sin(phi), np.cos(phi) * np.cos(theta)]])
        i = names.index("wx")
        x[i:i + 3] += W @ euler_rates
    return x


def check_state(names: tuple[str, ...], x: np.ndarray, s2: bool = False) -> None:
    """The model's domain: Assumption 1 and the swing guard for the paper's angles; on S² (tether.model = "s2") only
    the chart's range, |g1| <= pi and |g2| <= pi/2, the angles naming the initial direction."""
    for name, bound in (("g1", math.pi), ("g2", math.pi / 2)):
        if name not in names:
            continue
        v = abs(x[names.index(name)])
        if s2 and not v <= bound:
            raise UspsError(name, f"outside the chart's range [-{bound:.4g}, {bound:.4g}] of the cable's direction")
        if not s2 and not v < math.pi / 2:
            raise UspsError(name, "outside (-pi/2, pi/2) (Assumption 1)")
        if not s2 and not v < spec.SWING_LIMIT:
            raise UspsError(name, f"beyond the swing guard |{name}| < {spec.SWING_LIMIT}")
    theta = x[names.index("theta")]
    if not abs(theta) < spec.PITCH_LIMIT:
        raise UspsError("theta", f"at or beyond the pitch singularity guard |theta| < {spec.PITCH_LIMIT} "
                                 f"(Pi singular at +-pi/2)")
