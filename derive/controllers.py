"""The paper's cascade controller as CasADi kernels, one per controller and saturation.

Each kernel maps (plant state, χ̄, reference, p, J, gains) to the whole control
step: F_c, F, Θ_c, Θ̇_c, Θ̈_c, τ̂, τ and χ̄̇.  The equations themselves are those of
``derive/equations.py`` (the forms the paper check proves); this module only wires
them to the kernel's inputs and takes Θ̇_c and Θ̈_c as exact total time derivatives
along the closed-loop flow, by CasADi forward-mode AD (jtimes), never finite differences.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from derive import dynamics
from derive import equations as eq
from derive.equations import CASADI as b
from derive.types import SX, Function
from usps import spec

p, Jd = dynamics.p, dynamics.Jd
# known disturbance acceleration on the UAV's q̈: the commands are differentiated along the flow including it
d_known = ca.SX.sym("d", 3)
chibar = ca.SX.sym("chibar", spec.N_CHIBAR)
ref = ca.SX.sym("r", spec.N_REFERENCE)
gains = ca.SX.sym("k", spec.N_GAINS)
# [limits]' thrust_min, tilt_max: the limited kernels take them after the gains, k = (gains, limits)
limits = ca.SX.sym("lim", spec.N_LIMITS)
gains_limited = ca.vertcat(gains, limits)


def gain(name: str) -> SX:
    if name in spec.GAIN_VECTORS:
        i = 3 * spec.GAIN_VECTORS.index(name)
        return gains[i:i + 3]
    scalars = spec.GAIN_SCALARS + spec.GAIN_FLAGS
    return gains[3 * len(spec.GAIN_VECTORS) + scalars.index(name)]


def reference(name: str) -> SX:
    if name in spec.REFERENCE:
        i = 3 * spec.REFERENCE.index(name)
        return ref[i:i + 3]
    return ref[3 * len(spec.REFERENCE) + spec.REFERENCE_YAW.index(name)]


def reference_rate() -> SX:
    """d/dt of the reference vector: each derivative shifts up one slot; q_d⁽⁵⁾ and ψ_c⁽³⁾ never enter."""
    zero3 = ca.SX.zeros(3)
    return ca.vertcat(reference("dqd"), reference("ddqd"), reference("d3qd"), reference("d4qd"), zero3,
                      reference("dpsi_c"), reference("ddpsi_c"), 0)


def gain_table() -> Any:
    """The gains of the equations, as slices of the gain input k."""
    return {name: gain(name) for name in spec.GAIN_VECTORS + spec.GAIN_SCALARS + spec.GAIN_FLAGS}


# --- the two loops of the cascade ----------------------------------------------------------
# The position loop (outer: F_c, F, Θ_c, Θ̇_c, Θ̈_c) and the attitude loop (inner: τ̂, τ) are separate
# kernels, so firmware can run them at different rates; one control step is their composition.

def gains_of(limited: bool) -> SX:
    """The kernels' k input: the gains, and with [limits] the limits after them."""
    return gains_limited if limited else gains


def command_kernel(family: str, equation: int, saturation: str, limited: bool = False) -> Function:
    """The outer loop of one controller: family 'payload' (16-state plant) or 'uav' (12-state plant); limited: F_c
    projected by [limits] before the extraction, and which projection acted as one more output."""
    k = gain_table()
    sigma = eq.saturation(b, saturation, k["sat_level"])
    blocks = spec.state_slices(family == "payload")
    x = dynamics.x_payload if family == "payload" else dynamics.x_uav
    q, qdot, Theta, w = (x[blocks[name]] for name in ("q", "v", "Theta", "omega"))
    m_q, m_p, g = p[0], p[1], p[3]
    if family == "payload":
        Fc = eq.payload_force(b, equation, sigma, q - reference("qd"), qdot, k, m_q + m_p, g)
    else:
        Fc = eq.uav_force(b, equation, sigma, q - reference("qd"), qdot - reference("dqd"), chibar, k, m_q, g,
                          reference("ddqd"))
    Fc = eq.compensated(b, Fc, m_q + m_p if family == "payload" else m_q, k["compensate"], d_known)
    if limited:
        bits = eq.limited_bits(b, Fc, limits[0], limits[1])
        Fc = eq.limited_force(b, Fc, limits[0], limits[1])
    F, theta_c = eq.attitude_command(b, Fc, reference("psi_c"))
    att = dynamics.attitude_sx(Theta)
    Thetadot = att["Pi"] @ w

    # the closed-loop flow the commands move along: thrust F along the actual R e_z plus the known
    # disturbance d; ω̇ is not needed since Θ̇_c does not depend on ω (asserted)
    thrust = F * att["R"][:, 2]
    if family == "payload":
        acc = dynamics.payload_acceleration_sx(x[blocks["xi1"]], x[blocks["xi2"]], thrust, p)
        acc[0:3] = acc[0:3] + d_known
        xdot = ca.vertcat(x[blocks["xi2"]], acc, Thetadot, ca.SX.zeros(3))
    else:
        acc = eq.uav_acceleration(b, thrust, m_q, g, d_known)
        xdot = ca.vertcat(qdot, acc, Thetadot, ca.SX.zeros(3))
    dchibar = eq.integrator_rate(b, equation, q - reference("qd"))
    z = ca.vertcat(x, chibar, ref)
    zdot = ca.vertcat(xdot, dchibar, reference_rate())
    dtheta_c = ca.jtimes(theta_c, z, zdot)
    assert not ca.depends_on(dtheta_c, w), "Θ̇_c must not depend on ω"
    assert not ca.depends_on(dtheta_c, ca.vertcat(reference("d4qd"), reference("ddpsi_c"))), "Θ̇_c: order"
    ddtheta_c = ca.jtimes(dtheta_c, z, zdot)

    extra = limited_outs(limited, bits if limited else None)
    outs = ca.cse([ca.densify(o) for o in (Fc, F, theta_c, dtheta_c, ddtheta_c, dchibar, *extra)])
    return ca.Function(command_name(family, equation, saturation, limited), [x, chibar, ref, d_known, p,
                                                                             gains_of(limited)], outs,
                       ["x", "chibar", "r", "d", "p", "k"], COMMAND_OUT + limited_out(limited), KERNEL_OPTIONS)


def limited_out(limited: bool) -> list[str]:
    """The limited position loops' last outputs: no torques (empty), then which projection acted
    (usps.spec.LIMITED_BITS), at the index it has in the whole step, so the caller's result pointers are the same."""
    return [*TORQUE_OUT, LIMITED_OUT] if limited else []


def limited_outs(limited: bool, bits: Any) -> list[Any]:
    return [ca.SX(0, 1), ca.SX(0, 1), bits] if limited else []


def position_kernel(command: Function, family: str, equation: int, saturation: str, limited: bool = False) -> Function:
    """The position loop without Θ_c's derivatives (returned as 0): for a command filter that makes its own
    (derive/estimators.py). The same expressions as the command kernel's F_c, F, Θ_c and χ̄̇, without the AD."""
    x = dynamics.x_payload if family == "payload" else dynamics.x_uav
    Fc, F, theta_c, _, _, dchibar, *rest = command(x, chibar, ref, d_known, p, gains_of(limited))
    zero = ca.SX.zeros(3)
    outs = ca.cse([ca.densify(o) for o in (Fc, F, theta_c, zero, zero, dchibar, *rest)])
    return ca.Function(position_name(family, equation, saturation, limited), [x, chibar, ref, d_known, p,
                                                                              gains_of(limited)], outs,
                       ["x", "chibar", "r", "d", "p", "k"], COMMAND_OUT + limited_out(limited), KERNEL_OPTIONS)


def step_kernel(command: Function, attitude: Function, family: str, equation: int, saturation: str,
                limited: bool = False) -> Function:
    """One whole step: the two loops above composed symbolically, so their shared terms (the trigonometry of
    Θ, Θ̇ = Π ω) are computed once. Each output is the same expression as in the loops, so the same bits."""
    blocks = spec.state_slices(family == "payload")
    x = dynamics.x_payload if family == "payload" else dynamics.x_uav
    k = gains_of(limited)
    cmd = command(x, chibar, ref, d_known, p, k)
    torque = attitude(x[blocks["Theta"]], x[blocks["omega"]], cmd[2], cmd[3], cmd[4], Jd, gains)
    outs = ca.cse([ca.densify(o) for o in (*cmd[:len(COMMAND_OUT)], *torque, *cmd[len(COMMAND_OUT) + 2:])])
    return ca.Function(kernel_name(family, equation, saturation, limited), [x, chibar, ref, d_known, p, Jd, k], outs,
                       ["x", "chibar", "r", "d", "p", "J", "k"],
                       COMMAND_OUT + TORQUE_OUT + ([LIMITED_OUT] if limited else []), KERNEL_OPTIONS)


def step_wiring(family: str) -> dict[str, Any]:
    """How the one-call step's C is the two loops' (derive/codegen.py composed_step): the position loop's
    arguments (x, χ̄, r, d, p, k) in the step's (x, χ̄, r, d, p, J, k), each attitude argument (Θ, ω, Θ_c, Θ̇_c, Θ̈_c,
    J, k) as the step reads it, and the attitude results (τ̂, τ) after the commands."""
    blocks = spec.state_slices(family == "payload")
    theta, omega = blocks["Theta"].start, blocks["omega"].start
    wiring: dict[tuple[int, int], str] = {}
    for i in range(3):
        wiring[(0, i)] = f"arg[0][{theta + i}]"
        wiring[(1, i)] = f"arg[0][{omega + i}]"
        wiring[(5, i)] = f"arg[5][{i}]"
        for command in (2, 3, 4):  # Θ_c, Θ̇_c, Θ̈_c: what the position loop stores in its results 2, 3, 4
            wiring[(command, i)] = "res"
    wiring.update({(6, k): f"arg[6][{k}]" for k in range(spec.N_GAINS)})
    n = len(COMMAND_OUT)
    return {"command_args": {0: 0, 1: 1, 2: 2, 3: 3, 4: 4, 5: 6}, "attitude_args": wiring,
            "attitude_res": {0: n, 1: n + 1}}


def attitude_kernel() -> Function:
    """The inner loop, the same for every controller: (10) e_Θ, (17) τ̂ and the corrected (9) τ."""
    k = gain_table()
    Theta, w = ca.SX.sym("Theta", 3), ca.SX.sym("omega", 3)
    theta_c, dtheta_c, ddtheta_c = (ca.SX.sym(name, 3) for name in ("theta_c", "dtheta_c", "ddtheta_c"))
    Thetadot = dynamics.attitude_sx(Theta)["Pi"] @ w
    e_theta = eq.attitude_error(b, Theta, theta_c)
    tau_hat = eq.homogeneous_pd(b, e_theta, Thetadot - dtheta_c, k["ktau1"], k["ktau2"], k["alpha"])
    att = dynamics.attitude_sx(Theta, Thetadot)
    tau = eq.input_transformation(b, att["W"], att["Wdot"], Thetadot, Jd, ddtheta_c, tau_hat)
    outs = ca.cse([ca.densify(o) for o in (tau_hat, tau)])
    return ca.Function(ATTITUDE_KERNEL, [Theta, w, theta_c, dtheta_c, ddtheta_c, Jd, gains], outs,
                       ["Theta", "omega", "theta_c", "dtheta_c", "ddtheta_c", "J", "k"], TORQUE_OUT, KERNEL_OPTIONS)


# printed without CasADi's reuse of work variables (each value its own local; the C compiler allocates the
# registers): a factor then outlives every add its product feeds, so the fma pass fuses by the expression alone
# and the one-call step rounds as the split loops do (derive/codegen.py fused_multiply_add)
KERNEL_OPTIONS = {"live_variables": False}

# what each loop returns: the fields of usps_command and usps_torque (usps_control holds both)
COMMAND_OUT = ["Fc", "F", "theta_c", "dtheta_c", "ddtheta_c", "dchibar"]
TORQUE_OUT = ["tau_hat", "tau"]
LIMITED_OUT = "limited"
ATTITUDE_KERNEL = "usps_attitude_step"


def _suffix(equation: int, saturation: str, limited: bool) -> str:
    return (f"{equation}" + (f"_{saturation}" if spec.controller(equation).saturated else "")
            + ("_limited" if limited else ""))


def kernel_name(family: str, equation: int, saturation: str, limited: bool = False) -> str:
    return f"usps_ctrl_{family}_{_suffix(equation, saturation, limited)}"


def command_name(family: str, equation: int, saturation: str, limited: bool = False) -> str:
    return f"usps_cmd_{family}_{_suffix(equation, saturation, limited)}"


def position_name(family: str, equation: int, saturation: str, limited: bool = False) -> str:
    return f"usps_pos_{family}_{_suffix(equation, saturation, limited)}"


def kernels() -> dict[tuple[int, str, bool], tuple[Function, Function, Function]]:
    """{(equation, saturation, limited): (whole-step kernel, position-loop kernel, position loop without
    derivatives)} for every controller × saturation (the unsaturated ones once), without and with [limits]; the
    attitude loop is attitude_kernel()."""
    attitude = attitude_kernel()
    out = {}
    for limited in (False, True):
        for c in spec.CONTROLLERS:
            for s in c.saturations:
                command = command_kernel(c.family, c.equation, s, limited)
                out[(c.equation, s, limited)] = (step_kernel(command, attitude, c.family, c.equation, s, limited),
                                                 command, position_kernel(command, c.family, c.equation, s, limited))
    return out


def _entries(names: tuple[str, ...], width: int = 3) -> str:
    return ", ".join(f"{n}[{width}]" if width > 1 else n for n in names)


def _doc(lines: list[str], f: Function, inputs: list[tuple[str, str]], outputs_of: str) -> str:
    io = ["", "Inputs:", *(f"  {name:<12} {what}" for name, what in inputs), f"Outputs ({outputs_of}, in order):",
          "  " + ", ".join(f"{f.name_out(i)}[{f.size1_out(i)}]" if f.size1_out(i) != 1 else f.name_out(i)
                           for i in range(f.n_out()))]
    return "/*\n" + "".join(f" * {line}".rstrip() + "\n" for line in lines + io) + " */\n"


GAINS_DOC = (f"k[{spec.N_GAINS}]", f"gains: {_entries(spec.GAIN_VECTORS)}, {_entries(spec.GAIN_SCALARS, 1)}, "
                                    f"{_entries(spec.GAIN_FLAGS, 1)} (0 or 1)")


def kernel_doc(f: Function, equation: int, saturation: str, whole_step: bool, derivatives: bool = True) -> str:
    """The docstring of one kernel's header (whole step, or position loop): equations, inputs, outputs, layout."""
    c = spec.controller(equation)
    plant = spec.PAYLOAD_STATE if c.has_payload else spec.UAV_STATE
    force = "(18)-(21) family" if c.has_payload else "(27) with mu of (28)-(31)"
    sat = f", sigma = {saturation}" if c.saturated else ""
    limited = f.name().endswith("_limited")
    k_doc = ((f"k[{spec.N_GAINS + spec.N_LIMITS}]", GAINS_DOC[1] + ", then [limits]' " + ", ".join(spec.LIMITS))
             if limited else GAINS_DOC)
    projection = (["[limits]: F_c is first projected onto the thrust floor and into the tilt cone",
                   "(limited_force; Theta_c's derivatives differentiate through it); the output limited says which",
                   "projection acted (1: the floor, 2: the cone, 3: both)."] if limited else [])
    inputs = [
        (f"x[{len(plant)}]", f"{'slung-payload' if c.has_payload else 'UAV'} plant state: {', '.join(plant)}"),
        (f"chibar[{spec.N_CHIBAR}]", "PID integrator state (read by (31) only)"),
        (f"r[{spec.N_REFERENCE}]", f"reference: {_entries(spec.REFERENCE)}, {_entries(spec.REFERENCE_YAW, 1)}"),
        ("d[3]", "known disturbance acceleration on q''"),
        (f"p[{len(spec.PARAMS)}]", ", ".join(spec.PARAMS)),
        *([("J[3]", "diag(J)")] if whole_step else []),
        k_doc,
    ]
    if whole_step:
        lines = [f"{f.name()}: one whole step of the cascade with {c.label}{sat} ({force}): attitude extraction",
                 "(5)-(7), Theta_c' and Theta_c'' by forward-mode AD along the closed-loop flow, the attitude error",
                 "(10) with the heading wrapped, (17) and the corrected (9) (derive/equations.py). It is the",
                 f"composition of {command_name(c.family, equation, saturation, limited)} and {ATTITUDE_KERNEL},",
                 "with their shared terms once.", *projection]
        return _doc(lines, f, inputs, "usps_command's fields, then usps_torque's")
    if not derivatives:
        lines = [f"{f.name()}: the position loop of {c.label}{sat} ({force}) without Theta_c's derivatives",
                 "(returned as 0): attitude extraction (5)-(7) for a command filter (usps_command_filter_step) that",
                 f"makes them; then {ATTITUDE_KERNEL}.", *projection]
        return _doc(lines, f, inputs, "usps_command's fields")
    lines = [f"{f.name()}: the position loop of {c.label}{sat} ({force}):",
             "attitude extraction (5)-(7) and Theta_c', Theta_c'' by forward-mode AD along the closed-loop flow",
             f"(derive/equations.py). The attitude loop that follows is {ATTITUDE_KERNEL}.", *projection]
    return _doc(lines, f, inputs, "usps_command's fields")


def attitude_doc(f: Function) -> str:
    """The docstring of the inner-loop kernel's header."""
    inputs = [("Theta[3]", "attitude phi, theta, psi (R = Rz(psi) Ry(theta) Rx(phi))"),
              ("omega[3]", "body angular velocity"),
              ("theta_c[3]", "attitude command and its two time derivatives, from the position loop"),
              ("dtheta_c[3]", ""), ("ddtheta_c[3]", ""), ("J[3]", "diag(J)"), GAINS_DOC]
    lines = [f"{f.name()}: the attitude loop, the same for every controller: the attitude error (10) with the",
             "heading wrapped to (-pi, pi], the homogeneous PD (17) and the corrected input transformation (9)",
             "(derive/equations.py)."]
    return _doc(lines, f, inputs, "usps_torque's fields")
