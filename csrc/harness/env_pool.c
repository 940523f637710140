/*
 * C test of usps_env_pool (csrc/usps_env_pool.c), built with ThreadSanitizer by the tests: a batch of env runs
 * stepped by pools of 2 and 3 threads gives, byte for byte, what usps_env_step gives on one thread (one run refused
 * for a NaN action among them), and the pool's argument checks. Exit status 0 when every expectation holds.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "expect.h"
#include "usps_env_pool.h"
#include "usps_paper_config.h"

#define N_RUNS 37 /* not a multiple of any chunk: the last chunk is short */
#define N_STEPS 30
#define N_OBS (USPS_N_PAYLOAD_STATE + 6)

/* A step's outputs (a run's state holds padding no step writes: the outputs are what is compared). */
typedef struct {
  float obs[N_RUNS * N_OBS];
  usps_real reward[N_RUNS], t[N_RUNS];
  int status[N_RUNS], truncated[N_RUNS];
} outputs;

typedef struct {
  usps_sim_state runs[N_RUNS];
  outputs out;
} batch;

static usps_sim_config cfg;
static usps_control hover; /* the command of tick 0, before the first action */
static usps_env env;
static usps_real actions[N_STEPS][4 * N_RUNS];
static batch serial, pooled;
static outputs serial_out[N_STEPS];

static void start(batch* b) {
  usps_real x0[USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR] = {USPS_R(0.0)};
  int j;
  memset(b, 0, sizeof *b);
  x0[2] = USPS_R(1.0);
  for (j = 0; j < N_RUNS; ++j) {
    x0[3] = USPS_R(0.01) * (usps_real)j; /* gamma_1: every run its own */
    EXPECT(usps_sim_start(&b->runs[j], &cfg, x0, USPS_R(0.005)) == USPS_OK);
  }
}

static int step(usps_env_pool* pool, batch* b, const usps_real* a) {
  outputs* o = &b->out;
  return pool == NULL ? usps_env_step(b->runs, N_RUNS, &env, a, o->obs, N_OBS, o->reward, o->status, o->truncated, o->t)
                      : usps_env_pool_step(pool, b->runs, N_RUNS, &env, a, o->obs, N_OBS, o->reward, o->status,
                                           o->truncated, o->t);
}

int main(void) {
  usps_env_pool* pool;
  int threads, k, i;
  usps_paper_config(&cfg, 20);
  cfg.flight.control_period = USPS_R(0.01);
  hover.F = (cfg.params.m_q + cfg.params.m_p) * cfg.params.g;
  cfg.external.step = usps_sim_hold; /* the action is the tick's command */
  cfg.external.ctx = &hover;
  for (i = 0; i < 4; ++i) {
    env.scale[i] = USPS_R(1.0);
    env.weights[i] = USPS_R(1.0);
  }
  env.offset[0] = USPS_R(18.0);
  env.scale[0] = USPS_R(9.0);
  env.duration = USPS_R(0.2);
  env.period = USPS_R(0.01);
  env.ticks = 2;
  env.mode = USPS_COMMAND_WRENCH;
  for (k = 0; k < N_STEPS; ++k) {
    for (i = 0; i < 4 * N_RUNS; ++i) actions[k][i] = USPS_R(0.3) * (usps_real)sin(0.7 * (double)(k * 4 * N_RUNS + i));
  }
  actions[5][4 * 11 + 2] = (usps_real)NAN; /* run 11 is refused at step 5 */

  start(&serial);
  for (k = 0; k < N_STEPS; ++k) {
    EXPECT(step(NULL, &serial, actions[k]) == USPS_OK);
    serial_out[k] = serial.out;
  }
  EXPECT(serial.out.status[11] == USPS_E_NONFINITE && serial.out.status[12] == USPS_OK);
  EXPECT(serial_out[19].truncated[12] == 1); /* 20 steps of 0.01 s: the duration */

  for (threads = 2; threads <= 3; ++threads) {
    pool = usps_env_pool_new(threads);
    EXPECT(pool != NULL);
    if (pool == NULL) continue;
    start(&pooled);
    for (k = 0; k < N_STEPS; ++k) {
      EXPECT(step(pool, &pooled, actions[k]) == USPS_OK);
      EXPECT(memcmp(&serial_out[k], &pooled.out, sizeof pooled.out) == 0);
    }
    /* the pool's checks are usps_env_step's */
    EXPECT(usps_env_pool_step(pool, pooled.runs, N_RUNS, NULL, actions[0], pooled.out.obs, N_OBS, pooled.out.reward,
                              pooled.out.status, pooled.out.truncated, pooled.out.t) == USPS_E_NULL);
    EXPECT(usps_env_pool_step(pool, pooled.runs, -1, &env, actions[0], pooled.out.obs, N_OBS, pooled.out.reward,
                              pooled.out.status, pooled.out.truncated, pooled.out.t) == USPS_E_CONFIG);
    EXPECT(usps_env_pool_step(pool, pooled.runs, 0, &env, actions[0], pooled.out.obs, N_OBS, pooled.out.reward,
                              pooled.out.status, pooled.out.truncated, NULL) == USPS_OK);
    usps_env_pool_free(pool);
  }
  EXPECT(usps_env_pool_step(NULL, pooled.runs, N_RUNS, &env, actions[0], pooled.out.obs, N_OBS, pooled.out.reward,
                            pooled.out.status, pooled.out.truncated, pooled.out.t) == USPS_E_NULL);
  EXPECT(usps_env_pool_new(1) == NULL && usps_env_pool_new(USPS_ENV_POOL_MAX_THREADS + 1) == NULL);
  usps_env_pool_free(NULL);
  printf("%d failures\n", failures);
  return failures != 0;
}
