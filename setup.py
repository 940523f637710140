"""Builds the C extensions from generated/ at `pip install .` (cffi API mode); metadata is in pyproject.toml.

The wheel also carries the C an integrator copies (`usps export-c DIR`): generated/'s sources and headers and
the firmware example, under usps/c/, so an installed package needs no checkout for it.
"""

import pathlib
import shutil
import sys

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "src"))
from usps.export_c import EXAMPLE  # noqa: E402  (the example's exported name, stated once)

EXPORTED = {**{p.name: p for p in sorted((ROOT / "generated").glob("*.[ch]"))},
            EXAMPLE: ROOT / "csrc" / "firmware" / "main.c"}


class BuildPyWithC(build_py):
    def run(self) -> None:
        super().run()
        target = pathlib.Path(self.build_lib) / "usps" / "c"
        target.mkdir(parents=True, exist_ok=True)
        for name, path in EXPORTED.items():
            shutil.copyfile(path, target / name)


setup(cffi_modules=["src/usps/core/_build_ffi.py:ffi_double", "src/usps/core/_build_ffi.py:ffi_single"],
      cmdclass={"build_py": BuildPyWithC})
