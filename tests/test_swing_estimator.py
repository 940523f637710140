"""Issue 26: the swing-state EKF — its derivation against Newton's laws, the generated C filter against an
independent filterpy EKF (1e-10 over 10 s), its consistency on a matched truth, and its refusals."""

import numpy as np
import pytest
import swing_reference as ref
import sympy as sp
from scipy import stats

from derive import model, swing
from usps import spec
from usps.core import bindings

LIB = bindings.lib()
FFI = LIB.ffi
OK = spec.STATUS_CODE["USPS_OK"]
PARAMS = (spec.PAPER_PARAMS["m_q"], spec.PAPER_PARAMS["m_p"], spec.PAPER_PARAMS["l"], spec.PAPER_PARAMS["g"])
M_T = PARAMS[0] + PARAMS[1]
GATES = {n: float(stats.chi2.ppf(0.9999, n)) for n in (1, 2, 3)}


def buf(a):
    return FFI.from_buffer("double[]", a)


def c_params():
    from usps.settings.config import Params

    return LIB.params(Params())


def test_swing_rows_are_newtons_pendulum_on_an_accelerating_support():
    rng = np.random.default_rng(3)
    gdd = sp.lambdify([*model.xi1[3:], *model.xi2[3:], *swing.a_q, *model.PARAMS], swing.swing_acceleration())
    T = sp.lambdify([*model.xi1[3:], *model.xi2[3:], *model.F, *model.PARAMS], swing.tension_at_thrust())
    for _ in range(50):
        x, a = rng.uniform(-1.2, 1.2, 4), rng.normal(0, 5, 3)
        P = (rng.uniform(0.5, 2), rng.uniform(0.05, 1), rng.uniform(0.3, 3), 9.81)
        np.testing.assert_allclose(np.ravel(gdd(*x, *a, *P)), ref.swing_rate(x, a, P)[2:], rtol=1e-12, atol=1e-12)
        Theta, F = rng.uniform(-0.5, 0.5, 3), rng.uniform(5, 20)
        thrust = F * ref.rotation(Theta)[:, 2]
        assert float(T(*x, *thrust, *P)) == pytest.approx(ref.tension(x, Theta, F, P), rel=1e-12, abs=1e-12)


def flight(duration=10.0, seed=0, outliers=()):
    """A coupled truth at 1 ms and its 200 Hz sensor samples (IMU, encoder, load cell), noise as in the issue."""
    def thrust(t):
        return M_T * PARAMS[3] * (1 + 0.15 * np.sin(1.3 * t))

    def attitude(t):
        return np.array([0.12 * np.sin(0.7 * t), 0.1 * np.cos(0.9 * t) - 0.1, 0.2 * t])

    t, xs, qdds, Ts = ref.coupled_flight(PARAMS, duration, 1e-3, thrust, attitude, (0.1, -0.08, 0.0, 0.05))
    rng = np.random.default_rng(seed)
    every = 5
    idx = np.arange(0, len(t), every)
    sigma_a, sigma_e, sigma_l = 0.05, 0.005, 0.05
    samples = []
    for k in idx:
        Th, F = attitude(t[k]), thrust(t[k])
        f_true = ref.rotation(Th).T @ (qdds[k] + np.array([0, 0, PARAMS[3]]))
        f = f_true + rng.normal(0, sigma_a, 3)
        enc = xs[k, :2] + rng.normal(0, sigma_e, 2)
        if k // every in outliers:
            enc = enc + 0.2
        w = ref.body_rates(attitude, t[k]) + rng.normal(0, 0.005, 3)
        samples.append(dict(t=t[k], x=xs[k], f=f, f_true=f_true, omega=w, adot=ref.thrust_turn(Th, w, F, PARAMS),
                            Theta=Th, F=F, a=ref.rotation(Th) @ f - [0, 0, PARAMS[3]],
                            enc=enc, load=Ts[k] + rng.normal(0, sigma_l)))
    return samples, dict(h=every * 1e-3, sigma_a=sigma_a, sigma_e=sigma_e, sigma_l=sigma_l)


def run_c(samples, s, encoder, load_cell, sigma0=0.1):
    e, p = FFI.new("usps_swing_ekf*"), c_params()
    assert LIB.lib.usps_swing_ekf_reset(e, FFI.NULL, sigma0, sigma0) == OK
    out = []
    for j, m in enumerate(samples):
        if j > 0:
            prev = samples[j - 1]
            assert LIB.lib.usps_swing_ekf_predict(e, p, buf(prev["a"]), buf(prev["adot"]), s["h"], s["sigma_a"]) == OK
            if load_cell:  # before the accelerometer's, whose propagation comes next
                assert LIB.lib.usps_swing_ekf_tension(e, p, m["load"], buf(m["Theta"]), m["F"], s["sigma_l"],
                                                      GATES[1]) == OK
            if encoder:
                assert LIB.lib.usps_swing_ekf_encoder(e, buf(m["enc"]), s["sigma_e"], GATES[2]) == OK
            else:
                assert LIB.lib.usps_swing_ekf_accel(e, p, buf(m["f"]), buf(m["Theta"]), m["F"], s["sigma_a"],
                                                    GATES[3], 0.25 * PARAMS[1] * PARAMS[3]) == OK
            row = (list(e.y), e.nis, e.ny, e.gated)
        else:
            row = ([0.0] * 3, 0.0, 0, 0)
        out.append((np.array(list(e.x)), np.array(list(e.P)), *row))
    return out


def run_reference(samples, s, encoder, load_cell, sigma0=0.1):
    f = ref.SwingEKF(PARAMS, sigma0, sigma0)
    out = []
    for j, m in enumerate(samples):
        if j > 0:
            f.propagate(samples[j - 1]["a"], samples[j - 1]["adot"], s["h"], s["sigma_a"])
            if load_cell:
                f.load_cell(m["load"], m["Theta"], m["F"], s["sigma_l"], GATES[1])
            if encoder:
                f.encoder(m["enc"], s["sigma_e"], GATES[2])
            else:
                f.accel(m["f"], m["Theta"], m["F"], s["sigma_a"], GATES[3], 0.25 * PARAMS[1] * PARAMS[3])
            y, nis, ny, gated = f.last
            row = (list(y), nis, ny, gated)
        else:
            row = ([0.0] * 3, 0.0, 0, 0)
        upper = np.array([f.P[i, k] for i, k in spec.SWING_COV_INDEX])
        out.append((np.array(f.x, float).ravel(), upper, *row))
    return out


@pytest.mark.parametrize("encoder,load_cell", [(True, False), (False, False), (False, True)])
def test_c_filter_equals_filterpy_over_10_s(encoder, load_cell):
    samples, s = flight(outliers=(300, 301, 1500))
    c, r = run_c(samples, s, encoder, load_cell), run_reference(samples, s, encoder, load_cell)
    assert len(c) == 2001
    worst = {"x": 0.0, "P": 0.0, "y": 0.0, "nis": 0.0}
    for (xc, Pc, yc, nc, dc, gc), (xr, Pr, yr, nr, dr, gr) in zip(c, r):
        assert (dc, gc) == (dr, gr)
        worst["x"] = max(worst["x"], np.max(np.abs(xc - xr)))
        # each entry against its scale sqrt(P_ii P_jj): a cross-covariance near 0 has no relative error
        diag = Pr[[0, 4, 7, 9]]
        scale = np.array([np.sqrt(diag[i] * diag[j]) for i, j in spec.SWING_COV_INDEX])
        worst["P"] = max(worst["P"], np.max(np.abs(Pc - Pr) / scale))
        worst["y"] = max(worst["y"], np.max(np.abs(np.subtract(yc, yr))))
        worst["nis"] = max(worst["nis"], abs(nc - nr) / max(1.0, nr))
    assert max(worst.values()) <= 1e-10, worst
    # the outliers are refused with the encoder; it tracks the truth
    gated = sum(row[5] for row in c)
    if encoder:
        assert gated >= 3
    err = np.array([row[0][:2] - m["x"][:2] for row, m in zip(c, samples)])[200:]
    rms = np.degrees(np.sqrt(np.mean(err**2)))
    assert rms < (0.25 if encoder else 1.0), rms


@pytest.mark.slow
def test_filter_is_consistent_on_a_matched_truth():
    """Bar-Shalom's NEES test over 20 seeds: the seed-averaged NEES inside the two-sided 95 % band of χ²(4·20)/20 on
    at least 90 % of the samples after 1 s, encoder and IMU-only."""
    n_seeds = 20
    lo, hi = stats.chi2.ppf([0.025, 0.975], 4 * n_seeds) / n_seeds
    for encoder in (True, False):
        nees = []
        for seed in range(n_seeds):
            samples, s = flight(duration=5.0, seed=seed)
            rows = run_c(samples, s, encoder, False)
            per = []
            for (x, Pu, *_), m in zip(rows, samples):
                P = np.zeros((4, 4))
                for k, (i, j) in enumerate(spec.SWING_COV_INDEX):
                    P[i, j] = P[j, i] = Pu[k]
                e = x - m["x"]
                per.append(e @ np.linalg.solve(P, e))
            nees.append(per)
        mean = np.mean(nees, axis=0)[200:]
        inside = np.mean((mean >= lo) & (mean <= hi))
        assert inside >= 0.9, (encoder, inside, np.mean(mean))


def test_bad_input_is_refused_and_leaves_the_filter_untouched():
    e, p = FFI.new("usps_swing_ekf*"), c_params()
    E = spec.STATUS_CODE
    assert LIB.lib.usps_swing_ekf_reset(e, FFI.NULL, 0.1, 0.0) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_reset(FFI.NULL, FFI.NULL, 0.1, 0.1) == E["USPS_E_NULL"]
    assert LIB.lib.usps_swing_ekf_reset(e, buf(np.array([0.1, 0, 0, 0])), 0.1, 0.1) == OK
    before = (list(e.x), list(e.P))
    a, z = np.zeros(3), np.array([np.nan, 0.0])
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(a), FFI.NULL, 0.0, 0.05) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(np.array([np.inf, 0, 0])), FFI.NULL, 0.005, 0.05) == \
        E["USPS_E_NONFINITE"]
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(a), buf(np.array([0, np.nan, 0])), 0.005, 0.05) == \
        E["USPS_E_NONFINITE"]
    assert LIB.lib.usps_swing_ekf_encoder(e, buf(z), 0.005, 9.0) == E["USPS_E_NONFINITE"]
    assert LIB.lib.usps_swing_ekf_encoder(e, buf(np.zeros(2)), -1.0, 9.0) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_encoder(e, buf(np.zeros(2)), 0.005, 0.0) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_accel(e, p, FFI.NULL, buf(a), 10.0, 0.05, 9.0, 0.5) == E["USPS_E_NULL"]
    assert LIB.lib.usps_swing_ekf_tension(e, p, np.nan, buf(a), 10.0, 0.05, 9.0) == E["USPS_E_NONFINITE"]
    assert (list(e.x), list(e.P)) == before
    # after the accelerometer's update a sample's next step is the propagation it drives, not another update
    hover_f = np.array([0.0, 0.0, PARAMS[3]])  # hanging still: m_q f = F e_z + T R^T u = m_q g e_z
    F = M_T * PARAMS[3]
    assert LIB.lib.usps_swing_ekf_accel(e, p, buf(hover_f), buf(a), F, 0.05, 9.0, 0.5) == OK
    assert e.correlated == 1 and e.gated == 0
    after = (list(e.x), list(e.P), list(e.d), list(e.Pxd), list(e.Pdd))
    assert LIB.lib.usps_swing_ekf_encoder(e, buf(np.zeros(2)), 0.005, 9.0) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_tension(e, p, 2.0, buf(a), F, 0.05, 9.0) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_accel(e, p, buf(hover_f), buf(a), F, 0.05, 9.0, 0.5) == E["USPS_E_CONFIG"]
    assert (list(e.x), list(e.P), list(e.d), list(e.Pxd), list(e.Pdd)) == after
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(a), FFI.NULL, 0.005, 0.05) == OK
    assert e.correlated == 0
    assert LIB.lib.usps_swing_ekf_reset(e, buf(np.array([0.1, 0, 0, 0])), 0.1, 0.1) == OK
    # a predict that leaves the model's domain is refused, the estimate kept
    e.x[0] = 1.49
    e.x[2] = 50.0
    kept = list(e.x)
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(a), FFI.NULL, 0.005, 0.05) == E["USPS_E_SWING"]
    assert list(e.x) == kept


# --- flying on the estimate (the simulator's loop) -----------------------------------------------

FIG2A = np.array(spec.FIG2_TARGET)
LOOP = dict(control_rate_hz=200.0, dt=0.001)


def fly(duration=30.0, encoder=True, seed=1, **kw):
    import usps

    ekf = dict(sensors={"imu_rate_hz": 200.0, "encoder": encoder, "seed": seed}, estimator={"swing": "ekf"})
    return usps.simulate("fig2a", duration=duration, **LOOP, **ekf, **kw)


def swing_error(r):
    c = r.columns()
    late = c["t"] >= 1.0
    e = np.hypot(c["est_g1"] - c["g1"], c["est_g2"] - c["g2"])[late]
    return float(np.degrees(np.sqrt(np.mean(e**2))))


def test_fig2a_flies_on_the_estimate_within_the_goals():
    import usps

    true_swing = usps.simulate("fig2a", duration=30.0, **LOOP)
    base_swing = np.degrees(np.max(np.abs(true_swing.x[:, 3:5])))
    for encoder, goal in ((True, 0.25), (False, 1.0)):
        r = fly(encoder=encoder)
        assert r.ok, r.status_name
        assert swing_error(r) <= goal
        assert np.linalg.norm(r.x[-1, :3] - FIG2A) <= 0.01
        max_swing = np.degrees(np.max(np.abs(r.x[:, 3:5])))
        assert abs(max_swing - base_swing) <= max(0.1 * base_swing, 0.5)
        c = r.columns()
        # the controller saw the estimate, not the state
        np.testing.assert_array_equal(r.log("measured")[:, 3], c["est_g1"])
        assert np.all(c["nis_dof"][c["t"] > 0.01] == (2 if encoder else 3))


@pytest.mark.slow
@pytest.mark.parametrize("encoder", [True, pytest.param(False, marks=pytest.mark.xfail(strict=True, reason=(
    "IMU-only, seeds 0-19 put the seed-averaged NEES inside Bar-Shalom's band on 34 % of the samples (mean 5.50 "
    "for 4). The filter is consistent over 1 000 seeds (mean 3.99, test_imu_only_mean_nees_is_4_over_1000_seeds), "
    "but its error decorrelates slowly (the weakly observed pendulum mode; per-seed means from 2.2 to 11.1 here): "
    "of 50 disjoint sets of 20 seeds, 42 pass and 8 do not, seeds 0-19 among them")))])
def test_estimate_is_consistent_over_20_seeds_in_closed_loop(encoder):
    """Bar-Shalom's NEES test on fig2a (18) at 200 Hz: the seed-averaged NEES at the IMU samples after 1 s inside the
    two-sided 95 % band of χ²(4·20)/20 on at least 90 % of them."""
    import usps

    n_seeds = 20
    lo, hi = stats.chi2.ppf([0.025, 0.975], 4 * n_seeds) / n_seeds
    nees = []
    for seed in range(n_seeds):
        r = usps.simulate("fig2a", duration=10.0, sample_dt=0.005, **LOOP, sensors={
            "imu_rate_hz": 200.0, "encoder": encoder, "seed": seed}, estimator={"swing": "ekf"})
        c = r.columns()
        e = np.stack([c[f"est_{s}"] - c[s] for s in spec.SWING_STATE], axis=1)
        P = np.zeros((len(e), 4, 4))
        for k, (i, j) in enumerate(spec.SWING_COV_INDEX):
            P[:, i, j] = P[:, j, i] = c[spec.SWING_COV[k]]
        nees.append(np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0]))
    mean = np.mean(nees, axis=0)[c["t"] >= 1.0]
    assert np.mean((mean >= lo) & (mean <= hi)) >= 0.9, np.mean(mean)


@pytest.mark.slow
@pytest.mark.parametrize("at_rest", [False, True])
def test_imu_only_mean_nees_is_4_over_1000_seeds(at_rest):
    """Consistency with the power of 1 000 seeds, IMU only: each seed's NEES averaged over its samples after 1 s
    (fig2a (18) at 200 Hz in closed loop, or hovering at its set point), the mean of those independent per-seed
    means within 3 standard errors of 4. The filter that took the accelerometer's noise in its update and in the
    propagation after it as independent fails: 4.21 (3.9 standard errors), at rest 4.17 (3.3)."""
    import usps

    x0 = [*spec.FIG2_TARGET, *[0.0] * 16] if at_rest else None
    per_seed = []
    for seed in range(1000):
        r = usps.simulate("fig2a", duration=10.0, x0=x0, sample_dt=0.005, **LOOP, sensors={
            "imu_rate_hz": 200.0, "encoder": False, "seed": seed}, estimator={"swing": "ekf"})
        c = r.columns()
        after = c["t"] >= 1.0
        e = np.stack([c[f"est_{s}"] - c[s] for s in spec.SWING_STATE], axis=1)[after]
        P = np.zeros((len(e), 4, 4))
        for k, (i, j) in enumerate(spec.SWING_COV_INDEX):
            P[:, i, j] = P[:, j, i] = c[spec.SWING_COV[k]][after]
        per_seed.append(np.mean(np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])))
    mean, se = np.mean(per_seed), np.std(per_seed, ddof=1) / np.sqrt(len(per_seed))
    assert abs(mean - 4.0) <= 3 * se, (mean, se)


def test_ekf_settings_are_checked_naming_the_field():
    import usps
    from usps.settings.config import UspsError

    def refused(field, **kw):
        with pytest.raises(UspsError) as e:
            usps.simulate("fig2a", duration=0.1, **{**LOOP, **kw})
        assert e.value.field == field, e.value

    refused("sensors.imu_rate_hz", sensors={"imu_rate_hz": 300.0}, estimator={"swing": "ekf"})
    refused("sensors.accel_noise", sensors={"imu_rate_hz": 200.0, "accel_noise": -1.0}, estimator={"swing": "ekf"})
    refused("estimator.swing", estimator={"swing": "ekf"})  # no IMU: nothing to propagate with
    refused("estimator.swing", control_rate_hz=0.0, sensors={"imu_rate_hz": 200.0}, estimator={"swing": "ekf"})
    refused("sensors", sensors={"imu_rate_hz": 200.0})  # sensors nobody reads
    refused("sensors.encoder_noise", sensors={"imu_rate_hz": 200.0, "encoder_noise": 0.01}, estimator={"swing": "ekf"})
    refused("estimator.swingg", estimator={"swingg": "ekf"})
    refused("noise.swing", noise={"swing": 0.01}, sensors={"imu_rate_hz": 200.0}, estimator={"swing": "ekf"})
    refused("sensors.imu_rate_hz", dt=0.002, control_rate_hz=100.0, sensors={"imu_rate_hz": 300.0},
            estimator={"swing": "ekf"})  # 3.3 ms: not a whole number of 2 ms steps
    with pytest.raises(UspsError) as e:  # the UAV alone has no swing
        usps.simulate("fig3a", duration=0.1, **LOOP, sensors={"imu_rate_hz": 200.0}, estimator={"swing": "ekf"})
    assert e.value.field == "estimator.swing"


def test_cli_refuses_a_bad_sensor_rate_in_one_line(tmp_path, capsys):
    from usps import cli

    code = cli.main(["simulate", "--scenario", "fig2a", "--param", "control_rate_hz=200", "--param",
                     "imu_rate_hz=300", "--param", "estimator.swing=ekf", "--out", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "sensors.imu_rate_hz" in err, err


def test_sweep_varies_a_sensor_setting(tmp_path):
    from usps.analysis import sweep

    scenario = tmp_path / "ekf.toml"
    text = (spec_scenario_text() + "\n[loop]\ncontrol_rate_hz = 200.0\n[sensors]\nimu_rate_hz = 200.0\n"
            "encoder = true\n[estimator]\nswing = \"ekf\"\n")
    scenario.write_text(text)
    summary = sweep.run(str(scenario), ["sensors.encoder_noise=grid:0.002:0.02:2"], out=tmp_path / "s",
                        duration=2.0, dt=0.001)
    table = sweep.read(tmp_path / "s")
    assert table.num_rows == 2 and set(table.column("status_name").to_pylist()) == {"USPS_OK"}
    assert sorted(table.column("sensors.encoder_noise").to_pylist()) == [0.002, 0.02]
    assert summary is not None


def spec_scenario_text():
    from importlib import resources

    return (resources.files("usps.settings") / "scenarios" / "fig2a.toml").read_text()


def test_controller_object_fuses_sensor_samples_and_flies_on_them(tmp_path):
    import usps

    samples, s = flight(duration=2.0)
    kw = dict(control_rate_hz=200.0, sensors={"imu_rate_hz": 200.0, "encoder": True, "accel_noise": s["sigma_a"],
                                               "encoder_noise": s["sigma_e"]}, estimator={"swing": "ekf"})
    ctl = usps.Controller("fig2a", **kw)
    for m in samples:
        ctl.sense(m["f"], m["Theta"], m["omega"], m["F"], encoder=m["enc"])
    x_est, P = ctl.swing_estimate
    expected = run_reference(samples, s, True, False)[-1]
    np.testing.assert_allclose(x_est, expected[0], rtol=0, atol=1e-10)
    np.testing.assert_allclose([P[i, j] for i, j in spec.SWING_COV_INDEX], expected[1], rtol=1e-9, atol=0)
    # the step flies on the estimate: the measured swing it is given is ignored
    x = np.zeros(16)
    x[:3] = (0.1, 0.2, 2.0)
    x[3:5] = (0.3, -0.3)
    plain = usps.Controller("fig2a")
    F, tau = ctl.step(0.0, x)
    x_seen = x.copy()
    x_seen[[3, 4, 8, 9]] = x_est
    F0, tau0 = plain.step(0.0, x_seen)
    assert F == F0 and np.array_equal(tau, tau0)
    from usps.settings.config import UspsError
    with pytest.raises(UspsError, match="encoder"):
        ctl.sense(np.zeros(3), np.zeros(3), np.zeros(3), 10.0)
    with pytest.raises(UspsError, match="swing"):
        plain.sense(np.zeros(3), np.zeros(3), np.zeros(3), 10.0)


def test_single_precision_flies_on_the_estimate_like_double():
    """The float build (the target's arithmetic, fma contracted as its compiler does on the host: usps._cusps_single)
    runs the same filter: its estimate and its flight stay within float rounding's reach of double's."""
    d, s = fly(duration=10.0), fly(duration=10.0, precision="single")
    assert d.ok and s.ok, (d.status_name, s.status_name)
    assert swing_error(s) <= 0.25
    np.testing.assert_allclose(s.log("est"), d.log("est"), rtol=0, atol=2e-4)
    assert np.max(np.abs(s.x[:, :3] - d.x[:, :3])) <= 1e-3


def test_a_gym_env_on_an_ekf_scenario_observes_the_estimate(tmp_path):
    gym = pytest.importorskip("gymnasium")
    import usps.gym  # noqa: F401

    scenario = tmp_path / "ekf.toml"
    scenario.write_text(spec_scenario_text() + "\n[loop]\ncontrol_rate_hz = 100.0\n[sensors]\nimu_rate_hz = 100.0\n"
                        "encoder = true\n[estimator]\nswing = \"ekf\"\n")
    env = gym.make("usps/PayloadHover-v0", scenario=str(scenario), action_mode="residual")
    obs, _ = env.reset(seed=0)
    # at t = 0 the controller and the agent see the EKF's prior, the hanging rest, not fig2a's (5, -5) deg swing
    assert obs[3] == 0.0 and obs[4] == 0.0
    for _ in range(50):
        obs, _, terminated, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        assert not terminated, info
    assert 0 < np.max(np.abs(obs[3:5])) < 0.2


FMA_PROGRAM = r"""
#include <stdio.h>
#include "usps_estimators.h"
#include "usps_paper_config.h"

/* stdin: h sigma_a sigma_e gate2 gate3 tension_min, then per sample a[3] adot[3] f[3] Theta[3] F enc[2];
 * stdout: x[4] and gated after each sample */
int main(void) {
  usps_sim_config c;
  usps_swing_ekf e;
  float h, sa, se, g2, g3, tmin, v[15], prev[6] = {0};
  int encoder, j = 0, k, s = 0;
  usps_paper_config(&c, 18);
  if (scanf("%d %f %f %f %f %f %f", &encoder, &h, &sa, &se, &g2, &g3, &tmin) != 7) return 2;
  s |= usps_swing_ekf_reset(&e, NULL, 0.1f, 0.1f);
  while (1) {
    for (k = 0; k < 15; ++k) if (scanf("%f", &v[k]) != 1) break;
    if (k < 15) break;
    if (j > 0) {
      s |= usps_swing_ekf_predict(&e, &c.params, prev, prev + 3, h, sa);
      s |= encoder ? usps_swing_ekf_encoder(&e, v + 13, se, g2)
                   : usps_swing_ekf_accel(&e, &c.params, v + 6, v + 9, v[12], sa, g3, tmin);
    }
    for (k = 0; k < 6; ++k) prev[k] = v[k];
    printf("%.9g %.9g %.9g %.9g %d\n", (double)e.x[0], (double)e.x[1], (double)e.x[2], (double)e.x[3], e.gated);
    ++j;
  }
  return s != USPS_OK;
}
"""


@pytest.mark.toolchain
@pytest.mark.parametrize("encoder", [True, False])
def test_single_precision_filter_with_fma_follows_the_double_reference(tmp_path, encoder):
    """The EKF as the Cortex-M4F computes it (float, hardware fma: -mfma on the host) against the double filterpy
    reference on the same 10 s of samples: within a fiftieth of the encoder's sigma, the same gate decisions."""
    import subprocess

    from tests.cbuild import GENERATED, STRICT

    src, exe = tmp_path / "ekf.c", tmp_path / "ekf"
    src.write_text(FMA_PROGRAM)
    flags = [f for f in STRICT if f != "-Wmissing-prototypes"]
    build = subprocess.run(["gcc", *flags, "-O2", "-mfma", "-DUSPS_SINGLE_PRECISION", f"-I{GENERATED}", str(src),
                            *map(str, sorted(GENERATED.glob("*.c"))), "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    samples, s = flight(outliers=(300, 301, 1500))
    tmin = spec.SWING_TAUT_FRACTION * PARAMS[1] * PARAMS[3]
    lines = [f"{int(encoder)} {s['h']!r} {s['sigma_a']!r} {s['sigma_e']!r} {GATES[2]!r} {GATES[3]!r} {tmin!r}"]
    lines += [" ".join(repr(float(v)) for v in (*m["a"], *m["adot"], *m["f"], *m["Theta"], m["F"], *m["enc"]))
              for m in samples]
    out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
    rows = np.array([[float(v) for v in line.split()] for line in out.stdout.splitlines()])
    reference = run_reference(samples, s, encoder, False, sigma0=0.1)
    x_ref = np.array([r[0] for r in reference])
    assert rows.shape == (len(samples), 5)
    print(f"float + fma against double: max abs(x) difference {np.max(np.abs(rows[:, :4] - x_ref)):.2e}")
    assert np.max(np.abs(rows[:, :4] - x_ref)) <= s["sigma_e"] / 50
    np.testing.assert_array_equal(rows[:, 4], [r[5] for r in reference])
