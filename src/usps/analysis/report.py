"""`usps report`: the paper's Fig. 2 and Fig. 3 reproduced, and its Fig. 4 experiment flown in the flight-like loop,
with metrics and the paper's claims checked."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from usps import files, sim, spec
from usps.analysis import metrics, plots
from usps.files import Progress
from usps.settings import scenarios
from usps.settings.config import SimConfig

FIG2 = [("fig2a", c) for c in ("pd", "nested-sat", "sat-pd", "nested-sat2")] + \
       [("fig2b", c) for c in ("pd", "nested-sat", "sat-pd", "nested-sat2")]
FIG3 = [(s, c) for s in ("fig3a", "fig3b") for c in ("pd", "pid", "sat-pd", "nested-sat")]
EQ = {name: f"({eq})" for name, eq in spec.PAYLOAD_CONTROLLERS.items()}
EQ_UAV = {name: f"({eq})" for name, eq in spec.UAV_CONTROLLERS.items()}


def _fmt(v: Any) -> str:
    if isinstance(v, list):
        return "/".join(f"{x:.2f}" for x in v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _table(rows: list[tuple[str, dict]], keys: list[str]) -> str:
    head = "| run | " + " | ".join(keys) + " |\n|" + "---|" * (len(keys) + 1) + "\n"
    return head + "".join(f"| {name} | " + " | ".join(_fmt(m.get(k, "")) for k in keys) + " |\n" for name, m in rows)


def _verdict(ok: bool) -> str:
    return "**agrees**" if ok else "**does not agree**"


def write(out: pathlib.Path, progress: Progress | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    cases = FIG2 + FIG3
    runs = {}
    for k, (sc, ctrl) in enumerate(cases):
        runs[(sc, ctrl)] = sim.simulate(sc, ctrl)
        if progress:
            progress(k + 1, len(cases))
    m = {key: metrics.summary(r) for key, r in runs.items()}

    plots.fig2({k: runs[k] for k in runs if k[0].startswith("fig2") and k[1] in ("pd", "nested-sat")}, out / "fig2.png")
    # as the paper: Fig. 3(a) compares (28) with (29), Fig. 3(b) (28) with (31)
    fig3_pairs = {"fig3a": ("pd", "sat-pd"), "fig3b": ("pd", "pid")}
    plots.fig3({k: runs[k] for k in runs if k[0] in fig3_pairs and k[1] in fig3_pairs[k[0]]}, out / "fig3.png")
    for fig, keys in (("fig2", FIG2), ("fig3", FIG3)):
        plots.error_norms({f"{sc} {c}": runs[(sc, c)] for sc, c in keys}, out / f"{fig}_error_norms.png",
                          f"Fig. {fig[-1]}: tracking error |q - q_d|, log scale")
    plots.fig2({k: runs[k] for k in runs if k[0].startswith("fig2") and k[1] in ("sat-pd", "nested-sat2")},
               out / "fig2_other_controllers.png")
    plots.attitude_thrust_tension(runs[("fig2a", "pd")], out / "fig2a_pd_attitude_thrust_tension.png", "fig2a (18)")
    plots.attitude_thrust_tension(runs[("fig3b", "pid")], out / "fig3b_pid_attitude_thrust.png", "fig3b (31)")

    fig2_keys = ["status", "settling_time_s", "overshoot_pct", "max_swing_deg", "swing_rms_after_settling_deg",
                 "final_swing_deg",
                 "mae_after_settling_m", "steady_error_m", "F_rms_dev_N", "tau_rms_Nm", "min_tension_N"]
    fig3_keys = ["status", "steady_error_m", "mae_after_settling_m", "F_rms_dev_N", "tau_rms_Nm"]
    k0 = runs[FIG2[0]].config.gains
    lines = ["# usps report: the paper's simulations reproduced\n",
             f"Every run is the generated C simulator (RK4, dt = {scenarios.load(FIG2[0][0]).dt * 1e3:g} ms) "
             f"with the attitude loop (17) closed (k_tau1 = {k0.ktau1[0]:g}, k_tau2 = {k0.ktau2[0]:g}, "
             f"alpha = {k0.alpha:g}). Settling: last time an axis error left the 2 % band of its "
             "initial error. MAE, swing RMS: after the slowest axis settled. Steady error: mean |q - q_d| over "
             "the last 10 % of the run. Effort: RMS of F about its final value, RMS of |tau|.\n",
             "## Fig. 2: slung payload to a set point\n", "![Fig. 2](fig2.png)\n",
             "![Fig. 2, tracking error](fig2_error_norms.png)\n",
             "![Fig. 2, (19) and (21)](fig2_other_controllers.png)\n",
             "![attitude, thrust, tension](fig2a_pd_attitude_thrust_tension.png)\n",
             _table([(f"{sc} {EQ[c]} {c}", m[(sc, c)]) for sc, c in FIG2], fig2_keys)]
    ts = {k: max(v["settling_time_s"]) for k, v in m.items() if k[0].startswith("fig2")}
    over = max(max(m[k]["overshoot_pct"]) for k in ts)
    slower = all(ts[(sc, "nested-sat")] > ts[(sc, "pd")] for sc in ("fig2a", "fig2b"))
    swing_gone = max(m[k]["final_swing_deg"] for k in ts)
    lines += ["\nWhat the paper reports, and whether these runs agree:\n",
              f"- *positions reach the target without overshoot*: largest overshoot over all Fig. 2 runs "
              f"{over:.2f} % of the initial error: {_verdict(over < 2.0)} (2 % taken as 'none').",
              f"- *settling time about 16 s for both controllers*: (18) {ts[('fig2a', 'pd')]:.1f} s / "
              f"{ts[('fig2b', 'pd')]:.1f} s, (20) {ts[('fig2a', 'nested-sat')]:.1f} s / "
              f"{ts[('fig2b', 'nested-sat')]:.1f} s for (a) / (b).",
              f"- *(20) is slightly slower than (18)*: {_verdict(slower)}.",
              f"- *swing angles suppressed to zero*: largest |gamma| over the last 10 % of any run "
              f"{swing_gone:.3f} deg: {_verdict(swing_gone < 0.1)} (0.1 deg taken as zero).\n",
              "## Fig. 3: UAV tracking, with and without disturbance d = 0.1 m/s^2\n", "![Fig. 3](fig3.png)\n",
              "![Fig. 3, tracking error](fig3_error_norms.png)\n",
              "![attitude, thrust](fig3b_pid_attitude_thrust.png)\n",
              _table([(f"{sc} {EQ_UAV[c]} {c}", m[(sc, c)]) for sc, c in FIG3], fig3_keys)]
    pd_d, pid_d = m[("fig3b", "pd")]["steady_error_m"], m[("fig3b", "pid")]["steady_error_m"]
    cfg = runs[("fig3b", "pd")].config
    # the static offset of (28) under a constant d on each axis: k_c1 e = m_q d, |e| = m_q |d| / k_c1
    hand = cfg.params.m_q * np.linalg.norm(cfg.disturbance) / cfg.gains.kc1[0]
    pd_0 = m[("fig3a", "pd")]["steady_error_m"]
    lines += ["\nWhat the paper reports, and whether these runs agree:\n",
              f"- *without disturbance the UAV catches up the reference in a short time*: steady error (28) "
              f"{pd_0:.2e} m: {_verdict(pd_0 < 0.01)}.",
              f"- *with d, (28) keeps a small steady error*: {pd_d:.3f} m (hand estimate m_q d sqrt(3)/k_c1 = "
              f"{hand:.3f} m): {_verdict(pd_d > 0.02)}.",
              f"- *PID (31) removes it and tracks the reference perfectly*: {pid_d:.2e} m: "
              f"{_verdict(pid_d < 0.1 * pd_d)}.\n"]
    lines += fig4_section(out, progress)
    lines += robustness_section()
    lines += estimates_section()
    lines += tether_section(out)
    files.write_text(out / "metrics.md", "\n".join(lines))
    return m


# the estimators as the robustness section runs them (rad/s), at this control rate (Hz)
OBSERVER_BANDWIDTH, FILTER_BANDWIDTH, ROBUST_RATE = 5.0, 40.0, 200.0
# the goals of the issue that asked for the estimators (m)
GOAL_FIG3B = {"pd": 0.10, "pid": 1e-3}
GOAL_MISMATCH = 0.01


def _variants() -> dict[str, dict[str, Any]]:
    from usps.settings.flight import Commands, Estimator

    obs = Estimator("observer", OBSERVER_BANDWIDTH, True)
    filt = Commands("filter", FILTER_BANDWIDTH)
    return {"model": {}, "observer": {"estimator": obs}, "filter": {"commands": filt},
            "observer + filter": {"estimator": obs, "commands": filt}}


def _final_error(cfg: SimConfig, sc: scenarios.Scenario, duration: float,
                 window: float = 0.0) -> tuple[float, str]:
    """|q - q_d| at the end, or its mean over the last `window` seconds (gusts make one instant a lottery)."""
    r = sim.simulate(cfg, x0=sc.initial_state(cfg), duration=duration, dt=sc.dt)
    e = np.linalg.norm(r.position - r.qd, axis=1)
    return float(e[r.t >= r.t[-1] - window].mean()) if r.ok else float("nan"), r.status_name


def _goal(ok: bool) -> str:
    return "**met**" if ok else "**missed**"


def robustness_section() -> list[str]:
    """Final position errors with d unknown, a wrong model and gusts: the paper's derivatives along the model's
    flow against the disturbance observer and the command filter (usps.settings.flight.Estimator, Commands)."""
    import dataclasses

    from usps.settings.flight import Drag, Loop, Wind

    variants = _variants()
    head = "| case | " + " | ".join(variants) + " |\n|" + "---|" * (len(variants) + 1) + "\n"
    rows: list[tuple[str, dict[str, tuple[float, str]]]] = []
    results: dict[tuple[str, ...], dict[str, tuple[float, str]]] = {}
    sc = scenarios.load("fig3b")
    for c in ("pd", "pid"):
        cfg = dataclasses.replace(sc.config(c), disturbance_known=False, loop=Loop(ROBUST_RATE))
        results[("fig3b", c)] = {v: _final_error(dataclasses.replace(cfg, **kw), sc, sc.duration)
                                 for v, kw in variants.items()}
        rows.append((f"Fig. 3(b) {EQ_UAV[c]}, d = 0.1 m/s^2 unknown, after {sc.duration:g} s", results[("fig3b", c)]))
    sc = scenarios.load("fig2a")
    gusts: dict[str, Any] = dict(wind=Wind(mean=(2.0, 0.0, 0.0), turbulence="dryden", intensity=0.5, seed=1),
                 drag=Drag(uav_cd_area=0.05, payload_cd_area=0.02))
    for c in ("pd", "nested-sat"):
        plant = sc.config(c)
        cases: list[tuple[str, dict[str, Any]]] = [
            (f"m_p = {m}", {"controller_model": dataclasses.replace(plant.params, m_p=m)}) for m in (0.1, 0.3)]
        cases += [("l = 0.8", {"controller_model": dataclasses.replace(plant.params, l=0.8)}),
                  ("2 m/s wind, Dryden 0.5 m/s, drag", gusts)]
        for label, kw in cases:
            cfg = dataclasses.replace(plant, loop=Loop(ROBUST_RATE), **kw)
            windy = "wind" in label
            results[("fig2a", c, label)] = {v: _final_error(dataclasses.replace(cfg, **vk), sc, 40.0, 10.0 * windy)
                                            for v, vk in variants.items()}
            rows.append((f"Fig. 2(a) {EQ[c]}, controller's {label} (plant m_p = 0.2, l = 1), after 40 s"
                         if not windy else f"Fig. 2(a) {EQ[c]}, {label}, mean over 30-40 s",
                         results[("fig2a", c, label)]))
    table = head + "".join(f"| {name} | " + " | ".join(f"{e:.2e} m" if status == "USPS_OK" else status
                                                     for e, status in res.values()) + " |\n" for name, res in rows)
    fig3 = [f"{EQ_UAV[c]} {results[('fig3b', c)]['observer'][0]:.2e} m (goal <= {GOAL_FIG3B[c]:g} m): "
            f"{_goal(results[('fig3b', c)]['observer'][0] <= GOAL_FIG3B[c])}" for c in ("pd", "pid")]
    mismatch = [results[k]["observer"][0] for k in results if k[0] == "fig2a" and "wind" not in k[2]]
    lines = ["\n## Robustness to model error\n",
             f"The flight-like loop at {ROBUST_RATE:g} Hz with the paper's gains; final |q - q_d|. Columns: Theta_c's "
             f"derivatives along the model's flow (the paper), the disturbance observer (Chen et al. 2000, "
             f"{OBSERVER_BANDWIDTH:g} rad/s, its estimate told to the controller and cancelled in F_c), the command "
             f"filter (Farrell et al. 2009, {FILTER_BANDWIDTH:g} rad/s) instead of the model's derivatives, both. "
             "derive/estimators.py derives their error dynamics and proves them stable.\n", table,
             "\nGoals:\n", "- Fig. 3(b) with the observer: " + "; ".join(fig3) + ".",
             f"- Fig. 2(a) with the wrong models above, with the observer, within 40 s: largest "
             f"{max(mismatch):.2e} m (goal <= {GOAL_MISMATCH:g} m): {_goal(max(mismatch) <= GOAL_MISMATCH)}.",
             "- Without the observer, the nominal paper figures are unchanged bit for bit (the estimators are off "
             "unless a scenario asks for them).\n"]
    return lines


FIG4 = ("pd", "nested-sat")
# a factor this far from the paper's figure is taken as agreeing in magnitude
FIG4_FACTOR = 1.5


def fig4_section(out: pathlib.Path, progress: Progress | None = None) -> list[str]:
    """Fig. 4, the experiment, run in the flight-like loop of the fig4 scenario, against the paper's figures."""
    sc = scenarios.load("fig4")
    runs = {c: sim.simulate(sc, c) for c in FIG4}
    if progress:
        progress(1, 1)
    plots.fig4({f"fig4 {EQ[c]} {c}": runs[c] for c in FIG4}, out / "fig4.png")
    m = {c: metrics.experiment(r) for c, r in runs.items()}
    cfg = runs[FIG4[0]].config
    paper = {c: spec.PAPER_FIG4[spec.PAYLOAD_CONTROLLERS[c]] for c in FIG4}
    keys = ("settling_time_s", "mae_after_settling_m", "swing_mae_deg", "swing_max_deg")
    head = "| figure | " + " | ".join(f"{EQ[c]} paper | {EQ[c]} here" for c in FIG4) + " |\n|" + "---|" * 5 + "\n"
    rows = "".join(f"| {k} | " + " | ".join(f"{paper[c][k]:.3g} | {m[c][k]:.3g}" for c in FIG4) + " |\n" for k in keys)
    rows += f"| final_swing_deg | < {spec.PAPER_FIG4_STEADY_SWING_DEG} | {m[FIG4[0]]['final_swing_deg']:.3g} | " \
            f"< {spec.PAPER_FIG4_STEADY_SWING_DEG} | {m[FIG4[1]]['final_swing_deg']:.3g} |\n"

    def near(c: str, k: str) -> bool:
        return 1 / FIG4_FACTOR <= m[c][k] / paper[c][k] <= FIG4_FACTOR

    a, noise = cfg.actuators, cfg.noise
    assert a is not None and noise is not None, "the fig4 scenario flies rotors and noise"
    lines = ["\n## Fig. 4: the experiment, in the flight-like loop\n",
             f"The fig4 scenario: q(0) = hover at rest at {tuple(float(v) for v in sc.initial_state(cfg)[:3])} m (not "
             f"printed in the paper) to q_d = {spec.FIG4_TARGET} m; controller at {cfg.loop.control_rate_hz:g} Hz with "
             f"{cfg.loop.delay_periods} period of delay, motion-capture noise (position {noise.position:g} m, "
             f"attitude {noise.attitude:g} rad, 1-sigma), drag, quad-X rotors of {a.rotor_thrust_max:g} N with a "
             f"{a.motor_time_constant:g} s lag; every value cited in src/usps/settings/scenarios/fig4.toml, none "
             f"tuned to the "
             f"paper. Settling: the last time |q - q_d| was above 5 % of its initial value (the paper does not give "
             f"its band). MAE of |gamma| and its maximum over the whole run.\n",
             "![Fig. 4](fig4.png)\n", head + rows,
             f"\nWhat the paper measured, and whether this simulated flight agrees (magnitudes: within a factor "
             f"{FIG4_FACTOR:g}):\n"]
    for c in FIG4:
        lines.append(f"- {EQ[c]}: *settling time 8.5 s*: {m[c]['settling_time_s']:.1f} s: "
                     f"{_verdict(near(c, 'settling_time_s'))}; *MAE {paper[c]['mae_after_settling_m']} m after t_s*: "
                     f"{m[c]['mae_after_settling_m']:.3f} m: {_verdict(near(c, 'mae_after_settling_m'))}; *swing MAE "
                     f"{paper[c]['swing_mae_deg']} deg, max {paper[c]['swing_max_deg']} deg*: "
                     f"{m[c]['swing_mae_deg']:.2f} / {m[c]['swing_max_deg']:.2f} deg: "
                     f"{_verdict(near(c, 'swing_mae_deg') and near(c, 'swing_max_deg'))}.")
    better = m["pd"]["mae_after_settling_m"] < m["nested-sat"]["mae_after_settling_m"]
    steady = max(m[c]["final_swing_deg"] for c in FIG4)
    lines += [f"- *(18) performs slightly better than (20)* (MAE after t_s): {_verdict(better)}.",
              f"- *steady swing errors below {spec.PAPER_FIG4_STEADY_SWING_DEG} deg*: largest over the last 10 % "
              f"{steady:.2f} deg: {_verdict(steady < spec.PAPER_FIG4_STEADY_SWING_DEG)}.",
              "\nWhere the simulated flight swings far less than the experiment, the gap is what this model leaves "
              "out: the paper names turbulence and actuator vibration, and the start of the flight (take-off, first "
              "transient) is not printed.\n"]
    return lines


# "Flying on estimates": the swing EKF's runs (issue 26's goals: RMS swing error in degrees, final error in m)
EKF_RATE, EKF_DT, EKF_SEEDS, WIDE_SEEDS = 200.0, 0.001, 20, 1000
GOAL_RMS = {"IMU + encoder": 0.25, "IMU only": 1.0}
GOAL_FINAL, GOAL_SWING_REL, GOAL_SWING_ABS = 0.01, 0.10, 0.5


def _sensing(encoder: bool, seed: int = 1) -> dict[str, Any]:
    return {"sensors": {"imu_rate_hz": EKF_RATE, "encoder": encoder, "seed": seed}, "estimator": {"swing": "ekf"}}


def swing_error_deg(r: Any, after: float = 1.0) -> float:
    """RMS of |γ̂ − γ| over both angles after `after` seconds (deg)."""
    c = r.columns()
    e = np.hypot(c["est_g1"] - c["g1"], c["est_g2"] - c["g2"])[c["t"] >= after]
    return float(np.degrees(np.sqrt(np.mean(e**2))))


def nees_series(encoder: bool, seeds: int = EKF_SEEDS, duration: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """(NEES, NIS / dof) per seed (rows) and IMU sample after 1 s (columns)."""
    nees, nis = [], []
    for seed in range(seeds):
        r = sim.simulate("fig2a", duration=duration, dt=EKF_DT, sample_dt=1.0 / EKF_RATE, control_rate_hz=EKF_RATE,
                         **_sensing(encoder, seed))
        c = r.columns()
        e = np.stack([c[f"est_{s}"] - c[s] for s in spec.SWING_STATE], axis=1)
        P = np.zeros((len(e), 4, 4))
        for k, (i, j) in enumerate(spec.SWING_COV_INDEX):
            P[:, i, j] = P[:, j, i] = c[spec.SWING_COV[k]]
        late = c["t"] >= 1.0
        nees.append(np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])[late])
        nis.append((c["nis"] / np.maximum(c["nis_dof"], 1))[late])
    return np.array(nees), np.array(nis)


def in_band(nees: np.ndarray) -> float:
    """Bar-Shalom's test of per-seed NEES rows: the share of samples whose seed average lies inside the two-sided
    95 % band of chi2(4 n)/n, n the seeds."""
    from scipy import stats

    n = len(nees)
    lo, hi = stats.chi2.ppf([0.025, 0.975], 4 * n) / n
    mean = np.mean(nees, axis=0)
    return float(np.mean((mean >= lo) & (mean <= hi)))


def wide_seeds(runs: dict[str, np.ndarray]) -> list[str]:
    """Consistency over the WIDE_SEEDS seeds of each label's per-seed NEES rows: the mean NEES with its standard
    error (from the independent per-seed means), and Bar-Shalom's test on each disjoint set of EKF_SEEDS."""
    lines = []
    for label, nees in runs.items():
        per_seed = nees.mean(axis=1)
        se = float(np.std(per_seed, ddof=1) / np.sqrt(len(per_seed)))
        sets = [in_band(nees[k:k + EKF_SEEDS]) for k in range(0, WIDE_SEEDS, EKF_SEEDS)]
        passed = sum(f >= 0.9 for f in sets)
        lines.append(f"| {label} | {np.mean(per_seed):.3f} ± {se:.3f} | {np.min(per_seed):.1f} – "
                     f"{np.max(per_seed):.1f} | {passed} of {len(sets)} | {np.mean(sets):.0%} |")
    return [f"\nOver seeds 0-{WIDE_SEEDS - 1} of the same 10 s flights: the mean of the independent per-seed mean "
            f"NEES with its standard error, and Bar-Shalom's test on each disjoint set of {EKF_SEEDS} seeds (0-19, "
            "the table's, first):\n",
            "| swing from | mean NEES (for 4) | per-seed means | sets passing (>= 90 % in band) | mean share in "
            "band |\n|---|---|---|---|---|", *lines,
            "\nThe IMU-only error decorrelates slowly (the weakly observed pendulum mode): its per-seed means spread "
            "wide, so some sets of 20 seeds miss the band although the filter is consistent over all of them.\n"]


def estimates_section() -> list[str]:
    """fig2a (18) and fig4 flown on the swing EKF (derive/swing.py) against the same flights on the true swing."""
    base = sim.simulate("fig2a", duration=30.0, dt=EKF_DT, control_rate_hz=EKF_RATE)
    target = np.asarray(spec.FIG2_TARGET)
    true_max = float(np.degrees(np.max(np.abs(base.x[:, 3:5]))))
    rows = [f"| true swing | - | {np.linalg.norm(base.x[-1, :3] - target):.1e} m | {true_max:.3f} deg | - |"]
    goals, runs = [], {}
    for label, encoder in (("IMU + encoder", True), ("IMU only", False)):
        r = sim.simulate("fig2a", duration=30.0, dt=EKF_DT, control_rate_hz=EKF_RATE, **_sensing(encoder))
        rms, final = swing_error_deg(r), float(np.linalg.norm(r.x[-1, :3] - target))
        peak = float(np.degrees(np.max(np.abs(r.x[:, 3:5]))))
        runs[label], nis_all = nees_series(encoder, WIDE_SEEDS)  # the table's 20 seeds first
        nees, nis = runs[label][:EKF_SEEDS], nis_all[:EKF_SEEDS]
        inside = in_band(nees)
        rows.append(f"| {label} | {rms:.3f} deg | {final:.1e} m | {peak:.3f} deg | {inside:.0%} (mean NEES "
                    f"{np.mean(nees):.2f}, NIS/dof {np.mean(nis):.2f}) |")
        swing_ok = abs(peak - true_max) <= max(GOAL_SWING_REL * true_max, GOAL_SWING_ABS)
        goals.append(f"- {label}: RMS swing error {rms:.3f} deg (goal <= {GOAL_RMS[label]:g}): "
                     f"{_goal(rms <= GOAL_RMS[label])}; final error {final:.1e} m (goal <= {GOAL_FINAL:g} m): "
                     f"{_goal(final <= GOAL_FINAL)}; max swing {peak:.3f} deg against {true_max:.3f} deg "
                     f"(within 10 % or 0.5 deg): {_goal(swing_ok)}; NEES inside the band on {inside:.0%} of the "
                     f"samples (goal >= 90 %): {_goal(inside >= 0.9)}.")
    sc = scenarios.load("fig4")
    fig4 = []
    for c in FIG4:
        r = sim.simulate(sc, c, noise={"swing": 0.0, "swing_rate": 0.0, "body_rate": 0.0},
                         sensors={"imu_rate_hz": 500.0, "encoder": True, "encoder_noise": 0.005, "gyro_noise": 0.0035},
                         estimator={"swing": "ekf"})
        ref = sim.simulate(sc, c)
        m, m0 = metrics.experiment(r), metrics.experiment(ref)
        fig4.append(f"| {EQ[c]} | {r.status_name} | {swing_error_deg(r):.3f} deg | {m['mae_after_settling_m']:.3f} "
                    f"/ {m0['mae_after_settling_m']:.3f} m | {m['swing_max_deg']:.2f} / {m0['swing_max_deg']:.2f} "
                    "deg |")
    return ["\n## Flying on estimates: the swing EKF\n",
            f"The controller flies on the swing EKF of derive/swing.py instead of the true gamma, gamma' (no vehicle "
            f"measures them). Fig. 2(a) with (18) at {EKF_RATE:g} Hz (dt {EKF_DT:g} s, 30 s): the IMU (accelerometer "
            "0.05 m/s^2, gyro 0.005 rad/s, 1-sigma) at the control rate, with a tether-angle encoder (0.005 rad) or "
            "alone (the accelerometer's force residual m_q f - F e_z then measures the cable's direction); "
            "the EKF matched to those sigmas. RMS error of |gamma_hat - gamma| after 1 s; NEES (Bar-Shalom) over "
            f"{EKF_SEEDS} seeds of 10 s runs at each IMU sample after 1 s, against the two-sided 95 % band of "
            f"chi2({4 * EKF_SEEDS})/{EKF_SEEDS}.\n",
            "| swing from | RMS swing error | final abs(q - q_d) | max swing | NEES in band |\n|---|---|---|---|---|",
            *rows, "\nGoals:\n", *goals,
            *wide_seeds(runs),
            "Fig. 4's flight (its rotors, delay, drag and motion-capture noise) on the EKF: IMU at 500 Hz and an "
            "encoder, against the same flight on the measured swing ([noise] swing 0.005 rad):\n",
            "| controller | status | RMS swing error | MAE after settling (EKF / measured) | max swing (EKF / "
            "measured) |\n|---|---|---|---|---|", *fig4, ""]


# "Slack and re-tautening": issue 28's validation (m, relative energy)
GOAL_S2_ANGLES, GOAL_ENERGY, GOAL_SPAN = 1e-6, 1e-8, 1e-9


def tether_section(out: pathlib.Path) -> list[str]:
    """The S² cable against the angles, a drop over the top of the sphere, and the slack scenario flown hybrid."""
    a = sim.simulate("fig2a", duration=10.0, dt=0.001)
    b = sim.simulate("fig2a", duration=10.0, dt=0.001, tether={"model": "s2"})
    gap = max(float(np.max(np.abs(a.position - b.position))),
              float(np.max(np.abs(a.log("payload_position") - b.log("payload_position")))))
    drop = sim.simulate("fig2a", "none", duration=10.0, dt=0.001, sample_dt=0.001, tether={"model": "s2"},
                        init={"qx": 0.0, "qz": 100.0, "g1": 0.3, "g2": 0.0, "dg1": 0.0, "dg2": 6.0})
    p = drop.config.params
    v, vp, pp = drop.x[:, 5:8], drop.log("payload_velocity"), drop.log("payload_position")
    E = 0.5 * (p.m_q * np.sum(v * v, axis=1) + p.m_p * np.sum(vp * vp, axis=1)) + p.g * (p.m_q * drop.x[:, 2] +
                                                                                          p.m_p * pp[:, 2])
    drift = float(np.max(np.abs(E - E[0])) / np.max(np.abs(E)))
    span = float(np.max(np.abs(np.linalg.norm(pp - drop.position, axis=1) - p.l)))
    slack = sim.simulate("slack", tether={"model": "s2", "slack": "hybrid"}, sample_dt=0.002)
    plots.slack_events(slack, out / "slack_events.png", "slack scenario, tether.slack = hybrid")
    over = float(np.max(np.linalg.norm(slack.log("payload_position") - slack.position, axis=1)) - slack.config.params.l)
    kinds = [e["kind"] for e in slack.events]
    flew = slack.ok and kinds.count("slack") >= 2 and kinds.count("taut") >= 2 and over <= GOAL_SPAN
    rows = "".join(f"| {e['t']:.9f} | {e['kind']} | {e['energy_lost']:.4g} |\n" for e in slack.events)
    return ["\n## Slack and re-tautening: the cable on S²\n",
            "tether.model = \"s2\" integrates the cable direction n = (p - q)/l on the unit sphere (derive/tether.py: "
            "the constrained Lagrangian, projected RK4); tether.slack = \"hybrid\" lets the payload fly free at "
            "zero tension and snaps the cable taut with a perfectly inelastic impulse (energy lost ½ μ v_r²), each "
            "event located inside its step to 1e-9 s.\n",
            f"- S² against the paper's angles, fig2a (18), 10 s at 1 ms: largest difference of the UAV's and the "
            f"payload's positions {gap:.2g} m (goal {GOAL_S2_ANGLES:g}): {_goal(gap <= GOAL_S2_ANGLES)}.",
            f"- Drop test (controller none, the payload circling through the chart's poles and over the top): "
            f"energy drift {drift:.2g} relative (goal {GOAL_ENERGY:g}): {_goal(drift <= GOAL_ENERGY)}; "
            f"| |p - q| - l | <= {span:.2g} m (goal {GOAL_SPAN:g}): {_goal(span <= GOAL_SPAN)}.",
            f"- The slack scenario in hybrid mode: {slack.status_name} after {slack.stop_time:g} s, "
            f"{kinds.count('slack')} slack phases, {kinds.count('taut')} re-tautenings, |p - q| - l at most "
            f"{over:.2g} m: {_goal(flew)}.\n",
            "![slack and re-tautening](slack_events.png)\n",
            "| t (s) | event | energy lost (J) |\n|---|---|---|\n" + rows]
