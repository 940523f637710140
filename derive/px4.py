"""PX4's multicopter allocator in its own units, derived from usps's rotor geometry (derive/actuators.py).

PX4 (src/modules/control_allocator) maps each rotor's output u ∈ [0, 1] (its thrust T = CT u, CT the rotor's
full thrust) to a wrench in FRD through its effectiveness matrix B (rows: roll, pitch, yaw torque; x, y, z
force), takes the pseudo-inverse and divides its columns by a scale s (ControlAllocationPseudoInverse's
normalisation), and reads its thrust and torque setpoints in those units, c = s ⊙ wrench. Here B is usps's
effectiveness in PX4's frames and units, s follows PX4's rule, and the normalised mix is proved to be constants
(the same for every quad-X): the C then needs s(geometry) and the constant mix alone.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import sympy as sp

from derive import actuators
from derive.codegen import SympyToCasadi, documented
from derive.types import Function, Sym
from usps import spec

ct = sp.symbols("rotor_thrust_max", positive=True)
FLU_FRD = sp.diag(1, -1, -1)  # v_FRD = D v_FLU, and back
PX4_AXES = ("roll", "pitch", "yaw", "thrust_x", "thrust_y", "thrust_z")


@cache
def effectiveness() -> Sym:
    """PX4's B (6 × 4): the FRD wrench of each rotor at full output (usps's rotor order is PX4's quad-X)."""
    B = actuators.effectiveness() * ct  # (F, τ_FLU) per unit output
    torque_frd = FLU_FRD * B[1:4, :]
    force_frd = sp.Matrix.vstack(sp.zeros(2, spec.N_ROTORS), -B[0, :])  # thrust along -z FRD
    return sp.Matrix.vstack(torque_frd, force_frd)


@cache
def mix_and_scale() -> tuple[Sym, Sym]:
    """(mix, s): PX4's normalised pseudo-inverse (4 × 6) and its column scale s (6)."""
    B = effectiveness()
    rows = [0, 1, 2, 5]  # the x, y force rows are zero: the pseudo-inverse inverts the other four
    inverse = B.extract(rows, list(range(spec.N_ROTORS))).inv().applyfunc(sp.simplify)
    raw = sp.zeros(spec.N_ROTORS, 6)
    for k, r in enumerate(rows):
        raw[:, r] = inverse[:, k]
    assert (B * raw * B - B).applyfunc(sp.simplify) == sp.zeros(6, spec.N_ROTORS), "not B's pseudo-inverse"
    n = spec.N_ROTORS
    norm2 = [sp.simplify((raw[:, j].T * raw[:, j])[0]) for j in range(6)]
    roll_pitch = sp.sqrt(sp.Max(norm2[0], norm2[1]) / sp.Rational(n, 2))
    s = sp.Matrix([roll_pitch, roll_pitch, sp.Max(*raw[:, 2]), 0, 0, -sum(raw[:, 5]) / n]).applyfunc(sp.simplify)
    mix = sp.zeros(n, 6)
    for j in range(6):
        mix[:, j] = raw[:, j] / s[j] if s[j] != 0 else raw[:, j]
    mix = mix.applyfunc(sp.simplify)
    assert not mix.free_symbols, f"the normalised mix depends on the geometry: {mix}"
    return mix, s


def functions() -> list[tuple[Function, str]]:
    return documented(scale_function)


def scale_function() -> Function:
    """usps_px4_scale: PX4's normalisation s of the quad's geometry (arm_length, yaw_coefficient,
    rotor_thrust_max): roll and pitch, yaw, z thrust (PX4's c = s ⊙ wrench; x and y thrust have no rotor)."""
    g = ca.SX.sym("geometry", 3)
    conv = SympyToCasadi({actuators.arm: g[0], actuators.k_yaw: g[1], ct: g[2]})
    _, s = mix_and_scale()
    return ca.Function("usps_px4_scale", [g], [ca.densify(ca.cse(conv(sp.Matrix([s[0], s[2], s[5]]))))],
                       ["geometry"], ["s"])


def mix_literals() -> list[list[str]]:
    """The normalised mix, rotor by rotor (roll, pitch, yaw, z thrust), as C literals for the template."""
    mix, _ = mix_and_scale()
    return [[f"USPS_R({sp.N(mix[i, j], 17)})" for j in (0, 1, 2, 5)] for i in range(spec.N_ROTORS)]
