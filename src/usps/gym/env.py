"""One environment: ``usps/PayloadHover-v0`` or ``usps/PayloadTrack-v0`` (the task), on one run of usps.gym.runs."""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from usps.gym import runs
from usps.validate import UspsError, short

TASK_IDS = {"hover": "usps/PayloadHover-v0", "track": "usps/PayloadTrack-v0"}


def action_into(out: np.ndarray, action: Any) -> None:
    """An action of out's shape, finite, into out (the batch's own buffer: one conversion); a clear error otherwise
    (values beyond [-1, 1] are clipped in C)."""
    try:
        a = np.asarray(action)
        shaped = a.shape == out.shape
        if shaped:
            np.copyto(out, a, casting="same_kind")  # numbers only: no strings, objects or complex parts dropped
    except (TypeError, ValueError):
        shaped = False
    if not shaped:
        raise UspsError("action", f"must be an array of shape {out.shape}, got {short(action)}")
    # one env's four numbers: a Python loop costs a third of a ufunc and its reduction; a batch's: the ufunc
    finite = all(map(math.isfinite, out.tolist())) if out.size <= 4 else bool(np.isfinite(out).all())
    if not finite:
        raise UspsError("action", "must be finite (NaN or inf given)")


def spaces_of(batch: runs.Runs) -> tuple[spaces.Box, spaces.Box]:
    n_obs = batch.n_plant + 6
    return (spaces.Box(-np.inf, np.inf, (n_obs,), np.float32), spaces.Box(-1.0, 1.0, (4,), np.float32))


class PayloadEnv(gymnasium.Env):
    """A quadrotor with a slung payload (or the payload-free UAV of a UAV scenario) flying a scenario's flight-like
    loop. Options: task ("hover" | "track"), scenario (a built-in name, a TOML path or a Scenario; default fig2a),
    action_mode ("wrench" | "rotors" | "residual"), vary ({NAME: SPEC} drawn at each reset, the sweep's grammar),
    frame_rate_hz (the tick when the scenario has no [loop] rate; default 100), duration (s; default the
    scenario's), precision ("double" | "single"), reward_weights ({alive, tracking, swing, effort}). docs/gym.md
    documents observation, action and reward term by term."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "hover", **options: Any) -> None:
        runs.check_options({"task": task, **options}, TASK_IDS.get(task, "usps.gym"))
        if "threads" in options:
            raise UspsError("threads", "steps the vector env's batch; one env runs on the caller's thread")
        self._runs = runs.Runs(1, task=task, threads=1, **options)
        self.observation_space, self.action_space = spaces_of(self._runs)
        self._ended = True

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if options:
            raise UspsError("options", f"reset takes none (configure the env at make), got {short(options)}")
        self._runs.reset(0, self.np_random)
        self._ended = False
        return self._runs.obs[0].copy(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._ended:
            raise UspsError("step", "comes after reset() (and after an episode ends, reset() again)")
        r = self._runs
        action_into(r.action[0], action)
        r.env_step(*r.args)
        status, t = r.status.item(0), r.t.item(0)
        terminated, truncated = status != 0, r.truncated.item(0) != 0
        self._ended = terminated or truncated
        return r.obs[0].copy(), r.rewards.item(0), terminated, truncated, {"t": t, "status": runs.STATUS_NAMES[status]}

    def _info(self) -> dict:
        r = self._runs
        return {"t": float(r.t[0]), "status": runs.STATUS_NAMES[r.status[0]]}

    def close(self) -> None:
        self._runs.close()
