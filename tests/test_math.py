"""The single-precision power behind sig^a (usps_math.c) against double pow: the bound its comment states."""

import subprocess

from tests.cbuild import GENERATED, STRICT

PROGRAM = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "usps_real.h"
int main(void) {
  double worst = 0, worst_sub = 0;
  long n = 0;
  srand(7);
  for (int i = 0; i < 2000000; ++i) {
    /* every binade of float, normal and subnormal inputs, a in (0, 1] and the other exponent 2a/(1+a) */
    float x = (float)ldexp((double)rand() / RAND_MAX + 0.5, (rand() % 280) - 149);
    float a = (float)((rand() % 1000 + 1) / 1000.0);
    if (i % 2) a = 2 * a / (1 + a);
    double want = pow((double)x, (double)a), got = usps_pow_nonneg(x, a);
    if (want > 3.4028234e38) continue;
    if (want < 1.17549435e-38) {
      if (fabs(got - want) / 1.17549435e-38 > worst_sub) worst_sub = fabs(got - want) / 1.17549435e-38;
    } else if (fabs(got - want) / want > worst) {
      worst = fabs(got - want) / want;
    }
    ++n;
  }
  printf("%ld %.3g %.3g %g %g\n", n, worst, worst_sub, (double)usps_pow_nonneg(0.0f, 0.8f),
         (double)usps_pow_nonneg(1.0f, 0.37f));
  return 0;
}
"""


def test_fast_power_meets_its_stated_bound(tmp_path):
    src = tmp_path / "pow.c"
    src.write_text(PROGRAM)
    exe = tmp_path / "pow"
    subprocess.run(["gcc", *[f for f in STRICT if f != "-Wmissing-prototypes"], "-O2", "-DUSPS_SINGLE_PRECISION",
                    f"-I{GENERATED}", str(src), str(GENERATED / "usps_math.c"), "-o", str(exe), "-lm"], check=True)
    n, worst, worst_sub, at_zero, at_one = subprocess.run([str(exe)], capture_output=True, text=True,
                                                          check=True).stdout.split()
    assert int(n) > 1_900_000
    assert float(worst) <= 1.4e-7 and float(worst_sub) <= 1.4e-7, (worst, worst_sub)
    assert float(at_zero) == 0.0 and float(at_one) == 1.0
