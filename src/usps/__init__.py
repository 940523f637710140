"""usps: UAV slung-payload dynamics and controllers, derived symbolically and generated as C.

The names a user needs are here (``usps.__all__``), each imported on first use, so that ``import usps`` stays light
(no matplotlib, pyarrow or compiled extension until a name needs it). The package is in layers, each importing only
those below it:

0. ``usps.spec`` (the declarative spec), ``usps.validate`` (``UspsError`` and the validators), ``usps.files``;
1. ``usps.settings``: the validated settings of a run (parameters, gains, references, the flight-like tables,
   scenarios); ``usps.convert``: another simulator's state to usps's and back;
2. ``usps.core``: the generated C and its bindings;
3. ``usps.sim``: ``simulate``, ``Controller`` and the independent NumPy reference;
4. ``usps.analysis``: metrics, the report, plots and sweeps;
5. ``usps.cli`` and ``usps.firmware``: the commands.
"""

from __future__ import annotations

import importlib
from typing import Any

from usps._version import __version__

# name: (module, attribute; None: the module itself)
_API = {
    "simulate": ("usps.sim.run", "simulate"),
    "Result": ("usps.sim.run", "Result"),
    "Controller": ("usps.sim.controller", "Controller"),
    "Waypoints": ("usps.settings.trajectory", "Waypoints"),
    "Trajectory": ("usps.settings.config", "Trajectory"),
    "Params": ("usps.settings.config", "Params"),
    "Gains": ("usps.settings.config", "Gains"),
    "SimConfig": ("usps.settings.config", "SimConfig"),
    "Scenario": ("usps.settings.scenarios", "Scenario"),
    "load_scenario": ("usps.settings.scenarios", "load"),
    "Loop": ("usps.settings.flight", "Loop"),
    "Wind": ("usps.settings.flight", "Wind"),
    "Drag": ("usps.settings.flight", "Drag"),
    "Noise": ("usps.settings.flight", "Noise"),
    "Actuators": ("usps.settings.flight", "Actuators"),
    "Estimator": ("usps.settings.flight", "Estimator"),
    "Limits": ("usps.settings.flight", "Limits"),
    "Commands": ("usps.settings.flight", "Commands"),
    "UspsError": ("usps.validate", "UspsError"),
    "CError": ("usps.core.bindings", "CError"),
    "sweep": ("usps.analysis.sweep", None),
    "spec": ("usps.spec", None),
    "convert": ("usps.convert", None),
    "px4": ("usps.px4", None),
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str) -> Any:
    try:
        module, attribute = _API[name]
    except KeyError:
        raise AttributeError(f"module 'usps' has no attribute {name!r}") from None
    value = importlib.import_module(module)
    return value if attribute is None else getattr(value, attribute)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
