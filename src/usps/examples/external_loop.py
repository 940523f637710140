"""Drive the generated controller from your own fixed-step loop: `python -m usps.examples.external_loop`.

The plant here is a hand-written RK4 on the generated slung-payload plant; any simulator works the same way:
give `Controller.step` the measured state, apply F and tau. The controller runs at 100 Hz with its command
held between ticks, as flight firmware does, while the plant is integrated at 1 kHz.
"""

import numpy as np

import usps
from usps import spec
from usps.core import bindings
from usps.settings.trajectory import Waypoints

ROUTE = Waypoints([[-0.5, 0.0, 1.5], [0.5, 0.5, 2.0], [1.5, 0.0, 2.0]], times=[0.0, 8.0, 16.0])


def fly(duration: float = 30.0, control_hz: float = 100.0,
        plant_hz: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """The final plant state and the tracking error |q - q_d| at every control tick."""
    ctrl = usps.Controller("fig2a", "nested-sat", trajectory=ROUTE)
    L = bindings.lib()
    p, J, no_disturbance = ctrl.config.params.vector, ctrl.config.params.J, [0.0, 0.0, 0.0]

    def plant(x: np.ndarray, F: float, tau: np.ndarray) -> np.ndarray:
        return L.call("usps_plant_payload", x, [F], tau, no_disturbance, p, J)

    x = np.zeros(spec.N_PAYLOAD_STATE)
    x[[spec.PAYLOAD_STATE.index(n) for n in ("qx", "qz")]] = [-0.5, 1.5]
    dt, every = 1.0 / plant_hz, int(round(plant_hz / control_hz))
    errors = []
    for step in range(int(round(duration * plant_hz))):
        t = step * dt
        if step % every == 0:  # a control tick: measure, compute, then hold F and tau until the next
            F, tau = ctrl.step(t, x)
            errors.append(np.linalg.norm(x[:3] - ctrl.reference(t)[0]))
        k1 = plant(x, F, tau)
        k2 = plant(x + dt / 2 * k1, F, tau)
        k3 = plant(x + dt / 2 * k2, F, tau)
        k4 = plant(x + dt * k3, F, tau)
        x = x + dt / 6 * (k1 + 2 * (k2 + k3) + k4)
    return x, np.array(errors)


if __name__ == "__main__":
    x, errors = fly()
    print(f"final position {np.round(x[:3], 3)} m (last waypoint {ROUTE.points[-1]}), "
          f"tracking error: max {errors.max():.3f} m, mean over the last 5 s {errors[-500:].mean():.4f} m")
