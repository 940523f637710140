"""State, parameter and input layouts: the one place their order is defined.

The derivation (``derive/``) imports this module to name the inputs of the
generated C functions, the C headers carry the same order as ``#define``s,
and the Python bindings and the NumPy reference index arrays with it.
"""

# ξ₁: generalised coordinates of the translational subsystem (paper eq. 2)
XI1 = ("qx", "qy", "qz", "g1", "g2")
# ξ₂ = ξ̇₁
XI2 = ("vqx", "vqy", "vqz", "dg1", "dg2")
# Θ = (φ, θ, ψ), the attitude of R = R_z(ψ) R_y(θ) R_x(φ) (paper eq. 3, 5)
THETA = ("phi", "theta", "psi")
# ω: body angular velocity
OMEGA = ("wx", "wy", "wz")

# p: the runtime parameter vector of the translational dynamics
PARAMS = ("m_q", "m_p", "l", "g")
# the UAV inertia, diagonal (paper Section V uses J = diag(Jxx, Jyy, Jzz))
INERTIA = ("Jxx", "Jyy", "Jzz")

# slung-payload plant state: 16 entries
PAYLOAD_STATE = XI1 + XI2 + THETA + OMEGA
# payload-free UAV plant state: 12 entries (q, q̇, Θ, ω)
UAV_STATE = XI1[:3] + XI2[:3] + THETA + OMEGA

N_XI = len(XI1)
N_PAYLOAD_STATE = len(PAYLOAD_STATE)
N_UAV_STATE = len(UAV_STATE)


def index(names, name):
    """Position of ``name`` in a layout tuple, with a clear error."""
    try:
        return names.index(name)
    except ValueError:
        raise KeyError(f"unknown state or parameter name {name!r}; known: {', '.join(names)}") from None

# g: the controller gain vector (diagonal gains per axis), as the generated kernels take it
GAIN_VECTORS = ("kc1", "kc2", "kc3", "ki", "ktau1", "ktau2")  # each of 3 entries, x y z
GAIN_SCALARS = ("alpha", "sat_level")
N_GAINS = 3 * len(GAIN_VECTORS) + len(GAIN_SCALARS)

# r: the reference at one instant: q_d and its derivatives up to 4th order (q_d ∈ C⁴), ψ_c and 2 derivatives
REFERENCE = ("qd", "dqd", "ddqd", "d3qd", "d4qd")  # each of 3 entries
REFERENCE_YAW = ("psi_c", "dpsi_c", "ddpsi_c")
N_REFERENCE = 3 * len(REFERENCE) + len(REFERENCE_YAW)

# controller integrator state χ̄ (PID (31)); kept by the caller / simulator after the plant state
N_CHIBAR = 3

# the controllers, by the paper's equation numbers: CLI name -> (family, equation)
PAYLOAD_CONTROLLERS = {"pd": 18, "sat-pd": 19, "nested-sat": 20, "nested-sat2": 21}
UAV_CONTROLLERS = {"pd": 28, "sat-pd": 29, "nested-sat": 30, "pid": 31}
# smooth C² saturations with bounded derivatives; tanh is the default
SATURATIONS = ("tanh", "algebraic")
# the controllers that contain σ; the others exist once, with no saturation choice
SATURATED = (19, 20, 21, 29, 30)


def saturations_of(equation):
    return SATURATIONS if equation in SATURATED else SATURATIONS[:1]

# what the simulator logs per sample besides the state
LOG = (("Fc", 3), ("F", 1), ("theta_c", 3), ("dtheta_c", 3), ("ddtheta_c", 3), ("tau_hat", 3), ("tau", 3),
       ("tension", 1), ("qd", 3))
N_LOG = sum(n for _, n in LOG)


def log_slices():
    """Where each logged quantity sits in one log row."""
    out, offset = {}, 0
    for name, n in LOG:
        out[name] = slice(offset, offset + n)
        offset += n
    return out

# status codes of every C entry point: (name, meaning); the code is the position
STATUS = (
    ("USPS_OK", "ok"),
    ("USPS_E_NULL", "a required pointer is NULL"),
    ("USPS_E_NONFINITE", "NaN or Inf in an input, or produced by a step"),
    ("USPS_E_PARAM", "physical parameter out of range (m_q, l, g, J > 0; m_p > 0 with a payload, >= 0 without)"),
    ("USPS_E_GAIN", "gain out of range (gains > 0, alpha in (0, 1], sat_level > 0)"),
    ("USPS_E_SWING", "swing angle outside the model's domain (|gamma| >= USPS_SWING_LIMIT, Assumption 1)"),
    ("USPS_E_PITCH", "pitch at the Euler-angle singularity (|theta| >= USPS_PITCH_LIMIT, Pi singular)"),
    ("USPS_E_THRUST_DIR", "commanded force with non-positive vertical component (F_cz <= 0)"),
    ("USPS_E_SLACK", "tether tension <= 0: slack tether, the rigid-tether model no longer holds"),
    ("USPS_E_CONFIG", "unknown controller or saturation, wrong plant, bad dt, step count or sizes"),
)

# guards of the model's domain (rad): Assumption 1 and the Euler-angle singularity of Π
SWING_LIMIT = 1.5
PITCH_LIMIT = 1.5
