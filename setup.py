"""Builds the C extensions from generated/ at `pip install .` (cffi API mode); metadata is in pyproject.toml."""

from setuptools import setup

setup(cffi_modules=["src/usps/core/_build_ffi.py:ffi_double", "src/usps/core/_build_ffi.py:ffi_single"])
