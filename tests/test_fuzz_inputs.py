"""Property-based fuzzing of every user-facing input path: scenario TOML (parsed data and raw bytes), the
command line, and the bindings. The property: valid input works, anything else is UspsError (exit 2 with one
line on the command line) — never another exception, a traceback or a crash."""


import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from usps import cli, spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import Gains, Params, SimConfig, UspsError

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

numbers = st.one_of(st.integers(-10**500, 10**500), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0, 1, -1, 0.5, 1e-300, 1e308, 2.0, 30.0]))
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)
TABLE_KEYS = {"params": scenarios.PARAM_NAMES + ("J", "mass"), "gains": scenarios.GAIN_NAMES + ("kp",),
              "initial": spec.PAYLOAD_STATE + ("dtheta", "zz"), "trajectory": scenarios.TRAJECTORY_NAMES + ("w",)}
TOP = ("description", "family", "controller", "saturation", "duration", "dt", "disturbance", "thrust_max",
       "torque_max", "stop_on_slack", "wind")


def table(name):
    keys = st.sampled_from(TABLE_KEYS[name])
    return st.one_of(st.dictionaries(keys, values, max_size=4), values)


scenario_data = st.fixed_dictionaries(
    {"family": st.one_of(st.sampled_from(spec.FAMILIES), values)},
    optional={**{k: values for k in TOP if k != "family"},
              **{k: table(k) for k in TABLE_KEYS}, "controller": st.sampled_from(["pd", "pid", "nested-sat", "x"])})


@FUZZ
@given(scenario_data)
def test_scenario_data_is_accepted_or_refused_by_name(data):
    try:
        sc = scenarios.from_dict("fuzz", data)
        cfg = sc.config()
        x0 = sc.initial_state(cfg)
    except UspsError:
        return
    assert np.all(np.isfinite(x0)) and len(x0) == len(cfg.state_names)


FIG2A = (scenarios.BUILTIN_DIR / "fig2a.toml").read_bytes()


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(FIG2A)), st.binary(min_size=0, max_size=4), st.integers(0, 4)),
                min_size=1, max_size=4))
def test_mutated_scenario_bytes_are_accepted_or_refused(tmp_path_factory, edits):
    text = bytearray(FIG2A)
    for at, insert, drop in edits:
        text[at:at + drop] = insert
    path = tmp_path_factory.mktemp("toml") / "m.toml"
    path.write_bytes(bytes(text))
    try:
        sc = scenarios.load(path)
        sc.initial_state(sc.config())
    except UspsError:
        pass


ARG_VALUES = st.sampled_from(["0", "-1", "nan", "inf", "-inf", "1e308", "5e-324", "1e-300", "abc", "", "0.05",
                              "0.01", "2", "1e400", "99999999999", "3,3,3", "x=1", "l=0", "g1=2", "kc1=2",
                              "m_p=uniform:0.1:0.3", "kc1=grid:1:3:2", "g1=normal:0:0.01", "x=choice:",
                              "wind.mean[0]=choice:0,1", "g1=grid:0:1:1e9"])
_FOLDERS = __import__('itertools').count()
OPTIONS = {
    "simulate": ["--duration", "--dt", "--sample-dt", "--param", "--init", "--controller", "--saturation"],
    "sweep": ["--n", "--seed", "--spread", "--gamma-max", "--duration", "--dt", "--threads", "--param", "--vary",
              "--chunk", "--workers", "--scheduler", "--vary", "--vary"],
}


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(st.sampled_from(sorted(OPTIONS)), st.data())
def test_command_line_exits_0_2_or_3_with_one_line(tmp_path, capsys, command, data):
    opts = data.draw(st.lists(st.tuples(st.sampled_from(OPTIONS[command]), ARG_VALUES), max_size=3))
    argv = [command, "--scenario", data.draw(st.sampled_from(["fig2a", "fig3b", "nope", "/dev/null"]))]
    for opt, value in opts:
        argv += [opt, value]
    # keep accepted runs short: a valid duration is capped by the last --duration given
    argv += ["--duration", "0.05"] if not any(o == "--duration" for o, _ in opts) else []
    if command == "sweep":
        argv += ["--n", "3"] if not any(o == "--n" for o, _ in opts) else []
    # a fresh folder per example: a sweep folder belongs to one sweep
    argv += ["--out", str(tmp_path / ("r.csv" if command == "simulate" else f"sweep{next(_FOLDERS)}"))]
    long_run = any(o == "--duration" and v in ("1e308", "99999999999", "1e400", "2") for o, v in opts)
    if long_run and any(o in ("--dt", "--sample-dt") and v in ("1e308", "2", "inf") for o, v in opts):
        return  # a legitimately long run: not what this fuzzes
    try:
        code = cli.main(argv)
    except SystemExit as e:  # argparse: a value of the wrong type, usage and one error line
        code = e.code
    err = capsys.readouterr().err
    assert code in (0, 2, 3), (argv, err)
    assert "Traceback" not in err
    if code == 2 and not err.startswith("usage:"):
        assert err.count("\n") == 1, err


arrays = st.one_of(
    st.integers(0, 40).flatmap(lambda n: st.lists(st.floats(-2, 2), min_size=n, max_size=n)),
    st.tuples(st.integers(0, 6), st.integers(0, 20)).map(lambda s: np.zeros(s)),
    st.sampled_from([None, "abc", np.array([None] * 16, dtype=object), np.zeros(16, dtype=bool), 3.0]),
)


@FUZZ
@given(arrays, arrays, arrays, arrays)
def test_bindings_take_any_argument_without_crashing(x, qd, chibar, d):
    L = bindings.lib()
    for gains in (Gains(), Gains(equation=31)):
        params = Params() if gains.has_payload else Params(m_p=0)
        try:
            status, out = L.control(params, gains, x, qd, chibar=chibar, d=d)
        except UspsError:
            continue
        assert status != 0 or np.all(np.isfinite(out["tau"]))
    cfg = SimConfig()
    for call in (lambda: L.derivative(cfg, 0.0, x), lambda: L.run(cfg, x, 0.01, 2),
                 lambda: L.batch([cfg], x, 0.01, 2), lambda: L.call("usps_fdyn", x, qd, chibar, d)):
        try:
            call()
        except UspsError:
            pass


# --- the surfaces of issue 31: Controller, Waypoints, the sweep API and its folders ---------------------------------

SOME = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.function_scoped_fixture])
times = st.one_of(numbers, st.booleans(), st.text(max_size=4), st.none(), st.just(np.zeros(2)))
states = st.one_of(st.lists(st.floats(-3, 3), min_size=16, max_size=16).map(np.array), arrays,
                   st.sampled_from([np.full(16, np.nan), np.full(16, 1e308), np.zeros(12)]))
CONTROLLER_TABLES = st.fixed_dictionaries({}, optional={
    "loop": st.just({"control_rate_hz": 100.0}),
    "controller_model": st.fixed_dictionaries({}, optional={"m_p": st.floats(0.05, 0.5), "l": st.floats(0.5, 2)}),
    "estimator": st.fixed_dictionaries({"disturbance": st.sampled_from(["none", "observer"])}),
    "commands": st.fixed_dictionaries({"derivatives": st.sampled_from(["model", "filter"])}),
    "disturbance": st.fixed_dictionaries({"constant": st.just([0.1, 0.0, -0.1]), "known": st.booleans()}),
})


uav_states = st.one_of(st.lists(st.floats(-3, 3), min_size=12, max_size=12).map(np.array), states)
steady_times = st.lists(st.floats(0, 0.05), min_size=1, max_size=6).map(lambda d: list(np.cumsum(d)))


@SOME
@given(CONTROLLER_TABLES, st.sampled_from([("payload", "pd"), ("uav", "pid")]), st.data())
def test_a_controller_refuses_by_name_and_a_refused_step_changes_nothing(tables, plant, data):
    """Any scenario tables and any (t, x) sequence: each step is a finite command, UspsError or CError; and a
    refused step leaves the controller as it was (the valid steps alone give the same commands)."""
    import warnings

    import usps

    family, controller = plant
    if family == "uav":
        tables = {**tables, "controller_model": {}, "params": {"m_p": 0.0}}
    try:
        sc = scenarios.from_dict("fuzz", {"family": family, "initial": {"qz": 1.0}, **tables})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", usps.validate.UspsWarning)
            ctrl, clean = usps.Controller(sc, controller), usps.Controller(sc, controller)
    except UspsError:
        return
    at = data.draw(st.one_of(steady_times, st.lists(times, min_size=1, max_size=6)))
    steps = [(t, data.draw(uav_states if family == "uav" else states)) for t in at]
    for t, x in steps:
        try:
            F, tau = ctrl.step(t, x)
        except (UspsError, usps.CError) as e:
            event(type(e).__name__)
            continue
        event("stepped")
        assert np.isfinite(F) and np.all(np.isfinite(tau))
        F2, tau2 = clean.step(t, x)
        assert F == F2 and np.array_equal(tau, tau2)
        assert np.array_equal(ctrl.integrator, clean.integrator)


coordinates = st.one_of(st.floats(-5, 5), numbers, st.booleans(), st.text(max_size=3))
# a route as a user writes one (often valid: spread segments), or anything
valid_routes = st.integers(2, 5).flatmap(lambda n: st.tuples(
    st.lists(st.lists(st.floats(-5, 5), min_size=3, max_size=3), min_size=n, max_size=n),
    st.one_of(st.lists(st.floats(0.5, 5), min_size=n - 1, max_size=n - 1).map(lambda d: [0.0, *np.cumsum(d)]),
              st.none()),
    st.one_of(st.none(), st.floats(0.1, 10)),
    st.one_of(st.none(), st.lists(st.floats(-3, 3), min_size=n, max_size=n))).map(
        lambda r: r if (r[1] is None) != (r[2] is None) else (r[0], r[1], None if r[1] is not None else 1.0, r[3])))
routes = st.one_of(valid_routes, st.integers(2, 5).flatmap(lambda n: st.tuples(
    st.lists(st.lists(coordinates, min_size=0, max_size=4), min_size=0, max_size=n + 1),
    st.one_of(st.lists(st.floats(0, 60), min_size=n, max_size=n).map(sorted), st.lists(times, max_size=n + 1),
              st.none()),
    st.one_of(st.none(), numbers),
    st.one_of(st.none(), st.lists(times, max_size=n)))))


@SOME
@given(routes, st.lists(st.floats(-10, 70), max_size=4))
def test_a_route_is_refused_by_name_or_passes_through_its_waypoints(route, at):
    from usps.settings.trajectory import Waypoints

    points, times_, speed, yaw = route
    try:
        w = Waypoints(points, times=times_, speed=speed, yaw=yaw)
    except UspsError:
        event("refused")
        return
    event("a route")
    p = np.array(w.points)
    scale = max(1.0, np.abs(p).max())
    for t, q in zip(w.knots, p):
        assert np.abs(w.eval(t)[0] - q).max() <= 1e-9 * scale * 2
        assert np.abs(bindings.lib().reference_at(w, t)[0][0] - q).max() <= 1e-9 * scale * 2
    for t in at:
        assert np.all(np.isfinite(w.eval(t))) and np.all(np.isfinite(w.yaw_at(t)))


GOOD_VARY = st.sampled_from(["kc1=grid:1:3:2", "m_p=uniform:0.1:0.3", "initial.g1=normal:0:0.05",
                             "kc1[0]=choice:1,2", "loop.control_rate_hz=choice:100,200", "kc2=grid:3:5:2"])
BAD_VARY = st.sampled_from(["params.m_p=uniform:0.1:0.3", "loop.control_rate_hz=grid:100:200:3", "kc9=grid:1:2:2",
                            "m_p=uniform:-1:1", "x", 3, None, "noise.seed=choice:1,2"])
GOOD_ARGS = st.fixed_dictionaries({}, optional={
    "n": st.integers(1, 3), "seed": st.integers(0, 3), "chunk": st.integers(1, 5),
    "settle_tol": st.floats(0.01, 1.0), "threads": st.integers(1, 2),
    "precision": st.sampled_from(["double", "single"]),
    "dt": st.sampled_from([0.005, 0.01])})
BAD_ARGS = st.fixed_dictionaries({}, optional={
    "n": st.one_of(st.integers(-1, 4), numbers), "seed": st.one_of(st.integers(-1, 3), numbers),
    "chunk": st.one_of(st.integers(0, 5), numbers), "settle_tol": numbers, "threads": st.integers(0, 3),
    "workers": st.one_of(st.none(), st.integers(0, 2)), "scheduler": st.one_of(st.none(), st.text(max_size=5)),
    "precision": st.sampled_from(["double", "single", "half", 2]), "engine": st.sampled_from(["threads", "gpu", 1]),
    "dt": st.sampled_from([0.005, 0.01, 0.0, -1.0, 1e308, "0.01"]),
})
SWEEP_VARIES = st.one_of(st.lists(GOOD_VARY, max_size=2, unique=True),
                         st.lists(st.one_of(GOOD_VARY, BAD_VARY), max_size=3), BAD_VARY,
                         st.dictionaries(st.text(max_size=3), GOOD_VARY))


@SOME
@given(SWEEP_VARIES, st.one_of(GOOD_ARGS, BAD_ARGS), st.sampled_from(["folder", "folder", None, "file", 3]))
def test_the_sweep_api_runs_every_run_or_refuses_by_name(tmp_path, varies, kwargs, out):
    from usps.analysis import sweep

    where = {"folder": tmp_path / f"s{next(_FOLDERS)}", "file": tmp_path / "f", None: None, 3: 3}[out]
    if out == "file":
        where.write_text("x")
    try:
        summary = sweep.run("fig2a", varies, out=where, duration=0.05, **kwargs)
    except UspsError:
        event("refused")
        return
    event("ran")
    assert summary["runs"] == summary["requested"] and not summary["partial"]
    t = sweep.read(where)
    assert sorted(np.asarray(t.column("run"))) == list(range(summary["requested"]))
    assert set(np.asarray(t.column("status_name"))) <= {"USPS_OK", "USPS_E_SWING", "USPS_E_SLACK", "USPS_E_NONFINITE",
                                                        "USPS_E_TILT"} - set()


DAMAGE = st.sampled_from(["none", "delete sweep.json", "garble sweep.json", "empty chunk", "garble chunk",
                          "delete chunk", "foreign file", "delete runs"])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(DAMAGE, st.sampled_from(["same", "other grid", "other chunk"]))
def test_a_resumed_sweep_gives_its_own_results_or_names_the_damage(tmp_path, damage, again):
    """Whatever happened to a sweep's folder, running into it again either yields exactly the runs a fresh folder
    yields or refuses naming the file; it never adopts another sweep's or a damaged chunk's runs."""
    from usps.analysis import sweep

    folder = tmp_path / f"r{next(_FOLDERS)}"
    base = dict(n=3, duration=0.05, chunk=2)
    sweep.run("fig2a", ["kc1=grid:1:3:2"], out=folder, **base)
    chunks = sorted((folder / "runs").glob("chunk-*.parquet"))
    if damage == "delete sweep.json":
        (folder / "sweep.json").unlink()
    elif damage == "garble sweep.json":
        (folder / "sweep.json").write_text("{")
    elif damage == "empty chunk":
        chunks[0].write_bytes(b"")
    elif damage == "garble chunk":
        chunks[-1].write_bytes(b"PAR1" + b"x" * 40)
    elif damage == "delete chunk":
        chunks[1].unlink()
    elif damage == "foreign file":
        (folder / "runs" / "notes.txt").write_text("mine")
    elif damage == "delete runs":
        for c in chunks:
            c.unlink()
    varies = ["kc1=grid:1:3:3"] if again == "other grid" else ["kc1=grid:1:3:2"]
    kw = {**base, "chunk": 4} if again == "other chunk" else base
    try:
        sweep.run("fig2a", varies, out=folder, **kw)
    except UspsError as e:
        assert e.field == "--out"
        event(f"{damage}: refused")
        return
    event(f"{damage}: resumed")
    fresh = tmp_path / f"fresh{next(_FOLDERS)}"
    sweep.run("fig2a", varies, out=fresh, **kw)
    a, b = sweep.read(folder), sweep.read(fresh)
    assert a.num_rows == b.num_rows
    for c in a.column_names:
        assert np.array_equal(np.asarray(a.column(c)), np.asarray(b.column(c))), c
