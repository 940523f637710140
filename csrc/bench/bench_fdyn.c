/*
 * Timing loop for the forward dynamics (make bench): one implementation chosen at compile time
 * (IMPL_USPS, IMPL_CASADI, IMPL_SYMFORCE, or none: the floor of the transcendental calls alone).
 * Inputs vary from call to call and every result is consumed, so the compiler cannot drop work.
 * Prints ns/eval once per repetition.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <time.h>
#include <string.h>
#include <stdlib.h>
#include "usps_paper_config.h" /* the paper's parameters, from usps.spec */
#ifdef IMPL_USPS
#include "usps_dynamics.h"
typedef usps_real real;
#elif defined(IMPL_CASADI)
#include "casadi_solve_fdyn.h"
typedef double real;
#elif defined(IMPL_SYMFORCE)
#include "fdyn.h"
typedef double real;
#else
typedef double real;
#endif
#define NS 1024
static real S[NS][17];
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char** argv) {
  long iters = argc > 1 ? atol(argv[1]) : 2000000, k;
  unsigned s = 12345u;
  int i, j, rep;
  volatile double sink = 0;
  for (i = 0; i < NS; ++i) for (j = 0; j < 17; ++j) { s = s * 1103515245u + 12345u; S[i][j] = (real)((s >> 8) % 10000) / (real)10000.0 - (real)0.5; }
  for (i = 0; i < NS; ++i) { S[i][3] *= 2; S[i][4] *= 2; S[i][12] += 13; S[i][13] = USPS_PAPER_M_Q; S[i][14] = USPS_PAPER_M_P; S[i][15] = USPS_PAPER_L; S[i][16] = USPS_PAPER_G; }
  for (rep = 0; rep < REPS; ++rep) {
    double t0 = now(), acc = 0;
    for (k = 0; k < iters; ++k) {
      real* z = S[k & (NS - 1)];
      real out[5];
#if defined(IMPL_USPS) || defined(IMPL_CASADI)
      const real* arg[4] = {z, z + 5, z + 10, z + 13};
      real* res[1] = {out};
#ifdef IMPL_USPS
      usps_fdyn(arg, res, 0, 0, 0);
#else
      casadi_int iw[casadi_solve_fdyn_SZ_IW + 1];
      real w[casadi_solve_fdyn_SZ_W + 1];
      casadi_solve_fdyn(arg, res, iw, w, 0);
#endif
#elif defined(IMPL_SYMFORCE)
      Eigen::Matrix<double, 5, 1> a, b; Eigen::Matrix<double, 3, 1> f; Eigen::Matrix<double, 4, 1> p;
      for (j = 0; j < 5; ++j) { a(j) = z[j]; b(j) = z[5 + j]; }
      for (j = 0; j < 3; ++j) f(j) = z[10 + j];
      for (j = 0; j < 4; ++j) p(j) = z[13 + j];
      Eigen::Matrix<double, 5, 1> r = sym::Fdyn<double>(a, b, f, p);
      for (j = 0; j < 5; ++j) out[j] = r(j);
#else
      out[0] = sin(z[3]) + cos(z[3]); out[1] = sin(z[4]) + cos(z[4]); out[2] = out[3] = out[4] = 0;
#endif
      acc += (double)(out[0] + out[1] + out[2] + out[3] + out[4]);
      z[0] += (real)1e-9;  /* the inputs change from call to call */
    }
    sink += acc;
    printf("%.3f\n", (now() - t0) / (double)iters * 1e9);
  }
  return sink == 12345.0;
}
