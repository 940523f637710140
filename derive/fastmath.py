"""Coefficients of the single-precision power x^a = 2^(a log2 x) that sig^a of (17) uses (usps_math.c).

Derived here rather than typed: log2 m = (2 / ln 2) atanh(t) = Σ 2 t^(2k+1) / (ln 2 (2k+1)) with
t = (m − 1)/(m + 1), |t| ≤ (√2 − 1)/(√2 + 1) on m ∈ [1/√2, √2]; 2^f = Σ (f ln 2)^k / k! on |f| ≤ 1/2. The
truncation orders are the smallest that keep each series' first dropped term below 2^-26 (a quarter of a
float's unit in the last place) over its interval, so that rounding, not truncation, sets the error.
"""

import sympy as sp

TOLERANCE = sp.Rational(1, 2**26)


def log2_series():
    """The coefficients c_k of log2 m = t Σ c_k t^(2k), and the largest |t|."""
    t_max = (sp.sqrt(2) - 1) / (sp.sqrt(2) + 1)
    coefficients, k = [], 0
    while True:
        c = 2 / (sp.log(2) * (2 * k + 1))
        if c * t_max ** (2 * k + 1) < TOLERANCE and k > 0:
            return coefficients, t_max
        coefficients.append(c)
        k += 1


def exp2_series():
    """The coefficients of 2^f = Σ e_k p^k, p = f ln 2, |f| ≤ 1/2 (so |p| ≤ ln 2 / 2)."""
    p_max = sp.log(2) / 2
    coefficients, k = [], 0
    while True:
        c = 1 / sp.factorial(k)
        if c * p_max**k < TOLERANCE and k > 1:
            return coefficients
        coefficients.append(c)
        k += 1


def float_literal(value):
    """A C float literal that rounds to the nearest float of the exact value (9 significant digits)."""
    text = f"{float(sp.N(value, 30)):.9g}"
    return (text if any(ch in text for ch in ".e") else text + ".0") + "f"


def context():
    """What templates/usps_math.c.j2 renders: Horner coefficients, highest order first."""
    log2_c, _ = log2_series()
    return {"log2_coefficients": [float_literal(c) for c in log2_c],
            "exp2_coefficients": [float_literal(c) for c in exp2_series()],
            "ln2": float_literal(sp.log(2)), "sqrt2": float_literal(sp.sqrt(2))}
