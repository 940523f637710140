"""Run metrics: settling, overshoot, swing, tracking error, effort, tension."""

from __future__ import annotations

from typing import Any

import numpy as np

from usps import spec
from usps.sim.run import Result

BAND = 0.02  # settling band: 2 % of each axis's initial error


def settling_times(res: Result, band: float = BAND) -> list[float]:
    """Per axis: the last time |q_i - q_d,i| exceeded band * |initial error| (0 if it never did)."""
    e = res.position - res.qd
    out = []
    for i in range(3):
        tol = band * max(abs(e[0, i]), 1e-9)
        above = np.nonzero(np.abs(e[:, i]) > tol)[0]
        out.append(float(res.t[above[-1] + 1]) if len(above) and above[-1] + 1 < len(res.t) else
                   (float(res.t[-1]) if len(above) else 0.0))
    return out


def overshoot(res: Result) -> list[float]:
    """Per axis, % of the initial error by which q_i crossed past q_d,i (set points only)."""
    e = res.position - res.qd
    out = []
    for i in range(3):
        e0 = e[0, i]
        out.append(float(max(0.0, np.max(-np.sign(e0) * e[:, i])) / abs(e0) * 100) if abs(e0) > 1e-9 else 0.0)
    return out


def summary(res: Result) -> dict[str, Any]:
    t = res.t
    e = np.linalg.norm(res.position - res.qd, axis=1)
    ts = settling_times(res)
    t_settle = max(ts)
    after = t >= t_settle
    if not after.any():
        after = t >= t[-1]
    tail = t >= 0.9 * t[-1]
    m = {
        "status": res.status_name,
        "settling_time_s": ts,
        "overshoot_pct": overshoot(res),
        "mae_after_settling_m": float(e[after].mean()),
        "steady_error_m": float(e[tail].mean()),
        "F_rms_dev_N": float(np.sqrt(np.mean((res.log("F")[:, 0] - res.log("F")[-1, 0]) ** 2))),
        "tau_rms_Nm": float(np.sqrt(np.mean(np.sum(res.log("tau") ** 2, axis=1)))),
    }
    if res.config.gains.has_payload:
        g = res.x[:, spec.PAYLOAD["gamma"]]
        m["max_swing_deg"] = float(np.degrees(np.abs(g).max()))
        m["swing_rms_after_settling_deg"] = float(np.degrees(np.sqrt(np.mean(np.sum(g[after] ** 2, axis=1)))))
        m["final_swing_deg"] = float(np.degrees(np.abs(g[tail]).max()))
        m["min_tension_N"] = float(res.tension.min())
    return m


def experiment(res: Result, band: float = 0.05) -> dict[str, Any]:
    """The figures the paper gives for its experiment (Section V-B): settling time t_s (here: the last time
    |q - q_d| was above band * |q(0) - q_d|; the paper does not define its band), the MAE of |q - q_d| after
    t_s, and the MAE and maximum of |gamma| (deg) over the run."""
    e = np.linalg.norm(res.position - res.qd, axis=1)
    above = np.nonzero(e > band * e[0])[0]
    t_s = float(res.t[min(above[-1] + 1, len(res.t) - 1)]) if len(above) else 0.0
    g = np.degrees(np.linalg.norm(res.x[:, spec.PAYLOAD["gamma"]], axis=1))
    tail = res.t >= 0.9 * res.t[-1]
    return {"settling_time_s": t_s, "mae_after_settling_m": float(e[res.t >= t_s].mean()),
            "swing_mae_deg": float(g.mean()), "swing_max_deg": float(g.max()), "final_swing_deg": float(g[tail].max())}
