"""Fly your own trajectory: `python -m usps.examples.own_trajectory`.

Waypoints (minimum-crackle, C⁴ so that the cascade's exact command derivatives exist) through three
points, flown by the nested-saturation controller (20) with the slung payload.
"""

import numpy as np

from usps import sim
from usps.trajectory import Waypoints

ROUTE = Waypoints([[-0.5, 0.0, 1.5], [0.5, 1.0, 2.0], [1.5, 0.5, 2.5]], speed=0.4)


def fly():
    """The run, and its largest and final tracking error (m)."""
    r = sim.simulate("fig2a", "nested-sat", trajectory=ROUTE, duration=float(ROUTE.knots[-1]) + 15.0)
    e = np.linalg.norm(r.position - r.qd, axis=1)
    return r, float(e.max()), float(e[-1])


if __name__ == "__main__":
    r, worst, final = fly()
    print(f"{r.status_name}: largest tracking error {worst:.3f} m, final {final * 1e3:.2f} mm at "
          f"{np.round(r.position[-1], 3)} m")
