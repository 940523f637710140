"""The `usps` command: exit codes, one-line errors, files written."""

import csv
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from usps import cli
from usps.settings import scenarios


def run(args, capsys):
    code = cli.main(args)
    captured = capsys.readouterr()
    return code, captured.err


def read_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_simulate_writes_csv_with_required_columns(tmp_path, capsys):
    out = tmp_path / "r.csv"
    code, err = run(["simulate", "--scenario", "fig2a", "--controller", "nested-sat", "--duration", "5", "--out",
                     str(out)], capsys)
    assert code == 0, err
    header, data = read_csv(out)
    for col in ("t", "qx", "qy", "qz", "g1", "g2", "phi", "theta", "psi", "qd_x", "qd_y", "qd_z", "vqx", "dg1", "F",
                "tau_x", "tension", "status"):
        assert col in header
    assert len(data) == 501 and np.all(np.isfinite(data))
    assert data[0, header.index("qx")] == -0.5 and data[-1, header.index("t")] == pytest.approx(5.0)


def test_uav_scenario_and_overrides(tmp_path, capsys):
    out = tmp_path / "r.csv"
    code, err = run(["simulate", "--scenario", "fig3b", "--controller", "pid", "--duration", "2", "--param", "m_q=1.3",
                     "--param", "kc1=3", "--init", "qx=0.2", "--init", "dtheta=0.1", "--dt", "0.002",
                     "--out", str(out)],
                    capsys)
    assert code == 0, err
    header, data = read_csv(out)
    assert "g1" not in header and data[0, header.index("qx")] == 0.2
    # dθ/dt = 0.1 at θ = 10°, φ = 0: ω = W Θ̇ → ω_y = cos φ · 0.1
    assert data[0, header.index("wy")] == pytest.approx(0.1)


BAD_CLI = {
    "l must be > 0": ["--param", "l=0"],
    "m_q must be > 0": ["--param", "m_q=-1"],
    "g1 outside (-pi/2, pi/2)": ["--init", "g1=2"],
    "theta at or beyond the pitch singularity": ["--init", f"theta={math.pi / 2}"],
    "alpha must be in (0, 1]": ["--param", "alpha=1.5"],
    "kc2[0] must be > 0": ["--param", "kc2=0"],
    "dt must be finite and > 0": ["--dt", "0"],
    "duration must be finite and > 0": ["--duration", "-1"],
    "m_p must be finite": ["--param", "m_p=nan"],
    "controller must be one of": ["--controller", "pid"],  # a UAV controller on a payload scenario
    "bogus is not a setting": ["--param", "bogus=1"],
    "zz is not an initial-state name": ["--init", "zz=1"],
}


@pytest.mark.parametrize("message", sorted(BAD_CLI))
def test_bad_input_exits_2_with_one_line(message, tmp_path, capsys):
    out = tmp_path / "r.csv"
    args = ["simulate", "--scenario", "fig2a", "--out", str(out)] + BAD_CLI[message]
    code, err = run(args, capsys)
    assert code == 2
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not out.exists()


def test_unknown_scenario_and_malformed_toml(tmp_path, capsys):
    code, err = run(["simulate", "--scenario", "nope", "--out", str(tmp_path / "x.csv")], capsys)
    assert code == 2 and "scenario" in err
    bad = tmp_path / "bad.toml"
    bad.write_text("family = 'payload'\n[params\nm_q = 1\n")
    code, err = run(["simulate", "--scenario", str(bad), "--out", str(tmp_path / "x.csv")], capsys)
    assert code == 2 and "not valid TOML" in err
    bad.write_text("family = 'payload'\nwindy = 3\n")
    code, err = run(["simulate", "--scenario", str(bad), "--out", str(tmp_path / "x.csv")], capsys)
    assert code == 2 and "windy is not a scenario key (did you mean wind?)" in err
    bad.write_text("family = 'payload'\nwind = 3\n")
    code, err = run(["simulate", "--scenario", str(bad), "--out", str(tmp_path / "x.csv")], capsys)
    assert code == 2 and "wind must be a table" in err


def test_user_toml_copied_from_builtin(tmp_path, capsys):
    text = (scenarios.BUILTIN_DIR / "fig2a.toml").read_text().replace("m_p = 0.2", "m_p = 0.5")
    path = tmp_path / "mine.toml"
    path.write_text(text)
    code, err = run(["simulate", "--scenario", str(path), "--duration", "1", "--out", str(tmp_path / "m.csv")], capsys)
    assert code == 0, err


def test_slack_tether_stops_the_run_and_keeps_a_readable_csv(tmp_path, capsys):
    out = tmp_path / "slack.csv"
    code, err = run(["simulate", "--scenario", "slack", "--out", str(out)], capsys)
    assert code == 3
    assert "USPS_E_SLACK" in err and "stopped at t =" in err
    header, data = read_csv(out)
    assert np.all(np.isfinite(data)) and data[-1, header.index("status")] == 8
    assert np.all(data[:-1, header.index("status")] == 0) and data[:, header.index("tension")].min() > 0
    assert 1.0 < data[-1, header.index("t")] < 10.0


def test_sweep_and_scenarios(tmp_path, capsys):
    from usps.analysis import sweep

    code, err = run(["sweep", "--scenario", "fig2a", "--n", "40", "--duration", "20", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    t = sweep.read(tmp_path)
    assert t.num_rows == 40 and np.asarray(t.column("converged")).sum() == 40
    assert list(np.asarray(t.column("run"))) == list(range(40))
    assert (tmp_path / "sweep.png").stat().st_size > 0
    code, err = run(["scenarios"], capsys)
    assert code == 0


def test_console_script_is_installed(tmp_path):
    exe = shutil.which("usps") or str(pathlib_bin() / "usps")
    r = subprocess.run([exe, "simulate", "--scenario", "fig2a", "--param", "l=-2", "--out", str(tmp_path / "x.csv")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "usps: l must be > 0"


def pathlib_bin():
    import pathlib

    return pathlib.Path(sys.executable).parent


def test_animate_writes_a_gif(tmp_path, capsys):
    out = tmp_path / "a.gif"
    code, err = run(["animate", "--scenario", "fig2a", "--controller", "pd", "--duration", "1", "--out", str(out)],
                    capsys)
    assert code == 0, err
    assert out.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_animate_writes_an_mp4_with_the_video_extra(tmp_path, capsys):
    import imageio_ffmpeg  # noqa: F401  (usps[test] installs the video extra: this always runs in `make test`)
    out = tmp_path / "a.mp4"
    code, err = run(["animate", "--scenario", "fig2a", "--controller", "pd", "--duration", "2", "--out", str(out)],
                    capsys)
    assert code == 0, err
    assert out.read_bytes()[4:8] == b"ftyp"  # an ISO media file


def test_report_reproduces_the_figures_with_verdicts(tmp_path, capsys):
    code, err = run(["report", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    for name in ("fig2.png", "fig3.png", "fig2_other_controllers.png", "fig2a_pd_attitude_thrust_tension.png",
                 "fig3b_pid_attitude_thrust.png", "fig4.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    md = (tmp_path / "metrics.md").read_text()
    for claim in ("without overshoot", "(20) is slightly slower than (18)", "keeps a small steady error",
                  "PID (31) removes it", "(18): *settling time 8.5 s*", "(18) performs slightly better than (20)",
                  "steady swing errors below"):
        line = next(l for l in md.splitlines() if claim in l)
        assert "**agrees**" in line or "**does not agree**" in line
    assert md.count("| fig2a (18) pd |") == 1 and md.count("| fig3b (31) pid |") == 1
    assert "## Robustness to model error" in md
    for goal in ("Fig. 3(b) with the observer", "Fig. 2(a) with the wrong models above"):
        line = next(l for l in md.splitlines() if l.startswith(f"- {goal}"))
        assert "**met**" in line or "**missed**" in line
    # issue 28's validation, measured by the report
    assert (tmp_path / "slack_events.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "## Slack and re-tautening" in md
    for goal in ("S² against the paper's angles", "Drop test", "The slack scenario in hybrid mode"):
        line = next(l for l in md.splitlines() if l.startswith(f"- {goal}"))
        assert "**met**" in line and "**missed**" not in line, line


# --- issue: inputs that crashed or misled, interruptions, concurrent writers, full disks ----------------

BAD_RUNS = {
    "duration / dt = inf steps": ["simulate", "--duration", "1e308"],
    "duration / dt = inf steps ": ["simulate", "--dt", "5e-324"],
    "sample_dt must not exceed": ["simulate", "--sample-dt", "1e308"],
    "duration / dt = 2e+300 steps": ["simulate", "--duration", "2", "--dt", "1e-300"],
    "GiB of samples": ["simulate", "--duration", "1e6"],
    "--out must end in .csv or .npz or .parquet": ["simulate", "--out-name", "x.json"],
    "threads must be a whole number in [1,": ["sweep", "--threads", "0"],
    "seed must be a whole number in [0,": ["sweep", "--seed", "-1"],
    "--spread must be a number in (0, 1000] (m)": ["sweep", "--spread", "1e308"],
    "n must be a whole number in [1, 1000000000]": ["sweep", "--n", "99999999999"],
    "--vary m_p SPEC must start with one of uniform, normal, choice, grid": ["sweep", "--vary", "m_p=unifrm:0:1"],
    "--vary m_p must be uniform:a:b": ["sweep", "--vary", "m_p=uniform:0"],
    "--vary params.mp (mp is not a parameter (did you mean m_p?)": ["sweep", "--vary", "params.mp=uniform:0.1:0.3"],
    "--engine must be threads or dask": ["sweep", "--engine", "spark"],
    "workers must be a whole number in [1,": ["sweep", "--engine", "dask", "--workers", "0"],
    "dt must be finite and > 0": ["sweep", "--dt", "inf"],
    "dt must not exceed the duration (1 s)": ["sweep", "--dt", "100", "--duration", "1"],
    "dt must not exceed the duration (1e-09 s)": ["sweep", "--duration", "1e-9"],
    "--out must end in .gif or .mp4": ["animate", "--out-name", "a.avi"],
    "--speed must be a number in [0.1, 100]": ["animate", "--speed", "0", "--out-name", "a.gif"],
    "dt = 1 s is too large for the model's fastest mode (attitude loop (17)":
        ["simulate", "--dt", "1", "--duration", "10"],
    "is not a regular file": ["simulate", "--scenario", "/dev/zero"],
}


@pytest.mark.parametrize("message", sorted(BAD_RUNS))
def test_inputs_that_used_to_crash_exit_2_with_one_line(message, tmp_path, capsys):
    args = list(BAD_RUNS[message])
    name = "out.csv" if args[0] == "simulate" else "a.gif"
    if "--out-name" in args:
        name = args.pop(args.index("--out-name") + 1)
        args.remove("--out-name")
    out = tmp_path / (name if args[0] != "sweep" else "sweep")
    if "--scenario" not in args and args[0] != "sweep":
        args += ["--scenario", "fig2a"]
    code, err = run(args + ["--out", str(out)], capsys)
    assert code == 2 and err.count("\n") == 1 and message.strip() in err and "Traceback" not in err, err
    assert not out.exists() or args[0] == "sweep" and not any((out / "runs").glob("*.parquet"))


def scenario_file(tmp_path, data):
    path = tmp_path / "s.toml"
    path.write_bytes(data)
    return str(path)


FIG2A = (scenarios.BUILTIN_DIR / "fig2a.toml").read_bytes()
BAD_FILES = {
    "not UTF-8 text": b"family = 'payload'\ndescription = '\xff\xfe'\n",
    "nests arrays or tables too deeply": b"family = 'payload'\nx = " + b"[" * 5000 + b"]" * 5000 + b"\n",
    "holds a value TOML cannot read": b"family = 'payload'\n[params]\nm_q = " + b"9" * 5000 + b"\n",
    "params.m_q must be a number in the range of a double": b"family = 'payload'\n[params]\nm_q = " + b"9" * 400
                                                            + b"\n",
    "family must be one of payload, uav, got [0, 0, 0,": b"family = [" + b"0, " * 100000 + b"0]\n",
    "is larger than": b"# " + b"x" * (2 << 20) + b"\nfamily = 'payload'\n",
}


@pytest.mark.parametrize("message", sorted(BAD_FILES))
def test_bad_scenario_files_exit_2_with_a_short_line(message, tmp_path, capsys):
    code, err = run(["simulate", "--scenario", scenario_file(tmp_path, BAD_FILES[message]), "--out",
                     str(tmp_path / "x.csv")], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err and len(err) < 400, err


def test_bom_prefixed_scenario_and_scalar_inertia_are_read(tmp_path, capsys):
    text = b"\xef\xbb\xbf" + FIG2A.replace(b"J = [0.01, 0.0082, 0.0148]", b"J = 0.01")
    code, err = run(["simulate", "--scenario", scenario_file(tmp_path, text), "--duration", "0.1", "--out",
                     str(tmp_path / "x.csv")], capsys)
    assert code == 0, err
    assert scenarios.load(tmp_path / "s.toml").config().params.J == (0.01, 0.01, 0.01)


def test_run_refused_at_its_initial_state_stops_at_t_0(tmp_path, capsys):
    # upside down (phi = 3 rad): the tether is slack from the start, so not even the first sample is valid
    code, err = run(["simulate", "--scenario", "fig2a", "--init", "phi=3", "--out", str(tmp_path / "x.csv")], capsys)
    assert code == 3 and "stopped at t = 0.0000 s: USPS_E_SLACK" in err and "0 valid samples" in err


def test_a_failed_write_keeps_the_previous_file_and_names_the_path(tmp_path, capsys, monkeypatch):
    from usps.sim import run as sim

    out = tmp_path / "good.csv"
    code, _ = run(["simulate", "--scenario", "fig2a", "--duration", "0.5", "--out", str(out)], capsys)
    good = out.read_bytes()

    def disk_full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(sim.csv, "writer", lambda f: type("W", (), {"writerow": disk_full})())
    code, err = run(["simulate", "--scenario", "fig2a", "--duration", "1", "--out", str(out)], capsys)
    assert code == 2 and str(out) in err and "No space left on device" in err and err.count("\n") == 1
    assert out.read_bytes() == good and sorted(p.name for p in tmp_path.iterdir()) == ["good.csv", "good.csv.json"]


def test_interrupted_simulate_keeps_the_previous_file(tmp_path, capsys, monkeypatch):
    from usps.sim import run as sim

    out = tmp_path / "good.csv"
    run(["simulate", "--scenario", "fig2a", "--duration", "0.5", "--out", str(out)], capsys)
    good = out.read_bytes()
    rows = []

    def interrupt_after_some_rows(f):
        def writerow(row):
            rows.append(row)
            if len(rows) > 10:
                raise KeyboardInterrupt
            f.write(",".join(map(str, row)) + "\n")
        return type("W", (), {"writerow": staticmethod(writerow)})()

    monkeypatch.setattr(sim.csv, "writer", interrupt_after_some_rows)
    code, err = run(["simulate", "--scenario", "fig2a", "--duration", "1", "--out", str(out)], capsys)
    assert code == 130 and err == "usps: interrupted\n"
    assert out.read_bytes() == good and sorted(p.name for p in tmp_path.iterdir()) == ["good.csv", "good.csv.json"]


def test_interrupted_sweep_keeps_the_finished_runs_marked_partial(tmp_path, capsys, monkeypatch):
    from usps.core import bindings

    real_batch, calls = bindings.Lib.batch, []

    def batch_then_interrupt(self, *a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real_batch(self, *a, **k)

    monkeypatch.setattr(bindings.Lib, "batch", batch_then_interrupt)
    args = ["sweep", "--n", "200", "--duration", "2", "--threads", "1", "--chunk", "64", "--out", str(tmp_path)]
    code, err = run(args, capsys)
    assert code == 130 and "interrupted: 128 of 200 runs kept" in err and "the same command resumes" in err
    import json

    from usps.analysis import sweep

    assert sweep.read(tmp_path).num_rows == 128
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["partial"] is True and summary["runs"] == 128 and summary["requested"] == 200
    # the same command resumes: the two finished chunks are not run again
    monkeypatch.setattr(bindings.Lib, "batch", real_batch)
    code, err = run(args, capsys)
    assert code == 0 and json.loads((tmp_path / "summary.json").read_text())["runs"] == 200
    assert list(np.asarray(sweep.read(tmp_path).column("run"))) == list(range(200))


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path, capsys):
    import fcntl

    tmp_path.mkdir(exist_ok=True)
    with open(tmp_path / ".usps.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another sweep holds the folder
        code, err = run(["sweep", "--n", "4", "--duration", "1", "--out", str(tmp_path)], capsys)
    assert code == 2 and "is being written by another usps process" in err
    assert not (tmp_path / "runs").exists()
    code, err = run(["sweep", "--n", "4", "--duration", "1", "--out", str(tmp_path)], capsys)
    assert code == 0, err


def test_parquet_output_carries_units_and_metadata(tmp_path, capsys):
    import json

    import pyarrow.parquet as pq

    out = tmp_path / "run.parquet"
    code, err = run(["simulate", "--scenario", "fig2a", "--duration", "2", "--out", str(out)], capsys)
    assert code == 0, err
    t = pq.read_table(out)
    assert t.schema.field("qx").metadata[b"unit"] == b"m" and t.schema.field("tau_x").metadata[b"unit"] == b"N m"
    meta = json.loads(t.schema.metadata[b"usps"])
    assert meta["scenario"] == "fig2a" and meta["columns"]["t"] == "s"
    assert t.num_rows == 201 and abs(t.column("t")[-1].as_py() - 2.0) < 1e-12


def test_outputs_read_back_alone(tmp_path, capsys):
    import json

    import usps

    csv_path, npz_path = tmp_path / "r.csv", tmp_path / "r.npz"
    for out in (csv_path, npz_path):
        assert run(["simulate", "--scenario", "fig2a", "--duration", "0.5", "--out", str(out)], capsys)[0] == 0
    header, data = read_csv(csv_path)
    meta = json.loads((tmp_path / "r.csv.json").read_text())
    assert list(meta["columns"]) == header and meta["columns"]["tau_x"] == "N m" and meta["columns"]["g1"] == "rad"
    assert meta["scenario"] == "fig2a" and meta["usps_version"] == usps.__version__ and meta["status"] == "USPS_OK"
    z = np.load(npz_path)
    assert len(z["log_names"]) == len(z["log_units"]) == z["aux"].shape[1]  # a name and a unit per column
    assert len(z["state_units"]) == z["x"].shape[1] and json.loads(str(z["metadata"]))["scenario"] == "fig2a"


def test_help_gives_units_and_defaults(capsys):
    for command, expected in (("simulate", ["(s; default: the scenario's)", "output sample period (s) (default: 0.01)",
                                            "(rad)", ".csv, .npz or .parquet"]),
                              ("sweep", ["random draws per grid point (default: 1000, or 1 with only grids)",
                                         "(>= 0; default: 0)", "(default: 2)", "(rad; default: 0.1745, 10 deg)",
                                         "uniform:a:b", "(default: threads)"])):
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        for piece in expected:
            assert piece in text, (command, piece)


@pytest.mark.parametrize("args,hint", [
    (["--scenario", "fig2"], "(did you mean fig2"),
    (["--scenario", "fig2a", "--controller", "nested_sat"], "(did you mean nested-sat?)"),
    (["--scenario", "fig2a", "--param", "kc11=2"], "(did you mean kc1?)"),
    (["--scenario", "fig2a", "--init", "qz2=2"], "(did you mean qz?)"),
])
def test_a_misspelled_name_gets_the_nearest_one(args, hint, tmp_path, capsys):
    code, err = run(["simulate", *args, "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and hint in err and err.count("\n") == 1, err


def test_version_misspelled_options_and_unwritable_outputs_in_one_line(tmp_path, capsys):
    from usps._version import __version__

    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"usps {__version__}"
    with pytest.raises(SystemExit) as e:
        cli.main(["simulate", "--scenaro", "fig2a", "--out", str(tmp_path / "r.csv")])
    assert e.value.code == 2 and "unknown option --scenaro (did you mean --scenario?)" in capsys.readouterr().err
    for command in (["simulate", "--scenario", "fig2a", "--out", str(tmp_path / "no" / "r.csv")],
                    ["animate", "--scenario", "fig2a", "--out", str(tmp_path / "no" / "a.gif")]):
        code, err = cli.main(command), capsys.readouterr().err
        assert code == 2 and err.strip().endswith("is not a folder (create it first)") and err.count("\n") == 1
    code = cli.main(["sweep", "--vary", "kc9=grid:1:2:2", "--out", str(tmp_path / "s"), "--duration", "0.1"])
    assert code == 2 and "--vary kc9 is not a parameter, gain, setting or initial-state name (did you mean kc" in \
        capsys.readouterr().err
