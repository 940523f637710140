"""A random and a residual policy on PayloadHover: `python -m usps.examples.gym_policies` (needs usps[gym]).

Fig. 4's flight-like hover (100 Hz, a frame of delay, noise, drag, rotors), the payload's mass drawn in [0.1, 0.3]
kg each episode. A random wrench flips the vehicle within a second; the residual policy (the paper's (18) plus a
small learned-looking correction: here a damping of the swing rate, no training) holds the target for the whole
episode. The return is the documented reward summed (docs/gym.md).
"""

from __future__ import annotations

import gymnasium
import numpy as np

import usps.gym  # noqa: F401  registers the ids

DURATION = 10.0


def episode(policy: str, seed: int = 0) -> tuple[float, int, str]:
    """(return, steps, final status) of one episode of a policy: "random" or "residual"."""
    mode = "wrench" if policy == "random" else "residual"
    env = gymnasium.make("usps/PayloadHover-v0", scenario="fig4", action_mode=mode, duration=DURATION,
                         vary={"params.m_p": "uniform:0.1:0.3"})
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        if policy == "random":
            action = env.action_space.sample()
        else:  # a residual: a torque against the swing rate (obs[8:10] = the measured dgamma1, dgamma2)
            action = np.array([0.0, 0.05 * obs[9], -0.05 * obs[8], 0.0], np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        total, steps = total + float(reward), steps + 1
        if terminated or truncated:
            env.close()
            return total, steps, info["status"]


if __name__ == "__main__":
    for policy in ("random", "residual"):
        total, steps, status = episode(policy)
        print(f"{policy:8s} policy: return {total:8.1f} over {steps} steps ({steps / 100:.2f} s), ends {status}")
