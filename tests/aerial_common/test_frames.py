import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from aerial_common.frames import (
    R_frd2ned,
    R_from_quat_wxyz,
    quat_wxyz_from_rpy,
    rpy_from_quat_wxyz,
    rpy_from_R,
    skew,
    tilt_rad,
    wrap_pi,
)

angle = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(angle, angle, angle)
def test_rotation_is_orthonormal_with_unit_determinant(phi, theta, psi):
    R = R_frd2ned(np.array([phi, theta, psi]))
    assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(R), 1.0, abs_tol=1e-12)


@settings(max_examples=200, deadline=None)
@given(angle, st.floats(-1.5, 1.5), angle)
def test_rotation_matches_scipy_zyx(phi, theta, psi):
    # Intrinsic Z-Y-X (yaw, pitch, roll) as scipy defines it, an independent implementation.
    expected = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    assert_allclose(R_frd2ned(np.array([phi, theta, psi])), expected, atol=1e-12)
    q = quat_wxyz_from_rpy(np.array([phi, theta, psi]))
    assert_allclose(R_from_quat_wxyz(q), expected, atol=1e-12)
    # roll and yaw of +-pi are the same angle: compare on the circle (hypothesis draws the ends)
    d = (rpy_from_R(expected) - np.array([phi, theta, psi]) + math.pi) % (2 * math.pi) - math.pi
    assert_allclose(d, 0.0, atol=1e-9)
    # from scipy's own quaternion (x, y, z, w), scaled: normalised by rpy_from_quat_wxyz
    x, y, z, w = Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat()
    d = (rpy_from_quat_wxyz(3.0 * np.array([w, x, y, z])) - np.array([phi, theta, psi]) + math.pi) % (2 * math.pi) \
        - math.pi
    assert_allclose(d, 0.0, atol=1e-9)


def test_paper_printed_entry_would_not_be_orthonormal():
    # Design note 1: the printed (1, 2) entry uses s(psi) where s(phi) belongs.
    phi, theta, psi = 0.3, 0.2, 1.0
    R = R_frd2ned(np.array([phi, theta, psi]))
    bad = R.copy()
    bad[0, 1] = -math.sin(psi) * math.cos(phi) + math.cos(psi) * math.sin(theta) * math.sin(psi)
    assert np.abs(bad @ bad.T - np.eye(3)).max() > 1e-2


def test_skew():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.7, -1.1])
    assert_allclose(skew(a) @ b, np.cross(a, b))


@settings(max_examples=200, deadline=None)
@given(angle, st.floats(-1.5, 1.5), angle)
def test_tilt_is_the_angle_between_body_down_and_ned_down(phi, theta, psi):
    # independent: scipy's rotation of the body z axis, then the angle to NED down
    z_body_in_ned = Rotation.from_euler("ZYX", [psi, theta, phi]).apply([0.0, 0.0, 1.0])
    want = math.acos(max(-1.0, min(1.0, z_body_in_ned[2])))
    assert math.isclose(tilt_rad(np.array([phi, theta, psi])), want, abs_tol=1e-7)


def test_the_quaternion_product_composes_rotations_as_scipy_does():
    """The one quaternion product (companion and emulated autopilots): scalar first, Hamilton,
    ``R(a * b) = R(a) R(b)``, checked against scipy's rotations; the conjugate inverts."""
    from aerial_common.frames import quat_conj_wxyz, quat_mul_wxyz

    rng = np.random.default_rng(7)
    for _ in range(50):
        ra, rb = Rotation.random(random_state=rng), Rotation.random(random_state=rng)
        a = np.roll(ra.as_quat(), 1)  # scipy is scalar last
        b = np.roll(rb.as_quat(), 1)
        ab = quat_mul_wxyz(a, b)
        assert_allclose(Rotation.from_quat(np.roll(ab, -1)).as_matrix(), (ra * rb).as_matrix(), atol=1e-12)
        assert_allclose(quat_mul_wxyz(a, quat_conj_wxyz(a)), (1.0, 0.0, 0.0, 0.0), atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.floats(-50.0, 50.0, allow_nan=False))
def test_wrap_pi_is_the_same_angle_in_minus_pi_to_pi(a):
    w = wrap_pi(a)
    assert -math.pi <= w < math.pi
    # the same direction: a whole number of turns from the input, the same cosine and sine
    assert abs(math.remainder(w - a, 2.0 * math.pi)) < 1e-9
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9) and math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
    arr = np.array([a, -a, 0.0])
    assert_allclose(wrap_pi(arr), [wrap_pi(a), wrap_pi(-a), 0.0])
    assert_allclose(np.cos(wrap_pi(arr)), np.cos(arr), atol=1e-9)
