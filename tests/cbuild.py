"""Compile generated C with the strict flags the project promises, and call it through ctypes.

Used by the tests that exercise generated code before/beside the Python bindings.
"""

import ctypes
import pathlib
import subprocess

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"
CSRC = ROOT / "csrc"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Werror"]


def compile_shared(out_dir, sources, single=False, cc="gcc", extra=()):
    out_dir = pathlib.Path(out_dir)
    lib = out_dir / ("libusps_single.so" if single else "libusps_double.so")
    cmd = [cc, *STRICT, "-O2", "-fPIC", "-shared", f"-I{GENERATED}", f"-I{CSRC}", *extra]
    if single:
        cmd.append("-DUSPS_SINGLE_PRECISION")
    cmd += [str(s) for s in sources] + ["-o", str(lib), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return lib


class CasadiLib:
    """Calls CasADi-convention functions f(arg, res, iw, w, mem) of a shared library."""

    def __init__(self, path, single=False):
        self.lib = ctypes.CDLL(str(path))
        self.ctype = ctypes.c_float if single else ctypes.c_double
        self.dtype = np.float32 if single else np.float64

    def _sizes(self, name, kind):
        n = getattr(self.lib, f"{name}_n_{kind}")()
        sp_fn = getattr(self.lib, f"{name}_sparsity_{kind}")
        sp_fn.restype = ctypes.POINTER(ctypes.c_int)
        shapes = []
        for i in range(n):
            s = sp_fn(i)
            shapes.append((s[0], s[1]))
        return shapes

    def __call__(self, name, *inputs):
        shapes_out = self._sizes(name, "out")
        ins = [np.ascontiguousarray(np.asarray(x, dtype=self.dtype).ravel(order="F")) for x in inputs]
        outs = [np.zeros(r * c, dtype=self.dtype) for r, c in shapes_out]
        P = ctypes.POINTER(self.ctype)
        arg = (P * max(len(ins), 1))(*[a.ctypes.data_as(P) for a in ins])
        res = (P * max(len(outs), 1))(*[o.ctypes.data_as(P) for o in outs])
        sz = [ctypes.c_int() for _ in range(4)]
        getattr(self.lib, f"{name}_work")(*[ctypes.byref(s) for s in sz])
        iw = (ctypes.c_int * max(sz[2].value, 1))()
        w = (self.ctype * max(sz[3].value, 1))()
        rc = getattr(self.lib, name)(arg, res, iw, w, 0)
        assert rc == 0
        result = [o.reshape((r, c), order="F").astype(np.float64) for o, (r, c) in zip(outs, shapes_out)]
        return [r[:, 0] if r.shape[1] == 1 else r for r in result]
