"""Polynomials of the single-precision functions in usps_math.c (the Cortex-M4F's hot path).

Each function is reduced to a short interval where it is f(r) = r + r z P(z) (odd functions, z = r²),
1 + z P(z) (cos) or P(f) (2^f), and P is fitted here by Chebyshev interpolation (mpmath.chebyfit, near
minimax), never typed. The degree is the smallest whose fitting error, weighted by how it reaches the
result, is below 2^-26 (a quarter of a float's unit in the last place) over the interval, so that rounding,
not the fit, sets the error; the bounds each function then meets are measured in tests/test_math.py.

  sin, cos   r = x − j π/2, |r| ≤ π/4           (Cody–Waite reduction by fma)
  asin       |x| ≤ 1/2 directly; above, asin x = π/2 − 2 asin √((1 − x)/2)
  atan       |t| ≤ tan(π/8) after atan x = π/2 − atan(1/x), π/4 + atan((x − 1)/(x + 1))
  tanh       |x| < 0.625 directly; above, 1 − 2/(e^{2x} + 1)
  2^f        |f| ≤ 1/2 (the power x^a = 2^(a log2 x) of sig^a (17), and e^{2x} of tanh)
  log2 m     = (2/ln 2) atanh(t), t = (m − 1)/(m + 1), m ∈ [1/√2, √2]
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mpmath as mp

TOLERANCE = mp.mpf(2) ** -26
TANH_SMALL = mp.mpf("0.625")


def _quotient(f: Callable[[Any], Any], leading: Any) -> Callable[[Any], Any]:
    """g(z) = (f(√z) − √z)/(z √z), with its limit at z = 0."""
    return lambda z: (f(mp.sqrt(z)) - mp.sqrt(z)) / (z * mp.sqrt(z)) if z > 0 else leading


def fit(g: Callable[[Any], Any], interval: list[Any], weight: Any) -> list[Any]:
    """Coefficients (highest order first) of the lowest-degree Chebyshev fit of g whose error times weight
    is below TOLERANCE on interval."""
    with mp.workdps(40):
        for n in range(1, 12):
            poly, err = mp.chebyfit(g, interval, n, error=True)
            if err * weight < TOLERANCE:
                return poly
    raise ValueError("no fit below the tolerance")


def polynomials() -> Any:
    """{name: coefficients}, highest order first (mpmath.polyval's order)."""
    with mp.workdps(40):
        quarter_pi_sq = (mp.pi / 4) ** 2
        tan_pi8_sq = mp.tan(mp.pi / 8) ** 2
        t_max = (mp.sqrt(2) - 1) / (mp.sqrt(2) + 1)
        return {
            # sin r = r + r z P(z): the fit's error reaches sin r / r ≥ 0.9 scaled by z
            "sin": fit(_quotient(mp.sin, mp.mpf(-1) / 6), [0, quarter_pi_sq], quarter_pi_sq / mp.mpf("0.9")),
            # cos r = 1 + z P(z), cos r ≥ 1/√2
            "cos": fit(lambda z: (mp.cos(mp.sqrt(z)) - 1) / z if z > 0 else mp.mpf(-1) / 2, [0, quarter_pi_sq],
                       quarter_pi_sq * mp.sqrt(2)),
            "asin": fit(_quotient(mp.asin, mp.mpf(1) / 6), [0, mp.mpf(1) / 4], mp.mpf(1) / 4),
            "atan": fit(_quotient(mp.atan, mp.mpf(-1) / 3), [0, tan_pi8_sq], tan_pi8_sq),
            "tanh": fit(_quotient(mp.tanh, mp.mpf(-1) / 3), [0, TANH_SMALL**2], TANH_SMALL**2),
            # 2^f ≥ 1/√2 on |f| ≤ 1/2
            "exp2": fit(lambda f: mp.power(2, f), [-mp.mpf(1) / 2, mp.mpf(1) / 2], mp.sqrt(2)),
            # log2 m = t P(t²); the absolute error t·err is what reaches a log2 x
            "log2": fit(lambda z: 2 * mp.atanh(mp.sqrt(z)) / (mp.log(2) * mp.sqrt(z)) if z > 0 else 2 / mp.log(2),
                        [0, t_max**2], t_max),
        }


def float_literal(value: float) -> str:
    """A C float literal that rounds to the nearest float of the exact value (9 significant digits)."""
    text = f"{float(value):.9g}"
    return (text if any(ch in text for ch in ".e") else text + ".0") + "f"


def split(value: float, parts: int) -> Any:
    """value as a sum of `parts` floats, each the float nearest to what the previous ones leave."""
    import numpy as np

    out, rest = [], mp.mpf(value)
    for _ in range(parts):
        f = np.float32(float(rest))
        out.append(float_literal(mp.mpf(float(f))))
        rest -= mp.mpf(float(f))
    return out


def context() -> dict[str, Any]:
    """What templates/usps_math.c.j2 renders: coefficients as float literals, constant term first (its horner)."""
    with mp.workdps(40):
        return {"poly": {name: [float_literal(c) for c in reversed(cs)] for name, cs in polynomials().items()},
                "pio2": split(mp.pi / 2, 3), "pio4": float_literal(mp.pi / 4), "two_over_pi": float_literal(2 / mp.pi),
                "log2e": split(1 / mp.log(2), 2), "sqrt2": float_literal(mp.sqrt(2)),
                "tan_pi8": float_literal(mp.tan(mp.pi / 8)), "tan_3pi8": float_literal(mp.tan(3 * mp.pi / 8)),
                "tanh_small": float_literal(TANH_SMALL)}
