/* The estimators the flight-like loop runs once per tick: the disturbance observer and the command filter,
 * around their generated kernels (derive/estimators.py). Hand-written runtime: derive copies it into generated/. */
#include "usps_estimators.h"
#include "usps_controller.h"
#include "usps_dynamics.h"
#include "usps_runtime.h"

#include <stddef.h>

static int period_check(usps_real h, usps_real bandwidth) {
  if (!usps_isfinite(h) || !usps_isfinite(bandwidth)) return USPS_E_NONFINITE;
  return h > 0 && bandwidth > 0 ? USPS_OK : USPS_E_CONFIG;
}

void usps_observer_reset(usps_observer* o) {
  int i;
  if (o == NULL) return;
  for (i = 0; i < 3; ++i) {
    o->dhat[i] = USPS_R(0.0);
    o->v_prev[i] = USPS_R(0.0);
    o->a_prev[i] = USPS_R(0.0);
  }
  o->primed = 0;
}

int usps_observer_update(usps_observer* o, const usps_real* v, usps_real h, usps_real bandwidth) {
  usps_real next[3];
  const usps_real* arg[6];
  usps_real* res[1];
  int i, status = period_check(h, bandwidth);
  if (o == NULL || v == NULL) return USPS_E_NULL;
  if (status != USPS_OK) return status;
  if (!usps_all_finite(v, 3) || !usps_all_finite(o->dhat, 3) || !usps_all_finite(o->v_prev, 3) ||
      !usps_all_finite(o->a_prev, 3)) {
    return USPS_E_NONFINITE;
  }
  if (!o->primed) return USPS_OK;
  arg[0] = v;
  arg[1] = o->v_prev;
  arg[2] = o->a_prev;
  arg[3] = o->dhat;
  arg[4] = &h;
  arg[5] = &bandwidth;
  res[0] = next;
  usps_call(usps_dob_update, arg, res);
  if (!usps_all_finite(next, 3)) return USPS_E_NONFINITE;
  for (i = 0; i < 3; ++i) o->dhat[i] = next[i];
  return USPS_OK;
}

int usps_observer_predict(usps_observer* o, const usps_params* p, int with_payload, const usps_real* x, usps_real F) {
  usps_real pv[USPS_N_PARAMS], a[3];
  const usps_real* arg[3];
  usps_real* res[1];
  int i, n = with_payload ? USPS_N_PAYLOAD_STATE : USPS_N_UAV_STATE, v = with_payload ? USPS_P_VQX : USPS_U_VQX;
  int status = usps_params_check(p, with_payload);
  if (o == NULL || x == NULL) return USPS_E_NULL;
  if (status != USPS_OK) return status;
  if (!usps_all_finite(x, n) || !usps_isfinite(F)) return USPS_E_NONFINITE;
  USPS_PARAMS_PACK(pv, p);
  arg[0] = x;
  arg[1] = &F;
  arg[2] = pv;
  res[0] = a;
  usps_call(with_payload ? usps_model_accel_payload : usps_model_accel_uav, arg, res);
  if (!usps_all_finite(a, 3)) return USPS_E_NONFINITE;
  for (i = 0; i < 3; ++i) {
    o->v_prev[i] = x[v + i];
    o->a_prev[i] = a[i];
  }
  o->primed = 1;
  return USPS_OK;
}

void usps_command_filter_reset(usps_command_filter* f) {
  int i;
  if (f == NULL) return;
  for (i = 0; i < 3; ++i) {
    f->theta[i] = USPS_R(0.0);
    f->rate[i] = USPS_R(0.0);
    f->input[i] = USPS_R(0.0);
  }
  f->primed = 0;
}

int usps_command_filter_step(usps_command_filter* f, usps_command* cmd, usps_real h, usps_real bandwidth) {
  usps_real theta[3], rate[3], accel[3];
  const usps_real* arg[6];
  usps_real* res[3];
  int i, status = period_check(h, bandwidth);
  if (f == NULL || cmd == NULL) return USPS_E_NULL;
  if (status != USPS_OK) return status;
  if (!usps_all_finite(cmd->theta_c, 3) || !usps_all_finite(f->theta, 3) || !usps_all_finite(f->rate, 3) ||
      !usps_all_finite(f->input, 3)) {
    return USPS_E_NONFINITE;
  }
  if (!f->primed) {
    for (i = 0; i < 3; ++i) {
      theta[i] = cmd->theta_c[i];
      rate[i] = USPS_R(0.0);
      accel[i] = USPS_R(0.0);
    }
  } else {
    arg[0] = f->theta;
    arg[1] = f->rate;
    arg[2] = f->input;
    arg[3] = cmd->theta_c;
    arg[4] = &h;
    arg[5] = &bandwidth;
    res[0] = theta;
    res[1] = rate;
    res[2] = accel;
    usps_call(usps_cmdfilter_step, arg, res);
    if (!usps_all_finite(theta, 3) || !usps_all_finite(rate, 3) || !usps_all_finite(accel, 3)) {
      return USPS_E_NONFINITE;
    }
  }
  for (i = 0; i < 3; ++i) {
    f->theta[i] = theta[i];
    f->rate[i] = rate[i];
    f->input[i] = cmd->theta_c[i];
    cmd->theta_c[i] = theta[i];
    cmd->dtheta_c[i] = rate[i];
    cmd->ddtheta_c[i] = accel[i];
  }
  f->primed = 1;
  return USPS_OK;
}

/* --- the swing-state EKF (derive/swing.py) --- */

static int swing_ekf_sane(const usps_swing_ekf* e) {
  /* the diagonal of a covariance is positive: a P that lost it is no estimate */
  return usps_all_finite(e->x, 4) && usps_all_finite(e->P, USPS_N_SWING_COV) && e->P[0] > 0 && e->P[4] > 0 &&
         e->P[7] > 0 && e->P[9] > 0;
}

int usps_swing_ekf_reset(usps_swing_ekf* e, const usps_real* x0, usps_real sigma_angle, usps_real sigma_rate) {
  int i;
  if (e == NULL) return USPS_E_NULL;
  if (!usps_isfinite(sigma_angle) || !usps_isfinite(sigma_rate) || (x0 != NULL && !usps_all_finite(x0, 4))) {
    return USPS_E_NONFINITE;
  }
  if (!(sigma_angle > 0) || !(sigma_rate > 0)) return USPS_E_CONFIG;
  for (i = 0; i < 4; ++i) e->x[i] = x0 != NULL ? x0[i] : USPS_R(0.0);
  for (i = 0; i < USPS_N_SWING_COV; ++i) e->P[i] = USPS_R(0.0);
  e->P[0] = e->P[4] = sigma_angle * sigma_angle;
  e->P[7] = e->P[9] = sigma_rate * sigma_rate;
  for (i = 0; i < 3; ++i) e->y[i] = USPS_R(0.0);
  e->nis = USPS_R(0.0);
  e->ny = 0;
  e->gated = 0;
  e->correlated = 0;
  return USPS_OK;
}

int usps_swing_ekf_predict(usps_swing_ekf* e, const usps_params* p, const usps_real* a, const usps_real* adot,
                           usps_real h, usps_real sigma) {
  static const usps_real held[3] = {USPS_R(0.0), USPS_R(0.0), USPS_R(0.0)};
  usps_real pv[USPS_N_PARAMS], x[4], P[USPS_N_SWING_COV], sigma_q;
  const usps_real* arg[12];
  usps_real* res[2];
  int i, status = usps_params_check(p, 1);
  if (e == NULL || a == NULL) return USPS_E_NULL;
  if (status != USPS_OK) return status;
  if (adot == NULL) adot = held;
  if (!usps_all_finite(a, 3) || !usps_all_finite(adot, 3) || !usps_isfinite(h) || !usps_isfinite(sigma) ||
      !swing_ekf_sane(e)) {
    return USPS_E_NONFINITE;
  }
  if (!(h > 0) || sigma < 0) return USPS_E_CONFIG;
  USPS_PARAMS_PACK(pv, p);
  res[0] = x;
  res[1] = P;
  arg[0] = e->x;
  arg[1] = e->P;
  if (e->correlated) { /* the accelerometer's update holds sigma_d of the input's noise */
    sigma_q = sigma * sigma - e->sigma_d * e->sigma_d;
    sigma_q = sigma_q > 0 ? usps_sqrt(sigma_q) : USPS_R(0.0);
    arg[2] = e->d;
    arg[3] = e->Pxd;
    arg[4] = e->Pdd;
    arg[5] = e->Theta;
    arg[6] = &e->F;
    arg[7] = a;
    arg[8] = adot;
    arg[9] = &h;
    arg[10] = &sigma_q;
    arg[11] = pv;
    usps_call(usps_swing_predict_correlated, arg, res);
  } else {
    arg[2] = a;
    arg[3] = adot;
    arg[4] = &h;
    arg[5] = &sigma;
    arg[6] = pv;
    usps_call(usps_swing_predict, arg, res);
  }
  if (!usps_all_finite(x, 4) || !usps_all_finite(P, USPS_N_SWING_COV)) return USPS_E_NONFINITE;
  if (usps_fabs(x[0]) >= USPS_SWING_LIMIT || usps_fabs(x[1]) >= USPS_SWING_LIMIT) return USPS_E_SWING;
  for (i = 0; i < 4; ++i) e->x[i] = x[i];
  for (i = 0; i < USPS_N_SWING_COV; ++i) e->P[i] = P[i];
  e->correlated = 0;
  return USPS_OK;
}

/* An update's result accepted, or refused by its gate: then x, P stay and only the innovation is recorded. */
static int swing_ekf_accept(usps_swing_ekf* e, const usps_real* x, const usps_real* P, const usps_real* y, int ny,
                            usps_real nis, usps_real gate, int taut) {
  int i, refused;
  if (!usps_all_finite(x, 4) || !usps_all_finite(P, USPS_N_SWING_COV) || !usps_all_finite(y, ny) ||
      !usps_isfinite(nis)) {
    return USPS_E_NONFINITE;
  }
  refused = !taut || !(nis <= gate);
  if (!refused) {
    if (!(P[0] > 0) || !(P[4] > 0) || !(P[7] > 0) || !(P[9] > 0)) return USPS_E_NONFINITE;
    for (i = 0; i < 4; ++i) e->x[i] = x[i];
    for (i = 0; i < USPS_N_SWING_COV; ++i) e->P[i] = P[i];
  }
  for (i = 0; i < 3; ++i) e->y[i] = i < ny ? y[i] : USPS_R(0.0);
  e->nis = nis;
  e->ny = ny;
  e->gated = refused;
  return USPS_OK;
}

static int update_check(const usps_swing_ekf* e, usps_real sigma, usps_real gate) {
  if (!usps_isfinite(sigma) || !usps_isfinite(gate) || !swing_ekf_sane(e)) return USPS_E_NONFINITE;
  /* after the accelerometer's update the next step is the propagation it drives */
  return sigma > 0 && gate > 0 && !e->correlated ? USPS_OK : USPS_E_CONFIG;
}

int usps_swing_ekf_encoder(usps_swing_ekf* e, const usps_real* z, usps_real sigma, usps_real gate) {
  usps_real x[4], P[USPS_N_SWING_COV], y[2], nis;
  const usps_real* arg[4];
  usps_real* res[4];
  int status;
  if (e == NULL || z == NULL) return USPS_E_NULL;
  status = update_check(e, sigma, gate);
  if (status != USPS_OK) return status;
  if (!usps_all_finite(z, 2)) return USPS_E_NONFINITE;
  arg[0] = e->x;
  arg[1] = e->P;
  arg[2] = z;
  arg[3] = &sigma;
  res[0] = x;
  res[1] = P;
  res[2] = y;
  res[3] = &nis;
  usps_call(usps_swing_update_encoder, arg, res);
  return swing_ekf_accept(e, x, P, y, 2, nis, gate, 1);
}

/* The updates whose measurement goes through the model's tension at the applied thrust: kernel(x, P, z, Theta, F,
 * sigma, p) -> (x+, P+, y, nis, T[, d, Pxd, Pdd]); the accelerometer's (correlated) keeps its noise's estimate. */
static int tension_update(usps_swing_ekf* e, usps_kernel kernel, const usps_params* p, const usps_real* z, int nz,
                          const usps_real* Theta, usps_real F, usps_real sigma, usps_real gate, usps_real tension_min,
                          int correlated) {
  usps_real pv[USPS_N_PARAMS], x[4], P[USPS_N_SWING_COV], y[3], nis, T, d[3], Pxd[12], Pdd[6];
  const usps_real* arg[7];
  usps_real* res[8];
  int status = usps_params_check(p, 1);
  if (e == NULL || z == NULL || Theta == NULL) return USPS_E_NULL;
  if (status != USPS_OK) return status;
  status = update_check(e, sigma, gate);
  if (status != USPS_OK) return status;
  if (!usps_all_finite(z, nz) || !usps_all_finite(Theta, 3) || !usps_isfinite(F) || !usps_isfinite(tension_min)) {
    return USPS_E_NONFINITE;
  }
  USPS_PARAMS_PACK(pv, p);
  arg[0] = e->x;
  arg[1] = e->P;
  arg[2] = z;
  arg[3] = Theta;
  arg[4] = &F;
  arg[5] = &sigma;
  arg[6] = pv;
  res[0] = x;
  res[1] = P;
  res[2] = y;
  res[3] = &nis;
  res[4] = &T;
  res[5] = d;
  res[6] = Pxd;
  res[7] = Pdd;
  usps_call(kernel, arg, res);
  if (!usps_isfinite(T)) return USPS_E_NONFINITE;
  if (correlated && (!usps_all_finite(d, 3) || !usps_all_finite(Pxd, 12) || !usps_all_finite(Pdd, 6))) {
    return USPS_E_NONFINITE;
  }
  status = swing_ekf_accept(e, x, P, y, nz, nis, gate, T > tension_min);
  if (status == USPS_OK && correlated && !e->gated) {
    int i;
    for (i = 0; i < 3; ++i) {
      e->d[i] = d[i];
      e->Theta[i] = Theta[i];
    }
    for (i = 0; i < 12; ++i) e->Pxd[i] = Pxd[i];
    for (i = 0; i < 6; ++i) e->Pdd[i] = Pdd[i];
    e->F = F;
    e->sigma_d = sigma;
    e->correlated = 1;
  }
  return status;
}

int usps_swing_ekf_accel(usps_swing_ekf* e, const usps_params* p, const usps_real* f, const usps_real* Theta, usps_real F,
                         usps_real sigma, usps_real gate, usps_real tension_min) {
  usps_real z[3];
  int i;
  if (e == NULL || p == NULL || f == NULL || Theta == NULL) return USPS_E_NULL;
  if (!usps_all_finite(f, 3) || !usps_isfinite(F) || !usps_isfinite(p->m_q)) return USPS_E_NONFINITE;
  for (i = 0; i < 3; ++i) z[i] = p->m_q * f[i];
  z[2] -= F;
  return tension_update(e, usps_swing_update_accel, p, z, 3, Theta, F, sigma, gate, tension_min, 1);
}

int usps_swing_ekf_tension(usps_swing_ekf* e, const usps_params* p, usps_real z, const usps_real* Theta, usps_real F,
                           usps_real sigma, usps_real gate) {
  /* a load cell's reading is its own taut gate: any tension above -infinity is a measurement */
  return tension_update(e, usps_swing_update_tension, p, &z, 1, Theta, F, sigma, gate, -USPS_R(1e30), 0);
}
