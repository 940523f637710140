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
