"""Sweeps at scale: vary any scenario field on a grid or at random, run chunks of runs through the batch C API
on threads or on a Dask cluster, one Parquet file per chunk; the same command with the same OUT resumes.

Run i of a sweep is a pure function of (scenario, varies, seed, n, i): grid point i // n, random draws from
Philox keyed by (seed, spec) at position i, noise/turbulence on stream i. So results are bit-identical across
engines, worker counts, chunk sizes and resumptions, and a chunk lost with a worker is simply run again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import os
import pathlib
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from usps import files, spec
from usps.files import PathLike, Progress
from usps.settings import scenarios
from usps.settings.config import EULER_RATES, RATE_ALIASES
from usps.sim.run import check_step_size, steps
from usps.validate import UspsError, finite, short, suggest

if TYPE_CHECKING:
    import pyarrow

KINDS = ("uniform", "normal", "choice", "grid")
MAX_RUNS = 10**9
# integral settings: a drawn or listed value is taken as a whole number there
_INTEGRAL = {s.name for s in spec.SETTINGS if s.kind in ("int", "seed")}


@dataclass(frozen=True)
class Vary:
    """One varied field: `name` (exactly as given, also its result column) and its SPEC."""

    name: str
    kind: str
    args: tuple

    def __post_init__(self) -> None:
        """The rules of each SPEC, whether it was parsed from text or built here (the error names --vary NAME)."""
        if not isinstance(self.name, str) or not self.name.strip():
            raise UspsError("--vary", f"NAME must be a field's name, got {short(self.name)}")
        where = f"--vary {self.name}"
        if self.kind not in KINDS:
            raise UspsError(where, f"SPEC must start with one of {', '.join(KINDS)}, got {short(self.kind)}"
                                   f"{suggest(self.kind, KINDS)}")
        args = self.args if isinstance(self.args, tuple) else ()
        want = {"uniform": 2, "normal": 2, "grid": 3}.get(self.kind)
        forms = {"uniform": "uniform:a:b", "normal": "normal:mu:sigma", "grid": "grid:a:b:n",
                 "choice": "choice:v1,v2,..."}
        names = (self.kind == "choice" and bool(args) and all(isinstance(a, str) and a.strip() for a in args)
                 and _is_choice_setting(self.name))
        if not names and ((want is not None and len(args) != want) or not args or not all(
                isinstance(a, numbers.Real) and not isinstance(a, bool) and math.isfinite(a) for a in args)):
            raise UspsError(where, f"must be {forms[self.kind]} with finite numbers (a choice: or names), got "
                                   f"{short(self.args)}")
        if self.kind == "uniform" and not args[0] < args[1]:
            raise UspsError(where, "uniform:a:b needs a < b")
        if self.kind == "normal" and not args[1] > 0:
            raise UspsError(where, "normal:mu:sigma needs sigma > 0")
        if self.kind == "grid" and not (args[2] >= 1 and args[2] == int(args[2]) and args[2] <= 10**6):
            raise UspsError(where, "grid:a:b:n needs a whole n in [1, 10^6]")
        object.__setattr__(self, "args", tuple(a.strip() for a in args) if names else tuple(float(a) for a in args))

    @property
    def random(self) -> bool:
        return self.kind != "grid"

    def grid(self) -> np.ndarray:
        a, b, n = self.args
        return np.linspace(a, b, int(n))

    def sample(self, u: np.ndarray) -> np.ndarray:
        """Values at uniforms u in (0, 1)."""
        if self.kind == "uniform":
            a, b = self.args
            return a + (b - a) * u
        if self.kind == "normal":
            from scipy.special import ndtri

            mu, sigma = self.args
            return mu + sigma * ndtri(u)
        choices = np.array(self.args)
        return choices[np.minimum((u * len(choices)).astype(np.int64), len(choices) - 1)]


def _is_choice_setting(name: str) -> bool:
    """Whether NAME is a setting whose values are names (tether.model, wind.turbulence, ...)."""
    try:
        table, key = name.split(".", 1) if "." in name else scenarios.resolve(name)
    except UspsError:
        return False
    return any(s.table == table and s.key == key and s.kind == "choice" for s in spec.SETTINGS)


def plain_value(v: Any) -> Any:
    """A varied value as a key: a choice setting's name as it is, a number as a float."""
    return str(v) if isinstance(v, str) else float(v)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _number(where: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise UspsError(where, f"{short(text)} is not a number") from None
    if not math.isfinite(v):
        raise UspsError(where, f"{short(text)} is not finite")
    return v


def parse(text: str) -> Vary:
    """NAME=SPEC with SPEC uniform:a:b | normal:mu:sigma | choice:v1,v2,... | grid:a:b:n."""
    if not isinstance(text, str) or "=" not in text:
        raise UspsError("--vary", f"must be NAME=SPEC, got {short(text)}")
    name, spec_text = (s.strip() for s in text.split("=", 1))
    where = f"--vary {name}"
    kind, _, rest = spec_text.partition(":")
    if kind == "choice":
        texts = [v.strip() for v in rest.split(",")] if rest else []
        if not texts or not all(texts):
            raise UspsError(where, "choice needs at least one value: choice:v1,v2,...")
        if all(_is_number(v) for v in texts):
            return Vary(name, kind, tuple(_number(where, v) for v in texts))
        if any(_is_number(v) for v in texts):
            raise UspsError(where, "choice takes numbers or names (a choice setting's: choice:angles,s2), not both")
        return Vary(name, kind, tuple(texts))
    parts = rest.split(":") if rest else []
    want = {"uniform": 2, "normal": 2, "grid": 3}.get(kind)
    if want is not None and len(parts) != want:
        form = {"uniform": "uniform:a:b", "normal": "normal:mu:sigma", "grid": "grid:a:b:n"}[kind]
        raise UspsError(where, f"must be {form}, got {short(spec_text)}")
    return Vary(name, kind, tuple(_number(where, p) for p in parts) if kind in KINDS else ())


# --- where a NAME lands in a scenario ----------------------------------------------------------

_INDEX = re.compile(r"^(.*)\[(\d)\]$")
_TABLES = ("params", "gains", "initial", "trajectory") + scenarios.FLIGHT_TABLES


def _target(name: str, sc: scenarios.Scenario) -> Any:
    """(table, key, axis or None) of a NAME: table.key[axis], a top-level vector or limit
    (disturbance, thrust_max, torque_max), or a bare parameter / gain / initial-state name."""
    m = _INDEX.match(name)
    base, axis = (m.group(1), int(m.group(2))) if m else (name, None)
    if axis is not None and axis > 2:
        raise UspsError(f"--vary {name}", "an axis index is 0, 1 or 2")
    if "." in base:
        table, key = base.split(".", 1)
        if table not in _TABLES:
            raise UspsError(f"--vary {name}", f"{table} is not a scenario table{suggest(table, _TABLES)}; known: "
                                              f"{', '.join(_TABLES)}")
        return table, key, axis
    if base in ("disturbance", "thrust_max", "torque_max"):
        return None, base, axis
    for table, names in (("params", scenarios.PARAM_NAMES), ("gains", scenarios.GAIN_NAMES)):
        if base in names:
            return table, base, axis
    if scenarios.is_setting_key(base):  # a flight-like key by its one name (or refused as ambiguous)
        try:
            table, key = scenarios.resolve(base)
        except UspsError as e:
            raise UspsError(f"--vary {name}", e.rule) from None
        return table, key, axis
    initial_names = spec.PAYLOAD_STATE + tuple(RATE_ALIASES) + EULER_RATES
    if base not in initial_names:  # not a field anywhere: the nearest of every name a NAME can be
        every = (scenarios.PARAM_NAMES + scenarios.GAIN_NAMES + ("disturbance", "thrust_max", "torque_max")
                 + spec.PAYLOAD_STATE)
        raise UspsError(f"--vary {name}", f"is not a parameter, gain, setting or initial-state name"
                                          f"{suggest(base, every)}")
    return "initial", base, axis


def _set(value: Any, axis: Any, old: Any) -> Any:
    if axis is None:
        return value
    vec = list(old) if isinstance(old, (tuple, list)) else [old if old is not None else 0.0] * 3
    vec[axis] = value
    return tuple(vec)


def apply(sc: scenarios.Scenario, values: dict) -> scenarios.Scenario:
    """The scenario with each NAME set to its value (validated later, by Scenario.config)."""
    tables: dict[str, Any] = {t: dict(getattr(sc, t)) for t in ("params", "gains", "initial", "trajectory")}
    flight = {t: dict(v) for t, v in sc.flight.items()}
    top: dict[str, Any] = {}
    for name, value in values.items():
        table, key, axis = _target(name, sc)
        if isinstance(value, str):  # a choice setting's name (tether.model = "s2"), checked by its table
            pass
        elif f"{table}.{key}" in _INTEGRAL:
            value = int(round(value))
        else:
            value = float(value)
        if table is None:
            top[key] = _set(value, axis, top.get(key, getattr(sc, key)))
        elif table in tables:
            old = tables[table].get(key)
            tables[table][key] = _set(value, axis, _in_effect(sc, table, key) if old is None and axis is not None
                                      else old)
        else:
            old = flight.get(table, {}).get(key)
            flight.setdefault(table, {})[key] = _set(value, axis, _in_effect(sc, table, key)
                                                     if old is None and axis is not None else old)
    return dataclasses.replace(sc, **tables, flight=flight, **top)


def _in_effect(sc: scenarios.Scenario, table: str, key: str) -> Any:
    """The value a field the scenario does not set has in its configuration (a gain's default for its controller,
    the plant's inertia for the controller's model), so that varying one axis keeps the others; None if unknown."""
    try:
        cfg = sc.config()
    except UspsError:
        return None
    holder = {"params": cfg.params, "gains": cfg.gains, "trajectory": cfg.trajectory,
              "controller_model": cfg.controller_model or cfg.params}.get(table, getattr(cfg, table, None))
    if holder is None:  # a flight table the scenario does not have: its row's default
        row = next((r for r in spec.settings_of(table) if r.key == key), None) if table in spec.SETTING_TABLES else None
        return None if row is None else row.default
    return getattr(holder, key, None)


# --- the plan ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Plan:
    """A sweep: n runs per grid point over the Cartesian product of the grid axes."""

    scenario: scenarios.Scenario
    varies: tuple
    n: int
    seed: int
    duration: float
    dt: float
    settle_tol: float = 0.02
    precision: str = "double"

    @property
    def grids(self) -> list[Vary]:
        return [v for v in self.varies if not v.random]

    @property
    def shape(self) -> tuple:
        return tuple(len(v.grid()) for v in self.grids)

    @property
    def total(self) -> int:
        return math.prod(self.shape) * self.n  # Python ints: a grid's product cannot wrap around

    def values(self, start: int, stop: int) -> dict:
        """{NAME: values of runs start..stop-1}."""
        ids = np.arange(start, stop, dtype=np.int64)
        out = {}
        point = ids // self.n
        for k, v in zip(reversed(range(len(self.grids))), reversed(self.grids)):
            size = self.shape[k]
            out[v.name] = v.grid()[point % size]
            point = point // size
        for j, v in enumerate(self.varies):
            if v.random:
                out[v.name] = v.sample(_uniforms(self.seed, j, start, stop))
        return {v.name: out[v.name] for v in self.varies}

    def signature(self) -> dict:
        """What must match for a folder's chunks to belong to this sweep."""
        sc = dataclasses.asdict(self.scenario)
        text = json.dumps(sc, sort_keys=True, default=str)
        return {"scenario": self.scenario.name, "scenario_sha256": hashlib.sha256(text.encode()).hexdigest(),
                "vary": [f"{v.name}={v.kind}:{v.args}" for v in self.varies], "n": self.n, "seed": self.seed,
                "duration": self.duration, "dt": self.dt, "settle_tol": self.settle_tol, "precision": self.precision,
                "runs": self.total}


def field_names(varies: Sequence[Vary], sc: scenarios.Scenario) -> dict[tuple, str]:
    """The field each NAME lands on, refusing two names for one field (m_p and params.m_p, kc1 and kc1[0])."""
    seen: dict[tuple, str] = {}
    for v in varies:
        if v.name in RESULT_COLUMNS:
            raise UspsError(f"--vary {v.name}", "is a result column's name")
        table, key, axis = _target(v.name, sc)
        for other_axis in ((None, 0, 1, 2) if axis is None else (None, axis)):
            other = seen.get((table, key, other_axis))
            if other is not None:
                raise UspsError(f"--vary {v.name}", f"sets the field {other} sets: vary it once")
        seen[(table, key, axis)] = v.name
    return seen


RESULT_COLUMNS = tuple(spec.SWEEP_RESULT_UNITS)


def unit_of(name: str, sc: scenarios.Scenario) -> str:
    """The SI unit of a varied NAME's values, as its column's Parquet metadata says."""
    table, key, _ = _target(name, sc)
    if table is None:
        return spec.TOP_UNITS.get(key, "")
    if table == "initial":
        return spec.state_unit(RATE_ALIASES.get(key, key)) if key not in EULER_RATES else "rad/s"
    if table == "trajectory":
        return spec.TRAJECTORY_UNITS.get(key, "")
    rows = {s.name: s.unit for s in spec.MODEL_SETTINGS + spec.SETTINGS}
    table = "params" if table == "controller_model" else table  # the controller's model has the plant's names
    return rows.get("params.J", "") if key in spec.INERTIA else rows.get(f"{table}.{key}", "")


_CHECK_BLOCK = 4096


def check_every_run(plan: Plan) -> None:
    """Every run's settings through every rule a single run obeys, before the first run: each varied NAME alone (an
    error names it), then each run's combination (its configuration once per distinct one, its initial state), so
    that a point the command line would refuse is refused here rather than recorded as a failed run."""
    sc = plan.scenario
    first = plan.values(0, 1)
    for v in plan.varies:
        try:
            probe = apply(sc, {v.name: first[v.name][0]})
            probe.initial_state(probe.config())
        except UspsError as e:
            raise UspsError(f"--vary {v.name}", f"({e.field} {e.rule})") from None
    config_fields = [v.name for v in plan.varies if _target(v.name, sc)[0] != "initial"]
    configs: dict[tuple, tuple[scenarios.Scenario, Any]] = {}  # the last distinct configurations, checked
    for start in range(0, plan.total, _CHECK_BLOCK):
        stop = min(start + _CHECK_BLOCK, plan.total)
        values = plan.values(start, stop)
        for k in range(stop - start):
            run = {name: values[name][k] for name in values}
            key = tuple(plain_value(run[name]) for name in config_fields)
            initial = {name: v for name, v in run.items() if name not in config_fields}
            try:
                entry = configs.get(key)
                if entry is None:
                    probe = apply(sc, {name: run[name] for name in config_fields})
                    cfg = probe.config()
                    check_step_size(cfg, plan.dt)
                    cfg.loop.check_step(plan.dt)
                    probe.initial_state(cfg)
                    if len(configs) >= _CHECK_BLOCK:
                        configs.clear()
                    entry = configs[key] = (probe, cfg)
                if initial:
                    apply(entry[0], initial).initial_state(entry[1])
            except UspsError as e:
                at = ", ".join(f"{name} = {v}" if isinstance(v, str) else f"{name} = {float(v):.6g}"
                               for name, v in run.items())
                raise UspsError(f"--vary run {start + k}", f"({at}): {e.field} {e.rule}") from None
            if not plan.varies:
                return  # every run is the first


def check_chunks(runs_dir: pathlib.Path) -> None:
    """Each finished chunk's file must be a readable Parquet table of its runs: a damaged one is named, not adopted."""
    import pyarrow.parquet as pq

    for s, e in done_ranges(runs_dir):
        path = runs_dir / f"chunk-{s:010d}-{e:010d}.parquet"
        try:
            rows = pq.ParquetFile(path).metadata.num_rows
        except Exception as err:  # pyarrow's errors for a truncated or foreign file have no common base
            raise UspsError("--out", f"{path} is damaged ({short(str(err), 60)}): delete it and run the same "
                                     "command again to redo its runs") from None
        if rows != e - s:
            raise UspsError("--out", f"{path} holds {rows} runs, not {e - s}: delete it and run the same command "
                                     "again to redo its runs")


def _uniforms(seed: int, j: int, start: int, stop: int) -> np.ndarray:
    """Uniforms in (0, 1) of runs start..stop-1 for random spec j: Philox keyed by (seed, j), output i for run i."""
    g = np.random.Philox(key=int(seed) + (int(j) << 64))
    g.advance(start // 4)  # numpy's Philox yields 4 outputs per counter step
    raw = g.random_raw(stop - start + start % 4)[start % 4:]
    return ((raw >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53


def run_chunk(plan: Plan, start: int, stop: int) -> Any:
    """Runs start..stop-1 as one batch C call; a pyarrow Table, one row per run."""
    import pyarrow as pa

    from usps.core import bindings

    values = plan.values(start, stop)
    lib = bindings.lib(plan.precision)
    # a configuration per distinct combination of the fields that are not initial state (often one for all);
    # the batch gives run k the stream start + k
    config_fields = [v.name for v in plan.varies if _target(v.name, plan.scenario)[0] != "initial"]
    cache, cfgs, x0 = {}, [], []
    for k in range(stop - start):
        run_values = {name: v[k] for name, v in values.items()}
        key = tuple(plain_value(run_values[name]) for name in config_fields)
        if key not in cache:
            sc = apply(plan.scenario, {name: run_values[name] for name in config_fields})
            cache[key] = (sc, dataclasses.replace(sc.config(), stream=start))
        sc, cfg = cache[key]
        cfgs.append(cfg)
        initial = {n: v for n, v in run_values.items() if n not in config_fields}
        x0.append((apply(sc, initial) if initial else sc).initial_state(cfg))
    n_steps = steps(plan.duration, plan.dt)
    out = lib.batch(cfgs[:1] if len(cache) == 1 else cfgs, np.array(x0), plan.dt, n_steps, plan.settle_tol)
    blocks = spec.state_slices(cfgs[0].gains.has_payload)
    finals = {id(c): lib.reference_at(c.trajectory, n_steps * plan.dt)[0][0] for _, c in cache.values()}
    qd_final = np.array([finals[id(c)] for c in cfgs])
    final_error = np.linalg.norm(out["x_final"][:, blocks["q"]] - qd_final, axis=1)
    status = out["status"].astype(np.int32)
    columns = {"run": np.arange(start, stop, dtype=np.int64), **{k: np.asarray(v, str if v.dtype.kind == "U" else float)
                                                                  for k, v in values.items()},
               "status": status, "status_name": [spec.STATUS[s][0] for s in status],
               "stop_time": out["stop_step"] * plan.dt, "settling_time": out["t_settle"].astype(float),
               "final_error": final_error, "max_swing": out["max_swing"].astype(float),
               "min_tension": out["min_tension"].astype(float),
               "converged": (status == 0) & (final_error < plan.settle_tol)}
    units = {**spec.SWEEP_RESULT_UNITS, **{v.name: unit_of(v.name, plan.scenario) for v in plan.varies}}
    table = pa.table(columns)
    return table.cast(pa.schema([f.with_metadata({"unit": units[f.name]}) for f in table.schema]))


# --- running it -------------------------------------------------------------------------------

CHUNK_RE = re.compile(r"^chunk-(\d+)-(\d+)\.parquet$")


def done_ranges(runs_dir: pathlib.Path) -> list:
    if not runs_dir.is_dir():
        return []
    return sorted((int(m.group(1)), int(m.group(2))) for p in runs_dir.iterdir()
                  if (m := CHUNK_RE.match(p.name)))


def todo(total: int, done: list, chunk: int) -> list:
    """The chunks of the runs not yet in a file, in order."""
    out, at = [], 0
    for s, e in done + [(total, total)]:
        for c in range(at, s, chunk):
            out.append((c, min(c + chunk, s)))
        at = max(at, e)
    return out


def _write(runs_dir: pathlib.Path, start: int, stop: int, table: Any) -> None:
    import pyarrow.parquet as pq

    with files.atomic_path(runs_dir / f"chunk-{start:010d}-{stop:010d}.parquet") as tmp:
        pq.write_table(table, tmp)


def _check(name: str, v: Any, low: int, high: int) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not low <= int(v) <= high:
        raise UspsError(name, f"must be a whole number in [{low}, {high}], got {short(v)}")
    return int(v)


def run(scenario: str | os.PathLike[str] | scenarios.Scenario, varies: Sequence[str | Vary] = (), *,
        n: int | None = None, seed: int = 0, out: PathLike, engine: str = "threads", threads: int = 2,
        workers: int | None = None, scheduler: str | None = None, chunk: int = 256, duration: float | None = None,
        dt: float | None = None, settle_tol: float = 0.02, precision: str = "double", progress: Progress | None = None,
        controller: str | None = None, client: Any = None) -> dict:
    """Run (or resume) a sweep into the folder `out`: Parquet chunks under out/runs, out/summary.json, plots.

    varies: NAME=SPEC strings or Vary; n: random draws per grid point (default: 1 with only grid axes, else
    1000). engine "threads" (the batch C API on `threads` threads) or "dask" (`scheduler` address, or a
    LocalCluster of `workers` processes, or an existing `client`)."""
    sc = scenario if isinstance(scenario, scenarios.Scenario) else scenarios.load(scenario)
    if controller is not None:
        sc = dataclasses.replace(sc, controller=controller)
    if isinstance(out, bool) or not isinstance(out, (str, os.PathLike)) or not str(out):
        raise UspsError("out", f"must be a folder path, got {short(out)}")
    if progress is not None and not callable(progress):
        raise UspsError("progress", f"must be a function (done, total), got {short(progress)}")
    if isinstance(varies, (str, Vary)) or not isinstance(varies, Sequence):
        raise UspsError("varies", f'must be a list of "NAME=SPEC" strings or Vary, got {short(varies)}')
    parsed = tuple(v if isinstance(v, Vary) else parse(v) for v in varies)
    field_names(parsed, sc)
    if n is None:
        n = 1 if parsed and all(not v.random for v in parsed) else 1000
    n = _check("n", n, 1, MAX_RUNS)
    seed = _check("seed", seed, 0, 2**63 - 1)
    chunk = _check("chunk", chunk, 1, 10**6)
    if engine not in ("threads", "dask"):
        raise UspsError("--engine", f"must be threads or dask, got {short(engine)}"
                                    f"{suggest(engine, ('threads', 'dask'))}")
    threads = _check("threads", threads, 1, 1024)
    if workers is not None:
        workers = _check("workers", workers, 1, 1024)
    if engine == "threads":
        for name, value in (("--workers", workers), ("--scheduler", scheduler), ("client", client)):
            if value is not None:
                raise UspsError(name, "is a setting of --engine dask: it has no effect with --engine threads")
    else:
        _needs_dask()  # before any work: no progress bar, no folder for a sweep that cannot start
    settle_tol = finite("settle_tol", settle_tol)
    if not settle_tol > 0:
        raise UspsError("settle_tol", f"must be > 0 (m), got {settle_tol:g}")
    if precision not in ("double", "single"):
        raise UspsError("precision", f"must be 'double' or 'single', got {short(precision)}")
    duration = sc.duration if duration is None else duration
    dt = sc.dt if dt is None else dt
    steps(duration, dt)
    plan = Plan(sc, parsed, n, seed, float(duration), float(dt), float(settle_tol), precision)
    if plan.total > MAX_RUNS:
        raise UspsError("n", f"times the grid makes {plan.total} runs: at most {MAX_RUNS}")
    check_every_run(plan)
    out = pathlib.Path(out)
    runs_dir = out / "runs"
    meta_path = out / "sweep.json"
    if out.exists() and not out.is_dir():
        raise UspsError("--out", f"{out} is a file, not a folder")
    signature = plan.signature()
    if meta_path.exists():
        try:
            held = json.loads(meta_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise UspsError("--out", f"{meta_path} is damaged (not the JSON a sweep writes): delete {out} to run "
                                     "the sweep again, or use another folder") from None
        if held != signature and done_ranges(runs_dir):
            raise UspsError("--out", f"{out} holds another sweep (its sweep.json differs): use another folder")
        if held != signature:  # a sweep that stopped before its first chunk left nothing to mix with: start anew
            files.write_text(meta_path, json.dumps(signature, indent=1) + "\n")
    elif done_ranges(runs_dir):
        raise UspsError("--out", f"{runs_dir} holds chunk files but {meta_path.name} is missing: they cannot be told "
                                 "to belong to this sweep; delete them or use another folder")
    else:
        runs_dir.mkdir(parents=True, exist_ok=True)
        files.write_text(meta_path, json.dumps(signature, indent=1) + "\n")
    runs_dir.mkdir(parents=True, exist_ok=True)
    check_chunks(runs_dir)
    chunks = todo(plan.total, done_ranges(runs_dir), chunk)
    finished = plan.total - sum(e - s for s, e in chunks)
    if progress:
        progress(finished, plan.total)
    try:
        if chunks:
            for lo, hi, table in _engine(engine, plan, chunks, threads, workers, scheduler, client):
                _write(runs_dir, lo, hi, table)
                finished += hi - lo
                if progress:
                    progress(finished, plan.total)
    except KeyboardInterrupt:
        summary = write_summary(out, plan, partial=True)
        raise Interrupted(summary) from None
    return write_summary(out, plan, partial=False)


class Interrupted(Exception):
    """Ctrl-C during a sweep: the finished chunks are on disk; `summary` describes them (partial)."""

    def __init__(self, summary: dict[str, Any]) -> None:
        super().__init__(f"interrupted after {summary['runs']} runs")
        self.summary = summary


def _engine(engine: str, plan: Plan, chunks: list[tuple[int, int]], threads: int, workers: int | None,
            scheduler: str | None, client: Any) -> Any:
    if engine == "threads":
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(max_workers=threads)
        try:
            futures = [pool.submit(run_chunk, plan, s, e) for s, e in chunks]
            for (s, e), f in zip(chunks, futures):
                yield s, e, f.result()
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown()
        return
    yield from _dask(plan, chunks, workers, scheduler, client)


def _needs_dask() -> None:
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise UspsError("--engine", "dask needs dask.distributed: pip install 'usps[dask]'") from None


def _dask(plan: Plan, chunks: list[tuple[int, int]], workers: int | None, scheduler: str | None, client: Any) -> Any:
    from dask.distributed import Client, LocalCluster, as_completed  # run() checked that it is there

    cluster = None
    own = client is None
    if own:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as e:
                raise UspsError("--scheduler", f"cannot reach {short(scheduler)}: {short(str(e), 80)}") from None
        else:
            cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
    try:
        futures = {client.submit(run_chunk, plan, s, e, pure=False, retries=3): (s, e) for s, e in chunks}
        for f in as_completed(futures):
            lo, hi = futures[f]
            yield lo, hi, f.result()
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


# --- results ----------------------------------------------------------------------------------

def read(out: PathLike) -> pyarrow.Table | None:
    """Every finished run of the sweep in `out`, in run order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if isinstance(out, bool) or not isinstance(out, (str, os.PathLike)):
        raise UspsError("out", f"must be a sweep's folder, got {short(out)}")
    folder = pathlib.Path(out)
    if not (folder / "sweep.json").is_file():
        raise UspsError("out", f"{short(str(folder), 60)} is not a sweep's folder (no sweep.json in it)")
    runs_dir = folder / "runs"
    check_chunks(runs_dir)
    tables = [pq.read_table(runs_dir / f"chunk-{s:010d}-{e:010d}.parquet") for s, e in done_ranges(runs_dir)]
    return pa.concat_tables(tables) if tables else None


def _stats(x: Any) -> dict[str, float] | None:
    x = np.asarray(x, float)
    if not len(x):
        return None
    return {"mean": float(x.mean()), "median": float(np.median(x)), "p05": float(np.percentile(x, 5)),
            "p95": float(np.percentile(x, 95)), "min": float(x.min()), "max": float(x.max())}


# what `converged` means, in every sweep's summary.json and the docs
CONVERGED = ("status 0 (ok: the run flew its whole duration inside the model's domain) and final_error, |q - q_d| "
             "at the end, below settle_tol = {tol:g} m")


def write_summary(out: PathLike, plan: Plan, partial: bool) -> dict:
    """out/summary.json and the plots, from the chunks on disk."""
    out = pathlib.Path(out)
    t = read(out)
    n = 0 if t is None else t.num_rows
    summary = {"runs": n, "requested": plan.total, "partial": partial or n < plan.total,
               "vary": [v.name for v in plan.varies], "grid_shape": list(plan.shape), "n_per_point": plan.n,
               "converged_means": CONVERGED.format(tol=plan.settle_tol), "settle_tol_m": plan.settle_tol}
    if t is not None:
        conv = np.asarray(t.column("converged"))
        summary.update({
            "converged": int(conv.sum()),
            "settling_time_s": _stats(np.asarray(t.column("settling_time"))[conv]),
            "final_error_m": _stats(np.asarray(t.column("final_error"))),
            "max_swing_rad": _stats(np.asarray(t.column("max_swing"))),
            "min_tension_N": _stats(np.asarray(t.column("min_tension"))),
        })
        from usps.analysis import plots

        plots.sweep_histograms(t, out / "sweep.png")
        if len(plan.grids) == 2 and not summary["partial"]:
            plots.sweep_heatmap(t, plan.grids[0].name, plan.grids[1].name, out / "heatmap.png")
    files.write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    return summary


def from_toml(table: dict) -> dict:
    """The keyword arguments of `run` from a scenario's [sweep] table: vary = ["NAME=SPEC", ...], n, seed, chunk."""
    known = ("vary", "n", "seed", "chunk")
    for k in table:
        if k not in known:
            raise UspsError(f"sweep.{k}", f"is not a key of [sweep]{suggest(k, known)}; known: {', '.join(known)}")
    vary = table.get("vary", [])
    if not isinstance(vary, list) or not all(isinstance(v, str) for v in vary):
        raise UspsError("sweep.vary", 'must be a list of "NAME=SPEC" strings')
    kw = {"varies": vary}
    for k in ("n", "seed", "chunk"):
        if k in table:
            kw[k] = table[k]
    return kw
