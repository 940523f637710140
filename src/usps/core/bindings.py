"""NumPy-level access to the generated C (cffi API mode, built by `pip install .`).

`precision="double"` uses usps._cusps, `"single"` usps._cusps_single (the -DUSPS_SINGLE_PRECISION build).
The C calls release the GIL (cffi does so for every call), so batches can run on several threads.
"""

from __future__ import annotations

import importlib
import weakref
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np
import numpy.typing as npt

from usps import spec
from usps.settings import flight
from usps.settings.config import Gains, Params, SimConfig
from usps.settings.trajectory import Waypoints
from usps.validate import UspsError, short, suggest

CData = Any  # a cffi pointer or struct: cffi has no static types
Outputs = dict[str, np.ndarray]


_MODULES = {"double": "usps._cusps", "single": "usps._cusps_single"}


def _precision(precision: object) -> str:
    if not isinstance(precision, str) or precision not in _MODULES:
        raise UspsError("precision", f"must be 'double' or 'single', got {short(precision)}")
    return precision


def _module(precision: str) -> ModuleType:
    return importlib.import_module(_MODULES[_precision(precision)])


class CError(RuntimeError):
    """A status code other than USPS_OK from the generated C."""

    def __init__(self, status: int, where: str = "") -> None:
        self.status = status
        self.name = spec.STATUS[status][0] if 0 <= status < len(spec.STATUS) else str(status)
        super().__init__(f"{where}: {self.name}: {status_message(status)}")


def status_message(status: int) -> str:
    return spec.STATUS[status][1] if 0 <= status < len(spec.STATUS) else "unknown status"


class Lib:
    def __init__(self, precision: str = "double") -> None:
        m = _module(precision)
        self.ffi, self.lib = m.ffi, m.lib
        self.dtype = np.float64 if precision == "double" else np.float32
        self.precision = precision
        self._casadi: dict[str, tuple[list[tuple[int, int]], list[tuple[int, int]]]] = {}
        self._tables: dict[Waypoints, CData] = {}
        # what a struct points to, kept alive as long as the struct: C holds pointers, cffi owns only what it made
        self._owned: weakref.WeakKeyDictionary[CData, list[CData]] = weakref.WeakKeyDictionary()

    # --- CasADi-convention functions (dynamics) ---------------------------------------

    def _casadi_signature(self, name: str) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
        sig = self._casadi.get(name)
        if sig is None:
            lib = self.lib
            if not isinstance(name, str) or not hasattr(lib, f"{name}_n_in"):
                known = sorted(n[:-len("_n_in")] for n in dir(lib) if n.endswith("_n_in"))
                raise UspsError(f"function {short(name)}", f"is not a generated function{suggest(name, known)}; "
                                                          f"known: {', '.join(known)}")
            n_in, n_out = getattr(lib, f"{name}_n_in")(), getattr(lib, f"{name}_n_out")()
            shape = lambda s: (s[0], s[1])  # noqa: E731
            sig = ([shape(getattr(lib, f"{name}_sparsity_in")(i)) for i in range(n_in)],
                   [shape(getattr(lib, f"{name}_sparsity_out")(i)) for i in range(n_out)])
            self._casadi[name] = sig
        return sig

    def call(self, name: str, *inputs: npt.ArrayLike) -> Any:
        """Evaluate a generated CasADi function; dense outputs, column-major in C, returned as NumPy."""
        shapes_in, shapes_out = self._casadi_signature(name)
        if len(inputs) != len(shapes_in):
            raise UspsError(name, f"takes {len(shapes_in)} inputs, got {len(inputs)}")
        ins = [_array(f"{name} input {k}", x, None, self.dtype).reshape(-1) for k, x in enumerate(inputs)]
        for x, (r, c), k in zip(ins, shapes_in, range(len(ins))):
            if x.size != r * c:
                raise UspsError(f"{name} input {k}", f"must have {r * c} entries, got {x.size}")
        outs = [np.zeros(r * c, dtype=self.dtype) for r, c in shapes_out]
        ffi = self.ffi
        arg = ffi.new("usps_real*[]", [ffi.from_buffer("usps_real[]", x) for x in ins])
        res = ffi.new("usps_real*[]", [ffi.from_buffer("usps_real[]", o) for o in outs])
        getattr(self.lib, name)(arg, res, ffi.NULL, ffi.NULL, 0)
        out = [o.reshape((c, r)).T if c > 1 else o for o, (r, c) in zip(outs, shapes_out)]
        return out[0] if len(out) == 1 else out

    def packed(self, name: str) -> Callable[[np.ndarray], np.ndarray]:
        """A fast single-state caller: f(z) with all inputs packed into one contiguous array z.

        One buffer conversion and one C call (csrc/usps_packed.c) per evaluation, no allocation. The
        returned array is reused by the next call: copy it to keep it.
        """
        shapes_in, shapes_out = self._casadi_signature(name)
        if len(shapes_out) != 1:
            raise UspsError(name, "packed calls support one output")
        sizes = [r * c for r, c in shapes_in]
        n_in = sum(sizes)
        ffi = self.ffi
        offsets = ffi.new("int[]", [sum(sizes[:k]) for k in range(len(sizes))])
        fn = ffi.addressof(self.lib, name)
        r, c = shapes_out[0]
        out = np.zeros(r * c, dtype=self.dtype)
        out_c = ffi.from_buffer("usps_real[]", out)
        view = out if c == 1 else out.reshape((c, r)).T
        from_buffer, call_packed, n_args, dtype = ffi.from_buffer, self.lib.usps_call_packed, len(sizes), self.dtype

        def call(z: np.ndarray) -> np.ndarray:
            try:  # the checks cost nothing on the fast path: a wrong argument fails one of them
                if z.size != n_in or z.dtype != dtype:
                    raise TypeError
                buffer = from_buffer("usps_real[]", z)
            except (AttributeError, TypeError, ValueError):
                raise UspsError(name, f"packed input must be a contiguous {self.precision} NumPy array of {n_in} "
                                      f"entries, got {short(z)}") from None
            call_packed(fn, buffer, offsets, n_args, out_c)
            return view

        return call

    # --- structs ----------------------------------------------------------------------

    def params(self, p: Params) -> CData:
        """A usps_params struct of a validated Params."""
        s = self.ffi.new("usps_params*")
        for name in spec.PARAMS:
            setattr(s, name, getattr(p, name))
        s.J = list(p.J)
        return s

    def gains(self, k: Gains, limits: flight.Limits | None = None) -> CData:
        """A usps_gains struct of validated Gains, with the [limits] of the force command if given."""
        if limits is not None:
            _require(limits, flight.Limits, "limits")
        s = self.ffi.new("usps_gains*")
        s.controller = k.equation
        s.saturation = spec.SATURATIONS.index(k.saturation)
        for name in spec.GAIN_VECTORS:
            setattr(s, name, list(getattr(k, name)))
        s.alpha, s.sat_level = k.alpha, k.sat_level
        s.compensate = int(k.compensate)
        if limits is not None:
            s.limits = 1
            for name in spec.LIMITS:
                setattr(s, name, getattr(limits, name))
        return s

    def reference(self, qd_derivs: npt.ArrayLike, psi: npt.ArrayLike = (0.0, 0.0, 0.0)) -> CData:
        """A usps_reference struct; qd_derivs: 5×3 (q_d and its derivatives to 4th order), psi: 3."""
        qd = _array("qd", qd_derivs, (len(spec.REFERENCE), 3), np.float64)
        psi = _array("psi", psi, (len(spec.REFERENCE_YAW),), np.float64)
        s = self.ffi.new("usps_reference*")
        for name, row in zip(spec.REFERENCE, qd):
            setattr(s, name, list(row))
        for name, v in zip(spec.REFERENCE_YAW, psi):
            setattr(s, name, float(v))
        return s

    def trajectory(self, t: Any) -> CData:
        """A usps_trajectory struct of a validated Trajectory (sinusoid family) or Waypoints."""
        s = self.ffi.new("usps_trajectory*")
        if isinstance(t, Waypoints):
            table = self._waypoints(t)
            s.waypoints = table
            self._own(s, table)
            return s
        for name in spec.TRAJECTORY_VECTORS:
            setattr(s, name, list(getattr(t, name)))
        for name in spec.TRAJECTORY_SCALARS:
            setattr(s, name, getattr(t, name))
        return s

    def _own(self, owner: CData, *parts: CData) -> None:
        """owner (a cffi struct or array) keeps parts alive, and everything they keep."""
        kept = self._owned.setdefault(owner, [])
        for part in parts:
            kept.append(part)
            kept.extend(self._owned.get(part, ()))

    def _waypoints(self, w: Waypoints) -> CData:
        """The usps_waypoints table of a Waypoints (the last _KEEP distinct routes are cached; a struct that
        points to one owns it, see _own)."""
        table = self._tables.get(w)
        if table is None:
            table = self.ffi.new("usps_waypoints*")
            n = len(w.knots) - 1
            table.n_segments = n
            table.knots[0:n + 1] = list(w.knots)
            for i in range(n):
                for axis in range(3):
                    table.coef[i][axis][0:spec.WAYPOINT_DEGREE + 1] = [float(c) for c in w.coefficients[i, axis]]
                table.yaw[i][0:spec.YAW_DEGREE + 1] = [float(c) for c in w.yaw_coefficients[i]]
            if len(self._tables) >= _KEEP:
                self._tables.pop(next(iter(self._tables)))
            self._tables[w] = table
        return table

    def reference_at(self, traj: Any, t: float) -> tuple[np.ndarray, np.ndarray]:
        """q_d and its 4 derivatives (5×3) and (ψ_c, ψ̇_c, ψ̈_c) at time t, by the generated evaluator."""
        r = self.ffi.new("usps_reference*")
        status = self.lib.usps_trajectory_eval(self.trajectory(traj), float(t), r)
        if status != 0:
            raise CError(status, "usps_trajectory_eval")
        qd = np.array([list(getattr(r, name)) for name in spec.REFERENCE], dtype=float)
        return qd, np.array([getattr(r, name) for name in spec.REFERENCE_YAW], dtype=float)

    def sim_config(self, cfg: SimConfig) -> CData:
        """A usps_sim_config struct of a validated SimConfig."""
        s = self.ffi.new("usps_sim_config*")
        s.params = self.params(cfg.params)[0]
        s.gains = self.gains(cfg.gains, cfg.limits)[0]
        if cfg.estimator is not None and cfg.estimator.observer:  # the observer's choice: F_c cancels d_hat or not
            s.gains.compensate = int(cfg.estimator.compensate)
        traj = self.trajectory(cfg.trajectory)
        s.traj = traj[0]
        self._own(s, traj)
        s.d = list(cfg.disturbance)
        s.thrust_max = cfg.thrust_max
        s.torque_max = list(cfg.torque_max)
        s.stop_on_slack = int(cfg.stop_on_slack)
        self._flight(s.flight, cfg)
        return s

    def _flight(self, f: CData, cfg: SimConfig) -> None:
        """The usps_flight fields of a validated SimConfig (left zero, the ideal loop, where it sets nothing):
        each on table's settings that C takes as they are (spec.SETTINGS' c), then the derived fields
        (spec.FLIGHT_DERIVED)."""
        for table in spec.SETTING_TABLES:
            values = getattr(cfg, table)
            if values is None:
                continue
            for setting in spec.settings_of(table):
                if setting.c is not None:
                    v = getattr(values, setting.key)
                    v = (setting.choices.index(v) if setting.kind == "choice" else list(v) if setting.kind == "vector"
                         else v)
                    struct, _, name = setting.c.rpartition(".")
                    setattr(getattr(f, struct) if struct else f, name, v)
        f.control_period = cfg.loop.period
        if cfg.controller_model is not None:
            f.controller_model = 1
            f.controller_params = self.params(cfg.controller_model)[0]
        f.disturbance_unknown = int(not cfg.disturbance_known)
        if cfg.wind is not None:
            f.turbulence = cfg.wind.sigma
        if cfg.drag is not None:
            f.drag = list(cfg.drag.coefficients)
        if cfg.noise is not None:
            f.noise = cfg.noise.sigmas(cfg.gains.has_payload)
        f.stream = cfg.stream
        f.uncontrolled = int(cfg.uncontrolled)
        f.actuators = int(cfg.actuators is not None)
        if cfg.sensors is not None:
            f.imu_period = cfg.sensors.imu_period
        if cfg.estimator is not None and cfg.estimator.ekf:
            f.swing_gate = cfg.estimator.gates()
            f.swing_tension_min = spec.SWING_TAUT_FRACTION * cfg.params.m_p * cfg.params.g

    # --- controller and simulator ---------------------------------------------------
    # Every array is converted, then its shape checked against the size the C code reads or writes
    # before the call: a wrong length is an error naming the argument, never an out-of-bounds access.

    def _state_size(self, gains: Gains) -> int:
        return spec.N_PAYLOAD_STATE if gains.has_payload else spec.N_UAV_STATE

    def control(self, params: Params, gains: Gains, x: npt.ArrayLike, qd_derivs: npt.ArrayLike,
                psi: npt.ArrayLike = (0.0, 0.0, 0.0), chibar: npt.ArrayLike = (0.0, 0.0, 0.0),
                d: npt.ArrayLike = (0.0, 0.0, 0.0), limits: flight.Limits | None = None) -> tuple[int, Outputs]:
        """One controller step on the plant state x; returns (status, {output name: array}).

        The argument order of ``reference.control``. qd_derivs: q_d and its 4 derivatives (5×3);
        psi: (ψ_c, ψ̇_c, ψ̈_c); chibar: the PID integrator (UAV controllers); d: known disturbance on q̈;
        limits: [limits] of the force command (None: the paper's controller).
        """
        return self._cascade("control", params, gains, x, qd_derivs, psi, chibar, d, limits)

    def _cascade(self, kind: str, params: Params, gains: Gains, x: npt.ArrayLike, qd_derivs: npt.ArrayLike,
                 psi: npt.ArrayLike, chibar: npt.ArrayLike, d: npt.ArrayLike,
                 limits: flight.Limits | None = None) -> tuple[int, Outputs]:
        """usps_<kind>_payload or usps_<kind>_uav (kind: control, the whole step, or command, the position loop)
        on checked arrays; the outputs of its usps_<kind> struct by name."""
        buf = self.ffi.from_buffer
        _require(params, Params, "params")
        _require(gains, Gains, "gains")
        xs = _array("x", x, (self._state_size(gains),), self.dtype)
        cb = _array("chibar", chibar, (spec.N_CHIBAR,), self.dtype)
        ds = _array("d", d, (3,), self.dtype)
        out = self.ffi.new(f"usps_{kind}*")
        p, k, r = self.params(params), self.gains(gains, limits), self.reference(qd_derivs, psi)
        if gains.has_payload:
            status = getattr(self.lib, f"usps_{kind}_payload")(p, k, r, buf("usps_real[]", xs), buf("usps_real[]", ds),
                                                               out)
        else:
            status = getattr(self.lib, f"usps_{kind}_uav")(p, k, r, buf("usps_real[]", xs), buf("usps_real[]", cb),
                                                           buf("usps_real[]", ds), out)
        return status, self._unpack(out, f"usps_{kind}")

    def _control_fields(self, struct: str = "usps_control") -> list[tuple[str, int]]:
        return [(f[0], f[1].type.length if f[1].type.kind == "array" else 1) for f in self.ffi.typeof(struct).fields]

    def _unpack(self, obj: CData, struct: str) -> Outputs:
        return {name: np.array(self.ffi.unpack(getattr(obj, name), n) if n > 1 else [getattr(obj, name)], float)
                for name, n in self._control_fields(struct)}

    def command(self, params: Params, gains: Gains, x: npt.ArrayLike, qd_derivs: npt.ArrayLike,
                psi: npt.ArrayLike = (0.0, 0.0, 0.0), chibar: npt.ArrayLike = (0.0, 0.0, 0.0),
                d: npt.ArrayLike = (0.0, 0.0, 0.0), limits: flight.Limits | None = None) -> tuple[int, Outputs]:
        """The position loop alone (usps_command_*): (status, {Fc, F, theta_c, dtheta_c, ddtheta_c, dchibar,
        limited})."""
        return self._cascade("command", params, gains, x, qd_derivs, psi, chibar, d, limits)

    def attitude(self, params: Params, gains: Gains, Theta: npt.ArrayLike, omega: npt.ArrayLike,
                 command: dict) -> tuple[int, Outputs]:
        """The attitude loop alone (usps_attitude) on the latest position-loop command (a dict as command()
        returns): (status, {tau_hat, tau})."""
        _require(params, Params, "params")
        _require(gains, Gains, "gains")
        Theta = _array("Theta", Theta, (3,), self.dtype)
        omega = _array("omega", omega, (3,), self.dtype)
        cmd = self.ffi.new("usps_command*")
        for name, n in self._control_fields("usps_command"):
            if not isinstance(command, dict) or name not in command:
                raise UspsError("command", f"must be a dict with {name} (as command() returns)")
            value = _array(f"command[{name!r}]", np.atleast_1d(command[name]), (n,), np.float64)
            if n > 1:
                getattr(cmd, name)[0:n] = list(value)
            else:
                setattr(cmd, name, float(value[0]))
        out = self.ffi.new("usps_torque*")
        f = self.ffi.from_buffer
        status = self.lib.usps_attitude(self.params(params), self.gains(gains), f("usps_real[]", Theta),
                                        f("usps_real[]", omega), cmd, out)
        return status, self._unpack(out, "usps_torque")

    def integrator_step(self, chibar: npt.ArrayLike, dchibar: npt.ArrayLike, dt: float,
                        limit: npt.ArrayLike | None = None) -> tuple[int, np.ndarray]:
        """usps_integrator_step: (status, chibar after one step of dt, clamped to ±limit per axis)."""
        after = _array("chibar", chibar, (spec.N_CHIBAR,), self.dtype).copy()
        rate = _array("dchibar", dchibar, (spec.N_CHIBAR,), self.dtype)
        f = self.ffi.from_buffer
        lim = self.ffi.NULL if limit is None else f("usps_real[]", _array("limit", limit, (spec.N_CHIBAR,), self.dtype))
        status = self.lib.usps_integrator_step(f("usps_real[]", after), f("usps_real[]", rate), _number("dt", dt), lim)
        return status, after.astype(float)

    def integrator_rate(self, dchibar: npt.ArrayLike, limited: float, saturated: int = 0) -> tuple[int, np.ndarray]:
        """usps_integrator_rate: (status, (31)'s integrator rate with anti-windup) for a command's dchibar and
        limited (usps.spec.LIMITED_BITS) and the allocation's USPS_ALLOC_* bits."""
        rate = _array("dchibar", dchibar, (spec.N_CHIBAR,), self.dtype).copy()
        if isinstance(saturated, bool) or not isinstance(saturated, int):
            raise UspsError("saturated", f"must be a whole number (USPS_ALLOC_* bits), got {short(saturated)}")
        f = self.ffi.from_buffer
        status = self.lib.usps_integrator_rate(f("usps_real[]", rate), _number("limited", limited), saturated,
                                               f("usps_real[]", rate))
        return status, rate.astype(float)

    def derivative(self, cfg: SimConfig, t: float, x: npt.ArrayLike) -> tuple[int, np.ndarray, np.ndarray]:
        """usps_sim_derivative: (status, x', log row) at the simulator state x (plant, then χ̄)."""
        _require(cfg, SimConfig, "cfg")
        s = self.sim_config(cfg)
        x = _array("x", x, (len(cfg.state_names),), self.dtype)
        xdot = np.zeros_like(x)
        log = np.zeros(spec.N_LOG, dtype=self.dtype)
        f = self.ffi.from_buffer
        status = self.lib.usps_sim_derivative(s, _number("t", t), f("usps_real[]", x), f("usps_real[]", xdot),
                                              f("usps_real[]", log))
        return status, xdot.astype(float), log.astype(float)

    def run(self, cfg: SimConfig, x0: npt.ArrayLike, dt: float, n_steps: int,
            every: int = 1, external: tuple[CData, CData] | None = None) -> tuple[int, int, np.ndarray, np.ndarray]:
        """usps_sim_run: returns (status, stop_step, x_log[n_samples, n_x], aux_log[n_samples, N_LOG]).

        A run that leaves the model's domain is an outcome (its status is returned, with the samples before
        it); arguments the C refuses before integrating raise CError, as in ``batch``. external: the (step,
        applied) callbacks of a flight controller outside the simulator (usps_external_controller; usps.pil).
        """
        return self._run(cfg, x0, dt, n_steps, every, external, False)[:4]

    def run_events(self, cfg: SimConfig, x0: npt.ArrayLike, dt: float, n_steps: int,
                   every: int = 1) -> tuple[int, int, np.ndarray, np.ndarray, list[dict]]:
        """usps_sim_run_events: ``run``'s (status, stop_step, x_log, aux_log) and the hybrid tether's events, each
        {"t" (s), "kind" (spec.TETHER_EVENTS), "energy_lost" (J)}."""
        return self._run(cfg, x0, dt, n_steps, every, None, True)

    def _run(self, cfg: SimConfig, x0: npt.ArrayLike, dt: float, n_steps: int, every: int,
             external: tuple[CData, CData] | None, with_events: bool) -> tuple[int, int, np.ndarray, np.ndarray,
                                                                                list[dict]]:
        _require(cfg, SimConfig, "cfg")
        s = self.sim_config(cfg)
        if external is not None:
            s.external.step, s.external.applied = external
        x0 = _array("x0", x0, (len(cfg.state_names),), self.dtype)
        n_steps, every = _count("n_steps", n_steps, 0), _count("every", every, 1)
        capacity = n_steps // every + 1
        x_log = np.zeros((capacity, x0.size), dtype=self.dtype)
        aux_log = np.zeros((capacity, spec.N_LOG), dtype=self.dtype)
        n_samples, stop_step, n_events = self.ffi.new("int*"), self.ffi.new("int*"), self.ffi.new("int*")
        room = min(4 * n_steps + 16, EVENT_CAPACITY) if with_events else 0
        events = self.ffi.new("usps_tether_event[]", room) if room else self.ffi.NULL
        f = self.ffi.from_buffer
        status = self.lib.usps_sim_run_events(s, f("usps_real[]", x0), _number("dt", dt), n_steps, every,
                                              f("usps_real[]", x_log), f("usps_real[]", aux_log), n_samples,
                                              stop_step, events, room, n_events)
        if status in _CALL_ERRORS:
            raise CError(status, "usps_sim_run")
        if n_events[0] > room and with_events:
            raise UspsError("tether.slack", f"the run had {n_events[0]} tether events, more than the {room} it keeps")
        listed = [{"t": float(events[i].t), "kind": spec.TETHER_EVENTS[events[i].kind],
                   "energy_lost": float(events[i].energy_lost)} for i in range(min(n_events[0], room))]
        n = n_samples[0]
        return status, stop_step[0], x_log[:n].astype(float), aux_log[:n].astype(float), listed

    def sim_start(self, cfg: SimConfig, x0: npt.ArrayLike, dt: float) -> tuple[int, Any]:
        """usps_sim_start: (status, run) with run = (the usps_sim_state, the usps_sim_config it reads, n_x)."""
        _require(cfg, SimConfig, "cfg")
        s, state = self.sim_config(cfg), self.ffi.new("usps_sim_state*")
        x0 = _array("x0", x0, (len(cfg.state_names),), self.dtype)
        status = self.lib.usps_sim_start(state, s, self.ffi.from_buffer("usps_real[]", x0), _number("dt", dt))
        return status, (state, s, x0.size)

    def sim_advance(self, run: Any, n_steps: int) -> tuple[int, np.ndarray, np.ndarray, float]:
        """usps_sim_advance: (status, x[n_x], aux[N_LOG], t) after n_steps more steps."""
        state, _, n_x = run
        x, aux, t = np.zeros(n_x, dtype=self.dtype), np.zeros(spec.N_LOG, dtype=self.dtype), self.ffi.new("usps_real*")
        f = self.ffi.from_buffer
        status = self.lib.usps_sim_advance(state, _count("n_steps", n_steps, 0), f("usps_real[]", x),
                                           f("usps_real[]", aux), t)
        return status, x.astype(float), aux.astype(float), float(t[0])

    def batch(self, cfgs: Sequence[SimConfig], x0: npt.ArrayLike, dt: float, n_steps: int,
              settle_tol: float = 0.02) -> dict[str, np.ndarray]:
        """usps_sim_batch over the rows of x0 with one config or one per row; returns a dict of arrays.

        Per-run outcomes are in "status"; arguments the C refuses before integrating raise CError.
        """
        cfgs = list(cfgs)
        if not cfgs:
            raise UspsError("cfgs", "must hold at least one SimConfig")
        for i, c in enumerate(cfgs):
            _require(c, SimConfig, f"cfgs[{i}]")
        n_x = len(cfgs[0].state_names)
        if any(len(c.state_names) != n_x for c in cfgs):
            raise UspsError("cfgs", "must all drive the same plant (payload or UAV)")
        x0 = np.atleast_2d(_array("x0", x0, None, self.dtype))
        if x0.ndim != 2 or x0.shape[1] != n_x:
            raise UspsError("x0", f"must have shape (n_runs, {n_x}), got {x0.shape}")
        n_runs = x0.shape[0]
        if len(cfgs) not in (1, n_runs):
            raise UspsError("cfgs", f"must hold 1 or n_runs = {n_runs} configs, got {len(cfgs)}")
        arr = self.ffi.new("usps_sim_config[]", len(cfgs))
        for i, c in enumerate(cfgs):
            one = self.sim_config(c)
            arr[i] = one[0]
            self._own(arr, one)
        out: dict[str, np.ndarray] = {"x_final": np.zeros((n_runs, n_x), dtype=self.dtype),
                                      "status": np.zeros(n_runs, dtype=np.intc),
               "stop_step": np.zeros(n_runs, dtype=np.intc), "max_swing": np.zeros(n_runs, dtype=self.dtype),
               "min_tension": np.zeros(n_runs, dtype=self.dtype), "t_settle": np.zeros(n_runs, dtype=self.dtype)}
        f = self.ffi.from_buffer
        rc = self.lib.usps_sim_batch(
            arr, len(cfgs), f("usps_real[]", x0), n_runs, _number("dt", dt), _count("n_steps", n_steps, 0),
            _number("settle_tol", settle_tol), f("usps_real[]", out["x_final"]),
            f("int[]", out["status"]), f("int[]", out["stop_step"]), f("usps_real[]", out["max_swing"]),
            f("usps_real[]", out["min_tension"]), f("usps_real[]", out["t_settle"]))
        if rc != 0:
            raise CError(rc, "usps_sim_batch")
        return out

    # --- actuator layer ---------------------------------------------------------------

    def quad(self, arm_length: float, yaw_coefficient: float, rotor_thrust_max: float) -> CData:
        """A usps_quad struct (m, m, N); the C checks it (usps_quad_check)."""
        s = self.ffi.new("usps_quad*")
        for name, v in zip(spec.QUAD, (arm_length, yaw_coefficient, rotor_thrust_max)):
            setattr(s, name, _number(name, v))
        return s

    def allocate(self, quad: CData, F: float, tau: npt.ArrayLike) -> tuple[int, dict[str, Any]]:
        """usps_allocate: (status, {"thrust", "normalized", "F", "tau", "saturated"})."""
        out = self.ffi.new("usps_rotors*")
        tau = _array("tau", tau, (3,), self.dtype)
        status = self.lib.usps_allocate(quad, _number("F", F), self.ffi.from_buffer("usps_real[]", tau), out)
        n = spec.N_ROTORS
        return status, {"thrust": np.array(self.ffi.unpack(out.thrust, n), float),
                        "normalized": np.array(self.ffi.unpack(out.normalized, n), float), "F": float(out.F),
                        "tau": np.array(self.ffi.unpack(out.tau, 3), float), "saturated": int(out.saturated)}

    def wrench_of(self, quad: CData, thrust: npt.ArrayLike) -> tuple[int, float, np.ndarray]:
        """usps_wrench_of: (status, F, tau[3]) of rotor thrusts."""
        thrust = _array("thrust", thrust, (spec.N_ROTORS,), self.dtype)
        F, tau = self.ffi.new("usps_real*"), np.zeros(3, dtype=self.dtype)
        status = self.lib.usps_wrench_of(quad, self.ffi.from_buffer("usps_real[]", thrust), F,
                                         self.ffi.from_buffer("usps_real[]", tau))
        return status, float(F[0]), tau.astype(float)

    # --- PX4's conventions (usps_px4_*) ------------------------------------------------

    def px4_setpoints(self, quad: CData, F: float, tau: npt.ArrayLike) -> tuple[int, np.ndarray, np.ndarray]:
        """usps_px4_setpoints: (status, thrust[3], torque[3]) in PX4's normalised FRD units."""
        tau = _array("tau", tau, (3,), self.dtype)
        thrust, torque = np.zeros(3, dtype=self.dtype), np.zeros(3, dtype=self.dtype)
        status = self.lib.usps_px4_setpoints(quad, _number("F", F), self.ffi.from_buffer("usps_real[]", tau),
                                             self.ffi.from_buffer("usps_real[]", thrust),
                                             self.ffi.from_buffer("usps_real[]", torque))
        return status, thrust.astype(float), torque.astype(float)

    def px4_motors(self, quad: CData, thrust_model_factor: float, F: float, tau: npt.ArrayLike
                   ) -> tuple[int, np.ndarray]:
        """usps_px4_motors: (status, ActuatorMotors.control[0..3])."""
        tau = _array("tau", tau, (3,), self.dtype)
        control = np.zeros(spec.N_ROTORS, dtype=self.dtype)
        status = self.lib.usps_px4_motors(quad, _number("thrust_model_factor", thrust_model_factor),
                                          _number("F", F), self.ffi.from_buffer("usps_real[]", tau),
                                          self.ffi.from_buffer("usps_real[]", control))
        return status, control.astype(float)

    def px4_state(self, position_ned: npt.ArrayLike, velocity_ned: npt.ArrayLike, q: npt.ArrayLike,
                  angular_velocity: npt.ArrayLike) -> tuple[int, np.ndarray]:
        """usps_px4_state: (status, the 12 UAV states)."""
        args = [_array(name, v, (n,), self.dtype) for name, v, n in
                (("position_ned", position_ned, 3), ("velocity_ned", velocity_ned, 3), ("q", q, 4),
                 ("angular_velocity", angular_velocity, 3))]
        x = np.zeros(spec.N_UAV_STATE, dtype=self.dtype)
        status = self.lib.usps_px4_state(*(self.ffi.from_buffer("usps_real[]", a) for a in args),
                                         self.ffi.from_buffer("usps_real[]", x))
        return status, x.astype(float)


# statuses the simulator returns before integrating anything: errors of the call, not outcomes of a run
_CALL_ERRORS = {spec.STATUS_CODE[n] for n in ("USPS_E_NULL", "USPS_E_PARAM", "USPS_E_GAIN", "USPS_E_CONFIG")}


_KEEP = 256  # waypoint tables cached per Lib
EVENT_CAPACITY = 1 << 16  # the most tether events one run lists


def _require(value: object, cls: type, name: str) -> None:
    if not isinstance(value, cls):
        raise UspsError(name, f"must be a {cls.__name__}, got {type(value).__name__}")


def as_array(name: str, value: object, dtype: npt.DTypeLike = np.float64) -> np.ndarray:
    """Any array-like of real numbers as a C-contiguous array of dtype, or UspsError naming the argument.

    Object, string and boolean arrays are refused rather than converted (None would become NaN)."""
    try:
        a = np.asarray(value)
        if a.dtype.kind not in "iuf":
            raise TypeError
        return np.ascontiguousarray(a, dtype=dtype)
    except (TypeError, ValueError, OverflowError):
        raise UspsError(name, f"must be an array of real numbers, got {short(value)}") from None


def _array(name: str, value: object, shape: tuple[int, ...] | None, dtype: npt.DTypeLike) -> np.ndarray:
    """value as a C-contiguous array of dtype with exactly this shape (None: any), or UspsError."""
    a = as_array(name, value, dtype)
    if shape is not None and a.shape != shape:
        raise UspsError(name, f"must have shape {shape}, got {a.shape}")
    return a


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise UspsError(name, f"must be a number, got {type(value).__name__}")
    return float(value)


def _count(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not minimum <= value < 2**31:
        raise UspsError(name, f"must be a whole number in [{minimum}, 2^31)")
    return int(value)


_LIBS: dict[str, Lib] = {}


def lib(precision: str = "double") -> Lib:
    """The shared Lib of one precision ("double" or "single")."""
    if _precision(precision) not in _LIBS:
        _LIBS[precision] = Lib(precision)
    return _LIBS[precision]
