/* Host-side helper for usps.gym: a vector env's runs stepped by threads that live as long as the env, so that a
 * step costs one C call and no thread hand-off through Python (a ThreadPoolExecutor's cost 10 % of a 1 024-env
 * step). Not embedded code: it uses POSIX threads and the heap, and the firmware never links it. */
#ifndef USPS_ENV_POOL_H
#define USPS_ENV_POOL_H

#include "usps_sim.h"

/* usps-cdef-begin */
typedef struct usps_env_pool usps_env_pool;
#define USPS_ENV_POOL_MAX_THREADS 64
/* A pool of threads - 1 workers (threads in 2..USPS_ENV_POOL_MAX_THREADS): NULL if the threads or their memory
 * cannot be had. */
usps_env_pool* usps_env_pool_new(int threads);
/* Stops and joins the workers and frees the pool (NULL: nothing; in a forked child only the memory). */
void usps_env_pool_free(usps_env_pool* pool);
/* usps_env_step over runs s[0..n-1] (its arguments, indexed the same), the caller's thread and the workers taking
 * chunks of runs as they come: each run is stepped by one thread, so what a run gives does not depend on which.
 * One step at a time per pool. Returns the first error usps_env_step returned for a chunk (USPS_OK if none),
 * USPS_E_NULL without a pool, USPS_E_CONFIG for a step while another is under way or in a forked child. */
int usps_env_pool_step(usps_env_pool* pool, usps_sim_state* s, int n, const usps_env* e, const usps_real* action,
                       float* obs, int n_obs, usps_real* reward, int* status, int* truncated, usps_real* t);
/* usps-cdef-end */

#endif /* USPS_ENV_POOL_H */
