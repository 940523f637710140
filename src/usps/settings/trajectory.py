"""References: waypoints as smooth piecewise polynomials, and the sinusoid family, with q_d and 4 derivatives.

The controller differentiates F_c twice along the flow, so it needs q_d up to its 4th derivative: a waypoint
reference must be C⁴. ``Waypoints`` solves, per axis, the minimum-crackle problem

    minimise Σ_i ∫ (q⁽⁵⁾)² dt   over degree-9 polynomials on each segment,
    subject to q(t_i) = p_i, q⁽ᵏ⁾ continuous at the interior knots (k = 1…4), q⁽ᵏ⁾ = 0 (k = 1…4) at both ends,

an equality-constrained QP solved in closed form (its KKT system, by LU with partial pivoting). Left alone the
optimum (C⁸ inside) overshoots: the route of docs/references.md left its waypoints' box by 0.79 of the box's side,
and uneven segments by 56 times. So each axis stops where its waypoints turn back (``turning_points``), softest
first (``bounded_spline``): its velocity zero at those waypoints (higher derivatives still continuous); else its
velocity zero at every waypoint; else derivatives 1…4 zero where it turns; else at every waypoint, where each
segment is the monotone rest-to-rest polynomial and the excursion is zero. The first that keeps the axis within the
box extended by BOX_MARGIN of the box's largest side is kept, so every route's reference stays there. The price, in
peak |jerk| and |snap| against the unconstrained optimum: 1.9× and 2.9× on that route; a median 1.9× and 2.9× on
random routes (2-5 points in a 10 m cube, 0.5-5 s segments; 90th percentile 4.5× and 17×).
ψ_c, when yaw waypoints are given, is the minimum-jerk C² spline of degree 5 the same way (unbounded).
Each segment is written in its normalised time τ = (t − t_i)/T_i ∈ [0, 1], which keeps the system well
conditioned for any segment length. Before the first and after the last waypoint the reference rests there.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from usps import spec
from usps.validate import UspsError, finite, short

DEGREE = spec.WAYPOINT_DEGREE  # position: minimum crackle, C⁴ continuity imposed (C⁸ at the optimum)
YAW_DEGREE = spec.YAW_DEGREE  # ψ_c: minimum jerk, C² imposed
CONTINUITY = (DEGREE - 1) // 2  # q_d's derivatives 1…4 continuous: the controller needs q_d up to its 4th


def _derivative_row(degree: int, order: int, tau: float) -> np.ndarray:
    """d^order/dτ^order of (1, τ, …, τ^degree) at τ."""
    row = np.zeros(degree + 1)
    for k in range(order, degree + 1):
        row[k] = math.perm(k, order) * tau ** (k - order)
    return row


def _cost(degree: int, order: int) -> np.ndarray:
    """∫₀¹ (d^order q/dτ^order)² dτ as a quadratic form in the coefficients."""
    H = np.zeros((degree + 1, degree + 1))
    for k in range(order, degree + 1):
        for m in range(order, degree + 1):
            H[k, m] = math.perm(k, order) * math.perm(m, order) / (k + m - 2 * order + 1)
    return H


def quadratic_program(values: np.ndarray, durations: np.ndarray, degree: int, continuity: int,
                      stops: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The QP of min_derivative_spline as (H, A, b): minimise cᵀ H c subject to A c = b, c the coefficients
    of every segment in normalised time. At the knot between segments i and i + 1, derivatives 1…stops[i] are zero
    on both sides instead of equal. H and the rows of A are scaled to unit size (the minimiser is the same), which
    keeps the KKT system better conditioned when segments differ in length (the solve's miss is still checked)."""
    n, size = len(durations), degree + 1
    order = (degree + 1) // 2
    H = np.zeros((n * size, n * size))
    rows: list[np.ndarray] = []
    rhs: list[float] = []

    def constraint(entries: list[tuple[int, np.ndarray]], value: float) -> None:
        row = np.zeros(n * size)
        for seg, vec in entries:
            row[seg * size:(seg + 1) * size] += vec
        scale = np.abs(row).max()
        rows.append(row / scale)
        rhs.append(value / scale)

    for i, T in enumerate(durations):
        # ∫ (d^order q/dt^order)² dt = T^(1 - 2 order) ∫ (d^order q/dτ^order)² dτ
        H[i * size:(i + 1) * size, i * size:(i + 1) * size] = _cost(degree, order) / T ** (2 * order - 1)
        constraint([(i, _derivative_row(degree, 0, 0.0))], values[i])
        constraint([(i, _derivative_row(degree, 0, 1.0))], values[i + 1])
    for k in range(1, continuity + 1):
        constraint([(0, _derivative_row(degree, k, 0.0))], 0.0)  # at rest at the start ...
        constraint([(n - 1, _derivative_row(degree, k, 1.0))], 0.0)  # ... and at the end
        for i in range(n - 1):
            if stops is not None and stops[i] >= k:  # at rest at this knot on both sides, to the order stops says
                constraint([(i, _derivative_row(degree, k, 1.0))], 0.0)
                constraint([(i + 1, _derivative_row(degree, k, 0.0))], 0.0)
            else:  # d^k/dt^k equal across the knot: in normalised time, scaled by T^-k
                constraint([(i, _derivative_row(degree, k, 1.0) / durations[i] ** k),
                            (i + 1, -_derivative_row(degree, k, 0.0) / durations[i + 1] ** k)], 0.0)
    return H / np.abs(H).max(), np.array(rows), np.array(rhs)


# the constraints (waypoints passed, derivatives continuous) must hold to this, relative (_constraint_miss): a solve
# that cannot meet it is refused, never flown
RESIDUAL_TOL = 1e-9
# each segment's duration (s): the cost's T^-(2 order - 1) stays far inside a double's range
MIN_SEGMENT, MAX_SEGMENT = 1e-3, 1e6
# how far the reference may leave the waypoints' bounding box, in the box's largest side (at least MIN_SIDE m): an
# axis whose turning-point stops leave more stops at every waypoint (then 0)
BOX_MARGIN, MIN_SIDE = 0.1, 0.1


def turning_points(values: np.ndarray) -> np.ndarray:
    """For each interior waypoint: does the route turn back (or pause) there along this axis? There the reference
    must stop, or it overshoots the waypoint."""
    v = np.asarray(values, dtype=float)
    return (v[1:-1] - v[:-2]) * (v[2:] - v[1:-1]) <= 0.0


def axis_excursion(c: np.ndarray, low: float, high: float) -> float:
    """How far one axis's polynomials (segments × coefficients, normalised time) leave [low, high]: from the real
    roots of q' on each segment (each polynomial's extrema), not from samples."""
    worst = 0.0
    for seg in c:
        roots = np.polynomial.polynomial.polyroots(seg[1:] * np.arange(1, len(seg)))
        taus = [0.0, 1.0, *(r.real for r in roots if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0)]
        q = np.polynomial.polynomial.polyval(np.array(taus), seg)
        worst = max(worst, float(q.max() - high), float(low - q.min()))
    return worst


def bounded_spline(values: np.ndarray, durations: np.ndarray, side: float) -> np.ndarray:
    """One axis of a waypoint reference: minimum crackle with stops at the turning points, or at every waypoint when
    that still leaves the box [min, max] of ``values`` by more than BOX_MARGIN * side."""
    turns = turning_points(values) * 1
    # the order of the derivatives stopped at each interior knot, softest first: velocity where the axis turns, then
    # velocity at every knot, then derivatives 1-4 where it turns
    softest_first = (turns, np.ones_like(turns), CONTINUITY * turns)
    for stops in softest_first:
        try:
            c = min_derivative_spline(values, durations, DEGREE, CONTINUITY, stops)
        except UspsError:  # too uneven for this one to be accurate: a stiffer one is better conditioned
            continue
        if axis_excursion(c, float(values.min()), float(values.max())) <= BOX_MARGIN * side:
            return c
    return min_derivative_spline(values, durations, DEGREE, CONTINUITY, np.full(len(values) - 2, CONTINUITY))


def min_derivative_spline(values: np.ndarray, durations: np.ndarray, degree: int, continuity: int,
                          stops: np.ndarray | None = None) -> np.ndarray:
    """Coefficients (n_segments × (degree + 1)) in normalised time of the spline through ``values`` that
    minimises ∫ (q^((degree+1)/2))² dt with derivatives 1…continuity continuous inside (1…stops[i] zero at interior
    knot i + 1) and zero at both ends:
    the KKT system of the equality-constrained QP, by LU with partial pivoting (on segments of very different
    lengths it meets the constraints where the symmetric indefinite LDLᵀ does not: ratio 1000, 4e-15 m against
    5e-3 m). A solution that misses its constraints by more than RESIDUAL_TOL is refused (UspsError "times")."""
    from scipy.linalg import solve

    H, A, b = quadratic_program(values, durations, degree, continuity, stops)
    m = len(A)
    # in the variables c' = c / T^(order - 1/2) of each segment, every segment's cost block is of unit size whatever
    # its length (the same minimiser, a far better conditioned system)
    order = (degree + 1) // 2
    D = np.repeat(durations ** (order - 0.5), degree + 1)
    D /= D.max()
    Hs, As = H * D[:, None] * D[None, :], A * D[None, :]
    rows = np.abs(As).max(axis=1)
    kkt = np.block([[Hs / np.abs(Hs).max(), (As / rows[:, None]).T], [As / rows[:, None], np.zeros((m, m))]])
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an ill-conditioned system is judged by what it misses, below
        sol = solve(kkt, np.concatenate([np.zeros(len(H)), b / rows]), check_finite=False)
        c = (sol[:len(H)] * D).reshape(len(durations), degree + 1)
        miss = _constraint_miss(c, values, durations, continuity)
    if not miss <= RESIDUAL_TOL:
        raise UspsError("times", f"give segments of {durations.min():.3g} s to {durations.max():.3g} s: too uneven "
                                 f"for an accurate spline (it would miss its waypoints or its continuity by "
                                 f"{miss:.2g} of their size); make neighbouring segments closer in length")
    return c


def _constraint_miss(c: np.ndarray, values: np.ndarray, durations: np.ndarray, continuity: int) -> float:
    """The largest miss of a spline's constraints, relative: the waypoints (to the route's size, at least 1 m) and
    each derivative's continuity at the interior knots (to that derivative's size there, at least size / T^k); and
    the rounding bound of evaluating it in double precision, (degree + 1) eps sum_k |c_k|, for C evaluates these
    coefficients too (on very uneven segments they grow to 1e9 and the evaluation, not the solve, misses)."""
    degree = c.shape[1] - 1
    scale = max(1.0, float(np.abs(values).max()))
    ends = [c[i] @ _derivative_row(degree, 0, tau) - values[i + int(tau)] for i in range(len(c)) for tau in (0.0, 1.0)]
    rounding = (degree + 1) * np.finfo(float).eps * float(np.abs(c).sum(axis=1).max())
    miss = max(float(np.abs(ends).max()), rounding) / scale
    for i in range(len(c) - 1):
        for k in range(1, continuity + 1):
            left = c[i] @ _derivative_row(degree, k, 1.0) / durations[i] ** k
            right = c[i + 1] @ _derivative_row(degree, k, 0.0) / durations[i + 1] ** k
            size = max(abs(left), abs(right), scale / durations[i] ** k, scale / durations[i + 1] ** k)
            miss = max(miss, abs(left - right) / size)
    return miss if np.isfinite(miss) else math.inf


def _reals(name: str, value: object, what: str) -> np.ndarray:
    """value as a float array when every entry is a real number: strings and booleans are refused, not converted."""
    try:
        if isinstance(value, np.ndarray):
            if value.dtype.kind not in "iuf":
                raise TypeError
        elif not all(isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))
                     for v in np.asarray(value, dtype=object).ravel()):
            raise TypeError
        return np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise UspsError(name, f"must be {what}, got {short(value)}") from None


def _points(points: object) -> np.ndarray:
    p = _reals("waypoints", points, "a list of [x, y, z] points (numbers, m)")
    if p.ndim != 2 or p.shape[1] != 3:
        raise UspsError("waypoints", f"must be a list of [x, y, z] points, got shape {p.shape}")
    if len(p) < 2:
        raise UspsError("waypoints", "needs at least two points")
    if len(p) - 1 > spec.MAX_SEGMENTS:
        raise UspsError("waypoints", f"at most {spec.MAX_SEGMENTS + 1} points (the C table's size)")
    if not np.all(np.isfinite(p)):
        raise UspsError("waypoints", "must be finite")
    return p


@dataclass(frozen=True)
class Waypoints:
    """A rest-to-rest C⁴ reference through ``points`` (m), reached at ``times`` (s, increasing), or with
    segment times allocated from a cruise ``speed`` (m/s: each segment takes its length / speed, at least
    0.5 s); optional ``yaw`` (rad) per waypoint for ψ_c."""

    points: Any
    times: Any = None
    speed: Any = None
    yaw: Any = None
    knots: np.ndarray = field(init=False)
    coefficients: np.ndarray = field(init=False, repr=False, compare=False)  # (segments, 3 axes, DEGREE + 1)
    yaw_coefficients: np.ndarray = field(init=False, repr=False, compare=False)  # (segments, YAW_DEGREE + 1)

    def __post_init__(self) -> None:
        p = _points(self.points)
        if (self.times is None) == (self.speed is None):
            raise UspsError("times", "or speed: give exactly one of them")
        if self.times is not None:
            t = _reals("times", self.times, "numbers (s)")
            if t.shape != (len(p),):
                raise UspsError("times", f"must have one entry per waypoint ({len(p)}), got {t.size}")
            if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
                raise UspsError("times", "must be finite and strictly increasing")
        else:
            given: Any = self.speed if isinstance(self.speed, numbers.Real) and not isinstance(self.speed, bool) else -1
            if not 0 < given < math.inf:
                raise UspsError("speed", f"must be a number > 0 (m/s), got {short(self.speed)}")
            speed = finite("speed", given)
            lengths = np.linalg.norm(np.diff(p, axis=0), axis=1)
            t = np.concatenate([[0.0], np.cumsum(np.maximum(lengths / speed, 0.5))])
        durations = np.diff(t)
        if not (durations.min() >= MIN_SEGMENT and durations.max() <= MAX_SEGMENT):
            raise UspsError("times" if self.times is not None else "speed",
                            f"give segments of {durations.min():.3g} s to {durations.max():.3g} s: each must last "
                            f"{MIN_SEGMENT:g} s to {MAX_SEGMENT:g} s")
        side = max(float(np.ptp(p, axis=0).max()), MIN_SIDE)
        coefficients = np.stack([bounded_spline(p[:, axis], durations, side) for axis in range(3)], axis=1)
        if self.yaw is None:
            yaw = np.zeros(len(p))
        else:
            yaw = _reals("yaw", self.yaw, "numbers (rad)")
            if yaw.shape != (len(p),) or not np.all(np.isfinite(yaw)):
                raise UspsError("yaw", f"must be {len(p)} finite angles (rad), one per waypoint")
        object.__setattr__(self, "points", tuple(tuple(float(v) for v in row) for row in p))
        if self.times is not None:
            object.__setattr__(self, "times", tuple(float(v) for v in t))
        if self.yaw is not None:
            object.__setattr__(self, "yaw", tuple(float(v) for v in yaw))
        object.__setattr__(self, "knots", tuple(float(v) for v in t))
        object.__setattr__(self, "coefficients", coefficients)
        object.__setattr__(self, "yaw_coefficients", min_derivative_spline(yaw, durations, YAW_DEGREE, 2))

    @property
    def excursion(self) -> float:
        """How far (m) q_d leaves the waypoints' bounding box, per axis at its worst: from the real roots of q_d' on
        each segment (the extrema of each polynomial), not from samples."""
        low, high = np.min(self.points, axis=0), np.max(self.points, axis=0)
        return max(axis_excursion(self.coefficients[:, axis], low[axis], high[axis]) for axis in range(3))

    @property
    def duration(self) -> float:
        return self.knots[-1] - self.knots[0]

    def eval(self, t: float) -> np.ndarray:
        """q_d and its 1st…4th derivatives at t, shape (5, 3) (NumPy, from the coefficient table)."""
        return evaluate(self.knots, self.coefficients, finite("t", t), 5)

    def yaw_at(self, t: float) -> np.ndarray:
        """ψ_c, ψ̇_c, ψ̈_c at t."""
        return evaluate(self.knots, self.yaw_coefficients[:, None, :], finite("t", t), 3)[:, 0]


def evaluate(knots: np.ndarray, coefficients: np.ndarray, t: float, n_derivatives: int) -> np.ndarray:
    """Rows 0…n_derivatives−1 of the derivatives at t of a normalised-time piecewise polynomial; constant
    (derivatives 0) before the first and after the last knot."""
    knots = np.asarray(knots)
    n = len(knots) - 1
    t = float(t)
    clamped = min(max(t, knots[0]), knots[-1])
    i = min(max(int(np.searchsorted(knots, clamped, side="right")) - 1, 0), n - 1)
    T = knots[i + 1] - knots[i]
    tau = (clamped - knots[i]) / T
    degree = coefficients.shape[-1] - 1
    out = np.zeros((n_derivatives, coefficients.shape[1]))
    for k in range(n_derivatives):
        if k > 0 and not knots[0] < t < knots[-1]:
            break  # at rest outside the waypoints
        out[k] = coefficients[i] @ _derivative_row(degree, k, tau) / T ** k
    return out
