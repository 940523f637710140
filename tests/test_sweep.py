"""Issue 16: sweeps over any field, on threads or Dask, resumable Parquet results that lose no run."""

import json
import os
import signal
import threading

import numpy as np
import pytest

from usps import sim
from usps.analysis import sweep
from usps.settings import scenarios
from usps.settings.config import UspsError

SHORT = dict(duration=5.0, dt=0.005)


def columns(t, skip=("status_name",)):
    return {c: np.asarray(t.column(c)) for c in t.column_names if c not in skip}


def assert_same(a, b):
    ca, cb = columns(a), columns(b)
    assert list(ca) == list(cb)
    for c in ca:
        assert np.array_equal(ca[c], cb[c]), c


def test_specs_sample_what_they_say():
    u = np.linspace(0.001, 0.999, 999)
    drawn = sweep.parse("m_p=uniform:0.1:0.3").sample(u)
    assert np.all((drawn > 0.1) & (drawn < 0.3))
    assert set(sweep.parse("noise.seed=choice:1,2,7").sample(u)) == {1.0, 2.0, 7.0}
    assert list(sweep.parse("kc1=grid:1:3:3").grid()) == [1.0, 2.0, 3.0]
    z = sweep.parse("g1=normal:0.1:0.02").sample(sweep._uniforms(3, 0, 0, 20000))
    assert abs(z.mean() - 0.1) < 4 * 0.02 / np.sqrt(20000) and abs(z.std() / 0.02 - 1) < 0.03
    # the draws of a run depend on its id alone, not on where its chunk starts
    whole = sweep._uniforms(5, 1, 0, 100)
    assert np.array_equal(np.concatenate([sweep._uniforms(5, 1, 0, 37), sweep._uniforms(5, 1, 37, 100)]), whole)
    assert np.all((whole > 0) & (whole < 1))


@pytest.mark.parametrize("text,field", [("m_p", "--vary"), ("m_p=beta:1:2", "--vary m_p"),
                                        ("m_p=uniform:0.3:0.1", "--vary m_p"), ("m_p=normal:0:0", "--vary m_p"),
                                        ("m_p=grid:0:1:0", "--vary m_p"), ("m_p=grid:0:1:2.5", "--vary m_p"),
                                        ("m_p=choice:", "--vary m_p"), ("m_p=uniform:0:nan", "--vary m_p")])
def test_malformed_specs_are_refused_by_name(text, field):
    with pytest.raises(UspsError) as e:
        sweep.parse(text)
    assert e.value.field == field


@pytest.mark.parametrize("vary,field", [("params.mq=uniform:1:2", "--vary params.mq"),
                                        ("wind.speed=uniform:0:1", "--vary wind.speed"),
                                        ("tables.x=uniform:0:1", "--vary tables.x"),
                                        ("m_p=uniform:-1:0", "--vary m_p"), ("xyz=uniform:0:1", "--vary xyz"),
                                        ("kc1[5]=uniform:1:2", "--vary kc1[5]")])
def test_fields_and_values_are_checked_before_any_run(tmp_path, vary, field):
    with pytest.raises(UspsError) as e:
        sweep.run("fig2a", [vary], n=2, out=tmp_path, **SHORT)
    assert e.value.field == field
    assert not any((tmp_path / "runs").glob("*.parquet"))


def test_bad_engine_arguments(tmp_path):
    for kw, field in ((dict(n=0), "n"), (dict(threads=0), "threads"), (dict(engine="spark"), "--engine"),
                      (dict(engine="dask", workers=0), "workers")):
        with pytest.raises(UspsError) as e:
            sweep.run("fig2a", ["m_p=uniform:0.1:0.3"], out=tmp_path, **{"n": 2, **kw}, **SHORT)
        assert e.value.field == field
    with pytest.raises(UspsError) as e:
        sweep.run("fig2a", ["m_p=uniform:0.1:0.3"], n=2, out=tmp_path / "x", engine="dask",
                  scheduler="tcp://127.0.0.1:9", **SHORT)
    assert e.value.field == "--scheduler" and "cannot reach" in e.value.rule


def test_grid_times_random_draws_and_exact_column_names(tmp_path):
    varies = ["kc1=grid:1.5:2.5:3", "gains.kc2=grid:3:5:2", "initial.g1=uniform:-0.1:0.1",
              "wind.intensity=choice:0,0.3"]
    sc = scenarios.load("fig2a")
    sc = scenarios.from_dict("windy", {"family": "payload", "duration": 5.0, "wind": {"turbulence": "dryden"},
                                       "initial": {"qz": 1.5}, "trajectory": {"center": [0.5, 1.0, 2.5]}})
    summary = sweep.run(sc, varies, n=4, seed=9, out=tmp_path, chunk=5, **SHORT)
    t = sweep.read(tmp_path)
    assert summary["runs"] == t.num_rows == 3 * 2 * 4 and summary["grid_shape"] == [3, 2]
    c = columns(t)
    for name in ("kc1", "gains.kc2", "initial.g1", "wind.intensity"):
        assert name in c
    assert list(c["run"]) == list(range(24))
    # the grid is the Cartesian product, four draws per point
    pairs = {(a, b) for a, b in zip(c["kc1"], c["gains.kc2"])}
    assert pairs == {(a, b) for a in (1.5, 2.0, 2.5) for b in (3.0, 5.0)}
    assert np.all(np.abs(c["initial.g1"]) < 0.1) and set(c["wind.intensity"]) <= {0.0, 0.3}
    assert (tmp_path / "heatmap.png").stat().st_size > 0 and (tmp_path / "sweep.png").stat().st_size > 0
    # one row is the run it says: its settling time is that of a single simulation with those values
    k = 13
    one = sweep.apply(sc, {name: c[name][k] for name in ("kc1", "gains.kc2", "initial.g1", "wind.intensity")})
    cfg = one.config()
    import dataclasses

    r = sim.simulate(dataclasses.replace(cfg, stream=k), x0=one.initial_state(cfg), **SHORT)
    assert r.status_name == t.column("status_name")[k].as_py()
    assert np.linalg.norm(r.position[-1] - r.qd[-1]) == pytest.approx(c["final_error"][k], rel=1e-12)


def test_results_are_bit_identical_across_engines_threads_and_chunk_sizes(tmp_path):
    varies = ["m_p=uniform:0.1:0.3", "initial.qx=normal:-0.5:0.2", "noise.seed=choice:1,2,3"]
    sc = scenarios.from_dict("noisy", {"family": "payload", "loop": {"control_rate_hz": 100.0},
                                       "noise": {"position": 0.01}, "initial": {"qz": 1.5},
                                       "trajectory": {"center": [0.5, 1.0, 2.5]}})
    base = sweep.run(sc, varies, n=60, seed=4, out=tmp_path / "a", chunk=64, threads=1, **SHORT)
    reference = sweep.read(tmp_path / "a")
    sweep.run(sc, varies, n=60, seed=4, out=tmp_path / "b", chunk=7, threads=2, **SHORT)
    assert_same(sweep.read(tmp_path / "b"), reference)
    sweep.run(sc, varies, n=60, seed=4, out=tmp_path / "c", chunk=11, engine="dask", workers=2, **SHORT)
    assert_same(sweep.read(tmp_path / "c"), reference)
    other = sweep.run(sc, varies, n=60, seed=5, out=tmp_path / "d", chunk=64, **SHORT)
    assert not np.array_equal(columns(sweep.read(tmp_path / "d"))["m_p"], columns(reference)["m_p"])
    assert base["runs"] == other["runs"] == 60


def test_a_finished_sweep_run_again_does_no_work_and_another_is_refused(tmp_path, monkeypatch):
    sweep.run("fig2a", ["kc1=grid:1:3:4"], n=3, out=tmp_path, chunk=5, **SHORT)
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").iterdir()}

    def no_work(*a, **k):
        raise AssertionError("a finished chunk was run again")

    monkeypatch.setattr(sweep, "run_chunk", no_work)
    summary = sweep.run("fig2a", ["kc1=grid:1:3:4"], n=3, out=tmp_path, chunk=5, **SHORT)
    assert summary["runs"] == 12 and not summary["partial"]
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").iterdir()} == before
    with pytest.raises(UspsError) as e:
        sweep.run("fig2a", ["kc1=grid:1:3:5"], n=3, out=tmp_path, **SHORT)
    assert e.value.field == "--out" and "another sweep" in e.value.rule


def test_an_interrupted_sweep_resumes_to_the_same_results(tmp_path, monkeypatch):
    varies = ["m_p=uniform:0.1:0.3"]
    sweep.run("fig2a", varies, n=50, out=tmp_path / "whole", chunk=8, **SHORT)
    real, calls = sweep.run_chunk, []

    def interrupt_at_third(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(sweep, "run_chunk", interrupt_at_third)
    with pytest.raises(sweep.Interrupted) as e:
        sweep.run("fig2a", varies, n=50, out=tmp_path / "cut", chunk=8, threads=1, **SHORT)
    assert e.value.summary["partial"] and e.value.summary["runs"] == 16
    monkeypatch.setattr(sweep, "run_chunk", real)
    sweep.run("fig2a", varies, n=50, out=tmp_path / "cut", chunk=13, **SHORT)  # a new chunk size resumes too
    assert_same(sweep.read(tmp_path / "cut"), sweep.read(tmp_path / "whole"))


def test_a_worker_killed_mid_sweep_loses_no_run(tmp_path):
    from dask.distributed import Client, LocalCluster

    varies = ["m_p=uniform:0.1:0.3", "initial.g1=uniform:-0.1:0.1"]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        killed = threading.Event()

        def kill_one_after_first_chunk(done, total):
            if done > 0 and not killed.is_set():
                killed.set()
                os.kill(pids[0], signal.SIGKILL)

        summary = sweep.run("fig2a", varies, n=240, out=tmp_path / "dask", chunk=10, engine="dask", client=client,
                            progress=kill_one_after_first_chunk, duration=10.0, dt=0.005)
    assert killed.is_set()
    t = sweep.read(tmp_path / "dask")
    assert summary["runs"] == 240 and sorted(np.asarray(t.column("run"))) == list(range(240))
    sweep.run("fig2a", varies, n=240, out=tmp_path / "threads", chunk=10, duration=10.0, dt=0.005)
    assert_same(t, sweep.read(tmp_path / "threads"))


def test_convergence_is_judged_against_the_moving_reference(tmp_path):
    # fig3a's reference has a cosine term at the end; judged against it, small perturbations all converge
    summary = sweep.run("fig3a", ["initial.qx=uniform:-0.05:0.05"], n=8, out=tmp_path, duration=60.0, dt=0.01)
    assert summary["converged"] == 8


def test_the_summary_says_what_converged_means_and_keeps_the_parquets_units(tmp_path):
    summary = sweep.run("fig2a", ["initial.g1=uniform:-0.2:0.2"], n=6, out=tmp_path, duration=30.0, dt=0.01,
                        settle_tol=0.5)
    t = sweep.read(tmp_path)
    assert "settle_tol = 0.5 m" in summary["converged_means"] and summary["settle_tol_m"] == 0.5
    ok = (np.asarray(t.column("status")) == 0) & (np.asarray(t.column("final_error")) < 0.5)
    assert summary["converged"] == ok.sum() and 0 < ok.sum()
    assert t.schema.field("max_swing").metadata[b"unit"] == b"rad"
    assert summary["max_swing_rad"]["max"] == np.asarray(t.column("max_swing")).max()


def test_sweep_table_in_toml(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('family = "payload"\nduration = 3.0\n[initial]\nqz = 1.5\n[trajectory]\ncenter = [0.5, 1, 2.5]\n'
                    '[sweep]\nvary = ["kc1=grid:1:3:3", "m_p=uniform:0.1:0.3"]\nn = 2\nseed = 3\n')
    from usps import cli

    assert cli.main(["sweep", "--scenario", str(path), "--out", str(tmp_path / "o")]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["runs"] == 6 and summary["vary"] == ["kc1", "m_p"]
    path.write_text(path.read_text().replace("seed = 3", "sed = 3"))
    with pytest.raises(UspsError) as e:
        cli_kw = sweep.from_toml(scenarios.load(str(path)).sweep)  # noqa: F841
    assert e.value.field == "sweep.sed" and "did you mean seed" in str(e.value)


# --- edge cases of the API and of resuming (issue 31) ------------------------------------------------

def test_runs_on_many_routes_do_not_depend_on_the_chunking(tmp_path, monkeypatch):
    """Each run's waypoint table lives as long as its batch: with the bindings' cache of tables made smaller than a
    chunk, one chunk of all runs gives what small chunks give, and no run is refused."""
    from usps.core import bindings

    monkeypatch.setattr(bindings, "_KEEP", 4)
    sc = scenarios.from_dict("route", {"family": "payload", "initial": {"qz": 1.0},
                                       "trajectory": {"waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1.5]],
                                                      "times": [0, 4, 8]}})
    varies = ["trajectory.times[1]=uniform:3:5"]
    sweep.run(sc, varies, n=24, out=tmp_path / "one", chunk=24, duration=2.0, dt=0.01)
    sweep.run(sc, varies, n=24, out=tmp_path / "many", chunk=5, duration=2.0, dt=0.01)
    one = sweep.read(tmp_path / "one")
    assert_same(one, sweep.read(tmp_path / "many"))
    assert set(np.asarray(one.column("status"))) == {0}
    assert len(set(np.asarray(one.column("final_error")))) == 24  # 24 routes, 24 outcomes


@pytest.mark.parametrize("kwargs,field,words", [
    (dict(out=None), "out", "must be a folder path"),
    (dict(varies="kc1=grid:1:2:2"), "varies", "must be a list"),
    (dict(varies={"kc1": "grid:1:2:2"}), "varies", "must be a list"),
    (dict(varies=[3]), "--vary", "must be NAME=SPEC"),
    (dict(settle_tol=float("nan")), "settle_tol", "must be finite"),
    (dict(settle_tol=-0.1), "settle_tol", "must be > 0"),
    (dict(workers=2), "--workers", "no effect with --engine threads"),
    (dict(scheduler="tcp://localhost:1"), "--scheduler", "no effect with --engine threads"),
    (dict(precision="half"), "precision", "must be 'double' or 'single'"),
    (dict(varies=["m_p=uniform:0.1:0.3", "params.m_p=uniform:0.1:0.3"]), "--vary params.m_p", "vary it once"),
    (dict(varies=["kc1=grid:1:2:2", "gains.kc1[1]=grid:1:2:2"]), "--vary gains.kc1[1]", "vary it once"),
    (dict(varies=[f"{g}=grid:1:2:1000000" for g in ("kc1", "kc2", "kc3", "ktau1")]), "n", "at most 1000000000"),
    # Vary objects built in Python obey the rules of the text they could be parsed from
    (dict(varies=lambda: [sweep.Vary("kc1", "grid", (1, 2, 0))]), "--vary kc1", "needs a whole n"),
    (dict(varies=lambda: [sweep.Vary("kc1", "uniform", (1,))]), "--vary kc1", "must be uniform:a:b"),
    (dict(varies=lambda: [sweep.Vary("kc1", "beta", (1, 2))]), "--vary kc1", "SPEC must start with one of"),
    (dict(varies=lambda: [sweep.Vary("kc1", "choice", ("a",))]), "--vary kc1", "must be choice:v1,v2,..."),
    (dict(varies=lambda: [sweep.Vary("kc1", "normal", (2, -1))]), "--vary kc1", "needs sigma > 0"),
    # a point in the middle of a grid that the command line would refuse: 150 Hz is not a whole number of 5 ms steps
    (dict(varies=["loop.control_rate_hz=grid:100:200:3"]), "--vary run 1", "not a whole number of integration"),
    # a drawn motor time constant below what RK4 at this dt resolves
    (dict(varies=["actuators.motor_time_constant=uniform:0.005:0.05"], scenario="lagged"), "--vary run",
     "too large for the model's fastest"),
])
def test_bad_sweeps_are_refused_before_any_run(tmp_path, kwargs, field, words):
    kwargs = {"varies": ["kc1=grid:1:2:2"], "out": tmp_path / "o", "duration": 1.0, **kwargs}
    scenario = kwargs.pop("scenario", "fig2a")
    if scenario == "lagged":  # at dt = 5 ms RK4 resolves a motor lag of 10 ms and longer
        scenario = scenarios.from_dict("lagged", {"family": "payload", "actuators": {
            "arm_length": 0.2, "yaw_coefficient": 0.016, "rotor_thrust_max": 8.0, "motor_time_constant": 0.04}})
        kwargs["dt"] = 0.005
    with pytest.raises(UspsError) as e:
        if callable(kwargs["varies"]):  # a Vary refuses itself when it is made
            kwargs["varies"] = kwargs["varies"]()
        sweep.run(scenario, **kwargs)
    assert e.value.field.startswith(field) and words in e.value.rule, str(e.value)
    assert not (tmp_path / "o" / "runs").exists() or not list((tmp_path / "o" / "runs").iterdir())


def test_read_names_what_is_not_a_sweep(tmp_path):
    (tmp_path / "file").write_text("x")
    for where in (tmp_path / "missing", tmp_path / "file", tmp_path):
        with pytest.raises(UspsError, match="is not a sweep's folder"):
            sweep.read(where)
    with pytest.raises(UspsError, match="must be a sweep's folder"):
        sweep.read(None)


def test_a_damaged_or_orphaned_sweep_folder_is_named_never_adopted(tmp_path):
    args = dict(n=2, out=tmp_path, chunk=2, duration=1.0)
    sweep.run("fig2a", ["kc1=grid:1:3:2"], **args)
    meta, runs = tmp_path / "sweep.json", tmp_path / "runs"
    chunk = sorted(runs.iterdir())[0]
    good = chunk.read_bytes()
    chunk.write_bytes(b"")
    with pytest.raises(UspsError) as e:
        sweep.run("fig2a", ["kc1=grid:1:3:2"], **args)
    assert chunk.name in e.value.rule and "delete it and run the same command again" in e.value.rule
    with pytest.raises(UspsError, match=chunk.name):
        sweep.read(tmp_path)
    chunk.write_bytes(good)
    meta.write_text('{"scenario": "fig2a", "n":')
    with pytest.raises(UspsError) as e:
        sweep.run("fig2a", ["kc1=grid:1:3:2"], **args)
    assert "sweep.json is damaged" in e.value.rule
    meta.unlink()  # the chunks left alone cannot be told to be another sweep's: refused, not adopted
    with pytest.raises(UspsError) as e:
        sweep.run("fig2a", ["kc2=grid:1:3:2"], **args)
    assert "sweep.json is missing" in e.value.rule


def test_a_folder_whose_sweep_ran_nothing_takes_a_corrected_sweep(tmp_path, monkeypatch):
    def engine_down(*a, **k):
        raise UspsError("--scheduler", "cannot reach tcp://nowhere:1")

    monkeypatch.setattr(sweep, "_engine", engine_down)
    with pytest.raises(UspsError, match="cannot reach"):
        sweep.run("fig2a", ["kc1=grid:1:3:2"], out=tmp_path, duration=0.5)
    monkeypatch.undo()
    summary = sweep.run("fig2a", ["kc1=grid:1:3:3"], out=tmp_path, duration=0.5)  # another grid: nothing to mix
    assert summary["runs"] == 3 and json.loads((tmp_path / "sweep.json").read_text())["runs"] == 3
    with pytest.raises(UspsError, match="holds another sweep"):  # once it has runs, the folder is that sweep's
        sweep.run("fig2a", ["kc1=grid:1:3:4"], out=tmp_path, duration=0.5)


def test_each_column_carries_its_unit_and_one_axis_keeps_the_others(tmp_path):
    import pyarrow.parquet as pq

    sc = scenarios.from_dict("units", {"family": "payload", "loop": {"control_rate_hz": 100.0},
                                       "controller_model": {"l": 1.0}})
    varies = ["m_p=uniform:0.1:0.3", "initial.g1=uniform:-0.1:0.1", "kc1[0]=choice:1,3", "disturbance[0]=grid:0:0.1:2",
              "disturbance[1]=choice:0.2", "Jxx=uniform:0.01:0.02", "controller_model.l=uniform:0.9:1.1",
              "initial.dqx=uniform:0:1"]
    sweep.run(sc, varies, n=2, out=tmp_path, duration=0.1)
    chunk = sorted((tmp_path / "runs").iterdir())[0]
    units = {f.name: f.metadata[b"unit"].decode() for f in pq.read_schema(chunk)}
    assert units == {"run": "", "m_p": "kg", "initial.g1": "rad", "kc1[0]": "", "disturbance[0]": "m/s^2",
                     "disturbance[1]": "m/s^2", "Jxx": "kg m^2", "controller_model.l": "m", "initial.dqx": "m/s",
                     "status": "", "status_name": "", "stop_time": "s", "settling_time": "s", "final_error": "m",
                     "max_swing": "rad", "min_tension": "N", "converged": ""}
    # varying one axis of a field the scenario leaves at its default keeps the default's other axes (the paper's
    # gains, here), and two axes of one vector both hold
    one = sweep.apply(sc, {"kc1[0]": 3.0, "disturbance[0]": 0.1, "disturbance[1]": 0.2})
    assert one.gains["kc1"] == (3.0, 2.0, 2.0) and one.disturbance == (0.1, 0.2, 0.0)
