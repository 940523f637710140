/* The layout of a run of the simulator (usps_sim_state, usps_sim.h): in a header so that a caller can hold runs
 * (on its stack, in an array: no heap) and the runtime can step them where they are. Its fields are the runtime's
 * (usps_sim.c): read a run through usps_sim_advance and usps_env_observe, never its fields. Included by usps_sim.h
 * after the types it holds. Hand-written runtime: derive copies it into generated/. */
#ifndef USPS_RUN_H
#define USPS_RUN_H

#include "usps_layout.h"

#define USPS_MAX_STATE (USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR)
#define USPS_N_TETHER 6 /* tether.model = s2: r = (p - q)/l and r' after the rotors */
#define USPS_MAX_EXT (USPS_MAX_STATE + USPS_N_ROTORS + USPS_N_TETHER)

typedef struct {
  usps_real max_swing;
  usps_real min_tension;
  usps_real t_settle;
  usps_real settle_tol;
} usps_run_stats;

/* Dryden gusts (derive/wind.py): along the mean wind (first order), across it and vertical (second order). */
typedef struct {
  usps_real a1, s1;                  /* along: x' = a1 x + s1 n */
  usps_real Phi[2][4], L[2][3], c[2][2]; /* across [0], vertical [1]: x' = Phi x + L n, y = c . x */
  usps_real sigma[3];                /* along, across, vertical (m/s) */
  usps_real along[2];                /* the horizontal along-wind unit vector */
  usps_real xu, x[2][2];
} usps_gust;

/* One command of the loop: the controller's outputs and the wrench it hands to the actuators. */
typedef struct {
  usps_control c;
  usps_real F, tau[3];  /* after thrust_max / torque_max */
  usps_rotors rotors;   /* its allocation (actuators on) */
} usps_run_command;

typedef struct {
  const usps_sim_config* cfg;
  usps_real pv[USPS_N_PARAMS], wind[3];
  uint64_t noise_key[2], wind_key[2], sensor_key[2];
  int has_payload, n_plant, n_x, n_ext, ticks, lag, noisy, turbulent, dragged;
  int imu_steps;       /* integration steps per sensor sample (0: no sensors) */
  int gyro_sampled;    /* 1 once gyro holds a sample: the controller's body rate at a tick */
  usps_real gyro[3];
  int applied; /* the queue slot of the command the plant gets now (an index: the loop holds no pointer into itself,
                  so a run's state can be copied: usps_sim_start) */
  int depth;   /* the queue's slots in use: delay_periods + 1 */
  usps_real measured[USPS_N_PAYLOAD_STATE];
  usps_gust g;
  usps_flight_controller fc;  /* the estimators and the disturbance the controller is told */
  int s2;          /* tether.model = s2: r, r' at x[tail] (the gamma slots follow them: tether_chart) */
  int hybrid;      /* tether.slack = hybrid */
  int taut;        /* the cable holds (always, but in a hybrid run's slack phases) */
  int tail;        /* where r starts in the extended state */
  int n_events;    /* the hybrid tether's events so far, the first event_capacity of them written to events */
  int event_capacity;
  usps_tether_event* events;
  usps_run_command queue[USPS_MAX_DELAY + 1]; /* ring of the commands in flight; last: a stepped run copies its used slots */
} usps_flight_loop;

/* A run in progress: the loop, the extended state and its first RK4 stage, the statistics. */
struct usps_sim_state {
  usps_real xe[USPS_MAX_EXT], k1[USPS_MAX_EXT], xt[USPS_MAX_EXT], aux[USPS_N_LOG]; /* xt: a step's stage state */
  usps_real dt;
  int step;
  int status;  /* the status that ended a stepped run (usps_sim_advance), USPS_OK while it goes on */
  int pending; /* k1 and the command's columns of aux wait for the tick's command (usps_env_step) */
  usps_reference ref; /* while pending: the reference at step (the observation's; aux holds only q_d of it) */
  usps_run_stats st;
  usps_flight_loop lp; /* last, its queue last: the part of the queue a run's delay leaves unused is never copied */
};

#endif /* USPS_RUN_H */
