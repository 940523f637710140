"""cffi build script: the generated C compiled into usps._cusps (double) and usps._cusps_single (float).

The declarations come from the `usps-cdef` blocks of the generated headers themselves, and the CasADi
entry points from the dynamics header, so the binding never restates the C API.
"""

import pathlib
import re

from cffi import FFI

ROOT = pathlib.Path.cwd()  # setuptools runs build scripts from the project root
GENERATED = ROOT / "generated"
CSRC = ROOT / "csrc"
HEADERS = (GENERATED / "usps_types.h", GENERATED / "usps_controller.h", GENERATED / "usps_actuators.h",
           GENERATED / "usps_estimators.h", GENERATED / "usps_sim.h", CSRC / "usps_packed.h",
           CSRC / "usps_env_pool.h")
# every generated source: the dynamics, one file per controller kernel, the controller and the simulator
SOURCES = tuple(sorted(GENERATED.glob("*.c"))) + (CSRC / "usps_packed.c", CSRC / "usps_env_pool.c")
# the strict flags are enforced by the tests on the generated sources alone; cffi's glue is not pedantic-clean
# -O3: its vectorised loops (RK4's stages, the finite checks) make a vector env's frame 4-6 % faster; it does not
# reassociate, so every result is -O2's bit for bit (the goldens). -fno-semantic-interposition: nothing replaces
# the runtime's functions, so the simulator calls them directly and may inline them (another 2-4 %). Measured and
# dropped: -flto (slower in single), -fno-math-errno (no gain).
CFLAGS = ["-O3", "-fno-semantic-interposition"]
_CASADI_DECL = re.compile(r"^int (usps_\w+)\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
                          r"casadi_real\* w, int mem\);$", re.M)


def cdef_blocks() -> str:
    out = []
    for path in HEADERS:
        text = path.read_text()
        out += re.findall(r"/\* usps-cdef-begin \*/\n(.*?)/\* usps-cdef-end \*/", text, re.S)
    return "\n".join(out)


def casadi_functions() -> list[str]:
    """The dynamics functions: one header each, all of them included by usps_dynamics.h."""
    headers = re.findall(r'^#include "(usps_\w+\.h)"$', (GENERATED / "usps_dynamics.h").read_text(), re.M)
    return [f for h in headers for f in _CASADI_DECL.findall((GENERATED / h).read_text())]


def casadi_cdef() -> str:
    lines = []
    for f in casadi_functions():
        lines.append(f"int {f}(const usps_real** arg, usps_real** res, int* iw, usps_real* w, int mem);")
        lines.append(f"int {f}_n_in(void);")
        lines.append(f"int {f}_n_out(void);")
        lines.append(f"const int* {f}_sparsity_in(int i);")
        lines.append(f"const int* {f}_sparsity_out(int i);")
    return "\n".join(lines)


def make(module: str, real: str, defines: tuple[str, ...] = ()) -> FFI:
    ffi = FFI()
    casadi_fn = "typedef int (*usps_casadi_fn)(const usps_real** arg, usps_real** res, int* iw, usps_real* w, int mem);"
    # a run's layout is the runtime's (usps_run.h): the binding only allocates runs, so it takes their size from C
    run = "struct usps_sim_state { ...; };"
    ffi.cdef(f"typedef {real} usps_real;\n{casadi_fn}\n" + cdef_blocks() + f"\n{run}\n" + casadi_cdef())
    ffi.set_source(
        module,
        "".join(f'#include "{h}"\n' for h in ("usps_sim.h", "usps_actuators.h", "usps_estimators.h", "usps_dynamics.h",
                                               "usps_packed.h", "usps_env_pool.h")),
        sources=[str(s.relative_to(ROOT)) for s in SOURCES],
        include_dirs=[str(GENERATED.relative_to(ROOT)), str(CSRC.relative_to(ROOT))],
        define_macros=[(d, None) for d in defines],
        extra_compile_args=CFLAGS + ["-pthread"],
        extra_link_args=["-pthread"],
        libraries=["m"],
    )
    return ffi


ffi_double = make("usps._cusps", "double")
ffi_single = make("usps._cusps_single", "float", defines=("USPS_SINGLE_PRECISION",))

if __name__ == "__main__":
    ffi_double.compile(verbose=True)
