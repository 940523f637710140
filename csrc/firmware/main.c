/*
 * Bare-metal example: the generated controller and plant for the paper's Fig. 2(a) case with the PD
 * controller (18), run for 30 s on an emulated Cortex-M4F (QEMU mps2-an386, semihosting output).
 *
 * It prints the final state in micro-units as integers (no double arithmetic, no float printf), the
 * stack high-water mark of one controller step, of one simulator step and of the split loops (position loop
 * with Theta_c's exact derivatives, attitude loop) by stack painting, and the thrust and torque of the first
 * control tick.
 */
#include <stdint.h>
#include <stdio.h>

#include "usps_paper_config.h"
#include "usps_sim.h"

#define N_X (USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR)
#define PAINT_WORDS 8192 /* 32 KiB below the caller: more than any step needs (a full paint would mean a clipped measure) */
#define PAINT 0xA5A5A5A5u

static long micro(usps_real v) { return (long)(v * USPS_R(1e6)); }

/* Paint the unused stack below this frame, run f, and return how deep f reached (bytes, from the
 * address of a local here: a slight overestimate by this function's own frame). */
static unsigned stack_used(void (*f)(void* ctx), void* ctx) {
  volatile uint32_t marker = 0;
  volatile uint32_t* bottom = (volatile uint32_t*)((uintptr_t)&marker - PAINT_WORDS * 4u);
  unsigned i;
  for (i = 0; i < PAINT_WORDS - 16; ++i) bottom[i] = PAINT;
  f(ctx);
  for (i = 0; i < PAINT_WORDS && bottom[i] == PAINT; ++i) {
  }
  return (unsigned)((uintptr_t)&marker - (uintptr_t)&bottom[i]);
}

typedef struct {
  const usps_sim_config* cfg;
  const usps_real* x;
  usps_reference r; /* the caller's: evaluated before the measured step */
  usps_control out;
  int status;
} step_ctx;

static void control_once(void* p) {
  step_ctx* c = (step_ctx*)p;
  c->status = usps_control_payload(&c->cfg->params, &c->cfg->gains, &c->r, c->x, c->cfg->d, &c->out);
}

static void position_once(void* p) {
  step_ctx* c = (step_ctx*)p;
  usps_command cmd;
  c->status = usps_command_payload(&c->cfg->params, &c->cfg->gains, &c->r, c->x, c->cfg->d, &cmd);
}

static void attitude_once(void* p) {
  step_ctx* c = (step_ctx*)p;
  usps_command cmd;
  usps_torque tq;
  int i;
  for (i = 0; i < 3; ++i) {
    cmd.theta_c[i] = c->out.theta_c[i];
    cmd.dtheta_c[i] = c->out.dtheta_c[i];
    cmd.ddtheta_c[i] = c->out.ddtheta_c[i];
  }
  c->status = usps_attitude(&c->cfg->params, &c->cfg->gains, c->x + USPS_P_PHI, c->x + USPS_P_WX, &cmd, &tq);
}

static void sim_step_once(void* p) {
  step_ctx* c = (step_ctx*)p;
  usps_real x[N_X];
  int n, stop, i;
  for (i = 0; i < N_X; ++i) x[i] = c->x[i];
  c->status = usps_sim_run(c->cfg, x, USPS_R(0.005), 1, 1, NULL, NULL, &n, &stop);
}

int main(void) {
  usps_sim_config cfg;
  usps_real x0[N_X], x_log[2 * N_X];
  int n_samples = 0, stop = 0, status, i;
  const int n_steps = 6000; /* 30 s at dt = 5 ms */
  step_ctx ctx;
  unsigned ctrl_stack, sim_stack, position_stack, attitude_stack;

  usps_paper_config(&cfg, USPS_CTRL_PD_18);
  for (i = 0; i < N_X; ++i) x0[i] = USPS_R(0.0);
  x0[USPS_P_QX] = USPS_R(-0.5);
  x0[USPS_P_QZ] = USPS_R(1.5);
  x0[USPS_P_G1] = USPS_R(0.08726646259971647);
  x0[USPS_P_G2] = USPS_R(-0.08726646259971647);

  ctx.cfg = &cfg;
  ctx.x = x0;
  usps_trajectory_eval(&cfg.traj, USPS_R(0.0), &ctx.r);
  ctrl_stack = stack_used(control_once, &ctx);
  printf("first tick: status %d F_uN %ld tau_unm %ld %ld %ld\n", ctx.status, micro(ctx.out.F), micro(ctx.out.tau[0]),
         micro(ctx.out.tau[1]), micro(ctx.out.tau[2]));
  sim_stack = stack_used(sim_step_once, &ctx);
  printf("stack: control step %u bytes, simulator step %u bytes\n", ctrl_stack, sim_stack);
  position_stack = stack_used(position_once, &ctx);
  attitude_stack = stack_used(attitude_once, &ctx);
  printf("stack: position loop %u bytes, attitude loop %u bytes\n", position_stack, attitude_stack);

  status = usps_sim_run(&cfg, x0, USPS_R(0.005), n_steps, n_steps, x_log, NULL, &n_samples, &stop);
  printf("run: status %d (%s) stop_step %d samples %d\n", status, usps_status_str(status), stop, n_samples);
  for (i = 0; i < N_X; ++i) printf("x[%d] %ld\n", i, micro(x_log[N_X + i]));
  return status;
}
