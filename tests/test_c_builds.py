"""Every generated file builds warning-free with the promised strict flags, in double and single precision."""

import pathlib
import shutil
import subprocess

import pytest

from tests.cbuild import GENERATED, STRICT

SOURCES = sorted(p.name for p in GENERATED.glob("*.c"))
# clang comes with `make test`'s Debian tools; gcc is always there
COMPILERS = ["gcc", pytest.param("clang", marks=pytest.mark.toolchain)]


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("single", [False, True], ids=["double", "single"])
def test_strict_host_build(tmp_path, cc, single):
    flags = STRICT + ["-O2", "-c", f"-I{GENERATED}"] + (["-DUSPS_SINGLE_PRECISION"] if single else [])
    for src in SOURCES:
        r = subprocess.run([cc, *flags, str(GENERATED / src), "-o", str(tmp_path / (src + ".o"))],
                           capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr.strip(), f"{cc} {src}:\n{r.stderr}"


def test_headers_compile_as_cpp(tmp_path):
    if not shutil.which("g++"):
        pytest.skip("no g++")
    src = tmp_path / "t.cpp"
    src.write_text("".join(f'#include "{h.name}"\n' for h in sorted(GENERATED.glob("*.h"))) + "int main() { return 0; }\n")
    r = subprocess.run(["g++", "-Wall", "-Wextra", "-Werror", f"-I{GENERATED}", "-c", str(src), "-o",
                        str(tmp_path / "t.o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_no_double_in_single_precision_objects(tmp_path):
    """With USPS_SINGLE_PRECISION no double-precision libm call or conversion is left in the code."""
    for src in SOURCES:
        asm = tmp_path / (src + ".s")
        subprocess.run(["gcc", *STRICT, "-O2", "-S", "-DUSPS_SINGLE_PRECISION", f"-I{GENERATED}",
                        str(GENERATED / src), "-o", str(asm)], check=True)
        text = asm.read_text()
        for bad in ("cvtss2sd", "cvtsd2ss", "mulsd", "addsd", "divsd", "call\tsin\n", "call\tcos\n", "call\tsqrt\n"):
            assert bad not in text, f"{src}: {bad.strip()} in single precision"
