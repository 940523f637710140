"""Gymnasium environments on the generated simulator: ``usps/PayloadHover-v0`` and ``usps/PayloadTrack-v0``.

Importing this module registers both ids (``pip install usps[gym]``)::

    import gymnasium
    import usps.gym  # noqa: F401  (or: gymnasium.make("usps.gym:usps/PayloadHover-v0"))

    env = gymnasium.make("usps/PayloadHover-v0", scenario="fig4")
    envs = gymnasium.make_vec("usps/PayloadTrack-v0", num_envs=1024, vectorization_mode="vector_entry_point")

Every env step is one control tick of the flight-like loop (the scenario's [loop] rate, else ``frame_rate_hz``):
the action is the command of that tick, the plant integrates the generated dynamics in C until the next tick.
The vector entry point steps all environments in one batched C call (usps_env_step, on C threads that live as
long as the env; the GIL is released). docs/gym.md documents observations, actions, rewards and the benchmark.
"""

from __future__ import annotations

try:
    import gymnasium
except ModuleNotFoundError as e:  # the extra is missing: say how to get it
    raise ModuleNotFoundError("usps.gym needs Gymnasium >= 1.0: pip install 'usps[gym]'") from e

from usps.gym.env import PayloadEnv
from usps.gym.vector import PayloadVectorEnv

__all__ = ["IDS", "PayloadEnv", "PayloadVectorEnv", "register_envs"]

# the registered ids and the task each one runs
IDS = {"usps/PayloadHover-v0": "hover", "usps/PayloadTrack-v0": "track"}


def register_envs() -> None:
    """Register the ids with Gymnasium (idempotent); also the `gymnasium.envs` entry point of the package."""
    for env_id, task in IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="usps.gym.env:PayloadEnv",
                               vector_entry_point="usps.gym.vector:PayloadVectorEnv", kwargs={"task": task})


register_envs()
