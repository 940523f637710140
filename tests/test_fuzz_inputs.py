"""Property-based fuzzing of every user-facing input path: scenario TOML (parsed data and raw bytes), the
command line, and the bindings. The property: valid input works, anything else is UspsError (exit 2 with one
line on the command line) — never another exception, a traceback or a crash."""


import numpy as np
from hypothesis import HealthCheck, given, settings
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
              "--chunk"],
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
