"""usps.gym: the Gymnasium environments. Observation and reward against a NumPy reading of docs/gym.md, the
residual mode at a = 0 against the simulator's own run, the wrench mode against the paper controller's command,
seeding, randomisation, autoreset, threads, and the errors."""

import math
import os

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import usps  # noqa: E402
import usps.gym  # noqa: E402,F401
from usps import spec  # noqa: E402
from usps.core import bindings  # noqa: E402
from usps.gym import runs  # noqa: E402
from usps.validate import UspsError  # noqa: E402

HOVER, TRACK = "usps/PayloadHover-v0", "usps/PayloadTrack-v0"


def reference_reward(x, qd, length, action, a_hover, payload, w=runs.REWARD_WEIGHTS):
    """docs/gym.md's reward, read independently: alive - tracking |p - p_d| - swing |gamma|^2 - effort |a - a_h|^2."""
    q = np.asarray(x[:3], float)
    if payload:
        g1, g2 = x[3], x[4]
        p = q + length * np.array([math.sin(g1) * math.cos(g2), math.sin(g2), -math.cos(g1) * math.cos(g2)])
        error, swing = p - (np.asarray(qd) - [0.0, 0.0, length]), g1 * g1 + g2 * g2
    else:
        error, swing = q - qd, 0.0
    a = np.clip(action, -1.0, 1.0)
    return (w["alive"] - w["tracking"] * np.linalg.norm(error) - w["swing"] * swing
            - w["effort"] * float(np.sum((a - a_hover) ** 2)))


def test_both_ids_pass_the_env_checker():
    from gymnasium.utils.env_checker import check_env

    for env_id in (HOVER, TRACK):
        env = gymnasium.make(env_id)
        check_env(env.unwrapped, skip_render_check=True)
        assert env.observation_space.shape == (spec.N_PAYLOAD_STATE + 6,)


def test_observation_and_reward_against_the_docs():
    """Along a Track episode with random actions: the observation is the log's measured state and target errors,
    the reward the documented sum (from the C state the run holds, read through usps_sim_advance)."""
    env = gymnasium.make(TRACK, action_mode="residual").unwrapped
    r = env._runs
    lib = r.lib
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for k in range(200):
        a = rng.uniform(-0.3, 0.3, 4)
        obs, reward, terminated, truncated, info = env.step(a)
        assert not terminated
        status, x, aux, t = lib.sim_advance((r.states + 0, None, r.n_x), 0)
        assert t == pytest.approx((k + 1) / r.rate)
        qd, _ = lib.reference_at(r.reference, t)
        cols = spec.log_slices()
        seen = aux[cols["measured"]][:spec.N_PAYLOAD_STATE]
        np.testing.assert_array_equal(aux[cols["qd"]], qd[0])
        want = np.concatenate([seen, seen[0:3] - qd[0], seen[5:8] - qd[1]]).astype(np.float32)
        np.testing.assert_allclose(obs, want, rtol=0, atol=1e-6)
        assert reward == pytest.approx(reference_reward(x, qd[0], r.scenario.config().params.l, a, r.a_hover, True),
                                       rel=1e-12, abs=1e-12)


def test_residual_zero_is_the_simulators_own_run():
    """a = 0 in residual mode flies the scenario's controller: every state bit for bit the simulator's run at the
    same tick and reference."""
    env = gymnasium.make(HOVER, action_mode="residual", duration=2.0).unwrapped
    r = env._runs
    env.reset(seed=0)
    cfg = r.configure(r.scenario, 0)
    x0 = r.scenario.initial_state(cfg)
    n = int(round(2.0 / r.dt))
    status, _, x_log, _ = r.lib.run(cfg, x0, r.dt, n, r.ticks)
    assert status == 0
    for k in range(1, x_log.shape[0]):
        env.step(np.zeros(4))
        _, x, _, _ = r.lib.sim_advance((r.states + 0, None, len(x0)), 0)
        np.testing.assert_array_equal(x, x_log[k])


def test_wrench_mode_flies_the_controllers_command():
    """The paper controller's (F, tau) each tick, normalised into wrench actions: the run follows the residual-0
    run to rounding (the action's scaling is the only difference)."""
    paper = gymnasium.make(HOVER, action_mode="residual", duration=3.0).unwrapped
    wrench = gymnasium.make(HOVER, action_mode="wrench", duration=3.0).unwrapped
    ctl = usps.Controller("fig2a")
    paper.reset(seed=0)
    obs, _ = wrench.reset(seed=0)
    r = wrench._runs
    worst = 0.0
    for _ in range(300):
        _, x, _, t = r.lib.sim_advance((r.states + 0, None, r.n_x), 0)
        F, tau = ctl.step(t, x[:spec.N_PAYLOAD_STATE])
        action = (np.concatenate([[F], tau]) - r.offset) / r.scale
        obs, *_ = wrench.step(action)
        want, *_ = paper.step(np.zeros(4))
        worst = max(worst, float(np.max(np.abs(obs - want))))
    assert worst <= 1e-5, worst  # float32 observations of double states that agree to rounding


def test_rotors_mode_hovers_through_the_actuators():
    env = gymnasium.make(HOVER, scenario="fig4", action_mode="rotors", duration=0.5).unwrapped
    r = env._runs
    env.reset(seed=0)
    hover = np.full(4, r.a_hover[0])
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(hover)
    assert not terminated
    _, _, aux, _ = r.lib.sim_advance((r.states + 0, None, r.n_x), 0)
    thrust = aux[spec.log_slices()["rotor"]]
    m = r.scenario.config().params
    # the rotors lag (fig4's motor_time_constant) toward the commanded hover thrust each
    assert np.all(np.abs(thrust - (m.m_q + m.m_p) * m.g / 4) < 0.05 * (m.m_q + m.m_p) * m.g / 4)
    with pytest.raises(UspsError, match="action_mode"):
        gymnasium.make(HOVER, action_mode="rotors")  # fig2a has no [actuators]


def test_termination_on_the_c_status_and_truncation_at_the_duration():
    env = gymnasium.make(HOVER, duration=0.05).unwrapped
    env.reset(seed=0)
    ends = [env.step(np.zeros(4))[2:4] for _ in range(5)]
    assert ends[-1] == (False, True) and all(e == (False, False) for e in ends[:-1])
    env = gymnasium.make(HOVER).unwrapped
    env.reset(seed=0)
    for _ in range(500):  # full pitch torque: the pitch reaches the Euler-angle guard (USPS_E_PITCH)
        obs, reward, terminated, truncated, info = env.step(np.array([0.0, 0.0, 1.0, 0.0]))
        if terminated:
            break
    assert terminated and info["status"] == "USPS_E_PITCH"
    with pytest.raises(UspsError, match="reset"):
        env.step(np.zeros(4))


def test_seeding_is_reproducible_and_vary_draws_the_parameters():
    def episode(seed):
        env = gymnasium.make(HOVER, scenario="fig4", vary={"params.m_p": "uniform:0.1:0.3"}).unwrapped
        out = [env.reset(seed=seed)[0]]
        m_p = env._runs._owners[0].params.m_p
        rng = np.random.default_rng(seed)
        for _ in range(50):
            out.append(env.step(rng.uniform(-0.2, 0.2, 4))[0])
        return np.array(out), m_p

    a, m_a = episode(7)
    b, m_b = episode(7)
    c, m_c = episode(8)
    assert np.array_equal(a, b) and m_a == m_b
    assert 0.1 <= m_a <= 0.3 and 0.1 <= m_c <= 0.3 and m_a != m_c
    assert not np.array_equal(a, c)  # fig4's noise stream is drawn too


def test_vector_env_is_the_single_envs_and_threads_do_not_matter():
    """Without randomness (fig2a: no noise, nothing varied) env j of the batch is the single env under the same
    actions, bit for bit, on one thread or two; NEXT_STEP autoreset declared and done."""
    n, steps = 6, 40
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.2, 0.2, (steps, n, 4))
    results = []
    for threads in (1, 2):
        envs = gymnasium.make_vec(HOVER, num_envs=n, vectorization_mode="vector_entry_point", threads=threads,
                                  action_mode="residual", duration=0.2)
        assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
        obs, _ = envs.reset(seed=0)
        rows = [obs]
        flags = []
        for k in range(steps):
            obs, reward, terminated, truncated, info = envs.step(actions[k])
            rows.append(obs)
            flags.append((reward.copy(), truncated.copy()))
        results.append((np.array(rows), flags))
        envs.close()
    assert np.array_equal(results[0][0], results[1][0])
    single = gymnasium.make(HOVER, action_mode="residual", duration=0.2).unwrapped
    obs, _ = single.reset(seed=0)
    batch, flags = results[0]
    np.testing.assert_array_equal(batch[0, 3], obs)
    for k in range(steps):
        if k and flags[k - 1][1][3]:  # the step after truncation resets: reward 0, the first observation
            assert flags[k][0][3] == 0.0
            obs, _ = single.reset(seed=0)
        else:
            obs, *_ = single.step(actions[k, 3])
        np.testing.assert_array_equal(batch[k + 1, 3], obs)
    assert any(f[1][3] for f in flags)  # truncation happened (20 ticks of 0.2 s)


def test_bad_options_and_actions_are_clear_errors():
    with pytest.raises(UspsError, match="scenaro"):
        gymnasium.make(HOVER, scenaro="fig4")
    with pytest.raises(UspsError, match="action_mode"):
        gymnasium.make(HOVER, action_mode="torques")
    with pytest.raises(UspsError, match="frame_rate_hz"):
        gymnasium.make(HOVER, scenario="fig4", frame_rate_hz=50.0)
    with pytest.raises(UspsError, match="reward_weights.swing"):
        gymnasium.make(HOVER, reward_weights={"swing": -1.0})
    with pytest.raises(UspsError, match="vary"):
        gymnasium.make(HOVER, vary={"params.m_p": "grid:0.1:0.3:3"})
    env = gymnasium.make(HOVER).unwrapped
    env.reset(seed=0)
    for bad in ([0.0, 0.0, 0.0], np.zeros((2, 4)), "abcd", list("abcd"), np.full(4, 1j), [None] * 4,
                [0.0, float("nan"), 0.0, 0.0], [np.inf, 0, 0, 0]):
        with pytest.raises(UspsError, match="action"):
            env.step(bad)
    other = gymnasium.make(HOVER).unwrapped
    other.reset(seed=0)
    env.reset(seed=0)  # beyond [-1, 1] an action is clipped: 5 is 1
    assert np.array_equal(env.step(np.full(4, 5.0))[0], other.step(np.ones(4))[0])
    envs = gymnasium.make_vec(HOVER, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(UspsError, match="step"):
        envs.step(np.zeros((2, 4)))
    envs.reset(seed=0)
    for bad in (np.zeros((3, 4)), np.full((2, 4), "a"), np.where(np.eye(2, 4) > 0, np.nan, 0.0)):
        with pytest.raises(UspsError, match="action"):
            envs.step(bad)
    obs, *_ = envs.step(np.zeros((2, 4)))  # a refused action changed nothing: the next step is the first
    first = gymnasium.make_vec(HOVER, num_envs=2, vectorization_mode="vector_entry_point")
    first.reset(seed=0)
    assert np.array_equal(obs, first.step(np.zeros((2, 4)))[0])
    with pytest.raises(UspsError, match="threads"):
        gymnasium.make_vec(HOVER, num_envs=2, vectorization_mode="vector_entry_point", threads=65)


def test_the_vector_envs_threads_take_chunks_and_stop_at_close():
    """Runs in chunks over 3 threads (70 runs: a short last chunk) are the one-thread runs bit for bit; the C threads
    exist from the first step to close() (Linux: /proc/self/task)."""
    n, steps = 70, 12
    actions = np.random.default_rng(2).uniform(-0.5, 0.5, (steps, n, 4))
    tasks = lambda: len(os.listdir("/proc/self/task"))  # noqa: E731
    out = {}
    for threads in (1, 3):
        envs = gymnasium.make_vec(HOVER, num_envs=n, vectorization_mode="vector_entry_point", threads=threads,
                                  duration=0.05)
        envs.reset(seed=4)
        before = tasks()
        rows = [envs.step(a)[:4] for a in actions]
        assert tasks() == before + threads - 1
        envs.close()
        assert tasks() == before
        out[threads] = rows
    for one, three in zip(out[1], out[3]):
        for a, b in zip(one, three):
            assert np.array_equal(a, b)
    assert any(r[3].any() for r in out[1])  # episodes ended and were reset within the steps


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork is POSIX")
def test_a_forked_child_steps_on_threads_of_its_own():
    """The parent's C threads are not in a forked child: its vector env starts its own and steps as the parent."""
    envs = gymnasium.make_vec(HOVER, num_envs=64, vectorization_mode="vector_entry_point", threads=2)
    envs.reset(seed=5)
    envs.step(np.zeros((64, 4)))  # the parent's threads exist
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: its step's observation, through the pipe
        try:
            os.write(write, envs.step(np.full((64, 4), 0.1))[0].tobytes())
        finally:
            os._exit(0)
    os.close(write)
    with os.fdopen(read, "rb") as f:
        child = np.frombuffer(f.read(), np.float32).reshape(64, -1)
    os.waitpid(pid, 0)
    assert np.array_equal(child, envs.step(np.full((64, 4), 0.1))[0])
    envs.close()


def test_c_refuses_a_command_outside_a_tick_and_non_finite():
    """usps_sim_command: only at a tick, finite, rotors within range, without changing the run when refused."""
    lib = bindings.lib()
    env = gymnasium.make(HOVER, scenario="fig4", action_mode="rotors").unwrapped
    env.reset(seed=0)
    r = env._runs
    state = r.states + 0
    u = lib.ffi.new("usps_real[4]", [1.0, 1.0, 1.0, 1.0])
    assert lib.lib.usps_sim_command(state, lib.lib.USPS_COMMAND_ROTORS, u) == 0
    before = bytes(lib.ffi.buffer(state))
    assert lib.lib.usps_sim_command(state, 7, u) == spec.STATUS_CODE["USPS_E_CONFIG"]
    u[0] = float("nan")
    assert lib.lib.usps_sim_command(state, lib.lib.USPS_COMMAND_ROTORS, u) == spec.STATUS_CODE["USPS_E_NONFINITE"]
    u[0] = 1e3  # beyond rotor_thrust_max
    assert lib.lib.usps_sim_command(state, lib.lib.USPS_COMMAND_ROTORS, u) == spec.STATUS_CODE["USPS_E_CONFIG"]
    assert bytes(lib.ffi.buffer(state)) == before  # the refusals left every byte of the run as it was
    lib.lib.usps_sim_advance(state, 1, lib.ffi.NULL, lib.ffi.NULL, lib.ffi.NULL)  # between ticks now
    u[0] = 1.0
    assert lib.lib.usps_sim_command(state, lib.lib.USPS_COMMAND_ROTORS, u) == spec.STATUS_CODE["USPS_E_CONFIG"]


def _random_walk(frames, seed=1):
    """A policy that wanders: thrust around hover, small torques, a new action every frame (it reaches the swing
    guard of fig2a in about 4 s)."""
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0.0, 0.02, (frames, 4)), axis=0) * [1.0, 0.05, 0.05, 0.05]
    return np.clip(walk, -1.0, 1.0)


def test_an_env_step_is_its_command_then_its_steps():
    """usps_env_step is usps_sim_command then usps_sim_advance over the frame, bit for bit, although it leaves the
    first stage of each frame's last tick to the next action (it never acts): a copy of the run flown through the
    stepped API gives the same state and log row at every frame, with one RK4 step per frame and with two."""
    for dt in (0.01, 0.005):
        env = gymnasium.make(HOVER, dt=dt, duration=2.0).unwrapped
        env.reset(seed=0)
        r = env._runs
        lib = r.lib
        twin = lib.ffi.new("usps_sim_state*")
        lib.ffi.memmove(twin, r.states, lib.ffi.sizeof("usps_sim_state"))
        u = lib.ffi.new("usps_real[4]")
        for a in _random_walk(150):
            obs, _, terminated, truncated, _ = env.step(a)
            assert not (terminated or truncated)
            for i in range(4):
                u[i] = float(np.clip(a[i], -1, 1) * r.scale[i] + r.offset[i])
            assert lib.lib.usps_sim_command(twin, lib.lib.USPS_COMMAND_WRENCH, u) == 0
            status, x_twin, aux_twin, t_twin = lib.sim_advance((twin, None, r.n_x), r.ticks)
            assert status == 0
            np.testing.assert_array_equal(obs[:spec.N_PAYLOAD_STATE], x_twin[:spec.N_PAYLOAD_STATE].astype(np.float32))
            status, x, aux, t = lib.sim_advance((r.states + 0, None, r.n_x), 0)  # settles the pending stage
            assert status == 0 and t == t_twin
            np.testing.assert_array_equal(x, x_twin)
            np.testing.assert_array_equal(aux, aux_twin)


def test_one_rk4_step_per_frame_is_a_fine_integration():
    """dt = the frame (one RK4 step over each held command) against 1 ms steps under a wandering policy up to the
    swing guard: the same termination at the same frame, observations within 1e-6."""
    actions = _random_walk(999)

    def episode(dt):
        env = gymnasium.make(HOVER, dt=dt, duration=10.0)
        rows = [env.reset(seed=0)[0]]
        for a in actions:
            obs, _, terminated, truncated, info = env.step(a)
            rows.append(obs)
            if terminated or truncated:
                return np.array(rows), info["status"]
        return np.array(rows), "none"

    coarse, end_coarse = episode(0.01)
    fine, end_fine = episode(0.001)
    assert end_coarse == end_fine == "USPS_E_SWING" and coarse.shape == fine.shape
    assert len(coarse) > 300  # seconds of flight, through the swing's growth
    np.testing.assert_allclose(coarse, fine, rtol=0, atol=1e-6)


def test_an_action_without_tension_ends_its_step():
    """Zero thrust (free fall: the cable's tension is 0) terminates with USPS_E_SLACK at the tick it is given, before
    the frame is flown, whatever the integration step; the tick's own (hover) command never stood in for it."""
    for dt in (0.01, 0.005):
        env = gymnasium.make(HOVER, dt=dt)
        first, _ = env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(np.array([-1.0, 0.0, 0.0, 0.0]))
        assert terminated and not truncated and info["status"] == "USPS_E_SLACK"
        np.testing.assert_array_equal(obs, first)


def test_the_integration_step_must_divide_the_frame():
    for bad in (0.003, 0.02, -0.01, 0.0, float("nan"), "0.01", True):
        with pytest.raises(UspsError, match="dt"):
            gymnasium.make(HOVER, dt=bad)
