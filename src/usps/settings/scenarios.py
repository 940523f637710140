"""Scenarios: the paper's cases as TOML files (src/usps/settings/scenarios/*.toml), and user TOML files of the same
form; and every setting's one name (resolve, override)."""

from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass, field
from typing import Any, NoReturn

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

import numpy as np

from usps import spec
from usps.settings.config import Gains, Params, SimConfig, Trajectory, initial_state
from usps.settings.trajectory import Waypoints
from usps.validate import UspsError, short, suggest

BUILTIN_DIR = pathlib.Path(__file__).with_name("scenarios")
FAMILIES = spec.FAMILIES
# controller = "none": zero thrust and torque, the plant alone (a drop test)
NO_CONTROLLER = "none"
FLIGHT_TABLES = ("loop", "controller_model", "wind", "drag", "noise", "actuators", "sensors", "estimator", "tether",
                 "limits", "commands")
_TOP_KEYS = {"description", "family", "controller", "saturation", "duration", "dt", "disturbance", "thrust_max",
             "torque_max", "stop_on_slack", "params", "gains", "initial", "trajectory", "sweep", *FLIGHT_TABLES}
DISTURBANCE_KEYS = ("constant", "known")
PARAM_NAMES = spec.PARAMS + ("J",) + spec.INERTIA
GAIN_NAMES = spec.GAIN_VECTORS + spec.GAIN_SCALARS + spec.GAIN_FLAGS
TRAJECTORY_NAMES = spec.TRAJECTORY_VECTORS + spec.TRAJECTORY_SCALARS
WAYPOINT_NAMES = ("waypoints", "times", "speed", "yaw")


# the top-level keys a run can override by name (the TOML keys of the same name)
TOP_SETTINGS = ("disturbance", "thrust_max", "torque_max", "stop_on_slack")
_SETTING_KEYS: dict[str, list[str]] = {}
for _s in spec.SETTINGS:
    _SETTING_KEYS.setdefault(_s.key, []).append(_s.table)


def resolve(name: str) -> tuple[str, str]:
    """(table, key) of a setting's one name, in TOML, on the CLI (--param) and as a Python keyword: a parameter
    (m_q, m_p, l, g, J, Jxx, Jyy, Jzz: table "params"), a gain ("gains"), a top-level key ("" : disturbance,
    thrust_max, torque_max, stop_on_slack), a key of a flight-like table ("loop", ...: bare where no other table has
    it, else `table.key`)."""
    if not isinstance(name, str):
        raise UspsError("setting", f"names are strings, got {short(name)}")
    table, dot, key = name.partition(".")
    if dot:
        keys: list[str] | None = ([s.key for s in spec.settings_of(table)] if table in spec.SETTING_TABLES else
                                  list(PARAM_NAMES) if table == "params" else
                                  list(GAIN_NAMES) if table == "gains" else None)
        if keys is None:
            known = ("params", "gains") + spec.SETTING_TABLES
            raise UspsError(name, f"{table} is not a table of settings{suggest(table, known)}; "
                                  f"known: {', '.join(known)}")
        if key not in keys:
            raise UspsError(name, f"is not a key of [{table}]{suggest(key, keys)}; known: {', '.join(keys)}")
        return table, key
    if name in PARAM_NAMES:
        return "params", name
    if name in GAIN_NAMES:
        return "gains", name
    if name in TOP_SETTINGS:
        return "", name
    tables = _SETTING_KEYS.get(name)
    if tables and len(tables) == 1:
        return tables[0], name
    if tables:
        raise UspsError(name, "is a key of " + " and ".join(f"[{t}]" for t in tables) + ": say "
                        + " or ".join(f"{t}.{name}" for t in tables) + " (in Python: "
                        + " or ".join(f"{t}={{{name!r}: ...}}" for t in tables) + ")")
    names = list(dict.fromkeys(PARAM_NAMES + GAIN_NAMES + TOP_SETTINGS + tuple(sorted(_SETTING_KEYS))))
    raise UspsError(name, f"is not a setting{suggest(name, names)}; known: {', '.join(names)}")


def is_setting_key(name: str) -> bool:
    """Whether a bare name is a key of a flight-like table (of one or of several)."""
    return name in _SETTING_KEYS


def override(sc: Scenario, values: dict) -> Scenario:
    """The scenario with settings replaced by their names (as resolve() reads them); a flight-like table, or
    controller_model, may also be given whole as a dict of its keys. Checked when the scenario is configured."""
    import dataclasses

    params: dict[str, Any] = dict(sc.params)
    gains: dict[str, Any] = dict(sc.gains)
    flight = {t: dict(v) for t, v in sc.flight.items()}
    top: dict = {}
    for name, value in values.items():
        if name in FLIGHT_TABLES and isinstance(value, dict):
            flight[name] = {**flight.get(name, {}), **value}
            continue
        table, key = resolve(name)
        if table == "params":
            params[key] = value
        elif table == "gains":
            gains[key] = value
        elif table == "":
            top[key] = value
        else:
            flight.setdefault(table, {})[key] = value
    return dataclasses.replace(sc, params=params, gains=gains, flight=flight, **top)


def builtin_names() -> list:
    """The names of the built-in scenarios (src/usps/settings/scenarios/*.toml)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


@dataclass(frozen=True)
class Scenario:
    """One scenario as read from TOML: the plant family, controller, timing, and tables of overrides.

    ``config()`` turns it into a validated SimConfig, ``initial_state()`` into the simulator's x0.
    """

    name: str
    family: str
    description: str = ""
    controller: str = "pd"
    saturation: str = "tanh"
    duration: float = 30.0
    dt: float = 0.005
    params: dict = field(default_factory=dict)
    gains: dict = field(default_factory=dict)
    initial: dict = field(default_factory=dict)
    trajectory: dict = field(default_factory=dict)
    disturbance: tuple = (0.0, 0.0, 0.0)
    thrust_max: float = 0.0
    torque_max: tuple = (0.0, 0.0, 0.0)
    stop_on_slack: bool = True
    disturbance_known: bool = True
    # the flight-like loop's tables as read (None: absent); validated by config()
    flight: dict = field(default_factory=dict)
    # [sweep]: what `usps sweep` varies (usps.analysis.sweep.from_toml checks it)
    sweep: dict = field(default_factory=dict)

    def config(self, controller: str | None = None, saturation: str | None = None, params: dict | None = None,
               gains: dict | None = None) -> SimConfig:
        """The validated SimConfig, with overrides by name (params: PARAM_NAMES; gains: GAIN_NAMES)."""
        for given, what in ((controller, "controller"), (saturation, "saturation")):
            if given is not None and not isinstance(given, str):
                raise UspsError(what, f"must be a name, got {short(given)}")
        p = {**self.params, **(params or {})}
        J = p.pop("J", Params().J)
        J = [J] * 3 if isinstance(J, float) else list(J)  # a scalar J means the same on each axis
        for i, name in enumerate(spec.INERTIA):
            if name in p:
                J[i] = p.pop(name)
        for name in p:
            if name not in PARAM_NAMES:
                raise UspsError(name, f"is not a parameter{suggest(name, PARAM_NAMES)}; "
                                      f"known: {', '.join(PARAM_NAMES)}")
        g = {**self.gains, **(gains or {})}
        for name in g:
            if name not in GAIN_NAMES:
                raise UspsError(name, f"is not a gain{suggest(name, GAIN_NAMES)}; known: {', '.join(GAIN_NAMES)}")
        kind = self.saturation if saturation is None else saturation
        name = controller or self.controller
        uncontrolled = name == NO_CONTROLLER
        if uncontrolled:  # the plant alone: the family's first controller fills the gains nothing reads
            name = next(iter(spec.controllers_of(self.family)))
        gains_obj = Gains.for_controller(self.family, name, saturation=kind, **g)
        plant = Params(J=tuple(J), **p)
        return SimConfig(params=plant, gains=gains_obj, trajectory=self.reference(),
                         disturbance=self.disturbance, thrust_max=self.thrust_max, torque_max=self.torque_max,
                         stop_on_slack=self.stop_on_slack, disturbance_known=self.disturbance_known,
                         uncontrolled=uncontrolled, **self.flight_config(plant))

    def flight_config(self, plant: Params) -> dict:
        """The SimConfig fields of the flight-like tables present in the scenario."""
        from usps.settings import flight

        out = {}
        for table, values in self.flight.items():
            if table == "controller_model":
                out[table] = model_params(plant, values)
            else:
                out[table] = flight.build(table, values)
        return out

    def reference(self) -> Trajectory | Waypoints:
        """The scenario's reference: Waypoints when [trajectory] has waypoints, else the sinusoid family."""
        tr = self.trajectory
        if "waypoints" in tr:
            for name in tr:
                if name not in WAYPOINT_NAMES:
                    raise UspsError(f"trajectory.{name}",
                                    f"does not go with waypoints; known: {', '.join(WAYPOINT_NAMES)}")
            try:
                return Waypoints(tr["waypoints"], times=tr.get("times"), speed=tr.get("speed"), yaw=tr.get("yaw"))
            except UspsError as e:
                raise UspsError(f"trajectory.{e.field}", e.rule) from None
        for name in tr:
            if name not in TRAJECTORY_NAMES:
                raise UspsError(f"trajectory.{name}", f"is not a trajectory field; known: "
                                                      f"{', '.join(TRAJECTORY_NAMES + WAYPOINT_NAMES)}")
        return Trajectory(**tr)

    def initial_state(self, config: SimConfig, init: dict | None = None) -> np.ndarray:
        """Simulation state vector from the scenario's [initial] table and --init overrides (SI, radians)."""
        return initial_state(config, **{**self.initial, **(init or {})})


def model_params(plant: Params, values: dict) -> Params:
    """[controller_model]: the plant's parameters with the named ones replaced (m_q, m_p, l, g, J, Jxx, ...)."""
    known = PARAM_NAMES
    kw = {n: getattr(plant, n) for n in spec.PARAMS}
    J = list(plant.J)
    for k, v in values.items():
        if k not in known:
            raise UspsError(f"controller_model.{k}",
                            f"is not a parameter{suggest(k, known)}; known: {', '.join(known)}")
        if k == "J":
            J = list(v) if isinstance(v, (tuple, list)) else [v] * 3
        elif k in spec.INERTIA:
            J[spec.INERTIA.index(k)] = v
        else:
            kw[k] = v
    try:
        return Params(J=tuple(J), **kw)
    except UspsError as e:
        raise UspsError(f"controller_model.{e.field}", e.rule) from None


def _number(where: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise UspsError(where, f"must be a number, got {short(v)}")
    try:
        return float(v)
    except OverflowError:
        raise UspsError(where, "must be a number in the range of a double") from None


def _vector(where: str, v: object) -> tuple[float, ...]:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return (_number(where, v),) * 3
    if not isinstance(v, list) or len(v) != 3:
        raise UspsError(where, "must be a number or a list of 3 numbers")
    return tuple(_number(f"{where}[{i}]", e) for i, e in enumerate(v))


def _flight_value(where: str, v: object) -> object:
    """A value of a flight-like table: a number, a vector, a name (turbulence, layout) or a whole number (seeds,
    delay periods; kept whole so a seed is not rounded through a float)."""
    if isinstance(v, (str, bool)):  # names, and switches (estimator.compensate), checked by their table
        return v
    if isinstance(v, int) and not isinstance(v, bool):
        return v
    if isinstance(v, list):
        return _vector(where, v)
    return _number(where, v)


def _waypoint_field(where: str, key: str, v: object) -> object:
    """waypoints: a list of [x, y, z]; times, yaw: lists of numbers; speed: a number (checked by Waypoints)."""
    if key == "speed":
        return _number(where, v)
    if not isinstance(v, list):
        raise UspsError(where, "must be a list")
    if key == "waypoints":
        return tuple(_vector(f"{where}[{i}]", p) if isinstance(p, list) else _not_a_point(f"{where}[{i}]", p)
                     for i, p in enumerate(v))
    return tuple(_number(f"{where}[{i}]", e) for i, e in enumerate(v))


def _not_a_point(where: str, v: object) -> NoReturn:
    raise UspsError(where, f"must be a list of 3 numbers [x, y, z], got {short(v)}")


def from_dict(name: str, data: dict) -> Scenario:
    """A Scenario from parsed TOML; every key and value is checked and a mistake names its key."""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise UspsError(key, f"is not a scenario key{suggest(key, _TOP_KEYS)}; known: {', '.join(sorted(_TOP_KEYS))}")
    family = data.get("family")
    if family not in FAMILIES:
        raise UspsError("family", f"must be one of {', '.join(FAMILIES)}, got {short(family)}")
    kw = {"name": name, "family": family}
    for key in ("description", "controller", "saturation"):
        if key in data:
            if not isinstance(data[key], str):
                raise UspsError(key, "must be a string")
            kw[key] = data[key]
    for key in ("duration", "dt", "thrust_max"):
        if key in data:
            kw[key] = _number(key, data[key])
    if isinstance(data.get("disturbance"), dict):  # [disturbance] constant = [...], known = true | false
        table = data["disturbance"]
        for k in table:
            if k not in DISTURBANCE_KEYS:
                raise UspsError(f"disturbance.{k}", f"is not a key of [disturbance]{suggest(k, DISTURBANCE_KEYS)}; "
                                                    f"known: {', '.join(DISTURBANCE_KEYS)}")
        kw["disturbance"] = _vector("disturbance.constant", table.get("constant", 0.0))
        known = table.get("known", True)
        if not isinstance(known, bool):
            raise UspsError("disturbance.known", "must be true or false")
        kw["disturbance_known"] = known
    elif "disturbance" in data:  # the top-level vector: a disturbance the controller is told (known = true)
        kw["disturbance"] = _vector("disturbance", data["disturbance"])
    if "torque_max" in data:
        kw["torque_max"] = _vector("torque_max", data["torque_max"])
    if "stop_on_slack" in data:
        if not isinstance(data["stop_on_slack"], bool):
            raise UspsError("stop_on_slack", "must be true or false")
        kw["stop_on_slack"] = data["stop_on_slack"]
    flight_tables = {}
    for table in FLIGHT_TABLES:
        if table in data:
            if not isinstance(data[table], dict):
                raise UspsError(table, "must be a table")
            flight_tables[table] = {k: _flight_value(f"{table}.{k}", v) for k, v in data[table].items()}
    kw["flight"] = flight_tables
    if "sweep" in data:
        if not isinstance(data["sweep"], dict):
            raise UspsError("sweep", "must be a table")
        kw["sweep"] = dict(data["sweep"])
    for table in ("params", "gains", "initial", "trajectory"):
        value = data.get(table, {})
        if not isinstance(value, dict):
            raise UspsError(table, "must be a table")
        if table == "trajectory" and "waypoints" in value:
            kw[table] = {k: _waypoint_field(f"trajectory.{k}", k, v) for k, v in value.items()}
            continue
        kw[table] = {k: (_vector(f"{table}.{k}", v) if isinstance(v, list) else _number(f"{table}.{k}", v))
                     for k, v in value.items()}
    return Scenario(**kw)


# a scenario is a few hundred bytes: anything far larger (or not a regular file, e.g. /dev/zero) is refused
MAX_SCENARIO_BYTES = 1 << 20


def load(name_or_path: str | os.PathLike[str]) -> Scenario:
    """A built-in scenario by name, or a TOML file by path (UTF-8, a BOM allowed)."""
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise UspsError("scenario", f"must be a scenario name or a TOML path, got {short(name_or_path)}")
    path = pathlib.Path(name_or_path)
    if path.suffix != ".toml" and (BUILTIN_DIR / f"{name_or_path}.toml").exists():
        path = BUILTIN_DIR / f"{name_or_path}.toml"
    elif not path.exists():
        raise UspsError("scenario", f"{short(name_or_path)} is neither a built-in scenario "
                                    f"({', '.join(builtin_names())}) nor a TOML file"
                                    f"{suggest(name_or_path, builtin_names())}")
    if not path.is_file():
        raise UspsError("scenario", f"{short(str(path))} is not a regular file")
    if path.stat().st_size > MAX_SCENARIO_BYTES:
        raise UspsError("scenario", f"{path.name} is larger than {MAX_SCENARIO_BYTES} bytes: not a scenario")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise UspsError("scenario", f"{path.name} is not UTF-8 text (byte {e.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise UspsError("scenario", f"{path.name} is not valid TOML: {short(str(e), 120)}") from None
    except RecursionError:
        raise UspsError("scenario", f"{path.name} nests arrays or tables too deeply") from None
    except ValueError as e:  # e.g. an integer beyond Python's digit limit
        raise UspsError("scenario", f"{path.name} holds a value TOML cannot read: {short(str(e), 80)}") from None
    return from_dict(path.stem, data)
