"""`usps.Controller`: the generated controller, built once, stepped from any simulator's loop.

Everything a step needs (the C structs of parameters, gains and trajectory, the state and output buffers)
is made and checked once in the constructor; a step is a copy of the state into C memory, the generated
reference evaluator and one prechecked controller call.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
from typing import Any

import numpy as np
import numpy.typing as npt

from usps import spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import SimConfig, Trajectory
from usps.settings.trajectory import Waypoints
from usps.validate import UspsError, short


class Controller:
    """The cascade controller of a scenario, for an external loop.

    ``Controller("fig2a", "nested-sat", kc1=3.0, m_p=0.25)``: a built-in name, a TOML path or a Scenario,
    then the controller name and overrides of parameters, gains and the disturbance by their names (as
    ``usps.simulate`` and ``usps simulate --param`` take them; J or Jxx, Jyy, Jzz for the inertia);
    ``trajectory=`` a Waypoints or Trajectory to fly instead of the scenario's reference.
    ``step(t, x)`` takes the plant state (the 16-entry slung-payload layout ``spec.PAYLOAD_STATE``, or the
    12-entry UAV layout) and returns ``(F, tau)``: the thrust (N) and the body torque (N m, 3 entries).
    The PID integrator of (31) lives here: it advances by the time between steps; ``reset()`` clears it.
    """

    def __init__(self, scenario: str | os.PathLike[str] | scenarios.Scenario, controller: str | None = None, *,
                 trajectory: Trajectory | Waypoints | None = None, precision: str = "double", **overrides: Any) -> None:
        sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
        for name in overrides:  # the names simulate() takes; those of the flight-like loop are the loop's
            table, _ = scenarios.resolve(name) if name not in scenarios.FLIGHT_TABLES else (name, "")
            if table not in ("params", "gains", "") or name in ("thrust_max", "torque_max", "stop_on_slack"):
                raise UspsError(name, "has no effect on a Controller: it is a setting of the simulated loop "
                                      "(the external loop sets its rate, delay, sensors and actuators)")
        self.config: SimConfig = scenarios.override(sc, overrides).config(controller)
        if trajectory is not None:  # a Waypoints or Trajectory instead of the scenario's reference
            self.config = dataclasses.replace(self.config, trajectory=trajectory)
        self.scenario = sc.name
        lib = self._lib = bindings.lib(precision)
        ffi, c = lib.ffi, lib.lib
        self._p, self._k = lib.params(self.config.params), lib.gains(self.config.gains)
        self._traj = lib.trajectory(self.config.trajectory)
        payload = self.config.gains.has_payload
        for status in (c.usps_params_check(self._p, int(payload)), c.usps_gains_check(self._k)):
            if status != 0:
                raise bindings.CError(status, "Controller")
        self._r, self._out = ffi.new("usps_reference*"), ffi.new("usps_control*")
        self.state_names = spec.PAYLOAD_STATE if payload else spec.UAV_STATE
        self._x = np.zeros(len(self.state_names), dtype=lib.dtype)
        self._chibar = np.zeros(spec.N_CHIBAR, dtype=lib.dtype)
        self._d = np.asarray(self.config.disturbance, dtype=lib.dtype)
        self._d_user = np.zeros(3, dtype=lib.dtype)
        buf = ffi.from_buffer
        self._xb, self._cb = buf("usps_real[]", self._x), buf("usps_real[]", self._chibar)
        self._db, self._db_user = buf("usps_real[]", self._d), buf("usps_real[]", self._d_user)
        self._tau = np.frombuffer(ffi.buffer(self._out.tau), dtype=lib.dtype)
        self._dchibar = np.frombuffer(ffi.buffer(self._out.dchibar), dtype=lib.dtype)
        self._eval, self._payload = c.usps_trajectory_eval, payload
        self._step = c.usps_control_payload_prechecked if payload else c.usps_control_uav_prechecked
        self._t_last = None

    def step(self, t: float, x: npt.ArrayLike, d: npt.ArrayLike | None = None) -> tuple[float, np.ndarray]:
        """(F, tau) at time t (s) for the measured plant state x. d: the disturbance acceleration on the UAV
        (m/s², 3) the command derivatives should account for; None: the scenario's known disturbance."""
        self._copy_in("x", x, self._x, f"{len(self._x)} numbers ({', '.join(self.state_names)})")
        if not isinstance(t, numbers.Real):
            raise UspsError("t", f"must be a number, got {short(t)}")
        db = self._db
        if d is not None:
            self._copy_in("d", d, self._d_user, "3 numbers")
            db = self._db_user
        if self._t_last is not None and t > self._t_last and not self._payload:
            # (31): χ̄ advances by the time since the last step, with the rate that step computed
            self._chibar += (t - self._t_last) * self._dchibar
        status = self._eval(self._traj, t, self._r)
        if status == 0:
            status = (self._step(self._p, self._k, self._r, self._xb, db, self._out) if self._payload else
                      self._step(self._p, self._k, self._r, self._xb, self._cb, db, self._out))
        if status != 0:
            raise bindings.CError(status, f"Controller.step at t = {t:g} s")
        self._t_last = t
        return float(self._out.F), self._tau.astype(float)

    @staticmethod
    def _copy_in(name: str, value: object, into: np.ndarray, what: str) -> None:
        """value into the C-visible buffer, exactly its shape (no broadcasting of a scalar or a short list)."""
        a = np.asarray(value)
        if a.shape != into.shape or a.dtype.kind not in "iuf":
            raise UspsError(name, f"must be {what}, got {short(value)}")
        into[:] = a

    def reset(self) -> None:
        """Clear the PID integrator and the time of the last step."""
        self._chibar[:] = 0.0
        self._t_last = None

    @property
    def integrator(self) -> np.ndarray:
        """χ̄ of (31) (zeros for the other controllers)."""
        return self._chibar.astype(float)

    def reference(self, t: float) -> np.ndarray:
        """q_d and its 1st…4th derivatives at t, shape (5, 3), from the generated evaluator."""
        return self._lib.reference_at(self.config.trajectory, t)[0]
