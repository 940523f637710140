"""The SymPy/CasADi pipeline behind `make derive`.

The spec the derivation reads (``usps.spec``) is imported from this checkout's ``src/``, never from an
installed copy: what generated/ is made from must be the source tree its input hash covers.
"""

from __future__ import annotations

import pathlib
import sys

_SRC = str(pathlib.Path(__file__).resolve().parents[1] / "src")
# a process that already imported usps keeps it (the tests import the installed one, compiled extensions
# included, on purpose); the path is left alone then, so that processes it spawns (Dask workers) import the
# same package
if _SRC not in sys.path and "usps" not in sys.modules:
    sys.path.insert(0, _SRC)
