"""`usps.Controller`: the generated controller, built once, stepped from any simulator's loop.

Everything a step needs (the C configuration with the trajectory, the estimators' state, the buffers) is made and
checked once in the constructor; a step copies the measured state into C memory and makes one call of
``usps_flight_controller_step``, the function the simulator's own control tick calls: the same controller model
([controller_model]), the same disturbance ([disturbance] known, or the [estimator] observer's estimate) and the
same command filter ([commands]) as ``usps.simulate``.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np
import numpy.typing as npt

from usps import spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import SimConfig, Trajectory
from usps.settings.trajectory import Waypoints
from usps.validate import UspsError, finite, short, warn

# what the controller side of a tick reads: the scenario's other tables (rate, delay, sensors, plant, actuators)
# belong to the loop that calls step()
CONTROLLER_TABLES = ("params", "gains", "controller_model", "sensors", "estimator", "limits", "commands", "")
_LOOP_ONLY_TOP = ("thrust_max", "torque_max", "stop_on_slack")
_LOOP_TABLES = ("wind", "drag", "noise", "actuators", "tether")
_LIMITS = ("thrust_max", "torque_max")  # 0: unlimited


class Controller:
    """The cascade controller of a scenario, for an external loop.

    ``Controller("fig2a", "nested-sat", kc1=3.0, m_p=0.25)``: a built-in name, a TOML path or a Scenario,
    then the controller name and overrides of parameters, gains, the disturbance and the estimator / command filter
    settings by their names (as ``usps.simulate`` and ``usps simulate --param`` take them; J or Jxx, Jyy, Jzz for the
    inertia); ``trajectory=`` a Waypoints or Trajectory to fly instead of the scenario's reference.
    ``step(t, x)`` takes the measured plant state (the 16-entry slung-payload layout ``spec.PAYLOAD_STATE``, or the
    12-entry UAV layout) and returns ``(F, tau)``: the thrust (N) and the body torque (N m, 3 entries).
    It runs what the simulator's control tick runs: the scenario's [controller_model], its [disturbance]
    (``known = false``: the controller is told none), the [estimator] observer and the [commands] filter, each
    advanced by the time since the previous step. The PID integrator of (31) lives here too; ``reset()`` clears
    all of it. Time must not go back: a step at an earlier t than the last is refused.
    """

    def __init__(self, scenario: str | os.PathLike[str] | scenarios.Scenario, controller: str | None = None, *,
                 trajectory: Trajectory | Waypoints | None = None, precision: str = "double", **overrides: Any) -> None:
        sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
        rate = []  # the control rate: the swing EKF's sensor period is a whole fraction of it
        for name in overrides:  # the names simulate() takes; the loop's own are the external loop's business
            table, _ = scenarios.resolve(name) if name not in scenarios.FLIGHT_TABLES else (name, "")
            if name == "control_rate_hz":
                rate.append(name)
            elif table not in CONTROLLER_TABLES or name in _LOOP_ONLY_TOP:
                raise UspsError(name, "has no effect on a Controller: it is a setting of the simulated loop "
                                      "(the external loop sets its rate, delay, sensors and actuators)")
        if trajectory is not None and not isinstance(trajectory, (Trajectory, Waypoints)):
            raise UspsError("trajectory", f"must be a Waypoints or a Trajectory, got {short(trajectory)}")
        config: SimConfig = scenarios.override(sc, overrides).config(controller)
        if trajectory is not None:  # a Waypoints or Trajectory instead of the scenario's reference
            config = dataclasses.replace(config, trajectory=trajectory)
        if rate and not (config.estimator is not None and config.estimator.ekf):
            raise UspsError(rate[0], "has no effect on a Controller without the swing EKF: it is a setting of the "
                                     "simulated loop (the external loop sets its rate, delay, sensors and actuators)")
        self.config = config
        loop_side = [f"[{t}]" for t in _LOOP_TABLES if getattr(config, t) is not None]
        loop_side += ["loop.delay_periods"] if config.loop.delay_periods else []
        loop_side += [n for n in _LIMITS if np.any(np.asarray(getattr(config, n)) > 0)]
        if loop_side:
            warn(f"Controller({sc.name!r}): {', '.join(loop_side)}", "are the simulated loop's: a Controller runs "
                 "the controller side of a tick, the external loop supplies the rest")
        self.scenario = sc.name
        lib = self._lib = bindings.lib(precision)
        ffi, c = lib.ffi, lib.lib
        self._cfg = lib.sim_config(config)
        self._fc = ffi.new("usps_flight_controller*")
        status = c.usps_flight_controller_reset(self._cfg, self._fc)
        if status != 0:
            raise bindings.CError(status, "Controller")
        self._out = ffi.new("usps_control*")
        self._payload = payload = config.gains.has_payload
        self.state_names = spec.PAYLOAD_STATE if payload else spec.UAV_STATE
        self._x = np.zeros(len(self.state_names), dtype=lib.dtype)
        self._chibar = np.zeros(spec.N_CHIBAR, dtype=lib.dtype)
        self._d = np.zeros(3, dtype=lib.dtype)
        buf = ffi.from_buffer
        self._xb, self._cb = buf("usps_real[]", self._x), buf("usps_real[]", self._chibar)
        self._x_applied = np.zeros_like(self._x)  # the state of the last step the observer predicted from
        self._x_applied_b = buf("usps_real[]", self._x_applied)
        self._d_told = np.frombuffer(ffi.buffer(self._fc.d), dtype=lib.dtype)
        self._d_default = self._d_told.copy()
        self._tau = np.frombuffer(ffi.buffer(self._out.tau), dtype=lib.dtype)
        self._dchibar = np.zeros(spec.N_CHIBAR, dtype=lib.dtype)  # the last step's rate, after anti-windup
        self._dchibar_b = buf("usps_real[]", self._dchibar)
        self._observer = config.estimator is not None and config.estimator.observer
        self._ekf = config.estimator is not None and config.estimator.ekf
        self._ticked = self._observer or (config.commands is not None and config.commands.filtered)
        self._sample = ffi.new("usps_sensor_sample*")
        self._period = config.loop.period
        self._step, self._applied = c.usps_flight_controller_step, c.usps_flight_controller_applied
        self._rate = c.usps_integrator_rate
        self._t_last: float | None = None

    def step(self, t: float, x: npt.ArrayLike, d: npt.ArrayLike | None = None) -> tuple[float, np.ndarray]:
        """(F, tau) at time t (s) for the measured plant state x. d: the disturbance acceleration on the UAV
        (m/s², 3) the command derivatives should account for; None: the scenario's (zero when it is unknown,
        the estimate with the observer, which then refuses d)."""
        t = finite("t", t)
        last = self._t_last
        if last is not None and (t < last or (t == last and self._ticked)):
            raise UspsError("t", f"= {t:g} s must be later than the last step's {last:g} s" +
                            (" (the observer and the command filter advance once per step)" if t == last else "")
                            + ": time does not go back (reset() to start again)")
        if d is not None and self._observer:
            raise UspsError("d", "is estimated by the scenario's observer ([estimator] disturbance = \"observer\"): "
                                 "leave it out")
        if d is not None:
            self._copy_in("d", d, self._d, "3 numbers")
        self._copy_in("x", x, self._x, f"{len(self._x)} numbers ({', '.join(self.state_names)})")
        # what this step changes outside C memory (the told d, χ̄) is kept, so that a refused step changes nothing
        told = None if self._observer else self._d_told.copy()
        if told is not None:  # told the caller's d, or the scenario's (the observer writes its own)
            self._d_told[:] = self._d if d is not None else self._d_default
        advance = last is not None and t > last and not self._payload
        chibar = self._chibar.copy() if advance else None
        if advance and last is not None:  # (31): χ̄ advances by the time since the last step, at that step's rate
            self._chibar += (t - last) * self._dchibar
        h = t - last if last is not None else (self._period or 1.0)
        status = self._step(self._cfg, self._fc, t, h, self._xb, self._cb, self._out)
        if status == 0 and (self._observer or self._ekf):
            status = self._applied(self._cfg, self._fc, self._xb, self._out.F)
            self._x_applied[:] = self._x
        rate = self._dchibar.copy()
        if status == 0:  # (31)'s rate, held along the axes [limits] cut (usps_integrator_rate)
            status = self._rate(self._out.dchibar, self._out.limited, 0, self._dchibar_b)
        if status != 0:
            if told is not None:
                self._d_told[:] = told
            if chibar is not None:
                self._chibar[:] = chibar
            self._dchibar[:] = rate
            raise bindings.CError(status, f"Controller.step at t = {t:g} s")
        self._t_last = t
        return float(self._out.F), self._tau.astype(float)

    def thrust_applied(self, F: float) -> None:
        """The thrust (N) the plant actually gets until the next step, when it differs from the one step()
        returned (rotor saturation, a delay): the observer predicts with it. Without the observer: no effect."""
        if self._t_last is None:
            raise UspsError("thrust_applied", "comes after a step()")
        status = self._applied(self._cfg, self._fc, self._x_applied_b, finite("F", F))
        if status != 0:
            raise bindings.CError(status, "Controller.thrust_applied")

    def sense(self, f: npt.ArrayLike, Theta: npt.ArrayLike, omega: npt.ArrayLike, F: float,
              encoder: npt.ArrayLike | None = None, tension: float | None = None) -> None:
        """One sensor sample into the swing EKF ([estimator] swing = "ekf"), sensors.imu_rate_hz after the previous
        one: the accelerometer's specific force f (body frame, m/s², 3), the attitude Theta (rad, 3), the gyro's
        body rates omega (rad/s, 3), the thrust F (N) applied up to the sample, and the encoder's angles (rad, 2)
        and the load cell's tension (N) when the scenario has them. Take the samples of a tick before its step():
        the step flies on their posterior."""
        if not self._ekf:
            raise UspsError("sense", 'needs [estimator] swing = "ekf": without it nothing reads the sensors')
        s, sensors = self._sample, self.config.sensors
        assert sensors is not None, "the config check makes the EKF need [sensors]"
        for name, value, n, on in (("f", f, 3, True), ("Theta", Theta, 3, True), ("omega", omega, 3, True),
                                   ("encoder", encoder, 2, sensors.encoder)):
            if value is None and on:
                raise UspsError(name, "is required" + (" (the scenario has sensors.encoder = true)"
                                                       if name == "encoder" else ""))
            if value is not None and not on:
                raise UspsError(name, "has no effect: the scenario has no encoder (sensors.encoder = false)")
            a = np.asarray(value if value is not None else np.zeros(n), dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise UspsError(name, f"must be {n} finite numbers, got {short(value)}")
            getattr(s, name)[0:n] = a.tolist()
        if (tension is None) == sensors.load_cell:
            raise UspsError("tension", "is required (sensors.load_cell = true)" if sensors.load_cell else
                            "has no effect: the scenario has no load cell (sensors.load_cell = false)")
        s.tension = finite("tension", tension) if tension is not None else 0.0
        s.F = finite("F", F)
        status = self._lib.lib.usps_flight_controller_sense(self._cfg, self._fc, s)
        if status != 0:
            raise bindings.CError(status, "Controller.sense")

    @property
    def swing_estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """The swing EKF's estimate (γ₁, γ₂, γ̇₁, γ̇₂) and its 4×4 covariance."""
        e = self._fc.ekf
        P = np.zeros((4, 4))
        for k, (i, j) in enumerate(spec.SWING_COV_INDEX):
            P[i, j] = P[j, i] = e.P[k]
        return np.array(list(e.x), dtype=float), P

    @property
    def outputs(self) -> dict[str, np.ndarray]:
        """The last step's controller outputs by name (Fc, F, theta_c, dtheta_c, ddtheta_c, dchibar, tau_hat, tau)."""
        return self._lib._unpack(self._out, "usps_control")

    @property
    def disturbance(self) -> np.ndarray:
        """The disturbance the controller was told at the last step (the observer's estimate when it runs)."""
        return self._d_told.astype(float)

    @staticmethod
    def _copy_in(name: str, value: object, into: np.ndarray, what: str) -> None:
        """value into the C-visible buffer, exactly its shape (no broadcasting of a scalar or a short list)."""
        a = np.asarray(value) if isinstance(value, (np.ndarray, list, tuple)) else None
        if a is None or a.shape != into.shape or a.dtype.kind not in "iuf":
            raise UspsError(name, f"must be {what}, got {short(value)}")
        into[:] = a

    def reset(self) -> None:
        """Clear the PID integrator, the estimators and the time of the last step."""
        self._chibar[:] = 0.0
        self._dchibar[:] = 0.0
        self._lib.lib.usps_flight_controller_reset(self._cfg, self._fc)
        self._t_last = None

    @property
    def integrator(self) -> np.ndarray:
        """χ̄ of (31) (zeros for the other controllers)."""
        return self._chibar.astype(float)

    def reference(self, t: float) -> np.ndarray:
        """q_d and its 1st…4th derivatives at t, shape (5, 3), from the generated evaluator."""
        return self._lib.reference_at(self.config.trajectory, finite("t", t))[0]
