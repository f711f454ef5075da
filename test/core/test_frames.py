"""Kinematics: J, J^-1, J_dot by finite differences, quaternion round trips, unwrapping; the
per-message (math) and array (numpy) forms of the quaternion conversions agree."""

import math

from hypothesis import given, strategies as st
import numpy as np
import pytest

from auv_ppsmc.core import frames


def states(n_min=1, n_max=8):
    """Batches of (eta, nu): positions +-5 m, roll and pitch +-1.2 rad, yaw +-10 rad."""
    scale = np.array([5, 5, 5, 1.2, 1.2, 10.0])
    rows = st.lists(st.tuples(*[st.floats(-1, 1)] * 12), min_size=n_min, max_size=n_max)
    return rows.map(lambda r: (np.array(r)[:, :6] * scale, np.array(r)[:, 6:]))


@given(states())
def test_jacobian_inverse_is_exact_inverse(batch):
    eta, _ = batch
    prod = frames.jacobian(eta) @ frames.jacobian_inv(eta)
    assert np.allclose(prod, np.eye(6), atol=1e-12)


@given(states())
def test_rotation_is_orthonormal_with_unit_determinant(batch):
    eta, _ = batch
    r = frames.rotation_zyx(eta[:, 3], eta[:, 4], eta[:, 5])
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)


@given(states(1, 1))
def test_jacobian_dot_matches_finite_difference_along_motion(batch):
    (e,), (v,) = batch
    h = 1e-6
    eta_dot = frames.jacobian(e) @ v
    fd = (frames.jacobian(e + h * eta_dot) - frames.jacobian(e - h * eta_dot)) / (2 * h)
    assert np.allclose(frames.jacobian_dot(e, v), fd, atol=1e-6)


@given(states(2, 6))
def test_batched_and_single_calls_agree(batch):
    eta, nu = batch
    together = frames.jacobian_dot(eta, nu)
    for i in range(len(eta)):
        assert np.array_equal(together[i], frames.jacobian_dot(eta[i], nu[i]))


ANGLE = st.floats(-1e4, 1e4)


@given(phi=ANGLE, theta=ANGLE, psi=ANGLE)
def test_quaternion_of_angles_is_quaternion_from_euler(phi, theta, psi):
    """The per-message form (math, one sample) and the array form (numpy) give one quaternion."""
    np.testing.assert_allclose(frames.quaternion_of_angles(phi, theta, psi),
                               frames.quaternion_from_euler(phi, theta, psi), rtol=0, atol=1e-12)


def _wrapped(a, b):
    """a - b on the circle, in [-pi, pi)."""
    return (a - b + math.pi) % (2 * math.pi) - math.pi


@given(q=st.tuples(*[st.floats(-10, 10)] * 4).filter(lambda q: math.hypot(*q) > 1e-3),
       hint=st.one_of(st.none(), ANGLE))
def test_angles_of_quaternion_is_euler_from_quaternion(q, hint):
    """Both forms give the same angles of any non-zero quaternion (not only unit ones), with or
    without a yaw hint; near pitch +-pi/2, where arcsin's slope is unbounded, to the same
    rotation instead (roll and yaw are not defined separately there)."""
    one = frames.angles_of_quaternion(*q, psi_hint=hint)
    arr = frames.euler_from_quaternion(q, psi_hint=hint)
    if math.cos(one[1]) > 1e-3:
        assert max(abs(_wrapped(a, b)) for a, b in zip(one, arr)) <= 1e-12
        if hint is not None:
            assert abs(one[2] - arr[2]) <= 1e-12 and abs(one[2] - hint) <= math.pi + 1e-9
    np.testing.assert_allclose(frames.rotation_zyx(*one), frames.rotation_zyx(*arr), rtol=0,
                               atol=1e-7)


@given(q=st.tuples(*[st.floats(-10, 10)] * 4).filter(lambda q: math.hypot(*q) > 1e-3),
       hint=st.one_of(st.none(), ANGLE))
def test_angles_of_quaternion_is_the_shared_euler_formula_bit_for_bit(q, hint):
    """The per-message form writes _euler and _clip out: the same floats, bit for bit, as the
    shared formula with math's functions (so lock-step is unchanged by it)."""
    n = math.sqrt(sum(c * c for c in q))
    phi, theta, psi = frames._euler(*(c / n for c in q), math.atan2, math.asin, frames._clip)
    if hint is not None:
        psi = hint + (psi - hint + math.pi) % (2 * math.pi) - math.pi
    assert frames.angles_of_quaternion(*q, psi_hint=hint) == (phi, theta, psi)


@given(phi=st.floats(-math.pi + 1e-6, math.pi - 1e-6), theta=st.floats(-1.5, 1.5), psi=ANGLE)
def test_angles_survive_a_quaternion_round_trip_with_the_yaw_as_hint(phi, theta, psi):
    back = frames.angles_of_quaternion(*frames.quaternion_of_angles(phi, theta, psi),
                                       psi_hint=psi)
    np.testing.assert_allclose(back, (phi, theta, psi), rtol=0, atol=1e-9)


def test_quaternion_round_trip_keeps_unbounded_yaw_with_hint():
    for yaw in np.linspace(-40.0, 40.0, 97):
        q = frames.quaternion_from_euler(0.3, -0.4, yaw)
        assert np.isclose(np.linalg.norm(q), 1.0)
        back = frames.euler_from_quaternion(q, psi_hint=yaw + 0.5)
        assert np.allclose(back, [0.3, -0.4, yaw], atol=1e-9)


def test_quaternion_without_hint_gives_wrapped_yaw():
    back = frames.euler_from_quaternion(frames.quaternion_from_euler(0.0, 0.0, 7.0))
    assert np.isclose(back[2], 7.0 - 2 * np.pi)


@pytest.mark.parametrize('theta', [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9])
def test_pitch_singularity_detected(theta):
    assert frames.pitch_is_singular(theta)
    assert not frames.pitch_is_singular(1.5)
