"""The `usps` command: exit codes, one-line errors, files written."""

import csv
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from usps import cli, scenarios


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
                     "--param", "kc1=3", "--init", "qx=0.2", "--init", "dtheta=0.1", "--dt", "0.002", "--out", str(out)],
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
    "bogus is not a parameter or gain": ["--param", "bogus=1"],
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
    bad.write_text("family = 'payload'\nwind = 3\n")
    code, err = run(["simulate", "--scenario", str(bad), "--out", str(tmp_path / "x.csv")], capsys)
    assert code == 2 and "wind is not a scenario key" in err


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
    code, err = run(["sweep", "--scenario", "fig2a", "--n", "40", "--duration", "20", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    header, data = read_csv(tmp_path / "sweep.csv")
    assert len(data) == 40 and data[:, header.index("converged")].sum() == 40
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


def test_report_reproduces_the_figures_with_verdicts(tmp_path, capsys):
    code, err = run(["report", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    for name in ("fig2.png", "fig3.png", "fig2_other_controllers.png", "fig2a_pd_attitude_thrust_tension.png",
                 "fig3b_pid_attitude_thrust.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    md = (tmp_path / "metrics.md").read_text()
    for claim in ("without overshoot", "(20) is slightly slower than (18)", "keeps a small steady error",
                  "PID (31) removes it"):
        line = next(l for l in md.splitlines() if claim in l)
        assert "**agrees**" in line or "**does not agree**" in line
    assert md.count("| fig2a (18) pd |") == 1 and md.count("| fig3b (31) pid |") == 1
