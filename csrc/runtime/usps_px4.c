/* PX4's conventions around usps's controller: its estimator's state in, its allocator's setpoints and motor
 * outputs out (usps_actuators.h; the normalisation and mix derived in derive/px4.py). Hand-written runtime:
 * derive copies it into generated/. World ENU <-> NED swaps x and y and flips z; body FLU <-> FRD flips y, z. */
#include "usps_actuators.h"
#include "usps_dynamics.h"
#include "usps_runtime.h"

#include <stddef.h>

/* ControlAllocationSequentialDesaturation: actuators whose share of a direction is below this do not desaturate
 * it; yaw may use this fraction of the range above the top */
#define USPS_PX4_WEAK USPS_R(0.2)
#define USPS_PX4_YAW_HEADROOM USPS_R(0.15)

enum { PX4_ROLL, PX4_PITCH, PX4_YAW, PX4_THRUST };

/* c = s * wrench in PX4's order (roll, pitch, yaw torque FRD; z thrust FRD); 0 - v keeps a zero +0 */
static void px4_control(const usps_quad* q, usps_real F, const usps_real* tau, usps_real* c) {
  usps_real g[3], s[3];
  const usps_real* arg[1];
  usps_real* res[1];
  g[0] = q->arm_length;
  g[1] = q->yaw_coefficient;
  g[2] = q->rotor_thrust_max;
  arg[0] = g;
  res[0] = s;
  usps_call(usps_px4_scale, arg, res);
  c[PX4_ROLL] = s[0] * tau[0];
  c[PX4_PITCH] = USPS_R(0.) - s[0] * tau[1];
  c[PX4_YAW] = USPS_R(0.) - s[1] * tau[2];
  c[PX4_THRUST] = USPS_R(0.) - s[2] * F;
}

static int wrench_checked(const usps_quad* q, usps_real F, const usps_real* tau) {
  int status = usps_quad_check(q);
  if (status != USPS_OK) return status;
  if (tau == NULL) return USPS_E_NULL;
  return usps_isfinite(F) && usps_all_finite(tau, 3) ? USPS_OK : USPS_E_NONFINITE;
}

int usps_px4_setpoints(const usps_quad* q, usps_real F, const usps_real* tau, usps_real* thrust, usps_real* torque) {
  usps_real c[4];
  int status = wrench_checked(q, F, tau);
  if (status != USPS_OK) return status;
  if (thrust == NULL || torque == NULL) return USPS_E_NULL;
  px4_control(q, F, tau, c);
  thrust[0] = USPS_R(0.);
  thrust[1] = USPS_R(0.);
  thrust[2] = c[PX4_THRUST];
  torque[0] = c[PX4_ROLL];
  torque[1] = c[PX4_PITCH];
  torque[2] = c[PX4_YAW];
  return USPS_OK;
}

/* the gain along d that brings the rotors outside [0, top] back: the most negative plus the most positive */
static usps_real desaturation_gain(const usps_real* u, const usps_real* d, usps_real top) {
  usps_real k_min = USPS_R(0.), k_max = USPS_R(0.), k;
  int i;
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    if (usps_fabs(d[i]) < USPS_PX4_WEAK) continue;
    if (u[i] < USPS_R(0.) || u[i] > top) {
      k = ((u[i] < USPS_R(0.) ? USPS_R(0.) : top) - u[i]) / d[i];
      if (k < k_min) k_min = k;
      if (k > k_max) k_max = k;
    }
  }
  return k_min + k_max;
}

/* PX4's two passes along d (the second half the remaining gain); lower_only: the thrust is never raised */
static void desaturate(usps_real* u, const usps_real* d, usps_real top, int lower_only) {
  usps_real gain = desaturation_gain(u, d, top);
  int i;
  if (lower_only && gain < USPS_R(0.)) return;
  for (i = 0; i < USPS_N_ROTORS; ++i) u[i] += gain * d[i];
  gain = USPS_R(0.5) * desaturation_gain(u, d, top);
  for (i = 0; i < USPS_N_ROTORS; ++i) u[i] += gain * d[i];
}

int usps_px4_motors(const usps_quad* q, usps_real thrust_model_factor, usps_real F, const usps_real* tau,
                    usps_real* control) {
  static const usps_real mix[USPS_N_ROTORS][4] = USPS_PX4_MIX;
  usps_real c[4], u[USPS_N_ROTORS], column[4][USPS_N_ROTORS];
  const usps_real k = thrust_model_factor;
  int i, j, status = wrench_checked(q, F, tau);
  if (status != USPS_OK) return status;
  if (control == NULL) return USPS_E_NULL;
  if (!usps_isfinite(k)) return USPS_E_NONFINITE;
  if (!(k >= USPS_R(0.) && k <= USPS_R(1.))) return USPS_E_PARAM;
  px4_control(q, F, tau, c);
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    for (j = 0; j < 4; ++j) column[j][i] = mix[i][j];
    u[i] = mix[i][PX4_ROLL] * c[PX4_ROLL] + mix[i][PX4_PITCH] * c[PX4_PITCH] + mix[i][PX4_THRUST] * c[PX4_THRUST];
  }
  desaturate(u, column[PX4_THRUST], USPS_R(1.), 1);
  desaturate(u, column[PX4_ROLL], USPS_R(1.), 0);
  desaturate(u, column[PX4_PITCH], USPS_R(1.), 0);
  for (i = 0; i < USPS_N_ROTORS; ++i) u[i] += mix[i][PX4_YAW] * c[PX4_YAW];
  desaturate(u, column[PX4_YAW], USPS_R(1.) + USPS_PX4_YAW_HEADROOM, 0);
  desaturate(u, column[PX4_THRUST], USPS_R(1.), 1);
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    usps_real t = u[i] < USPS_R(0.) ? USPS_R(0.) : u[i] > USPS_R(1.) ? USPS_R(1.) : u[i];
    if (k > USPS_R(0.) && t > USPS_R(0.)) {
      /* the root u >= 0 of k u^2 + (1 - k) u = t */
      const usps_real b = USPS_R(1.) - k;
      t = -b / (USPS_R(2.) * k) + usps_sqrt(b * b / (USPS_R(4.) * k * k) + t / k);
    }
    control[i] = t;
  }
  return USPS_OK;
}

int usps_px4_state(const usps_real* position_ned, const usps_real* velocity_ned, const usps_real* q,
                   const usps_real* angular_velocity, usps_real* x) {
  usps_real n2, w, a, b, c, R00, R10, R20, R21, R22;
  if (position_ned == NULL || velocity_ned == NULL || q == NULL || angular_velocity == NULL || x == NULL) {
    return USPS_E_NULL;
  }
  if (!usps_all_finite(position_ned, 3) || !usps_all_finite(velocity_ned, 3) || !usps_all_finite(q, 4) ||
      !usps_all_finite(angular_velocity, 3)) {
    return USPS_E_NONFINITE;
  }
  n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
  if (!(usps_fabs(usps_sqrt(n2) - USPS_R(1.)) <= USPS_R(1e-3))) return USPS_E_PARAM;
  w = q[0] / usps_sqrt(n2);
  a = q[1] / usps_sqrt(n2);
  b = q[2] / usps_sqrt(n2);
  c = q[3] / usps_sqrt(n2);
  /* R (FLU to ENU) = T M D, M (FRD to NED) of q: R00 = M10, R10 = M00, R20 = -M20, R21 = M21, R22 = M22,
   * the entries the ZYX angles of paper (3) need */
  R00 = USPS_R(2.) * (a * b + w * c);
  R10 = USPS_R(1.) - USPS_R(2.) * (b * b + c * c);
  R20 = USPS_R(2.) * (w * b - a * c);
  R21 = USPS_R(2.) * (b * c + w * a);
  R22 = USPS_R(1.) - USPS_R(2.) * (a * a + b * b);
  x[USPS_U_QX] = position_ned[1];
  x[USPS_U_QY] = position_ned[0];
  x[USPS_U_QZ] = USPS_R(0.) - position_ned[2];
  x[USPS_U_VQX] = velocity_ned[1];
  x[USPS_U_VQY] = velocity_ned[0];
  x[USPS_U_VQZ] = USPS_R(0.) - velocity_ned[2];
  x[USPS_U_PHI] = usps_atan2(R21, R22);
  x[USPS_U_THETA] = usps_asin(R20 > USPS_R(1.) ? USPS_R(-1.) : R20 < USPS_R(-1.) ? USPS_R(1.) : -R20);
  x[USPS_U_PSI] = usps_atan2(R10, R00);
  x[USPS_U_WX] = angular_velocity[0];
  x[USPS_U_WY] = USPS_R(0.) - angular_velocity[1];
  x[USPS_U_WZ] = USPS_R(0.) - angular_velocity[2];
  return USPS_OK;
}
