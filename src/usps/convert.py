"""Conversions between another simulator's state and usps's: for an external loop driving ``usps.Controller``.

usps's slung-payload state (``usps.spec.PAYLOAD_STATE``, 16 entries) is

    qx qy qz g1 g2 | vqx vqy vqz dg1 dg2 | phi theta psi | wx wy wz

q the UAV's position (world ENU: x east, y north, z up), γ₁, γ₂ the swing angles, Θ = (φ, θ, ψ) the ZYX Euler
angles of R = R_z(ψ) R_y(θ) R_x(φ) (body FLU to world), ω the body angular velocity (FLU). The swing angles place
the payload at p = q + l n with the cable direction

    n = (sin γ₁ cos γ₂, sin γ₂, −cos γ₁ cos γ₂)

(the parametrisation the derivation's mass matrix implies, ``derive.model.payload_position``): γ₁ swings the
payload towards +x, γ₂ towards +y, and (0, 0) hangs it straight below. The chart covers |γ₁|, |γ₂| < π/2 (the
paper's Assumption 1); a direction outside it (the payload above the UAV's horizontal plane) is refused.
The payload-free UAV's state (``usps.spec.UAV_STATE``, 12 entries) is the same without γ and γ̇.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from usps import spec
from usps.validate import UspsError

_CHART_EDGE = 1e-9  # |n_z| below this: the direction is on the chart's edge (γ₁ or γ₂ = ±π/2)


def _vector(name: str, value: object, size: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise UspsError(name, f"must be {size} numbers") from None
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise UspsError(name, f"must be {size} finite numbers, got shape {v.shape}")
    return v


def rotation_from_quaternion(q: npt.ArrayLike) -> np.ndarray:
    """R (body to world) of a unit quaternion (w, x, y, z), normalised first (a norm off 1 by over 1e-3 is refused)."""
    w, x, y, z = v = _vector("quaternion", q, 4)
    norm = float(np.linalg.norm(v))
    if abs(norm - 1.0) > 1e-3:
        raise UspsError("quaternion", f"must be a unit quaternion (w, x, y, z), its norm is {norm:.6g}")
    w, x, y, z = v / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def euler_from_rotation(R: npt.ArrayLike) -> np.ndarray:
    """Θ = (φ, θ, ψ) of R = R_z(ψ) R_y(θ) R_x(φ) (paper (3)); R must be a rotation to 1e-6."""
    try:
        m = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise UspsError("R", "must be a 3x3 rotation matrix") from None
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise UspsError("R", f"must be a finite 3x3 rotation matrix, got shape {m.shape}")
    if np.abs(m.T @ m - np.eye(3)).max() > 1e-6 or np.linalg.det(m) < 0:
        raise UspsError("R", "must be a rotation matrix (orthonormal, det +1, to 1e-6)")
    return np.array([np.arctan2(m[2, 1], m[2, 2]), -np.arcsin(np.clip(m[2, 0], -1.0, 1.0)),
                     np.arctan2(m[1, 0], m[0, 0])])


def rotation_from_euler(theta: npt.ArrayLike) -> np.ndarray:
    """R = R_z(ψ) R_y(θ) R_x(φ) of Θ = (φ, θ, ψ)."""
    phi, th, psi = _vector("Theta", theta, 3)
    cx, sx, cy, sy, cz, sz = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    return np.array([[cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                     [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                     [-sy, cy * sx, cy * cx]])


def cable_direction(gamma: npt.ArrayLike) -> np.ndarray:
    """n = (s₁c₂, s₂, −c₁c₂): the unit vector from the UAV to the payload."""
    g1, g2 = _vector("gamma", gamma, 2)
    return np.array([np.sin(g1) * np.cos(g2), np.sin(g2), -np.cos(g1) * np.cos(g2)])


def swing_from_cable(n: npt.ArrayLike, n_dot: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(γ, γ̇) of a cable direction n (normalised first) and its rate ṅ (its part along n ignored): γ₂ = asin n_y,
    γ₁ = atan2(n_x, −n_z); γ̇ from ṅ = ∂n/∂γ γ̇, whose two columns are orthogonal, of lengths cos γ₂ and 1."""
    v = _vector("n", n, 3)
    norm = float(np.linalg.norm(v))
    if norm == 0.0:
        raise UspsError("n", "must be a direction (not zero)")
    v = v / norm
    if v[2] > -_CHART_EDGE:
        raise UspsError("n", "points at or above the UAV's horizontal plane: outside the swing angles' chart "
                             "(|gamma| < pi/2)")
    g1, g2 = np.arctan2(v[0], -v[2]), np.arcsin(np.clip(v[1], -1.0, 1.0))
    gamma = np.array([g1, g2])
    if n_dot is None:
        return gamma, np.zeros(2)
    w = _vector("n_dot", n_dot, 3) / norm
    d_g1, d_g2 = _cable_jacobian(gamma).T
    return gamma, np.array([d_g1 @ w / np.cos(g2) ** 2, d_g2 @ w])


def _cable_jacobian(gamma: np.ndarray) -> np.ndarray:
    """∂n/∂γ (3 × 2)."""
    c1, s1, c2, s2 = np.cos(gamma[0]), np.sin(gamma[0]), np.cos(gamma[1]), np.sin(gamma[1])
    return np.array([[c1 * c2, -s1 * s2], [0.0, c2], [s1 * c2, c1 * s2]])


def payload_state(position: npt.ArrayLike, velocity: npt.ArrayLike, *, body_rates: npt.ArrayLike,
                  R: npt.ArrayLike | None = None, quaternion: npt.ArrayLike | None = None,
                  n: npt.ArrayLike | None = None, n_dot: npt.ArrayLike | None = None,
                  payload_position: npt.ArrayLike | None = None, payload_velocity: npt.ArrayLike | None = None,
                  l: float | None = None) -> np.ndarray:
    """usps's 16-entry state from the UAV's position and velocity (world ENU, m, m/s), its attitude (``R`` body FLU
    to world, or ``quaternion`` (w, x, y, z) of it), its body rates (FLU, rad/s), and the cable: its direction ``n``
    (and ``n_dot``), or the payload's position (and velocity) with the tether length ``l``."""
    q, v, w = _vector("position", position, 3), _vector("velocity", velocity, 3), _vector("body_rates", body_rates, 3)
    theta = _attitude(R, quaternion)
    if (n is None) == (payload_position is None):
        raise UspsError("n", "or payload_position: give exactly one cable description")
    unused = [k for k, v in (("payload_velocity", payload_velocity), ("l", l)) if v is not None] if n is not None \
        else (["n_dot"] if n_dot is not None else [])
    if unused:
        raise UspsError(unused[0], "belongs to the other cable description (n, n_dot or payload_position, "
                                   "payload_velocity, l): it would have no effect")
    if n is not None:
        gamma, gamma_dot = swing_from_cable(n, n_dot)
    else:
        if l is None or not 0 < float(l) < np.inf:
            raise UspsError("l", "the tether length (m, > 0) is needed with payload_position")
        rel = _vector("payload_position", payload_position, 3) - q
        distance = float(np.linalg.norm(rel))
        if abs(distance - float(l)) > 1e-6 * max(1.0, float(l)):
            raise UspsError("payload_position", f"is {distance:.6g} m from the UAV, not the tether length {l:g} m "
                                                "(the model's cable is taut and rigid)")
        rel_v = None if payload_velocity is None else _vector("payload_velocity", payload_velocity, 3) - v
        gamma, gamma_dot = swing_from_cable(rel / distance, None if rel_v is None else rel_v / distance)
    return np.concatenate([q, gamma, v, gamma_dot, theta, w])


def uav_state(position: npt.ArrayLike, velocity: npt.ArrayLike, *, body_rates: npt.ArrayLike,
              R: npt.ArrayLike | None = None, quaternion: npt.ArrayLike | None = None) -> np.ndarray:
    """usps's 12-entry payload-free state (``usps.spec.UAV_STATE``) from the same UAV quantities."""
    return np.concatenate([_vector("position", position, 3), _vector("velocity", velocity, 3), _attitude(R, quaternion),
                           _vector("body_rates", body_rates, 3)])


def _attitude(R: npt.ArrayLike | None, quaternion: npt.ArrayLike | None) -> np.ndarray:
    if R is not None and quaternion is None:
        return euler_from_rotation(R)
    if quaternion is not None and R is None:
        return euler_from_rotation(rotation_from_quaternion(quaternion))
    raise UspsError("R", "or quaternion: give exactly one attitude")


def parts(x: npt.ArrayLike, l: float | None = None) -> dict[str, Any]:
    """The other way: position, velocity, R, body_rates of a 16- or 12-entry usps state, and for a 16-entry one
    gamma, gamma_dot, n, n_dot, and with ``l`` payload_position and payload_velocity."""
    try:
        s = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise UspsError("x", "must be a usps state (16 or 12 numbers)") from None
    if s.shape not in ((spec.N_PAYLOAD_STATE,), (spec.N_UAV_STATE,)) or not np.all(np.isfinite(s)):
        raise UspsError("x", f"must be {spec.N_PAYLOAD_STATE} or {spec.N_UAV_STATE} finite numbers, got {s.shape}")
    names = spec.PAYLOAD_STATE if s.size == spec.N_PAYLOAD_STATE else spec.UAV_STATE

    def get(*keys: str) -> np.ndarray:
        return np.array([s[names.index(k)] for k in keys])

    out: dict[str, Any] = {"position": get("qx", "qy", "qz"), "velocity": get("vqx", "vqy", "vqz"),
                           "R": rotation_from_euler(get("phi", "theta", "psi")), "body_rates": get("wx", "wy", "wz")}
    if s.size == spec.N_PAYLOAD_STATE:
        gamma, gamma_dot = get("g1", "g2"), get("dg1", "dg2")
        n, n_dot = cable_direction(gamma), _cable_jacobian(gamma) @ gamma_dot
        out.update(gamma=gamma, gamma_dot=gamma_dot, n=n, n_dot=n_dot)
        if l is not None:
            if not 0 < float(l) < np.inf:
                raise UspsError("l", f"must be a tether length > 0 (m), got {l!r}")
            out.update(payload_position=out["position"] + float(l) * n,
                       payload_velocity=out["velocity"] + float(l) * n_dot)
    return out
