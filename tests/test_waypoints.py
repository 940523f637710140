"""Waypoint references: C⁴ rest-to-rest minimum-crackle splines, their generated C evaluator, TOML and the loop."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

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
    # the route turns back along x and y at both interior waypoints and along z at the third: the velocity along
    # that axis is zero there (one more constraint each), the softest of the box-keeping choices
    stops = {0: [1, 1], 1: [1, 1], 2: [0, 1]}
    for axis in range(3):
        H, A, b = quadratic_program([p[axis] for p in POINTS], durations, spec.WAYPOINT_DEGREE, 4,
                                    np.array(stops[axis]))
        c = W.coefficients[:, axis].ravel()
        assert np.abs(A @ c - b).max() < 1e-9
        N = null_space(A)
        assert N.shape[1] == 4 * (len(POINTS) - 1) - 4 - sum(stops[axis])  # the freedom the optimiser had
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


def box_excursion(w, samples=20001):
    """How far a dense sampling of q_d leaves the waypoints' box, in its largest side: an independent measure."""
    t = np.linspace(w.knots[0], w.knots[-1], samples)
    q = np.array([w.eval(x)[0] for x in t])
    box = np.array(w.points)
    side = max(np.ptp(box, axis=0).max(), 0.1)
    return max((q - box.max(axis=0)).max(), (box.min(axis=0) - q).max(), 0.0) / side


def test_the_readme_route_and_uneven_segments_stay_in_their_box():
    # the unconstrained minimum-crackle optimum left these boxes by 0.79 of the side and by 56 m on a 2 m route
    assert W.excursion < 1e-12 and box_excursion(W) < 1e-12
    uneven = Waypoints([[0, 0, 0], [1, 0, 0], [2, 0, 0]], times=[0, 1, 10])
    assert box_excursion(uneven) <= 0.1


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(2, 6), st.integers(0, 2**32 - 1))
def test_random_routes_stay_within_their_box_plus_ten_percent(n, seed):
    rng = np.random.default_rng(seed)
    points = rng.uniform(-5, 5, (n, 3))
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 6.0, n - 1))])
    w = Waypoints(points, times=times)
    assert box_excursion(w, 4001) <= 0.1
    for t, p in zip(w.knots, points):  # still through its waypoints
        assert np.abs(w.eval(t)[0] - p).max() <= 1e-9 * max(1.0, np.abs(points).max())


@pytest.mark.parametrize("points, times", [([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [0, 0.001, 1]),
                                           ([[0, 0, 0], [1, 0, 0], [2, 1, 0]], [0, 1, 101])])
def test_segments_too_uneven_for_one_spline_stop_at_their_waypoints_accurately(points, times):
    """The joint spline of these misses its constraints by more than 1e-9 (it was refused); stopped at each waypoint
    every segment is its own well-conditioned polynomial."""
    w = Waypoints(points, times=times)
    for t, p in zip(w.knots, points):
        assert np.abs(w.eval(t)[0] - p).max() <= 1e-9
    for k in range(1, 5):
        assert np.abs(one_sided(w, 0, k, 1.0)).max() <= 1e-9 * 1e3**k and np.abs(one_sided(w, 1, k, 0.0)).max() <= 1e-6
    assert box_excursion(w) <= 1e-12


def test_the_excursion_is_the_polynomials_extremum():
    w = Waypoints([[0.2, 1.7, 1.7], [1.8, 0.9, 0.5], [0.0, 1.3, 1.4]], times=[0, 4, 6])
    # the excursion is the polynomials' extremum, not a sample's: dense sampling never finds more
    sampled = box_excursion(w, 24001) * 1.8  # the box's largest side
    assert 0.02 * 1.8 < w.excursion < 0.1 * 1.8  # this one overshoots a little (within the margin)
    assert sampled <= w.excursion + 1e-12 and sampled > w.excursion - 1e-6
