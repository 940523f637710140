"""The batch of runs behind both environments: N flight-like runs of one scenario, each in its own usps_sim_state,
stepped a control tick at a time by usps_env_step (one C call; with threads, the C threads of usps_env_pool take
chunks of the runs), and what an agent sees of them.

The options of an environment are checked here, once, with an error naming the option. The physics is the
simulator's (the scenario's plant, flight-like tables and actuators); this module only scales actions, reads
observations and rewards off the C state and log, and resets runs with the sweep's randomisation grammar.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import numpy as np

from usps import spec
from usps.analysis import sweep
from usps.core import bindings
from usps.settings import flight, scenarios
from usps.settings.config import SimConfig, Trajectory
from usps.validate import UspsError, short, suggest

TASKS = ("hover", "track")
ACTION_MODES = ("wrench", "rotors", "residual")
# per-step reward: alive - tracking * |p - p_d| - swing * (g1^2 + g2^2) - effort * |a - a_hover|^2
REWARD_WEIGHTS = {"alive": 1.0, "tracking": 1.0, "swing": 1.0, "effort": 0.01}
OPTIONS = ("task", "scenario", "action_mode", "vary", "frame_rate_hz", "duration", "precision", "reward_weights",
           "threads", "dt")
DEFAULT_FRAME_RATE_HZ = 100.0
# the action's scale: full thrust is twice the hover thrust, a unit torque gives this angular acceleration (rad/s^2)
THRUST_RANGE = 2.0
TORQUE_ACCELERATION = 10.0
# residual mode: a unit residual is this fraction of the hover thrust and of the unit torque
RESIDUAL_FRACTION = 0.25
# Track's reference when the scenario's holds still: a lemniscate of Gerono through q_d(0), x = A sin(w t),
# y = A/2 sin(2 w t)
LEMNISCATE = {"amplitude": 1.0, "omega": 0.5}

def check_options(options: dict[str, Any], env_id: str) -> None:
    """Unknown options: an error naming the first, with the known ones."""
    for name in options:
        if name not in OPTIONS:
            raise UspsError(name, f"is not an option of {env_id}{suggest(name, OPTIONS)}; known: {', '.join(OPTIONS)}")


def _choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise UspsError(name, f"must be one of {', '.join(choices)}, got {short(value)}"
                              f"{suggest(value, choices) if isinstance(value, str) else ''}")
    return value


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not value > 0:
        raise UspsError(name, f"must be a finite number > 0, got {short(value)}")
    return float(value)


def _moves(traj: Any) -> bool:
    if not isinstance(traj, Trajectory):
        return True
    return any(a != 0 and w != 0 for a, w in zip(traj.amplitude, traj.omega)) or any(traj.velocity) or \
        traj.psi_rate != 0


class Runs:
    """N runs of one scenario for one task and action mode, stepped together."""

    def __init__(self, n: int, task: str = "hover", scenario: Any = "fig2a", action_mode: str = "wrench",
                 vary: dict | None = None, frame_rate_hz: float | None = None, duration: float | None = None,
                 precision: str = "double", reward_weights: dict | None = None, threads: int | None = None,
                 dt: float | None = None) -> None:
        self.task = _choice("task", task, TASKS)
        self.action_mode = _choice("action_mode", action_mode, ACTION_MODES)
        sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
        if vary is not None and not isinstance(vary, dict):
            raise UspsError("vary", f"must be a dict of NAME: SPEC (the sweep's grammar), got {short(vary)}")
        self.varies = [sweep.parse(f"{name}={text}") for name, text in (vary or {}).items()]
        for v in self.varies:
            if not v.random:
                raise UspsError(f"vary {v.name}", "grid is not a random draw: use uniform, normal or choice")
        weights = {**REWARD_WEIGHTS, **(reward_weights or {})}
        for name, w in weights.items():
            if name not in REWARD_WEIGHTS:
                raise UspsError(f"reward_weights.{name}", f"is not a reward term; known: {', '.join(REWARD_WEIGHTS)}")
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
                raise UspsError(f"reward_weights.{name}", f"must be a finite number >= 0, got {short(w)}")
        self.weights = {k: float(v) for k, v in weights.items()}
        self.lib = bindings.lib(precision)
        self.scenario = sc
        base = sc.config()
        if base.loop.control_rate_hz > 0 and frame_rate_hz is not None:
            raise UspsError("frame_rate_hz", f"the scenario's [loop] sets the control rate "
                                             f"({base.loop.control_rate_hz:g} Hz): an env step is its tick")
        self.rate = base.loop.control_rate_hz or _positive("frame_rate_hz", frame_rate_hz or DEFAULT_FRAME_RATE_HZ)
        # the integration step: the scenario's, or the frame's own (RK4 holds the frame's command: docs/gym.md)
        self.dt = sc.dt if dt is None else _positive("dt", dt)
        if dt is not None:  # the loop's own check (flight.whole_steps), naming the option
            try:
                flight.whole_steps("frame_rate_hz", self.rate, self.dt)
            except UspsError:
                raise UspsError("dt", f"must divide the frame ({1.0 / self.rate:g} s at {self.rate:g} Hz), "
                                      f"got {self.dt:g}") from None
        self.ticks = int(round(1.0 / (self.rate * self.dt)))
        self.duration = sc.duration if duration is None else _positive("duration", duration)
        self.payload = base.gains.has_payload
        if self.action_mode == "rotors" and base.actuators is None:
            raise UspsError("action_mode", "\"rotors\" needs an [actuators] table in the scenario (the rotor layer)")
        self.reference = self._reference(base)
        nominal = self.configure(sc, 0)  # checks the whole configuration once, before any run exists
        self._scales(nominal)
        self.n = n
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
            raise UspsError("threads", f"must be a whole number >= 1, got {short(threads)}")
        most = self.lib.lib.USPS_ENV_POOL_MAX_THREADS
        if threads is not None and threads > most:
            raise UspsError("threads", f"must be at most {most}, got {threads}")
        self.threads = min(os.cpu_count() or 1, max(1, n // 64)) if threads is None else threads
        ffi = self.lib.ffi
        self.n_plant = spec.N_PAYLOAD_STATE if self.payload else spec.N_UAV_STATE
        self.n_obs = self.n_plant + 6
        self.n_x = len(nominal.state_names)
        self.states = ffi.new("usps_sim_state[]", n)
        self.configs = ffi.new("usps_sim_config[]", n)
        self._owners: list[Any] = [None] * n  # what each config's pointers point into
        self.holds = ffi.new("usps_control[]", n)  # each run's held command (wrench, rotors), side by side in memory
        dtype = self.lib.dtype
        self.action = np.zeros((n, 4), dtype)
        self.obs = np.zeros((n, self.n_obs), np.float32)
        self.rewards = np.zeros(n, dtype)
        self.status = np.zeros(n, np.intc)
        self.truncated = np.zeros(n, np.intc)
        self.t = np.zeros(n, dtype)
        buf = ffi.from_buffer
        self._p = {name: buf(ctype, getattr(self, name)) for name, ctype in (
            ("action", "usps_real[]"), ("obs", "float[]"), ("rewards", "usps_real[]"), ("status", "int[]"),
            ("truncated", "int[]"), ("t", "usps_real[]"))}
        self.env = ffi.new("usps_env*")
        self.env.scale, self.env.offset, self.env.a_hover = list(self.scale), list(self.offset), list(self.a_hover)
        self.env.weights = [self.weights[k] for k in REWARD_WEIGHTS]
        self.env.duration, self.env.period, self.env.ticks = self.duration, 1.0 / self.rate, self.ticks
        self.env.mode = {"wrench": self.lib.lib.USPS_COMMAND_WRENCH, "rotors": self.lib.lib.USPS_COMMAND_ROTORS,
                         "residual": self.lib.lib.USPS_COMMAND_RESIDUAL}[self.action_mode]
        p = self._p
        self.args = (self.states, n, self.env, p["action"], p["obs"], self.n_obs, p["rewards"], p["status"],
                     p["truncated"], p["t"])
        self.env_step = self.lib.lib.usps_env_step
        self._pool: Any = None  # the threads (csrc/usps_env_pool.c), started at the first step, and their process
        self._pool_pid = 0

    # --- configuration ----------------------------------------------------------------------------

    def _reference(self, base: SimConfig) -> Any:
        """Hover: the scenario's q_d(0) and heading, held; Track: the scenario's reference if it moves, else a
        lemniscate through q_d(0)."""
        qd, psi = self.lib.reference_at(base.trajectory, 0.0)
        if self.task == "hover":
            return Trajectory(center=tuple(qd[0]), psi0=float(psi[0]))
        if _moves(base.trajectory):
            return base.trajectory
        a, w = LEMNISCATE["amplitude"], LEMNISCATE["omega"]
        return Trajectory(center=tuple(qd[0]), amplitude=(a, a / 2, 0.0), omega=(w, 2 * w, 0.0),
                          phase=(-math.pi / 2, -math.pi / 2, 0.0), psi0=float(psi[0]))

    def configure(self, sc: scenarios.Scenario, stream: int) -> SimConfig:
        """One run's SimConfig: the scenario (randomised) with the task's reference and an env step's tick."""
        cfg = sc.config()
        loop = cfg.loop if cfg.loop.control_rate_hz > 0 else flight.Loop(control_rate_hz=self.rate)
        cfg = dataclasses.replace(cfg, trajectory=self.reference, loop=loop, stream=stream)
        cfg.loop.check_step(self.dt)
        if cfg.sensors is not None:
            cfg.sensors.check_step(self.dt)
        return cfg

    def _scales(self, cfg: SimConfig) -> None:
        """The action's scale, from the nominal scenario (the same in every episode)."""
        hover = self.m_hover(cfg)
        torque = TORQUE_ACCELERATION * np.asarray(cfg.params.J, float)
        if self.action_mode == "wrench":
            self.scale = np.concatenate([[THRUST_RANGE * hover / 2], torque])
            self.offset = np.array([THRUST_RANGE * hover / 2, 0.0, 0.0, 0.0])
        elif self.action_mode == "residual":
            self.scale = RESIDUAL_FRACTION * np.concatenate([[hover], torque])
            self.offset = np.zeros(4)
        else:
            t_max = cfg.actuators.rotor_thrust_max  # type: ignore[union-attr]
            self.scale = np.full(4, t_max / 2)
            self.offset = np.full(4, t_max / 2)
        # the action of a hover (its effort is measured from there)
        hover_u = np.array([hover, 0.0, 0.0, 0.0]) if self.action_mode == "wrench" else \
            np.full(4, hover / 4) if self.action_mode == "rotors" else np.zeros(4)
        self.a_hover = (hover_u - self.offset) / self.scale

    def reset(self, j: int, rng: np.random.Generator) -> None:
        """Run j anew: the varied settings drawn, its random stream drawn, started at the scenario's x0."""
        values = {v.name: sweep.plain_value(v.sample(rng.random(1))[0]) for v in self.varies}
        sc = sweep.apply(self.scenario, values) if values else self.scenario
        cfg = self.configure(sc, int(rng.integers(0, 2**63)))
        x0 = sc.initial_state(cfg)
        lib, c = self.lib, self.lib.lib
        s = lib.sim_config(cfg)
        if self.action_mode != "residual":  # the tick computes nothing: the action is the command; the first: hover
            self.holds[j].F = self.m_hover(cfg)  # the rest is zero: C only reads it
            s.external.step = c.usps_sim_hold
            s.external.ctx = self.holds + j
        self.configs[j] = s[0]
        self._owners[j] = s
        x0b = np.ascontiguousarray(x0, dtype=lib.dtype)
        status = c.usps_sim_start(self.states + j, self.configs + j, lib.ffi.from_buffer("usps_real[]", x0b), self.dt)
        if status != 0:
            raise bindings.CError(status, f"reset of env {j} (x0 {dict(zip(cfg.state_names, x0))})")
        c.usps_env_observe(self.states + j, self._p["obs"] + j * self.n_obs, self.n_obs)
        self.t[j] = 0.0
        self.status[j] = 0
        self.truncated[j] = 0

    def m_hover(self, cfg: SimConfig) -> float:
        """The hover thrust (N) of a run's plant."""
        p = cfg.params
        return (p.m_q + (p.m_p if self.payload else 0.0)) * p.g

    # --- stepping ----------------------------------------------------------------------------------

    def step(self, skip: np.ndarray | None = None) -> None:
        """One control tick of every run not skipped (nor ended) under the actions in self.action: obs, rewards,
        status, truncated and t after it."""
        if skip is not None:
            self.status[skip] = -1
        if self.threads > 1 and self.n > 1:
            status = self.lib.lib.usps_env_pool_step(self._threads(), *self.args)  # the GIL is released in the call
        else:
            status = self.env_step(*self.args)
        if status != 0:  # the arguments are the batch's own: a bug, not bad input
            raise bindings.CError(status, "usps_env_step")
        if skip is not None:
            self.status[skip] = 0
            self.rewards[skip] = 0.0
            self.truncated[skip] = 0

    def _threads(self) -> Any:
        """The pool of threads, made once per process (a forked child makes its own: its parent's workers are not
        in it)."""
        if self._pool is None or self._pool_pid != os.getpid():
            c = self.lib.lib
            pool = c.usps_env_pool_new(self.threads)
            if pool == self.lib.ffi.NULL:
                raise UspsError("threads", f"{self.threads} threads could not be started")
            self._pool, self._pool_pid = self.lib.ffi.gc(pool, c.usps_env_pool_free), os.getpid()
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self.lib.ffi.release(self._pool)  # its threads stop now, not when it is collected
            self._pool = None


STATUS_NAMES = tuple(name for name, _ in spec.STATUS)
_STATUS_TABLE = np.array(STATUS_NAMES)


def status_names(status: np.ndarray) -> np.ndarray:
    """The status names of a batch's codes (a code no status has: its number)."""
    s = np.asarray(status)
    if not s.any():  # every run flying: a fill costs half the lookup
        return np.full(s.shape, STATUS_NAMES[0], _STATUS_TABLE.dtype)
    if s.size and (s.min() < 0 or s.max() >= len(STATUS_NAMES)):
        return np.array([STATUS_NAMES[c] if 0 <= c < len(STATUS_NAMES) else str(c) for c in s.tolist()])
    return _STATUS_TABLE[s]
