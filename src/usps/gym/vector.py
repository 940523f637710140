"""N environments in one batch: the vector entry point of both ids (``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``). One step is one C call (the GIL released): usps_env_step, or with
threads usps_env_pool_step, whose threads live as long as the env and take chunks of the runs as they come.
Gymnasium's next-step autoreset: the step after an episode ends resets that environment (its action ignored, reward
0, neither terminated nor truncated)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from usps.gym import runs
from usps.gym.env import TASK_IDS, action_into, spaces_of
from usps.validate import UspsError, short


class PayloadVectorEnv(VectorEnv):
    """num_envs runs of one configuration (the options of PayloadEnv, and threads: how many threads step them;
    default one per 64 environments up to the cores)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, task: str = "hover", max_episode_steps: int | None = None,
                 **options: Any) -> None:
        runs.check_options({"task": task, **options}, TASK_IDS.get(task, "usps.gym"))
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise UspsError("num_envs", f"must be a whole number >= 1, got {short(num_envs)}")
        if max_episode_steps is not None:
            raise UspsError("max_episode_steps", "is the scenario's duration here: set duration= instead")
        self._runs = runs.Runs(num_envs, task=task, **options)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = spaces_of(self._runs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._autoreset = np.zeros(num_envs, bool)
        # info["status"] while every env flies: one read-only array (a fill of 1 024 names: a tenth of a step's Python)
        self._flying = runs.status_names(np.zeros(num_envs, np.intc))
        self._flying.flags.writeable = False
        self._started = False
        self._rng: np.random.Generator = seeding.np_random()[0]

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        if options:
            raise UspsError("options", f"reset takes none (configure the envs at make), got {short(options)}")
        if isinstance(seed, list):
            raise UspsError("seed", "is one integer for the batch (each env draws from its stream)")
        if seed is not None:
            self._rng = seeding.np_random(seed)[0]
        for j in range(self.num_envs):
            self._runs.reset(j, self._rng)
        self._autoreset[:] = False
        self._started = True
        return self._runs.obs.copy(), self._info()

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if not self._started:
            raise UspsError("step", "comes after reset()")
        r = self._runs
        action_into(r.action, actions)
        again = np.flatnonzero(self._autoreset) if self._autoreset.any() else None
        for j in again if again is not None else ():
            r.reset(int(j), self._rng)
        r.step(skip=again)
        terminated = r.status != 0
        truncated = r.truncated != 0
        np.logical_or(terminated, truncated, out=self._autoreset)
        return r.obs.copy(), r.rewards.astype(np.float64), terminated, truncated, self._info()

    def _info(self) -> dict:
        r = self._runs
        return {"t": r.t.astype(float), "status": runs.status_names(r.status) if r.status.any() else self._flying}

    def close_extras(self, **kwargs: Any) -> None:
        self._runs.close()

