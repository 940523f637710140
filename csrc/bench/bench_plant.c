/*
 * Timing loop for one RK4 step of the slung-payload plant (make bench): the paper's angles (usps_plant_payload,
 * 16 states) against the cable on S^2 (usps_plant_payload_s2, 18 states, then the projection back onto the sphere
 * and the chart of gamma the controllers read), as the simulator takes them. States vary from step to step and
 * every result is consumed. Prints "angles_ns s2_ns" once per repetition.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "usps_dynamics.h"
#include "usps_paper_config.h"

#define NS 256
static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static const usps_real P[4] = {USPS_PAPER_M_Q, USPS_PAPER_M_P, USPS_PAPER_L, USPS_PAPER_G};
static const usps_real J[3] = {USPS_R(0.01), USPS_R(0.0082), USPS_R(0.0148)};
static const usps_real TAU[3] = {USPS_R(0.001), USPS_R(-0.002), USPS_R(0.0005)};
static const usps_real D[3] = {USPS_R(0.0), USPS_R(0.0), USPS_R(0.0)};

static void angles_rate(const usps_real* x, usps_real F, usps_real* xdot) {
  const usps_real* arg[6] = {x, &F, TAU, D, P, J};
  usps_real* res[1] = {xdot};
  usps_plant_payload(arg, res, 0, 0, 0);
}

static void s2_rate(const usps_real* x, usps_real F, usps_real* xdot) {
  static const usps_real taut = USPS_R(1.0);
  usps_real T;
  const usps_real* arg[7] = {x, &F, TAU, D, &taut, P, J};
  usps_real* res[2] = {xdot, &T};
  usps_plant_payload_s2(arg, res, 0, 0, 0);
}

static void rk4(void (*rate)(const usps_real*, usps_real, usps_real*), int n, const usps_real* x, usps_real F,
                usps_real h, usps_real* out) {
  usps_real k1[18], k2[18], k3[18], k4[18], xt[18];
  int i;
  rate(x, F, k1);
  for (i = 0; i < n; ++i) xt[i] = x[i] + h / 2 * k1[i];
  rate(xt, F, k2);
  for (i = 0; i < n; ++i) xt[i] = x[i] + h / 2 * k2[i];
  rate(xt, F, k3);
  for (i = 0; i < n; ++i) xt[i] = x[i] + h * k3[i];
  rate(xt, F, k4);
  for (i = 0; i < n; ++i) out[i] = x[i] + h / 6 * (k1[i] + 2 * (k2[i] + k3[i]) + k4[i]);
}

/* r back on the sphere and r' tangent, then gamma of r (what usps_sim.c does after an S^2 step) */
static void settle(usps_real* x, usps_real* gamma) {
  usps_real len = sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5]), radial, u[6];
  const usps_real* arg[1] = {u};
  usps_real* res[1] = {gamma};
  int i;
  for (i = 0; i < 3; ++i) u[i] = x[3 + i] / len;
  radial = u[0] * x[9] + u[1] * x[10] + u[2] * x[11];
  for (i = 0; i < 3; ++i) u[3 + i] = (x[9 + i] - radial * u[i]) / len;
  for (i = 0; i < 3; ++i) {
    x[3 + i] = u[i];
    x[9 + i] = u[3 + i];
  }
  usps_tether_angles(arg, res, 0, 0, 0);
}

int main(int argc, char** argv) {
  long iters = argc > 1 ? atol(argv[1]) : 200000, k;
  static usps_real S16[NS][16], S18[NS][18];
  unsigned s = 12345u;
  int i, j, rep;
  volatile double sink = 0;
  for (i = 0; i < NS; ++i) {
    usps_real g[4], n[6];
    const usps_real* arg[1] = {g};
    usps_real* res[1] = {n};
    for (j = 0; j < 16; ++j) {
      s = s * 1103515245u + 12345u;
      S16[i][j] = (usps_real)((s >> 8) % 10000) / (usps_real)10000.0 - (usps_real)0.5;
    }
    for (j = 0; j < 4; ++j) g[j] = S16[i][j < 2 ? 3 + j : 6 + j];
    usps_tether_direction(arg, res, 0, 0, 0);
    for (j = 0; j < 3; ++j) {
      S18[i][j] = S16[i][j];
      S18[i][3 + j] = n[j];
      S18[i][6 + j] = S16[i][5 + j];
      S18[i][9 + j] = n[3 + j];
    }
    for (j = 0; j < 6; ++j) S18[i][12 + j] = S16[i][10 + j];
  }
  for (rep = 0; rep < REPS; ++rep) {
    double t0, t1, t2, acc = 0;
    usps_real out[18], gamma[4];
    t0 = now();
    for (k = 0; k < iters; ++k) {
      rk4(angles_rate, 16, S16[k & (NS - 1)], USPS_R(13.0), USPS_R(0.001), out);
      acc += out[3];
    }
    t1 = now();
    for (k = 0; k < iters; ++k) {
      rk4(s2_rate, 18, S18[k & (NS - 1)], USPS_R(13.0), USPS_R(0.001), out);
      settle(out, gamma);
      acc += out[3] + gamma[0];
    }
    t2 = now();
    sink += acc;
    printf("%.2f %.2f\n", (t1 - t0) / (double)iters * 1e9, (t2 - t1) / (double)iters * 1e9);
  }
  return sink == 12345.678 ? 1 : 0;
}
