"""Every example runs as the Python guide says (`python -m usps.examples.<name>`), showing what its docstring claims."""

import subprocess
import sys

import pytest


def run_module(name, *args):
    r = subprocess.run([sys.executable, "-m", f"usps.examples.{name}", *args], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_change_a_gain():
    from usps.examples import change_a_gain

    out = change_a_gain.compare()
    (ts2, swing2), (ts4, swing4) = out[2.0], out[4.0]
    assert ts4 < ts2 and swing4 > swing2
    assert "k_c1 = 4: settles in" in run_module("change_a_gain")


def test_own_trajectory():
    from usps.examples import own_trajectory

    r, worst, final = own_trajectory.fly()
    # it trails the moving reference (a regulator), then arrives
    assert r.ok and final < 1e-4 and worst > 100 * final
    assert "largest tracking error" in run_module("own_trajectory")


def test_flight_like():
    from usps.examples import flight_like

    without, with_observer = flight_like.final_errors()
    assert abs(without - 0.1 * 9.81 / 2) < 0.02 and with_observer < 0.01
    assert "with it" in run_module("flight_like")


def test_sweep_gains(tmp_path):
    text = run_module("sweep_gains", str(tmp_path))
    assert "75 runs" in text and "k_c1 = 2.0, k_c2 = 4.0: settles in" in text
    assert "75 runs" in run_module("sweep_gains", str(tmp_path))  # resumes: nothing to do, the same summary


@pytest.mark.slow
def test_external_loop():
    assert "final position" in run_module("external_loop")


def test_gym_policies():
    pytest.importorskip("gymnasium")
    from usps.examples import gym_policies

    r_total, r_steps, r_status = gym_policies.episode("random")
    p_total, p_steps, p_status = gym_policies.episode("residual")
    # the random wrench leaves the model's domain early; the residual around (18) flies the whole episode
    assert r_status != "USPS_OK" and r_steps < p_steps == int(gym_policies.DURATION * 100)
    assert p_status == "USPS_OK" and p_total > r_total
    assert "residual policy" in run_module("gym_policies")
