/* The paper's Section V parameters, Fig. 2 gains and target, as a simulator configuration: shared by the
 * firmware example and the C test harness. */
#ifndef USPS_PAPER_CONFIG_H
#define USPS_PAPER_CONFIG_H

#include <string.h>

#include "usps_sim.h"

/* m_q = 1.121 kg, m_p = 0.2 kg (0 for the UAV controllers), l = 1 m, J = diag(0.01, 0.0082, 0.0148);
 * k_c1 = 2, k_c2 = 4, k_tau1 = 2, k_tau2 = 4, alpha = 0.8; q_d = (0.5, 1, 2.5) m. */
static void usps_paper_config(usps_sim_config* c, int controller) {
  int i;
  memset(c, 0, sizeof *c);
  c->params.m_q = USPS_R(1.121);
  c->params.m_p = usps_controller_has_payload(controller) == 1 ? USPS_R(0.2) : USPS_R(0.0);
  c->params.l = USPS_R(1.0);
  c->params.g = USPS_R(9.81);
  c->params.J[0] = USPS_R(0.01);
  c->params.J[1] = USPS_R(0.0082);
  c->params.J[2] = USPS_R(0.0148);
  c->gains.controller = controller;
  c->gains.saturation = USPS_SAT_TANH;
  for (i = 0; i < 3; ++i) {
    c->gains.kc1[i] = USPS_R(2.0);
    c->gains.kc2[i] = USPS_R(4.0);
    c->gains.kc3[i] = USPS_R(4.0);
    c->gains.ki[i] = USPS_R(0.2);
    c->gains.ktau1[i] = USPS_R(2.0);
    c->gains.ktau2[i] = USPS_R(4.0);
  }
  c->gains.alpha = USPS_R(0.8);
  c->gains.sat_level = USPS_R(1.0);
  c->traj.center[0] = USPS_R(0.5);
  c->traj.center[1] = USPS_R(1.0);
  c->traj.center[2] = USPS_R(2.5);
  c->stop_on_slack = 1;
}

#endif /* USPS_PAPER_CONFIG_H */
