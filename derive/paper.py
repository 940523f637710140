"""What the paper prints, transcribed literally (typos included).

Nothing here is used by the code generators: these entries exist only to be
judged against the derivation in ``derive/check.py``.  Each entry keeps the
LaTeX as printed next to its literal SymPy reading.
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from derive.model import Theta, dg1, dg2, g, g1, g2, l, m_p, m_q
from derive.types import Sym

s1, c1, s2, c2 = sp.sin(g1), sp.cos(g1), sp.sin(g2), sp.cos(g2)
phi, theta, psi = Theta
phi_c, theta_c, psi_c = sp.symbols("phi_c theta_c psi_c", real=True)
# (2) prints c_{45} with "c_y", a symbol the paper never defines: read literally it is a new symbol
c_y = sp.Symbol("c_y", real=True)


def _entry(latex: str, expr: Sym, how: str = "printed") -> dict[str, Any]:
    return {"latex": latex, "expr": sp.sympify(expr), "how": how}


# (2): the entries of M as listed under the equation; m_ij = m_ji gives the lower triangle
_M_UPPER = {
    (1, 1): _entry(r"m_q + m_p", m_q + m_p),
    (2, 2): _entry(r"m_q + m_p", m_q + m_p),
    (3, 3): _entry(r"m_q + m_p", m_q + m_p),
    (1, 4): _entry(r"m_p l c_1 c_2", m_p * l * c1 * c2),
    (2, 5): _entry(r"m_p l c_2", m_p * l * c2),
    (1, 2): _entry(r"0", 0),
    (1, 3): _entry(r"0", 0),
    (2, 3): _entry(r"0", 0),
    (2, 4): _entry(r"0", 0),
    (4, 5): _entry(r"0", 0),
    (1, 5): _entry(r"-m_p l s_1 s_2", -m_p * l * s1 * s2),
    (3, 4): _entry(r"m_p l s_1 c_2", m_p * l * s1 * c2),
    (3, 5): _entry(r"m_p l c_1 s_2", m_p * l * c1 * s2),
    (4, 4): _entry(r"m_p l^2 c_2^2", m_p * l**2 * c2**2),
    (5, 5): _entry(r"m_p l^2", m_p * l**2),
}


def mass_matrix_entries() -> Any:
    """(2) every entry of M, 1-based, the lower triangle through m_ij = m_ji."""
    out = {}
    for i in range(1, 6):
        for j in range(1, 6):
            if (i, j) in _M_UPPER:
                out[(i, j)] = _M_UPPER[(i, j)]
            else:
                e = _M_UPPER[(j, i)]
                out[(i, j)] = _entry(e["latex"], e["expr"], how=f"printed as m_{j}{i} (m_ij = m_ji)")
    return out


def coriolis_matrix_entries() -> Any:
    """(2) every entry of C: [c_ij]_{5x3} = 0, then the ten entries of columns 4 and 5."""
    printed = {
        (1, 4): _entry(r"-m_p l (\dot\gamma_1 s_1 c_2 + \dot\gamma_2 c_1 s_2)", -m_p * l * (dg1 * s1 * c2 + dg2 * c1 * s2)),
        (2, 4): _entry(r"0", 0),
        (5, 5): _entry(r"0", 0),
        (1, 5): _entry(r"-m_p l (\dot\gamma_1 c_1 s_2 + \dot\gamma_2 s_1 c_2)", -m_p * l * (dg1 * c1 * s2 + dg2 * s1 * c2)),
        (2, 5): _entry(r"-m_p l \dot\gamma_2 s_2", -m_p * l * dg2 * s2),
        (3, 4): _entry(r"m_p l (\dot\gamma_1 c_1 c_2 - \dot\gamma_2 s_1 s_2)", m_p * l * (dg1 * c1 * c2 - dg2 * s1 * s2)),
        (3, 5): _entry(r"m_p l (\dot\gamma_2 c_1 c_2 - \dot\gamma_1 s_1 s_2)", m_p * l * (dg2 * c1 * c2 - dg1 * s1 * s2)),
        (4, 4): _entry(r"-m_p l^2 \dot\gamma_2 c_2 s_2", -m_p * l**2 * dg2 * c2 * s2),
        (4, 5): _entry(r"-m_p l^2 \dot\gamma_1 c_y s_2", -m_p * l**2 * dg1 * c_y * s2),
        (5, 4): _entry(r"m_p l^2 \dot\gamma_1 c_2 s_2", m_p * l**2 * dg1 * c2 * s2),
    }
    for i in range(1, 6):
        for j in range(1, 4):
            printed[(i, j)] = _entry(r"0", 0, how="printed as [c_ij]_{5x3} = 0")
    return printed


def gravity_vector_entries() -> Any:
    """(2) G = [0, 0, 0, m_p g l s_1 c_2, m_p g l c_1 s_2]^T."""
    return {
        1: _entry(r"0", 0),
        2: _entry(r"0", 0),
        3: _entry(r"0", 0),
        4: _entry(r"m_p g l s_1 c_2", m_p * g * l * s1 * c2),
        5: _entry(r"m_p g l c_1 s_2", m_p * g * l * c1 * s2),
    }


def euler_rate_matrix() -> Any:
    """(3) Π(Θ) as printed, with the relation Θ̇ = Π(Θ) ω."""
    sphi, cphi, sth, cth = sp.sin(phi), sp.cos(phi), sp.sin(theta), sp.cos(theta)
    return sp.Matrix([[1, 0, -sth], [0, cphi, cth * sphi], [0, -sphi, cth * cphi]])


EULER_RATE_LATEX = (
    r"\dot\Theta = \Pi(\Theta)\omega,\ \Pi = \begin{bmatrix} 1 & 0 & -s_\theta \\ 0 & c_\phi & c_\theta s_\phi"
    r" \\ 0 & -s_\phi & c_\theta c_\phi \end{bmatrix}"
)


def thrust_direction() -> Any:
    """(5) R_c e_z as printed."""
    sph, cph, sth, cth, sps, cps = (sp.sin(phi_c), sp.cos(phi_c), sp.sin(theta_c), sp.cos(theta_c), sp.sin(psi_c),
                                    sp.cos(psi_c))
    return sp.Matrix([cph * sth * cps + sph * sps, cph * sth * sps - sph * cps, cph * cth])


THRUST_DIRECTION_LATEX = (
    r"R_c e_z = [c_{\phi_c} s_{\theta_c} c_{\psi_c} + s_{\phi_c} s_{\psi_c},\ "
    r"c_{\phi_c} s_{\theta_c} s_{\psi_c} - s_{\phi_c} c_{\psi_c},\ c_{\phi_c} c_{\theta_c}]^T"
)

THRUST_MAGNITUDE_LATEX = r"F = \|F_c\|"


def attitude_extraction(Fc: Sym, F: Sym, psi_cmd: Sym) -> Any:
    """(7) φ_c = asin[(F_cx s_ψc − F_cy c_ψc)/F], θ_c = atan[(F_cx c_ψc + F_cy s_ψc)/F_cz]."""
    phi_cmd = sp.asin((Fc[0] * sp.sin(psi_cmd) - Fc[1] * sp.cos(psi_cmd)) / F)
    theta_cmd = sp.atan((Fc[0] * sp.cos(psi_cmd) + Fc[1] * sp.sin(psi_cmd)) / Fc[2])
    return phi_cmd, theta_cmd


ATTITUDE_EXTRACTION_LATEX = (
    r"\phi_c = \mathrm{asin}[(F_{cx}s_{\psi_c} - F_{cy}c_{\psi_c})/F],\ "
    r"\theta_c = \mathrm{atan}[(F_{cx}c_{\psi_c} + F_{cy}s_{\psi_c})/F_{cz}]"
)


def input_transformation(Pi: Sym, Thetadot: Sym, J: Sym, theta_c_ddot: Sym, tau_hat: Sym) -> Any:
    """(9) τ = (Π⁻¹Θ̇) × (JΠ⁻¹Θ̇) + JΠ⁻¹Θ̇ + JΠ⁻¹Θ̈_c + JΠ⁻¹τ̂, as printed."""
    Pinv = Pi.inv()
    w = Pinv * Thetadot
    return w.cross(J * w) + J * Pinv * Thetadot + J * Pinv * theta_c_ddot + J * Pinv * tau_hat


INPUT_TRANSFORMATION_LATEX = (
    r"\tau = (\Pi^{-1}\dot\Theta) \times (J\Pi^{-1}\dot\Theta) + J\Pi^{-1}\dot\Theta + J\Pi^{-1}\ddot\Theta_c"
    r" + J\Pi^{-1}\hat\tau"
)
