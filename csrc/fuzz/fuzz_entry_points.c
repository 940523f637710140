/*
 * libFuzzer harness for the generated entry points (build with clang -fsanitize=fuzzer,address,undefined).
 *
 * The input bytes become usps_real values (with a few selector bytes): parameters, gains, reference,
 * state, disturbance. Properties checked on every input:
 *   - no crash, no out-of-bounds access, no undefined behaviour (the sanitizers);
 *   - a NaN or Inf anywhere in the inputs never yields USPS_OK;
 *   - USPS_OK always comes with finite outputs.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "usps_dynamics.h"
#include "usps_sim.h"

#define CHECK(cond) \
  do {              \
    if (!(cond)) __builtin_trap(); \
  } while (0)

typedef struct {
  const uint8_t* data;
  size_t size, pos;
} reader;

static uint8_t take_byte(reader* r) { return r->pos < r->size ? r->data[r->pos++] : 0; }

/* Mostly plausible values, sometimes wild ones, sometimes NaN/Inf: the byte picks the regime. */
static usps_real take(reader* r, int* nonfinite) {
  uint8_t mode = take_byte(r);
  double v;
  uint64_t bits = 0;
  size_t i;
  for (i = 0; i < 8; ++i) bits = (bits << 8) | take_byte(r);
  switch (mode & 7) {
    case 0: memcpy(&v, &bits, sizeof v); break;                   /* any double, NaN and Inf included */
    case 1: v = (double)(int64_t)bits * 1e-18; break;              /* moderate, signed */
    default: v = (double)(bits % 2000001) / 1e6 - 1.0; break;      /* [-1, 1] */
  }
  if (!usps_isfinite((usps_real)v)) *nonfinite = 1;
  return (usps_real)v;
}

static void fill(reader* r, usps_real* v, int n, int* nonfinite) {
  int i;
  for (i = 0; i < n; ++i) v[i] = take(r, nonfinite);
}

static int finite_all(const usps_real* v, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!usps_isfinite(v[i])) return 0;
  }
  return 1;
}

#define USPS_LIST_ITEM(c) c,
static const int controllers[] = {USPS_FOR_EACH_CONTROLLER(USPS_LIST_ITEM)};

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size); /* libFuzzer's entry point */

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  reader r = {data, size, 0};
  usps_sim_config cfg;
  usps_waypoints wp;
  int table_nonfinite = 0; /* a NaN in a waypoint table: refused by the run check, or NaN references */
  int sinusoid_nonfinite = 0;
  usps_reference ref;
  usps_control out;
  usps_real x[USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR], xdot[USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR];
  usps_real log[USPS_N_LOG], d[3];
  int nonfinite = 0, sim_nonfinite, status, n_x, with_payload;
  uint8_t sel = take_byte(&r);

  memset(&cfg, 0, sizeof cfg);
  cfg.gains.controller = controllers[sel % USPS_N_CONTROLLERS];
  cfg.gains.saturation = (sel >> 3) & 1;
  cfg.gains.compensate = (sel >> 4) & 1;
  with_payload = usps_controller_has_payload(cfg.gains.controller);
  /* parameters and gains: offset to be mostly valid, but the fuzzer can reach any value */
  cfg.params.m_q = USPS_R(1.0) + take(&r, &nonfinite);
  cfg.params.m_p = USPS_R(0.5) + take(&r, &nonfinite);
  cfg.params.l = USPS_R(1.0) + take(&r, &nonfinite);
  cfg.params.g = USPS_R(9.81) + take(&r, &nonfinite);
  fill(&r, cfg.params.J, 3, &nonfinite);
  cfg.params.J[0] += USPS_R(1.01);
  cfg.params.J[1] += USPS_R(1.01);
  cfg.params.J[2] += USPS_R(1.01);
  fill(&r, cfg.gains.kc1, 3, &nonfinite);
  fill(&r, cfg.gains.kc2, 3, &nonfinite);
  fill(&r, cfg.gains.kc3, 3, &nonfinite);
  fill(&r, cfg.gains.ki, 3, &nonfinite);
  fill(&r, cfg.gains.ktau1, 3, &nonfinite);
  fill(&r, cfg.gains.ktau2, 3, &nonfinite);
  {
    int i;
    for (i = 0; i < 3; ++i) {
      cfg.gains.kc1[i] += USPS_R(2.0);
      cfg.gains.kc2[i] += USPS_R(2.0);
      cfg.gains.kc3[i] += USPS_R(2.0);
      cfg.gains.ki[i] += USPS_R(1.5);
      cfg.gains.ktau1[i] += USPS_R(2.0);
      cfg.gains.ktau2[i] += USPS_R(2.0);
    }
  }
  cfg.gains.alpha = USPS_R(0.5) + USPS_R(0.5) * take(&r, &nonfinite);
  cfg.gains.sat_level = USPS_R(1.5) + take(&r, &nonfinite);
  fill(&r, cfg.traj.center, 3, &sinusoid_nonfinite);
  fill(&r, cfg.traj.amplitude, 3, &sinusoid_nonfinite);
  fill(&r, cfg.traj.omega, 3, &sinusoid_nonfinite);
  if (!(take_byte(&r) & 1)) {
    nonfinite |= sinusoid_nonfinite; /* with a waypoint table the sinusoid's fields are unused */
  } else { /* a waypoint table instead: any segment count, knots and coefficients */
    int i, n;
    memset(&wp, 0, sizeof wp);
    wp.n_segments = (int)(int8_t)take_byte(&r);
    n = wp.n_segments >= 1 && wp.n_segments <= USPS_MAX_SEGMENTS ? wp.n_segments : 1;
    for (i = 0; i <= n; ++i) wp.knots[i] = (i > 0 ? wp.knots[i - 1] : USPS_R(0.0)) + take(&r, &table_nonfinite);
    for (i = 0; i < n; ++i) {
      fill(&r, &wp.coef[i][0][0], 3 * (USPS_WAYPOINT_DEGREE + 1), &table_nonfinite);
      fill(&r, wp.yaw[i], USPS_YAW_DEGREE + 1, &table_nonfinite);
    }
    cfg.traj.waypoints = &wp;
  }
  fill(&r, d, 3, &nonfinite);
  n_x = usps_sim_state_size(cfg.gains.controller);
  CHECK(n_x > 0);
  {
    /* the PID integrator chibar is no input of the payload controller: track it apart */
    int chibar_nonfinite = 0;
    fill(&r, x, n_x - USPS_N_CHIBAR, &nonfinite);
    fill(&r, x + n_x - USPS_N_CHIBAR, USPS_N_CHIBAR, with_payload ? &chibar_nonfinite : &nonfinite);
    sim_nonfinite = nonfinite || chibar_nonfinite || table_nonfinite;
  }

  /* one controller step */
  status = usps_trajectory_eval(&cfg.traj, take(&r, &nonfinite), &ref);
  if (status == USPS_OK) {
    status = with_payload ? usps_control_payload(&cfg.params, &cfg.gains, &ref, x, d, &out)
                          : usps_control_uav(&cfg.params, &cfg.gains, &ref, x, x + USPS_N_UAV_STATE, d, &out);
    if (nonfinite) CHECK(status != USPS_OK);
    if (status == USPS_OK) {
      CHECK(usps_isfinite(out.F) && finite_all(out.tau, 3) && finite_all(out.theta_c, 3) && finite_all(out.Fc, 3));
      CHECK(finite_all(out.dtheta_c, 3) && finite_all(out.ddtheta_c, 3));
    }
  } else {
    /* non-finite data, finite data whose derivatives overflow, or a waypoint table of a wrong size */
    CHECK(status == USPS_E_NONFINITE || (cfg.traj.waypoints != NULL && status == USPS_E_CONFIG));
  }

  /* the closed-loop derivative and a short run */
  memcpy(cfg.d, d, sizeof d);
  status = usps_sim_derivative(&cfg, USPS_R(0.0), x, xdot, log);
  if (sim_nonfinite) CHECK(status != USPS_OK);
  if (status == USPS_OK) CHECK(finite_all(xdot, n_x) && finite_all(log, USPS_N_LOG));
  {
    usps_real xs[2 * (USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR)], aux[2 * USPS_N_LOG];
    int n_samples = -1, stop = -1;
    status = usps_sim_run(&cfg, x, USPS_R(0.01), 3, 2, xs, aux, &n_samples, &stop);
    if (sim_nonfinite) CHECK(status != USPS_OK);
    CHECK(n_samples >= 0 && n_samples <= 2 && stop >= 0 && stop <= 3);
    CHECK(finite_all(xs, n_samples * n_x) && finite_all(aux, n_samples * USPS_N_LOG));
    if (status == USPS_OK) CHECK(n_samples == 2 && stop == 3);
  }

  /* the same run in the flight-like loop: every usps_flight field from the input, mostly valid */
  if (take_byte(&r) & 1) {
    usps_real xs[2 * (USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR)], aux[2 * USPS_N_LOG];
    /* the controller model and the rotor geometry are read only when switched on */
    int n_samples = -1, stop = -1, flight_nonfinite = 0, model_nonfinite = 0, quad_nonfinite = 0;
    uint8_t bits = take_byte(&r);
    cfg.flight.control_period = (bits & 1) ? USPS_R(0.01) * (usps_real)(1 + take_byte(&r) % 3) : USPS_R(0.0);
    if (bits & 2) cfg.flight.control_period += take(&r, &flight_nonfinite);
    cfg.flight.delay_periods = cfg.flight.control_period > 0 ? (int)(take_byte(&r) % (USPS_MAX_DELAY + 3)) : 0;
    cfg.flight.controller_model = (bits >> 2) & 1;
    cfg.flight.controller_params = cfg.params;
    cfg.flight.controller_params.m_p += take(&r, &model_nonfinite);
    cfg.flight.disturbance_unknown = (bits >> 3) & 1;
    fill(&r, cfg.flight.wind_mean, 3, &flight_nonfinite);
    cfg.flight.turbulence = (bits & 16) ? take(&r, &flight_nonfinite) : USPS_R(0.0);
    cfg.flight.altitude = USPS_R(3.0) + take(&r, &flight_nonfinite);
    cfg.flight.wind_seed = take_byte(&r);
    fill(&r, cfg.flight.drag, 2, &flight_nonfinite);
    if (cfg.flight.control_period > 0) fill(&r, cfg.flight.noise, USPS_N_PAYLOAD_STATE, &flight_nonfinite);
    cfg.flight.noise_seed = take_byte(&r);
    cfg.flight.stream = take_byte(&r);
    cfg.flight.actuators = (bits >> 5) & 1;
    cfg.flight.quad.arm_length = USPS_R(0.2) + take(&r, &quad_nonfinite);
    cfg.flight.quad.yaw_coefficient = USPS_R(0.02) + take(&r, &quad_nonfinite);
    cfg.flight.quad.rotor_thrust_max = USPS_R(6.0) + take(&r, &quad_nonfinite);
    if (cfg.flight.controller_model) flight_nonfinite |= model_nonfinite;
    if (cfg.flight.actuators) flight_nonfinite |= quad_nonfinite;
    cfg.flight.motor_time_constant = (bits & 64) ? take(&r, &flight_nonfinite) : USPS_R(0.0);
    status = usps_sim_run(&cfg, x, USPS_R(0.01), 3, 2, xs, aux, &n_samples, &stop);
    if (sim_nonfinite || flight_nonfinite) CHECK(status != USPS_OK);
    CHECK(n_samples >= 0 && n_samples <= 2 && stop >= 0 && stop <= 3);
    CHECK(finite_all(xs, n_samples * n_x) && finite_all(aux, n_samples * USPS_N_LOG));
    if (status == USPS_OK) CHECK(n_samples == 2 && stop == 3);
    /* the continuous derivative refuses a configuration with flight fields set */
    if (cfg.flight.disturbance_unknown) CHECK(usps_sim_derivative(&cfg, USPS_R(0.0), x, xdot, log) != USPS_OK);
  }

  /* the raw dynamics: pure arithmetic, they must not crash whatever the input */
  {
    usps_real p[4], res5[5], res25[25], T;
    const usps_real* arg[4];
    usps_real* res[1];
    p[0] = cfg.params.m_q;
    p[1] = cfg.params.m_p;
    p[2] = cfg.params.l;
    p[3] = cfg.params.g;
    arg[0] = x;
    arg[1] = x + 5;
    arg[2] = d;
    arg[3] = p;
    res[0] = res5;
    usps_fdyn(arg, res, NULL, NULL, 0);
    res[0] = &T;
    usps_tension(arg, res, NULL, NULL, 0);
    arg[1] = p;
    res[0] = res25;
    usps_Minv(arg, res, NULL, NULL, 0);
  }
  return 0;
}
