"""The split loops (usps_command_* then usps_attitude) and the init-once form (usps_prepared_*) equal the one-call
step bit for bit in single precision with a hardware fma: the Cortex-M4F's arithmetic, built on the host (-mfma),
not only in double; with and without [limits]."""

import subprocess

import pytest

from tests.cbuild import GENERATED, STRICT

PROGRAM = r"""
#include <stdio.h>
#include <string.h>
#include "usps_controller.h"
#include "usps_paper_config.h"

static unsigned long long lcg = 88172645463325252ull;
static usps_real uniform(usps_real lo, usps_real hi) {
  lcg = lcg * 6364136223846793005ull + 1442695040888963407ull;
  return lo + (hi - lo) * (usps_real)((double)(lcg >> 11) / 9007199254740992.0);
}

#define SAME(a, b) (memcmp(&(a), &(b), sizeof(a)) == 0)

int main(void) {
  static const int controllers[] = {18, 19, 20, 21, 28, 29, 30, 31};
  int differ = 0, calls = 0, limited = 0, ci, sat, lim, n, i;
  for (ci = 0; ci < 8; ++ci) {
    for (sat = 0; sat < 2; ++sat) for (lim = 0; lim < 2; ++lim) {
      usps_sim_config c;
      int payload = controllers[ci] < 28;
      usps_paper_config(&c, controllers[ci]);
      c.gains.saturation = sat;
      /* [limits]: a floor near hover and a narrow cone, so that both act on some of the states */
      c.gains.limits = lim;
      c.gains.thrust_min = (c.params.m_q + (payload ? c.params.m_p : 0.0f)) * c.params.g;
      c.gains.tilt_max = 0.1f;
      for (n = 0; n < 200; ++n) {
        usps_real x[USPS_N_PAYLOAD_STATE], chibar[3], d[3];
        usps_reference r;
        usps_control whole;
        usps_command cmd;
        usps_torque tq;
        int nx = payload ? USPS_N_PAYLOAD_STATE : USPS_N_UAV_STATE, s1, s2, s3;
        const usps_real* Theta = x + (payload ? 10 : 6);
        for (i = 0; i < nx; ++i) x[i] = uniform(-0.6f, 0.6f);
        for (i = 0; i < 3; ++i) {
          chibar[i] = uniform(-1, 1); d[i] = uniform(-0.3f, 0.3f);
          r.qd[i] = uniform(-0.6f, 0.6f); r.dqd[i] = uniform(-0.6f, 0.6f); r.ddqd[i] = uniform(-0.6f, 0.6f);
          r.d3qd[i] = uniform(-0.6f, 0.6f); r.d4qd[i] = uniform(-0.6f, 0.6f);
        }
        r.psi_c = uniform(-0.6f, 0.6f); r.dpsi_c = uniform(-0.6f, 0.6f); r.ddpsi_c = uniform(-0.6f, 0.6f);
        usps_control once;
        usps_prepared prepared;
        int s4 = usps_prepare(&prepared, &c.params, &c.gains);
        s4 |= payload ? usps_prepared_payload(&prepared, &r, x, d, &once)
                      : usps_prepared_uav(&prepared, &r, x, chibar, d, &once);
        s1 = payload ? usps_control_payload(&c.params, &c.gains, &r, x, d, &whole)
                     : usps_control_uav(&c.params, &c.gains, &r, x, chibar, d, &whole);
        s2 = payload ? usps_command_payload(&c.params, &c.gains, &r, x, d, &cmd)
                     : usps_command_uav(&c.params, &c.gains, &r, x, chibar, d, &cmd);
        s3 = usps_attitude(&c.params, &c.gains, Theta, Theta + 3, &cmd, &tq);
        if (s1 != USPS_OK || s2 != USPS_OK || s3 != USPS_OK || s4 != USPS_OK) {
          printf("status %d %d %d %d\n", s1, s2, s3, s4);
          return 1;
        }
        ++calls;
        limited += whole.limited > 0;
        if (!SAME(whole.limited, cmd.limited) || !SAME(whole.Fc, cmd.Fc) || !SAME(whole.F, cmd.F) ||
            !SAME(whole.theta_c, cmd.theta_c) ||
            !SAME(whole.dtheta_c, cmd.dtheta_c) || !SAME(whole.ddtheta_c, cmd.ddtheta_c) ||
            !SAME(whole.tau_hat, tq.tau_hat) || !SAME(whole.tau, tq.tau) || !SAME(whole, once)) ++differ;
      }
    }
  }
  printf("%d %d %d\n", calls, differ, limited);
  return 0;
}
"""


@pytest.mark.toolchain
def test_split_loops_equal_the_one_call_step_in_single_precision_with_fma(tmp_path):
    src, exe = tmp_path / "split.c", tmp_path / "split"
    src.write_text(PROGRAM)
    flags = [f for f in STRICT if f != "-Wmissing-prototypes"]
    build = subprocess.run(["gcc", *flags, "-O2", "-mfma", "-DUSPS_SINGLE_PRECISION", f"-I{GENERATED}", str(src),
                            *map(str, sorted(GENERATED.glob("*.c"))), "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    probe = subprocess.run(["gcc", "-mfma", "-DUSPS_SINGLE_PRECISION", "-dM", "-E", "-x", "c", "-"], input="",
                           capture_output=True, text=True)
    assert "__FP_FAST_FMAF" in probe.stdout  # the build really takes the fma path
    calls, differ, limited = map(int, subprocess.run([str(exe)], capture_output=True, text=True,
                                                     check=True).stdout.split())
    assert calls == 8 * 2 * 2 * 200 and differ == 0, f"{differ} of {calls} split steps differ from the one-call step"
    assert limited > 1000  # the [limits] kernels were exercised with the projection acting
