"""The tether beyond the paper's chart (issue 28): the S² cable against the paper's angles, a drop test over the top
of the sphere, the hybrid slack against an independent event-driven reference, the events' outputs and the refusals.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from tether_reference import Plant
from tether_reference import simulate as reference_run

import usps
from usps import spec
from usps.core import bindings
from usps.settings.config import UspsError

S2 = {"model": "s2"}
HYBRID = {"model": "s2", "slack": "hybrid"}
LIB = bindings.lib("double")


def payload(r: usps.Result) -> np.ndarray:
    return r.log("payload_position")


# --- the S² plant against the angles where both hold -------------------------------------------------------------

def test_s2_flies_fig2a_as_the_angles_do():
    """fig2a (18), 10 s at 1 ms: the UAV's and the payload's positions of both models within 1e-6 m."""
    a = usps.simulate("fig2a", duration=10.0, dt=0.001)
    b = usps.simulate("fig2a", duration=10.0, dt=0.001, tether=S2)
    assert a.ok and b.ok
    assert np.max(np.abs(a.position - b.position)) < 1e-6
    assert np.max(np.abs(payload(a) - payload(b))) < 1e-6
    # the γ of n, logged in the state's slots, is the paper's γ
    assert np.max(np.abs(a.x[:, 3:5] - b.x[:, 3:5])) < 1e-9
    assert np.max(np.abs(np.linalg.norm(b.log("n"), axis=1) - 1.0)) < 1e-12


def test_s2_with_drag_wind_and_a_control_rate_flies_as_the_angles_do():
    air = {"drag": {"uav_cd_area": 0.05, "payload_cd_area": 0.02}, "wind": {"mean": (2.0, -1.0, 0.0)},
           "control_rate_hz": 200.0}
    a = usps.simulate("fig2a", duration=5.0, dt=0.001, **air)
    b = usps.simulate("fig2a", duration=5.0, dt=0.001, tether=S2, **air)
    assert a.ok and b.ok
    assert np.max(np.abs(payload(a) - payload(b))) < 1e-6
    assert np.max(np.abs(a.tension - b.tension)) < 1e-6


def test_s2_kernel_obeys_newton():
    """The generated S² plant against Newton's laws of the two masses (not the Lagrangian): m_q (q̈ − d) =
    F R e_z + T n − m_q g e_z + f_q, m_p (p̈ − d) = −T n − m_p g e_z + f_p, r·r̈ = −|ṙ|², at random states."""
    rng = np.random.default_rng(7)
    m_q, m_p, l, g = 1.121, 0.2, 1.3, 9.81
    P, J = [m_q, m_p, l, g], [0.01, 0.0082, 0.0148]
    c, wind = np.array([0.03, 0.02]), np.array([1.0, -2.0, 0.5])
    for _ in range(20):
        x = rng.normal(size=18)
        x[3:6] /= np.linalg.norm(x[3:6])
        x[9:12] -= np.dot(x[9:12], x[3:6]) * x[3:6]
        x[12:15] *= 0.5
        F, tau, d = 10 + rng.uniform(0, 5), rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.2
        xdot, T = LIB.call("usps_plant_payload_s2_aero", x, F, tau, d, wind, c, 1.0, P, J)
        phi, theta, psi = x[12:15]
        Rez = np.array([math.cos(psi) * math.sin(theta) * math.cos(phi) + math.sin(psi) * math.sin(phi),
                        math.sin(psi) * math.sin(theta) * math.cos(phi) - math.cos(psi) * math.sin(phi),
                        math.cos(theta) * math.cos(phi)])
        n, v, vp = x[3:6], x[6:9], x[6:9] + l * x[9:12]
        fq = -c[0] * np.linalg.norm(v - wind) * (v - wind)
        fp = -c[1] * np.linalg.norm(vp - wind) * (vp - wind)
        qdd, rdd = xdot[6:9], xdot[9:12]
        pdd = qdd + l * rdd
        ez = np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(m_q * (qdd - d), F * Rez + T * n - m_q * g * ez + fq, atol=1e-12)
        np.testing.assert_allclose(m_p * (pdd - d), -T * n - m_p * g * ez + fp, atol=1e-12)
        assert abs(np.dot(n, rdd) + np.dot(x[9:12], x[9:12])) < 1e-12
        # slack: the payload flies free
        xdot0, T0 = LIB.call("usps_plant_payload_s2_aero", x, F, tau, d, wind, c, 0.0, P, J)
        assert float(T0[0]) == 0.0
        np.testing.assert_allclose(m_p * (xdot0[6:9] + l * xdot0[9:12] - d), -m_p * g * ez + fp, atol=1e-12)


def test_retaut_impulse_keeps_momentum_and_takes_half_mu_vr_squared():
    rng = np.random.default_rng(3)
    m_q, m_p, l = 1.121, 0.2, 1.0
    mu = m_q * m_p / (m_q + m_p)
    for _ in range(20):
        x = rng.normal(size=12)
        x[3:6] /= np.linalg.norm(x[3:6])
        after, lost = LIB.call("usps_tether_retaut", x, [m_q, m_p, l, 9.81])
        n = x[3:6]
        v, vp = x[6:9], x[6:9] + l * x[9:12]
        v2, vp2 = after[6:9], after[6:9] + l * after[9:12]
        np.testing.assert_allclose(m_q * v2 + m_p * vp2, m_q * v + m_p * vp, atol=1e-12)
        assert abs(np.dot(n, vp2 - v2)) < 1e-12
        v_r = np.dot(n, vp - v)
        kinetic = 0.5 * (m_q * (v @ v) + m_p * (vp @ vp)) - 0.5 * (m_q * (v2 @ v2) + m_p * (vp2 @ vp2))
        assert float(lost[0]) == pytest.approx(0.5 * mu * v_r ** 2, rel=1e-12, abs=1e-14)
        assert kinetic == pytest.approx(0.5 * mu * v_r ** 2, rel=1e-10, abs=1e-13)


def test_chart_round_trip_and_its_domain():
    rng = np.random.default_rng(5)
    for _ in range(50):
        gamma = np.r_[rng.uniform(-3.0, 3.0), rng.uniform(-1.5, 1.5), rng.normal(size=2)]
        n = LIB.call("usps_tether_direction", gamma)
        assert abs(np.linalg.norm(n[:3]) - 1) < 1e-15 and abs(np.dot(n[:3], n[3:])) < 1e-14
        np.testing.assert_allclose(LIB.call("usps_tether_angles", n), gamma, atol=1e-12)


# --- a drop test over the top of the sphere ----------------------------------------------------------------------

def energy(r: usps.Result) -> np.ndarray:
    p = r.config.params
    v, vp = r.x[:, 5:8], r.log("payload_velocity")
    kinetic = 0.5 * (p.m_q * np.sum(v * v, axis=1) + p.m_p * np.sum(vp * vp, axis=1))
    return kinetic + p.g * (p.m_q * r.x[:, 2] + p.m_p * payload(r)[:, 2])


def test_drop_over_the_top_of_the_sphere_conserves_energy():
    """controller = none: the pair falls free and the payload circles the UAV through the chart's poles (u_y = ±1,
    where the angles' M is singular) and over the top; energy kept to 1e-8 relative, |p − q| = l to 1e-9 m."""
    r = usps.simulate("fig2a", "none", duration=10.0, dt=0.001, sample_dt=0.001, tether=S2,
                      init={"qx": 0.0, "qz": 100.0, "g1": 0.3, "g2": 0.0, "dg1": 0.0, "dg2": 6.0})
    assert r.ok, r.status_name
    n = r.log("n")
    assert n[:, 1].max() > 0.999 and n[:, 1].min() < -0.999 and n[:, 2].max() > 0.5  # through the poles, over
    E = energy(r)
    assert np.max(np.abs(E - E[0])) / np.max(np.abs(E)) < 1e-8
    assert np.max(np.abs(np.linalg.norm(payload(r) - r.position, axis=1) - r.config.params.l)) < 1e-9
    assert np.all(r.log("taut") == 1.0) and np.all(r.tension > 0)


def test_no_controller_is_zero_thrust_and_torque():
    r = usps.simulate("fig2a", "none", duration=2.0, dt=0.001, stop_on_slack=False)  # at rest the tension is 0
    assert r.ok and np.all(r.log("F") == 0.0) and np.all(r.log("tau") == 0.0)
    p = r.config.params
    com = (p.m_q * r.position + p.m_p * payload(r)) / (p.m_q + p.m_p)
    t = r.t
    np.testing.assert_allclose(com[:, 2], com[0, 2] - 0.5 * p.g * t ** 2, atol=1e-9)
    assert r.metadata()["controller"] == "none" and r.metadata()["controller_equation"] is None


# --- the hybrid slack ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def slack_run() -> usps.Result:
    return usps.simulate("slack", tether=HYBRID, sample_dt=0.001)


def test_slack_scenario_flies_its_whole_duration_in_hybrid_mode(slack_run):
    r = slack_run
    assert r.ok and r.stop_time == pytest.approx(10.0)
    kinds = [e["kind"] for e in r.events]
    assert kinds.count("slack") >= 2 and kinds.count("taut") >= 2
    assert np.max(np.linalg.norm(payload(r) - r.position, axis=1)) <= r.config.params.l + 1e-9
    taut = r.log("taut")[:, 0]
    assert set(np.unique(taut)) == {0.0, 1.0}
    assert np.all(r.tension[taut == 0] == 0.0) and np.all(r.tension[taut == 1] > 0)
    # located inside their steps, not at step boundaries
    inside = [e for e in r.events if abs(e["t"] / 0.001 - round(e["t"] / 0.001)) > 1e-3]
    assert len(inside) >= 2
    assert all(e["energy_lost"] > 0 for e in r.events if e["kind"] == "taut")
    assert r.log("tether_events")[-1, 0] == len(r.events)


def test_slack_angles_stop_as_before():
    """tether.slack = stop (the default): the run ends at the first slack instant, in both models."""
    a = usps.simulate("slack")
    b = usps.simulate("slack", tether=S2)
    assert a.status_name == b.status_name == "USPS_E_SLACK"
    assert a.stop_time == b.stop_time


# uncontrolled, thrown up with the UAV's drag only. Below: the UAV slows faster than the payload, the cable goes
# slack at once, the payload passes the UAV and the cable snaps taut above it. Above: the payload pulls the cable
# taut on the way up and goes slack inside a step near the top, where the drag fades, then snaps it taut again
THROWS = {"below": ({"g1": 0.5, "g2": 0.2, "vqz": 8.0, "vqx": 0.5}, 0.1),
          "above": ({"g1": 2.8, "g2": 0.1, "vqz": 10.0}, 0.1)}


def thrown_up(how="below", **extra):
    init, cd_area = THROWS[how]
    return usps.simulate("fig2a", "none", duration=4.0, dt=0.001, sample_dt=0.01, tether=HYBRID,
                         drag={"uav_cd_area": cd_area}, init={"qx": 0.0, "qy": 0.0, "qz": 50.0, **init}, **extra)


@pytest.mark.parametrize("how", sorted(THROWS))
def test_hybrid_against_an_independent_event_driven_reference(how):
    r = thrown_up(how)
    assert r.ok, r.status_name
    init, cd_area = THROWS[how]
    p = r.config.params
    plant = Plant(p.m_q, p.m_p, p.l, p.g, c_q=0.5 * 1.225 * cd_area)
    n0 = LIB.call("usps_tether_direction", [init["g1"], init["g2"], 0.0, 0.0])[:3]
    q0 = np.array([0.0, 0.0, 50.0])
    v0 = np.array([init.get("vqx", 0.0), 0.0, init["vqz"]])
    rows, events = reference_run(plant, np.r_[q0, q0 + p.l * n0, v0, v0], True, 4.0, r.t)
    assert [e["kind"] for e in events] == [e["kind"] for e in r.events]
    assert len(events) >= 2 and {e["kind"] for e in events} == {"slack", "taut"}
    for mine, ref in zip(r.events, events):
        assert abs(mine["t"] - ref["t"]) < 1e-7
        assert mine["energy_lost"] == pytest.approx(ref["energy_lost"], rel=1e-6, abs=1e-9)
    assert np.max(np.abs(rows[:, 0:3] - r.position)) < 1e-6
    assert np.max(np.abs(rows[:, 3:6] - payload(r))) < 1e-6
    assert np.max(np.abs(rows[:, 9:12] - r.log("payload_velocity"))) < 1e-5


def test_events_are_in_the_sidecar_and_the_metadata(tmp_path):
    r = thrown_up()
    r.to_csv(tmp_path / "run.csv")
    meta = json.loads((tmp_path / "run.csv.json").read_text())
    assert meta["tether_events"] == [dict(e) for e in r.events] and len(r.events) >= 2
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    for column in ("px", "py", "pz", "vpx", "vpy", "vpz", "taut", "nx", "ny", "nz", "tether_events"):
        assert column in header
    r.to_npz(tmp_path / "run.npz")
    with np.load(tmp_path / "run.npz") as f:
        assert json.loads(str(f["metadata"]))["tether_events"] == meta["tether_events"]
    pq = pytest.importorskip("pyarrow.parquet")
    r.to_parquet(tmp_path / "run.parquet")
    stored = json.loads(pq.read_schema(tmp_path / "run.parquet").metadata[b"usps"])
    assert stored["tether_events"] == meta["tether_events"]


def test_run_events_capacity_and_count():
    """The C keeps the first `capacity` events and counts them all; batch runs agree with single runs."""
    r = thrown_up()
    cfg, x0 = r.config, r.x[0]
    status, _, X, _, listed = LIB.run_events(cfg, x0, 0.001, 4000, 10)
    assert status == 0 and [e["kind"] for e in listed] == [e["kind"] for e in r.events]
    assert max(abs(a["t"] - b["t"]) for a, b in zip(listed, r.events)) < 1e-12
    out = LIB.batch([cfg], np.array([x0, x0]), 0.001, 4000)
    assert list(out["status"]) == [0, 0]
    np.testing.assert_array_equal(out["x_final"][0], X[-1])
    np.testing.assert_array_equal(out["x_final"][1], X[-1])
    n_events = LIB.ffi.new("int*")
    s = LIB.sim_config(cfg)
    x0c = np.ascontiguousarray(x0)
    x_log = np.zeros((2, x0.size))  # t = 0 and the end
    n_samples, stop = LIB.ffi.new("int*"), LIB.ffi.new("int*")
    events = LIB.ffi.new("usps_tether_event[]", 1)
    f = LIB.ffi.from_buffer
    assert LIB.lib.usps_sim_run_events(s, f("double[]", x0c), 0.001, 4000, 4000, f("double[]", x_log), LIB.ffi.NULL,
                                       n_samples, stop, events, 1, n_events) == 0
    assert n_events[0] == len(listed) and events[0].t == listed[0]["t"]


def test_hybrid_single_precision_flies_like_double():
    a, b = thrown_up(), thrown_up(precision="single")
    assert b.ok and [e["kind"] for e in a.events] == [e["kind"] for e in b.events]
    assert np.max(np.abs(a.position - b.position)) < 1e-3


def test_sweep_over_the_tether_model(tmp_path):
    from usps import cli
    from usps.analysis import sweep

    assert cli.main(["sweep", "--scenario", "fig2a", "--vary", "tether.model=choice:angles,s2", "--n", "8",
                     "--duration", "2", "--dt", "0.001", "--out", str(tmp_path / "s")]) == 0
    table = sweep.read(tmp_path / "s")
    models = table.column("tether.model").to_pylist()
    assert set(models) == {"angles", "s2"} and set(table.column("status_name").to_pylist()) == {"USPS_OK"}
    final = table.column("final_error").to_pylist()
    by_model = {m: [f for f, mm in zip(final, models) if mm == m] for m in ("angles", "s2")}
    assert abs(by_model["angles"][0] - by_model["s2"][0]) < 1e-9  # the same runs, the same result


# --- refusals -----------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("tether, field", [({"model": "s3"}, "tether.model"), ({"slack": "elastic"}, "tether.slack"),
                                          ({"slack": "hybrid"}, "tether.slack")])
def test_bad_tether_settings_name_the_key(tether, field):
    with pytest.raises(UspsError) as e:
        usps.simulate("fig2a", duration=1.0, tether=tether)
    assert e.value.field == field


def test_tether_on_a_uav_scenario_is_refused():
    with pytest.raises(UspsError) as e:
        usps.simulate("fig3a", duration=1.0, tether=HYBRID)
    assert e.value.field == "tether.slack"


def test_cli_refuses_a_misspelled_model_in_one_line(capsys, tmp_path):
    from usps import cli

    assert cli.main(["simulate", "--scenario", "fig2a", "--param", "tether.model=sphere", "--duration", "1",
                     "--out", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tether.model" in err[0]


def test_c_refuses_a_hybrid_tether_on_the_angles():
    cfg = usps.simulate("fig2a", duration=0.01, tether=S2).config
    s = LIB.sim_config(cfg)
    s.flight.tether_slack = spec.SETTINGS[[x.name for x in spec.SETTINGS].index("tether.slack")].choices.index(
        "hybrid")
    s.flight.tether_model = 0
    assert LIB.lib.usps_sim_check(s) == spec.STATUS_CODE["USPS_E_CONFIG"]


def test_s2_initial_direction_beyond_the_angles_domain():
    """The angle keys name the initial direction on S² anywhere in the chart's range; the angles refuse it."""
    init = {"g1": 2.8, "g2": 0.1}
    r = usps.simulate("fig2a", "none", duration=0.5, dt=0.001, tether=HYBRID, init=init)
    n = r.log("n")[0]
    assert r.ok and n[2] > 0.9  # the payload starts above the UAV
    with pytest.raises(UspsError) as e:
        usps.simulate("fig2a", "none", duration=0.5, dt=0.001, init=init)
    assert e.value.field == "g1"
    with pytest.raises(UspsError) as e:
        usps.simulate("fig2a", "none", duration=0.5, dt=0.001, tether=HYBRID, init={"g1": 3.5})
    assert e.value.field == "g1"


def test_gym_envs_fly_the_s2_cable_and_randomise_its_model(tmp_path):
    gymnasium = pytest.importorskip("gymnasium")
    from importlib import resources

    import usps.gym  # noqa: F401  (registers the ids)

    text = (resources.files("usps.settings") / "scenarios" / "fig2a.toml").read_text()
    path = tmp_path / "s2.toml"
    path.write_text(text + '\n[tether]\nmodel = "s2"\nslack = "hybrid"\n')
    env = gymnasium.make("usps/PayloadHover-v0", scenario=str(path))
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(200):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated or truncated:
            break
    vec = gymnasium.make_vec("usps/PayloadHover-v0", num_envs=4, vectorization_mode="vector_entry_point",
                             scenario="fig2a", vary={"tether.model": "choice:angles,s2"})
    obs, _ = vec.reset(seed=3)
    for _ in range(20):
        obs, *_ = vec.step(np.zeros((4, 4), np.float32))
    # hovering from the same state, both models fly the same frames
    assert np.all(np.isfinite(obs)) and np.max(np.abs(obs - obs[0])) < 1e-5
