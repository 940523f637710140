"""The one declarative spec of usps: every fact that more than one place needs.

State layouts, parameter order, the paper's values, default gains, the controller and saturation
tables, status codes and guards. Plain data and small helpers, no imports beyond the standard
library: the derivation (``derive/``), the templates (through ``derive/__main__.py``), the Python
package, the C example configuration (generated ``usps_paper_config.h``), the report, the benchmarks
and the tests all read it from here, the way PX4's EKF derivation declares its ``State`` once.

Formulas do not live here: each equation is written once in ``derive/equations.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

# --- state layouts -------------------------------------------------------------------------

# ξ₁: generalised coordinates of the translational subsystem (paper eq. 2)
XI1 = ("qx", "qy", "qz", "g1", "g2")
# ξ₂ = ξ̇₁
XI2 = ("vqx", "vqy", "vqz", "dg1", "dg2")
# Θ = (φ, θ, ψ), the attitude of R = R_z(ψ) R_y(θ) R_x(φ) (paper eq. 3, 5)
THETA = ("phi", "theta", "psi")
# ω: body angular velocity
OMEGA = ("wx", "wy", "wz")

# slung-payload plant state: 16 entries (ξ₁, ξ₂, Θ, ω)
PAYLOAD_STATE = XI1 + XI2 + THETA + OMEGA
# payload-free UAV plant state: 12 entries (q, q̇, Θ, ω)
UAV_STATE = XI1[:3] + XI2[:3] + THETA + OMEGA

N_XI = len(XI1)
N_PAYLOAD_STATE = len(PAYLOAD_STATE)
N_UAV_STATE = len(UAV_STATE)

# controller integrator state χ̄ (PID (31)); kept by the caller / simulator after the plant state
CHIBAR = ("chibar_x", "chibar_y", "chibar_z")
N_CHIBAR = len(CHIBAR)


def _slices(names: tuple[str, ...], groups: dict[str, tuple[str, str]]) -> dict[str, slice]:
    return {group: slice(names.index(first), names.index(last) + 1) for group, (first, last) in groups.items()}


# named blocks of each plant state, so nobody writes x[10:13]
PAYLOAD = _slices(PAYLOAD_STATE, {"q": ("qx", "qz"), "gamma": ("g1", "g2"), "xi1": ("qx", "g2"),
                                  "v": ("vqx", "vqz"), "dgamma": ("dg1", "dg2"), "xi2": ("vqx", "dg2"),
                                  "Theta": ("phi", "psi"), "omega": ("wx", "wz")})
UAV = _slices(UAV_STATE, {"q": ("qx", "qz"), "v": ("vqx", "vqz"), "Theta": ("phi", "psi"), "omega": ("wx", "wz")})


def state_slices(with_payload: bool) -> dict:
    """The named blocks of the slung-payload (True) or UAV (False) plant state."""
    return PAYLOAD if with_payload else UAV


# --- parameters -----------------------------------------------------------------------------

# p: the runtime parameter vector of the translational dynamics, in this order everywhere
PARAMS = ("m_q", "m_p", "l", "g")
# the UAV inertia, diagonal (paper Section V uses J = diag(Jxx, Jyy, Jzz))
INERTIA = ("Jxx", "Jyy", "Jzz")

# paper Section V: m_q = 1.121 kg, m_p = 0.2 kg, J = diag(0.01, 0.0082, 0.0148) kg m², l = 1 m
PAPER_PARAMS = {"m_q": 1.121, "m_p": 0.2, "l": 1.0, "g": 9.81, "J": (0.01, 0.0082, 0.0148)}

# --- gains ----------------------------------------------------------------------------------

# g: the controller gain vector (diagonal gains per axis), as the generated kernels take it
GAIN_VECTORS = ("kc1", "kc2", "kc3", "ki", "ktau1", "ktau2")  # each of 3 entries, x y z
GAIN_SCALARS = ("alpha", "sat_level")
# switches of the position loop, 0 or 1 (packed after the scalars): compensate makes F_c cancel the disturbance it
# is given, F_c - m d (m = m_t with payload, m_q without), as a disturbance observer's estimate needs; 0 is the paper
GAIN_FLAGS = ("compensate",)
N_GAINS = 3 * len(GAIN_VECTORS) + len(GAIN_SCALARS) + len(GAIN_FLAGS)

# Section V-A: k_c1 = 2, k_c2 = 4 (Fig. 2, and K = -diag(2, 2, 2, 4, 4, 4) of (28)), K_1 = -0.2 I (31),
# k_tau1 = 2, k_tau2 = 4, alpha = 0.8 (17). k_c3 and the saturation level d_0 are not printed.
PAPER_GAINS = {"kc1": (2.0, 2.0, 2.0), "kc2": (4.0, 4.0, 4.0), "kc3": (4.0, 4.0, 4.0), "ki": (0.2, 0.2, 0.2),
               "ktau1": (2.0, 2.0, 2.0), "ktau2": (4.0, 4.0, 4.0), "alpha": 0.8, "sat_level": 1.0, "compensate": 0}

# --- the controllers ------------------------------------------------------------------------

# smooth C² saturations with bounded derivatives; tanh is the default
SATURATIONS = ("tanh", "algebraic")


@dataclass(frozen=True)
class Controller:
    """One of the paper's translational controllers, named by its equation number."""

    equation: int
    name: str  # CLI / scenario name
    family: str  # "payload" (16-state plant) or "uav" (12-state plant)
    enum: str  # C enumerator, USPS_CTRL_<enum>
    title: str  # what the paper calls it
    saturated: bool  # contains σ, so it exists once per saturation
    # gains the paper does not print, chosen so that the nested controller linearises to its PD sibling
    gains: tuple = ()

    @property
    def has_payload(self) -> bool:
        return self.family == "payload"

    @property
    def saturations(self) -> tuple:
        return SATURATIONS if self.saturated else SATURATIONS[:1]

    @property
    def label(self) -> str:
        return f"({self.equation}) {self.title}"

    def default_gains(self) -> dict:
        return {**PAPER_GAINS, **dict(self.gains)}


CONTROLLERS = (
    Controller(18, "pd", "payload", "PD_18", "PD", False),
    Controller(19, "sat-pd", "payload", "SAT_PD_19", "saturated PD", True),
    Controller(20, "nested-sat", "payload", "NESTED_SAT_20", "nested saturation", True),
    Controller(21, "nested-sat2", "payload", "NESTED_SAT2_21", "doubly nested saturation", True,
               (("kc2", (1.0, 1.0, 1.0)), ("kc3", (4.0, 4.0, 4.0)))),
    Controller(28, "pd", "uav", "UAV_PD_28", "PD", False),
    Controller(29, "sat-pd", "uav", "UAV_SAT_PD_29", "saturated PD", True),
    Controller(30, "nested-sat", "uav", "UAV_NESTED_SAT_30", "nested saturation", True,
               (("kc2", (1.0, 1.0, 1.0)), ("kc3", (2.0, 2.0, 2.0)))),
    Controller(31, "pid", "uav", "UAV_PID_31", "PID", False),
)
FAMILIES = ("payload", "uav")
BY_EQUATION = {c.equation: c for c in CONTROLLERS}


def controller(equation: int) -> Controller:
    """The controller of a paper equation number."""
    try:
        return BY_EQUATION[equation]
    except (KeyError, TypeError):
        raise KeyError(f"no controller for equation {equation!r}; known: {sorted(BY_EQUATION)}") from None


def controllers_of(family: str) -> dict:
    """{name: equation} of one family, in the paper's order."""
    return {c.name: c.equation for c in CONTROLLERS if c.family == family}


PAYLOAD_CONTROLLERS = controllers_of("payload")
UAV_CONTROLLERS = controllers_of("uav")


def saturations_of(equation: int) -> tuple:
    return controller(equation).saturations


# --- the command limits ([limits]) ----------------------------------------------------------------

# [limits]: the position loop's force projected onto the thrust floor and into the tilt cone before the attitude
# extraction (derive/equations.py limited_force); their kernels take them after the gains, k[N_GAINS:]
LIMITS = ("thrust_min", "tilt_max")
N_LIMITS = len(LIMITS)
# what usps_command.limited (and the log column "limited") adds up: which projection was active
LIMITED_BITS = (("USPS_LIMITED_THRUST", 1, "F_cz raised to limits.thrust_min"),
                ("USPS_LIMITED_TILT", 2, "the horizontal force scaled into the cone of limits.tilt_max"))
# the largest tilt_max: below the pitch guard (|theta| < PITCH_LIMIT)
TILT_MAX_LIMIT = 1.4


# --- the swing-state estimator ([sensors], estimator.swing = "ekf") --------------------------------

# the EKF's state, in this order (derive/swing.py), and its covariance's upper triangle, packed row by row
SWING_STATE = ("g1", "g2", "dg1", "dg2")
SWING_COV_INDEX = tuple((i, j) for i in range(4) for j in range(i, 4))
SWING_COV = tuple(f"cov_{SWING_STATE[i]}_{SWING_STATE[j]}" for i, j in SWING_COV_INDEX)
N_SWING_COV = len(SWING_COV)
# the accelerometer's force residual measures the cable's direction only while it pulls: the EKF takes it while the
# prior's tension is above this fraction of the payload's weight
SWING_TAUT_FRACTION = 0.25


# --- the reference --------------------------------------------------------------------------

# r: the reference at one instant: q_d and its derivatives up to 4th order (q_d ∈ C⁴), ψ_c and 2 derivatives
REFERENCE = ("qd", "dqd", "ddqd", "d3qd", "d4qd")  # each of 3 entries
REFERENCE_YAW = ("psi_c", "dpsi_c", "ddpsi_c")
N_REFERENCE = 3 * len(REFERENCE) + len(REFERENCE_YAW)

# the sinusoid family of references: q_d(t) = center + amplitude cos(omega t + phase) + velocity t per
# axis, psi_c(t) = psi0 + psi_rate t
TRAJECTORY_VECTORS = ("center", "amplitude", "omega", "phase", "velocity")
TRAJECTORY_SCALARS = ("psi0", "psi_rate")
# their SI units, and those of a waypoint reference's fields
TRAJECTORY_UNITS = {"center": "m", "amplitude": "m", "omega": "rad/s", "phase": "rad", "velocity": "m/s",
                    "psi0": "rad", "psi_rate": "rad/s", "waypoints": "m", "times": "s", "speed": "m/s", "yaw": "rad"}
# the scenario's top-level vectors and limits
TOP_UNITS = {"disturbance": "m/s^2", "thrust_max": "N", "torque_max": "N m"}
# what a sweep records per run (usps.analysis.sweep), with its unit ("" for counts, flags and names)
SWEEP_RESULT_UNITS = {"run": "", "status": "", "status_name": "", "stop_time": "s", "settling_time": "s",
                      "final_error": "m", "max_swing": "rad", "min_tension": "N", "converged": ""}
# waypoint references: at most this many segments (the C coefficient table is fixed-size, no heap),
# degree-9 polynomials per axis (C⁴ rest-to-rest minimum crackle) and degree 5 for ψ_c (C²)
MAX_SEGMENTS = 16
WAYPOINT_DEGREE = 9
YAW_DEGREE = 5
# the paper's references: Fig. 2 set point, Fig. 3 climbing oscillation in the plane x = y (Section V-A),
# Fig. 4 experiment (Section V-B)
FIG2_TARGET = (0.5, 1.0, 2.5)
# Section V-B, the experiment (Fig. 4): q_d = (1, 0.5, 1.6) m with (18) and (20), and what the paper measured
FIG4_TARGET = (1.0, 0.5, 1.6)
PAPER_FIG4 = {18: {"settling_time_s": 8.5, "mae_after_settling_m": 0.064, "swing_mae_deg": 4.34, "swing_max_deg": 9.71},
              20: {"settling_time_s": 8.5, "mae_after_settling_m": 0.091, "swing_mae_deg": 4.38, "swing_max_deg": 12.8}}
PAPER_FIG4_STEADY_SWING_DEG = 2.7  # "small steady errors less than 2.7 deg on the swing angles"

# --- the simulator's log ---------------------------------------------------------------------

# what the simulator logs per sample besides the state
# (the flight-like loop's: rotor thrusts, the wind at the vehicle and the plant state the controller saw;
# in the paper's ideal loop these are 0, 0 and the true state)
LOG = (("Fc", 3), ("F", 1), ("theta_c", 3), ("dtheta_c", 3), ("ddtheta_c", 3), ("tau_hat", 3), ("tau", 3),
       ("tension", 1), ("qd", 3), ("rotor", 4), ("wind", 3), ("measured", N_PAYLOAD_STATE), ("limited", 1),
       ("est", len(SWING_STATE)), ("cov", N_SWING_COV), ("innovation", 3), ("nis", 1), ("nis_dof", 1), ("gated", 1),
       ("payload_position", 3), ("payload_velocity", 3), ("n", 3), ("taut", 1), ("tether_events", 1))
N_LOG = sum(n for _, n in LOG)


# the payload's position and velocity and the cable's unit direction (payload from UAV) in every payload run; taut is
# 1 while the cable holds, tether_events counts the slack and re-tautening events so far (tether.slack = "hybrid")
TETHER_LOG = {"payload_position": ("px", "py", "pz"), "payload_velocity": ("vpx", "vpy", "vpz"),
              "n": ("nx", "ny", "nz")}
# the events of a hybrid tether (usps_tether_event.kind), each located inside its step to EVENT_TIME_TOL (s)
TETHER_EVENTS = ("slack", "taut")
EVENT_TIME_TOL = 1e-9


# SI units of every logged quantity and of every state entry, for self-describing outputs
LOG_UNITS = {"Fc": "N", "F": "N", "theta_c": "rad", "dtheta_c": "rad/s", "ddtheta_c": "rad/s^2",
             "tau_hat": "rad/s^2", "tau": "N m", "tension": "N", "qd": "m", "rotor": "N", "wind": "m/s", "limited": "",
             "nis": "", "nis_dof": "", "gated": "", "payload_position": "m", "payload_velocity": "m/s", "n": "",
             "taut": "", "tether_events": "",
             # the innovation of the encoder's update (rad) or of the accelerometer's force residual (N)
             "innovation": "rad | N"}
# the axes of each 3-vector of the log: inertial x y z for forces and positions, phi theta psi for attitudes
LOG_AXES = {name: ("phi", "theta", "psi") if name in ("theta_c", "dtheta_c", "ddtheta_c", "tau_hat") else
            ("x", "y", "z") for name, n in LOG if n == 3}


def state_unit(name: str) -> str:
    """The SI unit of a simulator state entry (plant state or χ̄)."""
    if name.startswith("chibar"):
        return "m s"
    if name in XI1[:3]:
        return "m"
    if name in XI2[:3]:
        return "m/s"
    return "rad/s" if name in XI2 + OMEGA else "rad"


def _log_names(name: str, n: int) -> tuple[str, ...]:
    if n == 1:
        return (name,)
    if name == "rotor":
        return tuple(f"rotor{i + 1}" for i in range(n))
    if name == "measured":
        return tuple(f"measured_{s}" for s in PAYLOAD_STATE)
    if name == "est":
        return tuple(f"est_{s}" for s in SWING_STATE)
    if name == "cov":
        return SWING_COV
    if name == "innovation":
        return tuple(f"innovation_{i + 1}" for i in range(n))
    if name in TETHER_LOG:
        return TETHER_LOG[name]
    return tuple(f"{name}_{axis}" for axis in LOG_AXES[name])


def columns_of(name: str) -> tuple:
    """The log columns of one logged quantity (spec.LOG's name): ("px", "py", "pz") of payload_position, ..."""
    return _log_names(name, dict(LOG)[name])


def log_columns() -> tuple:
    """A name for every column of a log row (usps_sim's aux), in order: Fc_x, ..., qd_z, rotor1, ..., measured_wz."""
    return tuple(c for name, n in LOG for c in _log_names(name, n))


def _swing_unit(name: str) -> str:
    return "rad/s" if name.startswith("d") else "rad"


def log_units() -> tuple:
    """The SI unit of every column of a log row, in the order of log_columns()."""
    units = {"measured": tuple(state_unit(s) for s in PAYLOAD_STATE),
             "est": tuple(_swing_unit(s) for s in SWING_STATE),
             "cov": tuple(("rad^2", "rad^2/s", "rad^2/s^2")[_swing_unit(SWING_STATE[i]).count("/s") +
                                                            _swing_unit(SWING_STATE[j]).count("/s")]
                          for i, j in SWING_COV_INDEX)}
    return tuple(u for name, n in LOG for u in units.get(name, (LOG_UNITS.get(name, ""),) * n))


def log_slices() -> dict:
    """Where each logged quantity sits in one log row."""
    out, offset = {}, 0
    for name, n in LOG:
        out[name] = slice(offset, offset + n)
        offset += n
    return out


# --- the actuator layer: quad-X ------------------------------------------------------------

@dataclass(frozen=True)
class Rotor:
    """One rotor of the quad-X, in the body frame of R (x forward, y left, z up: thrust along +z)."""

    name: str
    x: int  # sign of its x position (the arm is at 45°: position = arm_length / sqrt(2) * (x, y))
    y: int
    spin: int  # +1 counter-clockwise seen from above (its reaction torque is -k T about z), -1 clockwise


# PX4's quad-X numbering and spin directions (1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
# 4 rear-right CW), written in this body frame
ROTORS = (Rotor("front_right", 1, -1, 1), Rotor("rear_left", -1, 1, 1), Rotor("front_left", 1, 1, -1),
          Rotor("rear_right", -1, -1, -1))
N_ROTORS = len(ROTORS)
# geometry and limits of the actuator layer, in this order in usps_quad
QUAD = ("arm_length", "yaw_coefficient", "rotor_thrust_max")


# --- the flight-like loop ----------------------------------------------------------------

# the longest command delay the simulator's fixed ring buffer holds, in control periods
MAX_DELAY = 16
# sensor-noise sigmas by the plant-state block they act on (the scenario's [noise] keys)
NOISE_BLOCKS = {"position": "q", "velocity": "v", "swing": "gamma", "swing_rate": "dgamma", "attitude": "Theta",
                "body_rate": "omega"}
# random channels of the counter-based generator (Philox4x64-10): counter = (channel, index, block, 0)
RANDOM_CHANNELS = ("noise", "gust", "gust_initial", "sensors")
# Dryden low-altitude forms (MIL-HDBK-1797): below 10 ft the 10 ft length scales; the airspeed through the
# frozen turbulence is the mean wind speed, at least this (m/s)
DRYDEN_MIN_ALTITUDE = 3.048
DRYDEN_MIN_AIRSPEED = 1.0


# --- the settings: every key of the scenario tables, declared once ------------------------------------
# From these rows come the settings classes and their validation (usps.settings.flight), the TOML keys and their
# "did you mean", the keywords of usps.simulate and usps.Controller, the fields `usps sweep --vary` accepts, the C
# struct usps_flight (usps_sim.h) with its field checks (usps_layout.h), the bindings' packing and the docs' table
# of settings (docs/settings.md). A new setting is one row plus its physics (its C, its reference).

REQUIRED = None  # the default of a setting that has none: the table needs it

@dataclass(frozen=True)
class Setting:
    """One key of a scenario table: `table.key` in TOML, `key` as a keyword, checked by its kind and range."""

    table: str
    key: str
    kind: str  # "real", "int" (0 .. maximum), "seed" (0 .. 2^64), "bool", "vector" (3 reals), "choice"
    unit: str
    default: object
    doc: str
    minimum: float | None = None  # value >= minimum (> with strict); a vector's every entry
    strict: bool = False
    maximum: float | None = None  # value <= maximum
    choices: tuple = ()
    # the usps_flight field that receives the value as it is (a choice: its index in choices); None: the table's
    # packing converts it (usps.core.bindings)
    c: str | None = None
    # on (off its default) only with the other key of its table set so: (key, ">0") or (key, a choice)
    needs: tuple = ()

    @property
    def name(self) -> str:
        return f"{self.table}.{self.key}"

    @property
    def rule(self) -> str:
        """The range in words, as an error line or the docs state it."""
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "seed":
            return "a whole number in [0, 2^64)"
        if self.kind == "int":
            return f"a whole number in [{self.minimum:g}, {self.maximum:g}]"
        if self.minimum is not None and self.maximum is not None:
            return f"in {'(' if self.strict else '['}{self.minimum:g}, {self.maximum:g}]"
        if self.minimum is not None:
            return f"{'>' if self.strict else '>='} {self.minimum:g}"
        return "any finite number" if self.maximum is None else f"<= {self.maximum:g}"


_RATE = ("control_rate_hz", ">0")
_OBSERVER = ("disturbance", "observer")
_EKF = ("swing", "ekf")
SETTINGS = (
    Setting("loop", "control_rate_hz", "real", "Hz", 0.0, "the controller's rate; 0: at every RK4 stage (the paper's "
            "continuous loop)", minimum=0.0),
    Setting("loop", "delay_periods", "int", "periods", 0, "the command of tick k is applied from tick k + "
            "delay_periods (before then: tick 0's)", minimum=0, maximum=MAX_DELAY, c="delay_periods", needs=(_RATE,)),
    Setting("wind", "mean", "vector", "m/s", (0.0, 0.0, 0.0), "mean air velocity, inertial", c="wind_mean"),
    Setting("wind", "turbulence", "choice", "", "none", "gust model: none, or the Dryden forms of MIL-HDBK-1797 "
            "(low altitude)", choices=("none", "dryden")),
    Setting("wind", "intensity", "real", "m/s", 0.0, "horizontal 1-sigma of the gusts (vertical: the MIL-HDBK-1797 "
            "ratio)", minimum=0.0, needs=(("turbulence", "dryden"),)),
    Setting("wind", "seed", "seed", "", 0, "the gusts' random seed", c="wind_seed"),
    Setting("wind", "altitude", "real", "m", DRYDEN_MIN_ALTITUDE, "sets the Dryden length scales (below 10 ft: the "
            "10 ft ones; 1000 ft is the top of the low-altitude forms)", minimum=0.0, strict=True, maximum=304.8,
            c="altitude"),
    Setting("drag", "rho", "real", "kg/m^3", 1.225, "air density", minimum=0.0),
    Setting("drag", "uav_cd_area", "real", "m^2", 0.0, "drag coefficient times area of the UAV: f = -1/2 rho CdA "
            "|v - w| (v - w)", minimum=0.0),
    Setting("drag", "payload_cd_area", "real", "m^2", 0.0, "drag coefficient times area of the payload",
            minimum=0.0),
    Setting("noise", "seed", "seed", "", 0, "the measurement noise's random seed", c="noise_seed"),
    Setting("noise", "position", "real", "m", 0.0, "1-sigma white noise on q the controller sees", minimum=0.0),
    Setting("noise", "velocity", "real", "m/s", 0.0, "1-sigma white noise on q'", minimum=0.0),
    Setting("noise", "swing", "real", "rad", 0.0, "1-sigma white noise on gamma", minimum=0.0),
    Setting("noise", "swing_rate", "real", "rad/s", 0.0, "1-sigma white noise on gamma'", minimum=0.0),
    Setting("noise", "attitude", "real", "rad", 0.0, "1-sigma white noise on Theta", minimum=0.0),
    Setting("noise", "body_rate", "real", "rad/s", 0.0, "1-sigma white noise on omega", minimum=0.0),
    Setting("actuators", "arm_length", "real", "m", REQUIRED, "rotor distance from the centre (quad-X, 45 deg arms)",
            minimum=0.0, strict=True, c="quad.arm_length"),
    Setting("actuators", "yaw_coefficient", "real", "m", REQUIRED, "rotor reaction torque per thrust", minimum=0.0,
            strict=True, c="quad.yaw_coefficient"),
    Setting("actuators", "rotor_thrust_max", "real", "N", REQUIRED, "each rotor's thrust range is [0, "
            "rotor_thrust_max]", minimum=0.0, strict=True, c="quad.rotor_thrust_max"),
    Setting("actuators", "motor_time_constant", "real", "s", 0.0, "first-order lag of each rotor's thrust (0: none)",
            minimum=0.0, c="motor_time_constant"),
    Setting("actuators", "layout", "choice", "", "quad-x", "rotor layout (PX4's quad-X numbering)",
            choices=("quad-x",)),
    Setting("actuators", "saturation", "choice", "", "priority", "what a demand beyond the rotors gives up: "
            "priority (roll/pitch kept, then the thrust, raised if need be, then yaw; not PX4's default) or px4 "
            "(PX4's allocation with MC_AIRMODE = 0: the thrust lowered, never raised; usps_px4_motors)",
            choices=("priority", "px4"), c="saturation"),
    Setting("sensors", "seed", "seed", "", 0, "the sensors' random seed", c="sensor_seed"),
    Setting("sensors", "imu_rate_hz", "real", "Hz", 0.0, "accelerometer (specific force, body frame) and gyro "
            "sampling rate, the encoder's and the load cell's too; the control rate or a whole multiple of it; 0: no "
            "IMU", minimum=0.0),
    Setting("sensors", "accel_noise", "real", "m/s^2", 0.05, "accelerometer white noise, 1-sigma per sample and axis",
            minimum=0.0, strict=True, c="accel_noise", needs=(("imu_rate_hz", ">0"),)),
    Setting("sensors", "accel_bias", "vector", "m/s^2", (0.0, 0.0, 0.0), "constant accelerometer bias, body frame "
            "(not estimated: it tilts the IMU-only swing estimate by about m_q |b| / T rad)", c="accel_bias",
            needs=(("imu_rate_hz", ">0"),)),
    Setting("sensors", "gyro_noise", "real", "rad/s", 0.005, "gyro white noise, 1-sigma per sample and axis; the "
            "controller's body rate at a tick is the gyro's sample", minimum=0.0, c="gyro_noise",
            needs=(("imu_rate_hz", ">0"),)),
    Setting("sensors", "encoder", "bool", "", False, "a 2-axis tether-angle encoder at the attachment, measuring "
            "gamma1, gamma2 at each IMU sample", c="encoder", needs=(("imu_rate_hz", ">0"),)),
    Setting("sensors", "encoder_noise", "real", "rad", 0.005, "the encoder's white noise, 1-sigma", minimum=0.0,
            strict=True, c="encoder_noise", needs=(("encoder", True),)),
    Setting("sensors", "encoder_resolution", "real", "rad", 0.0, "the encoder's quantisation step (0: none)",
            minimum=0.0, c="encoder_resolution", needs=(("encoder", True),)),
    Setting("sensors", "load_cell", "bool", "", False, "a load cell measuring the tension magnitude at each IMU "
            "sample", c="load_cell", needs=(("imu_rate_hz", ">0"),)),
    Setting("sensors", "load_cell_noise", "real", "N", 0.05, "the load cell's white noise, 1-sigma", minimum=0.0,
            strict=True, c="load_cell_noise", needs=(("load_cell", True),)),
    Setting("estimator", "disturbance", "choice", "", "none", "the disturbance observer (Chen et al. 2000) on the "
            "measured state, once per tick; its estimate is what the controller is told as d",
            choices=("none", "observer"),
            c="observer"),
    Setting("estimator", "bandwidth", "real", "rad/s", 5.0, "the observer's error decays as e^(-bandwidth t)",
            minimum=0.0, strict=True, c="observer_bandwidth", needs=(_OBSERVER,)),
    Setting("estimator", "compensate", "bool", "", True, "F_c also cancels the estimate (F_c - m d_hat)",
            needs=(_OBSERVER,)),
    Setting("estimator", "swing", "choice", "", "measured", "what the controller flies on for gamma, gamma': the "
            "state as [noise] says, or the swing EKF on [sensors] (derive/swing.py)", choices=("measured", "ekf"),
            c="swing_ekf"),
    Setting("estimator", "swing_prior", "real", "rad", 0.1, "the EKF's initial 1-sigma about the hanging rest (gamma "
            "= gamma' = 0), in rad and rad/s", minimum=0.0, strict=True, c="swing_prior", needs=(_EKF,)),
    Setting("estimator", "process_noise", "real", "m/s^2", 0.0, "acceleration noise the EKF adds in quadrature to "
            "sensors.accel_noise for what its model leaves out (0: the matched filter)", minimum=0.0,
            c="swing_process_noise", needs=(_EKF,)),
    Setting("estimator", "gate", "real", "", 0.9999, "the chi-square gate: an update whose NIS is beyond this "
            "quantile of its degrees of freedom is refused", minimum=0.0, strict=True, maximum=0.999999999,
            needs=(_EKF,)),
    Setting("tether", "model", "choice", "", "angles", "the cable's coordinates: the paper's swing angles gamma (a "
            "chart, singular at gamma2 = +-pi/2) or s2, the direction n = (p - q)/l on the unit sphere "
            "(derive/tether.py), no singularity", choices=("angles", "s2"), c="tether_model"),
    Setting("tether", "slack", "choice", "", "stop", "at zero tension: stop (the run ends with USPS_E_SLACK; "
            "stop_on_slack = false flies on with the rigid tether) or hybrid (the payload flies free and the cable "
            "snaps taut with an inelastic impulse; needs model = s2)", choices=("stop", "hybrid"), c="tether_slack"),
    Setting("limits", "thrust_min", "real", "N", REQUIRED, "the thrust floor: F_cz raised to it (a command in every "
            "state: no USPS_E_THRUST_DIR)", minimum=0.0, strict=True),
    Setting("limits", "tilt_max", "real", "rad", REQUIRED, "the tilt cone: the horizontal force scaled to "
            "|F_c,xy| <= F_cz tan(tilt_max), F_cz kept (PX4's order)", minimum=0.0, strict=True,
            maximum=TILT_MAX_LIMIT),
    Setting("commands", "derivatives", "choice", "", "model", "Theta_c's derivatives: by AD along the model's flow "
            "(the paper) or from the command filter (Farrell et al. 2009)", choices=("model", "filter"),
            c="command_filter"),
    Setting("commands", "filter_bandwidth", "real", "rad/s", 40.0, "the critically damped filter's bandwidth (it "
            "follows a ramp 2/bandwidth + half a control period behind)", minimum=0.0, strict=True,
            c="filter_bandwidth", needs=(("derivatives", "filter"),)),
)
SETTING_TABLES = tuple(dict.fromkeys(s.table for s in SETTINGS))

# [params] and [gains]: the plant and the controller (their C structs usps_params, usps_gains come from PARAMS and
# GAIN_*; their classes usps.settings.config.Params, Gains check these rows)
_GAIN_DOCS = {"kc1": "position gain k_c1 of (18)-(21), (29), (30); K = -[diag(kc1) diag(kc2)] of (28)",
              "kc2": "velocity gain k_c2", "kc3": "inner gain k_c3 of (21), (30)",
              "ki": "integral gain of (31): K_1 = -diag(ki)", "ktau1": "attitude gain k_tau1 of (17)",
              "ktau2": "attitude gain k_tau2 of (17)"}
MODEL_SETTINGS = (
    Setting("params", "m_q", "real", "kg", PAPER_PARAMS["m_q"], "UAV mass", minimum=0.0, strict=True),
    Setting("params", "m_p", "real", "kg", PAPER_PARAMS["m_p"], "payload mass (> 0 with a payload controller)",
            minimum=0.0),
    Setting("params", "l", "real", "m", PAPER_PARAMS["l"], "tether length", minimum=0.0, strict=True),
    Setting("params", "g", "real", "m/s^2", PAPER_PARAMS["g"], "gravity", minimum=0.0, strict=True),
    Setting("params", "J", "vector", "kg m^2", PAPER_PARAMS["J"], "UAV inertia diag(Jxx, Jyy, Jzz) (a number: the "
            "same on each axis; Jxx, Jyy, Jzz set one axis)", minimum=0.0, strict=True),
    *(Setting("gains", name, "vector", "", PAPER_GAINS[name], doc, minimum=0.0, strict=True)
      for name, doc in _GAIN_DOCS.items()),
    Setting("gains", "alpha", "real", "", PAPER_GAINS["alpha"], "homogeneity degree of (17)", minimum=0.0, strict=True,
            maximum=1.0),
    Setting("gains", "sat_level", "real", "", PAPER_GAINS["sat_level"], "the bound d_0 of sigma(s) = d_0 sat(s / d_0)",
            minimum=0.0, strict=True),
    Setting("gains", "compensate", "bool", "", False, "F_c cancels the disturbance it is told (F_c - m d)"),
)


def settings_of(table: str) -> tuple:
    """The rows of one scenario table (params, gains or a flight-like one), in their declared order."""
    return tuple(s for s in MODEL_SETTINGS + SETTINGS if s.table == table)


# the fields of usps_flight that no setting fills as it is: the bindings derive them from the tables
# (name, C type, doc); the direct ones come from SETTINGS' c
FLIGHT_DERIVED = (
    ("loop", "control_period", "usps_real", "s: 1 / loop.control_rate_hz; 0: the controller at every RK4 stage (the "
                                            "paper's continuous loop); a whole number of integration steps"),
    ("controller_model", "controller_model", "int", "1: the controller believes controller_params instead of params"),
    ("controller_model", "controller_params", "usps_params", "[controller_model]"),
    ("disturbance", "disturbance_unknown", "int", "1: the controller is told d = 0 (the plant still feels d)"),
    ("wind", "turbulence", "usps_real", "m/s, wind.intensity with wind.turbulence = dryden; 0: none"),
    ("drag", "drag", "usps_real[2]", "c = 1/2 rho CdA of the UAV and of the payload (kg/m): f = -c |v - w| (v - w)"),
    ("noise", "noise", "usps_real[USPS_N_PAYLOAD_STATE]", "1-sigma per plant-state entry (plant layout), added to "
                                                          "the state the controller sees at each tick"),
    ("run", "stream", "uint64_t", "the random stream of this run"),
    ("actuators", "actuators", "int", "1: the quad-X layer in the plant: allocation with per-rotor saturation, lag"),
    ("actuators", "quad", "usps_quad", "its geometry and limits"),
    ("sensors", "imu_period", "usps_real", "s: 1 / sensors.imu_rate_hz; 0: no sensors"),
    ("estimator", "swing_gate", "usps_real[3]", "the chi-square quantiles of estimator.gate for 1, 2 and 3 degrees "
                                                "of freedom"),
    ("run", "uncontrolled", "int", "1: controller = none: zero thrust and torque (a drop test, for plant checks)"),
    ("estimator", "swing_tension_min", "usps_real", "N: the accelerometer's residual updates the EKF only while the "
                                                    "prior's tension exceeds it (SWING_TAUT_FRACTION m_p g)"),
)
# the order of usps_flight's fields: each table's derived fields, then those its settings fill as they are
FLIGHT_ORDER = ("loop", "controller_model", "disturbance", "wind", "drag", "noise", "run", "actuators", "sensors",
                "estimator", "tether", "limits", "commands")


# --- status codes and guards -----------------------------------------------------------------

# status codes of every C entry point: (name, meaning); the code is the position
STATUS = (
    ("USPS_OK", "ok"),
    ("USPS_E_NULL", "a required pointer is NULL"),
    ("USPS_E_NONFINITE", "NaN or Inf in an input, or produced by a step"),
    ("USPS_E_PARAM", "physical parameter out of range (m_q, l, g, J > 0; m_p > 0 with a payload, >= 0 without)"),
    ("USPS_E_GAIN", "gain or limit out of range (gains > 0, alpha in (0, 1], sat_level > 0; with limits "
                    f"thrust_min > 0, tilt_max in (0, {TILT_MAX_LIMIT:g}])"),
    ("USPS_E_SWING", "swing angle outside the model's domain (|gamma| >= USPS_SWING_LIMIT, Assumption 1)"),
    ("USPS_E_PITCH", "pitch at the Euler-angle singularity (|theta| >= USPS_PITCH_LIMIT, Pi singular)"),
    ("USPS_E_THRUST_DIR", "commanded force with non-positive vertical component (F_cz <= 0)"),
    ("USPS_E_SLACK", "tether tension <= 0: slack tether, the rigid-tether model no longer holds"),
    ("USPS_E_CONFIG", "unknown controller or saturation, wrong plant, bad dt, step count or sizes"),
)
STATUS_CODE = {name: code for code, (name, _) in enumerate(STATUS)}

# guards of the model's domain (rad): Assumption 1 and the Euler-angle singularity of Π
SWING_LIMIT = 1.5
PITCH_LIMIT = 1.5
