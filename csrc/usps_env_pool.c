#define _POSIX_C_SOURCE 200809L
#include "usps_env_pool.h"

#include <pthread.h>
#include <sched.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

/* How long a worker that finished a step watches for the next before it sleeps: an env's Python between two steps
 * takes tens of microseconds, a wake from sleep as long again on a virtual machine. */
#define SPIN_NS 200000L
/* Chunks per thread: enough that a thread slowed by the machine's other load leaves its share to the others. */
#define CHUNKS_PER_THREAD 8
#define MIN_CHUNK 8

typedef struct {
  usps_sim_state* s;
  int n;
  const usps_env* e;
  const usps_real* action;
  float* obs;
  int n_obs;
  usps_real* reward;
  int* status;
  int* truncated;
  usps_real* t;
} job;

/* The fields marked atomic are read and written with __atomic builtins only; job, chunk and n_chunks are written by
 * the stepping thread before it publishes the step (release) and read by the workers after they see it (acquire). */
struct usps_env_pool {
  pthread_mutex_t lock; /* with wake: a sleeping worker's wait for the next step */
  pthread_cond_t wake;
  pthread_t workers[USPS_ENV_POOL_MAX_THREADS - 1];
  int n_workers;
  pid_t pid;          /* a forked child has none of the workers */
  unsigned long step; /* atomic: bumped once per step (and to stop) */
  int stop;           /* atomic */
  int busy;           /* atomic: a step is under way (one at a time per pool) */
  job job;
  int chunk, n_chunks;
  int next;    /* atomic: the next chunk to take */
  int running; /* atomic: workers still in the step */
  int result;  /* atomic: the first error of the step */
};

static void relax(void) {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  __asm__ __volatile__("yield");
#endif
}

static long now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (long)ts.tv_sec * 1000000000L + ts.tv_nsec;
}

static void take_chunks(usps_env_pool* p) {
  const job* j = &p->job;
  int c;
  while ((c = __atomic_fetch_add(&p->next, 1, __ATOMIC_RELAXED)) < p->n_chunks) {
    int a = c * p->chunk, m = j->n - a < p->chunk ? j->n - a : p->chunk;
    size_t o = (size_t)a;
    int status = usps_env_step(j->s + o, m, j->e, j->action + 4 * o, j->obs + o * (size_t)j->n_obs, j->n_obs,
                               j->reward + o, j->status + o, j->truncated + o, j->t != NULL ? j->t + o : NULL);
    if (status != USPS_OK) {
      int ok = USPS_OK;
      (void)__atomic_compare_exchange_n(&p->result, &ok, status, 0, __ATOMIC_RELAXED, __ATOMIC_RELAXED);
    }
  }
}

static void* worker(void* arg) {
  usps_env_pool* p = (usps_env_pool*)arg;
  unsigned long seen = 0;
  for (;;) {
    long until = now_ns() + SPIN_NS;
    int k = 0;
    while (__atomic_load_n(&p->step, __ATOMIC_ACQUIRE) == seen) {
      if ((++k & 255) == 0) { /* now and then: the time, and the core to whatever else wants it (a policy) */
        if (now_ns() >= until) break;
        sched_yield();
      }
      relax();
    }
    if (__atomic_load_n(&p->step, __ATOMIC_ACQUIRE) == seen) {
      pthread_mutex_lock(&p->lock);
      while (__atomic_load_n(&p->step, __ATOMIC_ACQUIRE) == seen) pthread_cond_wait(&p->wake, &p->lock);
      pthread_mutex_unlock(&p->lock);
    }
    seen = __atomic_load_n(&p->step, __ATOMIC_ACQUIRE);
    if (__atomic_load_n(&p->stop, __ATOMIC_ACQUIRE)) return NULL;
    take_chunks(p);
    __atomic_fetch_sub(&p->running, 1, __ATOMIC_RELEASE);
  }
}

/* The next step (or the stop) published to the workers, spinning or asleep. */
static void publish(usps_env_pool* p) {
  pthread_mutex_lock(&p->lock);
  __atomic_fetch_add(&p->step, 1, __ATOMIC_RELEASE);
  pthread_cond_broadcast(&p->wake);
  pthread_mutex_unlock(&p->lock);
}

static void stop_workers(usps_env_pool* p, int n_started) {
  int i;
  __atomic_store_n(&p->stop, 1, __ATOMIC_RELEASE);
  publish(p);
  for (i = 0; i < n_started; ++i) pthread_join(p->workers[i], NULL);
}

usps_env_pool* usps_env_pool_new(int threads) {
  usps_env_pool* p;
  int i;
  if (threads < 2 || threads > USPS_ENV_POOL_MAX_THREADS) return NULL;
  p = (usps_env_pool*)calloc(1, sizeof *p);
  if (p == NULL) return NULL;
  if (pthread_mutex_init(&p->lock, NULL) != 0) {
    free(p);
    return NULL;
  }
  if (pthread_cond_init(&p->wake, NULL) != 0) {
    pthread_mutex_destroy(&p->lock);
    free(p);
    return NULL;
  }
  p->n_workers = threads - 1;
  p->pid = getpid();
  for (i = 0; i < p->n_workers; ++i) {
    if (pthread_create(&p->workers[i], NULL, worker, p) != 0) {
      stop_workers(p, i);
      pthread_cond_destroy(&p->wake);
      pthread_mutex_destroy(&p->lock);
      free(p);
      return NULL;
    }
  }
  return p;
}

void usps_env_pool_free(usps_env_pool* p) {
  if (p == NULL) return;
  if (p->pid != getpid()) { /* a forked copy: its workers are the parent's, its lock may be held by them */
    free(p);
    return;
  }
  stop_workers(p, p->n_workers);
  pthread_cond_destroy(&p->wake);
  pthread_mutex_destroy(&p->lock);
  free(p);
}

int usps_env_pool_step(usps_env_pool* p, usps_sim_state* s, int n, const usps_env* e, const usps_real* action,
                       float* obs, int n_obs, usps_real* reward, int* status, int* truncated, usps_real* t) {
  int per, k = 0, result;
  if (p == NULL) return USPS_E_NULL;
  if (p->pid != getpid()) return USPS_E_CONFIG; /* forked: no worker would take a chunk */
  result = usps_env_step(s, 0, e, action, obs, n_obs, reward, status, truncated, t); /* its argument checks */
  if (result != USPS_OK) return result;
  if (n < 0) return USPS_E_CONFIG;
  if (__atomic_exchange_n(&p->busy, 1, __ATOMIC_ACQUIRE)) return USPS_E_CONFIG; /* a step from another thread */
  per = n / ((p->n_workers + 1) * CHUNKS_PER_THREAD);
  p->chunk = per > MIN_CHUNK ? per : MIN_CHUNK;
  p->n_chunks = (n + p->chunk - 1) / p->chunk;
  p->job.s = s;
  p->job.n = n;
  p->job.e = e;
  p->job.action = action;
  p->job.obs = obs;
  p->job.n_obs = n_obs;
  p->job.reward = reward;
  p->job.status = status;
  p->job.truncated = truncated;
  p->job.t = t;
  __atomic_store_n(&p->next, 0, __ATOMIC_RELAXED);
  __atomic_store_n(&p->result, USPS_OK, __ATOMIC_RELAXED);
  __atomic_store_n(&p->running, p->n_workers, __ATOMIC_RELAXED);
  publish(p);
  take_chunks(p);
  while (__atomic_load_n(&p->running, __ATOMIC_ACQUIRE) > 0) { /* the workers' last chunks */
    if ((++k & 1023) == 0) sched_yield();
    relax();
  }
  result = __atomic_load_n(&p->result, __ATOMIC_RELAXED);
  __atomic_store_n(&p->busy, 0, __ATOMIC_RELEASE);
  return result;
}
