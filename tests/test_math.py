"""The single-precision functions of usps_math.c against double libm: the bounds usps_real.h states."""

import subprocess

import pytest

from tests.cbuild import GENERATED, STRICT

PROGRAM = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "usps_real.h"
int main(void) {
  double worst = 0, worst_sub = 0;
  long n = 0, sign_wrong = 0;
  srand(7);
  for (int i = 0; i < 2000000; ++i) {
    /* every binade of float, normal and subnormal inputs, both signs, a in (0, 1] and the other exponent 2a/(1+a) */
    float x = (float)ldexp((double)rand() / RAND_MAX + 0.5, (rand() % 280) - 149);
    float a = (float)((rand() % 1000 + 1) / 1000.0);
    if (i % 2) a = 2 * a / (1 + a);
    if (i % 3 == 0) x = -x;
    double want = pow(fabs((double)x), (double)a), got = usps_sig_pow(x, a);
    if (want > 3.4028234e38) continue;
    if ((got < 0) != (x < 0)) ++sign_wrong;
    got = fabs(got);
    if (want < 1.17549435e-38) {
      if (fabs(got - want) / 1.17549435e-38 > worst_sub) worst_sub = fabs(got - want) / 1.17549435e-38;
    } else if (fabs(got - want) / want > worst) {
      worst = fabs(got - want) / want;
    }
    ++n;
  }
  printf("%ld %ld %.3g %.3g", n, sign_wrong, worst, worst_sub);
  /* the values sign(x) |x|^a keeps: +-0 (with its sign), +-1, NaN, +-inf */
  printf(" %g %d %g %g %g %g %g\n", (double)usps_sig_pow(0.0f, 0.8f), signbit(usps_sig_pow(-0.0f, 0.8f)) != 0,
         (double)usps_sig_pow(1.0f, 0.37f), (double)usps_sig_pow(-1.0f, 0.37f), (double)usps_sig_pow(NAN, 0.8f),
         (double)usps_sig_pow(INFINITY, 0.8f), (double)usps_sig_pow(-INFINITY, 0.8f));
  return 0;
}
"""


def single_precision_output(tmp_path, name, program, fma=True):
    """What `program`, built strict in single precision against usps_math.c, prints, split into fields.

    fma: the build of a target with a hardware fma (Cortex-M4F): the host's fmaf rounds the same way, in
    software if need be; without it, the build of a soft-float target."""
    src = tmp_path / f"{name}.c"
    src.write_text(program)
    exe = tmp_path / name
    subprocess.run(["gcc", *[f for f in STRICT if f != "-Wmissing-prototypes"], "-O2", "-DUSPS_SINGLE_PRECISION",
                    *(["-DUSPS_USE_FMA"] if fma else []), f"-I{GENERATED}", str(src),
                    str(GENERATED / "usps_math.c"), "-o", str(exe), "-lm"], check=True)
    return subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()


@pytest.mark.parametrize("fma", [True, False], ids=["hardware-fma", "no-fma"])
def test_fast_power_meets_its_stated_bound(tmp_path, fma):
    (n, sign_wrong, worst, worst_sub, at_zero, negative_zero_kept, at_one, at_minus_one, at_nan, at_inf,
     at_minus_inf) = single_precision_output(tmp_path, "pow", PROGRAM, fma)
    assert int(n) > 1_900_000 and int(sign_wrong) == 0
    assert float(worst) <= 1.4e-7 and float(worst_sub) <= 1.4e-7, (worst, worst_sub)
    assert float(at_zero) == 0.0 and negative_zero_kept == "1"
    assert float(at_one) == 1.0 and float(at_minus_one) == -1.0
    assert at_nan.lstrip("-") == "nan" and at_inf == "inf" and at_minus_inf == "-inf"


# Each function over random floats of every binade up to 2^20, dense on [-8, 8] and [-1, 1], the floats on
# either side of every multiple of pi/2 up to the reduction's limit (where r = x - j pi/2 is smallest), and
# the special values; error in units in the last place of the float nearest the exact result.
FUNCTIONS = r"""
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "usps_real.h"
static uint64_t state = 88172645463325252u;
static uint64_t next(void) { state ^= state << 13; state ^= state >> 7; state ^= state << 17; return state; }
static float uniform(float a, float b) { return a + (b - a) * (float)((double)(next() >> 40) / 16777216.0); }
static float wide(void) {
  double m = (double)(next() >> 40) / 16777216.0 + 1.0;
  return (float)ldexp((next() & 1) ? -m : m, (int)(next() % 170u) - 150);
}
static double ulp_of(double want) {
  int e;
  if (fabs(want) < 1.1754943508222875e-38) return 1.401298464324817e-45;
  frexp(want, &e);
  return ldexp(1.0, e - 24);
}
/* NaN where NaN is due, the exact infinity where one is due, else the error in ulps */
static double err(float got, double want) {
  if (isnan(want)) return isnan(got) ? 0.0 : 1e9;
  if (isinf(want)) return isinf(got) && (got > 0.0f) == (want > 0.0) ? 0.0 : 1e9;
  return fabs((double)got - want) / ulp_of(want);
}
static double worst[7];
static long fused_differs, ceil_differs, n;
static void up(int i, double e) { if (e > worst[i]) worst[i] = e; }
static void one(float x) {
  float s, c, a, b;
  double d = (double)x;
  usps_sincosf(x, &s, &c);
  up(0, err(usps_sinf(x), sin(d)));
  up(1, err(usps_cosf(x), cos(d)));
  if (memcmp(&s, &(float){usps_sinf(x)}, sizeof s) != 0 || memcmp(&c, &(float){usps_cosf(x)}, sizeof c) != 0)
    ++fused_differs;
  if (fabs(d) < 1.5) up(2, err(usps_tan_sc(x, s, c), tan(d)));
  up(3, err(usps_asinf(x), asin(d)));
  up(4, err(usps_atanf(x), atan(d)));
  up(5, err(usps_tanhf(x), tanh(d)));
  a = usps_ceilf(x);
  b = ceilf(x);
  if (memcmp(&a, &b, sizeof a) != 0) ++ceil_differs;
  ++n;
}
int main(void) {
  static const float special[] = {0.0f, -0.0f, INFINITY, -INFINITY, NAN, 8192.0f, -8192.0f, 8192.5f, 1e30f, 0.5f,
                                  -0.5f, 1.0f, -1.0f, 0.625f, 9.0f, 9.1f, 9.2f, 2.41421356f, 0.414213562f,
                                  1.17549435e-38f, 1e-40f, 8388607.5f, -8388607.5f, 8388608.0f};
  long i;
  int k;
  for (i = 0; i < (long)(sizeof special / sizeof special[0]); ++i) one(special[i]);
  for (i = 0; i < 1000000; ++i) {
    one(uniform(-8.0f, 8.0f));
    one(uniform(-1.0f, 1.0f));
    one(wide());
  }
  for (k = -5215; k <= 5215; ++k) {
    float x = (float)(k * 1.5707963267948966);
    one(x);
    one(nextafterf(x, 1e9f));
    one(nextafterf(x, -1e9f));
  }
  printf("%ld %.3f %.3f %.3f %.3f %.3f %.3f %ld %ld\n", n, worst[0], worst[1], worst[2], worst[3], worst[4],
         worst[5], fused_differs, ceil_differs);
  return 0;
}
"""


def test_fast_functions_meet_their_stated_bounds(tmp_path):
    fields = single_precision_output(tmp_path, "functions", FUNCTIONS)
    n, fused_differs, ceil_differs = int(fields[0]), int(fields[7]), int(fields[8])
    worst = dict(zip(("sin", "cos", "tan", "asin", "atan", "tanh"), map(float, fields[1:7])))
    print("worst error in ulps:", worst)
    assert n > 3_000_000
    # the bounds usps_real.h states
    bounds = {"sin": 1.5, "cos": 1.5, "tan": 2.7, "asin": 3.4, "atan": 2.5, "tanh": 1.4}
    assert all(worst[f] <= bounds[f] for f in bounds), worst
    assert fused_differs == 0  # usps_sincos is bit for bit usps_sin and usps_cos
    assert ceil_differs == 0   # usps_ceilf is ceilf, sign of zero included
