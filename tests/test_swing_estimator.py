"""Issue 26: the swing-state EKF — its derivation against Newton's laws, the generated C filter against an
independent filterpy EKF (1e-10 over 10 s), its consistency on a matched truth, and its refusals."""

import numpy as np
import pytest
import sympy as sp
import swing_reference as ref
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
        f = ref.rotation(Th).T @ (qdds[k] + np.array([0, 0, PARAMS[3]])) + rng.normal(0, sigma_a, 3)
        enc = xs[k, :2] + rng.normal(0, sigma_e, 2)
        if k // every in outliers:
            enc = enc + 0.2
        samples.append(dict(t=t[k], x=xs[k], f=f, Theta=Th, F=F, a=ref.rotation(Th) @ f - [0, 0, PARAMS[3]],
                            enc=enc, load=Ts[k] + rng.normal(0, sigma_l)))
    return samples, dict(h=every * 1e-3, sigma_a=sigma_a, sigma_e=sigma_e, sigma_l=sigma_l)


def run_c(samples, s, encoder, load_cell, sigma0=0.1):
    e, p = FFI.new("usps_swing_ekf*"), c_params()
    assert LIB.lib.usps_swing_ekf_reset(e, FFI.NULL, sigma0, sigma0) == OK
    out = []
    for j, m in enumerate(samples):
        if j > 0:
            assert LIB.lib.usps_swing_ekf_predict(e, p, buf(samples[j - 1]["a"]), s["h"], s["sigma_a"]) == OK
            if encoder:
                assert LIB.lib.usps_swing_ekf_encoder(e, buf(m["enc"]), s["sigma_e"], GATES[2]) == OK
            else:
                assert LIB.lib.usps_swing_ekf_accel(e, p, buf(m["f"]), buf(m["Theta"]), m["F"], s["sigma_a"],
                                                    GATES[3], 0.25 * PARAMS[1] * PARAMS[3]) == OK
            row = (list(e.y), e.nis, e.ny, e.gated)
            if load_cell:
                assert LIB.lib.usps_swing_ekf_tension(e, p, m["load"], buf(m["Theta"]), m["F"], s["sigma_l"],
                                                      GATES[1]) == OK
        else:
            row = ([0.0] * 3, 0.0, 0, 0)
        out.append((np.array(list(e.x)), np.array(list(e.P)), *row))
    return out


def run_reference(samples, s, encoder, load_cell, sigma0=0.1):
    f = ref.SwingEKF(PARAMS, sigma0, sigma0)
    out = []
    for j, m in enumerate(samples):
        if j > 0:
            f.propagate(samples[j - 1]["a"], s["h"], s["sigma_a"])
            if encoder:
                f.encoder(m["enc"], s["sigma_e"], GATES[2])
            else:
                f.accel(m["f"], m["Theta"], m["F"], s["sigma_a"], GATES[3], 0.25 * PARAMS[1] * PARAMS[3])
            y, nis, ny, gated = f.last
            if load_cell:
                f.load_cell(m["load"], m["Theta"], m["F"], s["sigma_l"], GATES[1])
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
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(a), 0.0, 0.05) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(np.array([np.inf, 0, 0])), 0.005, 0.05) == E["USPS_E_NONFINITE"]
    assert LIB.lib.usps_swing_ekf_encoder(e, buf(z), 0.005, 9.0) == E["USPS_E_NONFINITE"]
    assert LIB.lib.usps_swing_ekf_encoder(e, buf(np.zeros(2)), -1.0, 9.0) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_encoder(e, buf(np.zeros(2)), 0.005, 0.0) == E["USPS_E_CONFIG"]
    assert LIB.lib.usps_swing_ekf_accel(e, p, FFI.NULL, buf(a), 10.0, 0.05, 9.0, 0.5) == E["USPS_E_NULL"]
    assert LIB.lib.usps_swing_ekf_tension(e, p, np.nan, buf(a), 10.0, 0.05, 9.0) == E["USPS_E_NONFINITE"]
    assert (list(e.x), list(e.P)) == before
    # a predict that leaves the model's domain is refused, the estimate kept
    e.x[0] = 1.49
    e.x[2] = 50.0
    kept = list(e.x)
    assert LIB.lib.usps_swing_ekf_predict(e, p, buf(a), 0.005, 0.05) == E["USPS_E_SWING"]
    assert list(e.x) == kept
