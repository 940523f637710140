"""An independent reference for the hybrid tether: two point masses and an inextensible cable, written from Newton's
laws in Cartesian coordinates (not from the constrained Lagrangian of derive/tether.py, and calling nothing of
usps), integrated by SciPy's DOP853 with its event location.

- Taut: m_q q̈ = f_q + T n − m_q g e_z, m_p p̈ = f_p − T n − m_p g e_z with n = (p − q)/|p − q|, and the cable's
  length held to second order, (p − q)·(p̈ − q̈) + |ṗ − q̇|² = 0: seven linear equations in (q̈, p̈, T), solved as
  they stand by numpy.linalg.solve.
- Slack: T = 0.
- Events: the tension reaching zero (taut → slack) and |p − q| reaching l from below (slack → taut); at the
  latter the impulse J n that makes the radial relative velocity zero while keeping the momentum, solved again as
  a linear system (momentum of each body and the radial condition), with the kinetic energy before and after.

Only the UAV's drag (f_q = −c_q |q̇ − w| (q̇ − w)) and the payload's (the same at ṗ) act besides gravity: the
uncontrolled plant of a drop test.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

E_Z = np.array([0.0, 0.0, 1.0])


@dataclass
class Plant:
    m_q: float
    m_p: float
    l: float
    g: float
    c_q: float = 0.0
    c_p: float = 0.0
    wind: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def drag(self, v: np.ndarray, c: float) -> np.ndarray:
        rel = v - self.wind
        return -c * np.linalg.norm(rel) * rel

    def forces(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(UAV, payload) forces besides the cable: gravity and drag."""
        return (self.drag(y[6:9], self.c_q) - self.m_q * self.g * E_Z,
                self.drag(y[9:12], self.c_p) - self.m_p * self.g * E_Z)

    def taut_solution(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(q̈, p̈, T) of the taut cable from the 7 × 7 system."""
        q, p, v, vp = y[0:3], y[3:6], y[6:9], y[9:12]
        d = p - q
        n = d / np.linalg.norm(d)
        fq, fp = self.forces(y)
        A = np.zeros((7, 7))
        b = np.zeros(7)
        A[0:3, 0:3] = self.m_q * np.eye(3)
        A[0:3, 6] = -n
        b[0:3] = fq
        A[3:6, 3:6] = self.m_p * np.eye(3)
        A[3:6, 6] = n
        b[3:6] = fp
        A[6, 0:3] = -d
        A[6, 3:6] = d
        b[6] = -np.dot(vp - v, vp - v)
        s = np.linalg.solve(A, b)
        return s[0:3], s[3:6], float(s[6])

    def rate(self, taut: bool, y: np.ndarray) -> np.ndarray:
        if taut:
            qdd, pdd, _ = self.taut_solution(y)
        else:
            fq, fp = self.forces(y)
            qdd, pdd = fq / self.m_q, fp / self.m_p
        return np.concatenate([y[6:9], y[9:12], qdd, pdd])

    def kinetic(self, y: np.ndarray) -> float:
        return 0.5 * (self.m_q * np.dot(y[6:9], y[6:9]) + self.m_p * np.dot(y[9:12], y[9:12]))

    def snap(self, y: np.ndarray) -> np.ndarray:
        """The inelastic impulse at |p − q| = l: unknowns (q̇⁺, ṗ⁺, J) from m_q (q̇⁺ − q̇) = J n,
        m_p (ṗ⁺ − ṗ) = −J n, n·(ṗ⁺ − q̇⁺) = 0."""
        d = y[3:6] - y[0:3]
        n = d / np.linalg.norm(d)
        A = np.zeros((7, 7))
        b = np.zeros(7)
        A[0:3, 0:3] = self.m_q * np.eye(3)
        A[0:3, 6] = -n
        b[0:3] = self.m_q * y[6:9]
        A[3:6, 3:6] = self.m_p * np.eye(3)
        A[3:6, 6] = n
        b[3:6] = self.m_p * y[9:12]
        A[6, 0:3] = -n
        A[6, 3:6] = n
        s = np.linalg.solve(A, b)
        out = y.copy()
        out[6:9], out[9:12] = s[0:3], s[3:6]
        return out


def simulate(plant: Plant, y0: np.ndarray, taut: bool, t_end: float, t_eval: np.ndarray,
             max_events: int = 20) -> tuple[np.ndarray, list[dict]]:
    """States at t_eval (rows) and the events [{"t", "kind", "energy_lost"}] of the hybrid cable from y0 =
    (q, p, q̇, ṗ)."""
    t, y = 0.0, np.asarray(y0, float)
    events: list[dict] = []
    rows = np.full((len(t_eval), 12), np.nan)
    if taut and not plant.taut_solution(y)[2] > 0:
        taut = False
        events.append({"t": 0.0, "kind": "slack", "energy_lost": 0.0})
    while t < t_end and len(events) < max_events:
        if taut:
            def hit(_: float, s: np.ndarray) -> float:
                return plant.taut_solution(s)[2]
        else:
            def hit(_: float, s: np.ndarray) -> float:
                return np.linalg.norm(s[3:6] - s[0:3]) - plant.l
        hit.terminal, hit.direction = True, -1.0 if taut else 1.0  # type: ignore[attr-defined]
        inside = t_eval[(t_eval >= t) & (t_eval <= t_end)]
        sol = solve_ivp(lambda _, s, taut=taut: plant.rate(taut, s), (t, t_end), y, method="DOP853", rtol=1e-12,
                        atol=1e-12, events=hit, t_eval=inside, dense_output=True)
        for k, te in enumerate(sol.t):
            if not sol.t_events[0].size or te <= sol.t_events[0][0]:
                rows[np.searchsorted(t_eval, te)] = sol.y[:, k]
        if not sol.t_events[0].size:
            break
        t, y = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
        if taut:
            taut = False
            events.append({"t": t, "kind": "slack", "energy_lost": 0.0})
        else:
            before = plant.kinetic(y)
            y = plant.snap(y)
            events.append({"t": t, "kind": "taut", "energy_lost": before - plant.kinetic(y)})
            taut = plant.taut_solution(y)[2] > 0
            if not taut:
                events.append({"t": t, "kind": "slack", "energy_lost": 0.0})
        # leave the event's surface before looking for the next one
        t_next = min(t + 1e-9, t_end)
        y = solve_ivp(lambda _, s, taut=taut: plant.rate(taut, s), (t, t_next), y, method="DOP853", rtol=1e-12,
                      atol=1e-12).y[:, -1]
        t = t_next
    return rows, events
