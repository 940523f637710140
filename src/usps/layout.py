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
