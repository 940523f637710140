"""Names for what the derivation passes around. SymPy and CasADi expressions carry no static types worth checking,
so these say what a value is for a reader, and are Any for mypy."""

from typing import Any

Sym = Any  # a SymPy expression or matrix
SX = Any  # a CasADi SX expression or matrix
Function = Any  # a casadi.Function
Value = Any  # a SymPy or a CasADi value: derive/equations.py is written once for both backends
Backend = Any  # derive/equations.py's SYMPY or CASADI
