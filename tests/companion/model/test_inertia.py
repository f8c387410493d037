"""Variable inertia parameters: derivatives against finite differences, values against the
independent reference kinematics."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from companion.model import ArmJointState, link_kinematics, variable_inertia_parameters
from tests.companion.model import reference_newton_euler as ref
from tests.companion.model.test_coupling import smooth_traj

H = 1e-5


def vip_at(model, t):
    return variable_inertia_parameters(model, smooth_traj(t))


@pytest.mark.parametrize("t", [0.0, 0.4, 1.3, 2.2, 3.9])
def test_derivatives_equal_finite_differences(hexa_model, t):
    v0, vp, vm = vip_at(hexa_model, t), vip_at(hexa_model, t + H), vip_at(hexa_model, t - H)
    fd = lambda name: (getattr(vp, name) - getattr(vm, name)) / (2 * H)  # noqa: E731
    assert_allclose(v0.r_oc_dot_frd_m_s, fd("r_oc_frd_m"), atol=1e-8)
    assert_allclose(v0.r_omc_dot_frd_m_s, fd("r_omc_frd_m"), atol=1e-8)
    assert_allclose(v0.r_omc_ddot_frd_m_s2, fd("r_omc_dot_frd_m_s"), atol=1e-7)
    assert_allclose(v0.r_oc_ddot_frd_m_s2, fd("r_oc_dot_frd_m_s"), atol=1e-7)
    assert_allclose(v0.inertia_man_o_dot_frd_kgm2_s, fd("inertia_man_o_frd_kgm2"), atol=1e-9)
    # non-trivial values, so the comparisons mean something
    assert np.abs(v0.inertia_man_o_dot_frd_kgm2_s).max() > 1e-3
    assert np.linalg.norm(v0.r_omc_ddot_frd_m_s2) > 1e-2


def test_values_match_reference_kinematics(hexa_model, hexa_vehicle):
    arm = smooth_traj(0.8)
    L = ref.relative_links(hexa_vehicle, arm.q_rad, arm.dq_rad_s, arm.ddq_rad_s2)
    kin = link_kinematics(hexa_model, arm)
    assert_allclose(kin.pos_frd_m, [l["p_c"] for l in L], atol=1e-12)
    assert_allclose(kin.vel_frd_m_s, [l["v_c"] for l in L], atol=1e-12)
    assert_allclose(kin.acc_frd_m_s2, [l["a_c"] for l in L], atol=1e-12)
    assert_allclose(kin.rates_frd_rad_s, [l["w"] for l in L], atol=1e-12)
    vip = variable_inertia_parameters(hexa_model, arm)
    m = np.array([l["m"] for l in L])
    p = np.array([l["p_c"] for l in L])
    I_o = sum(l["I_body"] + l["m"] * (l["p_c"] @ l["p_c"] * np.eye(3) - np.outer(l["p_c"], l["p_c"]))
              for l in L)
    assert_allclose(vip.r_omc_frd_m, m @ p / m.sum(), atol=1e-12)
    assert_allclose(vip.r_oc_frd_m, m @ p / (m.sum() + 2.65), atol=1e-12)
    assert_allclose(vip.inertia_man_o_frd_kgm2, I_o, atol=1e-12)


def test_link_mass_sum_used_not_declared_total(hexa_model, hexa_vehicle):
    # Design note 7: links sum to 0.703 kg; the paper's table says 0.702.
    assert hexa_vehicle.arm.declared_total_mass_kg == 0.702
    assert hexa_model.mass_arm_kg == pytest.approx(0.238 + 0.123 + 0.118 + 0.224)


def test_arm_roll_pitch_inertia_about_o_exceeds_uav_inertia(hexa_model):
    # Design note 8 rests on I_man^o ~ 0.055 kg m^2 > J_b = 0.05 in roll/pitch for the
    # hanging arm; check the claim at the paper's sim pose.
    vip = variable_inertia_parameters(hexa_model, ArmJointState.still([0, 0, -np.pi / 2, 0]))
    I = vip.inertia_man_o_frd_kgm2
    J_b = hexa_model.J_b_kgm2
    assert I[0, 0] > J_b[0, 0] and I[1, 1] > J_b[1, 1]  # measured 0.0550, 0.0554 vs 0.05
    assert I[0, 0] < 0.06 and I[1, 1] < 0.06


@pytest.mark.parametrize("t", [0.2, 1.7])
def test_pinocchio_sums_equal_the_written_out_sums(hexa_model, t):
    from companion.model.inertia import variable_inertia_parameters_reference

    a = variable_inertia_parameters(hexa_model, smooth_traj(t))
    b = variable_inertia_parameters_reference(hexa_model, smooth_traj(t))
    for name in a.__dataclass_fields__:
        assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12, err_msg=name)
