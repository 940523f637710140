/* The quad-X actuator layer: allocation of (F, tau) to rotor thrusts with per-rotor saturation, and the wrench
 * of given thrusts, around the generated mixer (derive/actuators.py). Hand-written runtime: derive copies it
 * into generated/. */
#include "usps_actuators.h"
#include "usps_dynamics.h"
#include "usps_runtime.h"

#include <stddef.h>

/* beyond any thrust: the bound of a rotor group that has no rotor */
#define USPS_ALLOC_FAR USPS_R(1e30)

int usps_quad_check(const usps_quad* q) {
  if (q == NULL) return USPS_E_NULL;
#define NONFINITE(name) || !usps_isfinite(q->name)
#define NONPOSITIVE(name) || !(q->name > 0)
  if (0 USPS_QUAD_FIELDS(NONFINITE)) return USPS_E_NONFINITE;
  if (0 USPS_QUAD_FIELDS(NONPOSITIVE)) return USPS_E_PARAM;
#undef NONFINITE
#undef NONPOSITIVE
  return USPS_OK;
}

/* min and max of finite values (every input is checked): a compare, not fminf's libcall on a Cortex-M4F */
static usps_real min2(usps_real a, usps_real b) { return a < b ? a : b; }
static usps_real max2(usps_real a, usps_real b) { return a > b ? a : b; }

static usps_real lowest(const usps_real* v) {
  usps_real m = v[0];
  int i;
  for (i = 1; i < USPS_N_ROTORS; ++i) m = min2(m, v[i]);
  return m;
}

static usps_real highest(const usps_real* v) {
  usps_real m = v[0];
  int i;
  for (i = 1; i < USPS_N_ROTORS; ++i) m = max2(m, v[i]);
  return m;
}

int usps_wrench_of(const usps_quad* q, const usps_real* thrust, usps_real* F, usps_real* tau) {
  usps_real g[2], wrench[4];
  const usps_real* arg[2];
  usps_real* res[1];
  int i, status = usps_quad_check(q);
  if (status != USPS_OK) return status;
  if (thrust == NULL || F == NULL || tau == NULL) return USPS_E_NULL;
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    if (!usps_isfinite(thrust[i])) return USPS_E_NONFINITE;
  }
  g[0] = q->arm_length;
  g[1] = q->yaw_coefficient;
  arg[0] = thrust;
  arg[1] = g;
  res[0] = wrench;
  usps_call(usps_unmix, arg, res);
  *F = wrench[0];
  for (i = 0; i < 3; ++i) tau[i] = wrench[1 + i];
  return USPS_OK;
}

int usps_allocate(const usps_quad* q, usps_real F, const usps_real* tau, usps_rotors* out) {
  usps_real g[2], wrench[4], coll[USPS_N_ROTORS], rp[USPS_N_ROTORS], yaw[USPS_N_ROTORS], base[USPS_N_ROTORS];
  const usps_real* arg[2];
  usps_real* res[3];
  usps_real tmax, span, shift, alpha, c, u_lo, u_hi, v_lo, v_hi, lo, hi, w_yaw;
  usps_rotors r;
  int i, status = usps_quad_check(q);
  if (status != USPS_OK) return status;
  if (tau == NULL || out == NULL) return USPS_E_NULL;
  if (!usps_isfinite(F) || !usps_isfinite(tau[0]) || !usps_isfinite(tau[1]) || !usps_isfinite(tau[2])) return USPS_E_NONFINITE;
  tmax = q->rotor_thrust_max;
  wrench[0] = F;
  for (i = 0; i < 3; ++i) wrench[1 + i] = tau[i];
  g[0] = q->arm_length;
  g[1] = q->yaw_coefficient;
  arg[0] = wrench;
  arg[1] = g;
  res[0] = coll;
  res[1] = rp;
  res[2] = yaw;
  usps_call(usps_mix, arg, res);
  r.saturated = 0;
  /* 1. roll/pitch: scaled down only if it alone spans more than one rotor's range (the collective part is
   *    the same on every rotor, so nothing else can make it fit) */
  span = highest(rp) - lowest(rp);
  if (span > tmax) {
    for (i = 0; i < USPS_N_ROTORS; ++i) rp[i] *= tmax / span;
    r.saturated |= USPS_ALLOC_ROLL_PITCH_REDUCED;
  }
  /* A demand beyond the rotors' reach is clamped to just beyond it: the stages below give the same rotors for
   * any larger demand (every rotor is shifted to its limit, the yaw cut to what is left), but a huge collective
   * or yaw part would cancel catastrophically against the limits there (1e9 N gave every rotor 0 in single
   * precision). |rp| <= tmax now, so a collective above 2 tmax or below -tmax, or a yaw part above tmax per
   * rotor, leaves no rotor inside its range either way. */
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    coll[i] = min2(max2(coll[i], -tmax), USPS_R(2.0) * tmax);
    yaw[i] = min2(max2(yaw[i], -tmax), tmax);
  }
  for (i = 0; i < USPS_N_ROTORS; ++i) base[i] = coll[i] + rp[i];
  /* 2.-3. the smallest collective shift s, then the largest yaw fraction alpha in [0, 1]. The yaw part moves
   *    the CCW and the CW rotors by -w and +w (w = alpha c, c its full size): with u = s - w and v = s + w
   *    the rotors fit iff u lies in [u_lo, u_hi] and v in [v_lo, v_hi]. Eliminating w in [0, c] gives the
   *    interval of feasible s in closed form; s is the point of it nearest 0, w the largest it allows. */
  c = USPS_R(0.0);
  u_lo = v_lo = -USPS_ALLOC_FAR;
  u_hi = v_hi = USPS_ALLOC_FAR;
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    c = max2(c, usps_fabs(yaw[i]));
    if (yaw[i] > 0) { /* the group whose thrust rises by w */
      v_lo = max2(v_lo, -base[i]);
      v_hi = min2(v_hi, tmax - base[i]);
    } else {
      u_lo = max2(u_lo, -base[i]);
      u_hi = min2(u_hi, tmax - base[i]);
    }
  }
  lo = max2(max2(USPS_R(0.5) * (u_lo + v_lo), v_lo - c), u_lo);
  hi = min2(min2(USPS_R(0.5) * (u_hi + v_hi), u_hi + c), v_hi);
  shift = min2(max2(USPS_R(0.0), lo), hi);
  if (shift < 0 || shift > 0) r.saturated |= USPS_ALLOC_THRUST_SHIFTED;
  w_yaw = min2(min2(shift - u_lo, v_hi - shift), c);
  alpha = c > 0 ? max2(USPS_R(0.0), w_yaw / c) : USPS_R(1.0);
  if (alpha < 1) r.saturated |= USPS_ALLOC_YAW_REDUCED;
  for (i = 0; i < USPS_N_ROTORS; ++i) {
    /* the clip only absorbs rounding: every rotor is already inside its range */
    r.thrust[i] = min2(max2(base[i] + shift + alpha * yaw[i], USPS_R(0.0)), tmax);
    r.normalized[i] = r.thrust[i] / tmax;
  }
  status = usps_wrench_of(q, r.thrust, &r.F, r.tau);
  if (status != USPS_OK) return status;
  if (!usps_isfinite(r.F) || !usps_isfinite(r.tau[0]) || !usps_isfinite(r.tau[1]) || !usps_isfinite(r.tau[2])) return USPS_E_NONFINITE;
  *out = r;
  return USPS_OK;
}

int usps_integrator_rate(const usps_real* dchibar, usps_real limited, int saturated, usps_real* rate) {
  usps_real next[3];
  int bits, i;
  if (dchibar == NULL || rate == NULL) return USPS_E_NULL;
  if (!usps_isfinite(limited) || !usps_isfinite(dchibar[0]) || !usps_isfinite(dchibar[1]) ||
      !usps_isfinite(dchibar[2])) {
    return USPS_E_NONFINITE;
  }
  if (!(limited >= 0) || !(limited <= (usps_real)(USPS_LIMITED_THRUST + USPS_LIMITED_TILT))) return USPS_E_CONFIG;
  bits = (int)limited;
  if (limited > (usps_real)bits) return USPS_E_CONFIG; /* a fraction: not the sum of USPS_LIMITED_* bits */
  for (i = 0; i < 3; ++i) next[i] = dchibar[i];
  if ((bits & USPS_LIMITED_TILT) || (saturated & USPS_ALLOC_ROLL_PITCH_REDUCED)) next[0] = next[1] = USPS_R(0.0);
  if (((bits & USPS_LIMITED_THRUST) && next[2] > 0) || (saturated & USPS_ALLOC_THRUST_SHIFTED)) next[2] = USPS_R(0.0);
  for (i = 0; i < 3; ++i) rate[i] = next[i];
  return USPS_OK;
}
