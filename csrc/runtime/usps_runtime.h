/* What the hand-written runtime's files share: calling a generated CasADi kernel, checking a vector. Internal
 * (not installed in the Python bindings' declarations); copied into generated/ by `make derive` like the runtime
 * itself. */
#ifndef USPS_RUNTIME_H
#define USPS_RUNTIME_H

#include "usps_layout.h"

typedef int (*usps_kernel)(const usps_real**, usps_real**, int*, usps_real*, int);

/* The generated SX kernels keep every temporary in locals (sz_w and sz_iw unused): no work arrays needed. */
static inline void usps_call(usps_kernel f, const usps_real** arg, usps_real** res) {
  usps_real w[1];
  int iw[1];
  f(arg, res, iw, w, 0);
}

/* 1 when the n entries of v are all finite. */
static inline int usps_all_finite(const usps_real* v, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!usps_isfinite(v[i])) return 0;
  }
  return 1;
}

#endif /* USPS_RUNTIME_H */
