"""Every generated file builds warning-free with the promised strict flags, in double and single precision."""

import shutil
import subprocess

import pytest

from tests.cbuild import CSRC, GENERATED, ROOT, STRICT

SOURCES = sorted(p.name for p in GENERATED.glob("*.c"))
# clang comes with `make test`'s Debian tools; gcc is always there
COMPILERS = ["gcc", pytest.param("clang", marks=[pytest.mark.toolchain, pytest.mark.slow])]


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("single", [False, True], ids=["double", "single"])
def test_strict_host_build(tmp_path, cc, single):
    flags = STRICT + ["-O2", "-c", f"-I{GENERATED}"] + (["-DUSPS_SINGLE_PRECISION"] if single else [])
    # one compiler run for every source (objects land in tmp_path); a warning names its file in stderr
    r = subprocess.run([cc, *flags, *(str(GENERATED / src) for src in SOURCES)], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0 and not r.stderr.strip(), f"{cc}:\n{r.stderr[-4000:]}"
    assert {p.name for p in tmp_path.glob("*.o")} == {src[:-2] + ".o" for src in SOURCES}


def test_headers_compile_as_cpp(tmp_path):
    if not shutil.which("g++"):
        pytest.skip("no g++")
    src = tmp_path / "t.cpp"
    includes = "".join(f'#include "{h.name}"\n' for h in sorted(GENERATED.glob("*.h")))
    src.write_text(includes + "int main() { return 0; }\n")
    r = subprocess.run(["g++", "-Wall", "-Wextra", "-Werror", f"-I{GENERATED}", "-c", str(src), "-o",
                        str(tmp_path / "t.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_sources_compile_as_cpp_with_undefined_macros_refused(tmp_path):
    """A C++ firmware build compiles the generated sources as C++; -Wundef there caught CasADi's pre-C99 test of
    __STDC_VERSION__, which C++ does not define."""
    r = subprocess.run(["g++", "-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Wundef", "-Werror", "-O2", "-c",
                        f"-I{GENERATED}", *(str(GENERATED / src) for src in SOURCES)], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr[-4000:]


@pytest.mark.slow
def test_no_double_in_single_precision_objects(tmp_path):
    """With USPS_SINGLE_PRECISION no double-precision libm call or conversion is left in the code."""
    for src in SOURCES:
        asm = tmp_path / (src + ".s")
        subprocess.run(["gcc", *STRICT, "-O2", "-S", "-DUSPS_SINGLE_PRECISION", f"-I{GENERATED}",
                        str(GENERATED / src), "-o", str(asm)], check=True)
        text = asm.read_text()
        for bad in ("cvtss2sd", "cvtsd2ss", "mulsd", "addsd", "divsd", "call\tsin\n", "call\tcos\n", "call\tsqrt\n"):
            assert bad not in text, f"{src}: {bad.strip()} in single precision"


def readme_tick_example():
    """The per-tick example of the firmware guide."""
    text = (GENERATED.parent / "docs" / "firmware.md").read_text()
    start = text.index("```c", text.index("Per control tick")) + len("```c")
    return text[start:text.index("```", start)]


@pytest.mark.parametrize("lang", ["c99", "c++17"])
def test_the_firmware_guides_per_tick_example_compiles(tmp_path, lang):
    cpp = lang.startswith("c++")
    src = tmp_path / ("tick.cpp" if cpp else "tick.c")
    src.write_text(readme_tick_example())
    # the project's strict flags, but for -Wmissing-prototypes: the example is the caller's code, whose
    # header would declare control_tick
    cmd = (["g++", f"-std={lang}", "-Wall", "-Wextra", "-Wpedantic", "-Werror"] if cpp else
           ["gcc", *[f for f in STRICT if f not in ("-std=c99", "-Wmissing-prototypes")], f"-std={lang}"])
    r = subprocess.run([*cmd, f"-I{GENERATED}", "-c", str(src), "-o", str(tmp_path / "tick.o")], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr


# what the compiler and the platform define; everything else with a reserved spelling would be ours
PLATFORM = {"__cplusplus", "__FAST_MATH__", "__FINITE_MATH_ONLY__", "__GNUC__", "__STDC_VERSION__", "__WIN32__",
            "__CYGWIN__", "_WIN32", "__attribute__", "__declspec",
            # how GCC and Clang say that the FPU has a single-precision fma (usps_real.h)
            "__FP_FAST_FMAF", "__ARM_FEATURE_FMA", "__ARM_FP"}


def test_generated_code_uses_no_reserved_identifiers():
    """C and C++ reserve names with a double underscore, or an underscore and a capital."""
    import re

    found = set()
    for path in GENERATED.iterdir():
        if path.suffix in (".c", ".h"):
            found |= set(re.findall(r"\b(\w*__\w*|_[A-Z]\w*)\b", path.read_text()))
    assert found <= PLATFORM, sorted(found - PLATFORM)


@pytest.mark.parametrize("single", [False, True], ids=["double", "single"])
def test_runtime_compiles_from_csrc_against_the_generated_layout(tmp_path, single):
    """The hand-written runtime is plain C: it builds from csrc/runtime/ itself, before derive copies it."""
    runtime = CSRC / "runtime"
    sources = sorted(runtime.glob("*.c"))
    assert {p.name for p in sources} <= set(SOURCES)  # and derive ships each of them in generated/
    flags = STRICT + ["-O2", "-c", f"-I{runtime}", f"-I{GENERATED}"] + (["-DUSPS_SINGLE_PRECISION"] if single else [])
    for src in sources:
        r = subprocess.run(["gcc", *flags, str(src), "-o", str(tmp_path / (src.name + ".o"))], capture_output=True,
                           text=True)
        assert r.returncode == 0 and not r.stderr.strip(), f"{src.name}:\n{r.stderr}"


def test_templates_keep_only_generated_glue():
    """Hand-written C lives in csrc/runtime/; the C templates hold the spec-driven glue (at most 700 lines)."""
    lines = sum(len(p.read_text().splitlines()) for p in (ROOT / "derive" / "templates").glob("*.c.j2"))
    assert lines <= 700, lines


def test_every_public_header_states_the_frame_contract():
    for name in ("usps_types.h", "usps_controller.h", "usps_sim.h", "usps_actuators.h", "usps_estimators.h",
                 "usps_paper_config.h"):
        text = (GENERATED / name).read_text()
        for fact in ("world ENU (x east, y north, z up)", "body FLU (x forward", "ZYX Euler angles",
                     "psi from east counter-clockwise", "PX4's quad-X numbering"):
            assert fact in text, (name, fact)
