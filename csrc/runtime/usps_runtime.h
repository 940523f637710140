/* What the hand-written runtime's files share: calling a generated CasADi kernel. Internal (not installed in
 * the Python bindings' declarations); copied into generated/ by `make derive` like the runtime itself. */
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

#endif /* USPS_RUNTIME_H */
