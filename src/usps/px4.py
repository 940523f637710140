"""PX4's conventions: its estimator's state in usps's, and usps's command as PX4's setpoints and motor outputs.

usps works in world ENU (x east, y north, z up) with body FLU (x forward, y left, z up); PX4 in world NED with
body FRD. The two world frames swap x and y and flip z, the two body frames flip y and z:

    v_ENU = T v_NED,  T = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]       v_FLU = D v_FRD,  D = diag(1, -1, -1)

so R (FLU to ENU) = T R_PX4 (FRD to NED) D. The rotor numbering and spin directions are PX4's quad-X: 0 front
right (CCW seen from above), 1 rear left (CCW), 2 front left (CW), 3 rear right (CW).

PX4's multicopter control allocator (src/modules/control_allocator) builds the effectiveness matrix B of its
rotors (ActuatorEffectivenessRotors: the rotor at p with axis a = (0, 0, -1) FRD, thrust coefficient CT and
moment ratio KM, CCW positive, gives thrust CT a and torque CT p × a - CT KM a per unit of its output u), takes
its pseudo-inverse and divides its columns by a scale s (ControlAllocationPseudoInverse's normalisation: roll
and pitch by sqrt(max(|col_roll|², |col_pitch|²) / (n/2)), yaw by its largest entry, z thrust by minus the mean
of its column), then reads VehicleThrustSetpoint and VehicleTorqueSetpoint in those units: c = s ⊙ wrench. So a
thrust setpoint of -1 along z is every rotor at full thrust. With CT = the rotor's full thrust (N) and
KM = the yaw coefficient (m), u is each rotor's relative thrust in [0, 1].

The known answers of tests/data/px4_known_answers.json were produced by PX4's own code (its commits are listed
there); the functions here are written from the definitions above and checked against them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from usps import convert, spec
from usps.validate import UspsError

T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # its own inverse
D_FLU_FRD = np.diag([1.0, -1.0, -1.0])  # its own inverse

# ControlAllocationSequentialDesaturation: an actuator whose share of a desaturation direction is below this is
# not used to desaturate; yaw may push the upper limit by this fraction of the range
_WEAK_ACTUATOR = 0.2
_YAW_HEADROOM = 0.15
_SMALL_MIX = 1e-3  # mix entries below this are set to 0 (PX4's normalisation)


@dataclass(frozen=True)
class Vehicle:
    """A PX4 quad-X: each rotor's full thrust (N, PX4's CA_ROTORi_CT), the centre-to-rotor distance (m; PX4's
    CA_ROTORi_PX, PY = ±arm/√2), the rotor torque per thrust (m, |CA_ROTORi_KM|) and PX4's THR_MDL_FAC k."""

    rotor_thrust_max: float
    arm_length: float
    yaw_coefficient: float
    thrust_model_factor: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rotor_thrust_max", "arm_length", "yaw_coefficient"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise UspsError(name, f"must be a finite number > 0, got {value!r}")
        k = self.thrust_model_factor
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not 0.0 <= k <= 1.0:
            raise UspsError("thrust_model_factor", f"must be in [0, 1] (PX4's THR_MDL_FAC), got {k!r}")

    def effectiveness(self) -> np.ndarray:
        """PX4's B (6 × 4): rows roll, pitch, yaw torque (N m, FRD), thrust x, y, z (N, FRD); column i the wrench
        of rotor i at full output."""
        a = self.arm_length / math.sqrt(2.0)
        # usps's rotor table (FLU, PX4's order) in FRD; PX4's KM is positive for a CCW rotor
        positions = np.array([[r.x * a, -r.y * a, 0.0] for r in spec.ROTORS])
        moment_ratio = self.yaw_coefficient * np.array([float(r.spin) for r in spec.ROTORS])
        axis = np.array([0.0, 0.0, -1.0])
        ct = self.rotor_thrust_max
        B = np.zeros((6, 4))
        for i in range(4):
            B[:3, i] = ct * np.cross(positions[i], axis) - ct * moment_ratio[i] * axis
            B[3:, i] = ct * axis
        return B

    def normalisation(self) -> tuple[np.ndarray, np.ndarray]:
        """(mix, s): PX4's normalised pseudo-inverse of B (4 × 6) and the scale s it divided the columns by."""
        mix = np.linalg.pinv(self.effectiveness())
        n = mix.shape[0]
        s = np.ones(6)
        s[0] = s[1] = math.sqrt(max(mix[:, 0] @ mix[:, 0], mix[:, 1] @ mix[:, 1]) / (n / 2.0))
        s[2] = mix[:, 2].max()
        s[3] = s[4] = max(mix[:, 3].max(), mix[:, 4].max())
        z_sum = mix[:, 5].sum()
        s[5] = -z_sum / n if -z_sum > 0 else 1.0
        eps = float(np.finfo(np.float32).eps)
        divided = np.where(s > eps, s, 1.0)
        mix = mix / divided
        mix[np.abs(mix) < _SMALL_MIX] = 0.0
        return mix, s


def _wrench(F: object, tau: object) -> tuple[float, np.ndarray]:
    if isinstance(F, bool) or not isinstance(F, (int, float, np.floating)) or not math.isfinite(float(F)):
        raise UspsError("F", f"must be a finite number (N), got {F!r}")
    return float(F), convert._vector("tau", tau, 3)


def state(position_ned: npt.ArrayLike, velocity_ned: npt.ArrayLike, q: npt.ArrayLike,
          angular_velocity: npt.ArrayLike) -> np.ndarray:
    """usps's 12 UAV states (``usps.spec.UAV_STATE``) from PX4's vehicle_local_position (x, y, z and vx, vy, vz,
    NED, m and m/s), vehicle_attitude.q ((w, x, y, z), FRD body to NED) and vehicle_angular_velocity.xyz (FRD,
    rad/s)."""
    position = T_ENU_NED @ convert._vector("position_ned", position_ned, 3)
    velocity = T_ENU_NED @ convert._vector("velocity_ned", velocity_ned, 3)
    R = T_ENU_NED @ convert.rotation_from_quaternion(q) @ D_FLU_FRD
    omega = D_FLU_FRD @ convert._vector("angular_velocity", angular_velocity, 3)
    return convert.uav_state(position, velocity, body_rates=omega, R=R)


def setpoints(F: float, tau: npt.ArrayLike, vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """(thrust, torque): VehicleThrustSetpoint.xyz and VehicleTorqueSetpoint.xyz (FRD, PX4's normalised units)
    for usps's collective thrust F (N, along body +z FLU) and body torque tau (N m, FLU)."""
    F, tau = _wrench(F, tau)
    _, s = vehicle.normalisation()
    thrust = s[3:] * np.array([0.0, 0.0, -F])
    torque = s[:3] * (D_FLU_FRD @ tau)
    return thrust + 0.0, torque + 0.0  # no -0.0 entries


def _desaturation_gain(u: np.ndarray, direction: np.ndarray, lo: float, hi: float) -> float:
    k_min = k_max = 0.0
    for ui, di in zip(u, direction):
        if abs(di) < _WEAK_ACTUATOR:
            continue
        for limit, beyond in ((lo, ui < lo), (hi, ui > hi)):
            if beyond:
                k = (limit - ui) / di
                k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _desaturated(u: np.ndarray, direction: np.ndarray, lo: float, hi: float, thrust_only: bool = False
                 ) -> np.ndarray:
    """PX4's two-pass desaturation along one direction (the second pass half the remaining gain); along the
    thrust, only a gain that lowers the thrust (PX4's increase_only on its negative z column)."""
    gain = _desaturation_gain(u, direction, lo, hi)
    if thrust_only and gain < 0:
        return u
    u = u + gain * direction
    return u + 0.5 * _desaturation_gain(u, direction, lo, hi) * direction


def allocation(F: float, tau: npt.ArrayLike, vehicle: Vehicle) -> np.ndarray:
    """Each rotor's relative thrust in [0, 1] as PX4's allocator with MC_AIRMODE = 0 makes it
    (ControlAllocationSequentialDesaturation): roll, pitch and thrust mixed; the thrust lowered, never raised,
    to fit; roll, then pitch scaled down; then yaw added and scaled down within the range plus 15 % headroom;
    the thrust lowered again; clipped to [0, 1]."""
    thrust, torque = setpoints(F, tau, vehicle)
    mix, _ = vehicle.normalisation()
    c = np.concatenate([torque, thrust])
    u = mix[:, [0, 1, 3, 4, 5]] @ c[[0, 1, 3, 4, 5]]
    u = _desaturated(u, mix[:, 5], 0.0, 1.0, thrust_only=True)
    u = _desaturated(u, mix[:, 0], 0.0, 1.0)
    u = _desaturated(u, mix[:, 1], 0.0, 1.0)
    u = u + mix[:, 2] * c[2]
    u = _desaturated(u, mix[:, 2], 0.0, 1.0 + _YAW_HEADROOM)
    u = _desaturated(u, mix[:, 5], 0.0, 1.0, thrust_only=True)
    return np.clip(u, 0.0, 1.0)


def motors(F: float, tau: npt.ArrayLike, vehicle: Vehicle) -> np.ndarray:
    """ActuatorMotors.control[0..3] in [0, 1], PX4's rotor order: the allocation above through the inverse of
    PX4's thrust curve t = (1 - k) u + k u² (k = thrust_model_factor, PX4's THR_MDL_FAC).

    PX4's own output stage (FunctionMotors) applies that inverse to the ActuatorMotors it receives with its own
    THR_MDL_FAC: to publish ActuatorMotors to PX4, leave thrust_model_factor at 0 (then these are the relative
    thrusts PX4's allocator would publish); a k > 0 gives the command an ESC with that thrust curve needs."""
    t = allocation(F, tau, vehicle)
    k = vehicle.thrust_model_factor
    if k == 0:
        return t
    b = 1.0 - k
    return np.where(t > 0, -b / (2 * k) + np.sqrt(b * b / (4 * k * k) + t / k), 0.0)
