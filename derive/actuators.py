"""The quad-X actuator layer: wrench (F, τ) ↔ rotor thrusts, derived from the rotor geometry of usps.spec.

Each rotor i at body position r_i = (a/√2)(x_i, y_i, 0) pushes T_i along the body z axis; it adds r_i × T_i e_z
to the torque and its drag adds −spin_i k T_i about z (k: the rotor's torque-to-thrust ratio, in m). The
effectiveness matrix B maps T to (F, τ); its inverse, the allocation, is derived here and proved exact.
The saturation (which part of the wrench is given up first) is logic, in templates/usps_actuators.c.j2.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import sympy as sp

from derive.codegen import SympyToCasadi, documented
from derive.types import Function, Sym
from usps import spec

arm, k_yaw = sp.symbols("arm_length yaw_coefficient", positive=True)
T = sp.Matrix(sp.symbols(f"T1:{spec.N_ROTORS + 1}", real=True))
wrench = sp.Matrix(sp.symbols("F tau_x tau_y tau_z", real=True))


@cache
def effectiveness() -> Sym:
    """B with (F, τx, τy, τz) = B T."""
    d = arm / sp.sqrt(2)
    cols = []
    for r in spec.ROTORS:
        pos = sp.Matrix([d * r.x, d * r.y, 0])
        torque = pos.cross(sp.Matrix([0, 0, 1])) + sp.Matrix([0, 0, -r.spin * k_yaw])
        cols.append(sp.Matrix([1, torque[0], torque[1], torque[2]]))
    return sp.Matrix.hstack(*cols)


@cache
def allocation() -> Sym:
    """B⁻¹, simplified: T = B⁻¹ (F, τ)."""
    Binv = effectiveness().inv().applyfunc(sp.simplify)
    assert (Binv * effectiveness() - sp.eye(spec.N_ROTORS)).applyfunc(sp.simplify) == sp.zeros(spec.N_ROTORS)
    return Binv


def functions() -> list[tuple[Function, str]]:
    """[(function, doc)] of every generated entry point of this module."""
    return documented(mixer_functions)


def mixer_functions() -> list[Function]:
    """usps_mix: (F, τ) → the rotor thrusts of the collective, roll/pitch and yaw parts; usps_unmix: T → (F, τ)."""
    w, g, t = ca.SX.sym("wrench", 4), ca.SX.sym("geometry", 2), ca.SX.sym("T", spec.N_ROTORS)
    conv = SympyToCasadi({**dict(zip(wrench, ca.vertsplit(w))), arm: g[0], k_yaw: g[1],
                          **dict(zip(T, ca.vertsplit(t)))})
    Binv = allocation()
    parts = [conv(Binv[:, 0] * wrench[0]), conv(Binv[:, 1:3] * wrench[1:3, 0]), conv(Binv[:, 3] * wrench[3])]
    mix = ca.Function("usps_mix", [w, g], [ca.densify(ca.cse(e)) for e in parts], ["wrench", "geometry"],
                      ["collective", "roll_pitch", "yaw"])
    unmix = ca.Function("usps_unmix", [t, g], [ca.densify(ca.cse(conv(effectiveness() * T)))], ["T", "geometry"],
                        ["wrench"])
    return [mix, unmix]
