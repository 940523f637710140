/*
 * Processor-in-the-loop: the generated flight controller (the controller with the estimators its
 * configuration turns on) on an emulated Cortex-M4F (QEMU mps2-an386, -icount shift=0), driven over
 * semihosting stdin/stdout by the host simulator (usps.pil, `make pil`), one request per line, every number
 * the hex of its bits (exact both ways):
 *
 *   host: G <byte offset> <bytes>          bytes of the usps_sim_config at this offset (its pointer-free parts)
 *   host: W <byte offset> <bytes>          bytes of the waypoint table, if the reference has one
 *   fw:   g
 *   host: R <1: waypoints, 0: none>        point the reference at the table, reset the flight controller
 *   fw:   r <status>
 *   host: S <t> <h> <x_measured...> <chibar[3]>
 *   fw:   s <status> <instructions> <the usps_control fields...>
 *   host: A <F_applied>
 *   fw:   a <status> <instructions>
 *   host: Q
 *
 * It first prints where the parts of usps_sim_config sit on this target (the pointers make the layout differ
 * from a 64-bit host's, and so does the padding before the 8-byte aligned flight table): `pil <offsetof traj>
 * <offsetof traj.waypoints> <offsetof d> <offsetof flight> <offsetof external> <sizeof usps_waypoints>
 * <usps_real bytes> <payload state entries>`; the host maps its own layout onto it.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "usps_sim.h"

#define SYST_CSR (*(volatile uint32_t*)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t*)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t*)0xE000E018u)
#define INSTRUCTIONS_PER_TICK 40u
#define N_IN (2 + USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR)
#define N_OUT ((int)(sizeof(usps_control) / sizeof(usps_real)))

/* the protocol carries usps_real as 32-bit words: a single-precision build only */
typedef char usps_pil_needs_single_precision[sizeof(usps_real) == 4 ? 1 : -1];

static char line[4096];

static uint32_t elapsed(uint32_t from, uint32_t to) { return (from - to) & 0x00FFFFFFu; }

static usps_real real_of(uint32_t bits) {
  usps_real v;
  memcpy(&v, &bits, sizeof v);
  return v;
}

static uint32_t bits_of(usps_real v) {
  uint32_t bits;
  memcpy(&bits, &v, sizeof bits);
  return bits;
}

/* the hex words after the request letter; returns how many were read */
static int words(const char* s, uint32_t* out, int max) {
  char* end;
  int n = 0;
  while (n < max) {
    unsigned long v = strtoul(s, &end, 16);
    if (end == s) break;
    out[n++] = (uint32_t)v;
    s = end;
  }
  return n;
}

int main(void) {
  usps_sim_config cfg;
  usps_flight_controller fc;
  usps_waypoints wp;
  usps_real x[USPS_N_PAYLOAD_STATE] = {0}, chibar[USPS_N_CHIBAR] = {0};
  usps_control out;
  uint32_t w[N_IN];
  memset(&cfg, 0, sizeof cfg);
  memset(&fc, 0, sizeof fc);
  memset(&wp, 0, sizeof wp);
  setvbuf(stdout, NULL, _IONBF, 0);
  SYST_RVR = 0x00FFFFFFu;
  SYST_CVR = 0u;
  SYST_CSR = 0x5u;
  printf("pil %lx %lx %lx %lx %lx %lx %lx %x\n", (unsigned long)offsetof(usps_sim_config, traj),
         (unsigned long)offsetof(usps_trajectory, waypoints), (unsigned long)offsetof(usps_sim_config, d),
         (unsigned long)offsetof(usps_sim_config, flight), (unsigned long)offsetof(usps_sim_config, external),
         (unsigned long)sizeof(usps_waypoints),
         (unsigned long)sizeof(usps_real), USPS_N_PAYLOAD_STATE);
  while (fgets(line, sizeof line, stdin) != NULL) {
    if (line[0] == 'G' || line[0] == 'W') {
      unsigned char* into = line[0] == 'G' ? (unsigned char*)&cfg : (unsigned char*)&wp;
      unsigned long offset, size = line[0] == 'G' ? offsetof(usps_sim_config, external) : sizeof wp;
      char* p;
      offset = strtoul(line + 1, &p, 16);
      while (*p == ' ') ++p;
      while (p[0] != '\0' && p[1] != '\0' && p[0] != '\n' && offset < size) {
        char byte[3] = {p[0], p[1], '\0'};
        into[offset++] = (unsigned char)strtoul(byte, NULL, 16);
        p += 2;
      }
      printf("g\n");
    } else if (line[0] == 'R') {
      memset(&cfg.external, 0, sizeof cfg.external);
      cfg.traj.waypoints = strtoul(line + 1, NULL, 16) ? &wp : NULL;
      printf("r %x\n", (unsigned)usps_flight_controller_reset(&cfg, &fc));
    } else if (line[0] == 'S') {
      int i, n = words(line + 1, w, N_IN), nx = n - 2 - USPS_N_CHIBAR, status;
      uint32_t t0, t1;
      usps_real* o = (usps_real*)&out;
      if (nx != USPS_N_PAYLOAD_STATE && nx != USPS_N_UAV_STATE) {
        printf("s %x 0\n", (unsigned)USPS_E_CONFIG);
        continue;
      }
      for (i = 0; i < nx; ++i) x[i] = real_of(w[2 + i]);
      for (i = 0; i < USPS_N_CHIBAR; ++i) chibar[i] = real_of(w[2 + nx + i]);
      memset(&out, 0, sizeof out);
      t0 = SYST_CVR;
      status = usps_flight_controller_step(&cfg, &fc, real_of(w[0]), real_of(w[1]), x, chibar, &out);
      t1 = SYST_CVR;
      printf("s %x %lx", (unsigned)status, (unsigned long)(elapsed(t0, t1) * INSTRUCTIONS_PER_TICK));
      for (i = 0; i < N_OUT; ++i) printf(" %lx", (unsigned long)bits_of(o[i]));
      printf("\n");
    } else if (line[0] == 'A') {
      uint32_t F, t0, t1;
      int status;
      words(line + 1, &F, 1);
      t0 = SYST_CVR;
      status = usps_flight_controller_applied(&cfg, &fc, x, real_of(F));
      t1 = SYST_CVR;
      printf("a %x %lx\n", (unsigned)status, (unsigned long)(elapsed(t0, t1) * INSTRUCTIONS_PER_TICK));
    } else if (line[0] == 'Q') {
      break;
    }
  }
  return 0;
}
