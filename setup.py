"""Builds the C extensions from generated/ at `pip install .` (cffi API mode); metadata is in pyproject.toml.

The wheel also carries the C an integrator copies (`usps export-c DIR`): generated/'s sources and headers and
the firmware example, under usps/c/, so an installed package needs no checkout for it.
"""

import pathlib
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = pathlib.Path(__file__).resolve().parent
EXPORTED = [*sorted((ROOT / "generated").glob("*.[ch]")), ROOT / "csrc" / "firmware" / "main.c"]


class BuildPyWithC(build_py):
    def run(self) -> None:
        super().run()
        target = pathlib.Path(self.build_lib) / "usps" / "c"
        target.mkdir(parents=True, exist_ok=True)
        for path in EXPORTED:
            shutil.copyfile(path, target / ("usps_firmware_example.c" if path.parent.name == "firmware" else path.name))


setup(cffi_modules=["src/usps/core/_build_ffi.py:ffi_double", "src/usps/core/_build_ffi.py:ffi_single"],
      cmdclass={"build_py": BuildPyWithC})
