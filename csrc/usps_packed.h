/* Host-side helper for the Python bindings: call a CasADi-convention function with all its inputs
 * packed in one contiguous array (one conversion per call instead of one per input). */
#ifndef USPS_PACKED_H
#define USPS_PACKED_H

#include "usps_real.h"

typedef int (*usps_casadi_fn)(const usps_real** arg, usps_real** res, int* iw, usps_real* w, int mem);

/* usps-cdef-begin */
/* z holds n_in inputs back to back, input k starting at z[offsets[k]]; one output, written to out. */
int usps_call_packed(usps_casadi_fn f, const usps_real* z, const int* offsets, int n_in, usps_real* out);
/* usps-cdef-end */

#endif /* USPS_PACKED_H */
