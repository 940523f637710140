"""The state/parameter layout, loaded from ``src/usps/layout.py`` (its one source of truth).

Loaded by path so that the derivation never imports the ``usps`` package itself
(whose bindings are built from the derivation's output).
"""

import importlib.util
import pathlib

_path = pathlib.Path(__file__).resolve().parents[1] / "src" / "usps" / "layout.py"
_spec = importlib.util.spec_from_file_location("_usps_layout", _path)
_module = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_module)

globals().update({k: v for k, v in vars(_module).items() if not k.startswith("_")})
SOURCE = _path
