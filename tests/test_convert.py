"""usps.convert against independent definitions: the derivation's payload position (SymPy, derive.model) and SciPy's
rotations (a third party's quaternion and ZYX Euler conventions)."""

import numpy as np
import pytest
import sympy as sp
from scipy.spatial.transform import Rotation

from derive import model
from usps import convert, spec
from usps.validate import UspsError

L = 0.5
rng = np.random.default_rng(7)


def derivation():
    """p(ξ₁) and ∂p/∂ξ₁ from the derivation, as NumPy functions."""
    xi1 = list(model.xi1)
    p = sp.lambdify([xi1, model.l], model.payload_position(), "numpy")
    J = sp.lambdify([xi1, model.l], model.payload_jacobian(), "numpy")
    return p, J


def random_state():
    x = np.zeros(spec.N_PAYLOAD_STATE)
    x[:3], x[3:5] = rng.uniform(-3, 3, 3), rng.uniform(-1.4, 1.4, 2)
    x[5:10] = rng.uniform(-2, 2, 5)
    x[10:13] = rng.uniform([-1.4, -1.4, -3.1], [1.4, 1.4, 3.1])
    x[13:16] = rng.uniform(-2, 2, 3)
    return x


def test_the_payload_is_where_the_derivation_puts_it():
    p_of, J_of = derivation()
    for _ in range(50):
        x = random_state()
        parts = convert.parts(x, L)
        xi1, xi2 = x[:5], x[5:10]
        assert np.allclose(parts["payload_position"], np.ravel(p_of(xi1, L)), atol=1e-14)
        assert np.allclose(parts["payload_velocity"], np.asarray(J_of(xi1, L), float) @ xi2, atol=1e-13)


def test_attitude_follows_scipys_zyx_and_scalar_first_quaternion():
    for _ in range(50):
        theta = rng.uniform([-1.5, -1.5, -3.1], [1.5, 1.5, 3.1])
        rot = Rotation.from_euler("ZYX", theta[::-1])  # intrinsic z-y'-x'': R = Rz(psi) Ry(theta) Rx(phi)
        assert np.allclose(convert.rotation_from_euler(theta), rot.as_matrix(), atol=1e-14)
        xyzw = rot.as_quat()
        wxyz = np.r_[xyzw[3], xyzw[:3]]
        assert np.allclose(convert.rotation_from_quaternion(wxyz), rot.as_matrix(), atol=1e-14)
        assert np.allclose(convert.euler_from_rotation(rot.as_matrix()), theta, atol=1e-12)


def test_a_state_survives_the_round_trip_through_each_description():
    for _ in range(50):
        x = random_state()
        P = convert.parts(x, L)
        quat = Rotation.from_matrix(P["R"]).as_quat()
        common = dict(position=P["position"], velocity=P["velocity"], body_rates=P["body_rates"])
        by_cable = convert.payload_state(**common, R=P["R"], n=P["n"], n_dot=P["n_dot"])
        by_payload = convert.payload_state(**common, quaternion=np.r_[quat[3], quat[:3]],
                                           payload_position=P["payload_position"],
                                           payload_velocity=P["payload_velocity"], l=L)
        assert np.allclose(by_cable, x, atol=1e-12) and np.allclose(by_payload, x, atol=1e-11)
    uav = convert.uav_state([1, 2, 3], [0, 0, 0], body_rates=[0, 0, 1], R=np.eye(3))
    assert uav.shape == (spec.N_UAV_STATE,) and convert.parts(uav)["body_rates"][2] == 1.0


def test_straight_below_is_zero_swing_and_the_axes_swing_as_documented():
    gamma, rate = convert.swing_from_cable([0, 0, -2.0])
    assert np.array_equal(gamma, [0.0, 0.0]) and np.array_equal(rate, [0.0, 0.0])
    assert convert.swing_from_cable([np.sin(0.3), 0, -np.cos(0.3)])[0] == pytest.approx([0.3, 0.0])
    assert convert.swing_from_cable([0, np.sin(0.2), -np.cos(0.2)])[0] == pytest.approx([0.0, 0.2])


@pytest.mark.parametrize("call, field", [
    (lambda: convert.swing_from_cable([1, 0, 0]), "n"),
    (lambda: convert.swing_from_cable([0, 0, 0]), "n"),
    (lambda: convert.rotation_from_quaternion([2, 0, 0, 0]), "quaternion"),
    (lambda: convert.euler_from_rotation(np.diag([1, 1, -1])), "R"),
    (lambda: convert.payload_state([0, 0, 0], [0, 0, 0], body_rates=[0, 0, 0], R=np.eye(3),
                                   payload_position=[0, 0, -1]), "l"),
    (lambda: convert.payload_state([0, 0, 0], [0, 0, 0], body_rates=[0, 0, 0], R=np.eye(3),
                                   payload_position=[0, 0, -1], l=0.5), "payload_position"),
    (lambda: convert.payload_state([0, 0, 0], [0, 0, 0], body_rates=[0, 0, 0], n=[0, 0, -1]), "R"),
    (lambda: convert.payload_state([0, 0], [0, 0, 0], body_rates=[0, 0, 0], R=np.eye(3), n=[0, 0, -1]), "position"),
    (lambda: convert.payload_state([0, 0, 0], [0, 0, 0], body_rates=[0, 0, 0], R=np.eye(3), n=[0, 0, -1],
                                   payload_velocity=[0, 0, 0]), "payload_velocity"),
    (lambda: convert.payload_state([0, 0, 0], [0, 0, 0], body_rates=[0, 0, 0], R=np.eye(3),
                                   payload_position=[0, 0, -1], l=1.0, n_dot=[0, 0, 0]), "n_dot"),
    (lambda: convert.parts([0.0] * 15), "x"),
    (lambda: convert.parts([float("nan")] * 16), "x"),
])
def test_what_is_not_a_state_is_refused_by_name(call, field):
    with pytest.raises(UspsError, match=f"^{field} "):
        call()
