"""Fly your own trajectory: `python -m usps.examples.own_trajectory`.

Waypoints (minimum-crackle, C⁴ so that the cascade's exact command derivatives exist) through three
points, flown by (18) with the slung payload. The paper's payload controllers are set-point regulators (they
damp q̇, not q̇ − q̇_d), so they trail a moving reference (here by up to 0.86 m) and then arrive at the last
waypoint (within 0.1 mm).
"""

import numpy as np

from usps import sim
from usps.settings.trajectory import Waypoints

ROUTE = Waypoints([[-0.5, 0.0, 1.5], [0.5, 1.0, 2.0], [1.5, 0.5, 2.5]], speed=0.25)


def fly() -> tuple[sim.Result, float, float]:
    """The run, and its largest and final tracking error (m)."""
    r = sim.simulate("fig2a", "pd", trajectory=ROUTE, duration=float(ROUTE.knots[-1]) + 30.0)
    e = np.linalg.norm(r.position - r.qd, axis=1)
    return r, float(e.max()), float(e[-1])


if __name__ == "__main__":
    r, worst, final = fly()
    print(f"{r.status_name}: largest tracking error {worst:.3f} m, final {final * 1e3:.2f} mm at "
          f"{np.round(r.position[-1], 3)} m")
