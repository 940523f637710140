"""The flight-like loop and the estimators: `python -m usps.examples.flight_like`.

Fig. 2(a) with (18) at 200 Hz, one period of delay, noisy measurements and a controller that believes the
payload weighs 0.3 kg (it weighs 0.2): without the disturbance observer the UAV settles Δm·g/k_c1 high;
with it, on target.
"""

import dataclasses

import numpy as np

from usps import sim
from usps.settings import scenarios
from usps.settings.flight import Estimator, Loop, Noise


def final_errors(duration: float = 40.0) -> tuple[float, ...]:
    """(final |q - q_d| without, with the observer) in m."""
    sc = scenarios.load("fig2a")
    cfg = sc.config("pd")
    flight = dataclasses.replace(cfg, loop=Loop(200.0, 1), noise=Noise(seed=1, position=0.002, velocity=0.005),
                                 controller_model=dataclasses.replace(cfg.params, m_p=0.3))
    out = []
    for estimator in (None, Estimator("observer", 5.0, True)):
        r = sim.simulate(dataclasses.replace(flight, estimator=estimator), x0=sc.initial_state(cfg),
                         duration=duration, dt=sc.dt)
        out.append(float(np.linalg.norm(r.position[-1] - r.qd[-1])))
    return tuple(out)


if __name__ == "__main__":
    without, with_observer = final_errors()
    print(f"final error without the observer {without:.3f} m (0.1 kg * 9.81 / 2 = 0.49 m), "
          f"with it {with_observer * 1e3:.1f} mm")
