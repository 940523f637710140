"""NumPy-level access to the generated C (cffi API mode, built by `pip install .`).

`precision="double"` uses usps._cusps, `"single"` usps._cusps_single (the -DUSPS_SINGLE_PRECISION build).
The C calls release the GIL (cffi does so for every call), so batches can run on several threads.
"""

import numpy as np

from usps import layout
from usps.config import UspsError


def _module(precision):
    if precision == "double":
        from usps import _cusps as m
    elif precision == "single":
        from usps import _cusps_single as m
    else:
        raise UspsError("precision", "must be 'double' or 'single'")
    return m


class CError(RuntimeError):
    """A status code other than USPS_OK from the generated C."""

    def __init__(self, status, where=""):
        self.status = status
        self.name = layout.STATUS[status][0] if 0 <= status < len(layout.STATUS) else str(status)
        super().__init__(f"{where}: {self.name}: {status_message(status)}")


def status_message(status):
    return layout.STATUS[status][1] if 0 <= status < len(layout.STATUS) else "unknown status"


class Lib:
    def __init__(self, precision="double"):
        m = _module(precision)
        self.ffi, self.lib = m.ffi, m.lib
        self.dtype = np.float64 if precision == "double" else np.float32
        self.precision = precision
        self._casadi = {}

    # --- CasADi-convention functions (dynamics) ---------------------------------------

    def _casadi_signature(self, name):
        sig = self._casadi.get(name)
        if sig is None:
            lib = self.lib
            n_in, n_out = getattr(lib, f"{name}_n_in")(), getattr(lib, f"{name}_n_out")()
            shape = lambda s: (s[0], s[1])  # noqa: E731
            sig = ([shape(getattr(lib, f"{name}_sparsity_in")(i)) for i in range(n_in)],
                   [shape(getattr(lib, f"{name}_sparsity_out")(i)) for i in range(n_out)])
            self._casadi[name] = sig
        return sig

    def call(self, name, *inputs):
        """Evaluate a generated CasADi function; dense outputs, column-major in C, returned as NumPy."""
        shapes_in, shapes_out = self._casadi_signature(name)
        if len(inputs) != len(shapes_in):
            raise UspsError(name, f"takes {len(shapes_in)} inputs, got {len(inputs)}")
        ins = [np.ascontiguousarray(np.asarray(x, dtype=self.dtype).reshape(-1)) for x in inputs]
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

    def packed(self, name):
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

        def call(z):
            if z.size != n_in or z.dtype != dtype:
                raise UspsError(name, f"packed input must be a {self.precision} array of {n_in} entries")
            call_packed(fn, from_buffer("usps_real[]", z), offsets, n_args, out_c)
            return view

        call.n_in = n_in
        return call

    # --- structs ----------------------------------------------------------------------

    def params(self, p):
        s = self.ffi.new("usps_params*")
        s.m_q, s.m_p, s.l, s.g = p.m_q, p.m_p, p.l, p.g
        s.J = list(p.J)
        return s

    def gains(self, k):
        s = self.ffi.new("usps_gains*")
        s.controller = k.equation
        s.saturation = layout.SATURATIONS.index(k.saturation)
        for name in layout.GAIN_VECTORS:
            setattr(s, name, list(getattr(k, name)))
        s.alpha, s.sat_level = k.alpha, k.sat_level
        return s

    def reference(self, qd_derivs, psi=(0.0, 0.0, 0.0)):
        """qd_derivs: 5×3 (q_d and its derivatives to 4th order)."""
        s = self.ffi.new("usps_reference*")
        for name, row in zip(layout.REFERENCE, np.asarray(qd_derivs, dtype=float)):
            setattr(s, name, list(row))
        s.psi_c, s.dpsi_c, s.ddpsi_c = psi
        return s

    def sim_config(self, cfg):
        s = self.ffi.new("usps_sim_config*")
        s.params = self.params(cfg.params)[0]
        s.gains = self.gains(cfg.gains)[0]
        t = cfg.trajectory
        for name in ("center", "amplitude", "omega", "phase", "velocity"):
            setattr(s.traj, name, list(getattr(t, name)))
        s.traj.psi0, s.traj.psi_rate = t.psi0, t.psi_rate
        s.d = list(cfg.disturbance)
        s.thrust_max = cfg.thrust_max
        s.torque_max = list(cfg.torque_max)
        s.stop_on_slack = int(cfg.stop_on_slack)
        return s

    # --- controller and simulator ---------------------------------------------------

    def control(self, params, gains, qd_derivs, x, chibar=(0.0, 0.0, 0.0), psi=(0.0, 0.0, 0.0), d=(0.0, 0.0, 0.0)):
        """One controller step; returns (status, dict of outputs)."""
        ffi = self.ffi
        x = np.ascontiguousarray(x, dtype=self.dtype)
        chibar = np.ascontiguousarray(chibar, dtype=self.dtype)
        db = ffi.from_buffer("usps_real[]", np.ascontiguousarray(d, dtype=self.dtype))
        out = ffi.new("usps_control*")
        p, k, r = self.params(params), self.gains(gains), self.reference(qd_derivs, psi)
        xb = ffi.from_buffer("usps_real[]", x)
        if gains.has_payload:
            status = self.lib.usps_control_payload(p, k, r, xb, db, out)
        else:
            status = self.lib.usps_control_uav(p, k, r, xb, ffi.from_buffer("usps_real[]", chibar), db, out)
        values = {name: np.array(ffi.unpack(getattr(out, name), n) if n > 1 else [getattr(out, name)], float)
                  for name, n in self._control_fields()}
        return status, values

    def _control_fields(self):
        return [(f[0], f[1].type.length if f[1].type.kind == "array" else 1) for f in self.ffi.typeof("usps_control").fields]

    def derivative(self, cfg, t, x):
        s = self.sim_config(cfg)
        x = np.ascontiguousarray(x, dtype=self.dtype)
        xdot = np.zeros_like(x)
        log = np.zeros(layout.N_LOG, dtype=self.dtype)
        f = self.ffi.from_buffer
        status = self.lib.usps_sim_derivative(s, t, f("usps_real[]", x), f("usps_real[]", xdot), f("usps_real[]", log))
        return status, xdot.astype(float), log.astype(float)

    def run(self, cfg, x0, dt, n_steps, every=1):
        """usps_sim_run: returns (status, stop_step, x_log[n_samples, n_x], aux_log[n_samples, N_LOG])."""
        s = self.sim_config(cfg)
        n_x = self.lib.usps_sim_state_size(cfg.gains.equation)
        x0 = np.ascontiguousarray(x0, dtype=self.dtype)
        if x0.size != n_x:
            raise UspsError("x0", f"must have {n_x} entries, got {x0.size}")
        capacity = n_steps // every + 1
        x_log = np.zeros((capacity, n_x), dtype=self.dtype)
        aux_log = np.zeros((capacity, layout.N_LOG), dtype=self.dtype)
        n_samples, stop_step = self.ffi.new("int*"), self.ffi.new("int*")
        f = self.ffi.from_buffer
        status = self.lib.usps_sim_run(s, f("usps_real[]", x0), dt, n_steps, every, f("usps_real[]", x_log),
                                       f("usps_real[]", aux_log), n_samples, stop_step)
        n = n_samples[0]
        return status, stop_step[0], x_log[:n].astype(float), aux_log[:n].astype(float)

    def batch(self, cfgs, x0, dt, n_steps, settle_tol=0.02):
        """usps_sim_batch over rows of x0 with one config or one per row; returns a dict of arrays."""
        cfgs = list(cfgs)
        x0 = np.ascontiguousarray(np.atleast_2d(x0), dtype=self.dtype)
        n_runs, n_x = x0.shape
        arr = self.ffi.new("usps_sim_config[]", len(cfgs))
        for i, c in enumerate(cfgs):
            arr[i] = self.sim_config(c)[0]
        out = {"x_final": np.zeros((n_runs, n_x), dtype=self.dtype), "status": np.zeros(n_runs, dtype=np.intc),
               "stop_step": np.zeros(n_runs, dtype=np.intc), "max_swing": np.zeros(n_runs, dtype=self.dtype),
               "min_tension": np.zeros(n_runs, dtype=self.dtype), "t_settle": np.zeros(n_runs, dtype=self.dtype)}
        f = self.ffi.from_buffer
        rc = self.lib.usps_sim_batch(
            arr, len(cfgs), f("usps_real[]", x0), n_runs, dt, n_steps, settle_tol, f("usps_real[]", out["x_final"]),
            f("int[]", out["status"]), f("int[]", out["stop_step"]), f("usps_real[]", out["max_swing"]),
            f("usps_real[]", out["min_tension"]), f("usps_real[]", out["t_settle"]))
        if rc != 0:
            raise CError(rc, "usps_sim_batch")
        return out


_LIBS = {}


def lib(precision="double"):
    if precision not in _LIBS:
        _LIBS[precision] = Lib(precision)
    return _LIBS[precision]
