"""The `usps` command: simulate, report, animate, sweep, scenarios, export-c."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import pathlib
import sys
import warnings
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from usps.validate import UspsError, finite, short, suggest

if TYPE_CHECKING:
    from usps.settings import scenarios

EXIT_USAGE = 2   # bad input: one line naming the field and the rule
EXIT_STOPPED = 3  # the run left the model's domain: samples so far written, the event reported
EXIT_INTERRUPTED = 130  # Ctrl-C: what finished is kept (and marked partial), nothing half-written replaces a file

RUN_FORMATS = (".csv", ".npz", ".parquet")
GAMMA_MAX = math.radians(10.0)  # sweep's default ± initial swing without --vary (rad)


def _run_output(path: str) -> pathlib.Path:
    """The output path of a run, its format chosen by extension, refused before any work."""
    out = pathlib.Path(path)
    if out.suffix not in RUN_FORMATS:
        raise UspsError("--out", f"must end in {' or '.join(RUN_FORMATS)} (the format), got {short(out.name)}")
    return _writable_file(out)


def _writable_file(out: pathlib.Path) -> pathlib.Path:
    """A file path whose folder exists and can be written, checked before anything is computed."""
    import os

    folder = out.parent if str(out.parent) else pathlib.Path(".")
    if out.is_dir():
        raise UspsError("--out", f"{short(str(out), 60)} is a folder: give a file name")
    if not folder.is_dir():
        raise UspsError("--out", f"{short(str(folder), 60)} is not a folder (create it first)")
    if not os.access(folder, os.W_OK):
        raise UspsError("--out", f"{short(str(folder), 60)} cannot be written")
    return out


class _Parser(argparse.ArgumentParser):
    """argparse with the nearest option named when one is misspelled (--scenaro: did you mean --scenario?)."""

    argv: list[str] = []

    def error(self, message: str) -> Any:
        known = [o for action in self._actions for o in action.option_strings]
        for token in _Parser.argv:
            option = token.split("=", 1)[0]
            if option.startswith("--") and option not in known:
                hint = suggest(option, known)
                if hint:
                    message = f"unknown option {option}{hint}"
                    break
        super().error(message)


@contextlib.contextmanager
def _locked(folder: pathlib.Path) -> Iterator[None]:
    """Hold an exclusive lock on an output folder: a second writer is refused instead of interleaving."""
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".usps.lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise UspsError("--out", f"{short(str(folder))} is being written by another usps process") from None
        yield


def _pairs(items: list[str] | None, what: str) -> dict[str, Any]:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise UspsError(what, f"expects NAME=VALUE, got {short(item)}")
        k, v = item.split("=", 1)
        values = v.split(",")
        try:
            nums = [float(x) for x in values]
        except ValueError:
            raise UspsError(k, f"must be a number (or x,y,z), got {short(v)}") from None
        out[k.strip()] = nums[0] if len(nums) == 1 else tuple(nums)
    return out


def _settings(items: list[str] | None) -> dict[str, Any]:
    """--param NAME=VALUE: any setting by its one name (usps.settings.scenarios.resolve); a number, x,y,z, a name
    for a choice (turbulence=dryden), true/false for a switch, a whole number for a seed or a count."""
    from usps import spec
    from usps.settings import scenarios

    kinds = {s.name: s.kind for s in spec.SETTINGS}
    out: dict[str, Any] = {}
    for item in items or []:
        name, _, text = item.partition("=")
        if not _:
            raise UspsError("--param", f"expects NAME=VALUE, got {short(item)}")
        name = name.strip()
        table, key = scenarios.resolve(name)
        kind = kinds.get(f"{table}.{key}", "real")
        if kind == "choice":
            out[name] = text.strip()
        elif kind == "bool" or key in ("compensate", "stop_on_slack"):
            if text.strip() not in ("true", "false"):
                raise UspsError(name, f"must be true or false, got {short(text)}")
            out[name] = text.strip() == "true"
        else:
            value = _pairs([f"{name}={text}"], "--param")[name]
            out[name] = int(value) if kind in ("int", "seed") and float(value).is_integer() else value
    return out


def progress_bar(label: str, unit: str = "it") -> Callable[[int, int], None]:
    """A progress callback (done, total) drawing a tqdm bar on stderr."""
    bar = None

    def show(done: int, total: int) -> None:
        nonlocal bar
        from tqdm import tqdm

        if bar is None:
            bar = tqdm(total=total, desc=label, unit=unit, file=sys.stderr, dynamic_ncols=True)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()
    return show


def cmd_simulate(a: argparse.Namespace) -> int:
    from usps import sim

    out = _run_output(a.out)
    res = sim.simulate(a.scenario, a.controller, saturation=a.saturation, duration=a.duration, dt=a.dt,
                       sample_dt=a.sample_dt, init=_pairs(a.init, "--init"), **_settings(a.param))
    {".npz": res.to_npz, ".parquet": res.to_parquet}.get(out.suffix, res.to_csv)(out)
    if not res.ok:
        print(f"usps: run stopped at t = {res.stop_time:.4f} s: {res.status_name}: {res.message}; "
              f"{len(res.t)} valid samples written to {out}", file=sys.stderr)
        return EXIT_STOPPED
    print(f"{len(res.t)} samples written to {out}", file=sys.stderr)
    return 0


def cmd_report(a: argparse.Namespace) -> int:
    from usps.analysis import report

    report.write(pathlib.Path(a.out), progress=progress_bar("report"))
    print(f"report written to {a.out}", file=sys.stderr)
    return 0


def cmd_animate(a: argparse.Namespace) -> int:
    from usps import sim
    from usps.analysis import plots

    if pathlib.Path(a.out).suffix not in (".gif", ".mp4"):
        raise UspsError("--out", f"must end in .gif or .mp4, got {short(pathlib.Path(a.out).name)}")
    _writable_file(pathlib.Path(a.out))
    if a.speed is None or not 0.1 <= a.speed <= 100:
        raise UspsError("--speed", "must be a number in [0.1, 100] (times real time)")
    plots.check_video(a.out)  # an .mp4 without an encoder is refused before simulating
    res = sim.simulate(a.scenario, a.controller, duration=a.duration, sample_dt=0.02)
    plots.animate(res, a.out, fps=15, speed=a.speed, progress=progress_bar("animate", "frame"))
    print(f"animation written to {a.out}", file=sys.stderr)
    return 0 if res.ok else EXIT_STOPPED


def cmd_sweep(a: argparse.Namespace) -> int:
    from usps.analysis import sweep
    from usps.settings import scenarios

    fixed = _settings(a.param)
    sc = scenarios.override(scenarios.load(a.scenario), fixed)
    toml = sweep.from_toml(sc.sweep)
    varies = list(a.vary or []) or toml.pop("varies")
    toml.pop("varies", None)
    varied = {(table or "", key) for table, key, axis in sweep.field_names([sweep.parse(v) for v in varies], sc)
              if axis is None}
    for name in fixed:  # a value that every run replaces would have no effect
        if name in scenarios.FLIGHT_TABLES:
            continue
        if scenarios.resolve(name) in varied:
            raise UspsError(f"--param {name}", "is varied by --vary too: every run would replace it; give one of them")
    if not varies:  # the classic Monte Carlo: initial position ± spread, swing ± gamma_max
        varies = default_varies(sc, a.controller, a.spread, a.gamma_max)
    kw = {**toml, **{k: v for k, v in (("n", a.n), ("seed", a.seed), ("chunk", a.chunk)) if v is not None}}
    if "n" not in kw and not (a.vary or sc.sweep.get("vary")):
        kw["n"] = 1000
    out = pathlib.Path(a.out)
    with _locked(out):
        try:
            summary = sweep.run(sc, varies, out=out, engine=a.engine, threads=a.threads, workers=a.workers,
                                scheduler=a.scheduler, duration=a.duration, dt=a.dt,
                                progress=progress_bar("sweep", "run"),
                                controller=a.controller, **kw)
        except sweep.Interrupted as e:
            print(f"usps: interrupted: {e.summary['runs']} of {e.summary['requested']} runs kept in {out / 'runs'}; "
                  "the same command resumes", file=sys.stderr)
            return EXIT_INTERRUPTED
    print(json.dumps({k: summary[k] for k in ("runs", "requested", "converged") if k in summary}), file=sys.stderr)
    return 0


def default_varies(sc: scenarios.Scenario, controller: str | None, spread: float, gamma_max: float) -> list[str]:
    """--spread and --gamma-max as varies around the scenario's initial state (the sweep of earlier releases)."""
    import dataclasses


    spread = finite("--spread", spread)
    gamma_max = finite("--gamma-max", gamma_max)
    if not 0 < spread <= 1e3:
        raise UspsError("--spread", "must be a number in (0, 1000] (m)")
    if not 0 < gamma_max < math.radians(85.0):
        raise UspsError("--gamma-max", "must be a number in (0, 1.48) (rad; 85 deg, inside the chart's pi/2)")
    s2 = dataclasses.replace(sc, controller=controller) if controller else sc
    cfg = s2.config()
    x0 = s2.initial_state(cfg)
    names = cfg.state_names
    out = [f"initial.{q}=uniform:{float(x0[names.index(q)] - spread)!r}:{float(x0[names.index(q)] + spread)!r}"
           for q in ("qx", "qy", "qz")]
    if cfg.gains.has_payload:
        g = gamma_max
        out += [f"initial.g1=uniform:{-g!r}:{g!r}", f"initial.g2=uniform:{-g!r}:{g!r}"]
    return out


def cmd_export_c(a: argparse.Namespace) -> int:
    from usps import export_c

    written = export_c.export(a.dir)
    print(f"wrote {len(written)} files to {a.dir} (C99, no heap; {export_c.EXAMPLE} is a bare-metal example)")
    return 0


def cmd_scenarios(a: argparse.Namespace) -> int:
    from usps.settings import scenarios

    if a.name:
        if a.name not in scenarios.builtin_names():
            names = scenarios.builtin_names()
            raise UspsError("scenario", f"{short(a.name)} is not built in ({', '.join(names)}){suggest(a.name, names)}")
        print((scenarios.BUILTIN_DIR / f"{a.name}.toml").read_text(), end="")
        return 0
    for name in scenarios.builtin_names():
        sc = scenarios.load(name)
        print(f"{name:8s} {sc.family:8s} {sc.description}")
    return 0


class _DefaultsShown(argparse.HelpFormatter):
    """Shows an option's default where it has one (None means: the scenario's, said in the help)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is not None and action.default is not argparse.SUPPRESS and action.default is not False \
                and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


def parser() -> argparse.ArgumentParser:
    from usps import spec
    from usps._version import __version__

    ap = _Parser(prog="usps", description="UAV slung-payload simulation through the generated C. "
                 "SI units throughout; angles in radians on input (plots show degrees).")
    ap.add_argument("--version", action="version", version=f"usps {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    fmt = _DefaultsShown
    controllers = f"payload: {', '.join(spec.PAYLOAD_CONTROLLERS)}; UAV: {', '.join(spec.UAV_CONTROLLERS)}; none " \
                  "(zero thrust and torque: a drop test) (default: the scenario's)"
    params = f"any setting by its name (SI): a parameter ({', '.join(spec.PARAMS)}, J or Jxx, Jyy, Jzz), a gain " \
             f"({', '.join(spec.GAIN_VECTORS + spec.GAIN_SCALARS)}), disturbance, thrust_max, torque_max, or a " \
             "flight-like key (control_rate_hz, ...; table.key where two tables share it, e.g. " \
             "noise.seed); x,y,z for a vector; repeatable"

    s = sub.add_parser("simulate", help="one closed-loop run to CSV or .npz (with a .json of units)",
                       formatter_class=fmt)
    s.add_argument("--scenario", required=True, help="built-in name (usps scenarios) or a TOML file")
    s.add_argument("--controller", help=controllers)
    s.add_argument("--saturation", choices=spec.SATURATIONS, help="sigma of (19)-(21), (29), (30) "
                                                                  "(default: the scenario's)")
    s.add_argument("--duration", type=float, help="simulated time (s; default: the scenario's)")
    s.add_argument("--dt", type=float, help="RK4 step (s; default: the scenario's)")
    s.add_argument("--sample-dt", type=float, default=0.01, help="output sample period (s)")
    s.add_argument("--param", action="append", metavar="NAME=VALUE", help=params)
    s.add_argument("--init", action="append", metavar="NAME=VALUE",
                   help="initial state: qx qy qz (m), g1 g2 phi theta psi (rad), vqx.. (m/s), dg1 dg2 wx wy wz "
                        "dphi dtheta dpsi (rad/s); repeatable")
    s.add_argument("--out", required=True,
                   help="output file: .csv, .npz or .parquet (units and metadata beside or inside)")
    s.set_defaults(func=cmd_simulate)

    r = sub.add_parser("report", help="reproduce Fig. 2 and 3, fly Fig. 4 flight-like, with metrics.md",
                       formatter_class=fmt)
    r.add_argument("--out", required=True, help="output folder")
    r.set_defaults(func=cmd_report)

    n = sub.add_parser("animate", help="animation, side and top views (GIF, or MP4 with usps[video])",
                       formatter_class=fmt)
    n.add_argument("--scenario", required=True, help="built-in name or a TOML file")
    n.add_argument("--controller", help=controllers)
    n.add_argument("--duration", type=float, help="simulated time (s; default: the scenario's)")
    n.add_argument("--speed", type=float, default=2.0, help="playback speed (times real time)")
    n.add_argument("--out", required=True, help="output file: .gif, or .mp4 (an ffmpeg: pip install 'usps[video]')")
    n.set_defaults(func=cmd_animate)

    w = sub.add_parser("sweep", help="vary any scenario field, run on threads or Dask, resumable Parquet results",
                       formatter_class=fmt)
    w.add_argument("--scenario", default="fig2a", help="built-in name or a TOML file (its [sweep] table: vary, n, "
                                                        "seed, chunk)")
    w.add_argument("--controller", help=controllers)
    w.add_argument("--vary", action="append", metavar="NAME=SPEC",
                   help="a scenario field (params.m_p or m_p, gains.kc1, kc1[2], initial.g1, disturbance[0], "
                        "wind.intensity, noise.seed, controller_model.l, ...) and uniform:a:b | normal:mu:sigma | "
                        "choice:v1,v2 | grid:a:b:n (grids form a product; random specs are drawn --n times per grid "
                        "point); repeatable. None: initial position ± --spread and swing ± --gamma-max")
    w.add_argument("--n", type=int, help="random draws per grid point (default: 1000, or 1 with only grids)")
    w.add_argument("--seed", type=int, help="seed of the draws (>= 0; default: 0): the same seed gives the same "
                                            "runs on every engine, worker count and chunk size")
    w.add_argument("--spread", type=float, default=0.5, help="± initial position without --vary (m)")
    w.add_argument("--gamma-max", type=float, default=GAMMA_MAX,
                   help=f"± initial swing angles without --vary (rad; default: %(default).4f, "
                        f"{math.degrees(GAMMA_MAX):g} deg)")
    w.add_argument("--duration", type=float, help="simulated time per run (s; default: the scenario's)")
    w.add_argument("--dt", type=float, help="RK4 step (s; default: the scenario's)")
    w.add_argument("--engine", default="threads", help="threads (the batch C API in this process) or dask")
    w.add_argument("--threads", type=int, default=2, help="threads running batch C calls (>= 1), engine threads")
    w.add_argument("--workers", type=int, help="engine dask: a LocalCluster of this many worker processes")
    w.add_argument("--scheduler", help="engine dask: the address of a running scheduler (tcp://host:8786)")
    w.add_argument("--chunk", type=int, help="runs per batch C call and per Parquet file (default: 256)")
    w.add_argument("--param", action="append", metavar="NAME=VALUE", help=params)
    w.add_argument("--out", required=True, help="output folder: runs/*.parquet, summary.json, sweep.png "
                                                "(heatmap.png for 2-D grids); the same command resumes")
    w.set_defaults(func=cmd_sweep)

    e = sub.add_parser("export-c", help="write the generated C sources and headers an integrator copies, flat in "
                                        "DIR, with a bare-metal example", formatter_class=fmt)
    e.add_argument("dir", metavar="DIR", help="output folder (created if missing)")
    e.set_defaults(func=cmd_export_c)

    c = sub.add_parser("scenarios", help="list the built-in scenarios, or print one as TOML to copy and edit")
    c.add_argument("name", nargs="?", help="a built-in scenario to print")
    c.set_defaults(func=cmd_scenarios)
    return ap


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                      file: Any = None, line: str | None = None) -> None:
    print(f"usps: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    _Parser.argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    warnings.showwarning = _one_line_warning
    try:
        return args.func(args)
    except UspsError as e:
        msg = str(e)
        print(f"usps: {msg if len(msg) <= 300 else msg[:297] + '...'}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:
        print(f"usps: {e.filename or 'output'}: {e.strerror or e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("usps: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
