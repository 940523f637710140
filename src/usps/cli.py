"""The `usps` command: simulate, report, animate, sweep, scenarios."""

import argparse
import contextlib
import json
import pathlib
import sys

from usps.config import UspsError, short

EXIT_USAGE = 2   # bad input: one line naming the field and the rule
EXIT_STOPPED = 3  # the run left the model's domain: samples so far written, the event reported
EXIT_INTERRUPTED = 130  # Ctrl-C: what finished is kept (and marked partial), nothing half-written replaces a file

RUN_FORMATS = (".csv", ".npz")


def _run_output(path):
    """The output path of a run, its format chosen by extension, refused before any work."""
    out = pathlib.Path(path)
    if out.suffix not in RUN_FORMATS:
        raise UspsError("--out", f"must end in {' or '.join(RUN_FORMATS)} (the format), got {short(out.name)}")
    return out


@contextlib.contextmanager
def _locked(folder):
    """Hold an exclusive lock on an output folder: a second writer is refused instead of interleaving."""
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".usps.lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise UspsError("--out", f"{short(str(folder))} is being written by another usps process") from None
        yield


def _pairs(items, what):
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


def _split_params(pairs):
    from usps import scenarios

    params, gains = {}, {}
    for k, v in pairs.items():
        if k in scenarios.PARAM_NAMES:
            params[k] = v
        elif k in scenarios.GAIN_NAMES:
            gains[k] = v
        else:
            raise UspsError(k, f"is not a parameter or gain; known: {', '.join(scenarios.PARAM_NAMES + scenarios.GAIN_NAMES)}")
    return params, gains


def progress_bar(label):
    def show(done, total):
        width = 30
        filled = int(width * done / total)
        sys.stderr.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def cmd_simulate(a):
    from usps import sim

    out = _run_output(a.out)
    params, gains = _split_params(_pairs(a.param, "--param"))
    res = sim.simulate(a.scenario, a.controller, saturation=a.saturation, duration=a.duration, dt=a.dt,
                       sample_dt=a.sample_dt, params=params, gains=gains, init=_pairs(a.init, "--init"))
    if out.suffix == ".npz":
        res.to_npz(out)
    else:
        res.to_csv(out)
    if not res.ok:
        print(f"usps: run stopped at t = {res.stop_time:.4f} s: {res.status_name}: {res.message}; "
              f"{len(res.t)} valid samples written to {out}", file=sys.stderr)
        return EXIT_STOPPED
    print(f"{len(res.t)} samples written to {out}", file=sys.stderr)
    return 0


def cmd_report(a):
    from usps import report

    report.write(pathlib.Path(a.out), progress=progress_bar("report"))
    print(f"report written to {a.out}", file=sys.stderr)
    return 0


def cmd_animate(a):
    from usps import plots, sim

    if pathlib.Path(a.out).suffix != ".gif":
        raise UspsError("--out", f"must end in .gif (the only encoder usps ships), got {short(pathlib.Path(a.out).name)}")
    res = sim.simulate(a.scenario, a.controller, duration=a.duration, sample_dt=0.05)
    plots.animate(res, a.out, fps=20)
    print(f"animation written to {a.out}", file=sys.stderr)
    return 0 if res.ok else EXIT_STOPPED


def cmd_sweep(a):
    import csv

    import numpy as np

    from usps import files, montecarlo, plots

    params, gains = _split_params(_pairs(a.param, "--param"))
    out = pathlib.Path(a.out)
    with _locked(out):
        try:
            table = montecarlo.run(a.scenario, a.controller, n=a.n, seed=a.seed, spread=a.spread,
                                   gamma_max_deg=a.gamma_max, duration=a.duration, dt=a.dt, threads=a.threads,
                                   progress=progress_bar("sweep"), params=params, gains=gains)
            partial = False
        except montecarlo.Interrupted as e:
            if not e.done:
                raise KeyboardInterrupt from None
            table, partial = e.table, True
        name = "sweep.partial" if partial else "sweep"
        with files.atomic_open(out / f"{name}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(table)
            for row in zip(*table.values()):
                w.writerow([int(v) if isinstance(v, (bool, np.bool_, np.integer)) else repr(float(v)) for v in row])
        conv = table["converged"]
        summary = {"runs": int(len(conv)), "requested": a.n, "partial": partial, "converged": int(conv.sum()),
                   "median_settling_s": float(np.median(table["t_settle"][conv])) if conv.any() else None,
                   "max_swing_deg": float(np.degrees(table["max_swing"].max()))}
        files.write_text(out / f"{name}.json" if partial else out / "summary.json", json.dumps(summary, indent=1) + "\n")
        if partial:
            print(f"usps: interrupted: {summary['runs']} of {a.n} runs kept in {out / (name + '.csv')}",
                  file=sys.stderr)
            return EXIT_INTERRUPTED
        plots.sweep(table, out / "sweep.png")
    print(json.dumps(summary), file=sys.stderr)
    return 0


def cmd_scenarios(a):
    from usps import scenarios

    if a.name:
        if a.name not in scenarios.builtin_names():
            raise UspsError("scenario", f"{short(a.name)} is not built in ({', '.join(scenarios.builtin_names())})")
        print((scenarios.BUILTIN_DIR / f"{a.name}.toml").read_text(), end="")
        return 0
    for name in scenarios.builtin_names():
        sc = scenarios.load(name)
        print(f"{name:8s} {sc.family:8s} {sc.description}")
    return 0


def parser():
    from usps import spec

    ap = argparse.ArgumentParser(prog="usps", description="UAV slung-payload simulation through the generated C.")
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="one closed-loop run to CSV (or .npz)")
    s.add_argument("--scenario", required=True, help="built-in name or a TOML file")
    s.add_argument("--controller", help=f"payload: {', '.join(spec.PAYLOAD_CONTROLLERS)}; "
                                        f"UAV: {', '.join(spec.UAV_CONTROLLERS)}")
    s.add_argument("--saturation", choices=spec.SATURATIONS)
    s.add_argument("--duration", type=float)
    s.add_argument("--dt", type=float)
    s.add_argument("--sample-dt", type=float, default=0.01, help="output sample period (s)")
    s.add_argument("--param", action="append", metavar="NAME=VALUE", help="m_q, m_p, l, g, Jxx, Jyy, Jzz, gains")
    s.add_argument("--init", action="append", metavar="NAME=VALUE", help="qx..., g1, g2, phi, theta, psi, rates")
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_simulate)

    r = sub.add_parser("report", help="reproduce Fig. 2 and Fig. 3, with metrics.md")
    r.add_argument("--out", required=True)
    r.set_defaults(func=cmd_report)

    n = sub.add_parser("animate", help="3D animation (GIF)")
    n.add_argument("--scenario", required=True)
    n.add_argument("--controller")
    n.add_argument("--duration", type=float)
    n.add_argument("--out", required=True)
    n.set_defaults(func=cmd_animate)

    w = sub.add_parser("sweep", help="Monte Carlo over initial conditions (batch C API, several threads)")
    w.add_argument("--scenario", default="fig2a")
    w.add_argument("--controller")
    w.add_argument("--n", type=int, default=1000)
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--spread", type=float, default=0.5, help="± initial position perturbation (m)")
    w.add_argument("--gamma-max", type=float, default=10.0, help="± initial swing angles (deg)")
    w.add_argument("--duration", type=float)
    w.add_argument("--dt", type=float)
    w.add_argument("--threads", type=int, default=2)
    w.add_argument("--param", action="append", metavar="NAME=VALUE")
    w.add_argument("--out", required=True)
    w.set_defaults(func=cmd_sweep)

    c = sub.add_parser("scenarios", help="list the built-in scenarios, or print one as TOML to copy and edit")
    c.add_argument("name", nargs="?")
    c.set_defaults(func=cmd_scenarios)
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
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
