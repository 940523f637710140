#include "usps_packed.h"
#include "usps_types.h"

#include <stddef.h>

#define USPS_PACKED_MAX_IN 8

int usps_call_packed(usps_casadi_fn f, const usps_real* z, const int* offsets, int n_in, usps_real* out) {
  const usps_real* arg[USPS_PACKED_MAX_IN];
  usps_real* res[1];
  int k;
  if (f == NULL || z == NULL || offsets == NULL || out == NULL) return USPS_E_NULL;
  if (n_in < 0 || n_in > USPS_PACKED_MAX_IN) return USPS_E_CONFIG;
  for (k = 0; k < n_in; ++k) arg[k] = z + offsets[k];
  res[0] = out;
  return f(arg, res, NULL, NULL, 0);
}
