/*
 * C test harness for the generated code, run under valgrind memcheck by the tests: closed-loop runs of
 * both plants, the batch API, and the error paths (NULL, NaN, out-of-domain, bad configuration).
 * Exit status 0 when every expectation holds; each failed expectation is printed.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "expect.h"
#include "usps_paper_config.h"
#include "usps_sim.h"

int main(void) {
#define USPS_LIST_ITEM(c) c,
  static const int controllers[] = {USPS_FOR_EACH_CONTROLLER(USPS_LIST_ITEM)};
  usps_sim_config c, batch_cfg[4];
  usps_real x0[4 * 19], xf[4 * 19], x_log[11 * 19], aux[11 * USPS_N_LOG], ms[4], mt[4], ts[4];
  int st[4], stop_steps[4], n, stop, k, i, s;

  for (k = 0; k < USPS_N_CONTROLLERS; ++k) {
    int nx;
    usps_paper_config(&c, controllers[k]);
    nx = usps_sim_state_size(c.gains.controller);
    EXPECT(nx == (usps_controller_has_payload(controllers[k]) ? USPS_N_PAYLOAD_STATE : USPS_N_UAV_STATE) +
                     USPS_N_CHIBAR);
    for (i = 0; i < nx; ++i) x0[i] = USPS_R(0.0);
    x0[0] = USPS_R(-0.5);
    x0[2] = USPS_R(1.5);
    s = usps_sim_run(&c, x0, USPS_R(0.01), 3000, 300, x_log, aux, &n, &stop);
    EXPECT(s == USPS_OK && n == 11 && stop == 3000);
    EXPECT(fabs((double)x_log[10 * nx + 0] - 0.5) < 0.02); /* 30 s: every controller has settled */
  }

  /* batch: four runs, one config per run */
  for (k = 0; k < 4; ++k) {
    usps_paper_config(&batch_cfg[k], 20);
    for (i = 0; i < 19; ++i) x0[k * 19 + i] = USPS_R(0.0);
    x0[k * 19 + 3] = USPS_R(0.05) * (usps_real)k;
  }
  s = usps_sim_batch(batch_cfg, 4, x0, 4, USPS_R(0.01), 500, USPS_R(0.02), xf, st, stop_steps, ms, mt, ts);
  EXPECT(s == USPS_OK);
  for (k = 0; k < 4; ++k) EXPECT(st[k] == USPS_OK && stop_steps[k] == 500 && mt[k] > 0);

  /* error paths */
  usps_paper_config(&c, 18);
  for (i = 0; i < 19; ++i) x0[i] = USPS_R(0.0);
  EXPECT(usps_sim_run(NULL, x0, USPS_R(0.01), 10, 1, NULL, NULL, &n, &stop) == USPS_E_NULL);
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.0), 10, 1, NULL, NULL, &n, &stop) == USPS_E_CONFIG);
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 0, NULL, NULL, &n, &stop) == USPS_E_CONFIG);
  x0[3] = (usps_real)NAN;
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 1, x_log, aux, &n, &stop) == USPS_E_NONFINITE && n == 0);
  x0[3] = USPS_R(1.6);
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 1, x_log, aux, &n, &stop) == USPS_E_SWING);
  x0[3] = USPS_R(0.0);
  x0[11] = USPS_R(1.5707963);
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 1, x_log, aux, &n, &stop) == USPS_E_PITCH);
  x0[11] = USPS_R(0.0);
  c.params.l = USPS_R(-1.0);
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 1, x_log, aux, &n, &stop) == USPS_E_PARAM);
  usps_paper_config(&c, 18);
  c.gains.alpha = USPS_R(0.0);
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 1, x_log, aux, &n, &stop) == USPS_E_GAIN);
  usps_paper_config(&c, 27);
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 1, x_log, aux, &n, &stop) == USPS_E_CONFIG);
  usps_paper_config(&c, 18);
  x0[2] = USPS_R(20.0); /* 17.5 m above the target: (18) commands F_cz < 0 */
  EXPECT(usps_sim_run(&c, x0, USPS_R(0.01), 10, 1, x_log, aux, &n, &stop) == USPS_E_THRUST_DIR);
  EXPECT(strcmp(usps_status_str(USPS_E_SLACK), "") != 0 && strcmp(usps_status_str(99), "unknown status") == 0);

  printf("%d failures\n", failures);
  return failures != 0;
}
