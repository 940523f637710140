/* The simulator: the reference evaluators, the one RK4 loop (the paper's ideal loop is this loop with every part
 * of the flight-like loop off), the flight-like loop's parts (control rate, delay, noise, Dryden gusts, drag,
 * actuators, estimators) and the batch driver. Hand-written runtime: derive copies it into generated/. */
#include "usps_sim.h"
#include "usps_dynamics.h"
#include "usps_runtime.h"

#include <stddef.h>

/* The run's types (usps_run.h: the caller holds a run, so its layout is in the header), by their short names. */
typedef usps_run_stats run_stats;
typedef usps_gust gust;
typedef usps_run_command command;
typedef usps_flight_loop flight_loop;
typedef usps_sim_state run_state;

int usps_sim_state_size(int controller) {
  int has_payload = usps_controller_has_payload(controller);
  if (has_payload < 0) return -1;
  return (has_payload ? USPS_N_PAYLOAD_STATE : USPS_N_UAV_STATE) + USPS_N_CHIBAR;
}

/* Derivatives 0..n-1 (in t) at tau of sum_k c[k] tau^k, on a segment of length T. */
static void poly_derivatives(const usps_real* c, int degree, usps_real tau, usps_real T, int n, usps_real* out) {
  int k, j;
  usps_real scale = USPS_R(1.0);
  for (k = 0; k < n; ++k) {
    usps_real acc = USPS_R(0.0);
    for (j = degree; j >= k; --j) {
      usps_real factor = USPS_R(1.0);
      int m;
      for (m = 0; m < k; ++m) factor *= (usps_real)(j - m); /* j! / (j - k)! */
      acc = acc * tau + factor * c[j];
    }
    out[k] = acc * scale;
    scale /= T;
  }
}

static int waypoints_eval(const usps_waypoints* w, usps_real t, usps_reference* r) {
  usps_real d[5], y[3], tau, T;
  int i = 0, axis, k, inside = t > w->knots[0] && t < w->knots[w->n_segments];
  if (t > w->knots[w->n_segments]) t = w->knots[w->n_segments];
  if (t < w->knots[0]) t = w->knots[0];
  while (i < w->n_segments - 1 && t >= w->knots[i + 1]) ++i;
  T = w->knots[i + 1] - w->knots[i];
  tau = (t - w->knots[i]) / T;
  for (axis = 0; axis < 3; ++axis) {
    poly_derivatives(w->coef[i][axis], USPS_WAYPOINT_DEGREE, tau, T, 5, d);
    for (k = 1; k < 5; ++k) d[k] = inside ? d[k] : USPS_R(0.0); /* at rest outside the waypoints */
    r->qd[axis] = d[0];
    r->dqd[axis] = d[1];
    r->ddqd[axis] = d[2];
    r->d3qd[axis] = d[3];
    r->d4qd[axis] = d[4];
  }
  poly_derivatives(w->yaw[i], USPS_YAW_DEGREE, tau, T, 3, y);
  r->psi_c = y[0];
  r->dpsi_c = inside ? y[1] : USPS_R(0.0);
  r->ddpsi_c = inside ? y[2] : USPS_R(0.0);
  return USPS_OK;
}

static int waypoints_check(const usps_waypoints* w) {
  int i, axis, k;
  if (w->n_segments < 1 || w->n_segments > USPS_MAX_SEGMENTS) return USPS_E_CONFIG;
  for (i = 0; i <= w->n_segments; ++i) {
    if (!usps_isfinite(w->knots[i])) return USPS_E_NONFINITE;
    if (i > 0 && !(w->knots[i] > w->knots[i - 1])) return USPS_E_CONFIG;
  }
  for (i = 0; i < w->n_segments; ++i) {
    for (axis = 0; axis < 3; ++axis) {
      for (k = 0; k <= USPS_WAYPOINT_DEGREE; ++k) {
        if (!usps_isfinite(w->coef[i][axis][k])) return USPS_E_NONFINITE;
      }
    }
    for (k = 0; k <= USPS_YAW_DEGREE; ++k) {
      if (!usps_isfinite(w->yaw[i][k])) return USPS_E_NONFINITE;
    }
  }
  return USPS_OK;
}

int usps_trajectory_eval(const usps_trajectory* tr, usps_real t, usps_reference* r) {
  int i, status;
  if (tr == NULL || r == NULL) return USPS_E_NULL;
  if (tr->waypoints != NULL) {
    /* the segment count bounds every table access; the rest of the table is checked once per run */
    if (tr->waypoints->n_segments < 1 || tr->waypoints->n_segments > USPS_MAX_SEGMENTS) return USPS_E_CONFIG;
    if (!usps_isfinite(t)) return USPS_E_NONFINITE;
    status = waypoints_eval(tr->waypoints, t, r);
    for (i = 0; i < 3 && status == USPS_OK; ++i) {
      if (!usps_isfinite(r->qd[i]) || !usps_isfinite(r->dqd[i]) || !usps_isfinite(r->ddqd[i]) || !usps_isfinite(r->d3qd[i]) ||
          !usps_isfinite(r->d4qd[i])) {
        status = USPS_E_NONFINITE;
      }
    }
    return status == USPS_OK && !(usps_isfinite(r->psi_c) && usps_isfinite(r->dpsi_c)) ? USPS_E_NONFINITE : status;
  }
  for (i = 0; i < 3; ++i) {
    usps_real a = tr->amplitude[i], w = tr->omega[i], c = USPS_R(0.0), s = USPS_R(0.0);
    if (a > 0 || a < 0) { /* set points and ramps need no transcendental call */
      c = usps_cos(w * t + tr->phase[i]);
      s = usps_sin(w * t + tr->phase[i]);
    }
    r->qd[i] = tr->center[i] + a * c + tr->velocity[i] * t;
    r->dqd[i] = -a * w * s + tr->velocity[i];
    r->ddqd[i] = -a * w * w * c;
    r->d3qd[i] = a * w * w * w * s;
    r->d4qd[i] = a * w * w * w * w * c;
  }
  r->psi_c = tr->psi0 + tr->psi_rate * t;
  r->dpsi_c = tr->psi_rate;
  r->ddpsi_c = USPS_R(0.0);
  for (i = 0; i < 3; ++i) {
    if (!usps_isfinite(r->qd[i]) || !usps_isfinite(r->dqd[i]) || !usps_isfinite(r->ddqd[i]) || !usps_isfinite(r->d3qd[i]) ||
        !usps_isfinite(r->d4qd[i])) {
      return USPS_E_NONFINITE;
    }
  }
  return usps_isfinite(r->psi_c) && usps_isfinite(r->dpsi_c) ? USPS_OK : USPS_E_NONFINITE;
}

/* Any part of the flight-like loop on (usps_sim_derivative is the ideal loop's x' alone). */
static int flight_active(const usps_flight* f) {
  int i, on = f->control_period > 0 || f->control_period < 0 || f->delay_periods != 0 || f->controller_model != 0 ||
              f->disturbance_unknown != 0 || f->actuators != 0 || f->turbulence > 0 || f->turbulence < 0 ||
              f->drag[0] > 0 || f->drag[0] < 0 || f->drag[1] > 0 || f->drag[1] < 0 || !usps_isfinite(f->control_period) ||
              f->observer != 0 || f->command_filter != 0 || f->swing_ekf != 0 || f->imu_period > 0 ||
              f->imu_period < 0 || f->tether_model != 0 || f->tether_slack != 0 || f->uncontrolled != 0;
  for (i = 0; i < 3; ++i) on = on || f->wind_mean[i] > 0 || f->wind_mean[i] < 0;
  for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) on = on || f->noise[i] > 0 || f->noise[i] < 0;
  return on;
}

/* [sensors] and the swing EKF: sensors only with the EKF, which needs them, a tick and a swing; the IMU period
 * divides the control period; the EKF's sigmas and gates positive. */
static int sensors_check(const usps_flight* f, int has_payload) {
  usps_real m;
  int i;
  if (!usps_isfinite(f->imu_period) || !usps_isfinite(f->swing_tension_min)) return USPS_E_NONFINITE;
  for (i = 0; i < 3; ++i) {
    if (!usps_isfinite(f->swing_gate[i])) return USPS_E_NONFINITE;
  }
  if (f->imu_period < 0) return USPS_E_CONFIG;
  if (!f->swing_ekf) return f->imu_period > 0 ? USPS_E_CONFIG : USPS_OK;
  if (!has_payload || !(f->control_period > 0) || !(f->imu_period > 0)) return USPS_E_CONFIG;
  m = f->control_period / f->imu_period;
  if (!(m >= USPS_R(0.5)) || usps_fabs(m - usps_floor(m + USPS_R(0.5))) > USPS_R(1e-6) * m) return USPS_E_CONFIG;
  if (!(f->accel_noise > 0) || f->gyro_noise < 0 || !(f->swing_prior > 0) || f->swing_process_noise < 0 ||
      (f->encoder && !(f->encoder_noise > 0)) || f->encoder_resolution < 0 ||
      (f->load_cell && !(f->load_cell_noise > 0))) {
    return USPS_E_CONFIG;
  }
  for (i = 0; i < 3; ++i) {
    if (!(f->swing_gate[i] > 0)) return USPS_E_CONFIG;
  }
  return USPS_OK;
}

static int flight_check(const usps_flight* f, int has_payload) {
  int i, noisy = 0, status;
  /* the settings C takes as they are: their checks come with the layout (usps_layout.h, from the spec) */
  if (!usps_flight_settings_finite(f) || !usps_isfinite(f->control_period) || !usps_isfinite(f->turbulence) ||
      !usps_isfinite(f->drag[0]) || !usps_isfinite(f->drag[1])) {
    return USPS_E_NONFINITE;
  }
  for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) {
    if (!usps_isfinite(f->noise[i])) return USPS_E_NONFINITE;
    if (f->noise[i] < 0) return USPS_E_CONFIG;
    noisy = noisy || f->noise[i] > 0;
  }
  if (!usps_flight_settings_in_range(f) || f->control_period < 0 || f->turbulence < 0 || f->drag[0] < 0 ||
      f->drag[1] < 0) {
    return USPS_E_CONFIG;
  }
  /* a delay or a measurement needs a tick */
  if (!(f->control_period > 0) && (f->delay_periods > 0 || noisy)) return USPS_E_CONFIG;
  if (f->turbulence > 0 && !(f->altitude > 0)) return USPS_E_CONFIG;
  /* the estimators run once per tick */
  if ((f->observer || f->command_filter) && !(f->control_period > 0)) return USPS_E_CONFIG;
  if (f->observer && !(f->observer_bandwidth > 0)) return USPS_E_CONFIG;
  if (f->command_filter && !(f->filter_bandwidth > 0)) return USPS_E_CONFIG;
  status = sensors_check(f, has_payload);
  if (status != USPS_OK) return status;
  /* the tether is the payload's; a slack cable leaves the sphere, which the angles cannot describe */
  if ((f->tether_model != USPS_TETHER_MODEL_ANGLES || f->tether_slack != USPS_TETHER_SLACK_STOP) && !has_payload) {
    return USPS_E_CONFIG;
  }
  if (f->tether_slack == USPS_TETHER_SLACK_HYBRID && f->tether_model != USPS_TETHER_MODEL_S2) return USPS_E_CONFIG;
  if (f->uncontrolled < 0 || f->uncontrolled > 1 || (f->uncontrolled && f->command_filter)) return USPS_E_CONFIG;
  if (f->controller_model) {
    status = usps_params_check(&f->controller_params, has_payload);
    if (status != USPS_OK) return status;
  }
  if (f->actuators) {
    status = usps_quad_check(&f->quad);
    if (status != USPS_OK) return status;
  }
  return USPS_OK;
}

int usps_sim_check(const usps_sim_config* cfg) {
  int i, status, has_payload;
  if (cfg == NULL) return USPS_E_NULL;
  status = usps_gains_check(&cfg->gains);
  if (status != USPS_OK) return status;
  has_payload = usps_controller_has_payload(cfg->gains.controller);
  status = usps_params_check(&cfg->params, has_payload);
  if (status != USPS_OK) return status;
#define NONFINITE_SCALAR(name) || !usps_isfinite(cfg->traj.name)
  if (!usps_isfinite(cfg->thrust_max) USPS_TRAJECTORY_SCALARS(NONFINITE_SCALAR)) return USPS_E_NONFINITE;
#undef NONFINITE_SCALAR
  if (cfg->thrust_max < 0) return USPS_E_CONFIG;
  if (cfg->traj.waypoints != NULL) {
    status = waypoints_check(cfg->traj.waypoints);
    if (status != USPS_OK) return status;
  }
  for (i = 0; i < 3; ++i) {
#define NONFINITE_ENTRY(name) || !usps_isfinite(cfg->traj.name[i])
    if (!usps_isfinite(cfg->d[i]) || !usps_isfinite(cfg->torque_max[i]) USPS_TRAJECTORY_VECTORS(NONFINITE_ENTRY)) {
      return USPS_E_NONFINITE;
    }
#undef NONFINITE_ENTRY
    if (cfg->torque_max[i] < 0) return USPS_E_CONFIG;
  }
  /* an external controller runs at the ticks of the control rate: the continuous loop has none */
  if (cfg->external.step != NULL && !(cfg->flight.control_period > 0)) return USPS_E_CONFIG;
  return flight_check(&cfg->flight, has_payload);
}

static usps_real clip(usps_real v, usps_real limit) {
  if (limit > 0) {
    if (v > limit) return limit;
    if (v < -limit) return -limit;
  }
  return v;
}

static void axpy(usps_real* out, const usps_real* x, usps_real a, const usps_real* k, int n) {
  int i;
  for (i = 0; i < n; ++i) out[i] = x[i] + a * k[i];
}

static usps_real position_error(const usps_real* x, const usps_real* aux) {
  /* q leads both plant layouts (USPS_P_QX == USPS_U_QX == 0) */
  usps_real e0 = x[USPS_P_QX] - aux[USPS_LOG_QD], e1 = x[USPS_P_QY] - aux[USPS_LOG_QD + 1];
  usps_real e2 = x[USPS_P_QZ] - aux[USPS_LOG_QD + 2];
  return usps_sqrt(e0 * e0 + e1 * e1 + e2 * e2);
}

/* The tension's bookkeeping at an accepted state, under the command that acts there; a slack tether stops the run
 * when asked. */
static int observe_tension(const usps_sim_config* cfg, int has_payload, const usps_real* aux, run_stats* st) {
  if (aux[USPS_LOG_TENSION] < st->min_tension) st->min_tension = aux[USPS_LOG_TENSION];
  if (has_payload && cfg->stop_on_slack && cfg->flight.tether_slack != USPS_TETHER_SLACK_HYBRID &&
      !(aux[USPS_LOG_TENSION] > 0)) {
    return USPS_E_SLACK;
  }
  return USPS_OK;
}

/* Bookkeeping at every accepted state. with_tension = 0: the state's tick waits for its command (usps_env_step),
 * whose tension observe_tension checks when it comes. */
static int observe(const usps_sim_config* cfg, int has_payload, usps_real t, const usps_real* x,
                   const usps_real* aux, run_stats* st, int with_tension) {
  usps_real s = USPS_R(0.0);
  int status = USPS_OK;
  if (has_payload) {
    s = usps_fmax(usps_fabs(x[USPS_P_G1]), usps_fabs(x[USPS_P_G2]));
    if (s > st->max_swing) st->max_swing = s;
  }
  if (with_tension) status = observe_tension(cfg, has_payload, aux, st);
  if (status != USPS_OK) return status;
  /* the model's domain ends the run whatever commands it (an external controller, an environment's action):
   * Assumption 1 and the singularity of Pi, the guards the controller applies to what it is given; on S^2 the
   * plant has no chart to leave (the controller is given the swing clipped: within_chart) */
  if (has_payload && !(s < USPS_SWING_LIMIT) && cfg->flight.tether_model != USPS_TETHER_MODEL_S2) return USPS_E_SWING;
  if (!(usps_fabs(x[has_payload ? USPS_P_THETA : USPS_U_THETA]) < USPS_PITCH_LIMIT)) return USPS_E_PITCH;
  if (position_error(x, aux) > st->settle_tol) st->t_settle = t;
  return USPS_OK;
}

/* --- the flight-like loop ------------------------------------------------------------------------------ */

/* |r|^2 - 1 a slack cable may reach by rounding alone, not yet taut */
#define USPS_TETHER_ROUNDING (sizeof(usps_real) < sizeof(double) ? USPS_R(1e-6) : USPS_R(1e-12))

/* Philox4x64-10 (Salmon, Moraes, Dror, Shaw, "Parallel random numbers: as easy as 1, 2, 3", SC 2011; the
 * generator of Random123 and numpy.random.Philox): a keyed bijection of a 256-bit counter, so every draw is
 * addressed by (key, counter) alone and no generator state is carried between runs or threads. */
static void mulhilo64(uint64_t a, uint64_t b, uint64_t* hi, uint64_t* lo) {
  uint64_t a0 = a & 0xffffffffu, a1 = a >> 32, b0 = b & 0xffffffffu, b1 = b >> 32;
  uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
  uint64_t mid = (p00 >> 32) + (p01 & 0xffffffffu) + (p10 & 0xffffffffu);
  *lo = (mid << 32) | (p00 & 0xffffffffu);
  *hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
}

void usps_philox4x64(const uint64_t* key, const uint64_t* counter, uint64_t* out) {
  uint64_t k0 = key[0], k1 = key[1], c[4], hi0, lo0, hi1, lo1;
  int round, i;
  for (i = 0; i < 4; ++i) c[i] = counter[i];
  for (round = 0; round < 10; ++round) {
    if (round > 0) {
      k0 += UINT64_C(0x9E3779B97F4A7C15);
      k1 += UINT64_C(0xBB67AE8584CAA73B);
    }
    mulhilo64(UINT64_C(0xD2E7470EE14C6C93), c[0], &hi0, &lo0);
    mulhilo64(UINT64_C(0xCA5A826395121157), c[2], &hi1, &lo1);
    c[0] = hi1 ^ c[1] ^ k0;
    c[1] = lo1;
    c[2] = hi0 ^ c[3] ^ k1;
    c[3] = lo0;
  }
  for (i = 0; i < 4; ++i) out[i] = c[i];
}

/* Four standard normal draws (Box-Muller on 53-bit uniforms) from the block (channel, index, block, 0). */
static void gaussians(const uint64_t* key, int channel, uint64_t index, int block, usps_real* z) {
  uint64_t ctr[4], r[4];
  int i;
  ctr[0] = (uint64_t)channel;
  ctr[1] = index;
  ctr[2] = (uint64_t)block;
  ctr[3] = 0;
  usps_philox4x64(key, ctr, r);
  for (i = 0; i < 4; i += 2) {
    usps_real u1 = (usps_real)((r[i] >> 11) + 1) * USPS_R(1.1102230246251565e-16); /* (0, 1] */
    usps_real u2 = (usps_real)(r[i + 1] >> 11) * USPS_R(1.1102230246251565e-16);   /* [0, 1) */
    usps_real radius = usps_sqrt(USPS_R(-2.0) * usps_log(u1));
    z[i] = radius * usps_cos(USPS_R(6.283185307179586) * u2);
    z[i + 1] = radius * usps_sin(USPS_R(6.283185307179586) * u2);
  }
}

/* Lower Cholesky factor (l11, l21, l22) of a 2x2 covariance stored column-major. */
static void cholesky2(const usps_real* Q, usps_real* L) {
  L[0] = usps_sqrt(usps_fmax(Q[0], USPS_R(0.0)));
  L[1] = L[0] > 0 ? Q[1] / L[0] : USPS_R(0.0);
  L[2] = usps_sqrt(usps_fmax(Q[3] - L[1] * L[1], USPS_R(0.0)));
}

static void gust_filters(usps_real h, usps_real T, usps_real* phi1, usps_real* sd1, usps_real* Phi, usps_real* Lq,
                         usps_real* Lp, usps_real* c) {
  usps_real Q[4], P[4];
  const usps_real* arg[2];
  usps_real* res[6];
  arg[0] = &h;
  arg[1] = &T;
  res[0] = phi1;
  res[1] = sd1;
  res[2] = Phi;
  res[3] = Q;
  res[4] = P;
  res[5] = c;
  usps_call(usps_dryden, arg, res);
  cholesky2(Q, Lq);
  cholesky2(P, Lp);
}

static void gust_init(gust* g, const usps_flight* f, usps_real h, const uint64_t* key) {
  /* MIL-HDBK-1797 low altitude, h in ft within [10, 1000]: L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2,
   * sigma_w = sigma_u (0.177 + 0.000823 h)^0.4 */
  usps_real ft = usps_fmin(usps_fmax(f->altitude, USPS_DRYDEN_MIN_ALTITUDE), USPS_R(304.8)) / USPS_R(0.3048);
  usps_real base = USPS_R(0.177) + USPS_R(0.000823) * ft;
  usps_real L_w = USPS_R(0.3048) * ft, L_u = L_w / usps_pow(base, USPS_R(1.2));
  usps_real mean_h = usps_sqrt(f->wind_mean[0] * f->wind_mean[0] + f->wind_mean[1] * f->wind_mean[1]);
  usps_real V = usps_fmax(usps_sqrt(mean_h * mean_h + f->wind_mean[2] * f->wind_mean[2]),
                          USPS_DRYDEN_MIN_AIRSPEED);
  usps_real unused[4], Lp[2][3], z[8], y[2];
  int axis;
  g->sigma[0] = f->turbulence;
  g->sigma[1] = f->turbulence;
  g->sigma[2] = f->turbulence * usps_pow(base, USPS_R(0.4));
  g->along[0] = mean_h > 0 ? f->wind_mean[0] / mean_h : USPS_R(1.0);
  g->along[1] = mean_h > 0 ? f->wind_mean[1] / mean_h : USPS_R(0.0);
  gust_filters(h, L_u / V, &g->a1, &g->s1, unused, unused, unused, unused);
  gust_filters(h, L_u / V, &y[0], &y[1], g->Phi[0], g->L[0], Lp[0], g->c[0]);
  gust_filters(h, L_w / V, &y[0], &y[1], g->Phi[1], g->L[1], Lp[1], g->c[1]);
  /* start from the stationary distribution: the gusts are stationary from t = 0 */
  gaussians(key, USPS_CHANNEL_GUST_INITIAL, 0, 0, z);
  gaussians(key, USPS_CHANNEL_GUST_INITIAL, 0, 1, z + 4);
  g->xu = z[0];
  for (axis = 0; axis < 2; ++axis) {
    g->x[axis][0] = Lp[axis][0] * z[1 + 2 * axis];
    g->x[axis][1] = Lp[axis][1] * z[1 + 2 * axis] + Lp[axis][2] * z[2 + 2 * axis];
  }
}

static void gust_advance(gust* g, const uint64_t* key, int step) {
  usps_real z[8], a, b;
  int axis;
  gaussians(key, USPS_CHANNEL_GUST, (uint64_t)step, 0, z);
  gaussians(key, USPS_CHANNEL_GUST, (uint64_t)step, 1, z + 4);
  g->xu = g->a1 * g->xu + g->s1 * z[0];
  for (axis = 0; axis < 2; ++axis) {
    const usps_real* P = g->Phi[axis];
    const usps_real* L = g->L[axis];
    usps_real n0 = z[1 + 2 * axis], n1 = z[2 + 2 * axis];
    a = P[0] * g->x[axis][0] + P[2] * g->x[axis][1] + L[0] * n0;
    b = P[1] * g->x[axis][0] + P[3] * g->x[axis][1] + L[1] * n0 + L[2] * n1;
    g->x[axis][0] = a;
    g->x[axis][1] = b;
  }
}

static void gust_wind(const gust* g, const usps_real* mean, usps_real* w) {
  usps_real u = g->sigma[0] * g->xu;
  usps_real v = g->sigma[1] * (g->c[0][0] * g->x[0][0] + g->c[0][1] * g->x[0][1]);
  usps_real up = g->sigma[2] * (g->c[1][0] * g->x[1][0] + g->c[1][1] * g->x[1][1]);
  w[0] = mean[0] + u * g->along[0] - v * g->along[1];
  w[1] = mean[1] + u * g->along[1] + v * g->along[0];
  w[2] = mean[2] + up;
}

static void flight_controller_reset(const usps_sim_config* cfg, usps_flight_controller* fc);

/* Integration steps per period (the control tick's, the sensors'): a whole number of them; 0 for no period. */
static int steps_per(usps_real period, usps_real dt, int* n) {
  usps_real ratio = period / dt, m = usps_floor(ratio + USPS_R(0.5));
  *n = 0;
  if (!(period > 0)) return USPS_OK;
  if (!(m >= 1) || m > USPS_R(1e9) || usps_fabs(ratio - m) > USPS_R(1e-6) * m) return USPS_E_CONFIG;
  *n = (int)m;
  return USPS_OK;
}

static int loop_init(flight_loop* lp, const usps_sim_config* cfg, uint64_t stream, usps_real dt) {
  const usps_flight* f = &cfg->flight;
  int i;
  lp->cfg = cfg;
  lp->has_payload = usps_controller_has_payload(cfg->gains.controller);
  lp->n_plant = lp->has_payload ? USPS_N_PAYLOAD_STATE : USPS_N_UAV_STATE;
  lp->n_x = lp->n_plant + USPS_N_CHIBAR;
  lp->lag = f->actuators && f->motor_time_constant > 0;
  lp->n_ext = lp->n_x + (lp->lag ? USPS_N_ROTORS : 0);
  lp->s2 = lp->has_payload && f->tether_model == USPS_TETHER_MODEL_S2;
  lp->hybrid = lp->s2 && f->tether_slack == USPS_TETHER_SLACK_HYBRID;
  lp->taut = 1;
  lp->tail = lp->n_ext;
  if (lp->s2) lp->n_ext += USPS_N_TETHER;
  lp->n_events = 0;
  lp->event_capacity = 0;
  lp->events = NULL;
  USPS_PARAMS_PACK(lp->pv, &cfg->params);
  lp->noise_key[0] = f->noise_seed;
  lp->noise_key[1] = stream;
  lp->wind_key[0] = f->wind_seed;
  lp->wind_key[1] = stream;
  lp->noisy = 0;
  for (i = 0; i < lp->n_plant; ++i) lp->noisy = lp->noisy || f->noise[i] > 0;
  lp->dragged = f->drag[0] > 0 || f->drag[1] > 0;
  lp->ticks = 0;
  lp->gyro_sampled = 0;
  lp->sensor_key[0] = f->sensor_seed;
  lp->sensor_key[1] = stream;
  if (steps_per(f->control_period, dt, &lp->ticks) != USPS_OK || steps_per(f->imu_period, dt, &lp->imu_steps) !=
      USPS_OK) {
    return USPS_E_CONFIG;
  }
  lp->applied = 0;
  lp->depth = f->delay_periods + 1;
  flight_controller_reset(cfg, &lp->fc);
  for (i = 0; i < 3; ++i) lp->wind[i] = f->wind_mean[i];
  lp->turbulent = f->turbulence > 0;
  if (lp->turbulent) {
    gust_init(&lp->g, f, dt, lp->wind_key);
    gust_wind(&lp->g, f->wind_mean, lp->wind);
  }
  return USPS_OK;
}

/* The controller's model: the plant's parameters unless [controller_model] gives it others. */
static const usps_params* believed(const usps_sim_config* cfg) {
  return cfg->flight.controller_model ? &cfg->flight.controller_params : &cfg->params;
}

static void flight_controller_reset(const usps_sim_config* cfg, usps_flight_controller* fc) {
  int i;
  usps_observer_reset(&fc->obs);
  usps_command_filter_reset(&fc->cf);
  for (i = 0; i < 3; ++i) fc->d[i] = cfg->flight.disturbance_unknown ? USPS_R(0.0) : cfg->d[i];
  { /* the prior: hanging at rest (a checked cfg has swing_prior > 0 with the EKF; without it nothing reads it) */
    usps_real prior = cfg->flight.swing_prior > 0 ? cfg->flight.swing_prior : USPS_R(1.0);
    (void)usps_swing_ekf_reset(&fc->ekf, NULL, prior, prior);
  }
  for (i = 0; i < 3; ++i) {
    fc->a_prev[i] = USPS_R(0.0);
    fc->adot_prev[i] = USPS_R(0.0);
  }
  fc->F_sensed = USPS_R(0.0);
  fc->sensed = 0;
}

/* What the controller flies on: the measured state with the EKF's gamma, gamma' in place (estimator.swing = ekf). */
static void swing_seen(const usps_sim_config* cfg, const usps_flight_controller* fc, usps_real* x) {
  if (!cfg->flight.swing_ekf) return;
  x[USPS_P_G1] = fc->ekf.x[0];
  x[USPS_P_G2] = fc->ekf.x[1];
  x[USPS_P_DG1] = fc->ekf.x[2];
  x[USPS_P_DG2] = fc->ekf.x[3];
}

/* The state an external loop's tick flies on: its measurement, with the EKF's gamma, gamma' in place (the simulator's
 * tick writes them into its own measurement); `seen` holds the copy (the EKF runs on payload plants only). */
static const usps_real* flown(const usps_sim_config* cfg, const usps_flight_controller* fc, const usps_real* x,
                              usps_real* seen) {
  int i;
  if (!cfg->flight.swing_ekf) return x;
  for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) seen[i] = x[i];
  swing_seen(cfg, fc, seen);
  return seen;
}

/* One sensor sample into the EKF (usps_flight_controller_sense, checked), on fc itself. */
static int sense_into(const usps_sim_config* cfg, usps_flight_controller* fc, const usps_sensor_sample* s) {
  const usps_flight* f = &cfg->flight;
  const usps_params* p = believed(cfg);
  usps_real pv[USPS_N_PARAMS], sigma = usps_sqrt(f->accel_noise * f->accel_noise +
                                                 f->swing_process_noise * f->swing_process_noise);
  const usps_real* arg[5];
  usps_real* res[2];
  usps_real a[3], adot[3];
  int i, status = USPS_OK;
  if (fc->sensed > 0) {
    status = usps_swing_ekf_predict(&fc->ekf, p, fc->a_prev, fc->adot_prev, f->imu_period, sigma);
    /* the load cell first: the accelerometer's update is last (the propagation it drives comes next), and the log
     * keeps the encoder's or the accelerometer's innovation */
    if (status == USPS_OK && f->load_cell) {
      status = usps_swing_ekf_tension(&fc->ekf, p, s->tension, s->Theta, s->F, f->load_cell_noise, f->swing_gate[0]);
    }
    if (status == USPS_OK) {
      status = f->encoder ? usps_swing_ekf_encoder(&fc->ekf, s->encoder, f->encoder_noise, f->swing_gate[1])
                          : usps_swing_ekf_accel(&fc->ekf, p, s->f, s->Theta, s->F, f->accel_noise, f->swing_gate[2],
                                                 f->swing_tension_min);
    }
    if (status != USPS_OK) return status;
  }
  USPS_PARAMS_PACK(pv, p);
  arg[0] = s->Theta;
  arg[1] = s->f;
  arg[2] = s->omega;
  arg[3] = &s->F;
  arg[4] = pv;
  res[0] = a;
  res[1] = adot;
  usps_call(usps_imu_acceleration, arg, res);
  if (!usps_all_finite(a, 3) || !usps_all_finite(adot, 3)) return USPS_E_NONFINITE;
  for (i = 0; i < 3; ++i) {
    fc->a_prev[i] = a[i];
    fc->adot_prev[i] = adot[i];
  }
  fc->F_sensed = s->F;
  fc->sensed = 1;
  return USPS_OK;
}

/* What the paper's controllers are given of an S^2 cable: its chart, the swing clipped to just inside their domain
 * (Assumption 1: |gamma| < USPS_SWING_LIMIT), where the plant itself goes on. */
static const usps_real* within_chart(const usps_sim_config* cfg, const usps_real* x, usps_real* buf) {
  const usps_real edge = USPS_R(0.999) * USPS_SWING_LIMIT;
  int i;
  if (cfg->flight.tether_model != USPS_TETHER_MODEL_S2) return x;
  for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) buf[i] = x[i];
  buf[USPS_P_G1] = clip(buf[USPS_P_G1], edge);
  buf[USPS_P_G2] = clip(buf[USPS_P_G2], edge);
  return buf;
}

/* The whole controller step on what it measures, by its model, with the disturbance d it is told. */
static int control_at(const usps_sim_config* cfg, const usps_real* d, usps_real t, const usps_real* x_seen,
                      const usps_real* chibar, usps_control* out) {
  usps_reference r;
  usps_real buf[USPS_N_PAYLOAD_STATE];
  int status = usps_trajectory_eval(&cfg->traj, t, &r);
  if (status != USPS_OK) return status;
  if (cfg->flight.uncontrolled) {
    memset(out, 0, sizeof *out); /* IEEE 754: all-zero bits are 0.0 */
    return USPS_OK;
  }
  x_seen = within_chart(cfg, x_seen, buf);
  return usps_controller_has_payload(cfg->gains.controller)
             ? usps_control_payload_prechecked(believed(cfg), &cfg->gains, &r, x_seen, d, out)
             : usps_control_uav_prechecked(believed(cfg), &cfg->gains, &r, x_seen, chibar, d, out);
}

/* The loops one by one, as firmware with the command filter runs them: position loop, filter, attitude loop. */
static int filtered_control_at(const usps_sim_config* cfg, usps_command_filter* cf, const usps_real* d, usps_real t,
                               usps_real h, const usps_real* x_seen, const usps_real* chibar, usps_control* out) {
  const usps_params* p = believed(cfg);
  usps_reference r;
  usps_command cmd;
  usps_torque torque;
  int payload = usps_controller_has_payload(cfg->gains.controller);
  usps_real buf[USPS_N_PAYLOAD_STATE];
  int i, status = usps_trajectory_eval(&cfg->traj, t, &r);
  int theta = payload ? USPS_P_PHI : USPS_U_PHI, omega = payload ? USPS_P_WX : USPS_U_WX;
  x_seen = within_chart(cfg, x_seen, buf);
  if (status != USPS_OK) return status;
  status = payload ? usps_position_payload(p, &cfg->gains, &r, x_seen, d, &cmd)
                   : usps_position_uav(p, &cfg->gains, &r, x_seen, chibar, d, &cmd);
  if (status == USPS_OK) status = usps_command_filter_step(cf, &cmd, h, cfg->flight.filter_bandwidth);
  if (status == USPS_OK) status = usps_attitude(p, &cfg->gains, x_seen + theta, x_seen + omega, &cmd, &torque);
  if (status != USPS_OK) return status;
  for (i = 0; i < 3; ++i) {
    out->Fc[i] = cmd.Fc[i];
    out->theta_c[i] = cmd.theta_c[i];
    out->dtheta_c[i] = cmd.dtheta_c[i];
    out->ddtheta_c[i] = cmd.ddtheta_c[i];
    out->dchibar[i] = cmd.dchibar[i];
    out->tau_hat[i] = torque.tau_hat[i];
    out->tau[i] = torque.tau[i];
  }
  out->F = cmd.F;
  out->limited = cmd.limited;
  return USPS_OK;
}

/* A tick's controller side: the observer's update, then the controller (through the filter when it is on). */
static int flight_controller_step(const usps_sim_config* cfg, usps_flight_controller* fc, usps_real t, usps_real h,
                                  const usps_real* x_seen, const usps_real* chibar, usps_control* out) {
  const usps_flight* f = &cfg->flight;
  int i, status;
  if (f->observer) {
    int v = usps_controller_has_payload(cfg->gains.controller) ? USPS_P_VQX : USPS_U_VQX;
    status = usps_observer_update(&fc->obs, x_seen + v, h, f->observer_bandwidth);
    if (status != USPS_OK) return status;
    for (i = 0; i < 3; ++i) fc->d[i] = fc->obs.dhat[i];
  }
  return f->command_filter ? filtered_control_at(cfg, &fc->cf, fc->d, t, h, x_seen, chibar, out)
                           : control_at(cfg, fc->d, t, x_seen, chibar, out);
}

/* The EKF's input after a new command: the last sample's acceleration plus what the model says the thrust's change
 * does to q'' (the sample saw the thrust applied before it). Without this the swing lags the command by a sample. */
static int swing_input_applied(const usps_sim_config* cfg, usps_flight_controller* fc, const usps_real* x_seen,
                               usps_real F_applied) {
  usps_real pv[USPS_N_PARAMS], a_new[3], a_old[3];
  const usps_real* arg[3];
  usps_real* res[1];
  int i;
  if (!cfg->flight.swing_ekf || !fc->sensed || !(F_applied < fc->F_sensed || F_applied > fc->F_sensed)) {
    return USPS_OK;
  }
  USPS_PARAMS_PACK(pv, believed(cfg));
  arg[0] = x_seen;
  arg[2] = pv;
  arg[1] = &F_applied;
  res[0] = a_new;
  usps_call(usps_model_accel_payload, arg, res);
  arg[1] = &fc->F_sensed;
  res[0] = a_old;
  usps_call(usps_model_accel_payload, arg, res);
  if (!usps_all_finite(a_new, 3) || !usps_all_finite(a_old, 3)) return USPS_E_NONFINITE;
  for (i = 0; i < 3; ++i) {
    fc->a_prev[i] += a_new[i] - a_old[i];
    if (fc->F_sensed > 0) fc->adot_prev[i] *= F_applied / fc->F_sensed; /* the thrust's turn scales with it */
  }
  fc->F_sensed = F_applied;
  return USPS_OK;
}

static int flight_controller_applied(const usps_sim_config* cfg, usps_flight_controller* fc, const usps_real* x_seen,
                                     usps_real F_applied) {
  int status = cfg->flight.observer ? usps_observer_predict(&fc->obs, believed(cfg),
                                                            usps_controller_has_payload(cfg->gains.controller),
                                                            x_seen, F_applied)
                                    : USPS_OK;
  return status != USPS_OK ? status : swing_input_applied(cfg, fc, x_seen, F_applied);
}

int usps_flight_controller_reset(const usps_sim_config* cfg, usps_flight_controller* fc) {
  int status = usps_sim_check(cfg);
  if (status == USPS_OK && fc == NULL) status = USPS_E_NULL;
  if (status == USPS_OK) flight_controller_reset(cfg, fc);
  return status;
}

int usps_flight_controller_step(const usps_sim_config* cfg, usps_flight_controller* fc, usps_real t, usps_real h,
                                const usps_real* x_measured, const usps_real* chibar, usps_control* out) {
  usps_flight_controller next;
  usps_control c;
  usps_real seen[USPS_N_PAYLOAD_STATE];
  int payload, n, status = usps_sim_check(cfg);
  if (status != USPS_OK) return status;
  payload = usps_controller_has_payload(cfg->gains.controller);
  n = payload ? USPS_N_PAYLOAD_STATE : USPS_N_UAV_STATE;
  if (fc == NULL || x_measured == NULL || out == NULL || (!payload && chibar == NULL)) return USPS_E_NULL;
  if (!usps_isfinite(t) || !usps_isfinite(h) || !usps_all_finite(x_measured, n) ||
      (!payload && !usps_all_finite(chibar, USPS_N_CHIBAR)) || !usps_all_finite(fc->d, 3)) {
    return USPS_E_NONFINITE;
  }
  next = *fc;
  status = flight_controller_step(cfg, &next, t, h, flown(cfg, fc, x_measured, seen), chibar, &c);
  if (status != USPS_OK) return status;
  *fc = next;
  *out = c;
  return USPS_OK;
}

int usps_flight_controller_sense(const usps_sim_config* cfg, usps_flight_controller* fc, const usps_sensor_sample* s) {
  usps_flight_controller next;
  int status = usps_sim_check(cfg);
  if (status != USPS_OK) return status;
  if (fc == NULL || s == NULL) return USPS_E_NULL;
  if (!cfg->flight.swing_ekf) return USPS_E_CONFIG;
  if (!usps_all_finite(s->f, 3) || !usps_all_finite(s->Theta, 3) || !usps_all_finite(s->omega, 3) ||
      !usps_isfinite(s->F) ||
      !usps_all_finite(s->encoder, 2) || !usps_isfinite(s->tension)) {
    return USPS_E_NONFINITE;
  }
  next = *fc;
  status = sense_into(cfg, &next, s);
  if (status == USPS_OK) *fc = next;
  return status;
}

int usps_flight_controller_applied(const usps_sim_config* cfg, usps_flight_controller* fc, const usps_real* x_measured,
                                   usps_real F_applied) {
  usps_real seen[USPS_N_PAYLOAD_STATE];
  int status = usps_sim_check(cfg);
  if (status != USPS_OK) return status;
  if (fc == NULL || x_measured == NULL) return USPS_E_NULL;
  if (!usps_isfinite(F_applied) ||
      !usps_all_finite(x_measured, usps_controller_has_payload(cfg->gains.controller) ? USPS_N_PAYLOAD_STATE
                                                                                : USPS_N_UAV_STATE)) {
    return USPS_E_NONFINITE;
  }
  /* the models predict from the swing the step flew on, as the simulator's tick does */
  return flight_controller_applied(cfg, fc, flown(cfg, fc, x_measured, seen), F_applied);
}

static int command_of(const usps_sim_config* cfg, command* out);

/* The continuous loop's command: the controller at every stage, on the true state. */
static int controller_at(const flight_loop* lp, usps_real t, const usps_real* x, const usps_real* chibar,
                         command* out) {
  int status = control_at(lp->cfg, lp->fc.d, t, x, chibar, &out->c);
  return status != USPS_OK ? status : command_of(lp->cfg, out);
}

/* [actuators] saturation = "px4": PX4's allocation (usps_px4_motors, no thrust curve) as rotor thrusts; a rotor at
 * either end of its range counts as both a shifted collective and reduced roll/pitch (PX4 reports no more) */
static int px4_rotors(const usps_quad* q, usps_real F, const usps_real* tau, usps_rotors* out) {
  usps_rotors r;
  int i, status = usps_px4_motors(q, USPS_R(0.), F, tau, r.normalized);
  if (status != USPS_OK) return status;
  for (i = 0; i < USPS_N_ROTORS; ++i) r.thrust[i] = r.normalized[i] * q->rotor_thrust_max;
  status = usps_wrench_of(q, r.thrust, &r.F, r.tau);
  if (status != USPS_OK) return status;
  r.saturated = 0;
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    if (!(r.normalized[i] > 0) || !(r.normalized[i] < 1)) {
      r.saturated = USPS_ALLOC_THRUST_SHIFTED | USPS_ALLOC_ROLL_PITCH_REDUCED;
    }
  }
  *out = r;
  return USPS_OK;
}

/* The wrench a controller output hands to the actuators: thrust_max / torque_max, then the allocation. */
static int command_of(const usps_sim_config* cfg, command* out) {
  const usps_flight* f = &cfg->flight;
  int i;
  out->F = out->c.F;
  if (cfg->thrust_max > 0 && out->F > cfg->thrust_max) out->F = cfg->thrust_max;
  for (i = 0; i < 3; ++i) out->tau[i] = clip(out->c.tau[i], cfg->torque_max[i]);
  if (!f->actuators) return USPS_OK;
  return f->saturation == USPS_SATURATION_PX4 ? px4_rotors(&f->quad, out->F, out->tau, &out->rotors)
                                              : usps_allocate(&f->quad, out->F, out->tau, &out->rotors);
}

/* (31)'s integrator rate of a command: stopped along the axes its limits, thrust_max or the rotors cut. */
static int integrator_rate(const usps_sim_config* cfg, const command* cmd, usps_real* rate) {
  int saturated = cfg->flight.actuators ? cmd->rotors.saturated : 0;
  if (cmd->F < cmd->c.F) saturated |= USPS_ALLOC_THRUST_SHIFTED;
  return usps_integrator_rate(cmd->c.dchibar, cmd->c.limited, saturated, rate);
}

/* The thrust a command hands the plant as the controller knows it: the allocation's with rotors (their lag unseen). */
static usps_real thrust_of(const flight_loop* lp, const command* c) {
  return lp->cfg->flight.actuators ? c->rotors.F : c->F;
}

/* A control tick: measure (state + noise), estimate d, run the controller, queue its command, advance (31)'s
 * integrator once per period as firmware does (usps_integrator_step, with anti-windup), and give the observer the
 * thrust now applied. */
static int tick(flight_loop* lp, int k, usps_real t, usps_real* x) {
  const usps_flight* f = &lp->cfg->flight;
  const usps_external_controller* ext = &lp->cfg->external;
  usps_real F_applied, rate[3];
  int i, status, depth = lp->depth;
  command* cmd = &lp->queue[k % depth];
  usps_real z[4];
  for (i = 0; i < lp->n_plant; ++i) {
    if (lp->noisy && i % 4 == 0) gaussians(lp->noise_key, USPS_CHANNEL_NOISE, (uint64_t)k, i / 4, z);
    lp->measured[i] = lp->noisy ? x[i] + f->noise[i] * z[i % 4] : x[i];
  }
  if (lp->gyro_sampled) {
    for (i = 0; i < 3; ++i) lp->measured[USPS_P_WX + i] = lp->gyro[i];
  }
  swing_seen(lp->cfg, &lp->fc, lp->measured);
  status = ext->step != NULL ? ext->step(ext->ctx, t, f->control_period, lp->measured, x + lp->n_plant, &cmd->c)
                             : flight_controller_step(lp->cfg, &lp->fc, t, f->control_period, lp->measured,
                                                      x + lp->n_plant, &cmd->c);
  if (status == USPS_OK) status = command_of(lp->cfg, cmd);
  if (status != USPS_OK) return status;
  if (k == 0) {
    for (i = 1; i < depth; ++i) lp->queue[i] = lp->queue[0];
  }
  /* the slot after this one holds the command of tick k - delay_periods (or tick 0's) */
  lp->applied = (k + 1) % depth;
  F_applied = thrust_of(lp, &lp->queue[lp->applied]);
  status = ext->step != NULL ? (ext->applied != NULL ? ext->applied(ext->ctx, lp->measured, F_applied) : USPS_OK)
                             : flight_controller_applied(lp->cfg, &lp->fc, lp->measured, F_applied);
  if (status != USPS_OK) return status;
  if (lp->has_payload) return USPS_OK;
  status = integrator_rate(lp->cfg, cmd, rate);
  return status != USPS_OK ? status : usps_integrator_step(x + lp->n_plant, rate, f->control_period, NULL);
}

static int derivative(const flight_loop* lp, usps_real t, const usps_real* x, usps_real* xdot, usps_real* log,
                      int state_columns);

/* Sensor sample j at time t ([sensors]): the plant's specific force (every force in q'', the command applied up to t),
 * the encoder's angles, the load cell's tension and the gyro, each with its noise; then into the EKF. */
static int sense(flight_loop* lp, int j, usps_real t, const usps_real* x) {
  const usps_flight* f = &lp->cfg->flight;
  usps_real xdot[USPS_MAX_EXT], log[USPS_N_LOG], fs[3], z[12];
  const usps_real* arg[3];
  usps_real* res[1];
  usps_sensor_sample s;
  int i, status = derivative(lp, t, x, xdot, log, 0); /* its tension */
  if (status != USPS_OK) return status;
  for (i = 0; i < 3; ++i) gaussians(lp->sensor_key, USPS_CHANNEL_SENSORS, (uint64_t)j, i, z + 4 * i);
  arg[0] = x + USPS_P_PHI;
  arg[1] = xdot + USPS_P_VQX;
  arg[2] = lp->pv;
  res[0] = fs;
  usps_call(usps_imu_specific_force, arg, res);
  for (i = 0; i < 3; ++i) {
    s.f[i] = fs[i] + f->accel_bias[i] + f->accel_noise * z[i];
    s.Theta[i] = x[USPS_P_PHI + i] + f->noise[USPS_P_PHI + i] * z[9 + i];
    lp->gyro[i] = x[USPS_P_WX + i] + f->gyro_noise * z[6 + i];
    s.omega[i] = lp->gyro[i];
  }
  lp->gyro_sampled = 1;
  s.tension = log[USPS_LOG_TENSION] + f->load_cell_noise * z[3];
  for (i = 0; i < 2; ++i) {
    usps_real e = x[USPS_P_G1 + i] + f->encoder_noise * z[4 + i];
    s.encoder[i] = f->encoder_resolution > 0 ? f->encoder_resolution * usps_floor(e / f->encoder_resolution +
                                                                                  USPS_R(0.5))
                                             : e;
  }
  s.F = thrust_of(lp, &lp->queue[lp->applied]);
  return sense_into(lp->cfg, &lp->fc, &s);
}

/* What changes at the start of integration step `step`: the gusts, the sensors (sampled before the tick, which
 * flies on their posterior; at step 0 after it: there is no command before the first) and the controller on a tick. */
static int begin_step(flight_loop* lp, int step, usps_real t, usps_real* x) {
  int status = USPS_OK, sampled = lp->imu_steps > 0 && step % lp->imu_steps == 0;
  if (lp->turbulent && step > 0) {
    gust_advance(&lp->g, lp->wind_key, step);
    gust_wind(&lp->g, lp->cfg->flight.wind_mean, lp->wind);
  }
  if (sampled && step > 0) status = sense(lp, step / lp->imu_steps, t, x);
  if (status == USPS_OK && lp->ticks > 0 && step % lp->ticks == 0) status = tick(lp, step / lp->ticks, t, x);
  return status;
}

/* --- the tether: the paper's angles, or the cable on S^2 with a hybrid slack (derive/tether.py) ---------------- */

/* x' of the angle plants (2), with their drag when it is on; with a payload and T != NULL also the tension at the
 * thrust F R e_z and the cable direction n = (r, r') of the same state, for the log: the logged kernels give the
 * three for about the cost of one (derive/tether.py: logged_plants). */
static void angle_plant(const flight_loop* lp, const usps_real* x, usps_real F, const usps_real* tau, usps_real* xdot,
                        usps_real* T, usps_real* n) {
  const usps_sim_config* cfg = lp->cfg;
  const usps_real* arg[8];
  usps_real* res[3];
  int logged = lp->has_payload && T != NULL;
  arg[0] = x;
  arg[1] = &F;
  arg[2] = tau;
  arg[3] = cfg->d;
  res[0] = xdot;
  res[1] = T;
  res[2] = n;
  if (lp->dragged) {
    arg[4] = lp->wind;
    arg[5] = cfg->flight.drag;
    arg[6] = lp->pv;
    arg[7] = cfg->params.J;
    usps_call(!lp->has_payload ? usps_plant_uav_aero
                               : logged ? usps_plant_payload_aero_logged : usps_plant_payload_aero, arg, res);
  } else {
    arg[4] = lp->pv;
    arg[5] = cfg->params.J;
    usps_call(!lp->has_payload ? usps_plant_uav : logged ? usps_plant_payload_logged : usps_plant_payload, arg, res);
  }
}

/* The S^2 kernels' state (q, r, q', r', Theta, omega) of the extended state: the plant's slots and r, r' at tail. */
static void s2_pack(const flight_loop* lp, const usps_real* x, usps_real* x18) {
  int i;
  for (i = 0; i < 3; ++i) {
    x18[i] = x[USPS_P_QX + i];
    x18[3 + i] = x[lp->tail + i];
    x18[6 + i] = x[USPS_P_VQX + i];
    x18[9 + i] = x[lp->tail + 3 + i];
  }
  for (i = 0; i < 6; ++i) x18[12 + i] = x[USPS_P_PHI + i];
}

/* x' of the S^2 plant (taut or slack as the loop is now) and its tension; the gamma slots do not move (r's chart is
 * put back in them at every accepted state). */
static int s2_plant(const flight_loop* lp, const usps_real* x, usps_real F, const usps_real* tau, usps_real* xdot,
                    usps_real* T) {
  const usps_sim_config* cfg = lp->cfg;
  const usps_real* arg[9];
  usps_real* res[2];
  usps_real x18[18], d18[18], taut = (usps_real)lp->taut;
  int i, k = 0;
  s2_pack(lp, x, x18);
  arg[k++] = x18;
  arg[k++] = &F;
  arg[k++] = tau;
  arg[k++] = cfg->d;
  if (lp->dragged) {
    arg[k++] = lp->wind;
    arg[k++] = cfg->flight.drag;
  }
  arg[k++] = &taut;
  arg[k++] = lp->pv;
  arg[k] = cfg->params.J;
  res[0] = d18;
  res[1] = T;
  usps_call(lp->dragged ? usps_plant_payload_s2_aero : usps_plant_payload_s2, arg, res);
  for (i = 0; i < 3; ++i) {
    xdot[USPS_P_QX + i] = d18[i];
    xdot[lp->tail + i] = d18[3 + i];
    xdot[USPS_P_VQX + i] = d18[6 + i];
    xdot[lp->tail + 3 + i] = d18[9 + i];
  }
  for (i = 0; i < 6; ++i) xdot[USPS_P_PHI + i] = d18[12 + i];
  xdot[USPS_P_G1] = xdot[USPS_P_G2] = xdot[USPS_P_DG1] = xdot[USPS_P_DG2] = USPS_R(0.0);
  return usps_isfinite(*T) ? USPS_OK : USPS_E_NONFINITE;
}

/* The unit direction u of r and its rate (the rate of r / |r|: r' itself on the sphere). */
static usps_real tether_direction(const usps_real* r, const usps_real* dr, usps_real* u) {
  usps_real len = usps_sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]), radial;
  int i;
  for (i = 0; i < 3; ++i) u[i] = r[i] / len;
  radial = u[0] * dr[0] + u[1] * dr[1] + u[2] * dr[2];
  for (i = 0; i < 3; ++i) u[3 + i] = (dr[i] - radial * u[i]) / len;
  return len;
}

/* The gamma slots of an S^2 state: the paper's chart of r's direction (payload below the pole u_y = +-1, where
 * gamma' has no value: 0 there). */
static void tether_chart(const flight_loop* lp, usps_real* x) {
  const usps_real* arg[1];
  usps_real* res[1];
  usps_real u[6], gamma[4];
  (void)tether_direction(x + lp->tail, x + lp->tail + 3, u);
  arg[0] = u;
  res[0] = gamma;
  usps_call(usps_tether_angles, arg, res);
  if (!(u[0] * u[0] + u[2] * u[2] > USPS_R(1e-18))) gamma[2] = gamma[3] = USPS_R(0.0);
  x[USPS_P_G1] = gamma[0];
  x[USPS_P_G2] = gamma[1];
  x[USPS_P_DG1] = gamma[2];
  x[USPS_P_DG2] = gamma[3];
}

/* A taut cable back on the sphere: r normalised and r' made tangent (the projection of the projected RK4), then the
 * chart. */
static void tether_settle(const flight_loop* lp, usps_real* x) {
  usps_real* r = x + lp->tail;
  if (lp->taut) {
    usps_real u[6];
    int i;
    (void)tether_direction(r, r + 3, u);
    for (i = 0; i < 3; ++i) {
      r[i] = u[i];
      r[3 + i] = u[3 + i];
    }
  }
  tether_chart(lp, x);
}

/* (r, r') of the gamma, gamma' slots of a plant state (usps_tether_direction). */
static void direction_of_angles(const usps_real* x, usps_real* n) {
  const usps_real* arg[1];
  usps_real* res[1];
  usps_real gamma[4];
  gamma[0] = x[USPS_P_G1];
  gamma[1] = x[USPS_P_G2];
  gamma[2] = x[USPS_P_DG1];
  gamma[3] = x[USPS_P_DG2];
  arg[0] = gamma;
  res[0] = n;
  usps_call(usps_tether_direction, arg, res);
}

/* The log's payload columns: p, p' and the cable's unit direction (of the angles: n, from their logged plant). */
static void payload_log(const flight_loop* lp, const usps_real* x, usps_real* n, usps_real* log) {
  usps_real len = USPS_R(1.0);
  int i;
  if (lp->s2) {
    len = tether_direction(x + lp->tail, x + lp->tail + 3, n);
    for (i = 0; i < 3; ++i) n[3 + i] = x[lp->tail + 3 + i]; /* r' itself: p' = q' + l r' */
  }
  for (i = 0; i < 3; ++i) {
    log[USPS_LOG_N + i] = n[i];
    log[USPS_LOG_PAYLOAD_POSITION + i] = x[USPS_P_QX + i] + lp->pv[2] * len * n[i];
    log[USPS_LOG_PAYLOAD_VELOCITY + i] = x[USPS_P_VQX + i] + lp->pv[2] * n[3 + i];
  }
}

/* The log's columns no command changes: the reference and the state the controller measured (at a tick; the true
 * one when it runs at every stage). What an environment's observation and reward read. */
static int state_log(const flight_loop* lp, usps_real t, const usps_real* x, usps_real* log, usps_reference* r) {
  int i, status = usps_trajectory_eval(&lp->cfg->traj, t, r);
  if (status != USPS_OK) return status;
  for (i = 0; i < 3; ++i) log[USPS_LOG_QD + i] = r->qd[i];
  for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) {
    log[USPS_LOG_MEASURED + i] = i >= lp->n_plant ? USPS_R(0.0) : lp->ticks > 0 ? lp->measured[i] : x[i];
  }
  return USPS_OK;
}

/* x' of the extended state (plant, chibar, rotor thrusts when they lag) within one integration step; with a log
 * row, its columns of the command too, and with state_columns those no command changes (state_log), which a tick's
 * second first stage already has. x is checked with a log (an accepted state: every state the run takes is one);
 * a stage's x is x0 + c h k of a checked x0 and k, and x' is checked at every stage. */
static int derivative(const flight_loop* lp, usps_real t, const usps_real* x, usps_real* xdot, usps_real* log,
                      int state_columns) {
  const usps_sim_config* cfg = lp->cfg;
  const usps_flight* f = &cfg->flight;
  static const usps_real zero[3] = {USPS_R(0.0), USPS_R(0.0), USPS_R(0.0)};
  command now;
  const command* cmd = &lp->queue[lp->applied];
  const usps_real* dchibar = zero;
  usps_real rate[3];
  usps_real F, tau[3], thrust[USPS_N_ROTORS] = {USPS_R(0.0)}, T = USPS_R(0.0), n[6], xs[USPS_MAX_EXT];
  int i, status;
  if (log != NULL && !usps_all_finite(x, lp->n_ext)) return USPS_E_NONFINITE;
  if (lp->s2 && (lp->ticks == 0 || log != NULL)) { /* the controller or the log reads the gamma slots: r's now */
    for (i = 0; i < lp->n_ext; ++i) xs[i] = x[i];
    tether_chart(lp, xs);
    x = xs;
  }
  if (lp->ticks == 0) { /* continuous: the controller at every stage, on the true state */
    status = controller_at(lp, t, x, x + lp->n_plant, &now);
    if (status != USPS_OK) return status;
    cmd = &now;
    if (!lp->has_payload) {
      status = integrator_rate(cfg, &now, rate);
      if (status != USPS_OK) return status;
      dchibar = rate;
    }
  }
  F = cmd->F;
  for (i = 0; i < 3; ++i) tau[i] = cmd->tau[i];
  if (f->actuators) {
    for (i = 0; i < USPS_N_ROTORS; ++i) {
      thrust[i] = lp->lag ? x[lp->n_x + i] : cmd->rotors.thrust[i];
      if (lp->lag) xdot[lp->n_x + i] = (cmd->rotors.thrust[i] - thrust[i]) / f->motor_time_constant;
    }
    status = usps_wrench_of(&f->quad, thrust, &F, tau);
    if (status != USPS_OK) return status;
  }
  if (lp->s2) {
    status = s2_plant(lp, x, F, tau, xdot, &T);
    if (status != USPS_OK) return status;
  } else {
    angle_plant(lp, x, F, tau, xdot, log != NULL ? &T : NULL, n);
  }
  for (i = 0; i < 3; ++i) xdot[lp->n_plant + i] = dchibar[i];
  for (i = 0; i < lp->n_ext; ++i) {
    if (!usps_isfinite(xdot[i])) return USPS_E_NONFINITE;
  }
  if (log != NULL) {
    usps_reference ref;
    status = state_columns ? state_log(lp, t, x, log, &ref) : USPS_OK;
    if (status != USPS_OK) return status;
    for (i = 0; i < 3; ++i) {
      log[USPS_LOG_FC + i] = cmd->c.Fc[i];
      log[USPS_LOG_THETA_C + i] = cmd->c.theta_c[i];
      log[USPS_LOG_DTHETA_C + i] = cmd->c.dtheta_c[i];
      log[USPS_LOG_DDTHETA_C + i] = cmd->c.ddtheta_c[i];
      log[USPS_LOG_TAU_HAT + i] = cmd->c.tau_hat[i];
      log[USPS_LOG_TAU + i] = tau[i];
      log[USPS_LOG_WIND + i] = lp->wind[i];
    }
    for (i = 0; i < USPS_N_ROTORS; ++i) log[USPS_LOG_ROTOR + i] = f->actuators ? thrust[i] : USPS_R(0.0);
    log[USPS_LOG_F] = F;
    log[USPS_LOG_LIMITED] = cmd->c.limited;
    {
      const usps_swing_ekf* e = &lp->fc.ekf;
      int on = f->swing_ekf != 0;
      for (i = 0; i < 4; ++i) log[USPS_LOG_EST + i] = on ? e->x[i] : USPS_R(0.0);
      for (i = 0; i < USPS_N_SWING_COV; ++i) log[USPS_LOG_COV + i] = on ? e->P[i] : USPS_R(0.0);
      for (i = 0; i < 3; ++i) log[USPS_LOG_INNOVATION + i] = on ? e->y[i] : USPS_R(0.0);
      log[USPS_LOG_NIS] = on ? e->nis : USPS_R(0.0);
      log[USPS_LOG_NIS_DOF] = on ? (usps_real)e->ny : USPS_R(0.0);
      log[USPS_LOG_GATED] = on ? (usps_real)e->gated : USPS_R(0.0);
    }
    log[USPS_LOG_TENSION] = USPS_R(0.0);
    for (i = 0; i < 3; ++i) {
      log[USPS_LOG_PAYLOAD_POSITION + i] = USPS_R(0.0);
      log[USPS_LOG_PAYLOAD_VELOCITY + i] = USPS_R(0.0);
      log[USPS_LOG_N + i] = USPS_R(0.0);
    }
    log[USPS_LOG_TAUT] = lp->has_payload ? (usps_real)lp->taut : USPS_R(0.0);
    log[USPS_LOG_TETHER_EVENTS] = (usps_real)lp->n_events;
    if (lp->has_payload) {
      payload_log(lp, x, n, log);
      log[USPS_LOG_TENSION] = T;
    }
  }
  return USPS_OK;
}

/* The one RK4 driver: the paper's ideal loop is this loop with every part of the flight-like loop off. */
static void stats_init(run_stats* st, usps_real settle_tol);

static int first_stage(flight_loop* lp, usps_real t, usps_real* x, usps_real* k1, usps_real* aux, int state_columns);

/* The run's start at t = 0: the first tick, the rotors' initial thrust when they lag, the first stage. */
static int run_start(run_state* r, const usps_sim_config* cfg, uint64_t stream, const usps_real* x, usps_real dt,
                     usps_tether_event* events, int capacity) {
  flight_loop* lp = &r->lp;
  int i, status;
  if (!usps_isfinite(dt) || !(dt > 0)) return USPS_E_CONFIG;
  status = usps_sim_check(cfg);
  if (status != USPS_OK) return status;
  status = loop_init(lp, cfg, stream, dt);
  if (status != USPS_OK) return status;
  lp->events = events;
  lp->event_capacity = events != NULL && capacity > 0 ? capacity : 0;
  r->dt = dt;
  r->step = 0;
  r->status = USPS_OK;
  r->pending = 0;
  for (i = 0; i < lp->n_x; ++i) r->xe[i] = x[i];
  if (lp->s2) { /* r, r' of the initial gamma, gamma' */
    if (!usps_all_finite(x, lp->n_x)) return USPS_E_NONFINITE;
    direction_of_angles(x, r->xe + lp->tail);
  }
  status = begin_step(lp, 0, USPS_R(0.0), r->xe);
  if (status == USPS_OK && lp->lag) { /* the rotors start at the allocation of the first command */
    command first;
    if (lp->ticks == 0) status = controller_at(lp, USPS_R(0.0), r->xe, r->xe + lp->n_plant, &first);
    else first = r->lp.queue[r->lp.applied];
    for (i = 0; i < USPS_N_ROTORS; ++i) r->xe[lp->n_x + i] = first.rotors.thrust[i];
  }
  if (status == USPS_OK && lp->imu_steps > 0) status = sense(lp, 0, USPS_R(0.0), r->xe);
  if (status == USPS_OK) status = first_stage(lp, USPS_R(0.0), r->xe, r->k1, r->aux, 1);
  if (status == USPS_OK) status = observe(cfg, lp->has_payload, USPS_R(0.0), r->xe, r->aux, &r->st, 1);
  return status;
}

/* One RK4 step of h from x0 at time t, whose first stage k1 is known; out (not x0) holds the stages' states. */
static int rk4(const flight_loop* lp, usps_real t, const usps_real* x0, const usps_real* k1, usps_real h,
               usps_real* out) {
  usps_real k2[USPS_MAX_EXT], k3[USPS_MAX_EXT], k4[USPS_MAX_EXT];
  int i, n = lp->n_ext, status;
  axpy(out, x0, USPS_R(0.5) * h, k1, n);
  status = derivative(lp, t + USPS_R(0.5) * h, out, k2, NULL, 0);
  if (status != USPS_OK) return status;
  axpy(out, x0, USPS_R(0.5) * h, k2, n);
  status = derivative(lp, t + USPS_R(0.5) * h, out, k3, NULL, 0);
  if (status != USPS_OK) return status;
  axpy(out, x0, h, k3, n);
  status = derivative(lp, t + h, out, k4, NULL, 0);
  if (status != USPS_OK) return status;
  for (i = 0; i < n; ++i) out[i] = x0[i] + h / USPS_R(6.0) * (k1[i] + USPS_R(2.0) * (k2[i] + k3[i]) + k4[i]);
  return USPS_OK;
}

static void record_event(flight_loop* lp, usps_real t, int kind, usps_real energy_lost) {
  if (lp->n_events < lp->event_capacity) {
    usps_tether_event* e = &lp->events[lp->n_events];
    e->t = t;
    e->kind = kind;
    e->energy_lost = energy_lost;
  }
  lp->n_events += 1;
}

/* Whether a hybrid tether is past its next event at x: a taut cable's tension at or below zero (under the command
 * of the step), a slack cable beyond its length. */
static int past_event(const flight_loop* lp, usps_real t, const usps_real* x, int* past) {
  const usps_real* r = x + lp->tail;
  if (lp->taut) {
    usps_real xdot[USPS_MAX_EXT], log[USPS_N_LOG];
    int status = derivative(lp, t, x, xdot, log, 0);
    *past = !(log[USPS_LOG_TENSION] > 0);
    return status;
  }
  *past = r[0] * r[0] + r[1] * r[1] + r[2] * r[2] > USPS_R(1.0) + USPS_TETHER_ROUNDING;
  return USPS_OK;
}

/* The switch at an event: slack at zero tension; at |r| = 1 the inelastic impulse (usps_tether_retaut), after which
 * the cable holds if it pulls. */
static int tether_switch(flight_loop* lp, usps_real t, usps_real* x) {
  if (lp->taut) {
    lp->taut = 0;
    record_event(lp, t, USPS_EVENT_SLACK, USPS_R(0.0));
    return USPS_OK;
  }
  {
    const usps_real* arg[2];
    usps_real* res[2];
    usps_real x12[12], lost, u[6];
    int i, past, status;
    (void)tether_direction(x + lp->tail, x + lp->tail + 3, u);
    for (i = 0; i < 3; ++i) {
      x[lp->tail + i] = u[i];
      x12[i] = x[USPS_P_QX + i];
      x12[3 + i] = u[i];
      x12[6 + i] = x[USPS_P_VQX + i];
      x12[9 + i] = x[lp->tail + 3 + i];
    }
    arg[0] = x12;
    arg[1] = lp->pv;
    res[0] = x12;
    res[1] = &lost;
    usps_call(usps_tether_retaut, arg, res);
    for (i = 0; i < 3; ++i) {
      x[USPS_P_VQX + i] = x12[6 + i];
      x[lp->tail + 3 + i] = x12[9 + i];
    }
    record_event(lp, t, USPS_EVENT_TAUT, lost);
    lp->taut = 1;
    status = past_event(lp, t, x, &past);
    if (status != USPS_OK) return status;
    if (past) { /* it does not pull: slack again at once */
      lp->taut = 0;
      record_event(lp, t, USPS_EVENT_SLACK, USPS_R(0.0));
    }
  }
  return USPS_OK;
}

/* One step of h from x0 (first stage k1) of a hybrid tether: each event inside it located by bisection to
 * USPS_EVENT_TIME_TOL on the RK4 step from the piece's start, switched, and the rest of the step integrated from it. */
static int hybrid_step(flight_loop* lp, usps_real t, const usps_real* x0, const usps_real* k1, usps_real h,
                       usps_real* out) {
  usps_real xs[USPS_MAX_EXT], ks[USPS_MAX_EXT];
  int i, events, past, status = rk4(lp, t, x0, k1, h, out);
  for (i = 0; i < lp->n_ext; ++i) {
    xs[i] = x0[i];
    ks[i] = k1[i];
  }
  for (events = 0; status == USPS_OK && events < 8; ++events) {
    usps_real lo = USPS_R(0.0), hi = h;
    int iter;
    status = past_event(lp, t + h, out, &past);
    if (status != USPS_OK || !past) break;
    for (iter = 0; iter < 64 && hi - lo > USPS_EVENT_TIME_TOL; ++iter) {
      usps_real mid = USPS_R(0.5) * (lo + hi);
      status = rk4(lp, t, xs, ks, mid, out);
      if (status == USPS_OK) status = past_event(lp, t + mid, out, &past);
      if (status != USPS_OK) return status;
      if (past) hi = mid; else lo = mid;
    }
    status = rk4(lp, t, xs, ks, hi, out);
    if (status != USPS_OK) return status;
    for (i = 0; i < lp->n_ext; ++i) xs[i] = out[i];
    status = tether_switch(lp, t + hi, xs);
    if (status != USPS_OK) return status;
    tether_settle(lp, xs);
    t += hi;
    h -= hi;
    status = derivative(lp, t, xs, ks, NULL, 0);
    if (status == USPS_OK) status = h > 0 ? rk4(lp, t, xs, ks, h, out) : USPS_OK;
    if (status == USPS_OK && !(h > 0)) {
      for (i = 0; i < lp->n_ext; ++i) out[i] = xs[i];
    }
  }
  return status;
}

/* The first stage at an accepted state (after the tick: its command); a hybrid tether that stops pulling when the
 * tick's command changes goes slack there. state_columns = 0: aux holds this state's command-free columns already
 * (a command given at the tick: pending_log or the first stage it replaces wrote them). */
static int first_stage(flight_loop* lp, usps_real t, usps_real* x, usps_real* k1, usps_real* aux, int state_columns) {
  int status;
  if (lp->s2) tether_settle(lp, x);
  status = derivative(lp, t, x, k1, aux, state_columns);
  if (status == USPS_OK && lp->hybrid && lp->taut && !(aux[USPS_LOG_TENSION] > 0)) {
    lp->taut = 0;
    record_event(lp, t, USPS_EVENT_SLACK, USPS_R(0.0));
    status = derivative(lp, t, x, k1, aux, 0);
  }
  return status;
}

/* The log row of a tick's state before its command: the command-free columns (state_log), the rest as the last
 * first stage left it; the state checked as the first stage would. ref: the reference there, for the observation. */
static int pending_log(const flight_loop* lp, usps_real t, const usps_real* x, usps_real* aux, usps_reference* ref) {
  return usps_all_finite(x, lp->n_ext) ? state_log(lp, t, x, aux, ref) : USPS_E_NONFINITE;
}

/* One RK4 step (with the hybrid tether's events inside it), then the next step's gusts, tick and first stage, which
 * validates the new state; on error the run is left at its last valid state (a hybrid tether's mode and events
 * too: they are restored). wait: a step that ends at a tick whose command the caller replaces next
 * (usps_env_step) leaves the first stage to run_command, which needs it under that command, and marks it pending. */
static int run_step(run_state* r, int wait) {
  flight_loop* lp = &r->lp;
  usps_real* xt = r->xt;
  const usps_real dt = r->dt;
  usps_real t = (usps_real)r->step * dt;
  int i, n = lp->n_ext, status, taut = lp->taut, n_events = lp->n_events;
  wait = wait && lp->ticks > 0 && (r->step + 1) % lp->ticks == 0;
  status = lp->hybrid ? hybrid_step(lp, t, r->xe, r->k1, dt, xt) : rk4(lp, t, r->xe, r->k1, dt, xt);
  if (status == USPS_OK && lp->s2) tether_settle(lp, xt);
  t = (usps_real)(r->step + 1) * dt;
  if (status == USPS_OK) status = begin_step(lp, r->step + 1, t, xt);
  if (status == USPS_OK) {
    status = wait ? pending_log(lp, t, xt, r->aux, &r->ref) : first_stage(lp, t, xt, r->k1, r->aux, 1);
  }
  if (status == USPS_OK) status = observe(lp->cfg, lp->has_payload, t, xt, r->aux, &r->st, !wait);
  if (status != USPS_OK) {
    lp->taut = taut;
    lp->n_events = n_events;
    return status;
  }
  for (i = 0; i < n; ++i) r->xe[i] = xt[i];
  r->step += 1;
  r->pending = wait;
  return USPS_OK;
}

/* A pending first stage computed under the tick's own command, as a step that did not wait computes it. */
static int run_settle_pending(run_state* r) {
  int status;
  if (!r->pending || r->status != USPS_OK) return r->status;
  status = first_stage(&r->lp, (usps_real)r->step * r->dt, r->xe, r->k1, r->aux, 0);
  if (status == USPS_OK) status = observe_tension(r->lp.cfg, r->lp.has_payload, r->aux, &r->st);
  r->pending = 0;
  return status;
}

static void log_sample(const run_state* r, int sample, usps_real* x_log, usps_real* aux_log) {
  int i, n_x = r->lp.n_x;
  if (x_log != NULL) for (i = 0; i < n_x; ++i) x_log[sample * n_x + i] = r->xe[i];
  if (aux_log != NULL) for (i = 0; i < USPS_N_LOG; ++i) aux_log[sample * USPS_N_LOG + i] = r->aux[i];
}

static int integrate(const usps_sim_config* cfg, uint64_t stream, usps_real* x, usps_real dt, int n_steps, int every,
                     usps_real* x_log, usps_real* aux_log, int* n_samples, int* stop_step, run_stats* st,
                     usps_tether_event* events, int capacity, int* n_events) {
  run_state r;
  int i, status;
  *n_samples = 0;
  *stop_step = 0;
  if (n_steps < 0 || every < 1) return USPS_E_CONFIG;
  r.st = *st;
  r.lp.n_events = 0;
  status = run_start(&r, cfg, stream, x, dt, events, capacity);
  *st = r.st;
  if (n_events != NULL) *n_events = r.lp.n_events;
  if (status != USPS_OK) return status;
  for (i = 0; i < r.lp.n_x; ++i) x[i] = r.xe[i];
  log_sample(&r, 0, x_log, aux_log);
  *n_samples = 1;
  while (r.step < n_steps) {
    *stop_step = r.step;
    status = run_step(&r, 0);
    *st = r.st;
    if (n_events != NULL) *n_events = r.lp.n_events;
    if (status != USPS_OK) return status;
    for (i = 0; i < r.lp.n_x; ++i) x[i] = r.xe[i];
    if (r.step % every == 0) log_sample(&r, (*n_samples)++, x_log, aux_log);
  }
  *stop_step = n_steps;
  return USPS_OK;
}

/* --- a run stepped by its caller (usps_sim.h: usps_sim_start, usps_sim_advance) --------------------------- */

/* A run usps_sim_start began (a zeroed usps_sim_state is none). Callers step their runs where they are. */
static int run_started(const run_state* r) {
  return r->lp.cfg != NULL && r->lp.depth >= 1 && r->lp.depth <= USPS_MAX_DELAY + 1;
}

/* The bytes of a run in use: the queue's slots past its delay's are never read. */
static size_t run_size(int depth) {
  return offsetof(run_state, lp.queue) + (size_t)depth * sizeof(command);
}

int usps_sim_start(usps_sim_state* s, const usps_sim_config* cfg, const usps_real* x0, usps_real dt) {
  run_state r;
  int status;
  if (s == NULL || cfg == NULL || x0 == NULL) return USPS_E_NULL;
  if (usps_sim_state_size(cfg->gains.controller) < 0) return USPS_E_CONFIG;
  stats_init(&r.st, USPS_R(0.0));
  status = run_start(&r, cfg, cfg->flight.stream, x0, dt, NULL, 0);
  if (status != USPS_OK) return status; /* s is left as it was */
  memcpy(s, &r, run_size(r.lp.depth));
  return USPS_OK;
}

int usps_sim_advance(usps_sim_state* r, int n_steps, usps_real* x, usps_real* aux, usps_real* t) {
  int i, k;
  if (r == NULL) return USPS_E_NULL;
  if (n_steps < 0) return USPS_E_CONFIG;
  if (!run_started(r)) return USPS_E_CONFIG;
  r->status = run_settle_pending(r);
  for (k = 0; k < n_steps && r->status == USPS_OK; ++k) r->status = run_step(r, 0);
  if (x != NULL) for (i = 0; i < r->lp.n_x; ++i) x[i] = r->xe[i];
  if (aux != NULL) for (i = 0; i < USPS_N_LOG; ++i) aux[i] = r->aux[i];
  if (t != NULL) *t = (usps_real)r->step * r->dt;
  return r->status;
}

/* The command of the run's current control tick replaced before it acts (usps_sim.h). */
static int run_command(run_state* r, int mode, const usps_real* u) {
  flight_loop* lp = &r->lp;
  const usps_flight* f = &lp->cfg->flight;
  int i, k, status, depth = lp->depth;
  command* next;
  if (lp->ticks == 0 || r->step % lp->ticks != 0) return USPS_E_CONFIG;
  for (i = 0; i < (mode == USPS_COMMAND_ROTORS ? USPS_N_ROTORS : 4); ++i) {
    if (!usps_isfinite(u[i])) return USPS_E_NONFINITE;
  }
  k = r->step / lp->ticks;
  next = &lp->queue[k % depth]; /* edited where it is: a refusal below ends the run (usps_sim_command: its copy) */
  switch (mode) {
    case USPS_COMMAND_WRENCH:
    case USPS_COMMAND_RESIDUAL:
      next->c.F = mode == USPS_COMMAND_WRENCH ? u[0] : next->c.F + u[0];
      for (i = 0; i < 3; ++i) next->c.tau[i] = mode == USPS_COMMAND_WRENCH ? u[1 + i] : next->c.tau[i] + u[1 + i];
      if (next->c.F < 0) next->c.F = USPS_R(0.0); /* rotors push */
      break;
    case USPS_COMMAND_ROTORS:
      if (!f->actuators) return USPS_E_CONFIG;
      for (i = 0; i < USPS_N_ROTORS; ++i) {
        if (!(u[i] >= 0) || !(u[i] <= f->quad.rotor_thrust_max)) return USPS_E_CONFIG;
      }
      status = usps_wrench_of(&f->quad, u, &next->c.F, next->c.tau);
      if (status != USPS_OK) return status;
      break;
    default:
      return USPS_E_CONFIG;
  }
  status = command_of(lp->cfg, next);
  if (status != USPS_OK) return status;
  if (k == 0) {
    for (i = 1; i < depth; ++i) lp->queue[i] = *next;
    if (lp->lag) for (i = 0; i < USPS_N_ROTORS; ++i) r->xe[lp->n_x + i] = next->rotors.thrust[i];
  }
  status = first_stage(lp, (usps_real)r->step * r->dt, r->xe, r->k1, r->aux, 0);
  if (status == USPS_OK) r->pending = 0;
  return status;
}

int usps_sim_command(usps_sim_state* s, int mode, const usps_real* u) {
  run_state r;
  int status;
  if (s == NULL || u == NULL) return USPS_E_NULL;
  if (!run_started(s)) return USPS_E_CONFIG;
  if (s->status != USPS_OK) return s->status;
  memcpy(&r, s, run_size(s->lp.depth)); /* a refused command leaves the run as it was */
  status = run_command(&r, mode, u);
  if (status == USPS_OK) memcpy(s, &r, run_size(r.lp.depth));
  return status;
}

int usps_sim_hold(void* ctx, usps_real t, usps_real h, const usps_real* x_measured, const usps_real* chibar,
                  usps_control* out) {
  (void)t;
  (void)h;
  (void)x_measured;
  (void)chibar;
  if (ctx != NULL) {
    *out = *(const usps_control*)ctx;
  } else {
    memset(out, 0, sizeof *out); /* IEEE 754: all-zero bits are 0.0 */
  }
  return USPS_OK;
}

/* What an agent sees of run r after its tick (usps.gym): the measured plant state, q - q_d, q' - q_d'. */
static int env_observe(const run_state* r, float* obs) { /* float: what learners take */
  const flight_loop* lp = &r->lp;
  usps_reference now;
  const usps_reference* ref = &r->ref; /* a pending run's: its step's, which pending_log evaluated */
  int i, v = lp->has_payload ? USPS_P_VQX : USPS_U_VQX;
  if (!r->pending) {
    int status = usps_trajectory_eval(&lp->cfg->traj, (usps_real)r->step * r->dt, &now);
    if (status != USPS_OK) return status;
    ref = &now;
  }
  for (i = 0; i < lp->n_plant; ++i) obs[i] = (float)r->aux[USPS_LOG_MEASURED + i];
  for (i = 0; i < 3; ++i) {
    obs[lp->n_plant + i] = (float)(r->aux[USPS_LOG_MEASURED + i] - ref->qd[i]);
    obs[lp->n_plant + 3 + i] = (float)(r->aux[USPS_LOG_MEASURED + v + i] - ref->dqd[i]);
  }
  return USPS_OK;
}

/* The reward of usps.gym (docs/gym.md) on the true state: alive - tracking |p - p_d| - swing |gamma|^2 - effort
 * |a - a_hover|^2, p the payload (p_d = q_d - l e_z) or the UAV. */
static usps_real env_reward(const run_state* r, const usps_env* e, const usps_real* a) {
  const usps_real* x = r->xe;
  usps_real err[3], effort = USPS_R(0.0), swing = USPS_R(0.0);
  int i;
  for (i = 0; i < 3; ++i) err[i] = x[i] - r->aux[USPS_LOG_QD + i];
  if (r->lp.has_payload) {
    usps_real l = r->lp.cfg->params.l, g1 = x[USPS_P_G1], g2 = x[USPS_P_G2];
    err[0] += l * usps_sin(g1) * usps_cos(g2);
    err[1] += l * usps_sin(g2);
    err[2] += l - l * usps_cos(g1) * usps_cos(g2);
    swing = g1 * g1 + g2 * g2;
  }
  for (i = 0; i < 4; ++i) effort += (a[i] - e->a_hover[i]) * (a[i] - e->a_hover[i]);
  return e->weights[0] - e->weights[1] * usps_sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2]) -
         e->weights[2] * swing - e->weights[3] * effort;
}

int usps_env_observe(const usps_sim_state* r, float* obs, int n_obs) {
  if (r == NULL || obs == NULL) return USPS_E_NULL;
  if (!run_started(r) || r->lp.n_plant + 6 != n_obs) return USPS_E_CONFIG;
  return env_observe(r, obs);
}

int usps_env_step(usps_sim_state* s, int n, const usps_env* e, const usps_real* action, float* obs, int n_obs,
                  usps_real* reward, int* status, int* truncated, usps_real* t) {
  usps_real a[4], u[4];
  int i, j, k;
  if (s == NULL || e == NULL || action == NULL || obs == NULL || reward == NULL || status == NULL ||
      truncated == NULL) {
    return USPS_E_NULL;
  }
  if (n < 0 || e->ticks < 1 || !(e->duration > 0)) return USPS_E_CONFIG;
  for (j = 0; j < n; ++j) {
    run_state* r = &s[j];
    if (status[j] < 0) continue; /* the caller's: leave this run alone */
    if (!run_started(r) || r->lp.n_plant + 6 != n_obs) {
      status[j] = USPS_E_CONFIG;
      continue;
    }
    for (i = 0; i < 4; ++i) {
      usps_real v = action[4 * j + i];
      a[i] = v < USPS_R(-1.0) ? USPS_R(-1.0) : v > USPS_R(1.0) ? USPS_R(1.0) : v; /* NaN stays NaN: refused */
      u[i] = a[i] * e->scale[i] + e->offset[i];
    }
    if (r->status == USPS_OK) {
      int refused = run_command(r, e->mode, u);
      if (refused != USPS_OK) r->status = refused;
    }
    /* the tension is the action's: the tick's own command never acts */
    if (r->status == USPS_OK) r->status = observe_tension(r->lp.cfg, r->lp.has_payload, r->aux, &r->st);
    for (k = 0; k < e->ticks && r->status == USPS_OK; ++k) r->status = run_step(r, k + 1 == e->ticks);
    if (env_observe(r, obs + (size_t)j * (size_t)n_obs) != USPS_OK && r->status == USPS_OK) r->status = USPS_E_CONFIG;
    reward[j] = env_reward(r, e, a);
    status[j] = r->status;
    truncated[j] = r->status == USPS_OK && (usps_real)r->step * r->dt >= e->duration - USPS_R(0.5) * e->period;
    if (t != NULL) t[j] = (usps_real)r->step * r->dt;
  }
  return USPS_OK;
}

/* The paper's ideal loop's x' (no part of the flight-like loop on), through the one state derivative. */
int usps_sim_derivative(const usps_sim_config* cfg, usps_real t, const usps_real* x, usps_real* xdot, usps_real* log) {
  flight_loop lp;
  int status = usps_sim_check(cfg);
  if (status == USPS_OK && flight_active(&cfg->flight)) status = USPS_E_CONFIG;
  if (status == USPS_OK && (x == NULL || xdot == NULL)) status = USPS_E_NULL;
  if (status == USPS_OK) status = loop_init(&lp, cfg, 0, USPS_R(1.0)); /* no tick: dt is not used */
  if (status == USPS_OK && !usps_all_finite(x, lp.n_ext)) status = USPS_E_NONFINITE;
  return status != USPS_OK ? status : derivative(&lp, t, x, xdot, log, 1);
}

static void stats_init(run_stats* st, usps_real settle_tol) {
  st->max_swing = USPS_R(0.0);
  st->min_tension = USPS_R(1e30);
  st->t_settle = USPS_R(0.0);
  st->settle_tol = settle_tol;
}

int usps_sim_run(const usps_sim_config* cfg, const usps_real* x0, usps_real dt, int n_steps, int every,
                 usps_real* x_log, usps_real* aux_log, int* n_samples, int* stop_step) {
  return usps_sim_run_events(cfg, x0, dt, n_steps, every, x_log, aux_log, n_samples, stop_step, NULL, 0, NULL);
}

int usps_sim_run_events(const usps_sim_config* cfg, const usps_real* x0, usps_real dt, int n_steps, int every,
                        usps_real* x_log, usps_real* aux_log, int* n_samples, int* stop_step,
                        usps_tether_event* events, int capacity, int* n_events) {
  usps_real x[USPS_MAX_STATE];
  run_stats st;
  int i, n;
  if (n_events != NULL) *n_events = 0;
  if (cfg == NULL || x0 == NULL || n_samples == NULL || stop_step == NULL) return USPS_E_NULL;
  if (capacity < 0 || (capacity > 0 && events == NULL)) return USPS_E_CONFIG;
  n = usps_sim_state_size(cfg->gains.controller);
  *n_samples = 0;
  *stop_step = 0;
  if (n < 0) return USPS_E_CONFIG;
  for (i = 0; i < n; ++i) x[i] = x0[i];
  stats_init(&st, USPS_R(0.0));
  return integrate(cfg, cfg->flight.stream, x, dt, n_steps, every, x_log, aux_log, n_samples, stop_step, &st, events,
                   capacity, n_events);
}

int usps_sim_batch(const usps_sim_config* cfg, int n_cfg, const usps_real* x0, int n_runs, usps_real dt, int n_steps,
                   usps_real settle_tol, usps_real* x_final, int* status, int* stop_step, usps_real* max_swing,
                   usps_real* min_tension, usps_real* t_settle) {
  int run, i, n;
  if (cfg == NULL || x0 == NULL || x_final == NULL) return USPS_E_NULL;
  if (n_runs < 0 || !(n_cfg == 1 || n_cfg == n_runs)) return USPS_E_CONFIG;
  n = usps_sim_state_size(cfg[0].gains.controller);
  if (n < 0) return USPS_E_CONFIG;
  for (run = 0; run < n_runs; ++run) {
    const usps_sim_config* c = &cfg[n_cfg == 1 ? 0 : run];
    usps_real* x = x_final + run * n;
    run_stats st;
    int n_samples, stop, s;
    if (usps_sim_state_size(c->gains.controller) != n) return USPS_E_CONFIG;
    for (i = 0; i < n; ++i) x[i] = x0[run * n + i];
    stats_init(&st, settle_tol);
    s = integrate(c, c->flight.stream + (uint64_t)run, x, dt, n_steps, 1 << 30, NULL, NULL, &n_samples, &stop, &st,
                  NULL, 0, NULL);
    if (s != USPS_OK) st.t_settle = (usps_real)stop * dt;
    if (status != NULL) status[run] = s;
    if (stop_step != NULL) stop_step[run] = stop;
    if (max_swing != NULL) max_swing[run] = st.max_swing;
    if (min_tension != NULL) min_tension[run] = st.min_tension;
    if (t_settle != NULL) t_settle[run] = st.t_settle;
  }
  return USPS_OK;
}
