"""The mocap lab's axes -> NED, against constructions that do not use the matrices under test:
Euler angles re-signed by hand for a Z-up lab, body axes mapped vector by vector for a Y-up lab."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from aerial_common.frames import R_frd2ned, R_from_quat_wxyz, pose_ned_from_lab, quat_wxyz_from_R

angle = st.floats(-math.pi, math.pi, allow_nan=False)
small = st.floats(-1.4, 1.4, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(small, small, angle)
def test_z_up_lab_is_north_west_up_with_a_forward_left_up_body(phi, theta, psi):
    pos_ned = np.array([1.0, 2.0, -3.0])
    # in a Z-up lab (X north, Y west, Z up) and a forward-left-up body, yaw and pitch turn the
    # other way and roll the same way: R = Rz(-psi) Ry(-theta) Rx(phi)
    R_lab = Rotation.from_euler("ZYX", [-psi, -theta, phi]).as_matrix()
    pos_lab = np.array([1.0, -2.0, 3.0])
    p, R = pose_ned_from_lab("z_up", 0.0, pos_lab, R_lab)
    assert_allclose(p, pos_ned, atol=1e-12)
    assert_allclose(R, R_frd2ned(np.array([phi, theta, psi])), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(small, small, angle)
def test_y_up_lab_is_north_up_east_with_a_forward_up_right_body(phi, theta, psi):
    R_ned = R_frd2ned(np.array([phi, theta, psi]))
    fwd, right, down = R_ned[:, 0], R_ned[:, 1], R_ned[:, 2]

    def lab(v):  # a NED vector in Motive's axes: X north, Y up, Z east
        return np.array([v[0], -v[2], v[1]])

    R_lab = np.column_stack([lab(fwd), lab(-down), lab(right)])  # the body's forward, up, right
    p, R = pose_ned_from_lab("y_up", 0.0, lab(np.array([1.0, 2.0, -3.0])), R_lab)
    assert_allclose(p, [1.0, 2.0, -3.0], atol=1e-12)
    assert_allclose(R, R_ned, atol=1e-12)


def test_a_lab_whose_x_points_east_puts_its_x_east_and_adds_its_heading_to_yaw():
    p, R = pose_ned_from_lab("z_up", math.radians(90.0), np.array([1.0, 0.0, 0.0]), np.eye(3))
    assert_allclose(p, [0.0, 1.0, 0.0], atol=1e-12)
    assert_allclose(R, R_frd2ned(np.array([0.0, 0.0, math.pi / 2])), atol=1e-12)


def test_an_unknown_lab_convention_is_refused():
    with pytest.raises(KeyError):
        pose_ned_from_lab("x_up", 0.0, np.zeros(3), np.eye(3))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4))
def test_quaternion_from_matrix_inverts_matrix_from_quaternion(q):
    q = np.array(q)
    if np.linalg.norm(q) < 1e-3:
        q = np.array([1.0, 0.0, 0.0, 0.0])
    q = q / np.linalg.norm(q)
    q = -q if q[0] < 0 else q
    out = quat_wxyz_from_R(R_from_quat_wxyz(q))
    assert out[0] >= 0
    # q and -q are one rotation: at w = 0 either sign may come back
    assert min(np.abs(out - q).max(), np.abs(out + q).max()) < 1e-9


def test_quaternion_of_half_turns_about_each_axis():
    for axis in range(3):
        R = Rotation.from_rotvec(math.pi * np.eye(3)[axis]).as_matrix()
        q = quat_wxyz_from_R(R)
        expect = np.zeros(4)
        expect[axis + 1] = 1.0
        assert_allclose(np.abs(q), expect, atol=1e-12)
