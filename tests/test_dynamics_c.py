"""The generated dynamics C against the SymPy derivation, and physics on the C outputs."""

import zlib

import numpy as np
import pytest
import sympy as sp

from derive import model
from usps.core import bindings
from usps.settings.config import Params

N_STATES = 1000
GAMMA_MAX = np.deg2rad(80.0)
# worst single-precision relative error against double at |γ| ≤ 80°, per function (see the issue note)
SINGLE_BOUND = 5e-6  # measured 6.5e-7 (M⁻¹ at |γ₂| ≈ 80°); tension taken relative to its terms


class AllOutputs:
    """The bindings' generic call, every output as a list (the strict builds are test_c_builds.py's)."""

    def __init__(self, precision):
        self.L = bindings.lib(precision)
        self.lib = self.L.lib

    def __call__(self, name, *inputs):
        out = self.L.call(name, *inputs)
        return [np.asarray(o, float) for o in (out if isinstance(out, list) else [out])]


@pytest.fixture(scope="module")
def libs():
    return AllOutputs("double"), AllOutputs("single")


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        xi1 = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-GAMMA_MAX, GAMMA_MAX, 2)])
        xi2 = rng.uniform(-2, 2, 5)
        F = rng.uniform(-20, 20, 3)
        p = np.array([rng.uniform(0.3, 3.0), rng.uniform(0.05, 2.0), rng.uniform(0.2, 3.0), rng.uniform(1.0, 10.0)])
        yield xi1, xi2, F, p


def lambdified():
    """The SymPy expressions, evaluated independently of CasADi (lambdify to NumPy)."""
    x1, x2, F, P = model.xi1, model.xi2, model.F, model.PARAMS
    acc = model.accelerations()
    return {
        "usps_M": (sp.lambdify((x1, P), model.mass_matrix()), lambda a: (a[0], a[3])),
        "usps_Minv": (sp.lambdify((x1, P), model.mass_matrix_inverse()), lambda a: (a[0], a[3])),
        "usps_C": (sp.lambdify((x1, x2, P), model.coriolis_matrix()), lambda a: (a[0], a[1], a[3])),
        "usps_G": (sp.lambdify((x1, P), model.gravity_vector()), lambda a: (a[0], a[3])),
        "usps_fdyn": (sp.lambdify((x1, x2, F, P), acc), lambda a: a),
        "usps_tension": (sp.lambdify((x1, x2, F, P), model.tether_tension(acc)), lambda a: a),
        "usps_energy": (sp.lambdify((x1, x2, P), [model.kinetic_energy(), model.potential_energy()]),
                        lambda a: (a[0], a[1], a[3])),
    }


def rel_err(a, b):
    a, b = np.ravel(np.asarray(a, float)), np.ravel(np.asarray(b, float))
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300)


def test_both_precisions_are_built(libs):
    dbl, sgl = libs
    assert dbl.lib.usps_fdyn_n_in() == 4 and sgl.lib.usps_fdyn_n_in() == 4


def test_every_function_matches_sympy_in_double(libs):
    dbl, _ = libs
    worst = {}
    for name, (f, pick) in lambdified().items():
        for args in random_states(N_STATES, seed=zlib.crc32(name.encode())):
            got = dbl(name, *pick(args))[0]
            want = np.array(f(*pick(args)), dtype=float)
            worst[name] = max(worst.get(name, 0.0), rel_err(got, want))
    assert max(worst.values()) <= 1e-12, worst


def tension_scale(args):
    """The size of the terms the tension is the difference of: m_p (g + |F|/m_t + l |γ̇|²)."""
    _, xi2, F, p = args
    return p[1] * (p[3] + np.linalg.norm(F) / (p[0] + p[1]) + p[2] * (xi2[3] ** 2 + xi2[4] ** 2))


def test_single_precision_error_is_bounded(libs):
    """Relative to each output's norm; the tension, which crosses zero, relative to its terms' size."""
    dbl, sgl = libs
    worst = {}
    for name, (_, pick) in lambdified().items():
        for args in random_states(300, seed=7):
            got, want = sgl(name, *pick(args))[0], dbl(name, *pick(args))[0]
            scale = max(np.linalg.norm(want), tension_scale(args) if name == "usps_tension" else 0.0)
            worst[name] = max(worst.get(name, 0.0), np.linalg.norm(got - want) / scale)
    print("worst single-precision relative error: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= SINGLE_BOUND


def test_mass_matrix_symmetric_and_inverse(libs):
    dbl, _ = libs
    for xi1, _, _, p in random_states(N_STATES, seed=11):
        M = dbl("usps_M", xi1, p)[0]
        Minv = dbl("usps_Minv", xi1, p)[0]
        assert np.array_equal(M, M.T)
        assert np.abs(M @ Minv - np.eye(5)).max() < 1e-10 * np.linalg.cond(M)


def test_fdyn_satisfies_equations_of_motion(libs):
    """M ξ̇₂ + C ξ₂ + G = u with every term from the C outputs themselves."""
    dbl, _ = libs
    for xi1, xi2, F, p in random_states(N_STATES, seed=5):
        acc = dbl("usps_fdyn", xi1, xi2, F, p)[0]
        M, C, G = dbl("usps_M", xi1, p)[0], dbl("usps_C", xi1, xi2, p)[0], dbl("usps_G", xi1, p)[0]
        r = M @ acc + C @ xi2 + G - np.concatenate([F, [0, 0]])
        assert np.abs(r).max() < 1e-11 * (1 + np.abs(M @ acc).max())


def rk4(f, x, dt):
    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_energy_conserved_without_thrust(libs):
    dbl, _ = libs
    p = np.array(Params().vector)
    x = np.array([0, 0, 0, 0.6, -0.4, 0.3, -0.2, 0.1, 0.5, -0.8])

    def f(x):
        return np.concatenate([x[5:], dbl("usps_fdyn", x[:5], x[5:], np.zeros(3), p)[0]])

    def energy(x):
        return dbl("usps_energy", x[:5], x[5:], p)[0].sum()

    e0 = energy(x)
    drift = 0.0
    for _ in range(2000):  # 2 s at dt = 1 ms
        x = rk4(f, x, 1e-3)
        drift = max(drift, abs(energy(x) - e0))
    assert drift < 1e-9 * max(1.0, abs(e0)), drift


def test_tension_at_hover_and_through_zero(libs):
    """At rest with γ = 0 the payload feels T = m_p F_z / m_t (hand derivation): m_p g at hover, 0 at F_z = 0."""
    dbl, _ = libs
    p = np.array(Params().vector)
    m_t = p[0] + p[1]
    rest = np.zeros(5)
    assert dbl("usps_tension", rest, rest, [0, 0, m_t * p[3]], p)[0][0] == pytest.approx(p[1] * p[3], rel=1e-14)
    Fz = np.linspace(m_t * p[3], -m_t * p[3], 41)
    T = np.array([dbl("usps_tension", rest, rest, [0, 0, fz], p)[0][0] for fz in Fz])
    assert np.allclose(T, p[1] * Fz / m_t, rtol=1e-13, atol=1e-13)
    assert T[0] > 0 and T[-1] < 0 and np.all(np.diff(T) < 0)


def test_hover_linearisation_function(libs):
    dbl, _ = libs
    p = np.array(Params().vector)
    A, B = dbl("usps_hover_AB", p)
    x0, u0 = np.zeros(10), np.array([0, 0, (p[0] + p[1]) * p[3]])

    def rhs(x, u):
        return np.concatenate([x[5:], dbl("usps_fdyn", x[:5], x[5:], u, p)[0]])

    h = 1e-6
    A_num = np.column_stack([(rhs(x0 + h * e, u0) - rhs(x0 - h * e, u0)) / (2 * h) for e in np.eye(10)])
    B_num = np.column_stack([(rhs(x0, u0 + h * e) - rhs(x0, u0 - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.allclose(A, A_num, atol=1e-7) and np.allclose(B, B_num, atol=1e-7)


@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("aero", [False, True])
def test_the_logged_plants_are_the_separate_kernels_bit_for_bit(libs, precision, aero):
    """usps_plant_payload(_aero)_logged, the simulator's first stage, gives exactly what the plant, usps_tension(_aero)
    at F R e_z (R e_z from usps_thrust_vector, times F in C as the simulator did) and usps_tether_direction give."""
    L = libs[precision == "single"]
    rng = np.random.default_rng(7)
    suffix = "_aero" if aero else ""
    for xi1, xi2, _, p in random_states(200, seed=3):
        x = np.concatenate([xi1, xi2, rng.uniform(-0.6, 0.6, 3), rng.uniform(-2, 2, 3)])
        F, tau, d, J = rng.uniform(0, 30), rng.uniform(-0.1, 0.1, 3), rng.uniform(-1, 1, 3), rng.uniform(0.005, 0.05, 3)
        air = [rng.uniform(-5, 5, 3), rng.uniform(0, 0.3, 2)] if aero else []
        xdot, T, n = L(f"usps_plant_payload{suffix}_logged", x, F, tau, d, *air, p, J)
        real = np.dtype(L.L.dtype).type
        force = L("usps_thrust_vector", x[10:13])[0].astype(real) * real(F)
        assert np.array_equal(xdot, L(f"usps_plant_payload{suffix}", x, F, tau, d, *air, p, J)[0])
        assert np.array_equal(T, L(f"usps_tension{suffix}", x[:5], x[5:10], force, *air, p)[0])
        assert np.array_equal(n, L("usps_tether_direction", x[[3, 4, 8, 9]])[0])


LOGGED_PROGRAM = r"""
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "usps_dynamics.h"

static double worst = 0; /* |a - b| / max(|b|, 1), the largest */
static void compare(const usps_real* a, const usps_real* b, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    double e = fabs((double)a[i] - (double)b[i]) / fmax(fabs((double)b[i]), 1.0);
    if (e > worst) worst = e;
  }
}

static unsigned long long lcg = 88172645463325252ull;
static usps_real uniform(usps_real lo, usps_real hi) {
  lcg = lcg * 6364136223846793005ull + 1442695040888963407ull;
  return lo + (hi - lo) * (usps_real)((double)(lcg >> 11) / 9007199254740992.0);
}

int main(void) {
  int differ = 0, k, i, aero;
  for (k = 0; k < 400; ++k) {
    usps_real x[16], F = uniform(0, 30), tau[3], d[3], p[4], J[3], wind[3], air[2], rez[3], force[3];
    usps_real xdot[16], xdot1[16], T, T1, n[6], n1[6], g[4];
    aero = k % 2;
    for (i = 0; i < 16; ++i) x[i] = uniform(-1, 1);
    for (i = 0; i < 3; ++i) {
      tau[i] = uniform(-0.1f, 0.1f); d[i] = uniform(-1, 1); J[i] = uniform(0.005f, 0.05f); wind[i] = uniform(-5, 5);
    }
    air[0] = uniform(0, 0.3f); air[1] = uniform(0, 0.3f);
    p[0] = uniform(0.3f, 3); p[1] = uniform(0.05f, 2); p[2] = uniform(0.2f, 3); p[3] = uniform(1, 10);
    {
      const usps_real* a[8] = {x, &F, tau, d, aero ? wind : p, aero ? air : J, p, J};
      usps_real* r[3] = {xdot, &T, n};
      usps_real* r1[1] = {xdot1};
      const usps_real* at[1] = {x + 10};
      usps_real* rt[1] = {rez};
      const usps_real* ax[6] = {x, x + 5, force, aero ? wind : p, air, p};
      usps_real* rx[1] = {&T1};
      const usps_real* ag[1] = {g};
      usps_real* rg[1] = {n1};
      (aero ? usps_plant_payload_aero_logged : usps_plant_payload_logged)(a, r, 0, 0, 0);
      (aero ? usps_plant_payload_aero : usps_plant_payload)(a, r1, 0, 0, 0);
      usps_thrust_vector(at, rt, 0, 0, 0);
      for (i = 0; i < 3; ++i) force[i] = rez[i] * F;
      (aero ? usps_tension_aero : usps_tension)(ax, rx, 0, 0, 0);
      g[0] = x[3]; g[1] = x[4]; g[2] = x[8]; g[3] = x[9];
      usps_tether_direction(ag, rg, 0, 0, 0);
      differ += memcmp(xdot, xdot1, sizeof xdot) != 0 || memcmp(&T, &T1, sizeof T) != 0;
      compare(xdot, xdot1, 16);
      compare(&T, &T1, 1);
      if (memcmp(n, n1, sizeof n) != 0) return 1;
    }
  }
  printf("%d %.3g\n", differ, worst);
  return 0;
}
"""


@pytest.mark.toolchain
def test_the_logged_plants_agree_with_the_separate_kernels_in_single_precision_with_fma(tmp_path):
    """On the Cortex-M4F's arithmetic (single precision, hardware fma, built on the host) the fused kernel fuses
    other products into fmas than the separate ones (a product the tension shares is rounded once, not fused), so
    its x' and T differ from theirs by rounding: within SINGLE_BOUND, the bound each single-precision kernel keeps
    to the exact value; n is the same kernel's and equal."""
    import subprocess

    from tests.cbuild import GENERATED, STRICT

    src, exe = tmp_path / "logged.c", tmp_path / "logged"
    src.write_text(LOGGED_PROGRAM)
    sources = [str(GENERATED / f"{name}.c") for name in (
        "usps_plant_payload_logged", "usps_plant_payload_aero_logged", "usps_plant_payload", "usps_plant_payload_aero",
        "usps_thrust_vector", "usps_tension", "usps_tension_aero", "usps_tether_direction", "usps_math")]
    build = subprocess.run(["gcc", *STRICT, "-Wno-missing-prototypes", "-O2", "-mfma", "-DUSPS_SINGLE_PRECISION",
                            f"-I{GENERATED}", str(src), *sources, "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    probe = subprocess.run(["gcc", "-mfma", "-DUSPS_SINGLE_PRECISION", "-dM", "-E", "-x", "c", "-"], input="",
                           capture_output=True, text=True)
    assert "__FP_FAST_FMAF" in probe.stdout  # the build really takes the fma path
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    assert run.returncode == 0, "the cable direction n differs from usps_tether_direction's"
    differ, worst = run.stdout.split()
    assert float(worst) <= SINGLE_BOUND, f"{differ} of 400 states differ, by at most {worst} (relative)"
