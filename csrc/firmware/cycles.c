/*
 * Cost of one controller step on Cortex-M4F, for `make firmware` (QEMU mps2-an386, -icount shift=0).
 *
 * Under -icount shift=0 QEMU runs one instruction per ns of virtual time and the SysTick counter (25 MHz)
 * ticks every 40 instructions, so instructions = 40 x ticks: deterministic, and independent of the host.
 * Each entry point is called REPS times at a mid-flight state; one line per measure:
 *   cost <what> <equation> <saturation> <instructions per call>
 * and a calibration line: 100 000 nops (plus their loop) should read about 100 000.
 */
#include <stdint.h>
#include <stdio.h>

#include "usps_actuators.h"
#include "usps_estimators.h"
#include "usps_paper_config.h"
#include "usps_sim.h"

#define SYST_CSR (*(volatile uint32_t*)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t*)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t*)0xE000E018u)
#define REPS 64
#define INSTRUCTIONS_PER_TICK 40u

static void systick_start(void) {
  SYST_RVR = 0x00FFFFFFu;
  SYST_CVR = 0u;
  SYST_CSR = 0x5u; /* enable, processor clock, no interrupt */
}

/* the counter counts down from 2^24 - 1 and wraps */
static uint32_t elapsed(uint32_t from, uint32_t to) { return (from - to) & 0x00FFFFFFu; }

volatile usps_real sink;

static void report(const char* what, int equation, int saturation, uint32_t ticks) {
  printf("cost %s %d %d %lu\n", what, equation, saturation,
         (unsigned long)((ticks * INSTRUCTIONS_PER_TICK + REPS / 2) / REPS));
}

/* A mid-flight state: every angle and rate non-zero, so that libm's trigonometry does its full work
 * (at Theta = 0 sinf and cosf return at once and a count would flatter the step). */
static void state_of(int controller, usps_real* x) {
  static const usps_real payload[USPS_N_PAYLOAD_STATE] = {
      USPS_R(-0.3), USPS_R(0.2), USPS_R(1.7), USPS_R(0.05), USPS_R(-0.04), USPS_R(0.3), USPS_R(0.2), USPS_R(0.2),
      USPS_R(0.1), USPS_R(-0.1), USPS_R(0.05), USPS_R(-0.08), USPS_R(0.02), USPS_R(0.1), USPS_R(-0.05),
      USPS_R(0.02)};
  static const usps_real uav[USPS_N_UAV_STATE] = {
      USPS_R(0.1), USPS_R(0.1), USPS_R(1.1), USPS_R(0.2), USPS_R(0.1), USPS_R(0.1), USPS_R(0.04), USPS_R(0.15),
      USPS_R(0.02), USPS_R(0.1), USPS_R(-0.05), USPS_R(0.02)};
  int i;
  for (i = 0; i < USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR; ++i) x[i] = USPS_R(0.0);
  if (usps_controller_has_payload(controller)) {
    for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) x[i] = payload[i];
  } else {
    for (i = 0; i < USPS_N_UAV_STATE; ++i) x[i] = uav[i];
  }
}

/* The same state at large angles, the step's worst case: swing and roll/pitch 0.9 rad, heading 2 rad (and the
 * heading command 2.1 rad), where every sine and cosine takes the full reduction by pi/2 instead of the
 * small-angle polynomials (usps_real.h). */
static void large_angles(int controller, usps_real* x, usps_reference* r) {
  int payload = usps_controller_has_payload(controller);
  if (payload) {
    x[USPS_P_G1] = USPS_R(0.9);
    x[USPS_P_G2] = USPS_R(-0.9);
  }
  x[payload ? USPS_P_PHI : USPS_U_PHI] = USPS_R(0.9);
  x[payload ? USPS_P_THETA : USPS_U_THETA] = USPS_R(-0.9);
  x[payload ? USPS_P_PSI : USPS_U_PSI] = USPS_R(2.0);
  r->psi_c = USPS_R(2.1);
}

static void measure(int controller, int saturation) {
  usps_sim_config c;
  usps_reference r;
  usps_control out;
  usps_command cmd;
  usps_torque tq;
  usps_observer obs;
  usps_prepared prepared;
  usps_command_filter cf;
  usps_real x[USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR], chibar[USPS_N_CHIBAR] = {USPS_R(0.0)};
  const usps_real h = USPS_R(0.005), L = USPS_R(5.0), w = USPS_R(40.0), F = USPS_R(13.0);
  int payload = usps_controller_has_payload(controller), k, s = 0;
  int v = payload ? USPS_P_VQX : USPS_U_VQX, th = payload ? USPS_P_PHI : USPS_U_PHI;
  int om = payload ? USPS_P_WX : USPS_U_WX;
  uint32_t t0;
  usps_paper_config(&c, controller);
  c.gains.saturation = saturation;
  if (!payload) {
    c.traj.amplitude[0] = c.traj.amplitude[1] = USPS_R(0.5);
    c.traj.omega[0] = c.traj.omega[1] = c.traj.omega[2] = USPS_R(0.157079633);
  }
  state_of(controller, x);
  usps_trajectory_eval(&c.traj, USPS_R(0.0), &r);
/* REPS calls of one statement, reported as instructions per call */
#define MEASURE(what, call)                                         \
  do {                                                              \
    t0 = SYST_CVR;                                                  \
    for (k = 0; k < REPS; ++k) s |= (call);                         \
    report(what, controller, saturation, elapsed(t0, SYST_CVR));    \
  } while (0)
  MEASURE("step", payload ? usps_control_payload(&c.params, &c.gains, &r, x, c.d, &out)
                          : usps_control_uav(&c.params, &c.gains, &r, x, chibar, c.d, &out));
  {
    usps_real xl[USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR];
    usps_reference rl = r;
    for (k = 0; k < USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR; ++k) xl[k] = x[k];
    large_angles(controller, xl, &rl);
    MEASURE("step_large_angles", payload ? usps_control_payload(&c.params, &c.gains, &rl, xl, c.d, &out)
                                         : usps_control_uav(&c.params, &c.gains, &rl, xl, chibar, c.d, &out));
  }
  /* the same step for parameters and gains checked once, at configuration time */
  MEASURE("step_prechecked", payload ? usps_control_payload_prechecked(&c.params, &c.gains, &r, x, c.d, &out)
                                     : usps_control_uav_prechecked(&c.params, &c.gains, &r, x, chibar, c.d, &out));
  /* the same step with [limits] (a floor and a cone that act in this state: the projection's every branch) */
  {
    usps_gains limited = c.gains;
    limited.limits = 1;
    limited.thrust_min = USPS_R(20.0);
    limited.tilt_max = USPS_R(0.05);
    MEASURE("step_limited", payload ? usps_control_payload(&c.params, &limited, &r, x, c.d, &out)
                                    : usps_control_uav(&c.params, &limited, &r, x, chibar, c.d, &out));
  }
  /* the init-once form: checked and packed once by usps_prepare */
  s |= usps_prepare(&prepared, &c.params, &c.gains);
  MEASURE("step_prepared", payload ? usps_prepared_payload(&prepared, &r, x, c.d, &out)
                                   : usps_prepared_uav(&prepared, &r, x, chibar, c.d, &out));
  MEASURE("position_loop", payload ? usps_command_payload(&c.params, &c.gains, &r, x, c.d, &cmd)
                                   : usps_command_uav(&c.params, &c.gains, &r, x, chibar, c.d, &cmd));
  MEASURE("attitude_loop", usps_attitude(&c.params, &c.gains, x + th, x + om, &cmd, &tq));
  /* the estimators of a controller that survives model error, primed, then one tick each */
  usps_observer_reset(&obs);
  s |= usps_observer_predict(&obs, &c.params, payload, x, F);
  MEASURE("observer", usps_observer_update(&obs, x + v, h, L) | usps_observer_predict(&obs, &c.params, payload, x, F));
  usps_command_filter_reset(&cf);
  s |= usps_command_filter_step(&cf, &cmd, h, w);
  MEASURE("command_filter", usps_command_filter_step(&cf, &cmd, h, w));
  /* whole ticks: the step with the observer; position loop, filter, attitude loop */
  MEASURE("step_with_observer", usps_observer_update(&obs, x + v, h, L) |
                                    (payload ? usps_control_payload(&c.params, &c.gains, &r, x, obs.dhat, &out)
                                             : usps_control_uav(&c.params, &c.gains, &r, x, chibar, obs.dhat, &out)) |
                                    usps_observer_predict(&obs, &c.params, payload, x, F));
  MEASURE("position_loop_no_derivatives", payload ? usps_position_payload(&c.params, &c.gains, &r, x, c.d, &cmd)
                                                  : usps_position_uav(&c.params, &c.gains, &r, x, chibar, c.d, &cmd));
  MEASURE("step_with_filter", (payload ? usps_position_payload(&c.params, &c.gains, &r, x, c.d, &cmd)
                                       : usps_position_uav(&c.params, &c.gains, &r, x, chibar, c.d, &cmd)) |
                                  usps_command_filter_step(&cf, &cmd, h, w) |
                                  usps_attitude(&c.params, &c.gains, x + th, x + om, &cmd, &tq));
  if (payload) { /* the swing EKF (derive/swing.py), one IMU sample each, then whole flight ticks */
    static const usps_real x0[4] = {USPS_R(0.05), USPS_R(-0.04), USPS_R(0.1), USPS_R(-0.1)};
    const usps_real a[3] = {USPS_R(0.3), USPS_R(-0.2), USPS_R(0.4)}, adot[3] = {USPS_R(0.5), USPS_R(0.2), USPS_R(0.0)};
    const usps_real fs[3] = {USPS_R(0.9), USPS_R(-0.6), USPS_R(9.9)}, enc[2] = {USPS_R(0.051), USPS_R(-0.041)};
    const usps_real sa = USPS_R(0.05), se = USPS_R(0.005), sl = USPS_R(0.05), gate = USPS_R(16.0);
    const usps_real tmin = USPS_R(0.49), T = USPS_R(1.97), hi = USPS_R(0.005);
    /* the fixed samples here would soon fail the chi-square gate: an IMU-only sample is timed with its update
     * accepted (the next propagation then flies on it), as in flight */
    const usps_real open = USPS_R(1e30);
    usps_quad quad = {USPS_R(0.2), USPS_R(0.016), USPS_R(4.0)};
    usps_rotors rotors;
    usps_swing_ekf ekf;
    s |= usps_swing_ekf_reset(&ekf, x0, USPS_R(0.01), USPS_R(0.01));
    MEASURE("swing_predict", usps_swing_ekf_predict(&ekf, &c.params, a, adot, hi, sa));
    MEASURE("swing_update_encoder", usps_swing_ekf_encoder(&ekf, enc, se, gate));
    MEASURE("swing_update_tension", usps_swing_ekf_tension(&ekf, &c.params, T, x + th, F, sl, gate));
    /* the accelerometer's update leaves the filter waiting for the propagation it drives: each repetition clears
     * that flag (a store), and the correlated propagation is timed from the state it left */
    MEASURE("swing_update_accel", (ekf.correlated = 0,
                                   usps_swing_ekf_accel(&ekf, &c.params, fs, x + th, F, sa, open, tmin)));
    MEASURE("swing_predict_correlated", (ekf.correlated = 1, usps_swing_ekf_predict(&ekf, &c.params, a, adot, hi, sa)));
    /* one IMU sample of the estimator as the issue's [sensors] configure it (IMU and encoder): the propagation and
     * the encoder's update; then on the IMU alone: the accelerometer's update and the propagation it drives */
    MEASURE("swing_estimator", usps_swing_ekf_predict(&ekf, &c.params, a, adot, hi, sa) |
                                   usps_swing_ekf_encoder(&ekf, enc, se, gate));
    MEASURE("swing_estimator_imu_only", usps_swing_ekf_accel(&ekf, &c.params, fs, x + th, F, sa, open, tmin) |
                                            usps_swing_ekf_predict(&ekf, &c.params, a, adot, hi, sa));
    /* a flight controller's tick: swing EKF, observer, the step, the allocation */
    MEASURE("flight_tick", usps_swing_ekf_predict(&ekf, &c.params, a, adot, hi, sa) |
                               usps_swing_ekf_encoder(&ekf, enc, se, gate) | usps_observer_update(&obs, x + v, h, L) |
                               usps_control_payload(&c.params, &c.gains, &r, x, obs.dhat, &out) |
                               usps_allocate(&quad, out.F, out.tau, &rotors) |
                               usps_observer_predict(&obs, &c.params, payload, x, F));
    MEASURE("flight_tick_imu_only", usps_swing_ekf_accel(&ekf, &c.params, fs, x + th, F, sa, open, tmin) |
                                        usps_swing_ekf_predict(&ekf, &c.params, a, adot, hi, sa) |
                                        usps_observer_update(&obs, x + v, h, L) |
                                        usps_control_payload(&c.params, &c.gains, &r, x, obs.dhat, &out) |
                                        usps_allocate(&quad, out.F, out.tau, &rotors) |
                                        usps_observer_predict(&obs, &c.params, payload, x, F));
    sink += ekf.x[0] + rotors.thrust[0];
  }
#undef MEASURE
  if (s != USPS_OK) printf("status %d for controller %d\n", s, controller);
  sink = out.tau[0] + tq.tau[0];
}

/* 100 x 1000 nops: checks that one SysTick is 40 instructions on this machine */
static void calibrate(void) {
  uint32_t t0 = SYST_CVR;
  int k;
  for (k = 0; k < 100; ++k) {
#define NOP10 __asm__ volatile("nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop")
#define NOP100 NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10; NOP10
    NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100; NOP100;
  }
  printf("calibration %lu instructions for 100000 nops\n",
         (unsigned long)(elapsed(t0, SYST_CVR) * INSTRUCTIONS_PER_TICK));
}

int main(void) {
  static const int controllers[] = {
#define USPS_LIST_ITEM(c) c,
      USPS_FOR_EACH_CONTROLLER(USPS_LIST_ITEM)};
  usps_quad q = {USPS_R(0.2), USPS_R(0.016), USPS_R(4.0)};
  usps_rotors rot;
  usps_real tau[3] = {USPS_R(0.01), USPS_R(-0.02), USPS_R(0.003)};
  uint32_t t0;
  int i, k;
  systick_start();
  calibrate();
  for (i = 0; i < USPS_N_CONTROLLERS; ++i) {
    measure(controllers[i], USPS_SAT_TANH);
    if (controllers[i] == USPS_CTRL_NESTED_SAT_20) measure(controllers[i], USPS_SAT_ALGEBRAIC);
  }
  t0 = SYST_CVR;
  for (k = 0; k < REPS; ++k) usps_allocate(&q, USPS_R(12.96), tau, &rot);
  report("allocation", 0, 0, elapsed(t0, SYST_CVR));
  sink = rot.thrust[0];
  return 0;
}
