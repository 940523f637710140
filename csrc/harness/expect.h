/* The C test harnesses' expectation: a failed one is printed and counted in failures, and the harness carries on
 * (its exit status says whether any failed). */
#ifndef USPS_HARNESS_EXPECT_H
#define USPS_HARNESS_EXPECT_H

#include <stdio.h>

static int failures = 0;

#define EXPECT(cond)                                           \
  do {                                                         \
    if (!(cond)) {                                             \
      printf("FAILED %s:%d: %s\n", __FILE__, __LINE__, #cond); \
      ++failures;                                              \
    }                                                          \
  } while (0)

#endif /* USPS_HARNESS_EXPECT_H */
