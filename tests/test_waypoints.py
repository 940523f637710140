"""Waypoint references: C⁴ rest-to-rest minimum-crackle splines, their generated C evaluator, TOML and the loop."""

import math

import numpy as np
import pytest

from usps import cli, sim, spec
from usps.core import bindings
from usps.settings import scenarios
from usps.settings.config import Gains, Params, SimConfig
from usps.settings.trajectory import Waypoints, _derivative_row
from usps.sim import reference as R
from usps.validate import UspsError

POINTS = [[0, 0, 1], [1, 0, 1.5], [1, 1, 2], [0, 1, 1]]
W = Waypoints(POINTS, times=[0, 4, 8, 12], yaw=[0, 0.5, 1.0, 0.2])


def one_sided(w, i, k, tau):
    """The k-th time derivative of segment i at normalised time tau, from its coefficients alone."""
    T = w.knots[i + 1] - w.knots[i]
    return w.coefficients[i] @ _derivative_row(spec.WAYPOINT_DEGREE, k, tau) / T**k


def test_passes_through_every_waypoint_and_rests_at_both_ends():
    for t, p in zip(W.knots, POINTS):
        assert np.allclose(W.eval(t)[0], p, atol=1e-12)
    for i, tau in ((0, 0.0), (len(W.knots) - 2, 1.0)):
        for k in range(1, 5):
            assert np.abs(one_sided(W, i, k, tau)).max() < 1e-9, k
    assert np.array_equal(W.eval(-5.0)[1:], np.zeros((4, 3))) and np.allclose(W.eval(99.0)[0], POINTS[-1])


def test_is_c4_at_every_interior_knot():
    for i in range(len(W.knots) - 2):
        for k in range(5):
            left, right = one_sided(W, i, k, 1.0), one_sided(W, i + 1, k, 0.0)
            assert np.abs(left - right).max() < 1e-9 * max(1.0, np.abs(left).max()), (i, k)


def test_is_the_minimum_of_its_quadratic_program():
    """Stationary on the constraint set (the cost's gradient has no component along any feasible direction)
    and a minimum (the cost is convex): checked with SciPy's null space of the constraints."""
    from scipy.linalg import null_space

    from usps.settings.trajectory import quadratic_program

    durations = np.diff(W.knots)
    for axis in range(3):
        H, A, b = quadratic_program([p[axis] for p in POINTS], durations, spec.WAYPOINT_DEGREE, 4)
        c = W.coefficients[:, axis].ravel()
        assert np.abs(A @ c - b).max() < 1e-9
        N = null_space(A)
        assert N.shape[1] == 4 * (len(POINTS) - 1) - 4  # the freedom the optimiser had
        assert np.abs(N.T @ H @ c).max() < 1e-9 * np.abs(H @ c).max()
        assert np.linalg.eigvalsh(N.T @ H @ N).min() > 0


def test_segment_times_from_a_cruise_speed():
    w = Waypoints([[0, 0, 0], [3, 4, 0], [3, 4, 0.1]], speed=2.0)
    assert w.knots == (0.0, 2.5, 3.0)  # 5 m at 2 m/s, then the 0.5 s minimum


def test_generated_evaluator_equals_the_numpy_one():
    L = bindings.lib()
    for t in np.linspace(-1, 13, 281):
        qd, psi = L.reference_at(W, t)
        assert np.abs(qd - W.eval(t)).max() < 1e-12 and np.abs(psi - W.yaw_at(t)).max() < 1e-12


BAD = {
    "trajectory.waypoints needs at least two points": dict(waypoints=[[0, 0, 1]], times=[0]),
    "trajectory.times must be finite and strictly increasing": dict(waypoints=POINTS, times=[0, 4, 4, 9]),
    "trajectory.times must have one entry per waypoint": dict(waypoints=POINTS, times=[0, 1]),
    "trajectory.times or speed: give exactly one": dict(waypoints=POINTS),
    "trajectory.speed must be a number > 0": dict(waypoints=POINTS, speed=-1.0),
    "trajectory.waypoints[1] must be a number or a list of 3 numbers": dict(waypoints=[[0, 0, 1], [1, 2]], speed=1.0),
    "trajectory.waypoints must be finite": dict(waypoints=[[0, 0, 1], [float("nan"), 0, 1]], speed=1.0),
    "trajectory.center does not go with waypoints": dict(waypoints=POINTS, speed=1.0, center=[0, 0, 1]),
}


def toml(trajectory):
    def value(v):
        if isinstance(v, list):
            return "[" + ", ".join(value(e) for e in v) + "]"
        return "nan" if isinstance(v, float) and math.isnan(v) else repr(float(v))

    body = "".join(f"{k} = {value(v)}\n" for k, v in trajectory.items())
    return f'family = "uav"\ncontroller = "pd"\nduration = 14.0\n[params]\nm_p = 0.0\n[trajectory]\n{body}'


@pytest.mark.parametrize("message", sorted(BAD))
def test_bad_waypoint_tables_exit_2_naming_the_key(message, tmp_path, capsys):
    path = tmp_path / "w.toml"
    path.write_text(toml(BAD[message]))
    code = cli.main(["simulate", "--scenario", str(path), "--out", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err


def test_uav_flies_the_waypoints_from_toml_and_the_c_loop_matches_the_reference(tmp_path):
    path = tmp_path / "w.toml"
    path.write_text(toml(dict(waypoints=POINTS, times=[0, 4, 8, 12])) + "[initial]\nqz = 1.0\n")
    sc = scenarios.load(path)
    res = sim.simulate(sc, dt=0.01, sample_dt=0.01)
    assert res.ok and np.abs(res.position[-1] - POINTS[-1]).max() < 0.02
    # the same closed loop in the independent NumPy reference (its own evaluation of the table)
    X = R.simulate(res.config, res.x[0], 0.01, len(res.t) - 1)
    assert np.abs(X[:, :3] - res.position).max() < 1e-9


def test_waypoints_in_the_batch_api_and_single_precision():
    cfg = SimConfig(params=Params(m_p=0.0), gains=Gains.for_controller("uav", "pid"), trajectory=W)
    x0 = np.zeros((3, len(cfg.state_names)))
    x0[:, spec.UAV_STATE.index("qz")] = [1.0, 0.9, 1.1]
    out = bindings.lib().batch([cfg], x0, 0.01, 1400)
    assert np.all(out["status"] == 0) and np.abs(out["x_final"][:, 0:3] - POINTS[-1]).max() < 0.02
    single = bindings.lib("single").batch([cfg], x0, 0.01, 1400)
    assert np.abs(single["x_final"][:, 0:3] - out["x_final"][:, 0:3]).max() < 1e-4


@pytest.mark.parametrize("kwargs,message", [
    (dict(points=[["0", 0, 0], [1, 0, 0]], times=[0, 1]), "waypoints must be a list of [x, y, z] points"),
    (dict(points=[[True, 0, 0], [1, 0, 0]], times=[0, 1]), "waypoints must be a list of [x, y, z] points"),
    (dict(points=[[0, 0, 0], [1, 0, 0]], times=["0", "1"]), "times must be numbers (s)"),
    (dict(points=[[0, 0, 0], [1, 0, 0]], times=[False, True]), "times must be numbers (s)"),
    (dict(points=[[0, 0, 0], [1, 0, 0]], times=[0, 1], yaw=["0", 1]), "yaw must be numbers (rad)"),
    (dict(points=[[0, 0, 0], [1, 0, 0]], times=[0, 1e-300]), "each must last 0.001 s to 1e+06 s"),
    (dict(points=[[0, 0, 0], [1, 0, 0]], times=[0, 1e300]), "each must last 0.001 s to 1e+06 s"),
    (dict(points=[[0, 0, 0], [1, 0, 0]], speed=1e-300), "speed give segments of 1e+300 s"),
    (dict(points=[[0, 0, 0], [1, 0, 0]], speed=10**400), "speed must be a number in the range of a double"),
    (dict(points=[[0, 0, 0], [1, 0, 0], [2, 0, 0]], times=[0, 0.001, 1]), "too uneven for an accurate spline"),
    (dict(points=[[0, 0, 0], [1, 0, 0], [2, 1, 0]], times=[0, 1, 101]), "too uneven for an accurate spline"),
])
def test_what_cannot_be_a_route_is_refused_by_name(kwargs, message):
    with pytest.raises(UspsError) as e:
        Waypoints(**kwargs)
    assert message in str(e.value)


@pytest.mark.parametrize("ratio", [1, 2, 3])
def test_an_accepted_route_meets_its_waypoints_in_c_as_in_numpy(ratio):
    """What the residual check lets through is evaluated accurately where it is flown: the C evaluator meets the
    waypoints to 1e-9 of the route's size, as the NumPy one does."""
    points = np.array([[0, 0, 0], [1, 0, 0], [2, 1, 0]], float)
    w = Waypoints(points, times=[0, 1, 1 + ratio])
    for t, p in zip(w.knots, points):
        assert np.abs(w.eval(t)[0] - p).max() <= 2e-9
        assert np.abs(bindings.lib().reference_at(w, t)[0][0] - p).max() <= 2e-9


@pytest.mark.parametrize("t", [None, "abc", 10**400, float("nan"), float("inf"), np.zeros(3), True])
def test_a_route_is_evaluated_at_a_time_or_refuses_by_name(t):
    with pytest.raises(UspsError, match="^t must be"):
        W.eval(t)
    with pytest.raises(UspsError, match="^t must be"):
        W.yaw_at(t)


def test_a_reference_far_outside_its_waypoints_box_is_refused_and_one_outside_it_is_said():
    from usps.validate import UspsWarning

    assert 0.78 < W.excursion < 0.80  # the minimum-crackle optimum overshoots the README route (issue 29's goal)
    with pytest.raises(UspsError, match="leaves the waypoints' box by 56.2 m, more than 10 times"):
        Waypoints([[0, 0, 0], [1, 0, 0], [2, 0, 0]], times=[0, 1, 10])
    with pytest.warns(UspsWarning, match="leaves the waypoints' box by more than its largest side"):
        w = Waypoints([[0, 0, 0], [1, 0, 0], [2, 1, 0]], times=[0, 1, 5])
    assert 2.0 < w.excursion < 20.0
    # the excursion is the polynomials' extremum, not a sample's: dense sampling never finds more
    t = np.linspace(0, 12, 24001)
    q = np.array([W.eval(x)[0] for x in t])
    box = np.array(POINTS)
    sampled = max((q - box.max(axis=0)).max(), (box.min(axis=0) - q).max())
    assert sampled <= W.excursion + 1e-12 and sampled > W.excursion - 1e-6
